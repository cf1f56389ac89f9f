"""Trial rules shared by the pybullet world and the fast simulator: start poses and events.

Everything is vectorised over trials and seeded through a ``numpy.random.Generator``, so one
seed gives the same starts in both simulators.

Events (checked after every control period, in this order of precedence):
    * ``goal``: the ball's centre is behind the goal line by more than its radius, inside
      the mouth.
    * ``ball_out``: the ball's centre left the field elsewhere (only by tunnelling; the walls
      keep it in).
    * ``collision``: the robots' bodies touch: the learner's chassis box or one of its
      pocket guides meets the keeper's chassis box (the robots' bodies are these boxes; the
      wheels sit inside them). The guides count: head-on they meet the keeper first, so a
      chassis-only test would never see a head-on collision. Counted once per contact, on
      entering it; a contact lasts while the bodies stay within :data:`CONTACT_MARGIN_M`
      of each other (:func:`learner_touches_keeper`), so that robots resting against each
      other, or pushing and sliding, make one contact, but a pass that does not touch is
      none. It does not end the trial.
    * ``timeout``: :data:`~spec.field.TRIAL_TIMEOUT_S` elapsed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from sim.keeper import GUARD_X_MAX_M, KEEPER_YAW_RAD
from spec.field import (
    BALL_RADIUS_M,
    GOAL_HALF_WIDTH_M,
    GOAL_LINE_X_M,
    HALF_LENGTH_M,
    HALF_WIDTH_M,
    POCKET_GUIDE_LENGTH_M,
    POCKET_GUIDE_THICKNESS_M,
    ROBOT_LENGTH_M,
    ROBOT_WIDTH_M,
)
from spec.numba_jit import jit

#: A contact, once the bodies touched, lasts while they are within this distance (m); also
#: the clearance of the starts (:func:`start_is_clear`).
CONTACT_MARGIN_M = 0.01
#: At full difficulty the learner starts anywhere in the half-plane behind the ball (seen
#: from the goal): its bearing from the ball is within +-90 degrees of "straight behind".
#: (Up to +-135 degrees, i.e. between the ball and the goal, even a hand-written feature
#: controller scored only 25-35 %; see experiments/learner/NOTEBOOK.md.)
START_BEARING_SPREAD_RAD = np.pi / 2
#: A robot's chassis box in its body frame: ``(centre x, centre y, half length, half width)``
#: (m). The keeper is this box alone; the learner also has :data:`POCKET_GUIDES`.
CHASSIS_RECT = (0.0, 0.0, ROBOT_LENGTH_M / 2, ROBOT_WIDTH_M / 2)
#: The learner's two ball-pocket guides (left, right) as :data:`CHASSIS_RECT`: from the front
#: bumper face ``POCKET_GUIDE_LENGTH_M`` forward, ``POCKET_GUIDE_THICKNESS_M`` thick, flush with
#: the chassis sides. They hold a ball in front of the bumper while the learner turns.
POCKET_GUIDES = tuple(
    (ROBOT_LENGTH_M / 2 + POCKET_GUIDE_LENGTH_M / 2,
     side * (ROBOT_WIDTH_M / 2 - POCKET_GUIDE_THICKNESS_M / 2),
     POCKET_GUIDE_LENGTH_M / 2, POCKET_GUIDE_THICKNESS_M / 2) for side in (1.0, -1.0))
EVENT_NONE, EVENT_GOAL, EVENT_BALL_OUT, EVENT_TIMEOUT = 0, 1, 2, 3
EVENT_NAMES = {EVENT_NONE: "none", EVENT_GOAL: "goal", EVENT_BALL_OUT: "ball_out",
               EVENT_TIMEOUT: "timeout"}


@dataclass(frozen=True, slots=True)
class Starts:
    """Start poses of a batch of trials; every field has shape (n,)."""

    learner_x: np.ndarray
    learner_y: np.ndarray
    learner_yaw: np.ndarray
    ball_x: np.ndarray
    ball_y: np.ndarray
    keeper_x: np.ndarray
    keeper_y: np.ndarray
    keeper_yaw: np.ndarray

    def __len__(self) -> int:
        return len(self.learner_x)

    def row(self, i: int) -> dict[str, float]:
        return {k: float(getattr(self, k)[i]) for k in self.__dataclass_fields__}


def sample_starts(rng: np.random.Generator, n: int, difficulty: float = 1.0,
                  pocket: bool = False) -> Starts:
    """Seeded random starts.

    ``difficulty = 1`` is the full start distribution: the ball anywhere in a central region of
    the field (x from 1 m to 4 m before the goal line, |y| <= 1.5 m), the learner 0.35-1.5 m
    from the ball, on the side of the ball away from the goal (bearing within
    :data:`START_BEARING_SPREAD_RAD` of straight behind it), facing the ball within +-60
    degrees, the keeper on its guard line anywhere along the goal mouth. Smaller
    ``difficulty`` (Learning from Easy Missions) puts the ball nearer the goal and the learner
    behind it, aligned with the goal.

    Clipping the learner to the field can put it onto the ball or the keeper near a wall
    (about 1 % of draws); such rows fail :func:`start_is_clear` and are drawn again from the
    same generator, so the result stays a function of the generator's state. ``pocket``: the
    learner carries its pocket guides (they must be clear too; see :func:`start_is_clear`).
    The random numbers are numpy's; the arithmetic is compiled (:mod:`sim.starts_kernel`),
    equal bit for bit to :func:`_draw_starts` and :func:`start_is_clear`, its references.
    """
    if not 0.0 <= difficulty <= 1.0:
        raise ValueError(f"difficulty must be in [0, 1], got {difficulty}")
    s = _draw_starts_compiled(rng, int(n), float(difficulty))
    bad = np.flatnonzero(~_clear_compiled(s, pocket))
    for _ in range(_MAX_REDRAWS):
        if not len(bad):
            return s
        r = _draw_starts_compiled(rng, len(bad), float(difficulty))
        for f in Starts.__dataclass_fields__:
            getattr(s, f)[bad] = getattr(r, f)
        bad = bad[~_clear_compiled(r, pocket)]
    raise RuntimeError(f"no clear start found for {len(bad)} rows after {_MAX_REDRAWS} "
                       f"redraws (difficulty {difficulty}); the start region is blocked")


_MAX_REDRAWS = 100  #: redraw rounds before giving up (a clear start is ~99 % likely per draw)


def start_is_clear(s: Starts, pocket: bool = False) -> np.ndarray:
    """Bool ``(n,)``: the ball is more than :data:`CONTACT_MARGIN_M` from the learner's chassis
    (and, with ``pocket``, its pocket guides), and the learner does not touch the keeper (the
    two simulators resolve a start interpenetration differently: pybullet ejects the ball at
    metres per second). Without the pocket the starts are the flat-bumper world's as they
    always were (at the easiest starts the guides would reject most draws: the learner
    starts 0.35-0.45 m from the ball)."""
    dx, dy = s.ball_x - s.learner_x, s.ball_y - s.learner_y
    c, sn = np.cos(s.learner_yaw), np.sin(s.learner_yaw)
    bx, by = c * dx + sn * dy, -sn * dx + c * dy
    clear = ~learner_touches_keeper(s.learner_x, s.learner_y, s.learner_yaw, s.keeper_x,
                                    s.keeper_y, s.keeper_yaw, pocket=pocket)
    for ox, oy, hl, hw in (CHASSIS_RECT, *(POCKET_GUIDES if pocket else ())):
        px, py = bx - ox, by - oy
        gap = np.hypot(px - np.clip(px, -hl, hl), py - np.clip(py, -hw, hw)) - BALL_RADIUS_M
        clear &= gap > CONTACT_MARGIN_M
    return clear


def _draw_starts(rng: np.random.Generator, n: int, d: float) -> Starts:
    """One unchecked draw of :func:`sample_starts` (the numpy reference of
    :func:`_draw_starts_compiled`)."""
    # Ball: x from near the goal (easy) to the whole central region (hard).
    ball_x = rng.uniform(GOAL_LINE_X_M - 1.0 - 3.0 * d, GOAL_LINE_X_M - 0.9, n)
    ball_y = rng.uniform(-1.0, 1.0, n) * (0.3 + 1.2 * d)
    # Learner: behind the ball on the line from the goal centre (easy), anywhere around (hard).
    to_goal = np.arctan2(0.0 - ball_y, GOAL_LINE_X_M - ball_x)
    spread = START_BEARING_SPREAD_RAD * d  # direction ball -> learner, relative to "behind"
    back = to_goal + np.pi + rng.uniform(-spread, spread, n)
    dist = rng.uniform(0.35, 0.45 + 1.05 * d, n)
    learner_x = np.clip(ball_x + dist * np.cos(back), -HALF_LENGTH_M + 0.35, HALF_LENGTH_M - 0.35)
    learner_y = np.clip(ball_y + dist * np.sin(back), -HALF_WIDTH_M + 0.35, HALF_WIDTH_M - 0.35)
    face = np.arctan2(ball_y - learner_y, ball_x - learner_x)
    learner_yaw = face + rng.uniform(-1.0, 1.0, n) * (0.15 + (np.pi / 3 - 0.15) * d)
    keeper_x = np.full(n, GUARD_X_MAX_M)
    keeper_y = rng.uniform(-GOAL_HALF_WIDTH_M, GOAL_HALF_WIDTH_M, n)
    keeper_yaw = np.full(n, KEEPER_YAW_RAD)
    return Starts(learner_x, learner_y, np.angle(np.exp(1j * learner_yaw)), ball_x, ball_y,
                  keeper_x, keeper_y, keeper_yaw)


#: the learner's rectangles without and with the pocket guides (chassis first), (R, 4)
_LEARNER_RECTS = np.array((CHASSIS_RECT, *POCKET_GUIDES), dtype=float)


def _draw_starts_compiled(rng: np.random.Generator, n: int, d: float) -> Starts:
    """:func:`_draw_starts` with the same random numbers and the geometry in
    :func:`sim.starts_kernel.start_geometry`: equal bit for bit, several times cheaper for
    the few rows a training step restarts (measured: 38 -> 12 us for 3 rows). Its six
    ``rng.uniform(low, high, n)`` calls are one ``rng.random(6 n)``: numpy's uniform is
    ``low + (high - low) * random()``, one double of the stream per value, so the stream and
    the values are the same."""
    from sim.starts_kernel import start_geometry

    spread = START_BEARING_SPREAD_RAD * d
    lows = np.array([GOAL_LINE_X_M - 1.0 - 3.0 * d, -1.0, -spread, 0.35, -1.0,
                     -GOAL_HALF_WIDTH_M])
    highs = (GOAL_LINE_X_M - 0.9, 1.0, spread, 0.45 + 1.05 * d, 1.0, GOAL_HALF_WIDTH_M)
    spans = np.array([hi - lo for hi, lo in zip(highs, lows.tolist())])
    out = np.empty((8, n))
    out[5], out[7] = GUARD_X_MAX_M, KEEPER_YAW_RAD
    start_geometry(rng.random(6 * n), lows, spans, 0.3 + 1.2 * d,
                   0.15 + (np.pi / 3 - 0.15) * d, GOAL_LINE_X_M, -HALF_LENGTH_M + 0.35,
                   HALF_LENGTH_M - 0.35, -HALF_WIDTH_M + 0.35, HALF_WIDTH_M - 0.35, out)
    return Starts(*out)


def _clear_compiled(s: Starts, pocket: bool) -> np.ndarray:
    """:func:`start_is_clear` by :func:`sim.starts_kernel.starts_clear` (equal bit for bit)."""
    from sim.starts_kernel import starts_clear

    clear = np.empty(len(s), dtype=bool)
    starts_clear(s.learner_x, s.learner_y, s.learner_yaw, s.ball_x, s.ball_y, s.keeper_x,
                 s.keeper_y, s.keeper_yaw, _LEARNER_RECTS, 3 if pocket else 1,
                 CONTACT_MARGIN_M, BALL_RADIUS_M, clear)
    return clear


def ball_event(ball_x, ball_y):
    """Per-trial ball event: EVENT_GOAL, EVENT_BALL_OUT or EVENT_NONE (arrays ok)."""
    ball_x, ball_y = np.asarray(ball_x, float), np.asarray(ball_y, float)
    goal = (ball_x > GOAL_LINE_X_M + BALL_RADIUS_M) & (np.abs(ball_y) < GOAL_HALF_WIDTH_M)
    out = ~goal & ((np.abs(ball_x) > HALF_LENGTH_M + BALL_RADIUS_M) |
                   (np.abs(ball_y) > HALF_WIDTH_M + BALL_RADIUS_M))
    return np.where(goal, EVENT_GOAL, np.where(out, EVENT_BALL_OUT, EVENT_NONE))


def _box_axes(yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    return (c, s), (-s, c)


def boxes_touch(ax, ay, ayaw, bx, by, byaw, margin: float = CONTACT_MARGIN_M):
    """Whether two robots' chassis rectangles overlap (separating-axis test, arrays ok)."""
    hl, hw = ROBOT_LENGTH_M / 2 + margin / 2, ROBOT_WIDTH_M / 2 + margin / 2
    dx, dy = np.asarray(bx, float) - ax, np.asarray(by, float) - ay
    axes_a, axes_b = _box_axes(np.asarray(ayaw, float)), _box_axes(np.asarray(byaw, float))
    touching = np.ones(np.broadcast(dx, dy).shape, dtype=bool)
    for ux, uy in (*axes_a, *axes_b):
        dist = np.abs(dx * ux + dy * uy)
        ra = hl * np.abs(axes_a[0][0] * ux + axes_a[0][1] * uy) + hw * np.abs(
            axes_a[1][0] * ux + axes_a[1][1] * uy)
        rb = hl * np.abs(axes_b[0][0] * ux + axes_b[0][1] * uy) + hw * np.abs(
            axes_b[1][0] * ux + axes_b[1][1] * uy)
        touching &= dist <= ra + rb
    return touching


