"""Hand-made run records for the report/claims tests (no training involved), and a tiny plan
for the end-to-end sweep tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from learning.profile import Profile
from learning.reproduce.adapter import BASELINE_SCHEMA, RUN_SCHEMA, RUN_VERSION
from learning.reproduce.plan import VARIANTS, EvalPlan, SweepPlan
from learning.reproduce.results import load_runs

SPEEDS = tuple(round(0.1 * i, 1) for i in range(11))


def grid(success, collision) -> list[dict]:
    """Evaluation rows, greedy and with exploration alike, from per-speed rates (callables
    of the keeper speed)."""
    return [{"keeper_speed": s, "mode": m, "epsilon": e, "success": float(success(s)),
             "collision": float(collision(s)), "trials": 2000}
            for s in SPEEDS for m, e in (("greedy", 0.0), ("epsilon", 0.1))]


def paper_grid(top: float = 0.8):
    """Success flat up to 0.2 vmax, then falling; collisions above success beyond 0.4."""
    return grid(lambda s: top if s <= 0.2 + 1e-9 else max(0.1, top - 1.2 * (s - 0.2)),
                lambda s: 0.05 if s <= 0.4 + 1e-9 else 0.7)


def record(variant: str, seed: int, success, collision=None, speed=None, dim=None,
           difficulty=None, changes=None, evaluation=None) -> dict:
    """A run record with the given per-bin curves (lists or arrays of equal length)."""
    success = np.asarray(success, float)
    n = len(success)
    s = VARIANTS[variant]
    col = np.zeros(n) if collision is None else np.asarray(collision, float)
    spd = np.zeros(n) if speed is None else np.asarray(speed, float)
    dm = np.full(n, s["dim"]) if dim is None else np.asarray(dim, int)
    diff = np.ones(n) if difficulty is None else np.asarray(difficulty, float)
    return {"schema": RUN_SCHEMA, "version": RUN_VERSION, "run_id": f"{variant}-s{seed}",
            "seed": seed, "variant": variant, "mode": s["mode"], "dim_start": s["dim"],
            "carry_values": s.get("carry_values", True), "trials": 100 * n,
            "bins": {"trial": [100 * (i + 1) for i in range(n)], "success": success.tolist(),
                     "collision": col.tolist(), "speed": spd.tolist(),
                     "dim": [int(x) for x in dm], "difficulty": diff.tolist()},
            "changes": changes or [{"trial": 0, "speed": 0.0, "dim": s["dim"],
                                    "reason": "start"}],
            "lem_changes": [], "evaluation": evaluation or [], "wall_s": 1.0, "steps": 1000}


def ramp(n: int, top: float, at: int, rng, noise: float = 0.02) -> np.ndarray:
    """Success rising linearly from 0 to ``top`` over ``at`` bins, then flat (+ noise)."""
    x = np.minimum(np.arange(n) / max(at, 1), 1.0) * top
    return np.clip(x + rng.normal(0, noise, n), 0, 1)


def write(out: Path, rec: dict) -> Path:
    p = Path(out) / "runs" / f"{rec['run_id']}.json"
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(rec))
    return p


def write_baselines(out: Path, seed: int, forward=0.05, table=None) -> Path:
    """The controllers' grids; ``table``: the expert tables' greedy success at every speed
    (left out when None)."""
    p = Path(out) / "baselines" / f"baselines-s{seed}.json"
    p.parent.mkdir(parents=True, exist_ok=True)
    ev = {"forward": grid(lambda s: forward, lambda s: 0.2),
          "random": grid(lambda s: 0.0, lambda s: 0.01),
          "expert": grid(lambda s: 0.7 - 0.5 * s, lambda s: 0.4)}
    if table is not None:
        ev["expert-table"] = grid(lambda s: table, lambda s: 0.3)
        ev["expert-table-nohold"] = grid(lambda s: table + 0.1, lambda s: 0.3)
    p.write_text(json.dumps({"schema": BASELINE_SCHEMA, "version": RUN_VERSION, "seed": seed,
                             "profile": "best", "evaluation": ev}))
    return p


def paper_like_sweep(out: Path, seeds: int = 5, n: int = 60) -> None:
    """Records shaped like the paper's figures: every k peaks near 80 %, larger k later;
    the proposed schedule gets there sooner; with Q reset it drops after each new axis; its
    final policy beats the learner trained at speed 0 only and the one trained directly."""
    rng = np.random.default_rng(0)
    speed = np.repeat(np.round(np.arange(6) * 0.1, 1), n // 6)
    for seed in range(seeds):
        for k in range(1, 5):
            succ = ramp(n, 0.8, 4 + 3 * k, rng)
            coll = np.full(n, 0.05)
            # faster keeper: success falls above 0.2, collisions rise above 0.4
            succ = np.where(speed > 0.2, succ - 0.3, succ)
            coll = np.where(speed > 0.4, 0.6, coll)
            changes = [{"trial": 0, "speed": 0.0, "dim": k, "reason": "start"}] + [
                {"trial": 100 * i * (n // 6), "speed": round(0.1 * i, 1), "dim": k,
                 "reason": "criterion"} for i in range(1, 6)]
            write(out, record(f"fixed-k{k}", seed, np.clip(succ, 0, 1), coll, speed,
                              changes=changes, evaluation=paper_grid()))
        grow = [{"trial": 0, "speed": 0.0, "dim": 1, "reason": "start"},
                {"trial": 1000, "speed": 0.1, "dim": 1, "reason": "criterion"},
                {"trial": 2000, "speed": 0.2, "dim": 1, "reason": "criterion"},
                {"trial": 2500, "speed": 0.2, "dim": 2, "reason": "stuck->axis"},
                {"trial": 3500, "speed": 0.3, "dim": 2, "reason": "criterion"},
                {"trial": 4000, "speed": 0.3, "dim": 3, "reason": "stuck->axis"}]
        dim = np.where(np.arange(n) < 25, 1, np.where(np.arange(n) < 40, 2, 3))
        prop = ramp(n, 0.8, 5, rng)
        jitter = 0.01 * seed
        write(out, record("proposed", seed, prop, np.full(n, 0.05), changes=grow, dim=dim,
                          evaluation=paper_grid(0.8 + jitter)))
        reset = prop.copy()
        reset[25:] = ramp(n - 25, 0.8, 20, rng)
        write(out, record("proposed-reset", seed, reset, np.full(n, 0.05), changes=grow,
                          dim=dim, evaluation=paper_grid(0.7)))
        write(out, record("speed0-only", seed, prop, evaluation=paper_grid(0.6 - jitter)))
        for v in ("direct-0.2", "direct-0.4"):
            write(out, record(v, seed, prop * 0.5, evaluation=paper_grid(0.4)))
        write_baselines(out, seed)


def tiny_profile() -> Profile:
    """The best profile, sized for a test: little exploration, every start at full
    difficulty, small batches."""
    return Profile.load("best").replace({
        "identify.trials": 90, "identify.steps": 120, "learner.lem_levels": (1.0,),
        "learner.batch": 100, "schedule.window": 100, "schedule.patience": 300})


def tiny_plan(variants=("fixed-k1", "proposed")) -> SweepPlan:
    return SweepPlan(seeds=(0,), trials=100, profile=tiny_profile().to_dict(),
                     variants=variants, evaluation=EvalPlan((0.0, 0.4), 20),
                     baselines=("forward",))


def check_sweep_output(out, plan) -> None:
    runs = load_runs(out)
    assert {r.variant for r in runs} == set(plan.variants)
    for r in runs:
        assert len(r.bin_end) == plan.trials // 100
        assert r.changes and r.changes[0]["reason"] == "start"
        assert {(row["keeper_speed"], row["mode"]) for row in r.evaluation} == {
            (s, m) for s in plan.evaluation.speeds for m in ("greedy", "epsilon")}
        assert (out / "policies" / f"{r.run_id}.npz").stat().st_size > 0
    assert (out / "models" / "seed0").is_dir()
    assert (out / "baselines" / "baselines-s0.json").is_file()
    report = (out / "REPORT.md").read_text()
    for cid in ("C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8"):
        assert f"### {cid}" in report
    assert (out / "figures" / "fig4_fixed_k1.png").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["schema"] == "soccerbot.reproduce.summary"
    assert summary["profile"] == plan.profile["name"]
    assert json.loads((out / "sweep.json").read_text())["runs"] == len(runs)
