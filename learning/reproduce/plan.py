"""What the reproduction sweep runs: the variants, the evaluation, and the run list.

For every seed: one identification from that seed's own exploration at full keeper speed
(CVA models + quantiser, the paper's steps 1-2, sized by the profile's ``[identify]``), then
one training run per variant on that seed's model, every run of the profile's length
(80,000 trials, the paper's), every rate from the full start distribution (easy missions
are part of each run; their bins are left out of the rates):

==================  ========  ===  ===============================================================
variant             mode      dim  what it is
==================  ========  ===  ===============================================================
``fixed-k1..k4``    fixed     k    Figures 4-7: keeper dimension fixed, speed raised at the fixed
                                   criterion or when stuck (claims C1-C6)
``proposed``        proposed  1    Figure 8: start at k = 1, the proposed criterion, add an axis
                                   when stuck, Q-values carried over (claim C7)
``proposed-reset``  proposed  1    the same schedule, Q reset to 0 at each added axis (claim C8)
``speed0-only``     proposed  1    the same learner and schedule, the keeper never faster than 0
``direct-0.2``      proposed  1    the same learner and schedule at keeper speed 0.2 throughout
``direct-0.4``      proposed  1    ... at 0.4 throughout
==================  ========  ===  ===============================================================

The last three are the baselines of the premise (complexity control helps): at 0.2 and 0.4
vmax the proposed schedule's final policy must beat the learner trained at speed 0 only and
the learner trained directly at that speed, with the same number of trials.

After each run its final frozen policy is evaluated (:class:`EvalPlan`: keeper speeds 0, 0.1,
..., 1.0, 2,000 trials each from the full starts, greedy and with the learner's exploration),
and per seed the same evaluation runs three controllers that learn nothing (always forward,
uniform random, the hand-written feature controller).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

#: TrainConfig overrides of each variant (the rest comes from the profile)
VARIANTS: dict[str, dict] = {
    "fixed-k1": {"mode": "fixed", "dim": 1},
    "fixed-k2": {"mode": "fixed", "dim": 2},
    "fixed-k3": {"mode": "fixed", "dim": 3},
    "fixed-k4": {"mode": "fixed", "dim": 4},
    "proposed": {"mode": "proposed", "dim": 1},
    "proposed-reset": {"mode": "proposed", "dim": 1, "carry_values": False},
    "speed0-only": {"mode": "proposed", "dim": 1, "max_speed": 0.0},
    "direct-0.2": {"mode": "proposed", "dim": 1, "speed": 0.2, "max_speed": 0.2},
    "direct-0.4": {"mode": "proposed", "dim": 1, "speed": 0.4, "max_speed": 0.4},
}
FIXED_VARIANTS = ("fixed-k1", "fixed-k2", "fixed-k3", "fixed-k4")
#: the premise's comparison: the learner trained directly at each of these speeds
DIRECT_SPEEDS = {"direct-0.2": 0.2, "direct-0.4": 0.4}
#: the expert's tables on each seed's own model (``learning.baselines.expert_table``), acted on
#: with the learner's hold rule and with any change of the discrete state ending a hold
TABLE_BASELINES = ("expert-table", "expert-table-nohold")
#: the controllers evaluated beside the learned policies (:mod:`learning.baselines`)
BASELINES = ("forward", "random", "expert") + TABLE_BASELINES
#: keeper speeds the expert's tables are evaluated at (those of the evaluation plan among
#: them): speed 0 and the premise's speeds, where the report sets them beside the learners
TABLE_SPEEDS = (0.0, 0.2, 0.4)

QUICK_TRIALS = 300  #: trials per run of ``--quick``
QUICK_SEEDS = 2  #: ``--quick`` runs at most this many seeds
QUICK_IDENTIFY_TRIALS = 150  #: ``--quick``: exploration trials per seed
TARGET_DIFFICULTY = 1.0  #: every rate is measured at the full start distribution


@dataclass(frozen=True)
class EvalPlan:
    """The evaluation of every final policy and baseline: ``trials`` trials from the full
    starts at each of ``speeds``, greedy (as the robot acts) and with the learner's
    exploration rate (as trained)."""

    speeds: tuple[float, ...] = tuple(round(0.1 * i, 1) for i in range(11))
    trials: int = 2000

    def __post_init__(self) -> None:
        if not self.speeds or any(not 0.0 <= s <= 1.0 for s in self.speeds):
            raise ValueError(f"evaluation speeds must be fractions of vmax in [0, 1], got "
                             f"{self.speeds}")
        if self.trials < 1:
            raise ValueError(f"evaluation trials must be >= 1, got {self.trials}")


QUICK_EVAL = EvalPlan(speeds=(0.0, 0.2, 0.4), trials=200)


@dataclass(frozen=True)
class RunSpec:
    """One training run of the sweep.

    Attributes:
        seed: the seed (also selects the seed's model).
        variant: a key of :data:`VARIANTS`.
        trials: training trials.
        profile: the learner set-up (:meth:`learning.profile.Profile.to_dict`).
        evaluation: the final policy's evaluation.
    """

    seed: int
    variant: str
    trials: int
    profile: dict
    evaluation: EvalPlan = field(default_factory=EvalPlan)

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"unknown variant {self.variant!r}; valid: {', '.join(VARIANTS)}")
        if self.trials < 100:
            raise ValueError(f"a run needs at least 100 trials (one bin), got {self.trials}")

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
    """The whole sweep: seeds x variants of one profile, and the evaluation."""

    seeds: tuple[int, ...]
    trials: int
    profile: dict
    variants: tuple[str, ...] = tuple(VARIANTS)
    evaluation: EvalPlan = field(default_factory=EvalPlan)
    baselines: tuple[str, ...] = BASELINES
    quick: bool = False

    def __post_init__(self) -> None:
        if not self.seeds:
            raise ValueError("the sweep needs at least one seed")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct, got {self.seeds}")
        for v in self.variants:
            if v not in VARIANTS:
                raise ValueError(f"unknown variant {v!r}; valid: {', '.join(VARIANTS)}")
        for b in self.baselines:
            if b not in BASELINES:
                raise ValueError(f"unknown baseline {b!r}; valid: {', '.join(BASELINES)}")

    def runs(self) -> list[RunSpec]:
        return [RunSpec(s, v, self.trials, self.profile, self.evaluation)
                for s in self.seeds for v in self.variants]

    def to_dict(self) -> dict:
        return asdict(self)


def make_plan(profile, n_seeds: int = 5, quick: bool = False, trials: int | None = None,
              first_seed: int = 0, variants=None, eval_trials: int | None = None) -> SweepPlan:
    """The plan of ``soccerbot reproduce`` for a :class:`learning.profile.Profile`.

    ``quick`` is the first look in about a minute: at most :data:`QUICK_SEEDS` seeds,
    :data:`QUICK_TRIALS` trials per run, :data:`QUICK_IDENTIFY_TRIALS` exploration trials,
    and :data:`QUICK_EVAL`. Its runs are far too short to leave the easy missions, so its
    claims read "no data".
    """
    if n_seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {n_seeds}")
    if quick:
        n_seeds = min(n_seeds, QUICK_SEEDS)
        profile = profile.replace({"identify.trials": QUICK_IDENTIFY_TRIALS})
    ev = QUICK_EVAL if quick else EvalPlan()
    if eval_trials is not None:
        ev = EvalPlan(ev.speeds, int(eval_trials))
    return SweepPlan(
        seeds=tuple(range(first_seed, first_seed + n_seeds)),
        trials=int(trials or (QUICK_TRIALS if quick else profile.schedule.trials)),
        profile=profile.to_dict(),
        variants=tuple(variants or VARIANTS),
        evaluation=ev,
        quick=quick,
    )
