"""Result files of the sweep, read back, and the pure statistics the report and figures use.

Layout of a sweep's output folder::

    OUT/plan.json                 the plan (seeds, trials, variants, sizes)
    OUT/runs/<variant>-s<seed>.json   one run record per run (learning.reproduce.adapter)
    OUT/policies/<variant>-s<seed>.npz  the learned policy of that run
    OUT/models/seed<seed>/        the seed's model folder (CVA models + quantiser)
    OUT/baselines/baselines-s<seed>.json  the controllers that learn nothing, evaluated
    OUT/closedloop/*.json         closed-loop checks (``soccerbot evaluate``)
    OUT/summary.json              the machine-readable summary (:mod:`learning.reproduce.summary`)
    OUT/figures/*.png, OUT/REPORT.md

Conventions (decisions, used by every claim):
    * A bin is 100 trials in start order. Bins that are not at the run's target start
      difficulty (Learning from Easy Missions still running) are excluded from every
      "performance" number; they are drawn, shaded, in the figures.
    * "Smoothed" success = the running mean over the last :data:`SMOOTH_BINS` bins (all of
      them at full difficulty); a run's *best* success is the maximum of it.
    * Trials to a level = the trial count at the end of the first bin where the smoothed
      success reaches the level; a run that never does is censored at ``trials + 100`` (it
      ranks last in the rank tests, which is what a censored time should do there).
    * A speed level is a bin whose mean keeper speed is a multiple of 0.1 (bins that straddle
      a change are left out); a run's *settled* rate at a speed = the mean over its last
      :data:`SETTLE_BINS` bins at that speed (at least 2).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from learning.reproduce.adapter import BASELINE_SCHEMA, RUN_SCHEMA

SMOOTH_BINS = 5
SETTLE_BINS = 5
MIN_SETTLE_BINS = 2


class ResultError(ValueError):
    """A result file that cannot be read as a run record."""


@dataclass
class Run:
    """One run record (arrays are per 100-trial bin)."""

    run_id: str
    seed: int
    variant: str
    trials: int
    bin_end: np.ndarray
    success: np.ndarray
    collision: np.ndarray
    speed: np.ndarray
    dim: np.ndarray
    difficulty: np.ndarray
    changes: list = field(default_factory=list)
    evaluation: list = field(default_factory=list)  #: the final policy's grid rows
    wall_s: float = float("nan")
    path: Path | None = None
    target_difficulty: float = 1.0

    @property
    def full(self) -> np.ndarray:
        """Bins at the run's target start difficulty (easy missions over)."""
        return self.difficulty >= self.target_difficulty - 1e-9

    @property
    def left_easy_missions(self) -> bool:
        """Whether the run has a smoothed rate's worth of bins at the target difficulty; the
        final policy of a run that never got there is not a measurement of the set-up."""
        return int(self.full.sum()) >= SMOOTH_BINS


