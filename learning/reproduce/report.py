"""``REPORT.md``, generated only from a sweep's result files.

Inputs: ``OUT/plan.json``, ``OUT/sweep.json`` (wall times), ``OUT/runs/*.json`` (run
records) and ``OUT/closedloop/*.json`` (``soccerbot evaluate``). No number in the report is
typed in: each is read from those files or computed from them by
:mod:`learning.reproduce.claims`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from learning.reproduce.claims import Claim, all_claims, curve_summary
from learning.reproduce.figures import C8_FIGURE, FIGURES
from learning.reproduce.results import load_closedloop, load_runs

CLOSEDLOOP_TOLERANCE = 0.15  #: speed-0 success, pybullet vs fast simulator (issue 8)


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, json.JSONDecodeError):
        return {}


def _pct(x) -> str:
    return "n/a" if x is None or not math.isfinite(float(x)) else f"{100 * float(x):.1f} %"


def _claim_md(c: Claim) -> list[str]:
    lines = [f"### {c.cid} — {c.verdict}", "", f"*Claim:* {c.text}", ""]
    if c.numbers:
        lines += ["| quantity | value |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in c.numbers]
        lines.append("")
    lines.append(f"*Rule:* {c.rule}.")
    if c.note:
        lines += ["", f"*Note:* {c.note}."]
    return lines + [""]


def closedloop_section(records: list[dict]) -> list[str]:
    """The closed-loop check beside the fast simulator's rates (issue 8)."""
    lines = ["## Closed-loop check in the pybullet world", ""]
    if not records:
        return lines + ["No closed-loop record yet: run `soccerbot evaluate --policy "
                        "OUT/policies/proposed-s0.npz --trials 200 --speeds 0,0.2,0.4 "
                        "--out OUT/closedloop` and regenerate the report.", ""]
    groups: dict[str, list[dict]] = {}
    for rec in records:  # one table per policy, whatever files its speeds were run in
        groups.setdefault(str(rec.get("policy")), []).append(rec)
    for policy, recs in groups.items():
        res = sorted({str(r.get("settings", {}).get("resolution", "?")) for r in recs})
        trials = sorted({str(r.get("trials_per_speed")) for r in recs})
        wall = sum(float(r.get("wall_s", float("nan"))) for r in recs)
        files = ", ".join(f"`{Path(r['_path']).name}`" for r in recs)
        lines += [f"Policy `{policy}`: rendered camera {', '.join(res)}, perception "
                  "(`perception.extract_features`), CVA estimators and the greedy modular policy "
                  f"(`learning.controller.LearnedController`), {', '.join(trials)} trials per "
                  f"speed; its own wall time {wall:.0f} s (files {files}). Fast-simulator rates: "
                  "the same policy, greedy, the same start difficulty.", "",
                  "| keeper speed (vmax) | pybullet success | fast-sim success | pybullet "
                  "collision | fast-sim collision | pybullet outcomes |", "|---" * 6 + "|"]
        rows = sorted((row for r in recs for row in r.get("speeds", [])),
                      key=lambda row: float(row["speed"]))
        zero = None
        for row in rows:
            pb, fs = row.get("pybullet", {}), row.get("fastsim", {})
            outcomes = ", ".join(f"{k} {v}" for k, v in sorted(pb.get("outcomes", {}).items()))
            lines.append(f"| {row['speed']:.1f} | {_pct(pb.get('success'))} | "
                         f"{_pct(fs.get('success'))} | {_pct(pb.get('collision'))} | "
                         f"{_pct(fs.get('collision'))} | {outcomes} |")
            if abs(float(row["speed"])) < 1e-9:
                zero = row
        lines.append("")
        if zero is None:
            lines += ["Speed 0 was not evaluated, so the 15-point check cannot be made.", ""]
            continue
        d = float(zero["pybullet"]["success"]) - float(zero["fastsim"]["success"])
        if abs(d) <= CLOSEDLOOP_TOLERANCE:
            lines += [f"At speed 0 the pybullet success is within "
                      f"{100 * CLOSEDLOOP_TOLERANCE:.0f} points of the fast simulator's "
                      f"(difference {100 * d:+.1f} points).", ""]
        else:
            lines += [f"**At speed 0 the pybullet success differs from the fast simulator's by "
                      f"{100 * d:+.1f} points (more than {100 * CLOSEDLOOP_TOLERANCE:.0f}).** "
                      "What differs at speed 0 (the pybullet figures are from its own trials, "
                      "the fast simulator's from its trials from the same start distribution):",
                      ""]
            lines += [f"- {k}: {v}" for k, v in _differences(zero).items()] + [""]
    return lines


