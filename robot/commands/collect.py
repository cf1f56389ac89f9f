"""``soccerbot collect --keeper-speed 1.0 --trials N --out LOG.mcap``: data for identification.

Runs trials in the fast simulator (:class:`sim.fastsim.FastSim`, features from
:func:`sim.projection.project_features`, never ground truth) with the goalkeeper at the given
speed and exploring actions: a uniformly random action of the 7, held for a geometric number
of control periods (mean ``--mean-hold``, default 5 = 0.5 s) so that the slow modes are
excited. Records per step ``/perception/features`` and ``/policy/action`` (same stamp, action
after features), and ``/trial/event`` ``start`` / outcome / ``end`` per trial, with the
recorder (:class:`logs.Recorder`). Trials are simulated ``--batch`` at a time but written one
after another on a simulated clock (control period steps), so log times increase; the
command waits for the recorder's writer rather than letting its bounded queue drop.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from spec.features import FEATURE_SLICES, OBJECTS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("collect", help="record exploring trials for CVA identification")
    p.add_argument("--keeper-speed", type=float, default=1.0, help="keeper speed, 0..1 vmax")
    p.add_argument("--trials", type=int, default=200, help="number of trials")
    p.add_argument("--out", required=True, help="MCAP file to write")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch", type=int, default=256, help="trials simulated together")
    p.add_argument("--mean-hold", type=float, default=5.0,
                   help="mean number of control periods an exploring action is held")
    p.add_argument("--npz", default=None, help="also write the trials as .npz (identify input)")
    p.set_defaults(func=run)


def simulate(trials: int, keeper_speed: float, seed: int = 0, batch: int = 256,
             mean_hold: float = 5.0):
    """Yield ``(features (T, 20), actions (T,) int, outcome str)`` per finished trial."""
    from sim.fastsim import FastSim
    from spec.kinematics import NUM_ACTIONS

    if trials < 1:
        raise ValueError(f"--trials must be >= 1, got {trials}")
    if mean_hold < 1:
        raise ValueError(f"--mean-hold must be >= 1, got {mean_hold}")
    rng = np.random.default_rng(seed)
    b = min(batch, trials)
    sim = FastSim(b, keeper_speed=keeper_speed, seed=seed)
    feats = sim.reset()
    hist_f = [[f.copy()] for f in feats]
    hist_a: list[list[int]] = [[] for _ in range(b)]
    act = rng.integers(0, NUM_ACTIONS, size=b)
    started, finished = b, 0
    active = np.ones(b, dtype=bool)
    while finished < trials:
        change = rng.random(b) < 1.0 / mean_hold
        act = np.where(change, rng.integers(0, NUM_ACTIONS, size=b), act)
        res = sim.step(act)
        for i in np.flatnonzero(active):
            hist_a[i].append(int(act[i]))
            if res.done[i]:
                ev = res.events(i)
                outcome = next((e for e in ev if e != "collision"), "timeout")
                yield np.asarray(hist_f[i]), np.asarray(hist_a[i]), outcome
                finished += 1
                active[i] = started < trials
                started += active[i]
            else:
                hist_f[i].append(res.features[i].copy())
        ended = res.done & active
        if ended.any():
            feats = sim.reset(mask=ended)
            for i in np.flatnonzero(ended):
                hist_f[i], hist_a[i] = [feats[i].copy()], []
        if not active.any():
            break


def run(args: argparse.Namespace) -> int:
    import sys

    from logs.errors import LogError

    try:
        return _collect(args)
    except LogError as err:
        print(f"soccerbot collect: error: {err}", file=sys.stderr)
        return 2


def _collect(args: argparse.Namespace) -> int:
    import time

    from logs.recorder import Recorder, RecorderConfig
    from spec.field import CONTROL_PERIOD_S
    from spec.kinematics import ACTION_PHI, ACTION_V

    out = Path(args.out)
    period_ns = int(round(CONTROL_PERIOD_S * 1e9))
    clock = 0
    npz: dict[str, np.ndarray] = {}
    cfg = {"keeper_speed": args.keeper_speed, "trials": args.trials, "seed": args.seed,
           "mean_hold": args.mean_hold, "source": "sim.fastsim.FastSim"}
    n_steps = 0
    queue = 1 << 16
    with Recorder(out, RecorderConfig(queue_size=queue), run_config=cfg, seed=args.seed) as rec:
        for k, (f, a, outcome) in enumerate(simulate(args.trials, args.keeper_speed,
                                                     args.seed, args.batch, args.mean_hold)):
            rec.write("/trial/event", {"event": "start", "trial": k,
                                       "keeper_speed": args.keeper_speed}, clock)
            for t in range(len(a)):
                stamp = clock + t * period_ns
                row = f[t]
                # the record names the keeper's block "robot", as perception does
                blocks = dict(zip(("ball", "goal", "robot"),
                                  (row[FEATURE_SLICES[o]] for o in OBJECTS), strict=True))
                rec.write("/perception/features", {
                    **{k: b.tolist() for k, b in blocks.items()},
                    **{f"{k}_visible": bool(b[0] > 0) for k, b in blocks.items()}}, stamp)
                rec.write("/policy/action", {"action": int(a[t]), "v": int(ACTION_V[a[t]]),
                                             "phi": int(ACTION_PHI[a[t]]), "random": True},
                          stamp)
            end = clock + len(a) * period_ns
            rec.write("/trial/event", {"event": outcome, "trial": k}, end)
            rec.write("/trial/event", {"event": "end", "trial": k}, end)
            clock = end + period_ns
            # Offline: wait for the writer instead of letting the bounded queue drop.
            while rec.stats.handed - rec.stats.written > queue // 2:
                time.sleep(0.002)
            n_steps += len(a)
            if args.npz:
                npz[f"features_{k}"] = f[:len(a)]
                npz[f"actions_{k}"] = a
    stats = rec.stats
    if stats.dropped or stats.rejected or rec.error:
        raise ValueError(f"recording incomplete: {stats.dropped} dropped, {stats.rejected} "
                         f"rejected, error {rec.error}; see {out}")
    if args.npz:
        np.savez_compressed(args.npz, **npz)
    print(f"collected {args.trials} trials, {n_steps} steps, keeper speed "
          f"{args.keeper_speed} -> {out}")
    return 0