def rects_touch(ax, ay, ayaw, rect_a, bx, by, byaw, rect_b, margin: float = 0.0):
    """Whether a rectangle fixed to robot A touches one fixed to robot B (separating axes,
    arrays ok).

    Args:
        ax, ay, ayaw, bx, by, byaw: the robots' poses (m, rad), arrays of one shape or scalars.
        rect_a, rect_b: ``(centre x, centre y, half length, half width)`` in each robot's body
            frame (m), as :data:`CHASSIS_RECT` and :data:`POCKET_GUIDES`.
        margin: grow both rectangles by ``margin / 2`` on every side (m).

    Returns:
        Bool array of the poses' broadcast shape. With two :data:`CHASSIS_RECT` it is
        :func:`boxes_touch`.
    """
    ayaw, byaw = np.asarray(ayaw, float), np.asarray(byaw, float)
    ca, sa, cb, sb = np.cos(ayaw), np.sin(ayaw), np.cos(byaw), np.sin(byaw)
    (aox, aoy, ahl, ahw), (box, boy, bhl, bhw) = rect_a, rect_b
    ahl, ahw, bhl, bhw = ahl + margin / 2, ahw + margin / 2, bhl + margin / 2, bhw + margin / 2
    dx = (np.asarray(bx, float) + cb * box - sb * boy) - (np.asarray(ax, float) + ca * aox
                                                          - sa * aoy)
    dy = (np.asarray(by, float) + sb * box + cb * boy) - (np.asarray(ay, float) + sa * aox
                                                          + ca * aoy)
    touching = np.ones(np.broadcast(dx, dy).shape, dtype=bool)
    for ux, uy in ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb)):
        ra = ahl * np.abs(ca * ux + sa * uy) + ahw * np.abs(-sa * ux + ca * uy)
        rb = bhl * np.abs(cb * ux + sb * uy) + bhw * np.abs(-sb * ux + cb * uy)
        touching &= np.abs(dx * ux + dy * uy) <= ra + rb
    return touching


