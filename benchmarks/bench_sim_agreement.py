"""Agreement of the fast simulator with the pybullet world (generator:
``sim/testing/agreement.py``), on two sets of open-loop rollouts played in both:

* **random rollouts** (default 1,000): 1-3 s, starts from ``sim.rules.sample_starts``, keeper
  speeds 0 / 0.5 / 1, random actions held 2-5 control periods. Prints the event agreement
  rate (target >= 95 %: the same set of goal / ball_out / collision events in a rollout), the
  per-event confusion, the distribution of the largest pose error over the first 1 s
  (learner position and heading, keeper, ball) and the fraction of rollouts within the
  stated tolerance ``POSE_TOLERANCE``.
* **contact rollouts** (default 500): the learner driven into a moving keeper (keeper speeds
  0 / 0.2 / 0.4 / 1), where random rollouts rarely touch it. Prints the per-rollout
  collision agreement (both simulators saw a collision, or neither did), the share of
  rollouts with a collision in each and their ratio (pybullet / fast simulator), and the
  collision events (contacts entered) per rollout, overall and per keeper speed.

Usage: ``python benchmarks/bench_sim_agreement.py [N] [SEED] [--pocket] [--keeper RULE]
[--contact M]`` (defaults 1000, 0, flat bumper, keeper rule ``box``, 500; ``--pocket``:
both worlds with the learner's ball pocket, the world of the best learning set-up;
``--keeper``: one of ``sim.keeper.KEEPER_RULES``; ``N`` or ``M`` 0 skips that set). Takes
several minutes: the pybullet world runs the rollouts one after another.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim.keeper import KEEPER_RULES  # noqa: E402
from sim.testing import agreement as ag  # noqa: E402

PERCENTILES = (50, 90, 95, 99, 100)


def play(r: ag.Rollouts, pocket: bool, keeper: str, speeds) -> tuple[ag.Trace, ag.Trace, float,
                                                                      float]:
    """Both simulators' traces of ``r`` and their wall times (s): pybullet, fast."""
    t0 = time.perf_counter()
    fast = ag.run_fast(r, pocket=pocket, keeper=keeper)
    t_fast = time.perf_counter() - t0
    worlds = ag.make_worlds(pocket=pocket, keeper=keeper, speeds=speeds)
    try:
        t0 = time.perf_counter()
        world = ag.run_world(worlds, r)
        t_world = time.perf_counter() - t0
    finally:
        for w in worlds.values():
            w.close()
    return world, fast, t_world, t_fast


def random_section(n: int, seed: int, pocket: bool, keeper: str) -> None:
    r = ag.make_rollouts(np.random.default_rng(seed), n)
    world, fast, t_world, t_fast = play(r, pocket, keeper, ag.KEEPER_SPEEDS)
    agree = ag.event_agreement(world, fast)
    print(f"random rollouts: {n} (seed {seed}), {r.steps.sum() / 10:.0f} simulated s; "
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
    collided = (world.collisions > 0) | (fast.collisions > 0)
    for k, tol in ag.POSE_TOLERANCE.items():
        v = getattr(err, k)
        q = np.nanpercentile(v, PERCENTILES)
        unit = "rad" if k.endswith("yaw") else "m"
        out = v > tol
        print(f"  {k:11s} " + " ".join(f"{x:6.3f}" for x in q)
              + f" {unit};  within {tol} {unit}: {100 * frac[k]:.1f} % (out: {out.sum()}, "
              f"{(out & collided).sum()} of them with a collision)")


def _collision_row(c: ag.CollisionAgreement) -> str:
    return (f"agreement {100 * c.agreement:5.1f} %; with a collision: pybullet "
            f"{100 * c.rate_a:5.1f} %, fastsim {100 * c.rate_b:5.1f} % (ratio {c.ratio:4.2f}); "
            f"events per rollout {c.events_a:.2f} / {c.events_b:.2f}")


def contact_section(n: int, seed: int, pocket: bool, keeper: str) -> None:
    r = ag.make_contact_rollouts(np.random.default_rng(seed), n, pocket=pocket)
    world, fast, t_world, t_fast = play(r, pocket, keeper, ag.CONTACT_KEEPER_SPEEDS)
    c = ag.collision_agreement(world, fast)
    print(f"contact rollouts: {n} (seed {seed}), {r.steps.sum() / 10:.0f} simulated s; "
          f"pybullet {t_world:.1f} s, fastsim (batched) {t_fast:.2f} s")
    print(f"collisions: {_collision_row(c)}")
    print(f"  rollouts with a collision in pybullet only {c.only_a}, in fastsim only {c.only_b}")
    for ks in ag.CONTACT_KEEPER_SPEEDS:
        m = r.keeper_speed == ks
        print(f"  keeper speed {ks:.1f} ({m.sum():3d}): "
              f"{_collision_row(ag.collision_agreement(world, fast, m))}")
    print(f"  event agreement (goal / ball_out / collision): "
          f"{100 * ag.event_agreement(world, fast).mean():.1f} %")


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("n", nargs="?", type=int, default=1000, help="random rollouts")
    p.add_argument("seed", nargs="?", type=int, default=0)
    p.add_argument("--pocket", action="store_true", help="the learner carries its ball pocket")
    p.add_argument("--keeper", default="box", choices=sorted(KEEPER_RULES),
                   help="the keeper's rule (sim.keeper.KEEPER_RULES)")
    p.add_argument("--contact", type=int, default=500, help="contact rollouts")
    args = p.parse_args(argv)
    if args.n < 0 or args.contact < 0:
        p.error("the rollout counts must be >= 0")
    print(f"{'pocket' if args.pocket else 'flat-bumper'} world, keeper rule {args.keeper}")
    if args.n:
        random_section(args.n, args.seed, args.pocket, args.keeper)
    if args.contact:
        contact_section(args.contact, args.seed, args.pocket, args.keeper)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
