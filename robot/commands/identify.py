"""``soccerbot identify LOG.mcap|TRIALS.npz ... --out MODEL_DIR``: the local predictive model.

Reads recorded trials, identifies the keeper/ball/goal CVA models
(:class:`learning.local_model.LocalPredictiveModel`) and writes into ``MODEL_DIR``: the model
files (``local_model.json`` + ``<object>.npz``), ``report.json``, ``report.md`` and PNG plots
(``aic_<object>.png``: the order criteria; ``cancorr_<object>.png``: canonical correlations).

Inputs:
    * MCAP logs (``logs``): ``/perception/features`` (one per step) and ``/policy/action``
      (the action chosen after those features, same or later stamp, before the next
      features). Trials are split at ``/trial/event`` ``start`` events. A step without an
      action keeps the previous one. The inputs are aligned with
      :func:`learning.cva.align_actions` (input = action in effect when the features were
      captured).
    * ``.npz`` files holding ``features_<i>`` (T, 20) and either ``actions_<i>`` (T,) action
      indices 0..6 or (T, 2) codes (v, phi), chosen after each features row, or ``inputs_<i>``
      (T, 2) already aligned.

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
    p.add_argument("logs", nargs="+", help="MCAP logs or .npz trial files")
    p.add_argument("--out", required=True, help="model folder to write")
    p.add_argument("--lag", type=int, default=None, help="past/future length (default: AIC)")
    p.add_argument("--criterion", default="aicc_knee",
                   help="order criterion: aicc_knee (default), aicc, aic, svc, knee")
    p.add_argument("--max-order", type=int, default=None, help="largest order considered")
    p.set_defaults(func=run)


def _codes(actions: np.ndarray) -> np.ndarray:
    from sim.kinematics import ACTION_PHI, ACTION_V

    a = np.asarray(actions)
    if a.ndim == 1:
        if a.size and (a.min() < 0 or a.max() > 6):
            raise ValueError("action indices must be 0..6 (sim.kinematics.ACTIONS)")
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


def load_mcap(path: Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(inputs, features) trial lists from an MCAP log (see module docstring)."""
    from learning.cva import align_actions
    from logs.reader import read_messages

    trials: list[tuple[list, list]] = []
    cur: tuple[list, list] | None = None
    last_action = (0.0, 0.0)
    topics = ["/perception/features", "/policy/action", "/trial/event"]
    for msg in read_messages(path, topics=topics):
        v = msg.value
        if msg.topic == "/trial/event":
            if v.get("event") == "start":
                cur = ([], [])
                trials.append(cur)
                last_action = (0.0, 0.0)
            continue
        if cur is None:
            cur = ([], [])
            trials.append(cur)
        if msg.topic == "/perception/features":
            row = [np.nan if x is None else x for k in ("ball", "goal", "robot") for x in v[k]]
            cur[0].append(row)
            cur[1].append(None)
        elif cur[1] and cur[1][-1] is None:
            last_action = (float(v["v"]), float(v["phi"]))
            cur[1][-1] = last_action
    us, fs = [], []
    for feats, acts in trials:
        if not feats:
            continue
        held, rows = (0.0, 0.0), []
        for a in acts:
            held = a if a is not None else held
            rows.append(held)
        fs.append(np.asarray(feats, dtype=float))
        us.append(align_actions(np.asarray(rows, dtype=float)))
    if not fs:
        raise ValueError(f"{path}: no /perception/features messages")
    return us, fs


def load_trials(paths) -> tuple[list[np.ndarray], list[np.ndarray]]:
    us, fs = [], []
    for p in map(Path, paths):
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such file")
        u, f = load_npz(p) if p.suffix == ".npz" else load_mcap(p)
        us += u
        fs += f
    return us, fs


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
    from learning.cva import nrmse, predict_k_step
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
    from learning.local_model import PAPER_ORDERS, LocalPredictiveModel

    us, fs = load_trials(args.logs)
    n_test = len(us) // 5 if len(us) >= 5 else 0
    train = slice(0, len(us) - n_test)
    model = LocalPredictiveModel.identify(us[train], fs[train], lag=args.lag,
                                          criterion=args.criterion, max_order=args.max_order)
    out = Path(args.out)
    model.save(out)
    test_us, test_fs = (us[len(us) - n_test:], fs[len(us) - n_test:]) if n_test else (us, fs)
    errors = prediction_errors(model, test_us, test_fs)
    plots = _plots(model, out)
    report = {"inputs": [str(p) for p in args.logs], "trials": len(us),
              "samples": int(sum(len(u) for u in us)), "held_out_trials": n_test,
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
    print(f"model and report written to {out}/")
    return 0
