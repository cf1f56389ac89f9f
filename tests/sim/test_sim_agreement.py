"""The fast simulator agrees with the pybullet world (same start, same actions).

Tight tolerances on scripted scenes where the two models are meant to coincide, the stated
loose ones (``agreement.POSE_TOLERANCE``) on random rollouts; the full 1,000-rollout figure
is ``benchmarks/bench_sim_agreement.py``.
"""

import numpy as np
import pytest

from sim.fastsim import FastSim
from sim.keeper import GUARD_X_MAX_M, KEEPER_YAW_RAD
from sim.projection import project_features
from sim.rules import Starts
from sim.testing import agreement as ag
from spec.field import MAX_STEER_RAD, ROBOT_WIDTH_M, STEER_RATE_RPS, VMAX_MPS, WHEELBASE_M
from spec.kinematics import ACTION_BY_NAME

pytest.importorskip("pybullet", reason="the agreement tests need the sim extra (pybullet)")

N_RANDOM = 30
N_CONTACT = 40
FORWARD = ACTION_BY_NAME["forward"].index
BACKWARD = ACTION_BY_NAME["backward"].index
FORWARD_LEFT = ACTION_BY_NAME["forward_left"].index
STOP = ACTION_BY_NAME["stop"].index
FAR_KEEPER = (GUARD_X_MAX_M, 1.7, KEEPER_YAW_RAD)


@pytest.fixture(scope="module")
def worlds():
    ws = ag.make_worlds()
    yield ws
    for w in ws.values():
        w.close()


@pytest.fixture(scope="module")
def random_traces(worlds):
    r = ag.make_rollouts(np.random.default_rng(2024), N_RANDOM)
    return r, ag.run_world(worlds, r), ag.run_fast(r)


def scene(learner, ball, keeper, actions, keeper_speed=0.0) -> ag.Rollouts:
    """One rollout from given poses and actions (at most ``ag.MAX_STEPS``)."""
    starts = Starts(*(np.array([v], float) for v in (*learner, *ball, *keeper)))
    acts = np.zeros((1, ag.MAX_STEPS), dtype=np.int64)
    acts[0, :len(actions)] = actions
    return ag.Rollouts(starts, np.array([keeper_speed]), acts, np.array([len(actions)]))


def both(worlds, r):
    return ag.run_world(worlds, r), ag.run_fast(r)


def test_straight_push_agrees_within_centimetres(worlds):
    w, f = both(worlds, scene((-1.0, 0.0, 0.0), (-0.68, 0.0), FAR_KEEPER, [FORWARD] * 10))
    e = ag.pose_errors(w, f)
    assert e.learner[0] < 0.01 and e.learner_yaw[0] < 0.01
    assert e.ball[0] < 0.02   # pushed 0.5 m by the flat bumper in both
    assert w.poses[0, -1, 6] > -0.68 + 0.4   # and it really was pushed


def test_held_turn_agrees_with_steering_slewed_in_both(worlds):
    w, f = both(worlds, scene((-1.0, 0.0, 0.0), (-2.5, 1.5), FAR_KEEPER, [FORWARD_LEFT] * 10))
    e = ag.pose_errors(w, f)
    # Were the fast simulator to steer instantly, its heading would lead by about the turn
    # rate times half the slew time; both slew at STEER_RATE_RPS, so they agree far closer.
    omega = VMAX_MPS * np.tan(MAX_STEER_RAD) / (WHEELBASE_M / 2)
    lag_rad = omega * MAX_STEER_RAD / STEER_RATE_RPS / 2
    assert e.learner_yaw[0] < min(0.03, lag_rad / 3)
    assert e.learner[0] < 0.015
    assert abs(w.poses[0, -1, 2]) > 1.0   # and it really turned


@pytest.fixture(scope="module")
def pocket_worlds():
    ws = ag.make_worlds(pocket=True)
    yield ws
    for w in ws.values():
        w.close()


def test_turn_with_the_ball_in_the_pocket_agrees(pocket_worlds):
    # The guides hold the ball while the learner turns: both simulators, within centimetres.
    r = scene((-1.5, 0.0, 0.0), (-1.5 + 0.305, 0.0), FAR_KEEPER,
              [FORWARD_LEFT] * 4 + [FORWARD] * 6)
    w, f = ag.run_world(pocket_worlds, r), ag.run_fast(r, pocket=True)
    e = ag.pose_errors(w, f)
    assert e.learner[0] < 0.015 and e.learner_yaw[0] < 0.03
    assert e.ball[0] < 0.06   # measured 0.049 m: the ball gets kicked ahead in both
    assert w.poses[0, -1, 2] > 0.6   # it really turned


