"""The reproduction's final policies acted on by other rules than the one they learned with:
which of the modular learner's tables costs the goals? Greedy, full starts, 2,000 trials per
speed, every seed of results/ (its policies/<variant>-s<seed>.npz, written by
`soccerbot reproduce`, not committed):

* ``as-is``: as trained (the re-learning region's combined table where the avoiding module
  objects, the modules' sum elsewhere);
* ``composite``: the modules' sum ``Q_shoot + Q_avoid`` everywhere (the combined table unused);
* ``shoot-only``: the shooting module alone (keeper ignored).

    python experiments/curriculum/acting_rules.py [SWEEP ...] > experiments/curriculum/records/acting_rules.txt

``SWEEP``: sweep folders whose ``policies/`` to read (default ``results``); seeds from several
folders are pooled.

Then, per rule, the premise's paired comparison at 0.2 and 0.4 vmax (proposed minus
speed0-only and minus direct, mean over seeds and 95 % t-interval).
"""
import copy
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from learning.policy import LearnedPolicy
from learning.reproduce.results import mean_ci
from learning.train import evaluate

SPEEDS = {"speed0-only": (0.0, 0.2, 0.4), "proposed": (0.0, 0.2, 0.4), "direct-0.2": (0.2,),
          "direct-0.4": (0.4,)}
RULES = ("as-is", "composite", "shoot-only")


def acted(policy: LearnedPolicy, rule: str) -> LearnedPolicy:
    if rule == "as-is":
        return policy
    p = copy.deepcopy(policy)
    p.q.relearn[:] = False
    if rule == "shoot-only":
        p.q.q_avoid[:] = 0.0
    return p


folders = [Path(a) for a in sys.argv[1:]] or [ROOT / "results"]
where = {int(f.stem.rsplit("-s", 1)[1]): folder for folder in folders
         for f in (folder / "policies").glob("proposed-s*.npz")}
seeds = sorted(where)
res = {}  # (variant, rule, speed) -> {seed: (success, collision)}
for v, speeds in SPEEDS.items():
    for seed in seeds:
        pol = LearnedPolicy.load(where[seed] / "policies" / f"{v}-s{seed}.npz")
        for rule in RULES:
            p = acted(pol, rule)
            for s in speeds:
                e = evaluate(p, 2000, speed=s, seed=3, epsilon=0.0)
                res.setdefault((v, rule, s), {})[seed] = (e["success"], e["collision"])
print(f"seeds {seeds}; success / collision in %, means over seeds")
print("variant       rule         0.0           0.2           0.4")
for v in SPEEDS:
    for rule in RULES:
        cells = []
        for s in (0.0, 0.2, 0.4):
            d = res.get((v, rule, s))
            cells.append("      -     " if d is None else "{:5.1f} / {:4.1f}".format(
                *(100 * np.mean([x[i] for x in d.values()]) for i in (0, 1))))
        print(f"{v:12s}  {rule:10s}  " + "  ".join(cells))
print("\npremise, paired by seed: proposed minus speed0-only / minus direct, success points"
      " [95 % CI]")
for rule in RULES:
    parts = []
    for s, direct in ((0.2, "direct-0.2"), (0.4, "direct-0.4")):
        prop = res[("proposed", rule, s)]
        for other in ("speed0-only", direct):
            o = res[(other, rule, s)]
            m, lo, hi = mean_ci([100 * (prop[k][0] - o[k][0]) for k in seeds])
            parts.append(f"{s} vs {other}: {m:+.1f} [{lo:+.1f}, {hi:+.1f}]")
    print(f"{rule:10s}  " + "; ".join(parts))
