"""The fast simulator's physics as one numba-compiled loop over trials.

:func:`physics_step` advances every live trial by ``substeps`` physics sub-steps in one call:
trials are independent, so each one runs all its sub-steps in registers instead of numpy
making ~100 full-batch temporaries per sub-step. It follows the numpy implementation in
:mod:`sim.testing.numpy_physics` (``FastSim(physics="numpy")``, the oracle) operation by operation,
in the same order and with the same formulas; ``tests/sim/test_fastsim.py`` checks that the
two agree to 1e-9 over random batches with contacts of every kind. Trials that are not live
are not touched at all (frozen until reset).

Speed without changing a bit: ``math.hypot`` costs ~15 ns, so it is skipped where its result
is only compared with a threshold that a cheaper test already decides (a faithfully rounded
hypot is never below ``max(|x|, |y|)``: pairs farther apart than the threshold along one axis
skip it; a ball at rest skips its speed), and the contact reaches are computed once per call
(the same ``math.hypot`` of the same constants). 197 -> 113 ns per trial-step at keeper speed
0, 394 -> 273 ns at full speed (batch 8192).

Compiled with ``cache=True`` (next to this file, or without a disk cache where none is
writable, as :mod:`sim.projection`): the first call on a fresh install compiles for a few
seconds.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sim.keeper import keeper_step_velocity
from sim.rules import (
    BOX_REACH_M,
    POCKET_GUIDES,
    POCKET_REACH_M,
    PUSH_GAP_M,
    clamp_footprint,
)
from spec.field import (
    BALL_RADIUS_M,
    GOAL_HALF_WIDTH_M,
    GOAL_LINE_X_M,
    HALF_LENGTH_M,
    HALF_WIDTH_M,
    MODULE_POSITIONS_M,
    POCKET_GUIDE_LENGTH_M,
    ROBOT_LENGTH_M,
    ROBOT_WIDTH_M,
    VMAX_MPS,
)
from spec.numba_jit import jit

_HL, _HW, _R = ROBOT_LENGTH_M / 2, ROBOT_WIDTH_M / 2, BALL_RADIUS_M
#: a ball penetrating a rectangle by less than this (m) is not in contact: a ball left exactly
#: touching (pushed out by one contact, squeezed against another) is then not re-decided by
#: rounding, which differs between this kernel and the numpy oracle
_TOUCH_TOL_M = 1e-9
_GL = POCKET_GUIDE_LENGTH_M
_GUIDES = np.asarray(POCKET_GUIDES, dtype=float)  #: (2, 4): centre x, y, half length, width
_POS = np.asarray(MODULE_POSITIONS_M, dtype=float)
_POS_NORM = float(_POS[:, 0] @ _POS[:, 0] + _POS[:, 1] @ _POS[:, 1])

#: Layout of the ``params`` vector of :func:`physics_step`.
PARAM_NAMES = ("dt", "steer_step", "roll_decel", "wall_restitution", "bumper_restitution",
               "bumper_grip", "keeper_restitution", "pocket_guides", "guard_front_x",
               "guard_wait_x", "learner_gyration_sq")


_jit = jit


@numba.njit(inline="always")
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@numba.njit(inline="always")
def _slew(cur, target, rdt):
    """Steering after a sub-step and its mean over the sub-step (linear slew at the limit)."""
    mv = target - cur
    if abs(mv) <= rdt:
        end = target  # exactly, so that a settled module is recognised
    else:
        mv = math.copysign(rdt, mv)
        end = cur + mv
    return end, end - mv * abs(mv) / (2 * rdt)


@numba.njit(inline="always")
def _sat_radius(ca, sa, ux, uy, hl, hw):
    return hl * abs(ca * ux + sa * uy) + hw * abs(-sa * ux + ca * uy)


@numba.njit(inline="always")
def _sat_axis(k, ca, sa, cb, sb):
    """The separating axis ``k`` of two rectangles (headings by cosine and sine): 0, 1: A's
    x and y axes; 2, 3: B's."""
    if k == 0:
        return ca, sa
    if k == 1:
        return -sa, ca
    if k == 2:
        return cb, sb
    return -sb, cb


