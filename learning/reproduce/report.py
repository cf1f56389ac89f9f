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
from learning.reproduce.figures import C8_FIGURE, FIGURES, SPEED_FIGURE
from learning.reproduce.results import load_closedloop, load_runs

CLOSEDLOOP_TOLERANCE = 0.15  #: speed-0 success, pybullet vs fast simulator, at most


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
    """The closed-loop check beside the fast simulator's rates."""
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
    from learning.reproduce.summary import build_summary

    out = Path(out)
    runs = load_runs(out)
    plan, sweep = _read_json(out / "plan.json"), _read_json(out / "sweep.json")
    summary = build_summary(out)
    claims = all_claims(runs)
    seeds = sorted({r.seed for r in runs})
    lines = ["# Reproduction report: Uchibe, Asada, Hosoda (ICRA 1998)", "",
             "Generated by `soccerbot reproduce` from the result files in this folder "
             "(`runs/*.json`, `baselines/*.json`, `closedloop/*.json`; the same figures for "
             "machines in `summary.json`); regenerate with `soccerbot reproduce --report-only "
             f"--out {out}`. Nothing here is typed in.", ""]
    lines += setup_section(plan, sweep, runs, seeds)
    lines += ["## Verdicts", "", "| claim | verdict |", "|---|---|"]
    lines += [f"| {c.cid}: {c.text} | **{c.verdict}** |" for c in claims]
    lines += [""] + premise_section(summary["premise"])
    lines += ceiling_section(summary["state_ceiling"])
    lines += deployment_section(summary["deployment"])
    lines += sizing_section(summary["schedule_sizing"])
    lines += evaluation_section(summary["evaluation"], out)
    lines += ["## Curves (per variant)", "",
              "| variant | seeds | trials | best success | final success | final collision "
              "| top speed (vmax) | final dim | wall s/run |", "|---" * 9 + "|"]
    for v, s in curve_summary(runs).items():
        lines.append(f"| {v} | {s['seeds']} | {s['trials']:,} | {s['best']} | "
                     f"{s['final_success']} | {s['final_collision']} | {s['top_speed']} | "
                     f"{s['final_dim']} | {s['wall_s']} |")
    lines += ["", "Rates of the training curves: the running mean over the last 5 bins of 100 "
              "trials at the full start distribution (with the learner's exploration); "
              "[95 % CI] over seeds.", "", "## Figures", ""]
    for _v, (name, title) in FIGURES.items():
        if (out / "figures" / name).is_file():
            lines += [f"![{title}](figures/{name})", ""]
    if (out / "figures" / C8_FIGURE).is_file():
        lines += [f"![C8](figures/{C8_FIGURE})", ""]
    lines += ["## Claims", ""]
    for c in claims:
        lines += _claim_md(c)
    lines += ablation_section(out)
    lines += closedloop_section(load_closedloop(out))
    return "\n".join(lines).rstrip() + "\n"


def setup_section(plan: dict, sweep: dict, runs, seeds) -> list[str]:
    prof = plan.get("profile") or {}
    lines = ["## Set-up", "",
             f"- Profile `{prof.get('name', 'n/a')}`: {prof.get('description', '')}.",
             f"- Seeds: {len(seeds)} ({', '.join(map(str, seeds))}); runs: {len(runs)}; each "
             "seed identifies its own model from its own exploration at full keeper speed.",
             f"- Trials per training run: {', '.join(sorted({f'{r.trials:,}' for r in runs}))}"
             " (the paper's 80,000).",
             "- Every rate is measured from the full start distribution (start difficulty 1). "
             "Learning from Easy Missions is part of each run; its bins are left out of every "
             "rate and shaded in the figures.",
             f"- Executor: {sweep.get('executor', 'n/a')}, workers {sweep.get('workers', 'n/a')}"
             f"; sweep wall time {sweep.get('wall_s', float('nan')):.0f} s "
             f"(identification {sweep.get('identify_wall_s', float('nan')):.0f} s)"
             + _resumed(sweep) + ".", "",
             "| section | setting | value |", "|---|---|---|"]
    for sec in ("world", "identify", "learner", "schedule"):
        for k, v in (prof.get(sec) or {}).items():
            lines.append(f"| {sec} | {k} | `{json.dumps(v)}` |")
    return lines + [""]


