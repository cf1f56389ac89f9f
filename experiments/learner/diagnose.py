"""Diagnostics of the shooting task: is the world shootable, can the discrete state express it.

Used for the lab notebook (``experiments/learner/NOTEBOOK.md``); nothing in training depends on it.

* :func:`rollout` - the hand-written controller on the raw camera features
  (:func:`learning.baselines.feature_expert`). It tells how shootable the world and the
  start distribution are.
* :func:`distill` - the expert's actions tabulated on the learner's discrete state (majority
  action per state over the expert's own rollouts), turned into a greedy table policy: how
  much of the expert the quantised CVA state can express.
* :func:`component_correlations` - what each CVA state component correlates with among its
  object's raw features.

``python -m experiments.learner.diagnose MODEL_FOLDER [TRIALS]`` prints all three.
"""

from __future__ import annotations

import sys

import numpy as np

from learning.baselines import feature_expert
from learning.modular import ModularQ
from learning.policy import FEATURE_SLICES, OBJECTS, LearnedPolicy, StateCoder, action_codes
from sim.fastsim import FastSim


def rollout(n: int, difficulty: float = 1.0, seed: int = 0, epsilon: float = 0.0,
            observer=None, goal_memory: bool = True, pocket: bool = False) -> dict:
    """Run the expert for ``n`` trials at keeper speed 0 (with its goal memory unless
    ``goal_memory`` is False; in the ``pocket`` world if set); ``observer(features, u_prev,
    actions, live)`` is called every step. Returns success/collision/ball-out/timeout rates."""
    sim = FastSim(n, seed=seed, difficulty=difficulty, pocket=pocket)
    rng = np.random.default_rng(seed + 1)
    f = sim.features()
    last_right = np.zeros(n, bool)
    goal_right = np.zeros(n, bool)
    u = np.zeros((n, 2))
    out = {k: np.zeros(n, bool) for k in ("goal", "collision", "ball_out", "timeout")}
    done = np.zeros(n, bool)
    while not done.all():
        last_right = np.where(f[:, 0] > 0, f[:, 1] > 0, last_right)
        goal_right = np.where(f[:, 4] > 0, f[:, 5] > 0, goal_right)
        a = feature_expert(f, last_right, goal_right if goal_memory else None)
        a = np.where(rng.random(n) < epsilon, rng.integers(0, 7, n), a)
        if observer is not None:
            observer(f, u, a, ~done)
        res = sim.step(a)
        for k in ("goal", "ball_out", "timeout"):
            out[k] |= getattr(res, k)
        out["collision"] |= res.collision & ~done
        done, f, u = res.done, res.features, action_codes(a)
    return {k: float(v.mean()) for k, v in out.items()} | {"mean_steps": float(sim.steps.mean())}


def distill(models: dict, quantiser, n: int = 1000, keeper_dim: int = 4, seed: int = 5,
            difficulties=(0.0, 1.0), pocket: bool = False,
            goal_memory: bool = True) -> tuple[LearnedPolicy, float]:
    """The expert's majority action per discrete state as a plain greedy table policy
    (the expert run in the flat or the ``pocket`` world, the policy marked with it).

    Returns:
        ``(policy, agreement)``: the policy (plain Q over the full state, hold cap 20) and
        the fraction of the expert's decisions its table reproduces.
    """
    q = ModularQ(models["ball"].order, models["goal"].order, keeper_dim, plain=True)
    counts = np.zeros(q.q_comb.shape)
    for d in difficulties:
        coder = StateCoder(models, quantiser, keeper_dim, n)

        def obs(f, u, a, live, coder=coder):
            b, g, k = coder.codes(u, f)
            c = q.comb_state(q.shoot_state(b, g), k)
            np.add.at(counts, (c[live], a[live]), 1)

        rollout(n, d, seed, observer=obs, goal_memory=goal_memory, pocket=pocket)
    seen = counts.sum(1) > 0
    q.q_comb[np.flatnonzero(seen), counts[seen].argmax(1)] = 1.0
    meta = {"mode": "distilled", "pocket": bool(pocket)}
    return LearnedPolicy(models, quantiser, q, 20, meta), float(
        counts.max(1).sum() / counts.sum())


def component_correlations(models: dict, quantiser, n: int = 200, steps: int = 150,
                           seed: int = 7) -> dict:
    """``{obj: [(component, [(feature index, corr), ...top 3])]}`` over exploration data."""
    from learning.train import collect_exploration

    a, f, valid = collect_exploration(n, steps, seed=seed)
    coder = StateCoder(models, quantiser, models["keeper"].order, n)
    u = np.zeros((n, 2))
    xs_all = {o: [] for o in OBJECTS}
    ys_all = {o: [] for o in OBJECTS}
    for t in range(steps):
        xs, _ = coder.states(u, f[:, t])
        for o in OBJECTS:
            y = f[:, t, FEATURE_SLICES[o]]
            keep = (y[:, 0] > 0) & valid[:, t] & (t > 3)
            xs_all[o].append(xs[o][keep])
            ys_all[o].append(y[keep])
        u = action_codes(a[:, t])
    out = {}
    for o in OBJECTS:
        x, y = np.concatenate(xs_all[o]), np.concatenate(ys_all[o])
        rows = []
        for j in range(x.shape[1]):
            c = np.array([np.corrcoef(x[:, j], y[:, i])[0, 1] for i in range(y.shape[1])])
            top = np.argsort(-np.abs(np.nan_to_num(c)))[:3]
            rows.append((j, [(int(i), float(c[i])) for i in top]))
        out[o] = rows
    return out


def main(argv: list[str]) -> None:
    from learning.train import evaluate, load_model
    from spec.features import FIELDS

    models, quantiser = load_model(argv[0])
    n = int(argv[1]) if len(argv) > 1 else 1000
    names = FIELDS
    for o, rows in component_correlations(models, quantiser).items():
        print(f"{o}: canonical correlations "
              f"{np.round(models[o].canonical_correlations[:models[o].order], 3).tolist()}")
        for j, top in rows:
            print(f"  component {j}: " + ", ".join(f"{names[o][i]} {c:+.2f}" for i, c in top))
    for d in (0.0, 1.0):
        print(f"expert, difficulty {d}: {rollout(n, d)}")
    pol, agree = distill(models, quantiser, n)
    print(f"distilled table: agreement with the expert {agree:.3f}")
    for d in (0.0, 1.0):
        ev = evaluate(pol, n, seed=11, epsilon=0.0, difficulty=d)
        print(f"distilled table, difficulty {d}: success {ev['success']:.3f} "
              f"collision {ev['collision']:.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
