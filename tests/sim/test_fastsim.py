import numpy as np
import pytest

from sim.fastsim import BALL_ROLL_DECEL_MPS2, BUMPER_RESTITUTION, SUBSTEPS, TIMEOUT_STEPS, FastSim
from sim.projection import project_features
from sim.rules import POCKET_GUIDES, sample_starts, start_is_clear
from spec.field import (
    BALL_RADIUS_M,
    CONTROL_PERIOD_S,
    POCKET_GUIDE_LENGTH_M,
    ROBOT_LENGTH_M,
    ROBOT_WIDTH_M,
    STEER_RATE_RPS,
)
from spec.kinematics import ACTION_BY_NAME, ACTION_PHI, ACTION_V, action_to_modules, twist_of_action

HL, HW = ROBOT_LENGTH_M / 2, ROBOT_WIDTH_M / 2
FAR_KEEPER = (2.7, -1.6, np.pi)
FORWARD, STOP = ACTION_BY_NAME["forward"].index, ACTION_BY_NAME["stop"].index
BACKWARD = ACTION_BY_NAME["backward"].index


def ball_in_body_frame(s, i=0):
    """Ball centre in trial ``i``'s learner frame, (x forward, y left)."""
    dx, dy = s.bx[i] - s.lx[i], s.by[i] - s.ly[i]
    c, sn = np.cos(s.lyaw[i]), np.sin(s.lyaw[i])
    return c * dx + sn * dy, -sn * dx + c * dy


def guide_gap(s):
    """Per trial: distance from the ball's surface to the nearer pocket guide (m)."""
    dx, dy = s.bx - s.lx, s.by - s.ly
    c, sn = np.cos(s.lyaw), np.sin(s.lyaw)
    bx, by = c * dx + sn * dy, -sn * dx + c * dy
    gaps = [np.hypot(bx - ox - np.clip(bx - ox, -hl, hl), by - oy - np.clip(by - oy, -hw, hw))
            for ox, oy, hl, hw in POCKET_GUIDES]
    return np.minimum(*gaps) - BALL_RADIUS_M


def test_forward_push_carries_ball_straight_ahead_into_goal():
    s = FastSim(1, seed=0)
    s.place(0, learner=(0.0, 0.0, 0.0), ball=(0.4, 0.0), keeper=(2.7, 1.6, np.pi))
    goal = False
    for _ in range(80):
        r = s.step(np.array([1]))
        goal |= bool(r.goal[0])
        if r.done[0]:
            break
    assert goal
    assert abs(s.by[0]) < 0.05   # the flat bumper pushed it along the heading


def test_learner_pushes_a_standing_keeper_with_one_collision_event():
    s = FastSim(1, seed=0)
    s.place(0, learner=(1.5, 0.0, 0.0), ball=(-2.0, 1.5), keeper=(2.1, 0.0, np.pi))
    events = [bool(s.step(np.array([FORWARD])).collision[0]) for _ in range(12)]
    assert sum(events) == 1
    # 0.2 m apart, 0.6 m of drive: equal masses, so after the first 0.2 m both go on at half
    # the learner's speed (as in pybullet), heading unchanged (a centred push), touching.
    assert s.kx[0] == pytest.approx(2.3, abs=0.005)
    assert s.lx[0] == pytest.approx(1.9, abs=0.005) and s.lyaw[0] == pytest.approx(0.0)
    assert s.ky[0] == pytest.approx(0.0) and s.ly[0] == pytest.approx(0.0)


def test_contact_lasts_while_the_robots_stay_within_the_margin():
    s = FastSim(1, seed=0)
    s.place(0, learner=(1.5, 0.0, 0.0), ball=(-2.0, 1.5), keeper=(2.0, 0.0, np.pi))
    plan = [FORWARD] * 5 + [STOP] * 5 + [FORWARD] * 5 + [BACKWARD] * 3 + [FORWARD] * 8
    events = [int(s.step(np.array([a])).collision[0]) for a in plan]
    # resting against the keeper keeps the contact; backing off 0.15 m ends it
    assert events.index(1) < 5 and sum(events[:15]) == 1 and sum(events) == 2


