"""Keep training a saved policy at one keeper speed, and evaluate it greedy (2,000 trials at
keeper speeds 0 / 0.2 / 0.4) after every chunk: does learning against a moving keeper improve
a policy learned at speed 0? (records/fine_tune/*.txt; records/fine_tune/INDEX.md says which
command made which file.)

    python experiments/curriculum/fine_tune.py out/R0_s0.npz --speed 0.2 --alpha 0.03
    python experiments/curriculum/fine_tune.py out/k1_s0.npz --speed 0.2 --alpha 0.03 \
        --keeper guard --falling --chunks 10
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from learning.policy import LearnedPolicy
from learning.train import TrainConfig, evaluate, run_trials
from sim.fastsim import FastSim

ap = argparse.ArgumentParser()
ap.add_argument("policy"); ap.add_argument("--speed", type=float, default=0.2)
ap.add_argument("--alpha", type=float, default=0.03); ap.add_argument("--chunks", type=int, default=6)
ap.add_argument("--chunk", type=int, default=2000); ap.add_argument("--pen", type=float, default=-0.3)
ap.add_argument("--mix", type=float, default=0.0,
                help="share of the restarts (drawn per group of trials that restart together) "
                     "at keeper speed 0 instead of --speed")
ap.add_argument("--falling", action="store_true",
                help="the learning rate falls linearly from --alpha to 0 over the chunks")
ap.add_argument("--allcomb", action="store_true")
ap.add_argument("--lam", type=float, default=None)
ap.add_argument("--keeper", default="box")
ap.add_argument("--consistent", action="store_true")
ap.add_argument("--freeze-shoot", action="store_true")
ap.add_argument("--freeze", default="", help="tables kept as they are: any of shoot,avoid,comb")
ap.add_argument("--holdk", type=int, default=None)
ap.add_argument("--eval-speeds", default="0,0.2,0.4"); ap.add_argument("--margin", type=float, default=None)
a = ap.parse_args()
pol = LearnedPolicy.load(a.policy)
pol.meta["keeper"] = a.keeper
if a.holdk is not None: pol.meta["hold_on"]["keeper"] = a.holdk
if a.margin is not None: pol.q.margin = a.margin
if a.allcomb:
    q = pol.q
    s_idx = np.repeat(np.arange(q.q_shoot.shape[0]), q.n_keeper)
    k_idx = np.tile(np.arange(q.n_keeper), q.q_shoot.shape[0])
    new = ~q.relearn
    q.q_comb[new] = q.q_shoot[s_idx[new]] + q.q_avoid[k_idx[new]]
    q.relearn[:] = True
speeds = [float(s) for s in a.eval_speeds.split(",")]
frozen = {t for t in a.freeze.split(",") if t} | ({"shoot"} if a.freeze_shoot else set())
if frozen:
    from learning.modular import ModularQ
    orig = ModularQ.update_rows
    def upd(self, *args, **kw):
        keep = {t: getattr(self, "q_" + t).copy() for t in frozen}
        orig(self, *args, **kw)
        for t, v in keep.items():
            getattr(self, "q_" + t)[:] = v
    ModularQ.update_rows = upd
def ev():
    return {s: round(evaluate(pol, 2000, speed=s, seed=99, epsilon=0.0)["success"], 3) for s in speeds}
print("start", ev(), "relearn", round(pol.q.relearn.mean(), 3), flush=True)
rng = np.random.default_rng(5)
mix_rng = np.random.default_rng(6)
cfg = TrainConfig(alpha=a.alpha, hold_cap=pol.hold_cap, reward_collision=a.pen, lam=a.lam, consistent=a.consistent)
for c in range(a.chunks):
    if a.falling:  # each chunk at the rate of its middle
        cfg.alpha = a.alpha * (1.0 - (c + 0.5) / a.chunks)
    sim = FastSim(1024, seed=int(rng.integers(2**31)), pocket=True, keeper=a.keeper)
    coder = pol.coder(1024)
    out = []
    run_trials(pol, sim, coder, a.chunk, rng, cfg, True, lambda i, s, c_, sp, d: out.append((s, c_)),
               difficulty=lambda: 1.0,
               speed=lambda: 0.0 if a.mix and mix_rng.random() < a.mix else a.speed)
    tr = np.mean(out, axis=0)
    print(f"after {(c+1)*a.chunk}: train succ {tr[0]:.3f} coll {tr[1]:.3f} greedy", ev(),
          "relearn", round(pol.q.relearn.mean(), 3), flush=True)