def _differences(row: dict) -> dict[str, str]:
    pb, fs = row.get("pybullet", {}), row.get("fastsim", {})
    out = {"collision rate, pybullet vs fast sim":
           f"{_pct(pb.get('collision'))} vs {_pct(fs.get('collision'))}"}
    if pb.get("outcomes"):
        out["pybullet trial outcomes"] = ", ".join(
            f"{k} {v}" for k, v in sorted(pb["outcomes"].items()))
        if fs.get("outcomes"):
            out["fast-sim trial outcomes"] = ", ".join(
                f"{k} {v}" for k, v in sorted(fs["outcomes"].items()))
    if "mean_length_s" in pb:
        out["mean pybullet trial length"] = f"{pb['mean_length_s']:.1f} s"
    fe = row.get("feature_error") or {}
    for obj, e in fe.items():
        err = e.get("mean_abs_error")
        out[f"perception vs analytic projection, {obj}"] = (
            f"visibility disagrees in {_pct(e.get('visibility_mismatch'))} of frames; mean "
            f"|error| of the visible features "
            f"{'n/a' if err is None else format(float(err), '.3f')}")
    if "state_code_mismatch" in row:
        out["frames whose discrete state (same estimators and quantiser) differs between "
            "perception's and the analytic features"] = _pct(row["state_code_mismatch"])
    return out


def render_report(out) -> str:
    """The report's Markdown for the sweep folder ``out``."""
    out = Path(out)
    runs = load_runs(out)
    plan, sweep = _read_json(out / "plan.json"), _read_json(out / "sweep.json")
    claims = all_claims(runs)
    seeds = sorted({r.seed for r in runs})
    lines = ["# Reproduction report: Uchibe, Asada, Hosoda (ICRA 1998)", "",
             "Generated by `soccerbot reproduce` from the result files in this folder "
             "(`runs/*.json`, `closedloop/*.json`); regenerate with `soccerbot reproduce "
             f"--report-only --out {out}`. Nothing here is typed in.", "",
             "## Set-up", "",
             f"- Seeds: {len(seeds)} ({', '.join(map(str, seeds))}); runs: {len(runs)}.",
             f"- Trials per training run: {', '.join(sorted({f'{r.trials:,}' for r in runs}))}"
             f" (the paper's x axis runs to 80,000; chosen so that the whole sweep fits the "
             f"machine, see `learning/reproduce/plan.py`).",
             f"- Start difficulty (`sim.rules.sample_starts`; 1 = the full start distribution):"
             f" {', '.join(sorted({f'{r.target_difficulty:g}' for r in runs}))} (above 0 it "
             "is reached through Learning from Easy Missions; bins still under easy missions "
             "are left out of every rate and shaded in the figures). Every rate below is "
             "measured at it. A departure from the full distribution, named because the "
             "learner does not score from it within this many trials (see "
             "`learning/reproduce/plan.py`).",
             f"- Scheduler window / patience: {_sched(plan)}.",
             f"- Identification data per seed: {plan.get('exploration', 'n/a')} (exploration "
             "at full keeper speed).",
             f"- Executor: {sweep.get('executor', 'n/a')}, workers {sweep.get('workers', 'n/a')}"
             f"; sweep wall time {sweep.get('wall_s', float('nan')):.0f} s "
             f"(identification {sweep.get('identify_wall_s', float('nan')):.0f} s).", "",
             "## Verdicts", "", "| claim | verdict |", "|---|---|"]
    lines += [f"| {c.cid}: {c.text} | **{c.verdict}** |" for c in claims]
    lines += ["", "## Curves (per variant)", "",
              "| variant | seeds | trials | best success | final success | final collision "
              "| top speed (vmax) | final dim | wall s/run |", "|---" * 9 + "|"]
    for v, s in curve_summary(runs).items():
        lines.append(f"| {v} | {s['seeds']} | {s['trials']:,} | {s['best']} | "
                     f"{s['final_success']} | {s['final_collision']} | {s['top_speed']} | "
                     f"{s['final_dim']} | {s['wall_s']} |")
    lines += ["", "Rates are the running mean over the last 5 bins of 100 trials at the target "
              "start difficulty; [95 % CI] over seeds.", "", "## Figures", ""]
    for _v, (name, title) in FIGURES.items():
        if (out / "figures" / name).is_file():
            lines += [f"![{title}](figures/{name})", ""]
    if (out / "figures" / C8_FIGURE).is_file():
        lines += [f"![C8](figures/{C8_FIGURE})", ""]
    lines += ["## Claims", ""]
    for c in claims:
        lines += _claim_md(c)
    lines += closedloop_section(load_closedloop(out))
    return "\n".join(lines).rstrip() + "\n"


def _sched(plan: dict) -> str:
    from learning.reproduce.plan import scheduler_settings

    t = plan.get("trials")
    if not t:
        return "n/a"
    s = scheduler_settings(int(t), int(plan.get("batch", 1)))
    return f"{s['window']} / {s['patience']} trials (checked every {s['check_every']})"


def write_report(out) -> Path:
    """Write ``OUT/REPORT.md``; returns its path."""
    path = Path(out) / "REPORT.md"
    path.write_text(render_report(out))
    return path