@pytest.mark.parametrize("physics", ["numba", "numpy"])
def test_a_pass_within_the_margin_is_no_collision_and_an_overlap_is_one(physics):
    s = FastSim(3, seed=0, physics=physics)
    for i, offset in enumerate((ROBOT_WIDTH_M + 0.005, ROBOT_WIDTH_M - 0.005, 0.35)):
        s.place(i, learner=(1.2, offset, 0.0), ball=(-2.0, -1.5), keeper=(2.2, 0.0, np.pi))
    coll = sum(s.step(np.full(3, FORWARD)).collision.astype(int) for _ in range(30))
    assert list(coll) == [0, 1, 0]
    assert s.lx[0] > 2.5 and s.ly[0] == pytest.approx(ROBOT_WIDTH_M + 0.005)   # straight past
    assert s.ly[1] > ROBOT_WIDTH_M   # the overlapping one was pushed out sideways
    assert s.ky[1] < 0   # and pushed the keeper the other way


@pytest.mark.parametrize("physics", ["numba", "numpy"])
def test_glancing_push_turns_the_learner_and_moves_the_keeper(physics):
    s = FastSim(1, seed=0, physics=physics)
    s.place(0, learner=(1.7, 0.0, 0.0), ball=(-2.0, 1.5), keeper=(2.3, 0.2, np.pi))
    for _ in range(10):
        s.step(np.array([FORWARD]))
    # the learner's left bumper corner meets the keeper's face: it turns away (to the left:
    # the impulse at its left front pushes that side back) and the keeper goes back
    assert s.lyaw[0] > 0.15 and s.kx[0] > 2.3 + 0.1


def test_a_keeper_held_by_the_goal_wall_stops_the_learner():
    s = FastSim(1, seed=0)
    s.place(0, learner=(2.0, 0.0, 0.0), ball=(-2.0, 1.5), keeper=(2.75, 0.0, np.pi))
    for _ in range(20):
        s.step(np.array([FORWARD]))
    assert s.kx[0] == pytest.approx(3.0 - HL)   # pushed to the wall, no further
    assert s.lx[0] <= s.kx[0] - 2 * HL   # and the learner stopped at it, not through it


def test_features_equal_the_analytic_projection():
    s = FastSim(64, seed=3)
    s.step(np.random.default_rng(0).integers(0, 7, 64))
    f = s.features()
    ball, goal, robot = project_features(s.camera, s.lx, s.ly, s.lyaw, s.bx, s.by, s.kx, s.ky,
                                         s.kyaw)
    assert np.array_equal(f, np.concatenate([ball, goal, robot], 1))


def test_reset_uses_sample_starts_and_mask_keeps_others():
    s = FastSim(8, seed=5)
    starts = sample_starts(np.random.default_rng(5), 8)
    s.reset(starts)
    assert np.allclose(s.lx, starts.learner_x)
    s.step(np.ones(8, dtype=np.int64))
    before = s.lx.copy()
    mask = np.zeros(8, bool)
    mask[2] = True
    s.reset(mask=mask)
    assert np.array_equal(np.delete(s.lx, 2), np.delete(before, 2))


def test_timeout_ends_trial_and_it_stays_frozen():
    s = FastSim(2, seed=0)
    for _ in range(TIMEOUT_STEPS):
        r = s.step(np.zeros(2, dtype=np.int64))
    assert r.timeout.all() and r.done.all()
    x = s.lx.copy()
    r = s.step(np.ones(2, dtype=np.int64))
    assert np.array_equal(s.lx, x) and not r.timeout.any()


def test_keeper_moves_only_when_speed_positive():
    s = FastSim(2, seed=0)
    s.set_keeper_speed(np.array([0.0, 1.0]))
    k0 = s.poses()["keeper"].copy()
    s.place(0, ball=(1.5, 1.0))
    s.place(1, ball=(1.5, 1.0))
    for _ in range(5):
        s.step(np.zeros(2, dtype=np.int64))
    moved = np.hypot(*(s.poses()["keeper"][:, :2] - k0[:, :2]).T)
    assert moved[0] == 0 and moved[1] > 0.1


