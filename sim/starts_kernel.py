"""The start sampler's arithmetic (:func:`sim.rules.sample_starts`) as compiled loops.

Why: the fast simulator starts a few trials at almost every control step of a training run
(1,024 in flight, each ending after ~200 steps), and the numpy sampler spent ~60 numpy calls
on those few rows (the start geometry, then the clearance test of
:func:`sim.rules.start_is_clear`: the separating-axis tests of
:func:`sim.rules.learner_touches_keeper` and the ball's gaps): ~15 % of a training run's
time. The random numbers are still drawn by numpy, with the same calls in the same order
(:func:`sim.rules.sample_starts`); these kernels do the rest, operation by operation as the
numpy functions (:func:`sim.rules._draw_starts`, :func:`sim.rules.start_is_clear`), which
stay as their references: ``tests/sim/test_fastsim.py`` checks that both give the same
starts, bit for bit, and leave the generator in the same state. The transcendental functions
are libm's in both (numpy's float64 ``cos``, ``sin``, ``arctan2`` and ``hypot`` on this
x86-64 build, numba's ``math`` ones), which is what makes the results equal rather than
close; ``np.angle(np.exp(1j * yaw))`` is ``atan2(sin(yaw), cos(yaw))``.
"""

from __future__ import annotations

import math

import numba

from spec.numba_jit import jit


@jit
def start_geometry(u, lows, spans, y_scale, yaw_scale, goal_x, x_lo, x_hi, y_lo, y_hi, out):
    """:func:`sim.rules._draw_starts` from its random numbers: ``u`` ``(6 n,)`` uniform in
    [0, 1), the six draws in order (ball x, ball y, the learner's bearing, its distance, its
    heading, the keeper's y), each mapped as numpy's ``Generator.uniform`` maps them,
    ``lows[k] + spans[k] * u`` (``spans = high - low``), then the geometry. ``out``
    ``(8, n)``: the :class:`sim.rules.Starts` fields in their order but ``keeper_x`` and
    ``keeper_yaw`` (rows 5 and 7, left as they are); ``goal_x`` and the learner's clip
    limits (m) as the numpy function has them."""
    n = out.shape[1]
    for i in range(n):
        bx = lows[0] + spans[0] * u[i]
        by = (lows[1] + spans[1] * u[n + i]) * y_scale
        back = math.atan2(0.0 - by, goal_x - bx) + math.pi + (lows[2] + spans[2] * u[2 * n + i])
        dist = lows[3] + spans[3] * u[3 * n + i]
        lx = min(max(bx + dist * math.cos(back), x_lo), x_hi)
        ly = min(max(by + dist * math.sin(back), y_lo), y_hi)
        yaw = math.atan2(by - ly, bx - lx) + (lows[4] + spans[4] * u[4 * n + i]) * yaw_scale
        out[0, i], out[1, i] = lx, ly
        out[2, i] = math.atan2(math.sin(yaw), math.cos(yaw))
        out[3, i], out[4, i] = bx, by
        out[6, i] = lows[5] + spans[5] * u[5 * n + i]


@numba.njit(inline="always")
def _axis_gap(dx, dy, ux, uy, ca, sa, ahl, ahw, cb, sb, bhl, bhw):
    """One separating axis of :func:`sim.rules.rects_touch`: the projections overlap."""
    ra = ahl * abs(ca * ux + sa * uy) + ahw * abs(-sa * ux + ca * uy)
    rb = bhl * abs(cb * ux + sb * uy) + bhw * abs(-sb * ux + cb * uy)
    return abs(dx * ux + dy * uy) <= ra + rb


@numba.njit(inline="always")
def _touch(ax, ay, ca, sa, aox, aoy, ahl, ahw, bx, by, cb, sb, bhl, bhw):
    """:func:`sim.rules.rects_touch` of one pair, a rectangle of B at B's centre (the keeper's
    chassis), half extents already grown by the margin."""
    dx = (bx + cb * 0.0 - sb * 0.0) - (ax + ca * aox - sa * aoy)
    dy = (by + sb * 0.0 + cb * 0.0) - (ay + sa * aox + ca * aoy)
    return (_axis_gap(dx, dy, ca, sa, ca, sa, ahl, ahw, cb, sb, bhl, bhw)
            and _axis_gap(dx, dy, -sa, ca, ca, sa, ahl, ahw, cb, sb, bhl, bhw)
            and _axis_gap(dx, dy, cb, sb, ca, sa, ahl, ahw, cb, sb, bhl, bhw)
            and _axis_gap(dx, dy, -sb, cb, ca, sa, ahl, ahw, cb, sb, bhl, bhw))


@jit
def starts_clear(lx, ly, lyaw, bx, by, kx, ky, kyaw, rects, n_rects, margin, radius, clear):
    """:func:`sim.rules.start_is_clear` into ``clear`` ``(n,)``: the learner's rectangles
    ``rects[:n_rects]`` (``(R, 4)``: centre x, y, half length, half width; the chassis first,
    then the pocket guides when the learner has them) do not touch the keeper's chassis
    (``rects[0]``) within ``margin``, and the ball (``radius``) is more than ``margin`` from
    each of them (m)."""
    khl, khw = rects[0, 2] + margin / 2, rects[0, 3] + margin / 2
    for i in range(lx.shape[0]):
        ca, sa = math.cos(lyaw[i]), math.sin(lyaw[i])
        cb, sb = math.cos(kyaw[i]), math.sin(kyaw[i])
        # boxes_touch (the chassis pair): its dx, dy are the plain centre differences
        dx, dy = kx[i] - lx[i], ky[i] - ly[i]
        touch = (_axis_gap(dx, dy, ca, sa, ca, sa, khl, khw, cb, sb, khl, khw)
                 and _axis_gap(dx, dy, -sa, ca, ca, sa, khl, khw, cb, sb, khl, khw)
                 and _axis_gap(dx, dy, cb, sb, ca, sa, khl, khw, cb, sb, khl, khw)
                 and _axis_gap(dx, dy, -sb, cb, ca, sa, khl, khw, cb, sb, khl, khw))
        for r in range(1, n_rects):
            if not touch:
                touch = _touch(lx[i], ly[i], ca, sa, rects[r, 0], rects[r, 1],
                               rects[r, 2] + margin / 2, rects[r, 3] + margin / 2, kx[i],
                               ky[i], cb, sb, khl, khw)
        ok = not touch
        ddx, ddy = bx[i] - lx[i], by[i] - ly[i]
        pbx, pby = ca * ddx + sa * ddy, -sa * ddx + ca * ddy
        for r in range(n_rects):
            hl, hw = rects[r, 2], rects[r, 3]
            px, py = pbx - rects[r, 0], pby - rects[r, 1]
            gap = math.hypot(px - min(max(px, -hl), hl), py - min(max(py, -hw), hw)) - radius
            ok = ok and gap > margin
        clear[i] = ok


