"""Benchmark of the pybullet world: physics steps per second with and without rendering, and
render time per frame at 160x120 and 320x240 (TinyRenderer, DIRECT).

"Steps" are physics steps of ``PHYSICS_STEP_S`` (1/240 s) with the keeper behaviour and the
odometry drive of both robots applied, and event checks, as in a trial. "With rendering"
renders one 320x240 frame per control period (every 24 physics steps), as the
sim-in-the-loop robot does. Figures are best-of-3 wall-clock, so contention on a shared
machine shows as noise, not as a bias towards slow.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.camera import DEFAULT_CAMERA  # noqa: E402
from sim.world import PybulletWorld, WorldConfig  # noqa: E402
from spec.field import CONTROL_PERIOD_S, PHYSICS_STEP_S  # noqa: E402
from spec.kinematics import action_to_modules  # noqa: E402


def best_of(fn, repeats: int = 3) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    world = PybulletWorld(WorldConfig(keeper_speed=1.0, seed=0))
    world.reset()
    world.apply_module_command("learner", *action_to_modules(1, 1))
    steps_per_period = round(CONTROL_PERIOD_S / PHYSICS_STEP_S)
    periods = 20
    n_steps = periods * steps_per_period

    def physics_only():
        for _ in range(periods):
            world.step(CONTROL_PERIOD_S)

    def with_render():
        for _ in range(periods):
            world.step(CONTROL_PERIOD_S)
            world.render(DEFAULT_CAMERA)

    t = best_of(physics_only)
    print(f"physics steps/s without rendering: {n_steps / t:8.0f}  "
          f"({n_steps * PHYSICS_STEP_S / t:5.1f}x real time)")
    t = best_of(with_render)
    print(f"physics steps/s with a 320x240 render every {steps_per_period} steps: "
          f"{n_steps / t:8.0f}  ({n_steps * PHYSICS_STEP_S / t:5.1f}x real time)")
    frames = 20
    for w, h in ((160, 120), (320, 240)):
        cam = DEFAULT_CAMERA.with_resolution(w, h)
        t = best_of(lambda cam=cam: [world.render(cam) for _ in range(frames)])
        print(f"render {w}x{h}: {1e3 * t / frames:6.2f} ms/frame")
    world.close()


if __name__ == "__main__":
    main()