@numba.njit(inline="always")
def _rect_overlaps_box(ax, ay, ca, sa, ox, oy, hl, hw, bx, by, cb, sb, bhl=_HL, bhw=_HW):
    """Separating-axis test of a rectangle fixed to robot A (centre ``(ox, oy)``, half
    extents ``hl, hw``, A's body frame) against robot B's chassis box (half extents
    ``bhl, bhw``: the chassis', or grown by a margin), as sim.rules.rects_touch; headings
    given by cosine and sine."""
    dx, dy = bx - (ax + ca * ox - sa * oy), by - (ay + sa * ox + ca * oy)
    for k in range(4):
        ux, uy = _sat_axis(k, ca, sa, cb, sb)
        if abs(dx * ux + dy * uy) > (_sat_radius(ca, sa, ux, uy, hl, hw)
                                     + _sat_radius(cb, sb, ux, uy, bhl, bhw)):
            return False
    return True


@numba.njit(inline="always")
def _learner_rect(r):
    """The learner's rectangle ``r`` (0: chassis, 1, 2: the guides) as ``(ox, oy, hl, hw)``."""
    if r == 0:
        return 0.0, 0.0, _HL, _HW
    return _GUIDES[r - 1, 0], _GUIDES[r - 1, 1], _GUIDES[r - 1, 2], _GUIDES[r - 1, 3]


@numba.njit(inline="always")
def _rect_box_depth(ax, ay, ca, sa, ox, oy, hl, hw, bx, by, cb, sb):
    """How deep a rectangle fixed to robot A (as :func:`_rect_overlaps_box`) reaches into
    robot B's chassis box, along the separating axis of least overlap: ``(depth, nx, ny,
    axis)``, ``(nx, ny)`` that axis as a unit vector from the rectangle towards B, ``axis``
    its index (0, 1: A's rectangle's x and y axes, 2, 3: B's). ``depth >= 0`` exactly where
    :func:`_rect_overlaps_box` is true (then moving A by ``-depth * n`` or B by
    ``+depth * n`` makes them touch); negative: apart."""
    dx, dy = bx - (ax + ca * ox - sa * oy), by - (ay + sa * ox + ca * oy)
    best, nx, ny, axis = math.inf, 0.0, 0.0, 0
    for k in range(4):
        ux, uy = _sat_axis(k, ca, sa, cb, sb)
        proj = dx * ux + dy * uy
        depth = (_sat_radius(ca, sa, ux, uy, hl, hw) + _sat_radius(cb, sb, ux, uy, _HL, _HW)
                 - abs(proj))
        if depth < best:
            best, axis = depth, k
            nx, ny = (ux, uy) if proj >= 0 else (-ux, -uy)
    return best, nx, ny, axis


@numba.njit(inline="always")
def _face(px, py, c, s, hl, hw, mx, my):
    """The face of a rectangle (centre ``(px, py)``, heading cosine, sine ``c, s``, half
    extents ``hl, hw``) whose outward normal is nearest the direction ``(mx, my)``:
    ``(centre x, centre y, tangent x, tangent y, half length)``, the tangent a unit vector
    along the face."""
    along_x, along_y = c * mx + s * my, -s * mx + c * my
    if abs(along_x) >= abs(along_y):
        sg = 1.0 if along_x >= 0 else -1.0
        return px + sg * hl * c, py + sg * hl * s, -s, c, hw
    sg = 1.0 if along_y >= 0 else -1.0
    return px - sg * hw * s, py + sg * hw * c, c, s, hl