def test_bad_actions_and_speed_are_rejected():
    s = FastSim(2)
    with pytest.raises(ValueError, match="shape"):
        s.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(ValueError, match="0..6"):
        s.step(np.array([0, 7]))
    with pytest.raises(ValueError, match="0..6"):
        s.step(np.array([-1, 0]))
    for bad in (1.5, -0.1, float("nan"), float("inf"), np.array([0.5, 2.0])):
        with pytest.raises(ValueError, match="speed"):
            s.set_keeper_speed(bad)
        with pytest.raises(ValueError, match="speed"):
            s.set_keeper_speed(bad, mask=np.array([True, False]))
    s.set_keeper_speed(1, mask=np.array([False, True]))
    s.set_keeper_speed(np.float64(0.25), mask=np.array([True, False]))
    assert s.keeper_speed.tolist() == [0.25, 1.0]


def test_ball_pinned_against_a_wall_stops_the_learner_and_stays_in():
    s = FastSim(1, seed=0)
    s.place(0, learner=(0.0, 1.2, np.pi / 2), ball=(0.0, 1.5), keeper=(2.7, -1.6, np.pi))
    for _ in range(40):   # drive the ball into the side wall and keep pushing
        r = s.step(np.array([1]))
        assert not r.ball_out[0]
    assert abs(s.by[0]) <= 2.0 - 0.1 + 1e-9          # inside the wall
    assert s.ly[0] + 0.2 <= s.by[0] - 0.1 + 1e-6       # bumper stopped at the ball


def test_steering_slews_at_the_rate_limit_then_turns_at_the_full_rate():
    s = FastSim(1, seed=0)
    s.place(0, learner=(-1.0, 0.0, 0.0), ball=(-2.5, 1.5), keeper=(2.7, 1.6, np.pi))
    left = np.array([ACTION_BY_NAME["forward_left"].index])
    yaw = [s.lyaw[0]]
    for _ in range(6):
        s.step(left)
        yaw.append(s.lyaw[0])
    rate = np.diff(yaw) / CONTROL_PERIOD_S
    full = twist_of_action(left)[2][0]
    target = action_to_modules(ACTION_V[left], ACTION_PHI[left])[1][0]
    settle_s = np.abs(target).max() / STEER_RATE_RPS   # the inner wheels turn furthest
    assert CONTROL_PERIOD_S < settle_s < 2 * CONTROL_PERIOD_S
    # First period: the wheels start straight and turn for part of it: a slower turn.
    assert 0.2 * full < rate[0] < 0.9 * full
    assert np.allclose(rate[2:], full, rtol=1e-6)   # settled: the kinematic turn rate
    assert np.allclose(s.steer[0], target)   # modules at the action's angles


