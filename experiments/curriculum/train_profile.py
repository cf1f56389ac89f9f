"""Train a profile's learner at keeper speed 0 only, with a given keeper dimension, on the
reproduction's model of a seed (results/models/seedN), save its policy and print its greedy
success (2,000 trials, full starts) at keeper speeds 0 / 0.2 / 0.4: the starting points of
fine_tune.py's k1_* and k4_* records.

    python experiments/curriculum/train_profile.py --seed 0 --dim 4 --out out/k4_s0.npz
"""
import argparse
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from learning.profile import Profile
from learning.train import evaluate, load_model, train

ap = argparse.ArgumentParser()
ap.add_argument("--profile", default="best")
ap.add_argument("--seed", type=int, default=0)
ap.add_argument("--dim", type=int, default=1)
ap.add_argument("--out", required=True)
a = ap.parse_args()
cfg = replace(Profile.load(a.profile).train_config(seed=a.seed), dim=a.dim, max_speed=0.0)
models, quant = load_model(ROOT / "results" / "models" / f"seed{a.seed}")
res = train(models, quant, cfg, eval_trials=0)
Path(a.out).parent.mkdir(parents=True, exist_ok=True)
res.policy.save(a.out)
print(a.out, {s: round(evaluate(res.policy, 2000, speed=s, seed=99, epsilon=0.0)["success"], 3)
              for s in (0.0, 0.2, 0.4)})
