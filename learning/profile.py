"""Learner set-ups ("profiles"): the world, the identification, the learner and its schedule,
defined once in a TOML file and read by every command that trains or evaluates.

A profile is a file ``configs/profiles/<name>.toml`` (or any path) with four sections:

* ``[world]``: the ball ``pocket`` (bool) and the ``keeper`` rule
  (:data:`sim.keeper.KEEPER_RULES`);
* ``[identify]``: the exploration behind the CVA models and the quantiser
  (:func:`learning.train.build_model`: ``starts``, ``trials``, ``steps``, ``thresholds``);
* ``[learner]``: the learner and its named departures (:class:`learning.train.TrainConfig`
  fields: ``hold_on``, ``alpha`` and its schedule, easy-mission levels, ...);
* ``[schedule]``: the run and the complexity schedule (``mode``, ``dim``, ``trials``,
  ``max_speed`` and the :class:`learning.curriculum.ComplexityScheduler` settings, one
  criterion per mode).

A key left out takes the default of the dataclass below (the paper's protocol where the paper
gives one); an unknown key, a wrong type or a bad value is a :class:`ProfileError` that names
the file, the section and the key. :meth:`Profile.replace` applies overrides
(``{"learner.alpha": 0.1}``), as the command lines' options do, through the same checks.
:meth:`Profile.train_config` and :meth:`Profile.identify_kwargs` are the only ways the commands
turn a profile into a run, so every command applies it the same way.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

#: where named profiles live (``--profile best`` = ``configs/profiles/best.toml``)
PROFILES_DIR = Path(__file__).resolve().parents[1] / "configs" / "profiles"
DEFAULT_PROFILE = "best"


class ProfileError(ValueError):
    """A profile file or override that cannot be used (the message says what to fix)."""


def _check(ok: bool, where: str, msg: str) -> None:
    if not ok:
        raise ProfileError(f"{where}: {msg}")


@dataclass(frozen=True)
class WorldSetup:
    """The world the learner is identified, trained and evaluated in."""

    pocket: bool = False  #: the learner's ball-pocket guides (``FastSim(pocket=...)``)
    keeper: str = "box"  #: the keeper's rule (:data:`sim.keeper.KEEPER_RULES`)

    def validate(self, where: str) -> None:
        from sim.keeper import KEEPER_RULES

        _check(isinstance(self.pocket, bool), where, f"pocket must be true or false, got "
               f"{self.pocket!r}")
        _check(self.keeper in KEEPER_RULES, where, f"keeper must be one of "
               f"{sorted(KEEPER_RULES)}, got {self.keeper!r}")


@dataclass(frozen=True)
class IdentifySetup:
    """Exploration at full keeper speed for the CVA models (:func:`learning.train.build_model`)."""

    starts: str = "full"  #: "full" or "mixed" (:data:`learning.train.IDENTIFY_STARTS`)
    trials: int = 600  #: exploration trials
    steps: int = 200  #: control periods per exploration trial
    thresholds: str = "tercile"  #: the quantiser's rule (:data:`learning.quantiser.RULES`)

    def validate(self, where: str) -> None:
        from learning.quantiser import RULES
        from learning.train import IDENTIFY_STARTS

        _check(self.starts in IDENTIFY_STARTS, where,
               f"starts must be one of {sorted(IDENTIFY_STARTS)}, got {self.starts!r}")
        _check(_is_int(self.trials) and self.trials >= 3, where,
               f"trials must be an integer >= 3, got {self.trials!r}")
        _check(_is_int(self.steps) and self.steps >= 30, where,
               f"steps must be an integer >= 30, got {self.steps!r}")
        _check(self.thresholds in RULES, where,
               f"thresholds must be one of {list(RULES)}, got {self.thresholds!r}")


@dataclass(frozen=True)
class LearnerSetup:
    """The learner and its named departures (fields of :class:`learning.train.TrainConfig`)."""

    learner: str = "modular"  #: "modular" (the paper's) or "plain"
    alpha: float = 0.05  #: learning rate (its start, with ``alpha_end``)
    alpha_end: float | None = None  #: departure: the rate falls linearly to this
    alpha_restart: bool = False  #: the fall starts again at each change of speed or dimension
    alpha_span: int | None = None  #: trials the fall lasts (None: the run, or what remains)
    gamma: float = 0.9
    epsilon: float = 0.1
    reward_collision: float = -0.3
    hold_cap: int = 20
    hold_on: dict | None = None  #: departure: leading components whose change ends a hold
    consistent: bool = False  #: departure: the consistent Bellman operator
    lam: float | None = None  #: departure: offline lambda-returns
    lem_levels: tuple = (0.0, 0.25, 0.5, 0.75, 1.0)  #: easy-mission start difficulties
    lem_max_trials: int = 4000  #: trials at an easy-mission level before moving on anyway
    batch: int = 1024  #: trials in flight

    def validate(self, where: str) -> None:
        _check(self.learner in ("modular", "plain"), where,
               f"learner must be 'modular' or 'plain', got {self.learner!r}")
        for name in ("alpha", "gamma", "epsilon"):
            v = getattr(self, name)
            _check(_is_num(v) and 0.0 <= v <= 1.0, where, f"{name} must be in [0, 1], got {v!r}")
        _check(self.alpha > 0, where, "alpha must be > 0")
        _check(self.alpha_end is None or (_is_num(self.alpha_end) and 0 <= self.alpha_end <= 1),
               where, f"alpha_end must be in [0, 1], got {self.alpha_end!r}")
        _check(isinstance(self.alpha_restart, bool), where, "alpha_restart must be true or false")
        _check(self.alpha_span is None or (_is_int(self.alpha_span) and self.alpha_span >= 1),
               where, f"alpha_span must be an integer >= 1, got {self.alpha_span!r}")
        _check((not self.alpha_restart and self.alpha_span is None) or self.alpha_end is not None,
               where, "alpha_restart and alpha_span need alpha_end (the rate they fall to)")
        _check(_is_num(self.reward_collision) and self.reward_collision <= 0, where,
               f"reward_collision must be <= 0, got {self.reward_collision!r}")
        _check(_is_int(self.hold_cap) and self.hold_cap >= 1, where,
               f"hold_cap must be an integer >= 1, got {self.hold_cap!r}")
        _check(self.hold_on is None or (isinstance(self.hold_on, dict) and all(
            k in ("ball", "goal", "keeper") and _is_int(v) and v >= 0
            for k, v in self.hold_on.items())), where,
            f"hold_on must be a table like {{ball = 1, goal = 2}}, got {self.hold_on!r}")
        _check(isinstance(self.consistent, bool), where, "consistent must be true or false")
        _check(self.lam is None or (_is_num(self.lam) and 0 <= self.lam <= 1), where,
               f"lam must be in [0, 1], got {self.lam!r}")
        _check(len(self.lem_levels) >= 1 and all(_is_num(d) and 0 <= d <= 1
                                                 for d in self.lem_levels), where,
               f"lem_levels must be start difficulties in [0, 1], got {self.lem_levels!r}")
        _check(_is_int(self.lem_max_trials) and self.lem_max_trials >= 1, where,
               f"lem_max_trials must be an integer >= 1, got {self.lem_max_trials!r}")
        _check(_is_int(self.batch) and self.batch >= 1, where,
               f"batch must be an integer >= 1, got {self.batch!r}")


@dataclass(frozen=True)
class ScheduleSetup:
    """The run and the paper's speed / dimension schedule."""

    mode: str = "proposed"  #: "fixed" or "proposed" (:data:`learning.curriculum.MODES`)
    dim: int = 1  #: starting keeper dimension
    trials: int = 80_000
    max_speed: float = 1.0  #: top of the speed schedule (fraction of vmax)
    speed_step: float = 0.1
    window: int = 1000  #: trials of the scheduler's success rate
    check_every: int = 100
    patience: int = 5000  #: trials without improvement before "stuck"
    min_gain: float = 0.02  #: what counts as an improvement of the windowed rate
    criterion_fixed: float = 0.8  #: the fixed-dimension mode's criterion (the paper's 80 %)
    criterion_proposed: float = 0.5  #: the proposed mode's criterion (the paper's 50 %)

    def validate(self, where: str) -> None:
        from learning.curriculum import MODES

        _check(self.mode in MODES, where, f"mode must be one of {list(MODES)}, got {self.mode!r}")
        _check(_is_int(self.dim) and 1 <= self.dim <= 4, where,
               f"dim must be an integer in 1..4, got {self.dim!r}")
        _check(_is_int(self.trials) and self.trials >= 100, where,
               f"trials must be an integer >= 100, got {self.trials!r}")
        for name in ("max_speed", "criterion_fixed", "criterion_proposed"):
            v = getattr(self, name)
            _check(_is_num(v) and 0 <= v <= 1, where, f"{name} must be in [0, 1], got {v!r}")
        _check(_is_num(self.speed_step) and 0 < self.speed_step <= 1, where,
               f"speed_step must be in (0, 1], got {self.speed_step!r}")
        for name in ("window", "check_every", "patience"):
            v = getattr(self, name)
            _check(_is_int(v) and v >= 1, where, f"{name} must be an integer >= 1, got {v!r}")
        _check(_is_num(self.min_gain) and self.min_gain >= 0, where,
               f"min_gain must be >= 0, got {self.min_gain!r}")

    def criterion(self, mode: str) -> float:
        return self.criterion_fixed if mode == "fixed" else self.criterion_proposed

    def scheduler(self, mode: str) -> dict:
        """Keyword arguments of :class:`learning.curriculum.ComplexityScheduler`."""
        return {"speed_step": self.speed_step, "criterion": self.criterion(mode),
                "window": self.window, "check_every": self.check_every,
                "patience": self.patience, "min_gain": self.min_gain}


