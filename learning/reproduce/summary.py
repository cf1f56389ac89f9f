"""``summary.json``: the sweep's figures for machines, generated from the result files only.

Fields (``schema`` = :data:`SCHEMA`): ``version``, ``seeds``, ``trials_per_run``,
``target_difficulty``, ``profile`` (the set-up's name) and ``world``, ``verdicts``
(``{"C1": "reproduced" | "partly" | "not" | "no data", ...}``), ``evaluation`` (rows of
:func:`evaluation_rows`), ``premise`` (:func:`premise`), ``state_ceiling``
(:func:`state_ceiling`) and ``deployment`` (:func:`deployment`).

An evaluation row is ``{"policy", "keeper_speed", "mode", "success", "collision", "trials",
"ci95"}``: ``policy`` is a variant of the sweep (``"proposed"``, ``"fixed-k1"``, ...,
``"speed0-only"``), ``"direct"`` (the learner trained at that very speed, from the
``direct-<speed>`` variants) or a baseline (``"forward"``, ``"random"``, ``"expert"``, and
the expert's tables on the seed's own state, ``"expert-table"``, ``"expert-table-nohold"``);
``mode`` is ``"greedy"`` (as the robot acts) or ``"epsilon"`` (the learner's exploration);
rates are fractions, means over seeds; ``trials`` counts every evaluated trial over the
seeds; ``ci95`` is the 95 % t-interval of the mean over seeds, clipped to [0, 1].
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from learning.reproduce.adapter import jsonable
from learning.reproduce.plan import DIRECT_SPEEDS, TABLE_BASELINES, TABLE_SPEEDS, TARGET_DIFFICULTY
from learning.reproduce.results import Run, by_variant, grid_value, mean_ci

SCHEMA = "soccerbot.reproduce.summary"
VERSION = 1
PREMISE_SPEEDS = (0.2, 0.4)  #: where complexity control must beat its two baselines
DEPLOY_MIN_SUCCESS = 0.6  #: the deployed policy's greedy success at keeper speed 0, at least


def _row(policy: str, speed: float, mode: str, values: list[tuple[float, float, int]]) -> dict:
    succ = [v[0] for v in values]
    m, lo, hi = mean_ci(succ)
    return {"policy": policy, "keeper_speed": round(float(speed), 3), "mode": mode,
            "success": m, "collision": float(np.mean([v[1] for v in values])),
            "trials": int(sum(v[2] for v in values)),
            "ci95": [max(0.0, lo), min(1.0, hi)], "seeds": len(values)}


def _grid_values(grids: list[list], speed: float, mode: str) -> list[tuple[float, float, int]]:
    out = []
    for rows in grids:
        for r in rows:
            if abs(float(r["keeper_speed"]) - speed) < 1e-9 and r["mode"] == mode:
                out.append((float(r["success"]), float(r["collision"]), int(r["trials"])))
    return out


def _speeds_modes(grids: list[list]) -> list[tuple[float, str]]:
    return sorted({(round(float(r["keeper_speed"]), 3), r["mode"]) for rows in grids
                   for r in rows}, key=lambda t: (t[0], t[1] != "greedy"))


def evaluation_rows(runs: list[Run], baselines: list[dict]) -> list[dict]:
    """Every evaluated (policy, keeper speed, mode), means over seeds (module docstring), in
    the plan's order of variants, then the baselines. Runs that never left the easy missions
    are left out (their policy measures nothing)."""
    rows = []
    groups = by_variant(trained(runs))
    for variant in sorted(groups, key=_variant_order):
        rs = groups[variant]
        grids = [r.evaluation for r in rs if r.evaluation]
        if not grids:
            continue
        if variant in DIRECT_SPEEDS:
            s = DIRECT_SPEEDS[variant]
            for mode in ("greedy", "epsilon"):
                vals = _grid_values(grids, s, mode)
                if vals:
                    rows.append(_row("direct", s, mode, vals))
            continue
        for s, mode in _speeds_modes(grids):
            rows.append(_row(variant, s, mode, _grid_values(grids, s, mode)))
    names = sorted({n for b in baselines for n in b.get("evaluation", {})})
    for name in names:
        grids = [b["evaluation"][name] for b in baselines if name in b.get("evaluation", {})]
        for s, mode in _speeds_modes(grids):
            rows.append(_row(name, s, mode, _grid_values(grids, s, mode)))
    return rows


def trained(runs: list[Run]) -> list[Run]:
    """The runs that left the easy missions (:attr:`Run.left_easy_missions`)."""
    return [r for r in runs if r.left_easy_missions]


def _variant_order(v: str) -> int:
    from learning.reproduce.plan import VARIANTS

    return list(VARIANTS).index(v) if v in VARIANTS else len(VARIANTS)


def _paired(a: dict[int, float], b: dict[int, float]) -> dict:
    """Paired (same seed) difference a - b: per seed, mean and 95 % t-interval."""
    seeds = sorted(set(a) & set(b))
    d = [a[s] - b[s] for s in seeds]
    m, lo, hi = mean_ci(d)
    return {"seeds": seeds, "differences": d, "mean": m, "ci95": [lo, hi],
            "beats": bool(len(d) >= 2 and math.isfinite(lo) and lo > 0)}


def _per_seed(runs: list[Run], speed: float, mode: str = "greedy") -> dict[int, float]:
    out = {}
    for r in runs:
        v = grid_value(r.evaluation, speed, mode)
        if math.isfinite(v):
            out[r.seed] = v
    return out


def premise(runs: list[Run]) -> dict:
    """Complexity control helps: at each of :data:`PREMISE_SPEEDS`, the proposed schedule's
    final policy (greedy) against the learner trained at speed 0 only and the learner trained
    directly at that speed, paired by seed. It ``holds`` at a speed when the 95 % interval of
    both mean differences lies above 0; ``"no data"`` when a variant or its grid is missing.
    """
    g = by_variant(trained(runs))
    out = {"rule": "paired by seed (same model, same evaluation starts); holds where the 95 % "
                   "t-interval of the mean difference in greedy success is above 0 against "
                   "both speed0-only and direct", "speeds": {}}
    for s in PREMISE_SPEEDS:
        direct = next((v for v, sp in DIRECT_SPEEDS.items() if abs(sp - s) < 1e-9), None)
        prop = _per_seed(g.get("proposed", []), s)
        others = {"speed0-only": _per_seed(g.get("speed0-only", []), s),
                  "direct": _per_seed(g.get(direct, []), s) if direct else {}}
        entry = {"proposed": _mean_of(prop)}
        if not prop or not all(others.values()):
            missing = [k for k, v in {"proposed": prop, **others}.items() if not v]
            entry.update({"verdict": "no data", "reason": f"no evaluation of {missing} at {s} "
                                                          "(not run, or never left the easy "
                                                          "missions)"})
        else:
            for k, v in others.items():
                entry[k] = _mean_of(v)
                entry[f"vs {k}"] = _paired(prop, v)
            ok = all(entry[f"vs {k}"]["beats"] for k in others)
            entry["verdict"] = "holds" if ok else "does not hold"
        out["speeds"][str(s)] = entry
    verdicts = [e["verdict"] for e in out["speeds"].values()]
    out["verdict"] = ("no data" if "no data" in verdicts else
                      "holds" if all(v == "holds" for v in verdicts) else "does not hold")
    return out


def _mean_of(d: dict[int, float]) -> dict:
    m, lo, hi = mean_ci(list(d.values()))
    return {"mean": m, "ci95": [max(0.0, lo), min(1.0, hi)], "per_seed": d}


def deployment(runs: list[Run], baselines: list[dict]) -> dict:
    """The deployed policy (the proposed schedule's, greedy): at least
    :data:`DEPLOY_MIN_SUCCESS` at keeper speed 0, and above "always forward" at every
    evaluated speed (means over seeds)."""
    prop = by_variant(trained(runs)).get("proposed", [])
    grids = [r.evaluation for r in prop if r.evaluation]
    fwd = [b["evaluation"]["forward"] for b in baselines if "forward" in b.get("evaluation", {})]
    if not grids:
        return {"verdict": "no data", "reason": "no evaluated proposed run that left the easy "
                                                "missions"}
    speeds = sorted({round(float(r["keeper_speed"]), 3) for rows in grids for r in rows})
    at = {s: float(np.mean([v[0] for v in _grid_values(grids, s, "greedy")])) for s in speeds}
    fw = {s: float(np.mean([v[0] for v in _grid_values(fwd, s, "greedy")])) if fwd else
          float("nan") for s in speeds}
    zero = at.get(0.0, float("nan"))
    above = {str(s): bool(at[s] > fw[s]) for s in speeds if math.isfinite(fw[s])}
    ok = (math.isfinite(zero) and zero >= DEPLOY_MIN_SUCCESS and bool(above)
          and all(above.values()))
    return {"success_at_0": zero, "min_success_at_0": DEPLOY_MIN_SUCCESS,
            "above_forward": above, "success": {str(s): v for s, v in at.items()},
            "forward": {str(s): v for s, v in fw.items()},
            "verdict": "meets" if ok else ("no data" if not above else "falls short")}


CEILING_POLICIES = ("proposed", "speed0-only", "direct") + TABLE_BASELINES + ("expert",)


def state_ceiling(rows: list[dict]) -> dict:
    """What the learner's own state holds, beside what it learned: greedy success (means over
    seeds, from :func:`evaluation_rows`) at the speeds of
    :data:`learning.reproduce.plan.TABLE_SPEEDS`, of the proposed, speed0-only and direct
    policies, the expert's tables on the learner's state (acted on
    with the learner's hold rule, and with any change of the state ending a held action) and
    the expert itself; ``gap`` = the expert's table under the learner's hold rule minus the
    best of the three learned policies (NaN where either is missing)."""
    out = {}
    for s in TABLE_SPEEDS:
        at = {r["policy"]: r["success"] for r in rows if r["mode"] == "greedy"
              and abs(r["keeper_speed"] - s) < 1e-9 and r["policy"] in CEILING_POLICIES}
        learned = [at[p] for p in ("proposed", "speed0-only", "direct") if p in at]
        gap = (at["expert-table"] - max(learned) if learned and "expert-table" in at
               else float("nan"))
        out[str(s)] = {**{p: at[p] for p in CEILING_POLICIES if p in at}, "gap": gap}
    return {"speeds": out}


PLATEAU_WINDOW_BINS = 20  #: the running mean of the plateau measurement: 2,000 trials
PLATEAU_FRACTION = 0.9  #: "plateaued" = at this fraction of the run's best running mean


def plateau_trials(run: Run) -> float:
    """Trials from the end of the easy missions until the 2,000-trial running mean of success
    at keeper speed 0 first reaches :data:`PLATEAU_FRACTION` of its best (NaN: too short)."""
    idx = np.flatnonzero(run.full & (np.abs(run.speed) < 1e-9))
    if len(idx) < PLATEAU_WINDOW_BINS:
        return float("nan")
    k = PLATEAU_WINDOW_BINS
    mean = np.convolve(run.success[idx], np.ones(k) / k, mode="valid")
    first = int(np.flatnonzero(mean >= PLATEAU_FRACTION * mean.max())[0]) + k
    return float(first * 100)


def schedule_sizing(runs: list[Run], plan: dict) -> dict:
    """How long the learner needs to plateau at one setting, measured on the speed0-only runs
    (the learner at speed 0 all run long), beside the profile's scheduler settings, and what
    the fixed mode's criterion did: the rule is patience = half the median plateau time."""
    g = by_variant(trained(runs))
    per_seed = {r.seed: plateau_trials(r) for r in g.get("speed0-only", [])}
    vals = [v for v in per_seed.values() if math.isfinite(v)]
    sched = ((plan.get("profile") or {}).get("schedule") or {})
    fixed = [r for v, rs in g.items() if v.startswith("fixed-") for r in rs]
    reasons = [c.get("reason") for r in fixed for c in r.changes if c.get("reason") != "start"]
    best = [float(np.max(np.convolve(r.success[r.full], np.ones(PLATEAU_WINDOW_BINS)
                                     / PLATEAU_WINDOW_BINS, mode="valid")))
            for r in fixed if r.full.sum() >= PLATEAU_WINDOW_BINS]
    median = float(np.median(vals)) if vals else float("nan")
    return {"plateau_trials_per_seed": per_seed, "plateau_trials_median": median,
            "rule": f"patience = half the median trials from the end of the easy missions to "
                    f"{PLATEAU_FRACTION:.0%} of the best 2,000-trial success at speed 0",
            "patience_by_rule": round(median / 2, -3) if vals else float("nan"),
            "patience": sched.get("patience"), "window": sched.get("window"),
            "criterion_fixed": sched.get("criterion_fixed"),
            "fixed_raises": {"criterion": reasons.count("criterion"),
                             "stuck": reasons.count("stuck")},
            "fixed_best_2000": float(np.max(best)) if best else float("nan")}


def build_summary(out) -> dict:
    """The summary of the sweep folder ``out`` (reads only its result files)."""
    from learning.reproduce.claims import all_claims
    from learning.reproduce.results import load_baselines, load_runs

    out = Path(out)
    runs = load_runs(out)
    baselines = load_baselines(out)
    plan = _read(out / "plan.json")
    prof = plan.get("profile") or {}
    world = prof.get("world") or {"pocket": False, "keeper": "box"}
    return {"schema": SCHEMA, "version": VERSION,
            "seeds": sorted({r.seed for r in runs}),
            "trials_per_run": max(r.trials for r in runs),
            "target_difficulty": TARGET_DIFFICULTY,
            "profile": prof.get("name", "unknown"),
            "world": {"pocket": bool(world.get("pocket", False)),
                      "keeper": world.get("keeper", "box")},
            "verdicts": {c.cid: c.verdict for c in all_claims(runs)},
            "evaluation": (rows := evaluation_rows(runs, baselines)),
            "premise": premise(runs),
            "state_ceiling": state_ceiling(rows),
            "deployment": deployment(runs, baselines),
            "schedule_sizing": schedule_sizing(runs, plan)}


def write_summary(out) -> Path:
    path = Path(out) / "summary.json"
    path.write_text(json.dumps(jsonable(build_summary(out)), indent=1))
    return path


def _read(path: Path) -> dict:
    try:
        return json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, json.JSONDecodeError):
        return {}
