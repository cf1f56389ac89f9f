"""Complexity control (the paper's Section 3 algorithm) and Learning from Easy Missions.

:class:`ComplexityScheduler` is fed every finished trial's outcome, in start order (the
trainer's :class:`learning.train.StartOrder`), and decides when to raise the goalkeeper's
speed (from 0 in steps of 0.1 vmax) or, in the proposed mode, to add a state axis instead.
It records every change ``(trial, speed, dim, reason)``, ``trial`` on the run's own count
of trials (the count of its bins, easy missions included).

The settings come from the learner's profile (``[schedule]`` of ``configs/profiles/*.toml``:
window, patience, one criterion per mode). The patience is sized to the learner: the trials
it needs to plateau at one setting from the full starts, measured on the reproduction's
speed0-only runs (:func:`learning.reproduce.summary.schedule_sizing`).

Decisions (the paper gives the criteria, not the test; this is the documented test):
    * Success rate = goals over the last ``window`` trials finished at the current setting
      (trials are counted only from the change on; at least ``window`` of them before any
      decision). It is checked every ``check_every`` trials.
    * Criterion reached (``rate >= criterion``: 0.8 in the fixed mode, 0.5 in the proposed
      one) -> raise the speed by ``speed_step``.
    * "No improvement": the best windowed rate seen at this setting has not grown by at least
      ``min_gain`` (absolute) for ``patience`` trials. Then the fixed mode raises the speed;
      the proposed mode adds an axis (``dim + 1``), or, at the full dimension, raises the
      speed.
    * At the top speed nothing more changes (the scheduler is ``finished`` once the criterion
      is reached or learning is stuck there).

:class:`EasyMissions` is the start-difficulty schedule of Asada et al. 1996 (the seed's [3]):
``difficulty`` (of :func:`sim.rules.sample_starts`) rises through ``levels`` when the success
rate over ``window`` trials at a level reaches ``criterion``, or after ``max_trials`` there.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

MODES = ("fixed", "proposed")


@dataclass(frozen=True)
class Change:
    """One change of the setting, after ``trial`` trials had finished."""

    trial: int
    speed: float
    dim: int
    reason: str  # "start", "criterion", "stuck", "stuck->axis"


def _push(sched, success) -> None:
    """Append one outcome to ``sched._recent`` (a bounded deque), keeping ``sched._hits``.

    The rate ``_hits / len`` equals the ``np.mean`` of the window it replaced (a count of
    0/1 values divided by the length, both exact), so the decisions are the same.
    """
    if not sched._recent.maxlen:
        return
    if len(sched._recent) == sched._recent.maxlen:
        sched._hits -= sched._recent[0]
    sched._recent.append(bool(success))
    sched._hits += bool(success)


class ComplexityScheduler:
    """The paper's speed / dimension schedule.

    Args:
        mode: ``"fixed"`` (criterion 0.8, never changes the dimension) or ``"proposed"``
            (criterion 0.5, adds an axis when stuck).
        dim: starting keeper dimension. max_dim: the model's keeper order.
        speed: starting keeper speed fraction; speed_step, max_speed: the schedule.
        criterion: overrides the mode's default.
    """

    def __init__(self, mode: str, dim: int, max_dim: int, speed: float = 0.0,
                 speed_step: float = 0.1, max_speed: float = 1.0,
                 criterion: float | None = None, window: int = 1000, check_every: int = 100,
                 patience: int = 5000, min_gain: float = 0.02) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if not 1 <= dim <= max_dim:
            raise ValueError(f"dimension must be in 1..{max_dim}, got {dim}")
        if window < 1 or check_every < 1 or patience < 1:
            raise ValueError("window, check_every and patience must be >= 1")
        self.mode = mode
        self.dim, self.max_dim = int(dim), int(max_dim)
        self.speed, self.speed_step, self.max_speed = float(speed), speed_step, max_speed
        self.criterion = (0.8 if mode == "fixed" else 0.5) if criterion is None else criterion
        self.window, self.check_every = int(window), int(check_every)
        self.patience, self.min_gain = int(patience), float(min_gain)
        self.trials = 0
        self.finished = False
        self.changes: list[Change] = [Change(0, self.speed, self.dim, "start")]
        self._at = 0
        self._new_level()

    def _new_level(self) -> None:
        self._recent: deque[bool] = deque(maxlen=self.window)
        self._hits = 0  #: successes in ``_recent`` (a running count: exact, no array per trial)
        self._since_change = 0
        self._best = -1.0
        self._best_at = 0

    def rate(self) -> float:
        """Success rate over the current window (nan before any trial at this setting)."""
        return self._hits / len(self._recent) if self._recent else float("nan")

    def record(self, success: bool, trial: int | None = None) -> Change | None:
        """Feed one finished trial; returns the change it triggered, if any.

        ``trial``: the run's trial count to log a change at (the count of the run's bins,
        which includes trials the scheduler is not fed, e.g. easy missions); default the
        trials fed to this scheduler.
        """
        self.trials += 1
        self._at = self.trials if trial is None else int(trial)
        _push(self, success)
        self._since_change += 1
        if self.finished or self._since_change < self.window:
            return None
        if self._since_change % self.check_every:
            return None
        rate = self.rate()
        if rate >= self._best + self.min_gain:
            self._best, self._best_at = rate, self._since_change
        if rate >= self.criterion:
            return self._raise_speed("criterion")
        if self._since_change - self._best_at >= self.patience:
            if self.mode == "proposed" and self.dim < self.max_dim:
                self.dim += 1
                return self._log("stuck->axis")
            return self._raise_speed("stuck")
        return None

    def _raise_speed(self, reason: str) -> Change | None:
        if self.speed + self.speed_step > self.max_speed + 1e-9:
            self.finished = True
            return None
        self.speed = round(self.speed + self.speed_step, 10)
        return self._log(reason)

    def _log(self, reason: str) -> Change:
        ch = Change(self._at, self.speed, self.dim, reason)
        self.changes.append(ch)
        self._new_level()
        return ch


class EasyMissions:
    """Start-difficulty schedule (Learning from Easy Missions)."""

    def __init__(self, levels=(0.0, 0.25, 0.5, 0.75, 1.0), criterion: float = 0.6,
                 window: int = 300, max_trials: int = 4000) -> None:
        if not levels or any(not 0 <= d <= 1 for d in levels):
            raise ValueError(f"levels must be difficulties in [0, 1], got {levels}")
        self.levels = tuple(float(d) for d in levels)
        self.criterion, self.window, self.max_trials = criterion, int(window), int(max_trials)
        self.level = 0
        self.trials = 0
        self.changes: list[tuple[int, float]] = [(0, self.levels[0])]
        self._recent: deque[bool] = deque(maxlen=self.window)
        self._hits = 0
        self._at_level = 0

    @property
    def difficulty(self) -> float:
        return self.levels[self.level]

    @property
    def done(self) -> bool:
        return self.level == len(self.levels) - 1

    def record(self, success: bool, trial: int | None = None) -> bool:
        """Feed one finished trial; True when the difficulty rose (logged at ``trial``, the
        run's trial count, default the trials fed here)."""
        self.trials += 1
        if self.done:
            return False
        _push(self, success)
        self._at_level += 1
        full = len(self._recent) == self.window > 0
        if (full and self._hits / self.window >= self.criterion) or \
                self._at_level >= self.max_trials:
            self.level += 1
            self.changes.append((self.trials if trial is None else int(trial), self.difficulty))
            self._recent.clear()
            self._hits = 0
            self._at_level = 0
            return True
        return False
