"""The fast simulator's physics in numpy: the oracle of the compiled kernel
(:func:`sim.fastsim_kernel.physics_step`), operation by operation, in the same order and with
the same formulas; the physics is described in :mod:`sim.fastsim`. Only the tests use it:
importing this module registers it as ``FastSim(physics="numpy")``
(:data:`sim.fastsim.PHYSICS`).
"""

from __future__ import annotations

import numpy as np

from sim.fastsim import (
    _MOD_SPEED,
    _MOD_STEER,
    _R,
    BALL_ROLL_DECEL_MPS2,
    BUMPER_GRIP,
    BUMPER_RESTITUTION,
    KEEPER_RESTITUTION,
    PHYSICS,
    WALL_RESTITUTION,
)
from sim.keeper import keeper_velocity
from sim.rules import CHASSIS_RECT, clamp_box
from sim.testing.robot_contact import push_apart
from spec.field import (
    GOAL_HALF_WIDTH_M,
    GOAL_LINE_X_M,
    HALF_LENGTH_M,
    HALF_WIDTH_M,
    STEER_RATE_RPS,
)
from spec.kinematics import modules_to_twist


def substep(sim, a, live) -> np.ndarray:
    """One physics sub-step; returns where the robots' bodies met."""
    dt = sim._dt
    # Steering slews toward the action's angles; twist from the sub-step's mean steering.
    rdt = STEER_RATE_RPS * dt
    move = np.clip(_MOD_STEER[a] - sim.steer, -rdt, rdt)
    move[~live] = 0.0
    end = sim.steer + move
    mean = end - move * np.abs(move) / (2 * rdt)
    sim.steer = end
    vx, vy, om = modules_to_twist(_MOD_SPEED[a], mean)
    om = np.where(live, om, 0.0)
    dth = om * dt
    small = np.abs(dth) < 1e-9
    safe = np.where(small, 1.0, dth)
    sa = np.where(small, 1.0 - dth ** 2 / 6, np.sin(safe) / safe)
    ca = np.where(small, dth / 2, (1 - np.cos(safe)) / safe)
    dxb, dyb = (vx * sa - vy * ca) * dt, (vx * ca + vy * sa) * dt
    c, s = np.cos(sim.lyaw), np.sin(sim.lyaw)
    nlx = np.where(live, sim.lx + c * dxb - s * dyb, sim.lx)
    nly = np.where(live, sim.ly + s * dxb + c * dyb, sim.ly)
    nlyaw = sim.lyaw + dth
    nlyaw = np.where(nlyaw > np.pi, nlyaw - 2 * np.pi,
                     np.where(nlyaw <= -np.pi, nlyaw + 2 * np.pi, nlyaw))
    nlx, nly = clamp_box(nlx, nly, nlyaw, sim._fwd)
    kvx, kvy = _keeper_motion(sim, live, rdt)
    nkx, nky = clamp_box(sim.kx + kvx * dt, sim.ky + kvy * dt, sim.kyaw)
    overlap, kvx, kvy, lom = push_apart(
        live, (sim.lx, sim.ly, sim.lyaw, sim.kx, sim.ky, sim.kyaw),
        (nlx, nly, nlyaw, nkx, nky), kvx, kvy, om, sim._learner_rects, sim._fwd,
        sim._gyr2, dt)
    # Learner's actual velocity over the sub-step (after clamping and pushing).
    lvx, lvy = (nlx - sim.lx) / dt, (nly - sim.ly) / dt
    sim.lx, sim.ly, sim.lyaw = nlx, nly, nlyaw
    sim.kx, sim.ky = nkx, nky
    _ball_motion(sim, live, dt)
    for k, rect in enumerate(sim._learner_rects):  # chassis (bumper), then the guides
        _ball_box(sim, sim.lx, sim.ly, sim.lyaw, lvx, lvy, lom, BUMPER_RESTITUTION,
                       BUMPER_GRIP if k == 0 else 0.0, rect)
    _ball_box(sim, sim.kx, sim.ky, sim.kyaw, kvx, kvy, np.zeros(sim.n),
                   KEEPER_RESTITUTION, 0.0, CHASSIS_RECT)
    _ball_walls(sim)
    _unpin_learner(sim)
    return overlap