@numba.njit(inline="always")
def _contact_point(rx, ry, rc, rs, rhl, rhw, ix, iy, ic, is_, ihl, ihw, nx, ny):
    """Where a rectangle ("incident", centre ``(ix, iy)``) presses into another
    ("reference", centre ``(rx, ry)``; headings by cosine and sine, half extents) whose
    face normal ``(nx, ny)`` (pointing from the reference towards the incident one) is the
    axis of least overlap: the incident face nearest ``-n``, clipped to the reference
    face's extent, its two ends weighted by how deep they reach past the reference face
    (the deeper end alone when neither does). Returns the world point ``(x, y)``."""
    fx, fy, tx, ty, fe = _face(rx, ry, rc, rs, rhl, rhw, nx, ny)
    gx, gy, ux, uy, ge = _face(ix, iy, ic, is_, ihl, ihw, -nx, -ny)
    ax, ay, bx, by = gx - ge * ux, gy - ge * uy, gx + ge * ux, gy + ge * uy
    ta, tb = (ax - fx) * tx + (ay - fy) * ty, (bx - fx) * tx + (by - fy) * ty
    lo, hi = 0.0, 1.0
    if ta != tb:
        sa_, sb_ = (-fe - ta) / (tb - ta), (fe - ta) / (tb - ta)
        lo, hi = max(lo, min(sa_, sb_)), min(hi, max(sa_, sb_))
        if lo > hi:  # the faces do not overlap along the tangent: the nearer end
            lo = hi = 0.0 if abs(ta) <= abs(tb) else 1.0
    px, py = ax + lo * (bx - ax), ay + lo * (by - ay)
    qx, qy = ax + hi * (bx - ax), ay + hi * (by - ay)
    dp = -((px - fx) * nx + (py - fy) * ny)  # depth past the reference face
    dq = -((qx - fx) * nx + (qy - fy) * ny)
    if dp > 0 and dq > 0:
        return (dp * px + dq * qx) / (dp + dq), (dp * py + dq * qy) / (dp + dq)
    return (px, py) if dp >= dq else (qx, qy)


@numba.njit(inline="always")
def _ball_rect(bx, by, bvx, bvy, rx, ry, c, s, ox, oy, hl, hw, reach, rvx, rvy, rom,
               restitution, grip):
    """Ball against a rectangle fixed to a robot at ``(rx, ry)`` (heading cosine, sine
    ``c, s``), centred at ``(ox, oy)`` in the robot's frame with half extents ``hl, hw``
    (the chassis box: ``0, 0, _HL, _HW``; a pocket guide), moving with the robot's rigid
    twist ``(rvx, rvy, rom)``; returns the ball. ``reach``: ``math.hypot(hl, hw) + _R``
    (computed once per call of the kernel, the same value)."""
    cx, cy = rx + c * ox - s * oy, ry + s * ox + c * oy
    dx, dy = bx - cx, by - cy
    if dx * dx + dy * dy >= reach * reach:
        return bx, by, bvx, bvy
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    qx, qy = _clip(lx, -hl, hl), _clip(ly, -hw, hw)
    ex, ey = lx - qx, ly - qy
    d = math.hypot(ex, ey)
    if not d < _R - _TOUCH_TOL_M:
        return bx, by, bvx, bvy
    if d < 1e-9:  # centre inside the box: leave through the nearest face (first minimum)
        pens = (hl - lx, hl + lx, hw - ly, hw + ly)
        face, best = 0, pens[0]
        for k in range(1, 4):
            if pens[k] < best:
                face, best = k, pens[k]
        if face < 2:
            fx, fy = (1.0 if face == 0 else -1.0), 0.0
            qx, qy = fx * hl, ly
        else:
            fx, fy = 0.0, (1.0 if face == 2 else -1.0)
            qx, qy = lx, fy * hw
        ex, ey, d = fx, fy, 1.0
    nbx, nby = ex / d, ey / d
    nx, ny = c * nbx - s * nby, s * nbx + c * nby
    px, py = ox + qx, oy + qy  # the contact point in the robot frame
    qwx, qwy = c * px - s * py, s * px + c * py
    bx, by = rx + qwx + nx * _R, ry + qwy + ny * _R
    vcx, vcy = rvx - rom * qwy, rvy + rom * qwx
    relx, rely = bvx - vcx, bvy - vcy
    vn = relx * nx + rely * ny
    tx, ty = relx - vn * nx, rely - vn * ny
    keep = 1.0
    if vn < 0:
        vn, keep = -restitution * vn, 1.0 - grip
    return bx, by, vcx + vn * nx + keep * tx, vcy + vn * ny + keep * ty