def load_run(path) -> Run:
    """Read one run record (clear error on anything else)."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ResultError(f"cannot read run record {path}: {err}") from err
    if d.get("schema") != RUN_SCHEMA:
        raise ResultError(f"{path} is not a {RUN_SCHEMA} record (schema {d.get('schema')!r})")
    try:
        b = d["bins"]
        n = len(b["trial"])
        arr = {k: np.asarray(b[k], float) for k in ("trial", "success", "collision", "speed",
                                                    "dim")}
        diff = np.asarray(b.get("difficulty", [1.0] * n), float)
        if any(len(a) != n for a in (*arr.values(), diff)):
            raise ResultError(f"{path}: the bin arrays have different lengths")
        return Run(d["run_id"], int(d["seed"]), d["variant"], int(d["trials"]), arr["trial"],
                   arr["success"], arr["collision"], arr["speed"], arr["dim"].astype(int), diff,
                   list(d.get("changes", [])), _grid_rows(d.get("evaluation"), path),
                   float(d.get("wall_s", float("nan"))), path,
                   float(d.get("target_difficulty", 1.0)))
    except KeyError as err:
        raise ResultError(f"{path}: run record lacks {err}") from err


def load_runs(out) -> list[Run]:
    """Every run record under ``OUT/runs`` (sorted by variant, seed)."""
    folder = Path(out) / "runs"
    paths = sorted(folder.glob("*.json"))
    if not paths:
        raise ResultError(f"no run records in {folder}; run `soccerbot reproduce --out {out}`")
    runs = [load_run(p) for p in paths]
    return sorted(runs, key=lambda r: (r.variant, r.seed))


def _grid_rows(rows, path) -> list:
    """The evaluation grid of a record (rows of keeper_speed, mode, success, collision,
    trials); a record without one has an empty grid."""
    if not rows:
        return []
    if not isinstance(rows, list) or any(
            not isinstance(r, dict) or not {"keeper_speed", "mode", "success", "collision",
                                            "trials"} <= set(r) for r in rows):
        raise ResultError(f"{path}: 'evaluation' must be a list of rows with keeper_speed, "
                          "mode, success, collision and trials")
    return rows


def _records(folder: Path, what: str) -> list[tuple[Path, dict]]:
    """Every JSON record in ``folder`` (none when it does not exist), a clear error for a file
    that is not JSON."""
    out = []
    for p in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            out.append((p, json.loads(p.read_text())))
        except (OSError, json.JSONDecodeError) as err:
            raise ResultError(f"cannot read {what} record {p}: {err}") from err
    return out


def load_baselines(out) -> list[dict]:
    """The baseline records under ``OUT/baselines`` (may be none)."""
    recs = []
    for p, d in _records(Path(out) / "baselines", "baseline"):
        if d.get("schema") != BASELINE_SCHEMA:
            raise ResultError(f"{p} is not a {BASELINE_SCHEMA} record")
        for rows in d.get("evaluation", {}).values():
            _grid_rows(rows, p)
        recs.append(d)
    return recs


def grid_value(rows: list, speed: float, mode: str, key: str = "success") -> float:
    """One rate of an evaluation grid (NaN when the grid has no such row)."""
    for r in rows:
        if abs(float(r["keeper_speed"]) - speed) < 1e-9 and r["mode"] == mode:
            return float(r[key])
    return float("nan")


def by_variant(runs: list[Run]) -> dict[str, list[Run]]:
    out: dict[str, list[Run]] = {}
    for r in runs:
        out.setdefault(r.variant, []).append(r)
    return out


def load_closedloop(out) -> list[dict]:
    """Closed-loop check records under ``OUT/closedloop`` (may be none)."""
    return [{**d, "_path": str(p)} for p, d in _records(Path(out) / "closedloop", "closed-loop")]


# --- pure statistics ---------------------------------------------------------------------------
def smoothed(values: np.ndarray, valid: np.ndarray, window: int = SMOOTH_BINS) -> np.ndarray:
    """Trailing running mean over ``window`` bins; NaN where any of them is not ``valid``."""
    v = np.where(valid, values, np.nan).astype(float)
    out = np.full(len(v), np.nan)
    for i in range(window - 1, len(v)):
        w = v[i - window + 1:i + 1]
        if np.all(np.isfinite(w)):
            out[i] = w.mean()
    return out


def best_success(run: Run) -> float:
    """Best smoothed success at full difficulty (NaN if no full window)."""
    s = smoothed(run.success, run.full)
    return float(np.nanmax(s)) if np.isfinite(s).any() else float("nan")


def trials_to_level(run: Run, level: float, after_trial: float = 0.0) -> float:
    """First bin end (trials) where smoothed success >= ``level`` (censored: trials + 100)."""
    s = smoothed(run.success, run.full)
    hit = np.flatnonzero((s >= level - 1e-12) & (run.bin_end > after_trial))
    return float(run.bin_end[hit[0]]) if len(hit) else float(run.trials + 100)


def reached(run: Run, level: float) -> bool:
    return trials_to_level(run, level) <= run.trials


def speed_levels(run: Run) -> np.ndarray:
    """Per bin the speed level (multiple of 0.1) or NaN for a straddling bin."""
    lv = np.round(run.speed * 10) / 10
    return np.where(np.abs(run.speed - lv) < 1e-6, lv, np.nan)


def settled_by_speed(run: Run) -> dict[float, tuple[float, float]]:
    """``{speed: (success, collision)}`` settled rates at full difficulty (module doc)."""
    lv = speed_levels(run)
    out = {}
    for s in np.unique(lv[np.isfinite(lv)]):
        idx = np.flatnonzero((lv == s) & run.full)[-SETTLE_BINS:]
        if len(idx) >= MIN_SETTLE_BINS:
            out[round(float(s), 1)] = (float(run.success[idx].mean()),
                                       float(run.collision[idx].mean()))
    return out


def max_speed(run: Run) -> float:
    lv = speed_levels(run)
    return float(np.nanmax(lv)) if np.isfinite(lv).any() else 0.0


def axis_changes(run: Run) -> list[dict]:
    """The schedule's "add an axis" changes, in order."""
    return [c for c in run.changes if str(c.get("reason", "")).endswith("axis")]


def mean_band(curves: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over seeds and the 95 % confidence band of the mean (Student t; the band is the
    mean itself with one seed). Curves of different lengths are cut to the shortest."""
    from scipy import stats

    n = min(len(c) for c in curves)
    a = np.stack([np.asarray(c, float)[:n] for c in curves])
    m = np.nanmean(a, axis=0)
    k = np.sum(np.isfinite(a), axis=0)
    if a.shape[0] < 2:
        return m, m.copy(), m.copy()
    sd = np.nanstd(a, axis=0, ddof=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        half = stats.t.ppf(0.975, np.maximum(k - 1, 1)) * sd / np.sqrt(k)
    half = np.where(k >= 2, half, 0.0)
    return m, m - half, m + half


def mean_ci(values) -> tuple[float, float, float]:
    """Mean and 95 % t-interval of finite ``values`` (NaNs when empty)."""
    from scipy import stats

    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if len(v) == 0:
        return float("nan"), float("nan"), float("nan")
    m = float(v.mean())
    if len(v) < 2:
        return m, m, m
    half = float(stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)))
    return m, m - half, m + half
