"""Does the learner learn what the easiest starts need? (lab notebook, section 10.4)

A diagnostic, not a training path. Ball-pocket world, model identified with
``build_model(starts="mixed", thresholds="kmeans", pocket=True)``, easiest starts only
(d = 0), keeper speed 0, one plain table over the CVA ball (4) and goal (2) codes with the
keeper's code left out (``state_ablation.state_variant``), hold cap 20. Rows:

* a table that always says "forward" (no learning): what the easiest starts need;
* the paper's one-step Q-learning (alpha 0.05), with and without the collision penalty;
* the Monte Carlo departure (``lam = 1``) at alpha 0.02 and 0.005, with and without it.

``python -m experiments.learner.easy_start_probe [--trials 8000] [--seeds 0] [--out FILE]``
prints one line per row (training success per tenth of the run, then the frozen table, 10 %
random actions, 1,000 fresh trials from d = 0) and writes ``easy_start_probe.json``. About 2
minutes on this machine.
"""

from __future__ import annotations

import argparse
import json
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

import learning.train as train_mod
from experiments.learner.state_ablation import state_variant
from learning.modular import ModularQ
from learning.policy import LearnedPolicy

#: (label, lam, alpha, collision reward); lam None = the paper's one-step updates
ROWS = (
    ("paper one-step", None, 0.05, -0.3),
    ("paper one-step, no collision penalty", None, 0.05, 0.0),
    ("Monte Carlo, alpha 0.02", 1.0, 0.02, -0.3),
    ("Monte Carlo, alpha 0.005", 1.0, 0.005, -0.3),
    ("Monte Carlo, alpha 0.005, no collision penalty", 1.0, 0.005, 0.0),
)


@contextmanager
def collision_reward(value: float):
    old = train_mod.REWARD_COLLISION
    train_mod.REWARD_COLLISION = value
    try:
        yield
    finally:
        train_mod.REWARD_COLLISION = old


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=8000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--out", default="experiments/learner/records/easy_start_probe.json")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    models, quantiser = train_mod.build_model(seed=0, starts="mixed", thresholds="kmeans",
                                              pocket=True)
    rows = []
    with state_variant("cva", "cva", False, 4, True):
        q = ModularQ(models["ball"].order, models["goal"].order, 1, plain=True)
        q.q_comb[:, 1] = 1.0  # forward, whatever the state
        forward = LearnedPolicy(models, quantiser, q, 20, {"pocket": True})
        ev = train_mod.evaluate(forward, 1000, difficulty=0.0, seed=5)["success"]
        rows.append({"row": "always forward (no learning)", "frozen": ev})
        print(f"always forward (no learning): {100 * ev:.1f} %", flush=True)
        for label, lam, alpha, r_coll in ROWS:
            for seed in args.seeds:
                cfg = train_mod.TrainConfig(trials=args.trials, max_speed=0.0, dim=1,
                                            lem_levels=(0.0,), learner="plain", hold_cap=20,
                                            lam=lam, alpha=alpha, seed=seed, pocket=True)
                with collision_reward(r_coll):
                    res = train_mod.train(models, quantiser, cfg, eval_trials=0)
                    ev = train_mod.evaluate(res.policy, 1000, difficulty=0.0, seed=5)["success"]
                s = [b["success"] for b in res.bins]
                k = max(1, len(s) // 10)
                curve = [float(np.mean(s[i:i + k])) for i in range(0, len(s), k)]
                rows.append({"row": label, "seed": seed, "training": curve, "frozen": ev})
                print(f"{label} [seed {seed}]: training "
                      + " ".join(f"{100 * c:.0f}" for c in curve)
                      + f" %; frozen {100 * ev:.1f} %", flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"trials": args.trials, "rows": rows}, indent=1))
    print(f"results: {args.out} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
