"""Short seeded runs of the two learner set-ups, reduced to what must never change by
accident: the identification (model fingerprint, thresholds), the Q tables, the bins, the
schedule's changes, the frozen-policy evaluations and the baselines.

``tests/learning/test_seeded_runs.py`` compares a fresh computation with the record in
``tests/learning/data/seeded_runs.json``: a speed-up must leave every figure equal, bit for
bit. A change that is meant to change behaviour (the world, the learner, a random draw)
rewrites the record, with ``python -m tests.learning.seeded_runs --write``, in the same
commit, so the diff shows that the figures moved.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np

RECORD = Path(__file__).resolve().parent / "data" / "seeded_runs.json"
#: each set-up: the profile, shortened so that one run passes the easy missions, raises the
#: keeper's speed and adds a keeper axis within a few thousand trials
SETUPS = {
    "best": {"identify.trials": 240, "learner.batch": 128, "learner.lem_levels": (0.0, 1.0),
             "learner.lem_max_trials": 100, "schedule.window": 200, "schedule.patience": 300,
             "schedule.trials": 3000, "schedule.criterion_proposed": 0.05},
    "paper": {"identify.trials": 240, "learner.batch": 128, "learner.lem_levels": (0.0, 1.0),
              "learner.lem_max_trials": 100, "schedule.window": 200, "schedule.patience": 300,
              "schedule.trials": 2500, "schedule.criterion_proposed": 0.05},
}
EVALS = ((0.0, 0.0), (0.3, 0.0), (0.6, 0.1))  #: (keeper speed, epsilon) of the evaluations
EVAL_TRIALS = 1500  #: more than a batch, so that the loop restarts trials and drains


def _digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def compute(name: str) -> dict:
    """The record of one set-up (JSON-able; floats exact, tables as sha256 digests)."""
    from learning.baselines import CONTROLLERS, evaluate_controller
    from learning.policy import model_fingerprint
    from learning.profile import Profile
    from learning.train import build_model, evaluate, train

    prof = Profile.load(name).replace(SETUPS[name])
    models, quantiser = build_model(seed=3, **prof.identify_kwargs())
    res = train(models, quantiser, prof.train_config(seed=5), eval_trials=0)
    q = res.policy.q
    evals = [evaluate(res.policy, EVAL_TRIALS, speed=s, seed=11 + i, epsilon=e)
             for i, (s, e) in enumerate(EVALS)]
    base = {c: evaluate_controller(c, EVAL_TRIALS, speed=0.4, seed=17, epsilon=0.1,
                                   pocket=prof.world.pocket, keeper=prof.world.keeper)
            for c in CONTROLLERS}
    return {
        "model": model_fingerprint(models),
        "thresholds": _digest(*(quantiser.thresholds[o] for o in sorted(quantiser.thresholds))),
        "q": _digest(q.q_shoot, q.q_avoid, q.q_comb, q.relearn),
        "keeper_dim": int(q.keeper_dim),
        "steps": int(res.steps),
        "bins": res.bins,
        "changes": res.changes,
        "lem_changes": [list(c) for c in res.lem_changes],
        "evaluations": evals,
        "baselines": base,
    }


def rollout(pocket: bool, keeper: str) -> str:
    """Digest of a fast-simulator rollout (random actions, keeper speed 0.5, trials reset as
    they end): every step's features, events and poses."""
    from sim.fastsim import FastSim

    rng = np.random.default_rng(23)
    sim = FastSim(300, keeper_speed=0.5, seed=29, pocket=pocket, keeper=keeper)
    h = hashlib.sha256(sim.reset().tobytes())
    for _ in range(400):
        res = sim.step(rng.integers(0, 7, sim.n))
        h.update(_digest(res.features, res.goal, res.ball_out, res.timeout, res.collision,
                         res.done, res.steps, *sim.poses().values()).encode())
        h.update(sim.reset(mask=res.done).tobytes())
    return h.hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"rewrite {RECORD.name}")
    a = ap.parse_args()
    out = {name: compute(name) for name in SETUPS}
    out["fastsim"] = {"pocket-guard": rollout(True, "guard"), "flat-box": rollout(False, "box")}
    text = json.dumps(out, indent=1, sort_keys=True)
    if a.write:
        RECORD.write_text(text + "\n")
        print(f"wrote {RECORD}")
    else:
        print(text[:2000])


if __name__ == "__main__":
    main()
