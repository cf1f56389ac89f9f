"""Gymnasium environments over the fast simulator (:class:`sim.fastsim.FastSim`), so that
other learners can be tried on the shooting task.

* :class:`SoccerShootEnv` (``gymnasium.Env``): one trial at a time.
* :class:`SoccerShootVectorEnv` (``gymnasium.vector.VectorEnv``): ``num_envs`` trials stepped
  as one batched ``FastSim`` (no per-environment Python loop), with gymnasium 1.x autoreset.

Both are registered as :data:`ENV_ID` (``"soccerbot/Shoot-v0"``) when this module is imported;
``gymnasium.make("learning.gym_env:soccerbot/Shoot-v0")`` imports it for you, and
``gymnasium.make_vec("learning.gym_env:soccerbot/Shoot-v0", num_envs=64,
vectorization_mode="vector_entry_point")`` gives the batched vector env.

The task (decisions):

* **Observation**: the learner's 20 camera features, perception's layout (ball 0:4, goal 4:15,
  robot 15:20, see :mod:`sim.projection`), float32. They are what the robot will see; the
  environment never exposes the simulator's ground-truth poses (not in ``info`` either).
  Bounds: image coordinates in ``[-1, 1]``, goal/robot areas and sizes in ``[0, 1]``; the
  ball's area and radius describe its whole silhouette and are unbounded above.
* **Action**: ``Discrete(7)``, the indices of :data:`spec.kinematics.ACTIONS`, applied for one
  control period (``CONTROL_PERIOD_S``). Holding an action until the state changes is the
  learner's business, not the environment's.
* **Reward**: :data:`learning.qlearning.REWARD_GOAL` (+1) on a goal,
  :data:`learning.qlearning.REWARD_COLLISION` (-0.3) on entering a contact with the keeper
  (once per contact; the two can add up in one step).
* **Episode end**: ``terminated`` on a goal or the ball out; ``truncated`` when the trial's time
  runs out (``TRIAL_TIMEOUT_S``, or ``max_steps`` control periods if smaller).
* **Options** (constructor defaults, overridable per episode in ``reset(options=...)``):
  ``keeper_speed`` (fraction of ``VMAX_MPS``, 0..1) and ``difficulty`` (start distribution of
  :func:`sim.rules.sample_starts`, 0 = easy missions .. 1 = full).
* **Determinism**: starts are drawn from the environment's ``np_random`` (seeded by
  ``reset(seed=)``); the physics is deterministic, so a seed and an action sequence give one
  trajectory.
* ``info``: ``goal``, ``collision``, ``ball_out`` (bools of this step) and ``steps`` (control
  periods elapsed). No rendering (``render_mode`` must be None): render the pybullet world for
  pictures.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from learning.qlearning import REWARD_COLLISION, REWARD_GOAL
from sim.fastsim import TIMEOUT_STEPS, FastSim
from sim.rules import sample_starts
from spec.features import FEATURE_DIM, FEATURE_SIZES
from spec.kinematics import NUM_ACTIONS

ENV_ID = "soccerbot/Shoot-v0"
OPTION_KEYS = ("keeper_speed", "difficulty")


def observation_bounds() -> tuple[np.ndarray, np.ndarray]:
    """Low and high bounds of the 20 features, each ``(20,)`` float32 (see module docstring)."""
    nb, ng = FEATURE_SIZES["ball"], FEATURE_SIZES["goal"]
    low = np.full(FEATURE_DIM, -1.0, dtype=np.float32)
    high = np.full(FEATURE_DIM, 1.0, dtype=np.float32)
    # ball: area, x, y, radius
    low[0], high[0], low[3], high[3] = 0.0, np.inf, 0.0, np.inf
    # goal: area, centroid, 4 corners
    low[nb] = 0.0
    # robot: area, x, y, width, height
    r = nb + ng
    low[r], low[r + 3], low[r + 4] = 0.0, 0.0, 0.0
    return low, high


def _check_speed(speed) -> np.ndarray:
    s = np.asarray(speed, dtype=float)
    if not (np.all(np.isfinite(s)) and np.all(s >= 0.0) and np.all(s <= 1.0)):
        raise ValueError(f"keeper_speed is a fraction of vmax in [0, 1], got {speed!r}")
    return s


def _check_difficulty(d) -> float:
    d = float(d)
    if not 0.0 <= d <= 1.0:
        raise ValueError(f"difficulty must be in [0, 1] (0 = easy missions), got {d}")
    return d


def _check_options(options: dict | None) -> dict:
    options = dict(options or {})
    unknown = set(options) - set(OPTION_KEYS) - {"reset_mask"}
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: {OPTION_KEYS}")
    return options


def _check_max_steps(max_steps: int | None) -> int:
    m = TIMEOUT_STEPS if max_steps is None else int(max_steps)
    if not 1 <= m <= TIMEOUT_STEPS:
        raise ValueError(f"max_steps must be in 1..{TIMEOUT_STEPS} control periods "
                         f"(the trial time-out), got {max_steps}")
    return m


def _rewards(res) -> np.ndarray:
    return (REWARD_GOAL * res.goal + REWARD_COLLISION * res.collision).astype(np.float64)


class SoccerShootEnv(gym.Env):
    """One shooting trial over a one-trial :class:`FastSim` (see the module docstring).

    Args:
        keeper_speed: the keeper's speed fraction of ``VMAX_MPS`` (0..1), default for episodes.
        difficulty: start difficulty (0..1), default for episodes.
        max_steps: truncate after this many control periods (default and maximum: the trial
            time-out, ``TIMEOUT_STEPS``).
        render_mode: must be None.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, keeper_speed: float = 0.0, difficulty: float = 1.0,
                 max_steps: int | None = None, render_mode: str | None = None) -> None:
        if render_mode is not None:
            raise ValueError(f"SoccerShootEnv does not render (render_mode={render_mode!r}); "
                             "use render_mode=None and sim.world.PybulletWorld.render for images")
        self.keeper_speed = float(_check_speed(keeper_speed))
        self.difficulty = _check_difficulty(difficulty)
        self.max_steps = _check_max_steps(max_steps)
        self.render_mode = None
        low, high = observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Discrete(NUM_ACTIONS)
        self._sim = FastSim(1, keeper_speed=self.keeper_speed, difficulty=self.difficulty)
        self._needs_reset = True

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a trial. ``options``: ``keeper_speed``, ``difficulty`` for this episode."""
        super().reset(seed=seed)
        options = _check_options(options)
        options.pop("reset_mask", None)
        speed = _check_speed(options.get("keeper_speed", self.keeper_speed))
        difficulty = _check_difficulty(options.get("difficulty", self.difficulty))
        self._sim.set_keeper_speed(speed)
        starts = sample_starts(self.np_random, 1, difficulty=difficulty)
        obs = self._sim.reset(starts)[0].astype(np.float32)
        self._needs_reset = False
        return obs, {"keeper_speed": float(speed), "difficulty": difficulty}

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ends)")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an int in 0..{NUM_ACTIONS - 1} "
                             f"(spec.kinematics.ACTIONS), got {action!r}")
        res = self._sim.step(np.array([int(action)], dtype=np.int64))
        terminated = bool(res.goal[0] or res.ball_out[0])
        truncated = not terminated and bool(res.timeout[0] or res.steps[0] >= self.max_steps)
        self._needs_reset = terminated or truncated
        info = {"goal": bool(res.goal[0]), "collision": bool(res.collision[0]),
                "ball_out": bool(res.ball_out[0]), "steps": int(res.steps[0])}
        return (res.features[0].astype(np.float32), float(_rewards(res)[0]), terminated,
                truncated, info)


class SoccerShootVectorEnv(VectorEnv):
    """``num_envs`` shooting trials as one batched :class:`FastSim`.

    Autoreset (gymnasium 1.x, ``metadata["autoreset_mode"]``):

    * ``NEXT_STEP`` (default): the ``step`` after a sub-environment's episode ended resets it
      (its action is ignored) and returns its first observation with reward 0 and
      ``terminated = truncated = False``.
    * ``SAME_STEP``: an ended sub-environment is reset in the same ``step``; the returned
      observation is the new episode's first, the last one is in ``info["final_obs"]``.
    * ``DISABLED``: the caller resets ended sub-environments with
      ``reset(options={"reset_mask": mask})``; stepping one that ended is an error.

    ``info`` holds arrays ``goal``, ``collision``, ``ball_out`` (bool) and ``steps`` (int), each
    with its gymnasium ``_key`` mask (False where the sub-environment was reset this step).

    Args:
        num_envs: number of trials.
        keeper_speed: speed fraction, scalar or ``(num_envs,)``; per-episode override in
            ``reset(options=...)`` (applies to the sub-environments reset then).
        difficulty: start difficulty, default for episodes.
        max_steps: truncation, as for :class:`SoccerShootEnv`.
        autoreset_mode: an :class:`gymnasium.vector.AutoresetMode` (or its value string).
    """

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 16, keeper_speed=0.0, difficulty: float = 1.0,
                 max_steps: int | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None) -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if render_mode is not None:
            raise ValueError(f"SoccerShootVectorEnv does not render (render_mode="
                             f"{render_mode!r}); use render_mode=None")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError as err:
            raise ValueError(f"autoreset_mode must be one of "
                             f"{[m.value for m in AutoresetMode]}, got {autoreset_mode!r}") from err
        self.num_envs = int(num_envs)
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.keeper_speed = np.broadcast_to(_check_speed(keeper_speed), (self.num_envs,)).copy()
        self.difficulty = _check_difficulty(difficulty)
        self.max_steps = _check_max_steps(max_steps)
        low, high = observation_bounds()
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Discrete(NUM_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._sim = FastSim(self.num_envs, keeper_speed=self.keeper_speed,
                            difficulty=self.difficulty)
        self._ended = np.zeros(self.num_envs, dtype=bool)
        self._obs = np.zeros((self.num_envs, FEATURE_DIM), dtype=np.float32)
        self._needs_reset = True

    def _reset_trials(self, mask: np.ndarray, options: dict) -> None:
        n = int(mask.sum())
        if n == 0:
            return
        if "keeper_speed" in options:
            s = np.broadcast_to(_check_speed(options["keeper_speed"]), (self.num_envs,))
            self._sim.set_keeper_speed(s, mask=mask)
        else:
            self._sim.set_keeper_speed(self.keeper_speed, mask=mask)
        d = _check_difficulty(options.get("difficulty", self.difficulty))
        starts = sample_starts(self.np_random, n, difficulty=d)
        self._obs[:] = self._sim.reset(starts, mask=mask)
        self._ended[mask] = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset all sub-environments (or ``options["reset_mask"]``, bool ``(num_envs,)``).

        ``seed`` (an int) seeds the one generator all sub-environments' starts come from.
        """
        if seed is not None and not isinstance(seed, int | np.integer):
            raise ValueError(f"seed must be an int (one generator for the batch), got {seed!r}")
        super().reset(seed=None if seed is None else int(seed))
        options = _check_options(options)
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape "
                                 f"({self.num_envs},), got {mask.dtype} {mask.shape}")
            if self._needs_reset and not mask.all():
                raise RuntimeError("the first reset() must reset every sub-environment")
        self._reset_trials(mask, options)
        self._needs_reset = False
        return self._obs.copy(), {}

    def step(self, actions):
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or a.dtype.kind not in "iu" or not np.all(
                (a >= 0) & (a < NUM_ACTIONS)):
            raise ValueError(f"actions must be integers in 0..{NUM_ACTIONS - 1} of shape "
                             f"({self.num_envs},), got {a.dtype} {a.shape}")
        restart = np.zeros(self.num_envs, dtype=bool)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            restart = self._ended.copy()
        elif self.autoreset_mode == AutoresetMode.DISABLED and self._ended.any():
            raise RuntimeError(f"sub-environments {np.flatnonzero(self._ended).tolist()} "
                               "ended; reset them with reset(options={'reset_mask': mask}) "
                               "(autoreset_mode DISABLED)")
        # Ended trials are frozen in FastSim; the restarting ones are reset after the step.
        res = self._sim.step(np.where(restart, 0, a).astype(np.int64))
        stepped = ~restart
        obs = res.features.astype(np.float32)
        terminated = stepped & (res.goal | res.ball_out)
        truncated = stepped & ~terminated & (res.timeout | (res.steps >= self.max_steps))
        rewards = np.where(stepped, _rewards(res), 0.0)
        infos: dict[str, Any] = {
            "goal": res.goal & stepped, "_goal": stepped.copy(),
            "collision": res.collision & stepped, "_collision": stepped.copy(),
            "ball_out": res.ball_out & stepped, "_ball_out": stepped.copy(),
            "steps": np.where(stepped, res.steps, 0), "_steps": stepped.copy(),
        }
        self._obs[:] = obs
        if restart.any():
            self._reset_trials(restart, {})
        ended = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and ended.any():
            final = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(ended):
                final[i] = obs[i].copy()
            infos["final_obs"], infos["_final_obs"] = final, ended.copy()
            self._reset_trials(ended, {})
        else:
            self._ended = ended
        return self._obs.copy(), rewards, terminated, truncated, infos


def register() -> None:
    """Register :data:`ENV_ID` with gymnasium (idempotent; done on import)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="learning.gym_env:SoccerShootEnv",
                     vector_entry_point="learning.gym_env:SoccerShootVectorEnv",
                     disable_env_checker=False)


register()

__all__ = ["ENV_ID", "SoccerShootEnv", "SoccerShootVectorEnv", "observation_bounds", "register"]