@numba.njit(inline="always")
def _ball_walls(bx, by, bvx, bvy, e):
    lo_x, hi_x, hi_y = -HALF_LENGTH_M + _R, HALF_LENGTH_M - _R, HALF_WIDTH_M - _R
    if bx < lo_x:
        bx, bvx = 2 * lo_x - bx, -e * bvx
    if bx > hi_x and abs(by) >= GOAL_HALF_WIDTH_M and bx < GOAL_LINE_X_M:
        bx, bvx = 2 * hi_x - bx, -e * abs(bvx)
    if by > hi_y:
        by, bvy = 2 * hi_y - by, -e * bvy
    if -by > hi_y:
        by, bvy = -2 * hi_y - by, -e * bvy
    for k in range(2):
        py = GOAL_HALF_WIDTH_M if k == 0 else -GOAL_HALF_WIDTH_M
        dx, dy = bx - GOAL_LINE_X_M, by - py
        if abs(dx) >= _R or abs(dy) >= _R:  # then hypot(dx, dy) >= _R: no contact
            continue
        d = math.hypot(dx, dy)
        if d < _R:
            nx, ny = dx / max(d, 1e-9), dy / max(d, 1e-9)
            bx, by = GOAL_LINE_X_M + nx * _R, py + ny * _R
            vn = bvx * nx + bvy * ny
            if vn < 0:
                dv = -(1 + e) * vn
                bvx, bvy = bvx + dv * nx, bvy + dv * ny
    return bx, by, bvx, bvy


@numba.njit(inline="always")
def _arc(vx, vy, om, dt):
    """Body displacement and heading change of a constant twist over ``dt`` (exact arc)."""
    dth = om * dt
    if abs(dth) < 1e-9:
        sa, ca = 1.0 - dth * dth / 6, dth / 2
    else:
        sa, ca = math.sin(dth) / dth, (1 - math.cos(dth)) / dth
    return (vx * sa - vy * ca) * dt, (vx * ca + vy * sa) * dt, dth


@_jit
def settled_arcs(mod_speed, mod_steer, dt):
    """Per action, ``(NUM_ACTIONS, 3)``: the sub-step arc with the steering at its targets
    (same arithmetic as :func:`physics_step`'s slewing branch)."""
    out = np.empty((mod_speed.shape[0], 3))
    for a in range(mod_speed.shape[0]):
        wsx = wsy = wom = 0.0
        for m in range(4):
            wx = mod_speed[a, m] * math.cos(mod_steer[a, m])
            wy = mod_speed[a, m] * math.sin(mod_steer[a, m])
            wsx += wx
            wsy += wy
            wom += wy * _POS[m, 0] - wx * _POS[m, 1]
        out[a, 0], out[a, 1], out[a, 2] = _arc(wsx / 4, wsy / 4, wom / _POS_NORM, dt)
    return out


