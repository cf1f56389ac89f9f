"""``soccerbot identify LOG.mcap|TRIALS.npz ... --out MODEL_DIR``: the local predictive model.

Reads recorded trials, identifies the keeper/ball/goal CVA models
(:class:`learning.local_model.LocalPredictiveModel`), fits the quantiser's thresholds on their
states over the same data, and writes into ``MODEL_DIR``: the model files
(``local_model.json`` + ``<object>.npz``), ``quantiser.npz``, ``report.json``, ``report.md``
and PNG plots (``aic_<object>.png``: the order criteria; ``cancorr_<object>.png``: canonical
correlations). The folder is what ``soccerbot train --model MODEL_DIR`` trains from, the same
format whichever log it came from.

Inputs (one format per step: the features observed, then the action chosen after them):
    * MCAP logs of the robot loop (``soccerbot run --controller explore --record DIR/``, on
      the robot or in the simulator): every decision (``/policy/action``) with the features it
      decided on (``/perception/features`` of the same ``frame_seq``); trials by the
      decisions' ``trial`` index. A decision taken while the motors were stopped (safety:
      not armed, e-stop, a fault) counts as the stop action, which is what the robot did. A
      log cut short is read up to its last complete chunk.
    * MCAP logs of ``soccerbot collect`` (fast simulator): ``/perception/features`` and
      ``/policy/action`` at the same stamps; trials split at ``/trial/event`` ``start``.
    * ``.npz`` files holding ``features_<i>`` (T, 20) and either ``actions_<i>`` (T,) action
      indices 0..6 or (T, 2) codes (v, phi), chosen after each features row, or ``inputs_<i>``
      (T, 2) already aligned.

The inputs are aligned with :func:`learning.cva.align_actions` (input = the action in effect
when the features were captured). Each object's model is identified on the stretches where
it is in view (at least ``--min-segment`` steps; ``--whole-trials`` takes every step), the
rule ``soccerbot train --identify`` uses, with the orders capped at the paper's 4 / 4 / 2
unless ``--max-order`` says otherwise. Too little data is refused with how much more is
needed.

Prediction errors (NRMSE normalised by the training data's channel std, Kalman predictor of
each model, k = 1, 5, 10) are computed on the last 20 % of the trials, held out of
identification, when there are at least 5 trials; otherwise on the training trials (the report
says which).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

K_STEPS = (1, 5, 10)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("identify", help="identify the per-object CVA models from logs")
    p.add_argument("logs", nargs="+", help="MCAP logs (robot loop or collect) or .npz files")
    p.add_argument("--out", required=True, help="model folder to write")
    p.add_argument("--lag", type=int, default=None, help="past/future length (default: AIC)")
    p.add_argument("--criterion", default="aicc_knee",
                   help="order criterion: aicc_knee (default), aicc, aic, svc, knee")
    p.add_argument("--max-order", type=int, default=None,
                   help="largest order considered for every object (default: the paper's "
                        "4 / 4 / 2 for keeper / ball / goal)")
    p.add_argument("--min-segment", type=int, default=30,
                   help="shortest in-view stretch of an object used, steps")
    p.add_argument("--whole-trials", action="store_true",
                   help="identify on whole trials, out-of-view steps included")
    p.add_argument("--thresholds", choices=("tercile", "kmeans"), default="tercile",
                   help="the quantiser's rule")
    p.set_defaults(func=run)


def _codes(actions: np.ndarray) -> np.ndarray:
    from spec.kinematics import ACTION_PHI, ACTION_V

    a = np.asarray(actions)
    if a.ndim == 1:
        if a.size and (a.min() < 0 or a.max() > 6):
            raise ValueError("action indices must be 0..6 (spec.kinematics.ACTIONS)")
        return np.stack([ACTION_V[a.astype(int)], ACTION_PHI[a.astype(int)]], axis=1)
    return a.astype(float)


def load_npz(path: Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(inputs, features) trial lists from an ``.npz`` (see module docstring)."""
    from learning.cva import align_actions

    with np.load(path, allow_pickle=False) as z:
        idx = sorted(int(k.split("_", 1)[1]) for k in z.files if k.startswith("features_"))
        if not idx:
            raise ValueError(f"{path}: no features_<i> arrays; see `soccerbot identify -h`")
        us, fs = [], []
        for i in idx:
            f = z[f"features_{i}"]
            if f"inputs_{i}" in z.files:
                u = z[f"inputs_{i}"].astype(float)
            elif f"actions_{i}" in z.files:
                u = align_actions(_codes(z[f"actions_{i}"]))
            else:
                raise ValueError(f"{path}: features_{i} has no actions_{i} or inputs_{i}")
            us.append(u)
            fs.append(f.astype(float))
    return us, fs


