import math

import numpy as np
import pytest

pytest.importorskip("pybullet", reason="the pybullet world needs the 'sim' extra")

from sim.keeper import GUARD_X_MAX_M  # noqa: E402
from sim.scripted import RandomPolicy, ScriptedShooter, run_trial  # noqa: E402
from sim.urdf import LEARNER_URDF_PATH, URDF_PATH, robot_urdf  # noqa: E402
from sim.world import PybulletWorld, WorldConfig  # noqa: E402
from spec.field import BALL_RADIUS_M, ROBOT_LENGTH_M, ROBOT_WIDTH_M  # noqa: E402
from spec.kinematics import ACTION_BY_NAME, ACTIONS, action_to_modules  # noqa: E402


def start(learner, ball, keeper):
    return {"learner_x": learner[0], "learner_y": learner[1], "learner_yaw": learner[2],
            "ball_x": ball[0], "ball_y": ball[1],
            "keeper_x": keeper[0], "keeper_y": keeper[1], "keeper_yaw": keeper[2]}


@pytest.fixture
def make_world():
    worlds = []

    def make(**kw):
        w = PybulletWorld(WorldConfig(**kw))
        worlds.append(w)
        return w

    yield make
    for w in worlds:
        w.close()
        assert w.closed


def test_shipped_urdf_matches_the_field_constants():
    assert URDF_PATH.read_text() == robot_urdf()
    assert LEARNER_URDF_PATH.read_text() == robot_urdf(pocket=True)


@pytest.mark.parametrize("pocket", [True, False])
def test_ball_in_the_pocket_stays_while_turning_and_is_lost_without_guides(make_world, pocket):
    w = make_world(learner_pocket=pocket)
    hl, hw = ROBOT_LENGTH_M / 2, ROBOT_WIDTH_M / 2
    w.reset(start((-1.5, 0.0, 0.0), (-1.5 + hl + BALL_RADIUS_M + 0.005, 0.0),
                  (GUARD_X_MAX_M, -1.6, math.pi)))
    a = ACTION_BY_NAME["forward_left"]
    w.apply_module_command("learner", *action_to_modules(a.v, a.phi))
    w.step(0.3)   # a full left turn while driving, about 0.5 rad
    p = w.poses()
    (lx, ly, lyaw), (bx, by) = p["learner"], p["ball"]
    fx = math.cos(lyaw) * (bx - lx) + math.sin(lyaw) * (by - ly)
    fy = -math.sin(lyaw) * (bx - lx) + math.cos(lyaw) * (by - ly)
    assert lyaw > 0.4 and lx > -1.5 + 0.1   # it really turned and drove
    if pocket:   # moved with the robot: still in front of the bumper, between the guides
        assert hl + BALL_RADIUS_M - 0.01 <= fx < hl + BALL_RADIUS_M + 0.05 and abs(fy) < 0.05
    else:   # slid off the flat bumper to the outside of the turn
        assert fy < -hw


def test_bad_config_and_bad_robot_name_are_refused(make_world):
    with pytest.raises(ValueError, match="keeper_speed"):
        WorldConfig(keeper_speed=1.5)
    w = make_world()
    with pytest.raises(ValueError, match="valid robots: learner, keeper"):
        w.apply_module_command("referee", np.zeros(4), np.zeros(4))
    with pytest.raises(ValueError, match="NaN"):
        w.apply_module_command("learner", np.full(4, np.nan), np.zeros(4))


def test_place_teleports_and_poses_report_it(make_world):
    w = make_world()
    w.place(learner=(-1.0, 0.5, 0.7), ball=(0.3, -0.2), keeper=(2.5, 0.1, math.pi))
    p = w.poses()
    assert p["learner"] == pytest.approx((-1.0, 0.5, 0.7), abs=1e-6)
    assert p["ball"] == pytest.approx((0.3, -0.2), abs=1e-6)
    assert abs(abs(p["keeper"][2]) - math.pi) < 1e-6


def test_keeper_reaches_a_stationary_ball_in_its_guard_area(make_world):
    w = make_world(keeper_speed=1.0)
    w.reset(start((-2.0, 0.0, 0.0), (2.3, 0.5), (GUARD_X_MAX_M, -0.6, math.pi)))
    for _ in range(40):
        w.step(0.1)
        if w.touching("keeper", "ball"):
            break
    kx, ky, _ = w.poses()["keeper"]
    bx, by = w.poses()["ball"]
    assert w.touching("keeper", "ball")
    assert math.hypot(kx - bx, ky - by) < ROBOT_LENGTH_M / 2 + BALL_RADIUS_M + 0.15


def test_keeper_stands_still_at_speed_zero(make_world):
    w = make_world(keeper_speed=0.0)
    w.reset(start((-2.0, 0.0, 0.0), (2.3, 0.5), (GUARD_X_MAX_M, -0.6, math.pi)))
    w.step(1.0)
    assert w.poses()["keeper"][:2] == pytest.approx((GUARD_X_MAX_M, -0.6), abs=1e-3)