@_jit
def physics_step(actions, live, substeps, params, mod_speed, mod_steer, arc, keeper_speed,
                 lx, ly, lyaw, steer, kx, ky, kyaw, ksteer, ktarget, bx, by, bvx, bvy,
                 overlap):
    """Advance the live trials by ``substeps`` sub-steps, in place.

    Args:
        actions: ``(n,)`` int action indices; live: ``(n,)`` bool.
        substeps: sub-steps per call; params: ``(11,)`` float, :data:`PARAM_NAMES` order
            (``pocket_guides``: 1 gives the learner its pocket guides, 0 a flat bumper only).
        mod_speed, mod_steer: ``(NUM_ACTIONS, 4)`` module targets per action (m/s, rad).
        arc: ``(NUM_ACTIONS, 3)``: body displacement x, y (m) and heading change (rad) over
            one sub-step with the steering settled at the action's angles (the common case;
            computed by :func:`settled_arcs`).
        keeper_speed: ``(n,)`` keeper speed fraction.
        lx, ly, lyaw, steer (n, 4), kx, ky, kyaw, ksteer, ktarget, bx, by, bvx, bvy: the
            state, ``(n,)`` float64 each but ``steer``; updated in place.
        overlap: ``(n,)`` bool out: the robots' bodies met (overlapped, and were pushed
            apart or blocked) in a sub-step.
    """
    dt, rdt, decel, wall_e, bump_e, grip, keep_e = (params[0], params[1], params[2],
                                                    params[3], params[4], params[5],
                                                    params[6])
    pocket = params[7] != 0
    front_x, wait_x = params[8], params[9]  # the keeper's rule (sim.keeper.KEEPER_RULES)
    gyr2 = params[10]  # the learner's yaw inertia per mass (m^2), for a push's turn
    fwd = _GL if pocket else 0.0  # the learner's footprint reaches this far past the bumper
    nrect = 3 if pocket else 1  # the learner's rectangles: chassis, then the guides
    # Contact reaches (centre distance within which a rectangle can touch the ball), once.
    reach = np.empty(3)
    reach[0] = math.hypot(_HL, _HW) + _R
    for g in range(2):
        reach[g + 1] = math.hypot(_GUIDES[g, 2], _GUIDES[g, 3]) + _R
    for i in range(lx.shape[0]):
        overlap[i] = False
        if not live[i]:
            continue
        a = actions[i]
        kc, ks = math.cos(kyaw[i]), math.sin(kyaw[i])
        vmax = _clip(keeper_speed[i], 0.0, 1.0) * VMAX_MPS
        c, s = math.cos(lyaw[i]), math.sin(lyaw[i])
        for _ in range(substeps):
            # Learner: slewed steering -> least-squares twist -> constant-twist arc.
            settled = True
            for m in range(4):
                if steer[i, m] != mod_steer[a, m]:
                    settled = False
            if settled:
                dxb, dyb, dth = arc[a, 0], arc[a, 1], arc[a, 2]
            else:
                wsx = wsy = wom = 0.0
                for m in range(4):
                    end, mean = _slew(steer[i, m], mod_steer[a, m], rdt)
                    steer[i, m] = end
                    wx = mod_speed[a, m] * math.cos(mean)
                    wy = mod_speed[a, m] * math.sin(mean)
                    wsx += wx
                    wsy += wy
                    wom += wy * _POS[m, 0] - wx * _POS[m, 1]
                dxb, dyb, dth = _arc(wsx / 4, wsy / 4, wom / _POS_NORM, dt)
            om = dth / dt
            nyaw = lyaw[i] + dth
            if nyaw > math.pi:
                nyaw -= 2 * math.pi
            elif nyaw <= -math.pi:
                nyaw += 2 * math.pi
            nc, ns = (math.cos(nyaw), math.sin(nyaw)) if dth != 0 else (c, s)
            nlx, nly = clamp_footprint(lx[i] + c * dxb - s * dyb, ly[i] + s * dxb + c * dyb, nc, ns,
                                  fwd)
            # Keeper: crab toward the clamped ball, along its slewed wheels.
            kvx = kvy = 0.0
            if vmax > 0:
                kvx, kvy = keeper_step_velocity(kx[i], ky[i], bx[i], by[i], vmax, front_x,
                                                wait_x)
                bvx_k, bvy_k = kc * kvx + ks * kvy, -ks * kvx + kc * kvy
                speed = math.hypot(bvx_k, bvy_k)
                ang = math.atan2(bvy_k, bvx_k)
                if abs(ang) > math.pi / 2 + 1e-12:
                    ang -= math.copysign(math.pi, ang)
                    speed = -speed
                if speed != 0:
                    ktarget[i] = ang
                end, mean = _slew(ksteer[i], ktarget[i], rdt)
                ksteer[i] = end
                vx, vy = speed * math.cos(mean), speed * math.sin(mean)
                kvx, kvy = kc * vx - ks * vy, ks * vx + kc * vy
            else:  # standing: the wheels still turn to the last commanded angle
                ksteer[i] = _slew(ksteer[i], ktarget[i], rdt)[0]
            nkx, nky = clamp_footprint(kx[i] + kvx * dt, ky[i] + kvy * dt, kc, ks, 0.0)
            # Robots push each other apart (the learner's chassis box or one of its guides).
            lom = om
            ddx, ddy = nkx - nlx, nky - nly
            # hypot(ddx, ddy) >= max(|ddx|, |ddy|): far pairs skip it (same decisions)
            far = abs(ddx) >= POCKET_REACH_M or abs(ddy) >= POCKET_REACH_M
            dist = POCKET_REACH_M if far else math.hypot(ddx, ddy)
            hit = False
            if dist < (POCKET_REACH_M if pocket else BOX_REACH_M):
                for r in range(nrect):
                    if r == 0 and not dist < BOX_REACH_M:
                        continue
                    ox, oy, hl, hw = _learner_rect(r)
                    depth, nx, ny, axis = _rect_box_depth(nlx, nly, nc, ns, ox, oy, hl, hw, nkx,
                                                          nky, kc, ks)
                    if depth < 0:
                        continue
                    # Overlap (or touch): an impulse at the contact point, equal masses; the
                    # keeper keeps its heading, the learner turns about its centre.
                    hit = True
                    rcx, rcy = nlx + nc * ox - ns * oy, nly + ns * ox + nc * oy
                    if axis < 2:  # a face of the learner's rectangle is the reference
                        px, py = _contact_point(rcx, rcy, nc, ns, hl, hw, nkx, nky, kc, ks, _HL,
                                                _HW, nx, ny)
                    else:
                        px, py = _contact_point(nkx, nky, kc, ks, _HL, _HW, rcx, rcy, nc, ns,
                                                hl, hw, -nx, -ny)
                    arm = (px - nlx) * ny - (py - nly) * nx
                    h = (depth + PUSH_GAP_M) / (2.0 + arm * arm / gyr2)
                    nlx, nly, nkx, nky = nlx - h * nx, nly - h * ny, nkx + h * nx, nky + h * ny
                    turn = -h * arm / gyr2
                    nyaw += turn
                    if nyaw > math.pi:
                        nyaw -= 2 * math.pi
                    elif nyaw <= -math.pi:
                        nyaw += 2 * math.pi
                    nc, ns = math.cos(nyaw), math.sin(nyaw)
                    lom += turn / dt
            if hit:
                overlap[i] = True
                clx, cly = clamp_footprint(nlx, nly, nc, ns, fwd)
                ckx, cky = clamp_footprint(nkx, nky, kc, ks, 0.0)
                stuck = False
                if clx != nlx or cly != nly or ckx != nkx or cky != nky:  # a wall in the way
                    nlx, nly, nkx, nky = clx, cly, ckx, cky
                    for r in range(nrect):
                        ox, oy, hl, hw = _learner_rect(r)
                        if _rect_overlaps_box(nlx, nly, nc, ns, ox, oy, hl, hw, nkx, nky, kc,
                                              ks):
                            stuck = True
                if stuck:  # a wall holds one of them: they block each other
                    nlx, nly, nyaw, nc, ns = lx[i], ly[i], lyaw[i], c, s
                    nkx, nky = kx[i], ky[i]
                    kvx = kvy = lom = 0.0
                else:  # the keeper's velocity as pushed (its ball contact moves with it)
                    kvx, kvy = (nkx - kx[i]) / dt, (nky - ky[i]) / dt
            lvx, lvy = (nlx - lx[i]) / dt, (nly - ly[i]) / dt
            lx[i], ly[i], lyaw[i], kx[i], ky[i] = nlx, nly, nyaw, nkx, nky
            # Ball: roll, then the learner's chassis and guides, the keeper, walls and posts.
            x, y, u, v = bx[i], by[i], bvx[i], bvy[i]
            sc = 0.0  # a ball at rest (hypot 0) stays so
            if u != 0.0 or v != 0.0:
                sp = math.hypot(u, v)
                sc = max(sp - decel * dt, 0.0) / max(sp, 1e-12) if sp > 1e-12 else 0.0
            u, v = u * sc, v * sc
            x, y = x + u * dt, y + v * dt
            x, y, u, v = _ball_rect(x, y, u, v, nlx, nly, nc, ns, 0.0, 0.0, _HL, _HW, reach[0],
                                    lvx, lvy, lom, bump_e, grip)
            for g in range(nrect - 1):  # the guides do not grip either
                x, y, u, v = _ball_rect(x, y, u, v, nlx, nly, nc, ns, _GUIDES[g, 0],
                                        _GUIDES[g, 1], _GUIDES[g, 2], _GUIDES[g, 3],
                                        reach[g + 1], lvx, lvy, lom, bump_e, 0.0)
            x, y, u, v = _ball_rect(x, y, u, v, nkx, nky, kc, ks, 0.0, 0.0, _HL, _HW, reach[0],
                                    kvx, kvy, 0.0, keep_e, 0.0)
            x, y, u, v = _ball_walls(x, y, u, v, wall_e)
            bx[i], by[i], bvx[i], bvy[i] = x, y, u, v
            # A ball the walls pushed back into the learner (chassis, then each guide) stops
            # it (moved back out).
            for k in range(nrect):
                ox, oy, hl, hw = 0.0, 0.0, _HL, _HW
                if k > 0:
                    ox, oy, hl, hw = (_GUIDES[k - 1, 0], _GUIDES[k - 1, 1], _GUIDES[k - 1, 2],
                                      _GUIDES[k - 1, 3])
                rx, ry = lx[i], ly[i]
                dx, dy = x - (rx + nc * ox - ns * oy), y - (ry + ns * ox + nc * oy)
                if dx * dx + dy * dy < reach[k] * reach[k]:
                    px, py = nc * dx + ns * dy, -ns * dx + nc * dy
                    ex, ey = px - _clip(px, -hl, hl), py - _clip(py, -hw, hw)
                    d = math.hypot(ex, ey)
                    if _R - 1e-9 > d > 1e-9:
                        push = (_R - d) / d
                        lx[i] = rx - (nc * ex - ns * ey) * push
                        ly[i] = ry - (ns * ex + nc * ey) * push
            c, s = nc, ns