@pytest.mark.parametrize("pocket", [False, True])
def test_sample_starts_redraws_starts_on_the_ball_and_stays_seeded(pocket):
    a = sample_starts(np.random.default_rng(11), 5000, difficulty=1.0, pocket=pocket)
    b = sample_starts(np.random.default_rng(11), 5000, difficulty=1.0, pocket=pocket)
    assert start_is_clear(a, pocket).all()
    assert all(np.array_equal(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)


def test_keeper_wheels_slew_before_it_chases_sideways():
    s = FastSim(1, keeper_speed=1.0, seed=0)
    s.place(0, learner=(-2.0, -1.0, 0.0), ball=(2.2, 0.9), keeper=(2.4, -0.5, np.pi))
    k0 = s.poses()["keeper"][0, :2].copy()
    s.step(np.array([0]))
    first = s.poses()["keeper"][0, 1] - k0[1]
    assert abs(s.keeper_steer[0]) <= STEER_RATE_RPS * CONTROL_PERIOD_S + 1e-12
    for _ in range(3):
        k1 = s.poses()["keeper"][0, :2].copy()
        s.step(np.array([0]))
    last = s.poses()["keeper"][0, 1] - k1[1]
    # Wheels turning from straight (along the keeper's -x heading) toward the ball's side:
    # the first period's sideways motion is shorter than a settled period's.
    assert 0 < first < 0.8 * last


@pytest.mark.parametrize("pocket", [True, False])
@pytest.mark.parametrize("difficulty", [0.0, 1.0])
def test_numba_physics_equals_the_numpy_oracle(difficulty, pocket):
    n = 1500
    ks = np.random.default_rng(4).choice([0.0, 0.5, 1.0], n)
    sims = [FastSim(n, keeper_speed=ks, seed=8, difficulty=difficulty, physics=p, pocket=pocket)
            for p in ("numba", "numpy")]
    rng = np.random.default_rng(8)
    seen = {"goal": 0, "collision": 0, "guide": 0}
    for _ in range(40):
        # Mostly pushes (goals, keeper contacts, wall bounces), some random actions.
        act = np.where(rng.random(n) < 0.7, rng.choice([1, 2, 3], n), rng.integers(0, 7, n))
        ra, rb = (s.step(act) for s in sims)
        pa, pb = (s.poses() for s in sims)
        for k in pa:
            np.testing.assert_allclose(pa[k], pb[k], rtol=0, atol=1e-9, err_msg=k)
        np.testing.assert_allclose(sims[0].steer, sims[1].steer, rtol=0, atol=1e-12)
        for f in ("goal", "ball_out", "timeout", "collision", "done"):
            assert np.array_equal(getattr(ra, f), getattr(rb, f)), f
        seen["goal"] += ra.goal.sum()
        seen["collision"] += ra.collision.sum()
        seen["guide"] += (guide_gap(sims[1]) < 1e-3).sum()
    assert seen["collision"] > 0 and (difficulty > 0 or seen["goal"] > 0), seen
    if pocket:
        assert seen["guide"] > 100, seen   # the balls do meet the pocket guides


@pytest.mark.parametrize("pocket", [True, False])
def test_numba_robot_contacts_equal_the_numpy_oracle(pocket):
    from sim.testing.agreement import make_contact_rollouts

    r = make_contact_rollouts(np.random.default_rng(5), 1000, pocket=pocket)
    sims = [FastSim(len(r), keeper_speed=r.keeper_speed, physics=p, pocket=pocket)
            for p in ("numba", "numpy")]
    for s in sims:
        s.reset(r.starts)
    contacts = 0
    for t in range(r.actions.shape[1]):
        ra, rb = (s.step(r.actions[:, t]) for s in sims)
        pa, pb = (s.poses() for s in sims)
        for k in pa:
            np.testing.assert_allclose(pa[k], pb[k], rtol=0, atol=1e-9, err_msg=k)
        assert np.array_equal(ra.collision, rb.collision)
        assert np.array_equal(sims[0].in_contact, sims[1].in_contact)
        contacts += sims[0].in_contact.sum()
    assert contacts > 2000   # many and long contacts: pushes, turns, keepers at the wall


def test_unknown_physics_backend_is_rejected():
    with pytest.raises(ValueError, match="physics"):
        FastSim(2, physics="cuda")


@pytest.mark.parametrize("physics", ["numba", "numpy"])
def test_ball_hitting_a_guide_side_bounces_off_its_face_without_grip(physics):
    s = FastSim(1, seed=0, physics=physics, pocket=True)
    x = HL + POCKET_GUIDE_LENGTH_M * 0.9   # beside the left guide, clear of the chassis corner
    s.place(0, learner=(0.0, 0.0, 0.0), ball=(x, HW + BALL_RADIUS_M + 0.02), keeper=FAR_KEEPER)
    s.bvy[0] = -1.0
    s.step(np.array([ACTION_BY_NAME["stop"].index]))
    dt = CONTROL_PERIOD_S / SUBSTEPS
    # Sub-step 1: rolls into the guide, pushed out onto its face, normal speed * restitution;
    # sub-step 2: rolls away.
    vy = BUMPER_RESTITUTION * (1.0 - BALL_ROLL_DECEL_MPS2 * dt) - BALL_ROLL_DECEL_MPS2 * dt
    assert s.bvy[0] == pytest.approx(vy, abs=1e-12)
    assert s.by[0] == pytest.approx(HW + BALL_RADIUS_M + vy * dt, abs=1e-12)
    assert s.bvx[0] == 0.0 and s.bx[0] == x   # the face's normal is pure +y: no grip, no spin


def test_ball_in_front_of_the_guides_is_pushed_by_the_guide_ends():
    s = FastSim(1, seed=0, pocket=True)
    # Ball straight ahead of the left guide's front end, not of the bumper's free part.
    s.place(0, learner=(0.0, 0.0, 0.0), ball=(HL + POCKET_GUIDE_LENGTH_M + BALL_RADIUS_M + 0.01,
                                              POCKET_GUIDES[0][1]), keeper=FAR_KEEPER)
    for _ in range(5):
        s.step(np.array([ACTION_BY_NAME["forward"].index]))
    bx, _ = ball_in_body_frame(s)
    assert s.bx[0] > 0.3   # pushed forward
    assert bx >= HL + POCKET_GUIDE_LENGTH_M + BALL_RADIUS_M - 1e-6   # by the guide, not the bumper


@pytest.mark.parametrize("pocket", [True, False])
def test_ball_in_the_pocket_stays_while_turning_and_is_lost_without_guides(pocket):
    s = FastSim(1, seed=0, pocket=pocket)
    s.place(0, learner=(-1.5, 0.0, 0.0), ball=(-1.5 + HL + BALL_RADIUS_M + 0.005, 0.0),
            keeper=FAR_KEEPER)
    for _ in range(3):   # 0.3 s of a full left turn while driving (about 0.5 rad)
        s.step(np.array([ACTION_BY_NAME["forward_left"].index]))
    bx, by = ball_in_body_frame(s)
    assert s.lyaw[0] > 0.4 and s.lx[0] > -1.5 + 0.1   # it really turned and drove
    if pocket:   # still in front of the bumper, between the guides
        assert HL + BALL_RADIUS_M - 1e-6 <= bx < HL + BALL_RADIUS_M + 0.05 and abs(by) < 0.05
    else:   # slid off the flat bumper to the outside of the turn
        assert by < -HW
    # (A full turn held much longer throws the ball out of the 0.1 m deep pocket too: the
    # guides hold it for about 0.5 rad at the full steering angle.)


def test_guides_stop_at_a_wall_and_block_the_keeper():
    s = FastSim(1, seed=0, pocket=True)
    s.place(0, learner=(2.0, -1.0, -np.pi / 2), ball=(-2.0, 1.0), keeper=FAR_KEEPER)
    for _ in range(30):   # drive into the side wall
        s.step(np.array([ACTION_BY_NAME["forward"].index]))
    assert s.ly[0] == pytest.approx(-2.0 + HL + POCKET_GUIDE_LENGTH_M)   # guide tips at the wall
    p = FastSim(1, seed=0, pocket=False)
    p.place(0, learner=(2.0, -1.0, -np.pi / 2), ball=(-2.0, 1.0), keeper=FAR_KEEPER)
    for _ in range(30):
        p.step(np.array([ACTION_BY_NAME["forward"].index]))
    assert p.ly[0] == pytest.approx(-2.0 + HL)   # the bumper at the wall


@pytest.mark.parametrize("pocket", [False, True])
def test_compiled_contact_test_equals_the_rules_one_where_a_contact_is_held(pocket):
    from sim.fastsim_kernel import keeper_touch
    from sim.rules import CHASSIS_RECT, CONTACT_MARGIN_M, learner_touches_keeper

    rng = np.random.default_rng(21)
    n = 20000
    lx, ly = rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)
    kx, ky = rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)
    lyaw, kyaw = rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n)
    want = learner_touches_keeper(lx, ly, lyaw, kx, ky, kyaw, pocket)
    rects = np.array((CHASSIS_RECT, *(POCKET_GUIDES if pocket else ())), float)
    got, held = np.zeros(n, bool), rng.random(n) < 0.5
    keeper_touch(lx, ly, lyaw, kx, ky, kyaw, 10.0, CONTACT_MARGIN_M, rects, got, held)
    assert 0.1 < want.mean() < 0.9   # both outcomes are well represented
    assert np.array_equal(got, want & held)   # only a held contact is tested


