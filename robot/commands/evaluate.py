"""``soccerbot evaluate``: a learned policy closed-loop in the pybullet world, beside the fast
simulator's rates for the same policy.

Per keeper speed, ``--trials`` trials of the robot's own control loop
(:class:`robot.loop.ControlLoop`, built by :func:`robot.assemble.run_config`) in lock-step
with :class:`sim.world.PybulletWorld` (DIRECT, no wall clock): every control period the
pybullet camera backend renders the learner's view (TinyRenderer), the image goes through
real perception (:func:`perception.extract_features`), the features through the policy's CVA
estimators, quantiser and greedy modular Q policy
(:class:`learning.controller.LearnedController`), and the action through the 4WS kinematics
and the safety monitor to the pybullet drive backend. The
same policy is then evaluated in the fast simulator (``learning.train.evaluate``, greedy, the
same start difficulty and speed). Diagnostics measured in the same pybullet trials: the
perception features against the analytic projection of the true poses
(:func:`sim.projection.project_features`) - visibility disagreement and mean absolute error -
and how often the discrete state from perception differs from the one from the analytic
features.

The record (``OUT/eval-<policy>.json`` or ``OUT/<--name>.json``, schema
``soccerbot.closedloop``) is what
``soccerbot reproduce`` puts in its report when it lies in the sweep's ``closedloop/`` folder.
Trials run in ``--workers`` processes (each its own world); the command's wall time is in the
record, apart from the sweep's.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from learning.options import add_profile_options
from spec.features import FEATURE_SLICES

SCHEMA = "soccerbot.closedloop"
#: The record's feature blocks; the record names the keeper's block "robot", as perception does.
BLOCKS = {"ball": FEATURE_SLICES["ball"], "goal": FEATURE_SLICES["goal"],
          "robot": FEATURE_SLICES["keeper"]}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="run a learned policy closed-loop in the pybullet world")
    p.add_argument("--policy", required=True,
                   help="policy.npz, a run folder with policy.npz, a sweep folder (uses "
                        "policies/proposed-s0.npz) or a sweep run record runs/<id>.json")
    p.add_argument("--trials", type=int, default=200, help="pybullet trials per speed")
    p.add_argument("--speeds", default="0,0.2,0.4", help="keeper speeds, fractions of vmax")
    p.add_argument("--difficulty", type=float, default=None,
                   help="start difficulty (default: the run record's, else 1)")
    p.add_argument("--fastsim-trials", type=int, default=2000,
                   help="fast-simulator trials per speed for the comparison")
    p.add_argument("--resolution", default="320x240", help="camera image WxH")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--out", required=True, help="folder for the record (e.g. results/closedloop)")
    p.add_argument("--name", default=None,
                   help="record file name without .json (default eval-<policy name>)")
    add_profile_options(p, run=False)
    p.set_defaults(func=run)


def check_world(policy_meta: dict, args: argparse.Namespace) -> None:
    """With ``--profile``, ``--pocket`` or ``--keeper`` given, the policy must have been trained
    in that world (a policy runs in the world it was trained for; ValueError otherwise)."""
    from learning.options import profile_from_args

    if args.profile is None and args.pocket is None and args.keeper is None:
        return
    world = profile_from_args(args).world
    trained = (bool(policy_meta.get("pocket", False)), str(policy_meta.get("keeper", "box")))
    if trained != (world.pocket, world.keeper):
        raise ValueError(f"the policy was trained with pocket={trained[0]} against the "
                         f"{trained[1]!r} keeper, not in the asked-for world (pocket="
                         f"{world.pocket}, keeper {world.keeper!r}); evaluate it without "
                         "--profile, or train one for that world")


def resolve_policy(arg: str) -> tuple[Path, dict]:
    """The policy file and its sweep run record (``{}`` when there is none)."""
    p = Path(arg)
    if p.suffix == ".json" and p.is_file():
        rec = json.loads(p.read_text())
        pol = p.parent.parent / "policies" / f"{rec.get('run_id', p.stem)}.npz"
        return pol, rec
    if p.is_dir():
        if (p / "policy.npz").is_file():
            return p / "policy.npz", {}
        if (p / "policies" / "proposed-s0.npz").is_file():
            p = p / "policies" / "proposed-s0.npz"
        else:
            raise ValueError(f"{p} holds neither policy.npz nor policies/proposed-s0.npz")
    rec_path = p.parent.parent / "runs" / f"{p.stem}.json"
    rec = json.loads(rec_path.read_text()) if rec_path.is_file() else {}
    return p, rec


def _parse(args) -> tuple[list[float], tuple[int, int]]:
    try:
        speeds = [float(s) for s in args.speeds.split(",") if s.strip()]
    except ValueError as err:
        raise ValueError(f"--speeds must be comma-separated numbers, got {args.speeds!r}") from err
    if not speeds or any(not 0.0 <= s <= 1.0 for s in speeds):
        raise ValueError(f"--speeds must be fractions of vmax in [0, 1], got {args.speeds!r}")
    try:
        w, h = (int(v) for v in args.resolution.lower().split("x"))
    except ValueError as err:
        raise ValueError(f"--resolution must be WxH, got {args.resolution!r}") from err
    if args.trials < 1 or args.fastsim_trials < 0:
        raise ValueError("--trials must be >= 1 and --fastsim-trials >= 0")
    return speeds, (w, h)


def _tally() -> dict:
    return {"trials": 0, "goals": 0, "collided": 0, "outcomes": {}, "length_s": 0.0,
            "frames": 0, "code_mismatch": 0, "vis_mismatch": dict.fromkeys(BLOCKS, 0),
            "abs_err": dict.fromkeys(BLOCKS, 0.0), "err_frames": dict.fromkeys(BLOCKS, 0)}


class _Probe:
    """The learned controller, and at each of its decisions the diagnostics of the module
    docstring: the features perception gave it against the analytic projection of the world's
    true poses (lock-step: the world has not moved since the frame was rendered), and the
    discrete state from each."""

    def __init__(self, ctrl, camera, tally: dict) -> None:
        self.ctrl, self.camera, self.tally = ctrl, camera, tally
        self.truth, self.seen = ctrl.policy.coder(1), ctrl.policy.coder(1)
        self.world = None  # the loop's world, set before the first trial

    def reset(self) -> None:
        self.ctrl.reset()
        self.truth.reset()
        self.seen.reset()

    def act(self, features, stamp_ns: int) -> int:
        import numpy as np

        from learning.policy import action_codes
        from sim.projection import project_features

        f = np.asarray(features, float)
        po = self.world.poses()
        (lx, ly, lyaw), (bx, by), (kx, ky, kyaw) = po["learner"], po["ball"], po["keeper"]
        g = np.concatenate(project_features(self.camera, lx, ly, lyaw, bx, by, kx, ky, kyaw),
                           axis=1)[0]
        u_prev = action_codes([self.ctrl.action])
        a = self.ctrl.act(f, stamp_ns)
        t = self.tally
        seen = np.array(self.seen.codes(u_prev, f[None, :]))[:, 0]
        true = np.array(self.truth.codes(u_prev, g[None, :]))[:, 0]
        t["code_mismatch"] += int(np.any(seen != true))
        for name, sl in BLOCKS.items():
            vp, vt = f[sl][0] > 0, g[sl][0] > 0
            t["vis_mismatch"][name] += int(vp != vt)
            if vp and vt:
                t["abs_err"][name] += float(np.abs(f[sl] - g[sl]).mean())
                t["err_frames"][name] += 1
        t["frames"] += 1
        return a


def loop_config(policy_path: str, speed: float, difficulty: float, n: int, seed: int,
                resolution: tuple[int, int], pocket: bool, keeper: str):
    """The robot config of ``n`` evaluation trials: the control loop in lock-step with the
    pybullet world (drive, camera and clock its backends), deciding and running at the
    policy's control period, with the robot's safety. The safety's limits are the drive's
    own: speed :data:`spec.kinematics.MODULE_SPEED_LIMIT_MPS` (the fastest wheel of any
    action; the robot's default, ``VMAX_MPS``, would slow the outer wheels of a turn),
    and a speed and steering slew that let any action's set-points follow any other's within
    one control period, so that the wheels change as fast as the drive lets them (the
    steering joints slew at :data:`spec.field.STEER_RATE_RPS`), as in the fast simulator the
    policy was trained in (the robot's default acceleration, 4 m/s^2, takes three periods to
    reverse)."""
    from robot.config import config_from_dict
    from spec.field import CONTROL_PERIOD_S, MODULE_STEER_LIMIT_RAD
    from spec.kinematics import MODULE_SPEED_LIMIT_MPS

    return config_from_dict({
        "run": {"clock": "sim", "trials": n},
        "loop": {"rate_hz": 1.0 / CONTROL_PERIOD_S, "decision_period_s": CONTROL_PERIOD_S,
                 "record_images_every": 0},
        "safety": {"auto_arm": True, "require_gcs": False,
                   "max_speed_mps": MODULE_SPEED_LIMIT_MPS,
                   "max_accel_mps2": 2 * MODULE_SPEED_LIMIT_MPS / CONTROL_PERIOD_S,
                   "max_steer_rate_rps": 2 * MODULE_STEER_LIMIT_RAD / CONTROL_PERIOD_S},
        "drive": {"backend": "pybullet"},
        "camera": {"backend": "pybullet", "width": resolution[0], "height": resolution[1]},
        "controller": {"kind": "learned", "policy": str(policy_path)},
        "sim": {"keeper_speed": speed, "seed": seed, "difficulty": difficulty,
                "learner_pocket": pocket, "keeper_rule": keeper},
    })


def closed_loop_trials(policy_path: str, speed: float, difficulty: float, n: int, seed: int,
                    resolution: tuple[int, int]) -> dict:
    """``n`` closed-loop trials through the robot's control loop (one worker's share): raw
    tallies."""
    from learning.controller import LearnedController
    from robot.assemble import run_config
    from sim.camera import DEFAULT_CAMERA

    ctrl = LearnedController.load(policy_path)
    pocket = bool(ctrl.policy.meta.get("pocket", False))  # the world it was trained for
    keeper = str(ctrl.policy.meta.get("keeper", "box"))
    cfg = loop_config(policy_path, speed, difficulty, n, seed, resolution, pocket, keeper)
    tally = _tally()
    probe = _Probe(ctrl, DEFAULT_CAMERA.with_resolution(*resolution), tally)

    def on_loop(loop) -> None:
        probe.world = loop.camera.world

    def on_trial(_i: int, outcome: str, events: list[str], world) -> None:
        tally["trials"] += 1
        tally["goals"] += int(outcome == "goal")
        tally["collided"] += int("collision" in events)
        tally["outcomes"][outcome] = tally["outcomes"].get(outcome, 0) + 1
        tally["length_s"] += (world.outcome_time_ns or world.time_ns) / 1e9

    run_config(cfg, log=lambda line: None, on_loop=on_loop, controller=probe,
               on_trial=on_trial)
    return tally


def _merge(parts: list[dict]) -> dict:
    t = _tally()
    for p in parts:
        for k in ("trials", "goals", "collided", "length_s", "frames", "code_mismatch"):
            t[k] += p[k]
        for k, v in p["outcomes"].items():
            t["outcomes"][k] = t["outcomes"].get(k, 0) + v
        for k in ("vis_mismatch", "abs_err", "err_frames"):
            for b in BLOCKS:
                t[k][b] += p[k][b]
    return t


def _row(speed: float, t: dict, fast: dict) -> dict:
    n, frames = max(t["trials"], 1), max(t["frames"], 1)
    return {"speed": speed,
            "pybullet": {"trials": t["trials"], "success": t["goals"] / n,
                         "collision": t["collided"] / n, "outcomes": t["outcomes"],
                         "mean_length_s": t["length_s"] / n, "frames": t["frames"]},
            "fastsim": fast,
            "state_code_mismatch": t["code_mismatch"] / frames,
            "feature_error": {b: {"visibility_mismatch": t["vis_mismatch"][b] / frames,
                                  "mean_abs_error": (t["abs_err"][b] / t["err_frames"][b]
                                                     if t["err_frames"][b] else float("nan"))}
                              for b in BLOCKS}}


def evaluate_policy(policy_path: Path, speeds, difficulty: float, trials: int,
                    fastsim_trials: int, seed: int, resolution, workers: int,
                    stream=sys.stderr) -> dict:
    """Closed-loop record for one policy (see the module docstring)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from learning.policy import LearnedPolicy
    from learning.reproduce.executors import exit_with_parent
    from learning.train import evaluate

    t0 = time.perf_counter()
    policy = LearnedPolicy.load(policy_path)  # fails early, with a clear error
    chunks = max(1, workers)
    jobs = []
    for si, s in enumerate(speeds):
        sizes = [trials // chunks + (1 if i < trials % chunks else 0) for i in range(chunks)]
        for ci, k in enumerate(sizes):
            if k:
                jobs.append((si, (str(policy_path), s, difficulty, k,
                                  seed + 1000 * si + 17 * ci, tuple(resolution))))
    parts: dict[int, list] = {i: [] for i in range(len(speeds))}
    if workers <= 1:
        for si, a in jobs:
            parts[si].append(closed_loop_trials(*a))
            _say(stream, f"speed {speeds[si]:.1f}: {sum(p['trials'] for p in parts[si])} trials")
    else:
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                 initializer=exit_with_parent,
                                 initargs=(os.getpid(),)) as pool:
            futs = [(si, pool.submit(closed_loop_trials, *a)) for si, a in jobs]
            for si, f in futs:
                parts[si].append(f.result())
                _say(stream, f"speed {speeds[si]:.1f}: "
                             f"{sum(p['trials'] for p in parts[si])}/{trials} trials")
    pb_wall = time.perf_counter() - t0
    rows = []
    for si, s in enumerate(speeds):
        fast = evaluate(policy, fastsim_trials, speed=s, seed=seed + 1, epsilon=0.0,
                        difficulty=difficulty) if fastsim_trials else {}
        rows.append(_row(s, _merge(parts[si]), fast))
    return {"schema": SCHEMA, "version": 1, "policy": str(policy_path),
            "trials_per_speed": trials, "difficulty": difficulty,
            "settings": {"resolution": f"{resolution[0]}x{resolution[1]}", "workers": workers,
                         "seed": seed, "fastsim_trials": fastsim_trials, "epsilon": 0.0},
            "speeds": rows, "wall_s": time.perf_counter() - t0, "pybullet_wall_s": pb_wall}


