"""How good a policy can the discrete state hold? (lab notebook, section 10)

A diagnostic, not a training path. For each world (flat bumper, ball pocket) it measures

* the hand-written feature controller (:func:`experiments.learner.diagnose.feature_expert`), with and
  without its goal memory, from the easiest (d = 0) and the full (d = 1) starts;
* that controller distilled onto the learner's discrete state
  (:func:`experiments.learner.diagnose.distill`: its majority action per state, keeper dimension 1)
  for the identifications in :data:`IDENTIFICATIONS` (:func:`learning.train.build_model`):
  the default (full starts, tercile thresholds, 600 exploration trials), ``starts="mixed"``,
  ``starts="mixed"`` with the 3-means rule, and that on 2,000 exploration trials for three
  identification seeds.

The distilled table is a lower bound on the best policy the state holds: the ceiling a
tabular learner on it could reach. All rates with 10 % random actions, keeper speed 0.

``python -m experiments.learner.state_ceiling [--trials 1000] [--out FILE]`` prints one
line per measurement and writes them to a JSON file (default
``experiments/learner/records/state_ceiling.json``); about 4 minutes on this machine.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from experiments.learner.diagnose import distill, rollout
from learning.train import build_model, evaluate

#: (starts, threshold rule, exploration trials, identification seed)
IDENTIFICATIONS = (("full", "tercile", 600, 0), ("mixed", "tercile", 600, 0),
                   ("mixed", "kmeans", 600, 0), ("mixed", "kmeans", 2000, 0),
                   ("mixed", "kmeans", 2000, 1), ("mixed", "kmeans", 2000, 2))
DIFFICULTIES = (0.0, 0.5, 1.0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--out", default="experiments/learner/records/state_ceiling.json")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = []
    for pocket in (False, True):
        world = "pocket" if pocket else "flat"
        for memory in (False, True):
            for d in (0.0, 1.0):
                r = rollout(2 * args.trials, d, seed=3, epsilon=0.1, goal_memory=memory,
                            pocket=pocket)
                rows.append({"world": world, "what": "expert", "goal_memory": memory,
                             "difficulty": d, "success": r["goal"]})
                print(f"{world}: expert, goal memory {memory}, d {d}: {100 * r['goal']:.1f} %",
                      flush=True)
        for starts, rule, n_id, id_seed in IDENTIFICATIONS:
            models, quantiser = build_model(seed=id_seed, n_trials=n_id, starts=starts,
                                            thresholds=rule, pocket=pocket)
            pol, agree = distill(models, quantiser, args.trials, keeper_dim=1,
                                 difficulties=DIFFICULTIES, pocket=pocket)
            ev = {d: evaluate(pol, args.trials, difficulty=d, seed=11)["success"]
                  for d in DIFFICULTIES}
            rows.append({"world": world, "what": "distilled", "starts": starts,
                         "thresholds": rule, "identify_trials": n_id,
                         "identify_seed": id_seed, "agreement": agree,
                         "success": {str(d): v for d, v in ev.items()}})
            print(f"{world}: distilled, identification {starts}/{rule}/{n_id} trials/seed "
                  f"{id_seed}: agreement "
                  f"{agree:.3f}, success d 0/0.5/1 "
                  + " / ".join(f"{100 * v:.1f}" for v in ev.values()) + " %", flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"trials": args.trials, "rows": rows}, indent=1))
    print(f"results: {args.out} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