def premise_section(p: dict) -> list[str]:
    lines = ["## Complexity control helps? (the paper's premise, measured)", "",
             "The proposed schedule's final policy against the same learner trained at keeper "
             "speed 0 only (`speed0-only`) and trained directly at the speed evaluated "
             "(`direct`), the same number of trials, greedy, from the full starts, the same "
             f"evaluation starts per seed. Rule: {p.get('rule', '')}. "
             f"**Verdict: {p.get('verdict')}.**", "",
             "| keeper speed | proposed | speed0-only | direct | proposed - speed0-only | "
             "proposed - direct | verdict |", "|---" * 7 + "|"]
    for s, e in p.get("speeds", {}).items():
        def cell(key, e=e):
            d = e.get(key) or {}
            return _mean_ci(d.get("mean"), d.get("ci95"))
        lines.append(f"| {s} | {cell('proposed')} | {cell('speed0-only')} | {cell('direct')} | "
                     f"{cell('vs speed0-only')} | {cell('vs direct')} | {e.get('verdict')} "
                     f"{e.get('reason', '')} |")
    return lines + ["", "Success in percent, mean over seeds [95 % CI]; the differences are "
                    "paired by seed.", ""]


def ceiling_section(c: dict) -> list[str]:
    """The learned policies beside the expert's tables on the learner's own state."""
    from learning.reproduce.plan import TABLE_BASELINES
    from learning.reproduce.summary import CEILING_POLICIES

    speeds = c.get("speeds") or {}
    if not any(set(e) & set(TABLE_BASELINES) for e in speeds.values()):
        return []
    lines = ["## What the learner's own state holds", "",
             "`expert-table` is the hand-written controller's majority action in each discrete "
             "state of the seed's own model (keeper dimension 1, from its rollouts at every "
             "evaluated speed), a greedy table acted on with the learner's hold rule; "
             "`expert-table-nohold` is the same table with any change of the discrete state "
             "ending a held action. Both are policies the learner's tables can express, so they "
             "bound from below the success learning on this state could reach. The learner "
             "maximises its reward, not the success: each contact costs it the collision "
             "reward, so a table that scores more goals through more contacts can earn less. "
             "Greedy success in "
             "percent, from the full starts, means over seeds; gap = `expert-table` minus the "
             "best learned policy.", "",
             "| keeper speed | " + " | ".join(CEILING_POLICIES) + " | gap |",
             "|---" * (len(CEILING_POLICIES) + 2) + "|"]
    for s, e in speeds.items():
        cells = [("" if e.get(p) is None else f"{100 * e[p]:.1f}") for p in CEILING_POLICIES]
        gap = e.get("gap")
        cells.append("" if gap is None or not math.isfinite(gap) else f"{100 * gap:+.1f}")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return lines + [""]


def deployment_section(d: dict) -> list[str]:
    above = d.get("above_forward") or {}
    return ["## The deployed policy", "",
            "The robot runs the proposed schedule's final policy, greedy. It must score at "
            f"least {_pct(d.get('min_success_at_0'))} at keeper speed 0 and beat always-forward "
            f"at every evaluated speed: **{d.get('verdict')}** (success at speed 0: "
            f"{_pct(d.get('success_at_0'))}; above always-forward at "
            f"{sum(bool(v) for v in above.values())} of {len(above)} speeds).", ""]


def sizing_section(z: dict) -> list[str]:
    per = ", ".join(f"{int(v):,}" if v is not None and math.isfinite(v) else "n/a"
                    for v in (z.get("plateau_trials_per_seed") or {}).values())
    med, rule = z.get("plateau_trials_median"), z.get("patience_by_rule")
    fr = z.get("fixed_raises") or {}
    fb = z.get("fixed_best_2000")
    return ["## The scheduler's patience, sized to the learner", "",
            "Measured on the speed0-only runs (the same learner at keeper speed 0 all run "
            f"long): trials from the end of the easy missions to plateau, per seed: {per or 'n/a'}"
            f" (median {_int(med)}). Rule: {z.get('rule')}: {_int(rule)}. The profile's "
            f"patience: {_int(z.get('patience'))} trials, window {_int(z.get('window'))} trials.",
            "", f"The fixed mode's criterion is {_pct(z.get('criterion_fixed'))}; the best "
            f"2,000-trial success of any fixed-k run is {_pct(fb)}. Its speed raises: "
            f"{fr.get('criterion', 0)} on the criterion, {fr.get('stuck', 0)} when stuck."
            + (" The criterion lies above what the learner reaches, so every fixed-mode raise "
               "comes from the patience clock: the fixed-k curves climb the speeds at the pace "
               "of the patience, not of their success." if fr.get("stuck") and not
               fr.get("criterion") and fb is not None and math.isfinite(fb)
               and fb < (z.get("criterion_fixed") or 1) else ""), ""]


