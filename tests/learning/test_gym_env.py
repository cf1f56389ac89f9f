"""The Gymnasium environments over the fast simulator (learning/gym_env.py)."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from learning.gym_env import ENV_ID, SoccerShootEnv, SoccerShootVectorEnv
from learning.qlearning import REWARD_COLLISION, REWARD_GOAL
from sim.fastsim import TIMEOUT_STEPS
from spec.features import FEATURE_DIM
from spec.kinematics import ACTION_BY_NAME

FORWARD = ACTION_BY_NAME["forward"].index


# The ball's area and radius are unbounded above by design (whole silhouette of a near ball).
@pytest.mark.filterwarnings("ignore:.*Box observation space maximum value is infinity")
def test_single_env_passes_gymnasium_env_checker():
    check_env(SoccerShootEnv(keeper_speed=0.5), skip_render_check=True)


def test_single_env_is_made_from_its_registered_id():
    env = gym.make(ENV_ID, keeper_speed=1.0, difficulty=0.5)
    obs, info = env.reset(seed=3)
    assert obs.shape == (FEATURE_DIM,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert info["keeper_speed"] == 1.0 and info["difficulty"] == 0.5
    env.close()


def test_single_env_reset_with_seed_is_deterministic():
    def trajectory():
        env = SoccerShootEnv(keeper_speed=1.0)
        obs, _ = env.reset(seed=11)
        out = [obs]
        rng = np.random.default_rng(0)
        for _ in range(40):
            obs, *_ = env.step(int(rng.integers(7)))
            out.append(obs)
        return np.array(out)

    a, b = trajectory(), trajectory()
    assert np.array_equal(a, b)
    env = SoccerShootEnv()
    assert not np.array_equal(env.reset(seed=11)[0], env.reset(seed=12)[0])


def test_easy_mission_pushed_forward_terminates_with_goal_reward():
    env = SoccerShootEnv(keeper_speed=0.0)
    goals = 0
    for seed in range(10):
        env.reset(seed=seed, options={"difficulty": 0.0})
        for _ in range(TIMEOUT_STEPS):
            _, reward, terminated, truncated, info = env.step(FORWARD)
            if terminated or truncated:
                break
        assert terminated or truncated
        if info["goal"]:
            goals += 1
            assert terminated and not truncated
            assert reward == pytest.approx(REWARD_GOAL + REWARD_COLLISION * info["collision"])
    assert goals >= 5  # easy starts: the learner is behind the ball, facing the goal


def test_random_rollout_ends_by_termination_or_truncation():
    env = SoccerShootEnv(keeper_speed=1.0, max_steps=150)
    env.reset(seed=5)
    env.action_space.seed(5)
    total, steps = 0.0, 0
    while True:
        _, r, terminated, truncated, info = env.step(env.action_space.sample())
        total += r
        steps += 1
        assert r in (0.0, REWARD_GOAL, REWARD_COLLISION, REWARD_GOAL + REWARD_COLLISION)
        if terminated or truncated:
            break
    assert steps <= 150 and info["steps"] == steps
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)


def test_collision_reward_once_per_contact():
    env = SoccerShootEnv(keeper_speed=0.0)
    env.reset(seed=0)
    # Drive the learner head-on into the keeper and keep pushing.
    env.unwrapped._sim.place(0, learner=(1.5, 0.0, 0.0), ball=(-2.0, 1.5),
                             keeper=(2.2, 0.0, np.pi))
    rewards = [env.step(FORWARD)[1] for _ in range(30)]
    assert rewards.count(REWARD_COLLISION) == 1 and sum(rewards) == REWARD_COLLISION


def test_bad_arguments_are_rejected_clearly():
    with pytest.raises(ValueError, match="keeper_speed"):
        SoccerShootEnv(keeper_speed=1.5)
    with pytest.raises(ValueError, match="difficulty"):
        SoccerShootEnv(difficulty=-0.1)
    with pytest.raises(ValueError, match="max_steps"):
        SoccerShootEnv(max_steps=TIMEOUT_STEPS + 1)
    env = SoccerShootEnv()
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"speed": 0.5})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="0..6"):
        env.step(7)


# --- vector env ------------------------------------------------------------------------------
def test_vector_env_shapes_and_spaces():
    envs = gym.make_vec(ENV_ID, num_envs=5, vectorization_mode="vector_entry_point",
                        keeper_speed=0.5)
    assert isinstance(envs.unwrapped, SoccerShootVectorEnv)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (5, FEATURE_DIM) and obs.dtype == np.float32
    assert envs.observation_space.contains(obs)
    envs.action_space.seed(0)
    obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert obs.shape == (5, FEATURE_DIM) and rew.shape == term.shape == trunc.shape == (5,)
    assert info["steps"].shape == (5,) and info["_steps"].all()
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP


def _play(envs, seed, steps, action_seed=1):
    obs, _ = envs.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    out = [obs]
    for _ in range(steps):
        obs, rew, term, trunc, _ = envs.step(rng.integers(0, 7, envs.num_envs))
        out.append(np.concatenate([obs, rew[:, None], term[:, None], trunc[:, None]], 1))
    return out


def test_vector_env_is_deterministic_under_a_seed():
    a = _play(SoccerShootVectorEnv(8, keeper_speed=1.0, max_steps=20), 7, 45)
    b = _play(SoccerShootVectorEnv(8, keeper_speed=1.0, max_steps=20), 7, 45)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    c = _play(SoccerShootVectorEnv(8, keeper_speed=1.0, max_steps=20), 8, 2)
    assert not np.array_equal(a[0], c[0])


def test_vector_env_next_step_autoreset():
    envs = SoccerShootVectorEnv(4, max_steps=5)
    envs.reset(seed=2)
    actions = np.full(4, FORWARD)
    for _ in range(5):
        obs_end, rew, term, trunc, _ = envs.step(actions)
    assert (term | trunc).all()   # 5 steps: every trial ended (truncated at the latest)
    obs, rew, term, trunc, info = envs.step(actions)
    assert not (term | trunc).any() and np.all(rew == 0.0)
    assert not info["_steps"].any()   # no step info: these sub-envs were reset
    assert not np.array_equal(obs, obs_end)
    # The reset trials run again from step 1.
    _, _, _, _, info = envs.step(actions)
    assert np.all(info["steps"] == 1)


def test_vector_env_same_step_autoreset_returns_final_obs():
    envs = SoccerShootVectorEnv(3, max_steps=4, autoreset_mode="SameStep")
    envs.reset(seed=4)
    for _ in range(4):
        obs, rew, term, trunc, info = envs.step(np.zeros(3, dtype=np.int64))
    assert trunc.all() and info["_final_obs"].all()
    assert all(f.shape == (FEATURE_DIM,) for f in info["final_obs"])
    _, _, _, _, info = envs.step(np.zeros(3, dtype=np.int64))
    assert np.all(info["steps"] == 1)   # already reset in the step before


def test_vector_env_keeper_speed_option_and_bad_input():
    envs = SoccerShootVectorEnv(2)
    envs.reset(seed=0, options={"keeper_speed": np.array([0.0, 1.0])})
    assert np.array_equal(envs._sim.keeper_speed, [0.0, 1.0])
    with pytest.raises(ValueError, match="actions"):
        envs.step(np.array([0, 9]))
    with pytest.raises(ValueError, match="reset_mask"):
        envs.reset(options={"reset_mask": np.array([1, 0])})
    with pytest.raises(ValueError, match="autoreset_mode"):
        SoccerShootVectorEnv(2, autoreset_mode="sometimes")
