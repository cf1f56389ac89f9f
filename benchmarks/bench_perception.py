"""Perception against the analytic projection on pybullet renders, per camera condition, and
its speed; plus the batched projection's speed (the fast simulator's observation function).

Prints, for N random rendered scenes (varied poses, partial views, the keeper mostly in front
of the goal): visibility agreement, centroid error (px at 320x240; objects both call visible
and at most 2 % hidden by a nearer object), area error (objects fully in view), goal corner
error (goal fully in view), for each condition (clean, Gaussian noise sigma 8, brightness and
contrast +-30 %, Gaussian blur 5x5 sigma 1, JPEG quality 70); then the per-frame time on one
core (``cv2.setNumThreads(1)``) at 160x120, 320x240 and 640x480: wall and thread CPU time,
beside the frame's HSV conversion alone (a floor no perception can go under, measured in the
same loop, so the ratio holds on a loaded machine).

Usage: ``python benchmarks/bench_perception.py [--scenes 500] [--seed 0]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from perception import extract_features  # noqa: E402
from sim.camera import DEFAULT_CAMERA  # noqa: E402
from sim.projection import project_features  # noqa: E402
from sim.testing import scenes as S  # noqa: E402

TARGETS = "targets: centroid median <= 1 px, p95 <= 3 px; area median <= 10 %; goal corners " \
          "<= 3 px (fully visible); visibility >= 99 %; <= 1 ms per 320x240 frame"


def _accuracy(n: int, seed: int) -> None:
    from sim.world import PybulletWorld

    cam = DEFAULT_CAMERA
    sc = S.sample_scenes(np.random.default_rng(seed), n)
    t0 = time.perf_counter()
    with PybulletWorld() as world:
        imgs = S.render_images(world, cam, sc)
    print(f"rendered {n} scenes at {cam.width}x{cam.height} in {time.perf_counter() - t0:.1f} s")
    occ = S.occlusion(cam, sc)
    _, _, _, vis = project_features(cam, *S.scene_args(sc), return_visible=True)
    print(f"visible in truth: ball {vis[:, 0].mean():.0%}, goal {vis[:, 1].mean():.0%}, "
          f"robot {vis[:, 2].mean():.0%}; partly hidden (> 2 %): ball "
          f"{(occ[:, 0] > .02).mean():.0%}, goal {(occ[:, 1] > .02).mean():.0%}, robot "
          f"{(occ[:, 2] > .02).mean():.0%}")
    print(TARGETS)
    head = (f"{'condition':<12} {'vis%':>6} {'cen med':>8} {'cen p95':>8} {'ball c95':>8} "
            f"{'goal c95':>8} {'rob c95':>8} {'ball A%':>7} {'goal A%':>7} {'rob A%':>7} "
            f"{'corner med':>10} {'corner p95':>10} {'corner max':>10}")
    print(head)
    rng = np.random.default_rng(seed + 1)
    for cond in S.CONDITIONS:
        feats = [extract_features(S.degrade(im, cond, rng)) for im in imgs]
        r = S.score(cam, sc, feats, occ)
        print(f"{cond:<12} {100 * r['visibility_agree']:6.1f} {r['centroid_px_median']:8.2f} "
              f"{r['centroid_px_p95']:8.2f} {r['ball_centroid_px_p95']:8.2f} "
              f"{r['goal_centroid_px_p95']:8.2f} {r['robot_centroid_px_p95']:8.2f} "
              f"{100 * r['ball_area_relerr_median']:7.1f} {100 * r['goal_area_relerr_median']:7.1f}"
              f" {100 * r['robot_area_relerr_median']:7.1f} {r['goal_corner_px_median']:10.2f} "
              f"{r['goal_corner_px_p95']:10.2f} {r['goal_corner_px_max']:10.2f}", flush=True)
        if cond == "clean":
            clean = feats
    print(f"(fully in view: ball {r['ball_n_full']}, goal {r['goal_n_full']}, robot "
          f"{r['robot_n_full']} scenes)")
    # Systematic offset: the renderer's pixel-centre convention against sim.camera's.
    ball, goal, robot, _ = project_features(cam, *S.scene_args(sc), return_visible=True)
    half = np.array([cam.width / 2, cam.height / 2])
    for k, (name, truth) in enumerate((("ball", ball), ("goal", goal), ("robot", robot))):
        m = np.array([getattr(f, name) for f in clean])
        ok = (m[:, 0] > 0) & (truth[:, 0] > 0) & (occ[:, k] <= 0.02)
        d = ((m[ok, 1:3] - truth[ok, 1:3]) * half).mean(axis=0)
        print(f"mean signed centroid offset {name:<5} (du, dv) = ({d[0]:+.2f}, {d[1]:+.2f}) px")


def _speed(seed: int) -> None:
    from sim.world import PybulletWorld

    cv2.setNumThreads(1)
    sc = S.sample_scenes(np.random.default_rng(seed + 2), 40)
    print("\nper-frame time, one core (cv2.setNumThreads(1)), 40 scenes cycled:")
    with PybulletWorld() as world:
        for w, h in ((160, 120), (320, 240), (640, 480)):
            cam = DEFAULT_CAMERA.with_resolution(w, h)
            imgs = S.render_images(world, cam, sc)
            for im in imgs:
                extract_features(im)  # warm-up
            times, cpu, floor = [], [], []
            for _ in range(15):
                for im in imgs:
                    c0, t0 = time.thread_time(), time.perf_counter()
                    extract_features(im)
                    times.append(time.perf_counter() - t0)
                    cpu.append(time.thread_time() - c0)
                    t0 = time.perf_counter()
                    cv2.cvtColor(im, cv2.COLOR_RGB2HSV)
                    floor.append(time.perf_counter() - t0)
            med, fl = float(np.median(times)), float(np.median(floor))
            print(f"  {w}x{h}: median {1e3 * med:.3f} ms, p95 {1e3 * np.percentile(times, 95):.3f}"
                  f" ms, {1 / med:.0f} fps; thread CPU median {1e3 * np.median(cpu):.3f} ms; "
                  f"the frame's HSV conversion alone {1e3 * fl:.3f} ms ({med / fl:.1f}x)")


def _projection_speed() -> None:
    rng = np.random.default_rng(0)
    print("\nsim.projection.project_features (batched, numpy):")
    for n in (1, 1000, 10000):
        sc = S.sample_scenes(rng, n)
        args = S.scene_args(sc)
        project_features(DEFAULT_CAMERA, *args)
        reps = max(1, 2000 // n)
        t0 = time.perf_counter()
        for _ in range(reps):
            project_features(DEFAULT_CAMERA, *args)
        dt = (time.perf_counter() - t0) / reps
        print(f"  N={n:>5}: {1e3 * dt:8.2f} ms per call, {n / dt:10.0f} scenes/s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    print("(2 shared cores: timings are noisy when other jobs run)")
    _accuracy(args.scenes, args.seed)
    _speed(args.seed)
    _projection_speed()
    return 0


if __name__ == "__main__":
    sys.exit(main())
