"""Which part of the discrete state stops the paper's learner? (lab notebook, section 9)

A diagnostic, not a training path: it swaps the learner's discrete state, object by object,
for bins of the camera features or of the TRUE relative geometry read from the fast
simulator, and trains the paper's tabular one-step Q-learning (gamma 0.9, 10 % random
actions, +1 / -0.3, 7 actions; one table over the state, ``learner="plain"``) from the
easiest starts at keeper speed 0. The product never reads the simulator's state; only this
script does, to find out what the state must distinguish.

State variants per object (``ball``, ``goal``; the keeper is either its first CVA component
or left out):

* ``cva`` - the model's components (the first ``ball_dim`` for the ball) through the
  model's quantiser, as in training;
* ``feat`` - bins of the raw features: ball image x at +-0.37 and image y at -0.33 / 0.0
  (far / approaching / at the bumper), goal image x at +-0.37; lost codes as in training;
* ``true`` - bins of the true geometry: bearing from the robot at +-0.3 rad, ball distance
  at 0.45 / 1.0 m, "lost" beyond +-0.7 rad.

``python -m experiments.learner.state_ablation [--trials 3000] [--seeds 0] [--out FILE]``
prints one row per variant (success per 300 training trials, then the frozen table from the
same starts) and writes them to a JSON file (default
``experiments/learner/records/state_ablation.json``). About 3 s per row after the models are
identified (~1 min on this machine).
"""

from __future__ import annotations

import argparse
import json
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

import learning.policy as policy_mod
import learning.train as train_mod
import sim.fastsim as fastsim_mod
from learning.modular import ModularQ
from learning.quantiser import Quantiser

FEAT_X, FEAT_Y = 0.37, (-0.33, 0.0)
TRUE_BEARING, TRUE_DIST, TRUE_LOST = 0.3, (0.45, 1.0), 0.7


def _bins(x, lo, hi):
    return (np.asarray(x) >= lo).astype(np.int64) + (np.asarray(x) >= hi)


@contextmanager
def state_variant(ball: str, goal: str, keeper: bool, ball_dim: int, pocket: bool):
    """Install the variant for the duration (train() and evaluate() build their own sims)."""
    sims = []
    orig_init, orig_codes, orig_q = (fastsim_mod.FastSim.__init__,
                                     policy_mod.StateCoder.codes, train_mod.ModularQ)

    def init(self, *a, **k):
        k.setdefault("pocket", pocket)
        orig_init(self, *a, **k)
        sims.append(self)

    def codes(self, u, f):
        xs, lost = self.states(u, f)   # one estimator step, as the original codes()
        qz = self.quantiser
        cb = qz.code("ball", xs["ball"][:, :ball_dim], lost["ball"])
        cg = qz.code("goal", xs["goal"], lost["goal"])
        ck = qz.code("keeper", xs["keeper"][:, :self.keeper_dim], lost["keeper"])
        s = sims[-1]
        c, sn = np.cos(s.lyaw), np.sin(s.lyaw)
        dx, dy = s.bx - s.lx, s.by - s.ly
        bear = np.arctan2(-sn * dx + c * dy, c * dx + sn * dy)
        gx, gy = 3.0 - s.lx, -s.ly
        gbear = np.arctan2(-sn * gx + c * gy, c * gx + sn * gy)
        nb = 3 ** ball_dim
        bvis, gvis = f[:, 0] > 0, f[:, 4] > 0
        if ball == "feat":
            cb = np.where(bvis, _bins(f[:, 1], -FEAT_X, FEAT_X) * 3 + _bins(f[:, 2], *FEAT_Y), cb)
        elif ball == "true":
            near = _bins(-np.hypot(dx, dy), -TRUE_DIST[1], -TRUE_DIST[0])
            cb = np.where(np.abs(bear) > TRUE_LOST, nb + (bear > 0),
                          _bins(bear, -TRUE_BEARING, TRUE_BEARING) * 3 + near)
        if goal == "feat":
            cg = np.where(gvis, _bins(f[:, 5], -FEAT_X, FEAT_X), cg)
        elif goal == "true":
            cg = np.where(np.abs(gbear) > TRUE_LOST, 9 + (gbear > 0),
                          _bins(gbear, -TRUE_BEARING, TRUE_BEARING))
        if not keeper:
            ck = np.zeros_like(ck)
        return cb.astype(np.int64), cg.astype(np.int64), ck

    class Q(ModularQ):
        def __init__(self, b, g, k, **kw):
            super().__init__(min(b, ball_dim), g, k, **kw)

    fastsim_mod.FastSim.__init__ = init
    policy_mod.StateCoder.codes = codes
    train_mod.ModularQ = Q
    try:
        yield
    finally:
        fastsim_mod.FastSim.__init__ = orig_init
        policy_mod.StateCoder.codes = orig_codes
        train_mod.ModularQ = orig_q


