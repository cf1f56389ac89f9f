"""How the trials of the reproduction's final policies end, and how often the robots touch:
goal / ball out / time-out shares, the share of trials with a collision, contacts per trial,
and the mean undiscounted return the learner is trained on (+1 a goal, the collision reward
on entering each contact), greedy from the full starts, 2,000 trials per speed.

    python experiments/curriculum/outcomes.py [SEED] > experiments/curriculum/records/outcomes.txt

Reads results/policies/<variant>-s<SEED>.npz (written by `soccerbot reproduce`, not
committed) and builds the expert's table on that seed's model as the sweep does.
"""
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
import sim.fastsim as fastsim
from learning.baselines import expert_table
from learning.policy import LearnedPolicy
from learning.profile import Profile
from learning.reproduce.adapter import TABLE_TRIALS_PER_SPEED
from learning.train import evaluate

counts = {}
_step = fastsim.FastSim.step


def counting_step(self, *args, **kwargs):
    """FastSim.step, counting the trials' ends and the contacts it reports."""
    r = _step(self, *args, **kwargs)
    for name in ("goal", "ball_out", "timeout", "collision"):
        counts[name] = counts.get(name, 0) + int(np.asarray(getattr(r, name)).sum())
    return r


fastsim.FastSim.step = counting_step

seed = int(sys.argv[1]) if len(sys.argv) > 1 else 0
prof = Profile.load("best")
pols = {v: LearnedPolicy.load(ROOT / "results" / "policies" / f"{v}-s{seed}.npz")
        for v in ("speed0-only", "proposed", "direct-0.2")}
some = pols["proposed"]
pols["expert-table"] = expert_table(
    some.models, some.quantiser, [round(0.1 * i, 1) for i in range(11)], TABLE_TRIALS_PER_SPEED,
    seed=104729 * (seed + 1), epsilon=prof.learner.epsilon, pocket=prof.world.pocket,
    keeper=prof.world.keeper, hold_on=prof.learner.hold_on)
print(f"seed {seed}, greedy, full starts, 2,000 trials; shares of trials in %; return = goals "
      f"+ ({prof.learner.reward_collision}) x contacts, per trial")
print("policy          speed  goal  ball-out  time-out  collided  contacts/trial  return")
for name, p in pols.items():
    for speed in (0.0, 0.2, 0.4):
        counts.clear()
        e = evaluate(p, 2000, speed=speed, seed=3, epsilon=0.0)
        ends = counts["goal"] + counts["ball_out"] + counts["timeout"]
        contacts = counts["collision"] / ends
        ret = counts["goal"] / ends + prof.learner.reward_collision * contacts
        print(f"{name:14s}  {speed:4.1f}  {100 * counts['goal'] / ends:4.1f}  "
              f"{100 * counts['ball_out'] / ends:8.1f}  {100 * counts['timeout'] / ends:8.1f}  "
              f"{100 * e['collision']:8.1f}  {contacts:14.2f}  {ret:6.3f}", flush=True)
