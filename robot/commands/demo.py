"""``soccerbot demo``: the main job, end to end, on the embedded default (the simulator).

The paper's pipeline in one command with the main learner set-up (``--profile``, default
``best``; :mod:`learning.profile`), a few minutes on a 2-core machine:

1. **Collect** exploration data with the goalkeeper at full speed (fast simulator, features
   from the analytic camera projection only), as the profile's ``[identify]`` says.
2. **Identify** the per-object local predictive models (CVA, order by the model's criterion)
   and the quantiser thresholds -> ``OUT/model/``.
3. **Train** the profile's run: the proposed schedule (start at keeper dimension 1, the
   proposed criterion, add an axis when stuck, Q-values carried over), 80,000 trials from the
   full start distribution after the easy missions -> ``OUT/train/result.json`` and
   ``OUT/train/policy.npz``; the frozen policy is evaluated at keeper speed 0 (greedy).
4. **Run** the learned policy in the sim-in-the-loop control loop of ``configs/sim-can.toml``:
   pybullet world (the world the policy was trained for), rendered camera, real perception,
   the CVA estimator, the CAN drive talking to simulated motor-controller nodes on a virtual
   bus, recording on -> ``OUT/demo.mcap``; the keeper stands still (speed 0) and the starts
   are the full start distribution.

It prints the success and collision rates of training and of the closed loop, the loop's
timing figures, and where the model, the plots and the MCAP log are.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from learning.options import add_profile_options

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "sim-can.toml"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the main job on the simulator: collect, identify, train, "
                                    "run the learned policy with the CAN drive, record")
    p.add_argument("--out", default="demo-output", help="folder for the results")

    p.add_argument("--loop-trials", type=int, default=10,
                   help="closed-loop trials of the learned policy in pybullet")
    p.add_argument("--loop-rate", type=float, default=10.0,
                   help="control-loop rate of the closed-loop run, Hz (default 10: the policy "
                        "decides every 0.1 s anyway, and each cycle renders a 320x240 frame with "
                        "pybullet's TinyRenderer, ~25 ms; configs/sim-can.toml itself says 30)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", default=str(CONFIG),
                   help="robot config of the closed-loop run (default configs/sim-can.toml)")
    p.add_argument("--explore-in", choices=("fastsim", "pybullet"), default="fastsim",
                   help="where the exploration data come from: the fast simulator (default, "
                        "seconds) or the pybullet loop of --config, recorded and identified "
                        "as on the robot (minutes)")
    p.add_argument("--explore-trials", type=int, default=20,
                   help="exploration trials with --explore-in pybullet (20 s each)")
    add_profile_options(p)
    p.set_defaults(func=run)


def _say(msg: str) -> None:
    print(f"[demo] {msg}", flush=True)


def run(args: argparse.Namespace) -> int:
    from learning.options import profile_from_args
    from learning.train import build_model, evaluate, save_model, train
    from robot.assemble import run_config
    from robot.config import apply_overrides, load_config
    from robot.timing import format_summary

    out = Path(args.out).resolve()
    try:
        profile = profile_from_args(args)
    except ValueError as err:
        print(f"soccerbot demo: error: {err}", file=sys.stderr)
        return 2
    robot_cfg = load_config(args.config)  # before the long steps: a config error ends it now
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    times: dict[str, float] = {}

    _say(f"1-2/4 collecting exploration data at keeper speed 1.0 and identifying the models "
         f"(profile {profile.name})")
    t0 = time.perf_counter()
    if args.explore_in == "pybullet":
        from robot.commands.identify import explore_and_identify

        models, quantiser = explore_and_identify(args.config, out / "explore",
                                                 args.explore_trials,
                                                 log=lambda line: _say("    " + line))
    else:
        models, quantiser = build_model(seed=args.seed, **profile.identify_kwargs())
    model_dir = save_model(out / "model", models, quantiser)
    plots = _identification_report(models, model_dir)
    times["identify_s"] = time.perf_counter() - t0
    orders = {k: m.order for k, m in models.items()}
    _say(f"    orders found: {orders} ({times['identify_s']:.0f} s)")

    cfg = profile.train_config(args.seed)
    _say(f"3/4 training the {cfg.mode} schedule for {cfg.trials} trials")
    t0 = time.perf_counter()
    last = [0.0]

    def progress(row: dict) -> None:
        now = time.perf_counter()
        if now - last[0] > 5.0:
            last[0] = now
            _say(f"    trial {row['trial']}: success {row['success']:.0%}, "
                 f"collision {row['collision']:.0%}, speed {row['speed']:.1f}, "
                 f"dim {row['dim']}, start difficulty {row['difficulty']:.1f}")

    result = train(models, quantiser, cfg, progress=progress, eval_trials=0)
    ev = evaluate(result.policy, 2000, speed=0.0, seed=args.seed + 1, epsilon=0.0)
    result.save(out / "train")
    policy_path = out / "train" / "policy.npz"
    times["train_s"] = time.perf_counter() - t0
    _say(f"    keeper speed reached {result.changes[-1]['speed']:.1f} vmax, dimension "
         f"{result.changes[-1]['dim']}; fast simulator, frozen policy at speed 0, greedy, full "
         f"starts: success {ev.get('success', float('nan')):.0%}, collision "
         f"{ev.get('collision', float('nan')):.0%} ({times['train_s']:.0f} s)")

    _say(f"4/4 the learned policy in the sim-in-the-loop control loop ({Path(args.config).name}:"
         f" CAN drive + simulated nodes + pybullet + rendered camera + perception), recording")
    t0 = time.perf_counter()
    mcap = out / "demo.mcap"
    robot_cfg = apply_overrides(robot_cfg, record=str(mcap), trials=args.loop_trials,
                                controller=str(policy_path), overwrite=True)
    robot_cfg = dataclasses.replace(
        robot_cfg, loop=dataclasses.replace(robot_cfg.loop, rate_hz=args.loop_rate),
        sim=dataclasses.replace(robot_cfg.sim, difficulty=1.0, keeper_speed=0.0,
                                learner_pocket=cfg.pocket, keeper_rule=cfg.keeper))
    loop_result = run_config(robot_cfg, log=lambda line: _say("    " + line))
    times["loop_s"] = time.perf_counter() - t0
    times["total_s"] = time.perf_counter() - t_start

    n = max(loop_result.trials, 1)
    summary = {
        "orders": orders,
        "profile": profile.name,
        "train": {"trials": cfg.trials, "evaluation": ev, "changes": result.changes},
        "closed_loop": {"trials": loop_result.trials, "goals": loop_result.goals,
                        "collisions": loop_result.collisions,
                        "success": loop_result.goals / n, "collision": loop_result.collisions / n,
                        "outcomes": loop_result.outcomes},
        "loop_timing": loop_result.summary,
        "times": times,
        "files": {"model": str(model_dir), "plots": [str(p) for p in plots],
                  "train_result": str(out / "train" / "result.json"),
                  "policy": str(policy_path), "mcap": str(mcap)},
    }
    (out / "demo_summary.json").write_text(json.dumps(summary, indent=1, default=str))

    print()
    print(f"closed loop ({loop_result.trials} trials in pybullet): success "
          f"{loop_result.goals}/{loop_result.trials} ({loop_result.goals / n:.0%}), collisions "
          f"{loop_result.collisions}/{loop_result.trials} ({loop_result.collisions / n:.0%})")
    nan = float("nan")
    print(f"fast simulator (frozen policy, {ev.get('trials', 0)} trials): success "
          f"{ev.get('success', nan):.0%}, collision {ev.get('collision', nan):.0%}")
    print(format_summary(loop_result.summary))
    print(f"time: identify {times['identify_s']:.0f} s, train {times['train_s']:.0f} s, "
          f"closed loop {times['loop_s']:.0f} s, total {times['total_s']:.0f} s")
    print(f"model:   {model_dir}")
    for p in plots:
        print(f"plot:    {p}")
    print(f"result:  {out / 'train' / 'result.json'}")
    print(f"policy:  {policy_path}")
    print(f"MCAP:    {mcap}  (soccerbot logs info {mcap})")
    print(f"summary: {out / 'demo_summary.json'}")
    return 0


def _identification_report(models: dict, folder: Path) -> list[Path]:
    """Canonical correlations and order curves of each model as one PNG (if the model has
    them); returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(models), figsize=(4 * len(models), 3.2))
    for ax, (name, m) in zip(axes, models.items()):
        cc = getattr(m, "canonical_correlations", None)
        if cc is None:
            continue
        k = min(len(cc), 12)
        ax.bar(range(1, k + 1), cc[:k], color="tab:blue")
        ax.axvline(m.order + 0.5, color="tab:red", ls="--", label=f"order {m.order}")
        ax.set_title(f"{name}: canonical correlations")
        ax.set_xlabel("component")
        ax.set_ylim(0, 1)
        ax.legend()
    fig.tight_layout()
    path = folder / "canonical_correlations.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [path]