def learner_touches_keeper(lx, ly, lyaw, kx, ky, kyaw, pocket: bool = True,
                           margin: float = CONTACT_MARGIN_M):
    """The learner's chassis box (or, with ``pocket``, one of its :data:`POCKET_GUIDES`)
    is within ``margin`` of the keeper's chassis box (arrays ok; poses in m, rad): where a
    contact lasts, and where a start is not clear. Bool array of the poses' broadcast
    shape."""
    touch = boxes_touch(lx, ly, lyaw, kx, ky, kyaw, margin=margin)
    for rect in POCKET_GUIDES if pocket else ():
        touch = touch | rects_touch(lx, ly, lyaw, rect, kx, ky, kyaw, CHASSIS_RECT,
                                    margin=margin)
    return touch


# --- robot footprints: the walls and contact reaches (the fast simulator's kernel and its
# numpy oracle share these definitions) ------------------------------------------------------
_HL, _HW = ROBOT_LENGTH_M / 2, ROBOT_WIDTH_M / 2
#: centre distance beyond which two chassis boxes cannot touch (within the margin)
BOX_REACH_M = 2 * math.hypot(_HL, _HW) + CONTACT_MARGIN_M
#: learner-keeper centre distance beyond which a pocket guide cannot touch the keeper's box
POCKET_REACH_M = (math.hypot(_HL + POCKET_GUIDE_LENGTH_M, _HW) + math.hypot(_HL, _HW)
                  + CONTACT_MARGIN_M)