def _say(stream, text: str) -> None:
    if stream is not None:
        stream.write(text + "\n")
        stream.flush()


def run(args: argparse.Namespace) -> int:
    from learning.policy import PolicyError
    from learning.reproduce.executors import default_workers

    try:
        speeds, res = _parse(args)
        policy_path, rec = resolve_policy(args.policy)
        from learning.policy import LearnedPolicy

        check_world(LearnedPolicy.load(policy_path).meta, args)
        difficulty = args.difficulty if args.difficulty is not None else float(
            rec.get("target_difficulty", 1.0))
        if not 0.0 <= difficulty <= 1.0:
            raise ValueError(f"--difficulty must be in [0, 1], got {difficulty}")
        workers = default_workers() if args.workers is None else int(args.workers)
        record = evaluate_policy(policy_path, speeds, difficulty, args.trials,
                                 args.fastsim_trials, args.seed, res, workers)
    except (ValueError, PolicyError, OSError) as err:
        print(f"soccerbot evaluate: error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{args.name or 'eval-' + policy_path.stem}.json"
    path.write_text(json.dumps(record, indent=1))
    for row in record["speeds"]:
        pb, fs = row["pybullet"], row["fastsim"]
        print(f"speed {row['speed']:.1f}: pybullet success {100 * pb['success']:5.1f}% "
              f"collision {100 * pb['collision']:5.1f}% | fast sim success "
              f"{100 * fs.get('success', float('nan')):5.1f}% collision "
              f"{100 * fs.get('collision', float('nan')):5.1f}%")
    print(f"{record['wall_s']:.0f} s; wrote {path}")
    return 0