def test_scripted_shot_scores_and_is_reported_as_a_goal(make_world):
    # The scripted shooter is written for the flat bumper: with the pocket its full-lock
    # heading corrections near the goal drag the ball off its line (this shot times out;
    # 3 of 6 d=0.5 starts score, against 6 of 6 without the guides).
    w = make_world(keeper_speed=0.0, learner_pocket=False)
    result = run_trial(w, ScriptedShooter(),
                       start((0.9, 0.1, 0.0), (1.6, 0.0), (GUARD_X_MAX_M, 0.6, math.pi)))
    assert result.outcome == "goal"
    assert result.length_s < 10.0
    assert ("goal" in [e for _, e in w.event_log]) and w.done
    assert w.poses()["ball"][0] > 3.0 + BALL_RADIUS_M


def test_head_on_drive_into_the_keeper_is_one_collision(make_world):
    w = make_world(keeper_speed=0.0)
    w.reset(start((1.6, 0.0, 0.0), (-1.0, 1.5), (GUARD_X_MAX_M, 0.0, math.pi)))
    w.apply_module_command("learner", *action_to_modules(1, 0))
    events = w.step(3.0)
    assert events.count("collision") == 1  # counted on entering the contact, not per step
    assert len(w.collisions) == 1 and w.collisions[0]["points"] >= 1
    assert not w.done  # a collision does not end the trial
    x_contact = w.collisions[0]["position"][0]
    assert abs(x_contact - (GUARD_X_MAX_M - ROBOT_LENGTH_M / 2)) < 0.05


def test_timeout_ends_the_trial(make_world):
    w = make_world(trial_timeout_s=0.5)
    w.reset()
    events = w.step(1.0)
    assert events == ["timeout"] and w.outcome == "timeout"
    assert w.outcome_time_ns == pytest.approx(0.5e9, abs=5e6)


def _random_trial(world, seed, seconds=3.0):
    s = world.reset()
    pol = RandomPolicy(seed, hold_periods=3)
    trace = []
    for _ in range(round(seconds / 0.1)):
        a = pol.act(world.poses())
        world.apply_module_command("learner", *action_to_modules(ACTIONS[a].v, ACTIONS[a].phi))
        world.step(0.1)
        p = world.poses()
        trace.append((*p["learner"], *p["ball"], *p["keeper"]))
    return s, np.array(trace)


def test_same_seed_gives_the_same_trial(make_world):
    s1, t1 = _random_trial(make_world(seed=7, keeper_speed=0.5), seed=3)
    s2, t2 = _random_trial(make_world(seed=7, keeper_speed=0.5), seed=3)
    assert s1 == s2
    np.testing.assert_array_equal(t1, t2)
    s3, _ = _random_trial(make_world(seed=8, keeper_speed=0.5), seed=3, seconds=0.1)
    assert s3 != s1


def test_reset_with_the_same_start_repeats_the_trial(make_world):
    w = make_world(keeper_speed=1.0)
    st = w.sample_start()
    traces = []
    for _ in range(2):
        w.reset(st)
        w.apply_module_command("learner", *action_to_modules(1, 1))
        w.step(1.5)
        traces.append(w.poses())
    assert traces[0] == traces[1]


def test_pushed_ball_rolls_on_and_slows_down(make_world):
    w = make_world()
    w.place(learner=(-1.0, 0.0, 0.0), ball=(-0.6, 0.0), keeper=(GUARD_X_MAX_M, 1.5, math.pi))
    w.apply_module_command("learner", *action_to_modules(1, 0))
    w.step(1.0)
    w.apply_module_command("learner", np.zeros(4), np.zeros(4))
    x_stop = w.poses()["ball"][0]
    w.step(0.5)
    v1 = w.ball_velocity()[0]
    w.step(1.0)
    v2 = w.ball_velocity()[0]
    assert w.poses()["ball"][0] > x_stop + 0.2  # it rolls on after the robot stops
    assert 0.0 < v2 < v1  # and rolling resistance slows it
    assert abs(w.poses()["ball"][1]) < 0.05  # a square push sends it straight


def test_chassis_follows_its_joint_odometry_through_action_changes(make_world):
    from spec.kinematics import integrate_pose, modules_to_twist

    w = make_world()
    w.place(learner=(-1.0, 0.0, 0.0), ball=(-2.5, 1.5), keeper=(GUARD_X_MAX_M, 1.5, math.pi))
    rng = np.random.default_rng(1)
    pose = w.poses()["learner"]
    for _ in range(12):
        a = ACTIONS[int(rng.integers(1, 7))]
        w.apply_module_command("learner", *action_to_modules(a.v, a.phi))
        for _ in range(60):
            twist = modules_to_twist(*w.module_states("learner"))
            w.step(1 / 240)
            pose = integrate_pose(*pose, *twist, 1 / 240)
    x, y, yaw = w.poses()["learner"]
    assert math.hypot(x - pose[0], y - pose[1]) < 0.01
    assert abs(math.remainder(yaw - float(pose[2]), 2 * math.pi)) < 0.01


def test_unknown_drive_model_is_refused():
    with pytest.raises(ValueError, match="traction, odometry"):
        WorldConfig(drive_model="magic")