SECTIONS = {"world": WorldSetup, "identify": IdentifySetup, "learner": LearnerSetup,
            "schedule": ScheduleSetup}


@dataclass(frozen=True)
class Profile:
    """One learner set-up (see the module docstring)."""

    name: str
    description: str = ""
    world: WorldSetup = field(default_factory=WorldSetup)
    identify: IdentifySetup = field(default_factory=IdentifySetup)
    learner: LearnerSetup = field(default_factory=LearnerSetup)
    schedule: ScheduleSetup = field(default_factory=ScheduleSetup)
    source: str = ""  #: the file it was read from ("" when built in code)

    def __post_init__(self) -> None:
        where = self.source or f"profile {self.name!r}"
        for sec in SECTIONS:
            getattr(self, sec).validate(f"{where} [{sec}]")

    # --- reading ------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, d: dict, source: str = "", name: str | None = None) -> Profile:
        where = source or "profile"
        unknown = sorted(set(d) - {"name", "description", *SECTIONS})
        _check(not unknown, where, f"unknown key(s) {unknown}; valid: name, description, "
               f"{', '.join(f'[{s}]' for s in SECTIONS)}")
        parts = {}
        for sec, klass in SECTIONS.items():
            raw = d.get(sec, {})
            _check(isinstance(raw, dict), where, f"[{sec}] must be a table")
            valid = [f.name for f in dataclasses.fields(klass)]
            bad = sorted(set(raw) - set(valid))
            _check(not bad, f"{where} [{sec}]", f"unknown key(s) {bad}; valid: {valid}")
            parts[sec] = klass(**{k: _from_toml(sec, k, v) for k, v in raw.items()})
        return cls(name=str(d.get("name", name or "unnamed")),
                   description=str(d.get("description", "")), source=source, **parts)

    @classmethod
    def load(cls, name_or_path: str | Path | None = None) -> Profile:
        """A profile by name (``configs/profiles/<name>.toml``) or by path."""
        path = resolve(name_or_path)
        try:
            d = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as err:
            raise ProfileError(f"{path}: not valid TOML ({err})") from err
        return cls.from_dict(d, str(path), path.stem)

    def to_dict(self) -> dict:
        """Every setting, JSON-able (what run records and summaries store)."""
        out = {"name": self.name, "description": self.description}
        for sec in SECTIONS:
            out[sec] = {k: (list(v) if isinstance(v, tuple) else v)
                        for k, v in dataclasses.asdict(getattr(self, sec)).items()}
        return out

    # --- overrides ------------------------------------------------------------------------
    def replace(self, overrides: dict | None = None, **kw) -> Profile:
        """A copy with ``{"section.key": value}`` overrides (checked as the file is)."""
        items = {**(overrides or {}), **{k.replace("__", "."): v for k, v in kw.items()}}
        parts = {sec: {} for sec in SECTIONS}
        for key, value in items.items():
            sec, _, name = key.partition(".")
            _check(sec in SECTIONS and name in {f.name for f in dataclasses.fields(
                SECTIONS[sec])}, f"profile {self.name!r}", f"unknown setting {key!r}")
            parts[sec][name] = _from_toml(sec, name, value)
        return dataclasses.replace(self, **{sec: dataclasses.replace(getattr(self, sec), **p)
                                            for sec, p in parts.items() if p})

    # --- use ------------------------------------------------------------------------------
    def identify_kwargs(self) -> dict:
        """Arguments of :func:`learning.train.build_model` (besides ``seed``)."""
        i, w = self.identify, self.world
        return {"n_trials": i.trials, "steps": i.steps, "starts": i.starts,
                "thresholds": i.thresholds, "pocket": w.pocket, "keeper": w.keeper}

    def train_config(self, seed: int = 0, **overrides):
        """The :class:`learning.train.TrainConfig` of a run of this profile; ``overrides``
        are TrainConfig fields (``mode``, ``dim``, ``speed``, ``max_speed``, ``trials``,
        ``carry_values``, ...) set by a variant of the sweep."""
        from learning.train import TrainConfig

        s, ln = self.schedule, self.learner
        mode = overrides.pop("mode", s.mode)
        kw = {"mode": mode, "dim": s.dim, "trials": s.trials, "seed": int(seed),
              "batch": ln.batch, "alpha": ln.alpha, "alpha_end": ln.alpha_end,
              "alpha_restart": ln.alpha_restart, "alpha_span": ln.alpha_span,
              "gamma": ln.gamma, "epsilon": ln.epsilon, "reward_collision": ln.reward_collision,
              "hold_cap": ln.hold_cap, "hold_on": None if ln.hold_on is None else dict(ln.hold_on),
              "consistent": ln.consistent, "lam": ln.lam, "learner": ln.learner,
              "lem": True, "lem_levels": tuple(ln.lem_levels),
              "lem_max_trials": ln.lem_max_trials, "max_speed": s.max_speed,
              "pocket": self.world.pocket, "keeper": self.world.keeper,
              "scheduler": s.scheduler(mode), "profile": self.name}
        bad = sorted(set(overrides) - {f.name for f in dataclasses.fields(TrainConfig)})
        if bad:
            raise ProfileError(f"unknown TrainConfig field(s) {bad}")
        kw.update(overrides)
        return TrainConfig(**kw)


def resolve(name_or_path: str | Path | None) -> Path:
    """The file of a profile name or path (a clear error when there is none)."""
    arg = DEFAULT_PROFILE if name_or_path is None else str(name_or_path)
    p = Path(arg)
    if p.suffix != ".toml" and "/" not in arg:
        p = PROFILES_DIR / f"{arg}.toml"
    if not p.is_file():
        names = sorted(q.stem for q in PROFILES_DIR.glob("*.toml"))
        raise ProfileError(f"no profile {arg!r} ({p} does not exist); use one of {names} or "
                           "a path to a .toml file")
    return p


def names() -> list[str]:
    """The named profiles shipped in ``configs/profiles``."""
    return sorted(q.stem for q in PROFILES_DIR.glob("*.toml"))


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _from_toml(sec: str, key: str, v):
    """TOML arrays as tuples (dataclass fields are hashable), tables as dicts; ints for
    float fields are fine (``alpha = 0`` in a file)."""
    if isinstance(v, list):
        return tuple(v)
    if isinstance(v, dict):
        return dict(v)
    return v
