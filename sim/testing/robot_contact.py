"""Robot-robot contact of the fast simulator, in numpy: the oracle of the compiled kernel
(:func:`sim.fastsim_kernel.physics_step`), operation by operation, for
:mod:`sim.testing.numpy_physics` (``FastSim(physics="numpy")``); the physics is described
in :mod:`sim.fastsim` ("Robot-robot")."""

from __future__ import annotations

import numpy as np

from sim.rules import (
    BOX_REACH_M,
    CHASSIS_RECT,
    POCKET_REACH_M,
    PUSH_GAP_M,
    clamp_box,
    rects_touch,
)
from spec.field import (
    ROBOT_LENGTH_M,
    ROBOT_WIDTH_M,
)

_HL, _HW = ROBOT_LENGTH_M / 2, ROBOT_WIDTH_M / 2
def push_apart(live, prev, new, kvx, kvy, om, rects, fwd, gyr2, dt):
    """Live robots whose new poses overlap push each other apart, in place: for each of
    the learner's rectangles in turn that overlaps the keeper's box, an impulse at the
    contact point (:func:`contact_point`) along the axis of least overlap
    (:func:`rect_box_depth`) separates them, equal masses, the keeper keeping its heading
    and the learner turning by its yaw inertia; then both are clamped into the walls
    again, and where a wall moved one and they overlap again, both keep their previous
    poses.

    Args:
        live: bool ``(n,)``, the trials that move.
        prev: the poses before the sub-step, ``(lx, ly, lyaw, kx, ky, kyaw)``, ``(n,)`` each.
        new: the sub-step's new poses ``(lx, ly, lyaw, kx, ky)``, updated in place.
        kvx, kvy: the keeper's world velocity over the sub-step (m/s), ``(n,)``.
        om: the learner's turn rate over the sub-step (rad/s), ``(n,)``.
        rects: the learner's rectangles (:data:`sim.rules.CHASSIS_RECT` first, then the
            guides if it has them).
        fwd: how far the learner's footprint reaches past its bumper (m; :func:`clamp_box`).
        gyr2: the learner's yaw inertia per mass (m^2).
        dt: the sub-step (s).

    Returns:
        ``(met, kvx, kvy, om)``: where the bodies met (bool ``(n,)``), and the keeper's
        velocity and the learner's turn rate for the ball contact (as pushed; zero where
        they blocked), new arrays where they changed.
    """
    plx, ply, plyaw, pkx, pky, pkyaw = prev
    nlx, nly, nlyaw, nkx, nky = new
    overlap = np.zeros(len(nlx), dtype=bool)
    dist = np.hypot(nkx - nlx, nky - nly)
    near = np.flatnonzero(live & (dist < (POCKET_REACH_M if len(rects) > 1 else BOX_REACH_M)))
    if not len(near):
        return overlap, kvx, kvy, om
    lx, ly, lyaw, lom = nlx[near], nly[near], nlyaw[near], om[near]
    kx, ky, kyaw = nkx[near], nky[near], pkyaw[near]
    kc, ks = np.cos(kyaw), np.sin(kyaw)
    hit = np.zeros(len(near), dtype=bool)
    for k, (ox, oy, hl, hw) in enumerate(rects):
        depth, nx, ny, axis = rect_box_depth(lx, ly, lyaw, (ox, oy, hl, hw), kx, ky, kyaw)
        m = depth >= 0
        if k == 0:
            m &= dist[near] < BOX_REACH_M
        if not m.any():
            continue
        j = np.flatnonzero(m)
        c, s = np.cos(lyaw[j]), np.sin(lyaw[j])
        rcx, rcy = lx[j] + c * ox - s * oy, ly[j] + s * ox + c * oy
        mine = axis[j] < 2  # a face of the learner's rectangle is the reference
        px, py = contact_point(
            np.where(mine, rcx, kx[j]), np.where(mine, rcy, ky[j]), np.where(mine, c, kc[j]),
            np.where(mine, s, ks[j]), np.where(mine, hl, _HL), np.where(mine, hw, _HW),
            np.where(mine, kx[j], rcx), np.where(mine, ky[j], rcy),
            np.where(mine, kc[j], c), np.where(mine, ks[j], s), np.where(mine, _HL, hl),
            np.where(mine, _HW, hw), np.where(mine, nx[j], -nx[j]),
            np.where(mine, ny[j], -ny[j]))
        arm = (px - lx[j]) * ny[j] - (py - ly[j]) * nx[j]
        h = (depth[j] + PUSH_GAP_M) / (2.0 + arm * arm / gyr2)
        lx[j], ly[j] = lx[j] - h * nx[j], ly[j] - h * ny[j]
        kx[j], ky[j] = kx[j] + h * nx[j], ky[j] + h * ny[j]
        turn = -h * arm / gyr2
        yaw = lyaw[j] + turn
        lyaw[j] = np.where(yaw > np.pi, yaw - 2 * np.pi,
                           np.where(yaw <= -np.pi, yaw + 2 * np.pi, yaw))
        lom[j] = lom[j] + turn / dt
        hit |= m
    if not hit.any():
        return overlap, kvx, kvy, om
    sel = near[hit]
    lx, ly, lyaw, lom, kx, ky, kyaw = (v[hit] for v in (lx, ly, lyaw, lom, kx, ky, kyaw))
    clx, cly = clamp_box(lx, ly, lyaw, fwd)
    ckx, cky = clamp_box(kx, ky, kyaw)
    walled = (clx != lx) | (cly != ly) | (ckx != kx) | (cky != ky)
    stuck = np.zeros(len(sel), dtype=bool)
    for rect in rects:
        stuck |= walled & rects_touch(clx, cly, lyaw, rect, ckx, cky, kyaw, CHASSIS_RECT)
    overlap[sel] = True
    nlx[sel], nly[sel], nlyaw[sel], nkx[sel], nky[sel] = clx, cly, lyaw, ckx, cky
    kvx, kvy, om = kvx.copy(), kvy.copy(), om.copy()
    kvx[sel], kvy[sel] = (ckx - pkx[sel]) / dt, (cky - pky[sel]) / dt
    om[sel] = lom
    blk = sel[stuck]  # a wall holds one of them: they block each other
    nlx[blk], nly[blk], nlyaw[blk] = plx[blk], ply[blk], plyaw[blk]
    nkx[blk], nky[blk] = pkx[blk], pky[blk]
    kvx[blk] = kvy[blk] = om[blk] = 0.0
    return overlap, kvx, kvy, om


