"""The one seam between the sweep and the learner (:mod:`learning.train`).

Everything the sweep knows about the learner's API is in this module:

* :func:`identify_seed` - the seed's own exploration at full keeper speed + CVA
  identification + quantiser (``learning.train.build_model`` with the profile's
  ``[identify]`` and ``[world]``), returned as the model folder's files (bytes), so that a
  run on another machine (a Ray worker) needs no shared file system;
* :func:`train_run` - one training run (``learning.train.train``, its config from the
  profile and the variant) on those model files, then the final frozen policy's evaluation
  grid, returned as a run record in the sweep's own schema (:data:`RUN_SCHEMA`) plus the
  learned policy's file bytes;
* :func:`baseline_run` - the same evaluation grid for the controllers that learn nothing
  (:mod:`learning.baselines`), one record per seed.

All are plain functions of picklable arguments, so any executor can run them. If the
learner's API changes, this is the only file to adapt.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import time
from pathlib import Path

from learning.reproduce.plan import (
    TABLE_BASELINES,
    TABLE_SPEEDS,
    TARGET_DIFFICULTY,
    EvalPlan,
    RunSpec,
)

RUN_SCHEMA = "soccerbot.reproduce.run"
BASELINE_SCHEMA = "soccerbot.reproduce.baselines"
RUN_VERSION = 2
BIN_KEYS = ("trial", "success", "collision", "speed", "dim", "difficulty")


def _folder_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _write_folder(files: dict[str, bytes], folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return folder


def _profile(d: dict):
    from learning.profile import Profile

    return Profile.from_dict(d, name=d.get("name"))


def identify_seed(seed: int, profile: dict) -> dict:
    """Exploration at keeper speed 1.0 and identification for one seed.

    Returns:
        ``{"seed", "files": {name: bytes}, "orders": {obj: n}, "fingerprint", "wall_s"}``;
        ``files`` is a model folder (``learning.train.save_model``).
    """
    from learning.policy import model_fingerprint
    from learning.train import build_model, save_model

    t0 = time.perf_counter()
    models, quantiser = build_model(seed=seed, **_profile(profile).identify_kwargs())
    with tempfile.TemporaryDirectory() as tmp:
        files = _folder_bytes(save_model(Path(tmp) / "model", models, quantiser))
    return {"seed": int(seed), "files": files,
            "orders": {o: int(m.order) for o, m in models.items()},
            "fingerprint": model_fingerprint(models), "wall_s": time.perf_counter() - t0}


def load_model_files(files: dict[str, bytes]):
    """``(models, quantiser)`` from the files of :func:`identify_seed`."""
    from learning.train import load_model

    with tempfile.TemporaryDirectory() as tmp:
        return load_model(_write_folder(files, Path(tmp) / "model"))


def _bins(rows: list[dict]) -> dict[str, list]:
    out = {k: [] for k in BIN_KEYS}
    for r in rows:
        out["trial"].append(int(r["trial"]))
        out["success"].append(float(r["success"]))
        out["collision"].append(float(r["collision"]))
        out["speed"].append(float(r["speed"]))
        out["dim"].append(int(r["dim"]))
        out["difficulty"].append(float(r.get("difficulty", 1.0)))
    return out


def _grid(evaluate_one, ev: EvalPlan, epsilon: float, seed: int) -> list[dict]:
    """One row per (keeper speed, mode): ``evaluate_one(speed, epsilon, seed)`` -> rates.
    The same seed per speed for every policy and baseline of a sweep seed (common starts)."""
    rows = []
    for i, speed in enumerate(ev.speeds):
        for mode, eps in (("greedy", 0.0), ("epsilon", epsilon)):
            r = evaluate_one(float(speed), eps, 7919 * (seed + 1) + 31 * i)
            rows.append({"keeper_speed": float(speed), "mode": mode, "epsilon": float(eps),
                         "success": float(r["success"]), "collision": float(r["collision"]),
                         "trials": int(r["trials"])})
    return rows


def train_run(spec: RunSpec, model_files: dict[str, bytes], progress=None) -> dict:
    """One training run of the sweep, then its final policy's evaluation grid.

    Args:
        spec: the run.
        model_files: the seed's model folder (:func:`identify_seed`).
        progress: called as ``progress(run_id, trials_done)`` after every 100-trial bin.

    Returns:
        ``{"record": run record (JSON-able, :data:`RUN_SCHEMA`), "policy": bytes}``.
    """
    from learning.policy import model_fingerprint
    from learning.train import evaluate, train

    models, quantiser = load_model_files(model_files)
    profile = _profile(spec.profile)
    cfg = profile.train_config(spec.seed, trials=spec.trials, **spec.settings)

    def on_bin(row: dict) -> None:
        if progress is not None:
            progress(spec.run_id, int(row["trial"]))

    result = train(models, quantiser, cfg, progress=on_bin, eval_trials=0)
    ev = spec.evaluation if isinstance(spec.evaluation, EvalPlan) else EvalPlan(
        tuple(spec.evaluation["speeds"]), int(spec.evaluation["trials"]))
    t0 = time.perf_counter()
    grid = _grid(lambda s, e, sd: evaluate(result.policy, ev.trials, speed=s, seed=sd,
                                           epsilon=e, difficulty=TARGET_DIFFICULTY),
                 ev, cfg.epsilon, spec.seed)
    record = {
        "schema": RUN_SCHEMA, "version": RUN_VERSION, "run_id": spec.run_id,
        "seed": spec.seed, "variant": spec.variant, "mode": cfg.mode, "dim_start": cfg.dim,
        "carry_values": cfg.carry_values, "trials": spec.trials,
        "target_difficulty": TARGET_DIFFICULTY, "profile": profile.name,
        "bins": _bins(result.bins),
        "changes": [dict(c) for c in result.changes],
        "lem_changes": [list(c) for c in result.lem_changes],
        "final": {"speed": float(result.policy.meta.get("speed", 0.0)),
                  "dim": int(result.policy.q.keeper_dim)},
        "evaluation": grid, "eval_wall_s": time.perf_counter() - t0,
        "wall_s": float(result.wall_s), "steps": int(result.steps),
        "model_orders": {o: int(m.order) for o, m in models.items()},
        "model_fingerprint": model_fingerprint(models),
        "spec": spec.to_dict(), "learner_config": jsonable(result.config),
    }
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "policy.npz"
        result.policy.save(path)
        policy = path.read_bytes()
    return {"record": record, "policy": policy}


#: expert rollouts per keeper speed behind an expert table (at most the evaluation's trials)
TABLE_TRIALS_PER_SPEED = 1000


def baseline_run(seed: int, profile: dict, evaluation: EvalPlan, controllers,
                 model_files: dict[str, bytes] | None = None) -> dict:
    """The evaluation grid of the controllers that learn nothing, for one seed (the same
    speeds, trials and seeds as the learned policies' grids). The expert's tables
    (:data:`learning.reproduce.plan.TABLE_BASELINES`) are built on the seed's model
    (``model_files``, :func:`identify_seed`) from expert rollouts at the evaluation's speeds,
    and evaluated like a learned policy (``learning.train.evaluate``) at the evaluation's
    speeds among :data:`learning.reproduce.plan.TABLE_SPEEDS`."""
    from learning.baselines import evaluate_controller, expert_table
    from learning.train import evaluate

    prof = _profile(profile)
    ev = evaluation if isinstance(evaluation, EvalPlan) else EvalPlan(
        tuple(evaluation["speeds"]), int(evaluation["trials"]))
    t0 = time.perf_counter()
    grids = {}
    table = None
    table_ev = EvalPlan(tuple(s for s in ev.speeds if any(abs(s - t) < 1e-9
                                                          for t in TABLE_SPEEDS)) or ev.speeds,
                        ev.trials)
    for name in controllers:
        if name in TABLE_BASELINES:
            if model_files is None:
                raise ValueError(f"baseline {name!r} needs the seed's model files")
            if table is None:  # one tabulation for both hold rules
                models, quantiser = load_model_files(model_files)
                table = expert_table(
                    models, quantiser, ev.speeds, min(TABLE_TRIALS_PER_SPEED, ev.trials),
                    seed=104729 * (seed + 1), epsilon=prof.learner.epsilon,
                    pocket=prof.world.pocket, keeper=prof.world.keeper)
            policy = dataclasses.replace(table, meta={
                **table.meta, "hold_on": prof.learner.hold_on if name == TABLE_BASELINES[0]
                else None})
            grids[name] = _grid(lambda s, e, sd, policy=policy: evaluate(
                policy, ev.trials, speed=s, seed=sd, epsilon=e, difficulty=TARGET_DIFFICULTY),
                table_ev, prof.learner.epsilon, seed)
            continue
        grids[name] = _grid(lambda s, e, sd, name=name: evaluate_controller(
            name, ev.trials, speed=s, seed=sd, epsilon=e, difficulty=TARGET_DIFFICULTY,
            pocket=prof.world.pocket, keeper=prof.world.keeper),
            ev, prof.learner.epsilon, seed)
    return {"schema": BASELINE_SCHEMA, "version": RUN_VERSION, "seed": int(seed),
            "profile": prof.name, "evaluation": grids, "wall_s": time.perf_counter() - t0}


def jsonable(obj):
    """``obj`` as JSON can hold it: NaN (no data) as None, keys as strings, tuples as lists,
    anything else by its repr."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, str | int | float | bool) or obj is None:
        return obj
    return repr(obj)