def _keeper_motion(sim, live, rdt):
    """The keeper's world velocity over the sub-step (its steering slewed), ``(n,)`` x 2."""
    moving = live & (sim.keeper_speed > 0)
    kvx, kvy = keeper_velocity(sim.kx, sim.ky, sim.bx, sim.by, sim.keeper_speed,
                               sim._keeper_rule)
    c, s = np.cos(sim.kyaw), np.sin(sim.kyaw)
    vx, vy = c * kvx + s * kvy, -s * kvx + c * kvy  # body frame
    speed = np.where(moving, np.hypot(vx, vy), 0.0)
    ang = np.arctan2(vy, vx)
    flip = np.abs(ang) > np.pi / 2 + 1e-12
    ang = np.where(flip, ang - np.sign(ang) * np.pi, ang)
    speed = np.where(flip, -speed, speed)
    sim._keeper_target = np.where(speed != 0, ang, sim._keeper_target)
    move = np.where(live, np.clip(sim._keeper_target - sim.keeper_steer, -rdt, rdt), 0.0)
    end = sim.keeper_steer + move
    mean = end - move * np.abs(move) / (2 * rdt)
    sim.keeper_steer = end
    vx, vy = speed * np.cos(mean), speed * np.sin(mean)
    return c * vx - s * vy, s * vx + c * vy

def _unpin_learner(sim) -> None:
    """A ball the walls pushed back into the learner's chassis (or a pocket guide) is
    pinned between them: the learner gives way (moved back out of the ball along the
    contact normal; chassis first, then each guide), as a pinned ball stops the robot in
    the pybullet world. Without this the bumper squeezed the ball through the wall (a
    spurious "ball out")."""
    c_all, s_all = np.cos(sim.lyaw), np.sin(sim.lyaw)
    for ox, oy, hl, hw in sim._learner_rects:
        dx = sim.bx - (sim.lx + c_all * ox - s_all * oy)
        dy = sim.by - (sim.ly + s_all * ox + c_all * oy)
        near = np.flatnonzero(dx * dx + dy * dy < (np.hypot(hl, hw) + _R) ** 2)
        if not len(near):
            continue
        c, s = c_all[near], s_all[near]
        lx, ly = c * dx[near] + s * dy[near], -s * dx[near] + c * dy[near]
        ex, ey = lx - np.clip(lx, -hl, hl), ly - np.clip(ly, -hw, hw)
        d = np.hypot(ex, ey)
        hit = (d < _R - 1e-9) & (d > 1e-9)
        if not hit.any():
            continue
        i, c, s, ex, ey, d = near[hit], c[hit], s[hit], ex[hit], ey[hit], d[hit]
        push = (_R - d) / d  # body-frame push of the ball, applied to the learner reversed
        sim.lx[i] -= (c * ex - s * ey) * push
        sim.ly[i] -= (s * ex + c * ey) * push

def _ball_motion(sim, live, dt) -> None:
    sp = np.hypot(sim.bvx, sim.bvy)
    scale = np.where(sp > 1e-12, np.maximum(sp - BALL_ROLL_DECEL_MPS2 * dt, 0.0)
                     / np.maximum(sp, 1e-12), 0.0)
    scale = np.where(live, scale, 0.0)
    sim.bvx *= scale
    sim.bvy *= scale
    sim.bx += sim.bvx * dt
    sim.by += sim.bvy * dt