def identify(pocket: bool, easy_data: bool, ball0=None):
    """CVA models + quantiser from exploration at keeper speed 1: from the full starts
    (``build_model``, the default) or from the easy-missions starts d = 0, 0.5, 1
    (``easy_data``); ``ball0`` overrides the ball's first thresholds."""
    orig_init, orig_reset = fastsim_mod.FastSim.__init__, fastsim_mod.FastSim.reset

    def init(self, *a, **k):
        k.setdefault("pocket", pocket)
        orig_init(self, *a, **k)

    fastsim_mod.FastSim.__init__ = init
    try:
        if not easy_data:
            models, quantiser = train_mod.build_model(seed=0)
        else:
            parts = []
            for d in (0.0, 0.5, 1.0):
                def reset(self, starts=None, *, seed=None, mask=None, difficulty=None, _d=d):
                    return orig_reset(self, starts, seed=seed, mask=mask,
                                      difficulty=_d if difficulty is None else difficulty)
                fastsim_mod.FastSim.reset = reset
                parts.append(train_mod.collect_exploration(200, 200, seed=int(10 * d) + 1))
            fastsim_mod.FastSim.reset = orig_reset
            a, f, v = (np.concatenate([p[i] for p in parts]) for i in range(3))
            models = train_mod.identify_models(a, f, v)
            quantiser = train_mod.fit_quantiser(models, a, f, v)
    finally:
        fastsim_mod.FastSim.__init__, fastsim_mod.FastSim.reset = orig_init, orig_reset
    if ball0 is not None:
        th = {o: np.array(t, float) for o, t in quantiser.thresholds.items()}
        th["ball"][0] = ball0
        quantiser = Quantiser(th)
    return models, quantiser


#: (label, model key, ball, goal, keeper, ball_dim, hold_cap)
ROWS = (
    ("paper state (CVA ball 4, goal 2, keeper 1), hold cap 20", "full", "cva", "cva", True, 4, 20),
    ("paper state, hold until the state changes", "full", "cva", "cva", True, 4, 300),
    ("true geometry ball + goal, no keeper, hold cap 20", "full", "true", "true", False, 4, 20),
    ("true geometry ball + goal, no keeper, hold until change", "full", "true", "true", False, 4,
     300),
    ("image-feature bins ball + goal, no keeper, hold until change", "full", "feat", "feat", False,
     4, 300),
    ("true ball + CVA goal, no keeper, hold until change", "full", "true", "cva", False, 4, 300),
    ("CVA ball 2 (easy-start data, ball-0 thresholds 0.2/1.75) + CVA goal, no keeper", "easy_b0",
     "cva", "cva", False, 2, 300),
    ("the same with the CVA keeper (1 component)", "easy_b0", "cva", "cva", True, 2, 300),
    ("the same model, CVA ball 4 + goal, no keeper", "easy_b0", "cva", "cva", False, 4, 300),
)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=3000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--flat", action="store_true", help="the flat-bumper world (default: pocket)")
    ap.add_argument("--out", default="experiments/learner/records/state_ablation.json")
    args = ap.parse_args(argv)
    pocket = not args.flat
    t0 = time.perf_counter()
    models = {"full": identify(pocket, False),
              "easy_b0": identify(pocket, True, ball0=(0.2, 1.75))}
    print(f"models identified in {time.perf_counter() - t0:.0f} s (world: "
          f"{'pocket' if pocket else 'flat bumper'})", flush=True)
    rows = []
    for label, key, ball, goal, keeper, bd, cap in ROWS:
        m, q = models[key]
        for seed in args.seeds:
            with state_variant(ball, goal, keeper, bd, pocket):
                cfg = train_mod.TrainConfig(trials=args.trials, max_speed=0.0, dim=1, batch=250,
                                            lem_levels=(0.0,), learner="plain", hold_cap=cap,
                                            seed=seed)
                res = train_mod.train(m, q, cfg, eval_trials=0)
                frozen = train_mod.evaluate(res.policy, 1000, difficulty=0.0, seed=5)
            s = [b["success"] for b in res.bins]
            per300 = [float(np.mean(s[i:i + 3])) for i in range(0, len(s), 3)]
            rows.append({"variant": label, "seed": seed, "per300": per300,
                         "frozen": frozen["success"], "hold_cap": cap, "pocket": pocket})
            curve = " ".join(f"{100 * x:.0f}" for x in per300)
            print(f"{label} [seed {seed}]: training per 300 {curve} %; frozen "
                  f"{100 * frozen['success']:.1f} %", flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"trials": args.trials, "rows": rows}, indent=1))
    print(f"results: {args.out} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