def test_compiled_step_events_equal_the_rules_ball_event_and_the_timeout():
    from sim.fastsim_kernel import step_events
    from sim.rules import EVENT_BALL_OUT, EVENT_GOAL, EVENT_NONE, ball_event
    from spec.field import GOAL_HALF_WIDTH_M, GOAL_LINE_X_M, HALF_LENGTH_M, HALF_WIDTH_M

    rng = np.random.default_rng(11)
    n = 20000
    r = BALL_RADIUS_M
    # around every event boundary, some exactly on it
    bx = rng.choice([GOAL_LINE_X_M + r, HALF_LENGTH_M + r, -HALF_LENGTH_M - r, 0.0], n) \
        + rng.choice([0.0, 1e-12, -1e-12, 0.05, -0.05], n)
    by = rng.choice([GOAL_HALF_WIDTH_M, -GOAL_HALF_WIDTH_M, HALF_WIDTH_M + r, 0.0], n) \
        + rng.choice([0.0, 1e-12, -1e-12, 0.05, -0.05], n)
    live = rng.random(n) < 0.8
    touch, in_contact = rng.random(n) < 0.5, rng.random(n) < 0.5
    steps = rng.integers(TIMEOUT_STEPS - 3, TIMEOUT_STEPS, n)
    done = ~live
    bvx, bvy = rng.normal(size=n), rng.normal(size=n)
    # the former numpy formulation of FastSim.step
    t_ref = touch & live
    coll_ref = t_ref & ~in_contact
    steps_ref = steps.copy()
    steps_ref[live] += 1
    ev = np.where(live, ball_event(bx, by), EVENT_NONE)
    goal_ref, out_ref = ev == EVENT_GOAL, ev == EVENT_BALL_OUT
    tmo_ref = live & ~goal_ref & ~out_ref & (steps_ref >= TIMEOUT_STEPS)
    done_ref = done | goal_ref | out_ref | tmo_ref
    bvx_ref, bvy_ref = np.where(done_ref, 0.0, bvx), np.where(done_ref, 0.0, bvy)
    outs = [np.empty(n, bool) for _ in range(4)]
    step_events(live, touch, in_contact, steps, bx, by, bvx, bvy, done, TIMEOUT_STEPS, *outs)
    for got, want in zip(outs + [in_contact, steps, done, bvx, bvy],
                         [goal_ref, out_ref, tmo_ref, coll_ref, t_ref, steps_ref, done_ref,
                          bvx_ref, bvy_ref]):
        np.testing.assert_array_equal(got, want)
    assert goal_ref.sum() > 100 and out_ref.sum() > 100 and tmo_ref.sum() > 100


def test_masked_reset_of_sampled_starts_equals_the_same_starts_given_as_lists():
    from sim.rules import Starts

    a, b = FastSim(64, seed=5, keeper_speed=0.7), FastSim(64, seed=5, keeper_speed=0.7)
    rng = np.random.default_rng(1)
    for sim in (a, b):  # the same running trials: moved, steered, some in contact or done
        for _ in range(30):
            sim.step(np.random.default_rng(len(sim.steps)).integers(0, 7, 64))
    mask = rng.random(64) < 0.4
    starts = sample_starts(np.random.default_rng(9), int(mask.sum()))
    a.rng = np.random.default_rng(9)
    fa = a.reset(mask=mask)  # sampled: the compiled path
    listed = Starts(*(getattr(starts, f).tolist() for f in Starts.__dataclass_fields__))
    fb = b.reset(starts=listed, mask=mask)  # lists: the numpy path
    np.testing.assert_array_equal(fa, fb)
    for name in ("lx", "ly", "lyaw", "bx", "by", "bvx", "bvy", "kx", "ky", "kyaw", "steer",
                 "keeper_steer", "_keeper_target", "steps", "done", "in_contact"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.steer[~mask].any() and not a.steer[mask].any() and not a.steps[mask].any()
