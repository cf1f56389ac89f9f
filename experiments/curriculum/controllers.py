"""Hand-written controllers at several keeper speeds and keeper rules (fast simulator, full
starts, 2,000 trials, greedy): what the world allows before any learning.

    python experiments/curriculum/controllers.py forward,expert,aware 0,0.1,0.2,0.4 pocket guard

``aware`` is the feature controller that, pushing the ball, aims at the wider gap between the
keeper and a goal post (the project's controllers know nothing of the keeper).
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from learning.baselines import NEAR_BALL_Y, feature_expert
from sim.fastsim import FastSim


def aware(f, last_right, goal_right, margin=0.25):
    """feature_expert, but when pushing: aim at the goal's wider open side beside the keeper."""
    a = feature_expert(f, last_right, goal_right)
    bvis, gvis, kvis = f[:, 0] > 0, f[:, 4] > 0, f[:, 15] > 0
    by = f[:, 2]
    near = bvis & (by > NEAR_BALL_Y)
    # goal x extent from corners tl_x (7), tr_x (9), br_x(11), bl_x (13) -> indices 4+3.. 
    gl = np.minimum(f[:, 7], f[:, 13]); gr = np.maximum(f[:, 9], f[:, 11])
    kx, kw = f[:, 16], f[:, 18]
    kl, kr = kx - kw / 2, kx + kw / 2
    left_gap = np.clip(kl - gl, 0, None); right_gap = np.clip(gr - kr, 0, None)
    tgt = np.where(left_gap > right_gap, (gl + kl) / 2, (kr + gr) / 2)
    use = near & gvis & kvis & (kr > gl) & (kl < gr)
    a2 = np.where(tgt < -0.2, 2, np.where(tgt > 0.2, 3, 1))
    return np.where(use, a2, a)

def run(policy, n=2000, speed=0.0, seed=0, eps=0.0, pocket=True, difficulty=1.0, **simkw):
    sim = FastSim(n, keeper_speed=speed, seed=seed, difficulty=difficulty, pocket=pocket, **simkw)
    rng = np.random.default_rng(seed + 1)
    f = sim.features()
    lr = np.zeros(n, bool); gr = np.zeros(n, bool)
    goal = np.zeros(n, bool); coll = np.zeros(n, bool); done = np.zeros(n, bool)
    while not done.all():
        lr = np.where(f[:, 0] > 0, f[:, 1] > 0, lr)
        gr = np.where(f[:, 4] > 0, f[:, 5] > 0, gr)
        if policy == "forward": a = np.ones(n, np.int64)
        elif policy == "random": a = rng.integers(0, 7, n)
        elif policy == "expert": a = feature_expert(f, lr, gr)
        elif policy == "aware": a = aware(f, lr, gr)
        a = np.where(rng.random(n) < eps, rng.integers(0, 7, n), a)
        res = sim.step(a)
        goal |= res.goal
        coll |= res.collision & ~done
        done = res.done; f = res.features
    return goal.mean(), coll.mean()

if __name__ == "__main__":
    pols = sys.argv[1].split(",")
    speeds = [float(s) for s in sys.argv[2].split(",")]
    pocket = sys.argv[3] == "pocket" if len(sys.argv) > 3 else True
    keeper = sys.argv[4] if len(sys.argv) > 4 else "box"
    for p in pols:
        row = []
        for s in speeds:
            g, c = run(p, speed=s, pocket=pocket, keeper=keeper)
            row.append(f"{100*g:5.1f}/{100*c:5.1f}")
        print(p, keeper, "pocket" if pocket else "flat", " | ".join(row), flush=True)
