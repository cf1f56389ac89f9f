"""Which greedy actions a saved policy's shooting module flips in N trials of training at one
keeper speed, and how close the action values were: ``python flips.py SPEED ALPHA N``.
"""
import copy
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from learning.policy import LearnedPolicy
from learning.train import TrainConfig, run_trials
from sim.fastsim import FastSim

speed = float(sys.argv[1]); alpha = float(sys.argv[2]); n = int(sys.argv[3])
pol = LearnedPolicy.load(Path(__file__).resolve().parent / "out" / "R0_s0.npz")
q0 = copy.deepcopy(pol.q)
# visit counts of acted states (frozen policy, greedy) at this speed
visits_s = np.zeros(q0.q_shoot.shape[0]) 
rng = np.random.default_rng(5)
cfg = TrainConfig(alpha=alpha, hold_cap=pol.hold_cap)
sim = FastSim(1024, seed=1, pocket=True); coder = pol.coder(1024)
# count decisions per trial by wrapping update_rows
orig = type(pol.q).update_rows
cnt = {"upd": 0, "self": 0}
def wrapped(self, rows, shoot_s, keeper_s, action, r_goal, r_c, next_s, next_k, terminal, alpha, gamma):
    cnt["upd"] += len(rows)
    if not terminal:
        cnt["self"] += int(np.sum(shoot_s[rows] == next_s[rows]))
    np.add.at(visits_s, shoot_s[rows], 1)
    return orig(self, rows, shoot_s, keeper_s, action, r_goal, r_c, next_s, next_k, terminal, alpha, gamma)
type(pol.q).update_rows = wrapped
out = []
steps = run_trials(pol, sim, coder, n, rng, cfg, True, lambda i, s, c, sp, d: out.append(s), speed=lambda: speed)
print(f"speed {speed}: trials {n} steps {steps} updates {cnt['upd']} ({cnt['upd']/n:.1f}/trial), shoot self-transitions {cnt['self']/cnt['upd']:.2f}, train succ {np.mean(out):.3f}")
q1 = pol.q
g0 = q0.q_shoot.argmax(1); g1 = q1.q_shoot.argmax(1)
w = visits_s / visits_s.sum()
flip = g0 != g1
print(f"shoot states flipped: {flip.sum()} carrying {w[flip].sum():.2f} of updates")
top = np.argsort(-w * flip)[:8]
for s in top:
    if not flip[s]: continue
    print(f" s{s} w{w[s]:.3f} old a{g0[s]}: {q0.q_shoot[s, g0[s]]:.3f}->{q1.q_shoot[s, g0[s]]:.3f}; new a{g1[s]}: {q0.q_shoot[s, g1[s]]:.3f}->{q1.q_shoot[s, g1[s]]:.3f}")
# comb
print("relearn", q0.relearn.mean(), q1.relearn.mean())