def _int(x) -> str:
    return "n/a" if x is None or not math.isfinite(float(x)) else f"{int(x):,}"


def evaluation_section(rows: list[dict], out: Path) -> list[str]:
    lines = ["## Evaluation at every keeper speed", ""]
    if not rows:
        return lines + ["No evaluation in the run files.", ""]
    speeds = sorted({r["keeper_speed"] for r in rows})
    lines += ["Each run's final frozen policy and the controllers that learn nothing, from the "
              "full starts: success / collision (the share of trials with a collision) in "
              "percent, means over seeds. `direct` is, at each speed, the learner trained at "
              "that very speed.", ""]
    for mode, title in (("greedy", "Greedy (as the robot acts)"),
                        ("epsilon", "With the learner's random actions (as trained)")):
        lines += [f"### {title}", "", "| policy | " + " | ".join(f"{s:.1f}" for s in speeds)
                  + " |", "|---" * (len(speeds) + 1) + "|"]
        for pol in dict.fromkeys(r["policy"] for r in rows):
            cells = []
            for s in speeds:
                r = next((r for r in rows if r["policy"] == pol and r["mode"] == mode
                          and r["keeper_speed"] == s), None)
                cells.append("" if r is None else
                             f"{100 * r['success']:.0f} / {100 * r['collision']:.0f}")
            lines.append(f"| {pol} | " + " | ".join(cells) + " |")
        lines.append("")
    if (out / "figures" / SPEED_FIGURE).is_file():
        lines += [f"![success and collision against keeper speed](figures/{SPEED_FIGURE})", ""]
    return lines


def ablation_section(out: Path) -> list[str]:
    """Other profiles' sweeps under ``OUT/ablation/<name>/``, beside this one."""
    from learning.reproduce.summary import build_summary

    root = out / "ablation"
    folders = sorted(p for p in root.glob("*") if (p / "runs").is_dir()) if root.is_dir() else []
    lines = ["## Ablation: other profiles", ""]
    if not folders:
        return lines + ["No ablation sweep yet: run `soccerbot reproduce --profile paper "
                        f"--seeds 3 --out {out}/ablation/paper`.", ""]
    for f in folders:
        s = build_summary(f)
        lines += [f"### Profile `{s['profile']}` ({len(s['seeds'])} seeds, "
                  f"`{f.relative_to(out)}`)", "",
                  "Verdicts: " + ", ".join(f"{k} {v}" for k, v in s["verdicts"].items())
                  + f". Premise: {s['premise'].get('verdict')}; deployed policy: "
                  f"{s['deployment'].get('verdict')} (success at speed 0: "
                  f"{_pct(s['deployment'].get('success_at_0'))}).", ""]
        prop = [r for r in s["evaluation"] if r["policy"] == "proposed" and r["mode"] == "greedy"]
        if prop:
            lines += ["| proposed, greedy | " + " | ".join(
                f"{r['keeper_speed']:.1f}" for r in prop) + " |", "|---" * (len(prop) + 1) + "|",
                "| success / collision | " + " | ".join(
                    f"{100 * r['success']:.0f} / {100 * r['collision']:.0f}" for r in prop)
                + " |", ""]
    return lines


def _mean_ci(m, ci) -> str:
    if m is None or not math.isfinite(float(m)):
        return "n/a"
    lo, hi = (ci or [m, m])
    return f"{100 * float(m):.1f} [{100 * float(lo):.1f}, {100 * float(hi):.1f}]"


def write_report(out) -> Path:
    """Write ``OUT/REPORT.md`` and ``OUT/summary.json``; returns the report's path."""
    from learning.reproduce.summary import write_summary

    path = Path(out) / "REPORT.md"
    path.write_text(render_report(out))
    write_summary(out)
    return path


def _resumed(sweep: dict) -> str:
    """The earlier passes of a resumed sweep, for the set-up's executor line."""
    earlier = sweep.get("earlier") or []
    if not earlier:
        return ""
    walls = [float(p.get("wall_s", float("nan"))) for p in earlier]
    runs = sum(int(p.get("runs", 0)) for p in earlier)
    return (f"; resumed: {len(earlier)} earlier pass(es) ran {runs} of the runs in "
            f"{sum(walls):.0f} s, this pass {int(sweep.get('runs', 0))} runs")
