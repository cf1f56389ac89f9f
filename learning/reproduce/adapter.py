"""The one seam between the sweep and the learner (:mod:`learning.train`).

Everything the sweep knows about the learner's API is in this module:

* :func:`identify_seed` - exploration at full keeper speed + CVA identification + quantiser
  (``learning.train.build_model``), returned as the model folder's files (bytes), so that a
  run on another machine (a Ray worker) needs no shared file system;
* :func:`train_run` - one training run (``learning.train.train``) on those model files,
  returned as a run record in the sweep's own schema (:data:`RUN_SCHEMA`) plus the learned
  policy's file bytes.

Both are plain functions of picklable arguments, so any executor can run them. If the
learner's API changes, this is the only file to adapt.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

from learning.reproduce.plan import RunSpec

RUN_SCHEMA = "soccerbot.reproduce.run"
RUN_VERSION = 1
BIN_KEYS = ("trial", "success", "collision", "speed", "dim", "difficulty")


def _folder_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _write_folder(files: dict[str, bytes], folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return folder


def identify_seed(seed: int, n_trials: int, steps: int) -> dict:
    """Exploration at keeper speed 1.0 and identification for one seed.

    Returns:
        ``{"seed", "files": {name: bytes}, "orders": {obj: n}, "wall_s"}``; ``files`` is a
        model folder (``learning.train.save_model``).
    """
    from learning.train import build_model, save_model

    t0 = time.perf_counter()
    models, quantiser = build_model(seed=seed, n_trials=n_trials, steps=steps)
    with tempfile.TemporaryDirectory() as tmp:
        files = _folder_bytes(save_model(Path(tmp) / "model", models, quantiser))
    return {"seed": int(seed), "files": files,
            "orders": {o: int(m.order) for o, m in models.items()},
            "wall_s": time.perf_counter() - t0}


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


def _finite(d: dict) -> dict:
    """JSON has no NaN: replace non-finite floats by None."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in d.items()}


def train_run(spec: RunSpec, model_files: dict[str, bytes], progress=None) -> dict:
    """One training run of the sweep.

    Args:
        spec: the run.
        model_files: the seed's model folder (:func:`identify_seed`).
        progress: called as ``progress(run_id, trials_done)`` after every 100-trial bin.

    Returns:
        ``{"record": run record (JSON-able, :data:`RUN_SCHEMA`), "policy": bytes}``.
    """
    from learning.reproduce.plan import lem_levels
    from learning.train import TrainConfig, evaluate, train

    models, quantiser = load_model_files(model_files)
    s = spec.settings
    # Without easy missions every start is at the target difficulty: one level, done at once.
    levels = lem_levels(spec.difficulty) if spec.lem else (float(spec.difficulty),)
    cfg = TrainConfig(mode=s["mode"], dim=s["dim"], trials=spec.trials, seed=spec.seed,
                      batch=spec.batch, lem=True, lem_levels=levels,
                      carry_values=s["carry_values"], scheduler=dict(spec.scheduler))

    def on_bin(row: dict) -> None:
        if progress is not None:
            progress(spec.run_id, int(row["trial"]))

    result = train(models, quantiser, cfg, progress=on_bin, eval_trials=0)
    final_speed = float(result.bins[-1]["speed"]) if result.bins else 0.0
    evaluation = {}
    if spec.eval_trials and result.policy is not None:
        evaluation = evaluate(result.policy, spec.eval_trials, speed=round(final_speed, 1),
                              seed=spec.seed + 1, difficulty=spec.difficulty)
    record = {
        "schema": RUN_SCHEMA, "version": RUN_VERSION, "run_id": spec.run_id,
        "seed": spec.seed, "variant": spec.variant, "mode": s["mode"], "dim_start": s["dim"],
        "carry_values": s["carry_values"], "trials": spec.trials,
        "target_difficulty": float(spec.difficulty), "bins": _bins(result.bins),
        "changes": [dict(c) for c in result.changes],
        "lem_changes": [list(c) for c in result.lem_changes],
        "evaluation": _finite(dict(evaluation)),
        "wall_s": float(result.wall_s), "steps": int(result.steps),
        "model_orders": {o: int(m.order) for o, m in models.items()},
        "spec": spec.to_dict(), "learner_config": _jsonable(result.config),
    }
    policy = b""
    if result.policy is not None:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "policy.npz"
            result.policy.save(path)
            policy = path.read_bytes()
    return {"record": record, "policy": policy}


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, str | int | float | bool) or obj is None:
        return obj
    return repr(obj)