#: robots pushed apart end this far apart (m): then they no longer overlap whatever the
#: rounding (which differs between the kernel and the numpy oracle)
PUSH_GAP_M = 1e-6


@numba.njit(inline="always")
def clamp_footprint(x: float, y: float, c: float, s: float, fwd: float) -> tuple[float, float]:
    """Clamp a robot's centre (heading cosine, sine ``c, s``) so that its footprint stays
    inside the field walls: the chassis box, reaching ``fwd`` (m) further forward (the pocket
    guides; 0: none). Scalars; compiled, and inlined into the fast simulator's kernel.

    Returns:
        the clamped ``(x, y)``, m.
    """
    ac, as_ = abs(c), abs(s)
    hl = _HL + fwd / 2
    ex, ey = hl * ac + _HW * as_, hl * as_ + _HW * ac
    ox, oy = c * (fwd / 2), s * (fwd / 2)  # footprint centre from the robot centre
    return (min(max(x, -HALF_LENGTH_M + ex - ox), HALF_LENGTH_M - ex - ox),
            min(max(y, -HALF_WIDTH_M + ey - oy), HALF_WIDTH_M - ey - oy))


@jit
def _clamp_footprints(x, y, c, s, fwd, out_x, out_y):
    for i in range(x.shape[0]):
        out_x[i], out_y[i] = clamp_footprint(x[i], y[i], c[i], s[i], fwd)


def clamp_box(x, y, yaw, fwd: float = 0.0):
    """:func:`clamp_footprint` over arrays of robots (heading ``yaw``, rad).

    Returns:
        the clamped ``(x, y)``, m, broadcast over the inputs.
    """
    x, y, yaw = np.broadcast_arrays(*(np.asarray(v, float) for v in (x, y, yaw)))
    shape = x.shape
    out_x, out_y = np.empty(x.size), np.empty(x.size)
    _clamp_footprints(np.ascontiguousarray(x).ravel(), np.ascontiguousarray(y).ravel(),
                      np.cos(yaw).ravel(), np.sin(yaw).ravel(), float(fwd), out_x, out_y)
    return out_x.reshape(shape), out_y.reshape(shape)
