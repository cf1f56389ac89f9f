"""Train one variant of the best set-up (as it stood before the profiles: the ball pocket, mixed
2,000-trial identification, 3-means thresholds, hold_on, alpha 0.15 -> 0, 11 easy-mission
levels, keeper dimension 1) and evaluate its final policy greedy and with 10 % random actions
at keeper speeds 0 / 0.2 / 0.4. One JSON line per run goes to records/train_variants.jsonl.

    python experiments/curriculum/train_variant.py --seed 0 --tag R0 --set max_speed=0.0
    python experiments/curriculum/train_variant.py --seed 0 --tag "direct 0.2" \
        --set speed=0.2 max_speed=0.2 "keeper='guard'"
    python experiments/curriculum/train_variant.py --seed 0 --tag ramp \
        --script "30000:0.1,38000:0.2,46000:0.3,54000:0.4" --set max_speed=0.4

``--set`` takes TrainConfig fields (Python literals); ``--script`` replaces the scheduler by a
scripted speed schedule (scheduler-trial:speed, ...). The models are cached in out/models
(the seed's identification in the box-keeper world).
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))
from learning.policy import parse_hold_on
from learning.train import TrainConfig, build_model, evaluate, load_model, save_model, train

BEST = dict(pocket=True, hold_on=parse_hold_on("ball=1,goal=2,keeper=1"),
            lem_levels=tuple(np.round(np.arange(0, 1.01, 0.1), 1)), lem_max_trials=1000,
            alpha=0.15, alpha_end=0.0, dim=1)

def model(seed, root=None):
    root = root or HERE / "out" / "models"
    f = root / f"seed{seed}"
    if f.exists():
        return load_model(f)
    m, q = build_model(seed=seed, n_trials=2000, starts="mixed", thresholds="kmeans", pocket=True)
    save_model(f, m, q)
    return m, q

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--model-seed", type=int, default=None)
    ap.add_argument("--tag", default="x")
    ap.add_argument("--set", nargs="*", default=[], help="key=value TrainConfig overrides (python literals)")
    ap.add_argument("--sched", nargs="*", default=[], help="scheduler key=value")
    ap.add_argument("--speeds", default="0,0.2,0.4")
    ap.add_argument("--eval-trials", type=int, default=2000)
    ap.add_argument("--out", default=str(HERE / "records" / "train_variants.jsonl"))
    ap.add_argument("--save", default=None)
    ap.add_argument("--script", default=None, help="scheduler-trial:speed,... scripted speed schedule")
    a = ap.parse_args()
    models, quant = model(a.seed if a.model_seed is None else a.model_seed)
    kw = dict(BEST)
    for kv in a.set:
        k, v = kv.split("=", 1); kw[k] = eval(v)
    sched = {}
    for kv in a.sched:
        k, v = kv.split("=", 1); sched[k] = eval(v)
    cfg = TrainConfig(seed=a.seed, scheduler=sched, **kw)
    if a.script:
        import learning.train as lt
        from learning.curriculum import Change
        plan = [(int(t), float(v)) for t, v in (x.split(":") for x in a.script.split(","))]
        class Scripted:
            def __init__(self, mode, dim, max_dim, speed=0.0, max_speed=1.0, **k):
                self.speed, self.dim, self.trials, self.finished = 0.0, dim, 0, False
                self.changes = [Change(0, 0.0, dim, "start")]
                self.plan = list(plan)
            def record(self, success):
                self.trials += 1
                if self.plan and self.trials >= self.plan[0][0]:
                    _, self.speed = self.plan.pop(0)
                    c = Change(self.trials, self.speed, self.dim, "script")
                    self.changes.append(c)
                    return c
                return None
        lt.ComplexityScheduler = Scripted
    t0 = time.perf_counter()
    res = train(models, quant, cfg, eval_trials=0)
    wall = time.perf_counter() - t0
    ev = {}
    for s in [float(x) for x in a.speeds.split(",")]:
        e = evaluate(res.policy, a.eval_trials, speed=s, seed=a.seed + 7, epsilon=0.0)
        ev[s] = (round(e["success"], 4), round(e["collision"], 4))
    b = res.bins
    curve = []
    for i in range(0, len(b), 50):
        chunk = b[i:i + 50]
        curve.append((chunk[-1]["trial"], round(float(np.mean([r["success"] for r in chunk])), 3),
                      round(float(np.mean([r["collision"] for r in chunk])), 3),
                      round(chunk[-1]["speed"], 2), chunk[-1]["dim"], round(chunk[-1]["difficulty"], 1)))
    eve = {}
    for s in [float(x) for x in a.speeds.split(",")]:
        e = evaluate(res.policy, a.eval_trials, speed=s, seed=a.seed + 7, epsilon=0.1)
        eve[s] = (round(e["success"], 4), round(e["collision"], 4))
    rec = {"curve": curve, "eval_eps": eve, "tag": a.tag, "seed": a.seed, "set": a.set, "sched": a.sched, "wall": round(wall, 1),
           "changes": res.changes, "final_speed": res.policy.meta["speed"],
           "final_dim": res.policy.q.keeper_dim, "eval_greedy": ev,
           "relearn_frac": float(res.policy.q.relearn.mean())}
    print(json.dumps(rec), flush=True)
    if a.save: res.policy.save(a.save)
    with open(a.out, "a") as fh:
        fh.write(json.dumps(rec) + "\n")

if __name__ == "__main__":
    main()