@_jit
def reset_rows(idx, lx0, ly0, lyaw0, bx0, by0, kx0, ky0, kyaw0, lx, ly, lyaw, bx, by, bvx, bvy,
               kx, ky, kyaw, steer, ksteer, ktarget, steps, done, in_contact):
    """Start the trials ``idx`` from the poses ``lx0 .. kyaw0`` (one per entry of ``idx``):
    the ball at rest, the wheels straight, the step count, done and contact flags cleared
    (:meth:`sim.fastsim.FastSim.reset`, in one loop instead of 15 numpy scatters)."""
    for j in range(idx.shape[0]):
        i = idx[j]
        lx[i], ly[i], lyaw[i] = lx0[j], ly0[j], lyaw0[j]
        bx[i], by[i], bvx[i], bvy[i] = bx0[j], by0[j], 0.0, 0.0
        kx[i], ky[i], kyaw[i] = kx0[j], ky0[j], kyaw0[j]
        for m in range(steer.shape[1]):
            steer[i, m] = 0.0
        ksteer[i] = ktarget[i] = 0.0
        steps[i] = 0
        done[i] = in_contact[i] = False


@_jit
def all_in_range(a, hi):
    """Every entry of the 1-D int array ``a`` is in ``0 .. hi - 1``."""
    for i in range(a.shape[0]):
        if not 0 <= a[i] < hi:
            return False
    return True


