"""What the reproduction sweep runs: the variants, their sizes, and the run list.

For every seed: one identification (exploration at full keeper speed -> CVA models +
quantiser, the paper's steps 1-2), then one training run per variant on that seed's model:

=================  ==========  ===  ======================================================
variant            mode        dim  what it is
=================  ==========  ===  ======================================================
``fixed-k1..k4``   fixed       k    Figures 4-7: keeper dimension fixed, speed raised at
                                    80 % success or when stuck (claims C1-C6)
``proposed``       proposed    1    Figure 8: start at k = 1, 50 % criterion, add an axis
                                    when stuck, Q-values carried over (claim C7)
``proposed-reset`` proposed    1    the same schedule with Q reset to 0 each time an axis
                                    is added (claim C8)
=================  ==========  ===  ======================================================

Sizes (decisions): the paper's x axis runs to 80,000 trials; on a 2-core machine the full
sweep (5 seeds x 6 runs) should take about 5 minutes, about 20 core-seconds per run, so the
default run is :data:`FULL_TRIALS` trials (measured: 208 s for the whole sweep with the numba
fast simulator), and the scheduler's window and patience are scaled with the run
length by :func:`scheduler_settings` (the paper gives the criteria, not the window). ``--trials``
restores the paper's length on a bigger machine or a Ray cluster.

Start distribution (a named departure): the learner does not score from the full start
distribution (``sim.rules.sample_starts`` difficulty 1) within a few thousand trials (it
needs tens of thousands, see LEARNING-NOTES), so the default sweep draws every start at
difficulty :data:`FULL_DIFFICULTY` (the easiest missions: ball about 1 m before the goal,
learner behind it); every performance number is measured there. A harder target difficulty
is reached through Learning from Easy Missions (:func:`lem_levels`), whose level test
(``learning.curriculum.EasyMissions``: 60 % over 300 trials, else 4,000 trials per level)
is sized for long runs: in a 1,500-trial run at target 0.25, k = 1 never left level 0.
``--difficulty 1 --trials 80000`` is the paper-sized experiment.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

VARIANTS: dict[str, dict] = {
    "fixed-k1": {"mode": "fixed", "dim": 1, "carry_values": True},
    "fixed-k2": {"mode": "fixed", "dim": 2, "carry_values": True},
    "fixed-k3": {"mode": "fixed", "dim": 3, "carry_values": True},
    "fixed-k4": {"mode": "fixed", "dim": 4, "carry_values": True},
    "proposed": {"mode": "proposed", "dim": 1, "carry_values": True},
    "proposed-reset": {"mode": "proposed", "dim": 1, "carry_values": False},
}
FIXED_VARIANTS = ("fixed-k1", "fixed-k2", "fixed-k3", "fixed-k4")

FULL_TRIALS = 10_000  #: trials per run of the full sweep (see the module docstring)
QUICK_TRIALS = 300  #: trials per run of ``--quick``
QUICK_SEEDS = 2  #: ``--quick`` runs at most this many seeds
FULL_DIFFICULTY = 0.0  #: start difficulty of the sweep (module docstring)
QUICK_DIFFICULTY = 0.0  #: ``--quick``: the easiest starts, learnable without easy missions
#: Learning from Easy Missions levels of the learner (learning.train.TrainConfig default)
LEM_LEVELS = (0.0, 0.25, 0.5, 0.75, 1.0)
FULL_EXPLORATION = {"n_trials": 300, "steps": 150}  #: identification data per seed
QUICK_EXPLORATION = {"n_trials": 120, "steps": 120}


def scheduler_settings(trials: int, batch: int = 1) -> dict:
    """Scheduler window/patience for a run of ``trials`` trials, ``batch`` in flight.

    The scheduler of :mod:`learning.curriculum` defaults to a 1,000-trial window and a
    5,000-trial patience, sized for 80,000-trial runs; shorter runs get proportionally shorter
    ones (window = trials / 20, patience = trials / 8), clamped to [100, 1000] and
    [300, 5000], so that a run sees several speed levels. The scheduler is fed trials in
    the order they *finish*, and with ``batch`` trials in flight the quickest (mostly goals)
    finish first, so a window shorter than about two batches overstates the success rate:
    the window is at least ``2 * batch`` (rounded up to 100).
    """
    if trials < 1 or batch < 1:
        raise ValueError(f"trials and batch must be >= 1, got {trials}, {batch}")
    window = int(min(1000, max(100, round(trials / 20, -2))))
    window = max(window, int(-(-2 * batch // 100) * 100))
    patience = int(min(5000, max(300, round(trials / 8, -2))))
    return {"window": window, "check_every": 100, "patience": patience}


def lem_levels(difficulty: float) -> tuple[float, ...]:
    """Easy-missions levels ending at the sweep's start ``difficulty`` (the learner's levels
    below it, then it)."""
    if not 0.0 <= difficulty <= 1.0:
        raise ValueError(f"--difficulty must be in [0, 1], got {difficulty}")
    return tuple(d for d in LEM_LEVELS if d < difficulty - 1e-9) + (float(difficulty),)


@dataclass(frozen=True)
class RunSpec:
    """One training run of the sweep.

    Attributes:
        seed: the seed (also selects the seed's model).
        variant: a key of :data:`VARIANTS`.
        trials: training trials.
        batch: trials simulated at once.
        eval_trials: trials of the frozen-policy evaluation at the end (0 = none).
        difficulty: start difficulty the run ends its easy missions at and is measured at.
        lem: Learning from Easy Missions on (the learner's protocol, :mod:`learning.train`);
            off = every start at ``difficulty`` from the first trial.
        scheduler: extra scheduler arguments (:func:`scheduler_settings`).
    """

    seed: int
    variant: str
    trials: int
    batch: int = 256
    eval_trials: int = 200
    difficulty: float = FULL_DIFFICULTY
    lem: bool = True
    scheduler: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"unknown variant {self.variant!r}; valid: {', '.join(VARIANTS)}")
        if self.trials < 100:
            raise ValueError(f"a run needs at least 100 trials (one bin), got {self.trials}")
        lem_levels(self.difficulty)

    @property
    def run_id(self) -> str:
        return f"{self.variant}-s{self.seed}"

    @property
    def settings(self) -> dict:
        return dict(VARIANTS[self.variant])

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class SweepPlan:
    """The whole sweep: seeds x variants, sizes, and the identification data per seed."""

    seeds: tuple[int, ...]
    trials: int
    variants: tuple[str, ...] = tuple(VARIANTS)
    exploration: dict = field(default_factory=lambda: dict(FULL_EXPLORATION))
    batch: int = 128
    eval_trials: int = 0
    difficulty: float = FULL_DIFFICULTY
    lem: bool = True
    quick: bool = False

    def __post_init__(self) -> None:
        if not self.seeds:
            raise ValueError("the sweep needs at least one seed")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct, got {self.seeds}")
        for v in self.variants:
            if v not in VARIANTS:
                raise ValueError(f"unknown variant {v!r}; valid: {', '.join(VARIANTS)}")

    def runs(self) -> list[RunSpec]:
        sched = scheduler_settings(self.trials, self.batch)
        return [RunSpec(s, v, self.trials, self.batch, self.eval_trials, self.difficulty,
                        self.lem, sched) for s in self.seeds for v in self.variants]

    def to_dict(self) -> dict:
        return asdict(self)


def make_plan(n_seeds: int = 5, quick: bool = False, trials: int | None = None,
              first_seed: int = 0, variants=None, batch: int | None = None,
              difficulty: float | None = None) -> SweepPlan:
    """The default plan.

    ``quick`` is the one-minute first look: at most :data:`QUICK_SEEDS` seeds,
    :data:`QUICK_TRIALS` trials per run, less identification data, and the easiest starts
    (:data:`QUICK_DIFFICULTY`) without easy missions (they need more trials than a quick run
    has). Neither runs the per-run frozen-policy evaluation (``eval_trials``; the claims use
    the training curves, and ``soccerbot evaluate`` measures a policy on its own).
    """
    if n_seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {n_seeds}")
    if quick:
        n_seeds = min(n_seeds, QUICK_SEEDS)
    default = QUICK_TRIALS if quick else FULL_TRIALS
    return SweepPlan(
        seeds=tuple(range(first_seed, first_seed + n_seeds)),
        trials=int(trials or default),
        variants=tuple(variants or VARIANTS),
        exploration=dict(QUICK_EXPLORATION if quick else FULL_EXPLORATION),
        batch=int(batch or 128),
        eval_trials=0,
        difficulty=(QUICK_DIFFICULTY if quick else FULL_DIFFICULTY) if difficulty is None
        else float(difficulty),
        lem=not quick,
        quick=quick,
    )