def rect_box_depth(ax, ay, ayaw, rect, bx, by, byaw):
    """How deep a rectangle fixed to robot A (``rect`` as :data:`sim.rules.CHASSIS_RECT`)
    reaches into robot B's chassis box along the separating axis of least overlap (arrays):
    ``(depth, nx, ny, axis)``, ``(nx, ny)`` that axis as a unit vector from the rectangle
    towards B, ``axis`` its index (0, 1: the rectangle's x, y; 2, 3: B's); ``depth >= 0``
    exactly where :func:`sim.rules.rects_touch` is true (margin 0). The kernel's
    ``_rect_box_depth``, operation by operation."""
    ox, oy, hl, hw = rect
    ca, sa, cb, sb = np.cos(ayaw), np.sin(ayaw), np.cos(byaw), np.sin(byaw)
    dx, dy = bx - (ax + ca * ox - sa * oy), by - (ay + sa * ox + ca * oy)
    best = np.full(np.shape(dx), np.inf)
    nx, ny = np.zeros_like(best), np.zeros_like(best)
    axis = np.zeros(np.shape(dx), dtype=np.int64)
    for k, (ux, uy) in enumerate(((ca, sa), (-sa, ca), (cb, sb), (-sb, cb))):
        proj = dx * ux + dy * uy
        depth = ((hl * np.abs(ca * ux + sa * uy) + hw * np.abs(-sa * ux + ca * uy))
                 + (_HL * np.abs(cb * ux + sb * uy) + _HW * np.abs(-sb * ux + cb * uy))
                 - np.abs(proj))
        better = depth < best
        sg = np.where(proj >= 0, 1.0, -1.0)
        best, axis = np.where(better, depth, best), np.where(better, k, axis)
        nx, ny = np.where(better, sg * ux, nx), np.where(better, sg * uy, ny)
    return best, nx, ny, axis


def face(px, py, c, s, hl, hw, mx, my):
    """The kernel's ``_face`` (arrays): the face of a rectangle whose outward normal is
    nearest ``(mx, my)``, as ``(centre x, centre y, tangent x, tangent y, half length)``."""
    along_x, along_y = c * mx + s * my, -s * mx + c * my
    on_x = np.abs(along_x) >= np.abs(along_y)
    sx, sy = np.where(along_x >= 0, 1.0, -1.0), np.where(along_y >= 0, 1.0, -1.0)
    return (np.where(on_x, px + sx * hl * c, px - sy * hw * s),
            np.where(on_x, py + sx * hl * s, py + sy * hw * c),
            np.where(on_x, -s, c), np.where(on_x, c, s), np.where(on_x, hw, hl))


def contact_point(rx, ry, rc, rs, rhl, rhw, ix, iy, ic, is_, ihl, ihw, nx, ny):
    """The kernel's ``_contact_point`` (arrays): where an incident rectangle presses into a
    reference one along the reference face normal ``(nx, ny)``."""
    fx, fy, tx, ty, fe = face(rx, ry, rc, rs, rhl, rhw, nx, ny)
    gx, gy, ux, uy, ge = face(ix, iy, ic, is_, ihl, ihw, -nx, -ny)
    ax, ay, bx, by = gx - ge * ux, gy - ge * uy, gx + ge * ux, gy + ge * uy
    ta, tb = (ax - fx) * tx + (ay - fy) * ty, (bx - fx) * tx + (by - fy) * ty
    span = np.where(ta != tb, tb - ta, 1.0)
    sa, sb = (-fe - ta) / span, (fe - ta) / span
    lo = np.where(ta != tb, np.maximum(0.0, np.minimum(sa, sb)), 0.0)
    hi = np.where(ta != tb, np.minimum(1.0, np.maximum(sa, sb)), 1.0)
    apart = lo > hi  # the faces do not overlap along the tangent: the nearer end
    end = np.where(np.abs(ta) <= np.abs(tb), 0.0, 1.0)
    lo, hi = np.where(apart, end, lo), np.where(apart, end, hi)
    px, py = ax + lo * (bx - ax), ay + lo * (by - ay)
    qx, qy = ax + hi * (bx - ax), ay + hi * (by - ay)
    dp = -((px - fx) * nx + (py - fy) * ny)  # depth past the reference face
    dq = -((qx - fx) * nx + (qy - fy) * ny)
    both = (dp > 0) & (dq > 0)
    w = np.where(both, dp + dq, 1.0)
    deeper = dp >= dq
    return (np.where(both, (dp * px + dq * qx) / w, np.where(deeper, px, qx)),
            np.where(both, (dp * py + dq * qy) / w, np.where(deeper, py, qy)))