@_jit
def step_events(live, touch, in_contact, steps, bx, by, bvx, bvy, done, timeout_steps, goal,
                ball_out, timeout, collision):
    """The events after one control period, per trial, in place (``FastSim.step``).

    ``collision`` = live and ``touch`` (the robots touch) but not ``in_contact`` before, which
    becomes the live ``touch``; a live trial counts the step in ``steps`` and ends with
    ``goal`` / ``ball_out`` (:func:`sim.rules.ball_event`: the same comparisons) or else
    ``timeout`` (``steps >= timeout_steps``); ``done`` gathers them, and a done trial's ball
    stops. One compiled loop instead of a dozen numpy calls per step
    (``tests/sim/test_fastsim.py`` checks it against the numpy formulation).
    """
    for i in range(live.shape[0]):
        t = touch[i] and live[i]
        collision[i] = t and not in_contact[i]
        in_contact[i] = t
        g = o = tm = False
        if live[i]:
            steps[i] += 1
            g = bx[i] > GOAL_LINE_X_M + BALL_RADIUS_M and abs(by[i]) < GOAL_HALF_WIDTH_M
            o = not g and (abs(bx[i]) > HALF_LENGTH_M + BALL_RADIUS_M
                           or abs(by[i]) > HALF_WIDTH_M + BALL_RADIUS_M)
            tm = not g and not o and steps[i] >= timeout_steps
        goal[i], ball_out[i], timeout[i] = g, o, tm
        if g or o or tm:
            done[i] = True
        if done[i]:
            bvx[i] = 0.0
            bvy[i] = 0.0