def _row(v: dict) -> list[float]:
    return [np.nan if x is None else x for k in ("ball", "goal", "robot") for x in v[k]]


def _read_log(path: Path) -> tuple[list, str]:
    """The messages identification uses, in file order, and where reading stopped."""
    from logs.errors import LogError, LogTruncatedError
    from logs.reader import read_messages

    topics = ["/perception/features", "/policy/action", "/trial/event", "/safety/state"]
    msgs, stopped = [], ""
    try:
        for m in read_messages(path, topics=topics, seeking=False):
            msgs.append((m.topic, m.value))
    except LogTruncatedError:
        stopped = f"{path} is cut short; used it up to its last complete chunk"
    except LogError as err:
        if not msgs:
            raise ValueError(str(err)) from err
        stopped = f"{path} is damaged after {len(msgs)} messages; used what comes before"
    return msgs, stopped


def _loop_trials(msgs: list) -> list[tuple[list, list]]:
    """Decisions of a robot-loop log: features by frame_seq, action (stop while stopped)."""
    by_seq: dict[int, dict] = {}
    moving: dict[int, bool] = {}
    trials: dict[int, tuple[list, list]] = {}
    for topic, v in msgs:
        if topic == "/perception/features":
            by_seq[v.get("frame_seq")] = v
        elif topic == "/safety/state":
            moving[v.get("step")] = bool(v.get("moving", True))
        elif topic == "/policy/action":
            feats = by_seq.get(v.get("frame_seq"))
            if feats is None:
                continue
            rows, acts = trials.setdefault(int(v.get("trial", 0)), ([], []))
            rows.append(_row(feats))
            # The cycle's safety state is recorded after its decision: look it up at the end.
            acts.append((v.get("step"), float(v["v"]), float(v["phi"])))
    out = []
    for rows, acts in trials.values():
        codes = [(a_v, a_phi) if moving.get(step, True) else (0.0, 0.0)
                 for step, a_v, a_phi in acts]
        out.append((rows, codes))
    return out


def _collect_trials(msgs: list) -> list[tuple[list, list]]:
    """Steps of a ``collect`` log: features and action at the same stamp."""
    trials: list[tuple[list, list]] = []
    cur: tuple[list, list] | None = None
    for topic, v in msgs:
        if topic == "/trial/event":
            if v.get("event") == "start":
                cur = ([], [])
                trials.append(cur)
            continue
        if topic == "/safety/state":
            continue
        if cur is None:
            cur = ([], [])
            trials.append(cur)
        if topic == "/perception/features":
            cur[0].append(_row(v))
            cur[1].append(None)
        elif cur[1] and cur[1][-1] is None:
            cur[1][-1] = (float(v["v"]), float(v["phi"]))
    out = []
    for rows, acts in trials:
        held, codes = (0.0, 0.0), []
        for a in acts:
            held = a if a is not None else held
            codes.append(held)
        out.append((rows, codes))
    return out