def _ball_box(sim, rx, ry, ryaw, rvx, rvy, rom, restitution, grip, rect) -> None:
    """Ball against a rectangle fixed to a robot (``rect``: centre x, y, half length,
    width in its frame, as :data:`sim.rules.CHASSIS_RECT`) moving with the robot's rigid
    twist ``(rvx, rvy, rom)`` (world frame)."""
    ox, oy, hl, hw = rect
    c_all, s_all = np.cos(ryaw), np.sin(ryaw)
    dx = sim.bx - (rx + c_all * ox - s_all * oy)
    dy = sim.by - (ry + s_all * ox + c_all * oy)
    near = np.flatnonzero(dx * dx + dy * dy < (np.hypot(hl, hw) + _R) ** 2)
    if not len(near):
        return
    c, s = c_all[near], s_all[near]
    dxn, dyn = dx[near], dy[near]
    lx, ly = c * dxn + s * dyn, -s * dxn + c * dyn
    qx, qy = np.clip(lx, -hl, hl), np.clip(ly, -hw, hw)
    ex, ey = lx - qx, ly - qy
    d = np.hypot(ex, ey)
    hit = d < _R - 1e-9  # as the kernel's _TOUCH_TOL_M: exact touching is no contact
    if not hit.any():
        return
    sel = np.flatnonzero(hit)
    i = near[sel]
    c, s, lx, ly, qx, qy, ex, ey, d = (v[sel] for v in (c, s, lx, ly, qx, qy, ex, ey, d))
    inside = d < 1e-9
    if inside.any():  # centre inside the box: leave through the nearest face
        pen = np.stack([hl - lx, hl + lx, hw - ly, hw + ly], -1)
        face = np.argmin(pen, -1)
        fx = np.array([1.0, -1.0, 0.0, 0.0])[face]
        fy = np.array([0.0, 0.0, 1.0, -1.0])[face]
        qx = np.where(inside, np.where(fx != 0, fx * hl, lx), qx)
        qy = np.where(inside, np.where(fy != 0, fy * hw, ly), qy)
        ex, ey, d = np.where(inside, fx, ex), np.where(inside, fy, ey), np.where(inside, 1, d)
    nbx, nby = ex / d, ey / d
    # World normal, new ball position r from the contact point q.
    nx, ny = c * nbx - s * nby, s * nbx + c * nby
    px, py = ox + qx, oy + qy  # the contact point in the robot frame
    qwx, qwy = c * px - s * py, s * px + c * py
    sim.bx[i] = rx[i] + qwx + nx * _R
    sim.by[i] = ry[i] + qwy + ny * _R
    vcx = rvx[i] - rom[i] * qwy
    vcy = rvy[i] + rom[i] * qwx
    relx, rely = sim.bvx[i] - vcx, sim.bvy[i] - vcy
    vn = relx * nx + rely * ny
    tx, ty = relx - vn * nx, rely - vn * ny
    vn_new = np.where(vn < 0, -restitution * vn, vn)
    keep_t = np.where(vn < 0, 1.0 - grip, 1.0)
    sim.bvx[i] = vcx + vn_new * nx + keep_t * tx
    sim.bvy[i] = vcy + vn_new * ny + keep_t * ty

def _ball_walls(sim) -> None:
    lo_x, hi_x, hi_y = -HALF_LENGTH_M + _R, HALF_LENGTH_M - _R, HALF_WIDTH_M - _R
    e = WALL_RESTITUTION
    m = sim.bx < lo_x
    sim.bx = np.where(m, 2 * lo_x - sim.bx, sim.bx)
    sim.bvx = np.where(m, -e * sim.bvx, sim.bvx)
    # The far wall, except the goal mouth.
    m = (sim.bx > hi_x) & (np.abs(sim.by) >= GOAL_HALF_WIDTH_M) & (sim.bx < GOAL_LINE_X_M)
    sim.bx = np.where(m, 2 * hi_x - sim.bx, sim.bx)
    sim.bvx = np.where(m, -e * np.abs(sim.bvx), sim.bvx)
    for sign in (1.0, -1.0):
        m = sign * sim.by > hi_y
        sim.by = np.where(m, sign * 2 * hi_y - sim.by, sim.by)
        sim.bvy = np.where(m, -e * sim.bvy, sim.bvy)
    # Goal posts (vertical edges of the mouth), as points.
    for py in (GOAL_HALF_WIDTH_M, -GOAL_HALF_WIDTH_M):
        dx, dy = sim.bx - GOAL_LINE_X_M, sim.by - py
        d = np.hypot(dx, dy)
        m = np.flatnonzero(d < _R)
        if len(m):
            nx, ny = dx[m] / np.maximum(d[m], 1e-9), dy[m] / np.maximum(d[m], 1e-9)
            sim.bx[m] = GOAL_LINE_X_M + nx * _R
            sim.by[m] = py + ny * _R
            vn = sim.bvx[m] * nx + sim.bvy[m] * ny
            dv = np.where(vn < 0, -(1 + e) * vn, 0.0)
            sim.bvx[m] += dv * nx
            sim.bvy[m] += dv * ny


PHYSICS["numpy"] = substep