@_jit
def keeper_touch(lx, ly, lyaw, kx, ky, kyaw, reach, margin, rects, touch, held):
    """A contact lasts while the bodies stay near: per trial, in place, for the trials
    ``held`` (in contact before) that did not touch in this step, ``touch[i] |=`` (one of
    the learner's ``rects`` is within ``margin`` of the keeper's chassis box,
    :func:`sim.rules.learner_touches_keeper`); centres farther apart than ``reach`` (m)
    cannot be. ``rects``: ``(R, 4)`` body-frame rectangles ``(centre x, centre y, half
    length, half width)``, :data:`sim.rules.CHASSIS_RECT` first, then the pocket guides if
    the learner has them. The separating-axis arithmetic is :func:`sim.rules.rects_touch`'s,
    operation by operation, so the two agree exactly (``tests/sim/test_fastsim.py``).
    """
    bhl, bhw = _HL + margin / 2, _HW + margin / 2
    for i in range(lx.shape[0]):
        if touch[i] or not held[i]:
            continue
        dx, dy = kx[i] - lx[i], ky[i] - ly[i]
        # hypot(dx, dy) >= max(|dx|, |dy|): far pairs skip it (same decisions)
        if abs(dx) >= reach or abs(dy) >= reach or not math.hypot(dx, dy) < reach:
            continue
        ca, sa, cb, sb = math.cos(lyaw[i]), math.sin(lyaw[i]), math.cos(kyaw[i]), math.sin(kyaw[i])
        for r in range(rects.shape[0]):
            if _rect_overlaps_box(lx[i], ly[i], ca, sa, rects[r, 0], rects[r, 1],
                                  rects[r, 2] + margin / 2, rects[r, 3] + margin / 2, kx[i],
                                  ky[i], cb, sb, bhl, bhw):
                touch[i] = True
                break