def load_mcap(path: Path, notes: list[str] | None = None
              ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(inputs, features) trial lists from an MCAP log (see module docstring)."""
    from learning.cva import align_actions

    msgs, stopped = _read_log(path)
    if stopped and notes is not None:
        notes.append(stopped)
    loop = any(t == "/policy/action" and "frame_seq" in v for t, v in msgs)
    trials = _loop_trials(msgs) if loop else _collect_trials(msgs)
    us, fs = [], []
    for rows, codes in trials:
        if rows:
            fs.append(np.asarray(rows, dtype=float))
            us.append(align_actions(np.asarray(codes, dtype=float)))
    if not fs:
        raise ValueError(f"{path}: no decisions with their features (/perception/features "
                         "and /policy/action); record with `soccerbot run --controller "
                         "explore --record DIR/` or `soccerbot collect`")
    return us, fs


def load_trials(paths, notes: list[str] | None = None
                ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    us, fs = [], []
    for p in map(Path, paths):
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such file")
        u, f = load_npz(p) if p.suffix == ".npz" else load_mcap(p, notes)
        us += u
        fs += f
    return us, fs


def visible_stretches(us, fs, obj: str, min_len: int) -> tuple[list, list]:
    """The (inputs, features) stretches where ``obj`` is in view for >= ``min_len`` steps."""
    from learning.local_model import OBJECT_SLICES

    sl = OBJECT_SLICES[obj]
    out_u, out_f = [], []
    for u, f in zip(us, fs):
        vis = np.concatenate([[0], (f[:, sl.start] > 0).astype(int), [0]])
        edges = np.flatnonzero(np.diff(vis))
        for s, e in zip(edges[::2], edges[1::2]):
            if e - s >= min_len:
                out_u.append(u[s:e])
                out_f.append(f[s:e])
    return out_u, out_f


def identify_models(us, fs, lag=None, criterion="aicc_knee", max_order=None,
                    min_segment: int = 30, whole_trials: bool = False):
    """The per-object models (see the module docstring); a clear error on too little data."""
    from learning.local_model import OBJECTS, PAPER_ORDERS, LocalPredictiveModel

    models = {}
    for obj in OBJECTS:
        if whole_trials:
            ou, of = us, fs
        else:
            ou, of = visible_stretches(us, fs, obj, min_segment)
        steps = sum(len(f) for f in of)
        if not ou:
            longest = max((len(f) for f in visible_stretches(us, fs, obj, 1)[1]), default=0)
            raise ValueError(f"no stretch of >= {min_segment} steps with the {obj} in view in "
                             f"{len(us)} trials ({sum(len(f) for f in fs)} steps; the longest "
                             f"is {longest}): record more exploration, or lower --min-segment")
        cap = PAPER_ORDERS[obj] if max_order is None else max_order
        try:
            m = LocalPredictiveModel.identify(ou, of, objects=(obj,), lag=lag,
                                              criterion=criterion, max_order=cap)
        except ValueError as err:
            raise ValueError(f"{obj} ({steps} steps in view in {len(ou)} stretches): {err}"
                             ) from err
        models[obj] = m.models[obj]
    return LocalPredictiveModel(models)


def fit_quantiser(models: dict, us, fs, rule: str = "tercile"):
    """Thresholds of each object's estimated states over the data, visible steps only,
    computed with the pipeline the policy runs (``learning.policy.StateCoder``)."""
    from learning.policy import OBJECTS, StateCoder
    from learning.quantiser import Quantiser

    n, steps = len(fs), max(len(f) for f in fs)
    feats = np.zeros((n, steps, 20))
    inputs = np.zeros((n, steps, 2))
    valid = np.zeros((n, steps), bool)
    for i, (u, f) in enumerate(zip(us, fs)):
        feats[i, :len(f)] = np.nan_to_num(f)
        inputs[i, :len(u)] = u
        valid[i, :len(f)] = True
    dummy = Quantiser({o: np.zeros((models[o].order, 2)) for o in OBJECTS})
    coder = StateCoder(models, dummy, 1, n)
    samples = {o: [] for o in OBJECTS}
    for t in range(steps):
        xs, lost = coder.states(inputs[:, t], feats[:, t])
        for o in OBJECTS:
            samples[o].append(xs[o][(lost[o] == 0) & valid[:, t]])
    return Quantiser.fit({o: np.concatenate(samples[o]) for o in OBJECTS}, rule)


def _plots(model, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    for obj, m in model.models.items():
        info = m.info
        fig, ax = plt.subplots(figsize=(6, 4))
        for key, label in (("aicc", "AICc (Kalman innovations)"), ("aic_plain", "AIC"),
                           ("aicc_regression", "AICc (regression residuals)")):
            c = np.asarray(info.get(key, []), dtype=float)
            if c.size:
                c = np.where(np.isfinite(c), c, np.nan)
                ax.plot(np.arange(c.size), c - np.nanmin(c), marker=".", label=label)
        ax.axvline(m.order, color="k", ls="--", label=f"chosen n = {m.order}")
        ax.set(xlabel="order", ylabel="criterion - min", title=f"{obj}: order criteria")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"aic_{obj}.png", dpi=90)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6, 3.5))
        s = m.canonical_correlations
        ax.bar(np.arange(1, s.size + 1), s, color=["C0" if i < m.order else "C7"
                                                   for i in range(s.size)])
        ax.set(xlabel="canonical variate", ylabel="correlation", ylim=(0, 1.02),
               title=f"{obj}: canonical correlations (first {m.order} kept)")
        fig.tight_layout()
        fig.savefig(out / f"cancorr_{obj}.png", dpi=90)
        plt.close(fig)
        files += [f"aic_{obj}.png", f"cancorr_{obj}.png"]
    return files


def prediction_errors(model, us, fs) -> dict:
    """obj -> {k: mean NRMSE over trials} of each model's Kalman predictor (burn-in = lag)."""
    from learning.cva_predict import nrmse, predict_k_step
    from learning.local_model import OBJECT_SLICES

    out = {}
    for obj, m in model.models.items():
        sl = OBJECT_SLICES[obj]
        errs = {}
        for k in K_STEPS:
            vals = [nrmse(f[:, sl], predict_k_step(m, u, f[:, sl], k), burn_in=m.lag,
                          scale=m.scaling.y_std)
                    for u, f in zip(us, fs) if f.shape[0] > m.lag + k + 1]
            errs[str(k)] = float(np.mean(vals)) if vals else None
        out[obj] = errs
    return out


def run(args: argparse.Namespace) -> int:
    import sys

    try:
        return _run(args)
    except ValueError as err:
        print(f"soccerbot identify: error: {err}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from learning.local_model import PAPER_ORDERS

    notes: list[str] = []
    us, fs = load_trials(args.logs, notes)
    for note in notes:
        print(f"note: {note}")
    n_test = len(us) // 5 if len(us) >= 5 else 0
    train = slice(0, len(us) - n_test)
    model = identify_models(us[train], fs[train], args.lag, args.criterion, args.max_order,
                            args.min_segment, args.whole_trials)
    quantiser = fit_quantiser(model.models, us[train], fs[train], args.thresholds)
    out = Path(args.out)
    model.save(out)
    np.savez(out / "quantiser.npz", **quantiser.to_arrays())
    test_us, test_fs = (us[len(us) - n_test:], fs[len(us) - n_test:]) if n_test else (us, fs)
    errors = prediction_errors(model, test_us, test_fs)
    plots = _plots(model, out)
    report = {"inputs": [str(p) for p in args.logs], "trials": len(us),
              "samples": int(sum(len(u) for u in us)), "held_out_trials": n_test,
              "segments": "whole trials" if args.whole_trials else
              f"in-view stretches of >= {args.min_segment} steps",
              "thresholds": args.thresholds, "notes": notes,
              "errors_on": "held-out trials" if n_test else "training trials (fewer than 5)",
              "objects": {}}
    for obj, m in model.models.items():
        report["objects"][obj] = {
            "order": m.order, "paper_order": PAPER_ORDERS[obj], "lag": m.lag,
            "orders_by_criterion": m.info["orders"],
            "canonical_correlations": np.round(m.canonical_correlations[:12], 4).tolist(),
            "nrmse_k_step": errors[obj]}
    (out / "report.json").write_text(json.dumps(report, indent=2))
    lines = [f"# Local predictive model ({report['trials']} trials, {report['samples']} "
             f"samples; errors on {report['errors_on']})", "",
             "| object | order | paper | lag | " + " | ".join(
                 f"NRMSE k={k}" for k in K_STEPS) + " | orders by criterion |",
             "|---|---|---|---|" + "---|" * len(K_STEPS) + "---|"]
    for obj, r in report["objects"].items():
        errs = " | ".join("-" if r["nrmse_k_step"][str(k)] is None
                          else f"{r['nrmse_k_step'][str(k)]:.3f}" for k in K_STEPS)
        lines.append(f"| {obj} | {r['order']} | {r['paper_order']} | {r['lag']} | {errs} | "
                     f"{r['orders_by_criterion']} |")
    lines += ["", *[f"![{p}]({p})" for p in plots]]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:4 + len(model.models)]))
    print(f"model, quantiser and report written to {out}/ (train on it: soccerbot train "
          f"--model {out} --out RUN)")
    return 0


def explore_and_identify(config, folder: Path, trials: int = 20, duration_s: float = 20.0,
                         rate_hz: float = 10.0, lag: int = 3, min_segment: int = 10,
                         log=print):
    """The robot's way to a model, in the pybullet loop: explore with the keeper at full
    speed (``soccerbot run --controller explore``), record to ``folder``, identify.

    Args:
        config: a robot config file (a simulator one, e.g. ``configs/sim-can.toml``).
        folder: where the exploration log goes (a new file per call).
        trials, duration_s: exploration trials and their length, s.
        rate_hz: the loop's rate (10 Hz: one decision a cycle, a third of the rendering).

    Returns:
        ``(models, quantiser)`` as :func:`learning.train.build_model` returns them.
    """
    import dataclasses

    from robot.assemble import run_config
    from robot.config import apply_overrides, load_config

    cfg = apply_overrides(load_config(config), record=f"{folder}/", trials=trials,
                          controller="explore", duration=duration_s)
    cfg = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, rate_hz=rate_hz))
    result = run_config(cfg, log=log)
    us, fs = load_mcap(Path(result.record))
    model = identify_models(us, fs, lag=lag, min_segment=min_segment)
    return model.models, fit_quantiser(model.models, us, fs)