def test_keeper_chase_agrees(worlds):
    w, f = both(worlds, scene((-2.0, -1.0, 0.0), (2.2, 0.9), (GUARD_X_MAX_M, -0.5,
                                                              KEEPER_YAW_RAD),
                              [STOP] * 10, keeper_speed=1.0))
    e = ag.pose_errors(w, f)
    moved = np.hypot(*(w.poses[0, -1, 3:5] - [GUARD_X_MAX_M, -0.5]))
    assert moved > 0.3   # it chased
    assert e.keeper[0] < 0.08


def test_head_on_collision_is_one_event_in_both(worlds):
    w, f = both(worlds, scene((1.5, 0.0, 0.0), (-2.0, 1.5), (2.2, 0.0, KEEPER_YAW_RAD),
                              [FORWARD] * 20))
    assert w.events == f.events == [frozenset({"collision"})]


def test_glancing_push_turns_the_learner_alike_in_both(worlds):
    # The learner's left bumper corner meets the keeper's face: it pushes the keeper back and
    # turns away, as pybullet does (a blocked learner used to stand still there).
    w, f = both(worlds, scene((1.7, 0.0, 0.0), (-2.0, 1.5), (2.3, 0.2, KEEPER_YAW_RAD),
                              [FORWARD] * 10))
    e = ag.pose_errors(w, f)
    assert w.poses[0, -1, 2] > 0.15 and f.poses[0, -1, 2] > 0.15   # it turned in both
    assert e.learner[0] < 0.03 and e.learner_yaw[0] < 0.1 and e.keeper[0] < 0.03
    assert w.collisions[0] == f.collisions[0] == 1


@pytest.mark.parametrize("gap, collides", [(0.005, False), (-0.005, True)])
def test_passing_beside_the_keeper_collides_only_where_the_bodies_meet(worlds, gap, collides):
    # The learner drives past the keeper's side, its side `gap` from the keeper's: a
    # collision where the chassis boxes overlap, none in a near miss, in both simulators
    # (pybullet's wheel spheres, 3 cm wider than the chassis, used to hold the bodies
    # apart, and the fast simulator counted a pass within 1 cm).
    w, f = both(worlds, scene((1.2, ROBOT_WIDTH_M + gap, 0.0), (-2.0, -1.5),
                              (2.2, 0.0, KEEPER_YAW_RAD), [FORWARD] * 25))
    assert list(w.collisions) == list(f.collisions) == [int(collides)]
    if not collides:   # and a near miss is no push either
        e = ag.pose_errors(w, f)
        assert e.learner[0] < 0.01 and e.keeper[0] < 0.01


def test_resting_contact_is_one_collision_in_both(worlds):
    r = scene((1.5, 0.0, 0.0), (-2.0, 1.5), (2.0, 0.0, KEEPER_YAW_RAD),
              [FORWARD] * 5 + [STOP] * 5 + [FORWARD] * 5 + [BACKWARD] * 3 + [FORWARD] * 8)
    w, f = both(worlds, r)
    assert list(w.collisions) == list(f.collisions) == [2]   # the back-off ends the first


def test_contact_rollouts_agree_on_collisions(worlds):
    # Rollouts into a moving keeper (benchmark: bench_sim_agreement, 500 of them).
    r = ag.make_contact_rollouts(np.random.default_rng(7), N_CONTACT)
    ws = ag.make_worlds(speeds=ag.CONTACT_KEEPER_SPEEDS)
    try:
        w = ag.run_world(ws, r)
    finally:
        for x in ws.values():
            x.close()
    c = ag.collision_agreement(w, ag.run_fast(r))
    assert c.rate_b > 0.3   # the rollouts do collide
    assert c.agreement >= 0.85 and 0.8 <= c.ratio <= 1.25, c


def test_random_rollouts_poses_within_stated_tolerance(random_traces):
    _, w, f = random_traces
    frac = ag.within_tolerance(ag.pose_errors(w, f))
    # Benchmark (1,000 rollouts): >= 0.95 for every quantity; 30 rollouts get a looser bound.
    assert all(v >= 0.85 for v in frac.values()), frac


def test_random_rollouts_have_the_same_events(random_traces):
    _, w, f = random_traces
    agree = ag.event_agreement(w, f)
    # Benchmark target 95 % over 1,000 rollouts; 30 rollouts get a looser bound.
    assert agree.mean() >= 0.85, ag.event_table(w, f)
    assert any(w.events) and any(f.events)   # the rollouts do produce events to compare


def test_fastsim_observation_is_the_projection_of_its_own_poses():
    sim = FastSim(256, keeper_speed=0.5, seed=9)
    rng = np.random.default_rng(9)
    for _ in range(15):
        res = sim.step(rng.integers(0, 7, 256))
    p = sim.poses()
    ball, goal, robot = project_features(sim.camera, *p["learner"].T, *p["ball"].T,
                                         *p["keeper"].T)
    assert np.array_equal(res.features, np.concatenate([ball, goal, robot], 1))
    assert (res.features[:, 0] > 0).any()   # some balls in view, so the check has content
