"""Agreement of the fast simulator with the pybullet world over 1,000 random short rollouts
(1-3 s, starts from ``sim.rules.sample_starts``, keeper speeds 0 / 0.5 / 1, random actions
held 2-5 control periods; generator: ``tests/sim/agreement.py``).

Prints the event agreement rate (target >= 95 %: the same set of goal / ball_out / collision
events in a rollout), the per-event confusion, the distribution of the largest pose error
over the first 1 s (learner position and heading, keeper, ball) and the fraction of rollouts
within the stated tolerance ``POSE_TOLERANCE``.

Usage: ``python benchmarks/bench_sim_agreement.py [N] [SEED] [--pocket]`` (defaults 1000, 0;
``--pocket``: both worlds with the learner's ball pocket, the world of the best learning
set-up). Takes a few minutes: the pybullet world runs the rollouts one after another.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.sim import agreement as ag  # noqa: E402

PERCENTILES = (50, 90, 95, 99, 100)


def main(argv: list[str]) -> int:
    pocket = "--pocket" in argv
    argv = [a for a in argv if a != "--pocket"]
    n = int(argv[0]) if argv else 1000
    seed = int(argv[1]) if len(argv) > 1 else 0
    r = ag.make_rollouts(np.random.default_rng(seed), n)
    t0 = time.perf_counter()
    fast = ag.run_fast(r, pocket=pocket)
    t_fast = time.perf_counter() - t0
    worlds = ag.make_worlds(pocket=pocket)
    try:
        t0 = time.perf_counter()
        world = ag.run_world(worlds, r)
        t_world = time.perf_counter() - t0
    finally:
        for w in worlds.values():
            w.close()
    agree = ag.event_agreement(world, fast)
    print(f"{'pocket' if pocket else 'flat-bumper'} world: "
          f"{n} rollouts (seed {seed}), {r.steps.sum() / 10:.0f} simulated s; "
          f"pybullet {t_world:.1f} s, fastsim (batched) {t_fast:.2f} s")
    print(f"event agreement: {100 * agree.mean():.1f} % (target >= 95 %)")
    for ks in ag.KEEPER_SPEEDS:
        m = r.keeper_speed == ks
        print(f"  keeper speed {ks:.1f}: {100 * agree[m].mean():.1f} % of {m.sum()}")
    print("  per event (both / pybullet only / fastsim only):")
    for e, (both, wo, fo) in ag.event_table(world, fast).items():
        print(f"    {e:9s} {both:4d} / {wo:4d} / {fo:4d}")
    err = ag.pose_errors(world, fast)
    print("largest pose error over the first 1 s, percentiles "
          + "/".join(f"p{p}" for p in PERCENTILES) + ":")
    frac = ag.within_tolerance(err)
    for k, tol in ag.POSE_TOLERANCE.items():
        v = getattr(err, k)
        q = np.nanpercentile(v, PERCENTILES)
        unit = "rad" if k.endswith("yaw") else "m"
        print(f"  {k:11s} " + " ".join(f"{x:6.3f}" for x in q)
              + f" {unit};  within {tol} {unit}: {100 * frac[k]:.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
