"""Verdicts on the paper's claims C1-C8 (``REPRODUCTION.md``), computed from run records.

Every verdict is ``reproduced``, ``partly`` or ``not``, with the numbers behind it and the
rule that turned them into the verdict (thresholds below; conventions in
:mod:`learning.reproduce.results`). A claim whose data are missing or too short (a variant
that was not run, runs that never left the easy missions, no run that reached the speed the
claim is about) is ``no data``, with the reason; it is never ``partly``.

C3 and C4 are about keeper speed, so besides the rates of the speed schedule's bins they
get a direct measurement: the fixed-k runs' final policies evaluated at every keeper speed
(the runs' evaluation grids, with the learner's exploration, as the curves are).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from learning.reproduce.results import (
    SMOOTH_BINS,
    Run,
    axis_changes,
    best_success,
    by_variant,
    max_speed,
    mean_ci,
    settled_by_speed,
    smoothed,
    trials_to_level,
)

ALPHA = 0.05  #: significance level of every test
C1_LEVEL = (0.65, 0.95)  #: "about 80 %": the mean best success of every k inside this range
C1_SPREAD = 0.15  #: "whatever k": max - min of the four mean best successes at most this
LEVEL_FRACTION = 0.8  #: C2/C7 level = this fraction of a best success
C3_DROP = 0.10  #: C3: success above 0.2 vmax at least this much below success up to 0.2
C6_MARGIN = 0.20  #: C6 "much lower": success - collision at least this
C6_WINDOW = (10_000, 20_000)  #: C6 "around 15,000 trials" (scaled for shorter runs)
C6_PAPER_TRIALS = 80_000  #: length of the paper's Figure 7 axis, for the scaling
C7_PERF_GAP = 0.10  #: C7 "almost the same performance": best success within this
C7_LEVEL_CAP = 0.5  #: the proposed schedule leaves a speed at 50 %, so the level is capped
SPEED_TOL = 0.05  #: C5: an axis added "at 0.2 vmax" = within this of it
#: C3/C4: the schedule's bins at a speed count from this many runs that reached it on (one
#: or two runs cannot carry a claim about every run)
MIN_SPEED_RUNS = 3

NO_DATA = "no data"
VERDICTS = ("reproduced", "partly", "not", NO_DATA)


@dataclass
class Claim:
    """One claim's verdict."""

    cid: str
    text: str
    verdict: str
    rule: str
    numbers: list[tuple[str, str]] = field(default_factory=list)
    note: str = ""


def _pct(x) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.1f} %"


def _ci(values, rate: bool = True) -> str:
    """Mean [95 % CI] in percent; a rate's interval is clipped to [0, 100] %."""
    m, lo, hi = mean_ci(values)
    if not math.isfinite(m):
        return "n/a"
    if rate:
        lo, hi = max(lo, 0.0), min(hi, 1.0)
    return f"{100 * m:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def _trials(values) -> str:
    return ", ".join("never" if v is None else f"{int(v):,}" for v in values)


def _mwu_less(a, b) -> float:
    """One-sided Mann-Whitney U p-value for "a tends to be smaller than b"."""
    from scipy.stats import mannwhitneyu

    if len(a) < 1 or len(b) < 1:
        return float("nan")
    if len(set(a) | set(b)) == 1:
        return 1.0
    return float(mannwhitneyu(a, b, alternative="less").pvalue)


def _mean(xs) -> float:
    v = [x for x in xs if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else float("nan")


def _censor(run: Run, t: float):
    return None if t > run.trials else t


# --- the claims ---------------------------------------------------------------------------------
def c1(groups) -> Claim:
    best = {k: [best_success(r) for r in groups.get(f"fixed-k{k}", [])] for k in range(1, 5)}
    means = {k: _mean(v) for k, v in best.items() if v}
    nums = [(f"best smoothed success, k = {k} (mean [95 % CI] over {len(best[k])} seeds)",
             _ci(best[k])) for k in means]
    rule = (f"reproduced if every k's mean best success is in {_pct(C1_LEVEL[0])}..."
            f"{_pct(C1_LEVEL[1])} and they differ by at most {_pct(C1_SPREAD)}; partly if one "
            "of the two holds")
    text = "Fixed k = 1..4: the best shooting success is about 80 %, whatever k."
    missing = [f"fixed-k{k}" for k in range(1, 5) if k not in means]
    if missing:
        return Claim("C1", text, NO_DATA, rule, nums, f"{', '.join(missing)} not run")
    short = [f"fixed-k{k}" for k, m in means.items() if not math.isfinite(m)]
    if short:
        return Claim("C1", text, NO_DATA, rule, nums, _too_short(short, groups))
    spread = max(means.values()) - min(means.values())
    level = all(C1_LEVEL[0] <= m <= C1_LEVEL[1] for m in means.values())
    nums.append(("spread of the four means (max - min)", _pct(spread)))
    ok = [level, spread <= C1_SPREAD]
    return Claim("C1", text, _verdict(sum(ok), 2), rule, nums)


def c2(groups) -> Claim:
    from scipy.stats import spearmanr

    text = "The larger k, the more trials it takes to reach the best performance."
    rule = (f"level = {LEVEL_FRACTION:.0%} of the lowest of the four mean best successes; "
            "reproduced if the Spearman correlation of k with the per-seed trials to that level "
            f"is positive with one-sided p < {ALPHA} and the mean for k = 4 exceeds k = 1's; "
            "partly if the correlation is positive")
    bests = [_mean([best_success(r) for r in groups.get(f"fixed-k{k}", [])]) for k in range(1, 5)]
    missing = [f"fixed-k{k}" for k in range(1, 5) if not groups.get(f"fixed-k{k}")]
    if missing:
        return Claim("C2", text, NO_DATA, rule, [], f"{', '.join(missing)} not run")
    short = [f"fixed-k{k}" for k, b in zip(range(1, 5), bests) if not math.isfinite(b)]
    if short:
        return Claim("C2", text, NO_DATA, rule, [], _too_short(short, groups))
    level = LEVEL_FRACTION * min(bests)
    ks, ts, nums = [], [], [("level", _pct(level))]
    means = {}
    for k in range(1, 5):
        runs = groups[f"fixed-k{k}"]
        t = [trials_to_level(r, level) for r in runs]
        ks += [k] * len(t)
        ts += t
        means[k] = float(np.mean(t))
        nums.append((f"trials to the level, k = {k}, per seed",
                     _trials([_censor(r, x) for r, x in zip(runs, t)])))
    if len(set(ts)) < 2:
        return Claim("C2", text, NO_DATA, rule, nums,
                     "every run reached the level in the same bin: nothing to order")
    rho, p2 = spearmanr(ks, ts)
    p = p2 / 2 if rho > 0 else 1 - p2 / 2
    nums.append(("Spearman rho (k vs trials), one-sided p", f"{rho:.2f}, p = {p:.3g}"))
    if rho > 0 and p < ALPHA and means[4] > means[1]:
        return Claim("C2", text, "reproduced", rule, nums)
    return Claim("C2", text, "partly" if rho > 0 else "not", rule, nums)


def _fixed_runs(groups) -> list[Run]:
    return [r for k in range(1, 5) for r in groups.get(f"fixed-k{k}", [])]


def _grid_by_speed(runs: list[Run], mode: str = "epsilon") -> dict[float, tuple[float, float, int]]:
    """``{speed: (mean success, mean collision, runs)}`` of the final-policy grids of the runs
    that left the easy missions."""
    acc: dict[float, list] = {}
    for r in runs:
        if not r.left_easy_missions:
            continue
        for row in r.evaluation:
            if row["mode"] == mode:
                acc.setdefault(round(float(row["keeper_speed"]), 1), []).append(
                    (float(row["success"]), float(row["collision"])))
    return {s: (float(np.mean([v[0] for v in vs])), float(np.mean([v[1] for v in vs])), len(vs))
            for s, vs in sorted(acc.items())}


def _combine(cid: str, text: str, rule: str, nums, parts: dict[str, str | None],
             sufficient: str | None = None) -> Claim:
    """A verdict from several measurements, each "ok", "partly", "not" or None (no data):
    reproduced if every measured part is ok and every part was measured (or the
    ``sufficient`` one was), partly if one is ok or partly, no data if none was measured."""
    measured = {k: v for k, v in parts.items() if v is not None}
    if not measured:
        return Claim(cid, text, NO_DATA, rule, nums,
                     "; ".join(f"{k}: no data" for k in parts))
    note = "; ".join(f"{k}: no data" for k, v in parts.items() if v is None)
    enough = len(measured) == len(parts) or (sufficient is not None and sufficient in measured)
    if all(v == "ok" for v in measured.values()) and enough:
        return Claim(cid, text, "reproduced", rule, nums, note)
    if any(v in ("ok", "partly") for v in measured.values()):
        return Claim(cid, text, "partly", rule, nums, note)
    return Claim(cid, text, "not", rule, nums, note)


def c3(groups) -> Claim:
    from scipy.stats import wilcoxon

    text = "Shooting success gets worse when the goalkeeper speed exceeds 0.2 vmax."
    rule = ("(bins) per fixed-k run: best settled success at speeds <= 0.2 vmax minus best "
            "settled success at speeds > 0.2 vmax, ok if the mean drop is >= "
            f"{_pct(C3_DROP)} and a one-sided Wilcoxon signed-rank test gives p < {ALPHA}; "
            "(direct) the fixed-k final policies evaluated at every speed, mean success at "
            f"0.3-0.5 vmax at least {_pct(C3_DROP)} below the mean at 0-0.2 vmax; reproduced "
            "if both are ok, partly if one is or a drop is > 0")
    lows, highs = [], []
    for r in _fixed_runs(groups):
        st = settled_by_speed(r)
        lo = [v[0] for s, v in st.items() if s <= 0.2 + 1e-9]
        hi = [v[0] for s, v in st.items() if s > 0.2 + 1e-9]
        if lo and hi:
            lows.append(max(lo))
            highs.append(max(hi))
    nums = [("(bins) fixed-k runs that reached a speed above 0.2 vmax",
             f"{len(lows)} of {len(_fixed_runs(groups))}")]
    bins = None
    if len(lows) >= MIN_SPEED_RUNS:
        drop = np.array(lows) - np.array(highs)
        nums += [("(bins) settled success at <= 0.2 vmax (mean [95 % CI])", _ci(lows)),
                 ("(bins) settled success at > 0.2 vmax", _ci(highs)),
                 ("(bins) mean drop", _pct(drop.mean()))]
        p = float(wilcoxon(drop, alternative="greater").pvalue) if np.any(drop != 0) and len(
            drop) > 1 else float("nan")
        nums.append(("(bins) Wilcoxon signed-rank, one-sided p", f"{p:.3g}"))
        bins = "ok" if drop.mean() >= C3_DROP and p < ALPHA else (
            "partly" if drop.mean() > 0 else "not")
    table = _grid_by_speed(_fixed_runs(groups))
    low = [v[0] for sp, v in table.items() if sp <= 0.2 + 1e-9]
    high = [v[0] for sp, v in table.items() if 0.3 - 1e-9 <= sp <= 0.5 + 1e-9]
    direct = None
    if low and high:
        d = float(np.mean(low) - np.mean(high))
        nums += [(f"(direct) {sp:.1f} vmax: success / collision, with exploration ({n} runs)",
                  f"{_pct(a)} / {_pct(c)}") for sp, (a, c, n) in table.items()]
        nums.append(("(direct) mean success at 0-0.2 minus at 0.3-0.5 vmax", _pct(d)))
        direct = "ok" if d >= C3_DROP else ("partly" if d > 0 else "not")
    return _combine("C3", text, rule, nums, {"bins": bins, "direct": direct}, "direct")


def speed_table(runs: list[Run]) -> dict[float, tuple[float, float, int]]:
    """``{speed: (mean settled success, mean settled collision, runs)}`` over ``runs``."""
    acc: dict[float, list] = {}
    for r in runs:
        for s, v in settled_by_speed(r).items():
            acc.setdefault(s, []).append(v)
    return {s: (float(np.mean([v[0] for v in vs])), float(np.mean([v[1] for v in vs])), len(vs))
            for s, vs in sorted(acc.items())}


def c4(groups) -> Claim:
    text = "The collision rate exceeds the shooting success rate when the speed exceeds 0.4 vmax."
    rule = ("(bins) mean settled rates per speed over the fixed-k runs, ok if collision > "
            "success at every speed reached above 0.4 vmax and collision < success at every "
            "speed up to 0.3 vmax, partly if collision > success at some speed above 0.4 "
            "vmax; (direct) the same test on the fixed-k final policies evaluated at every "
            f"speed (with exploration); the bins count where {MIN_SPEED_RUNS} runs reached a "
            "speed above 0.4 vmax; reproduced if the direct test is ok and the bins, where they "
            "count, are too; partly if one is partly")
    table = speed_table(_fixed_runs(groups))
    nums = [(f"(bins) {s:.1f} vmax: success / collision ({n} runs)", f"{_pct(a)} / {_pct(c)}")
            for s, (a, c, n) in table.items()]

    def test(t):
        high = {s: v for s, v in t.items() if s > 0.4 + 1e-9 and v[2] >= MIN_SPEED_RUNS}
        low = {s: v for s, v in t.items() if s <= 0.3 + 1e-9}
        if not high:
            return None
        above = [c > a for a, c, _ in high.values()]
        below = all(c < a for a, c, _ in low.values())
        return "ok" if all(above) and below else ("partly" if any(above) else "not")

    grid = _grid_by_speed(_fixed_runs(groups))
    nums += [(f"(direct) {s:.1f} vmax: success / collision ({n} runs)", f"{_pct(a)} / {_pct(c)}")
             for s, (a, c, n) in grid.items()]
    return _combine("C4", text, rule, nums, {"bins": test(table), "direct": test(grid)},
                    "direct")


def c5(groups) -> Claim:
    text = "k = 1 cannot cope with 0.2 vmax; k = 2 cannot cope with 0.3 vmax."
    rule = ("from the proposed runs (Figure 8: an axis is added when the learner is stuck): "
            "reproduced if the median speed at which k went 1 -> 2 is 0.2 vmax and 2 -> 3 is 0.3 "
            f"vmax (+-{SPEED_TOL}); partly if one of them is, or both happened with 1 -> 2 at a "
            "lower speed than 2 -> 3")
    runs = groups.get("proposed", [])
    at = {2: [], 3: []}
    for r in runs:
        for c in axis_changes(r):
            if int(c["dim"]) in at:
                at[int(c["dim"])].append(float(c["speed"]))
    nums = [(f"speed at k {d - 1} -> {d}, per seed that added it ({len(v)} of {len(runs)})",
             ", ".join(f"{s:.1f}" for s in v) or "none") for d, v in at.items()]
    for k, s in ((1, 0.2), (2, 0.3)):
        t = speed_table(groups.get(f"fixed-k{k}", []))
        big = speed_table([r for j in range(k + 1, 5) for r in groups.get(f"fixed-k{j}", [])])
        nums.append((f"fixed runs, settled success at {s} vmax: k = {k} vs k > {k}",
                     f"{_pct(t.get(s, (math.nan,))[0])} vs {_pct(big.get(s, (math.nan,))[0])}"))
    if not at[2]:
        return Claim("C5", text, NO_DATA, rule, nums,
                     "no proposed run added an axis" if runs else "proposed not run")
    m12 = float(np.median(at[2]))
    m23 = float(np.median(at[3])) if at[3] else math.nan
    ok12, ok23 = abs(m12 - 0.2) <= SPEED_TOL, abs(m23 - 0.3) <= SPEED_TOL
    if ok12 and ok23:
        return Claim("C5", text, "reproduced", rule, nums)
    ordered = math.isfinite(m23) and m12 < m23
    return Claim("C5", text, "partly" if (ok12 or ok23 or ordered) else "not", rule, nums)


def c6_window(run: Run) -> tuple[float, float]:
    """The bins "around 15,000 trials" of one run: (lo, hi] in trials.

    Counted from the run's first bin at the target difficulty (the paper has no easy
    missions); when fewer than 20,000 trials follow it, the paper's 10,000-20,000 of 80,000
    are scaled to the same fraction of what follows.
    """
    full = np.flatnonzero(run.full)
    offset = float(run.bin_end[full[0]] - 100) if len(full) else 0.0
    rest = run.trials - offset
    if rest >= C6_WINDOW[1]:
        return offset + C6_WINDOW[0], offset + C6_WINDOW[1]
    return (offset + C6_WINDOW[0] / C6_PAPER_TRIALS * rest,
            offset + C6_WINDOW[1] / C6_PAPER_TRIALS * rest)


def c6(groups) -> Claim:
    text = "With k = 4 the collision rate is much lower than the success rate around 15,000 trials."
    runs = groups.get("fixed-k4", [])
    rule = ("success - collision over the bins around 15,000 trials (counted from the end of "
            "the easy missions; for runs with fewer than 20,000 trials after them, the paper's "
            f"{C6_WINDOW[0]:,}-{C6_WINDOW[1]:,} of {C6_PAPER_TRIALS:,} trials scaled to the "
            f"same fraction), per seed; reproduced if the mean is >= {_pct(C6_MARGIN)} and its "
            "95 % CI is above 0; partly if the mean is > 0")
    if not runs:
        return Claim("C6", text, NO_DATA, rule, [], "fixed-k4 not run")
    diffs, succ, coll, wins = [], [], [], []
    for r in runs:
        lo, hi = c6_window(r)
        m = (r.bin_end > lo) & (r.bin_end <= hi + 1e-9) & r.full
        if not m.any():  # a window narrower than a bin: the bin it falls in
            m = (r.bin_end >= hi) & r.full
            m &= np.cumsum(m) == 1
        if m.any():
            wins.append(f"{int(r.bin_end[m][0]) - 100:,}-{int(r.bin_end[m][-1]):,}")
            succ.append(float(r.success[m].mean()))
            coll.append(float(r.collision[m].mean()))
            diffs.append(succ[-1] - coll[-1])
    nums = [("window per seed (trials)", ", ".join(wins) or "none"), ("success", _ci(succ)),
            ("collision", _ci(coll)), ("success - collision", _ci(diffs, rate=False))]
    if not diffs:
        return Claim("C6", text, NO_DATA, rule, nums,
                     "no bin at the full start distribution in the window (the runs are too "
                     "short or never left the easy missions)")
    m, lo_ci, _ = mean_ci(diffs)
    if m >= C6_MARGIN and lo_ci > 0:
        return Claim("C6", text, "reproduced", rule, nums)
    return Claim("C6", text, "partly" if m > 0 else "not", rule, nums)


def c7_level(groups) -> float:
    b = _mean([best_success(r) for r in groups.get("fixed-k4", [])])
    return min(C7_LEVEL_CAP, LEVEL_FRACTION * b) if math.isfinite(b) else float("nan")


def c7(groups) -> Claim:
    text = ("The proposed schedule reaches almost the same performance as k = 4 from the start, "
            "in fewer trials.")
    rule = (f"level = min({C7_LEVEL_CAP:.0%}, {LEVEL_FRACTION:.0%} of fixed-k4's mean best "
            f"success); 'same performance' = proposed's mean best success within "
            f"{_pct(C7_PERF_GAP)} of fixed-k4's, or a top speed above 0 and at least as high; "
            "'fewer "
            f"trials' = one-sided Mann-Whitney U on per-seed trials to the level, p < {ALPHA}; "
            "reproduced if both hold, partly if one does")
    prop, k4 = groups.get("proposed", []), groups.get("fixed-k4", [])
    if not prop or not k4:
        return Claim("C7", text, NO_DATA, rule, [], "proposed or fixed-k4 not run")
    level = c7_level(groups)
    if not math.isfinite(level) or not math.isfinite(_mean([best_success(r) for r in prop])):
        return Claim("C7", text, NO_DATA, rule, [("level", _pct(level))],
                     _too_short([v for v, rs in (("proposed", prop), ("fixed-k4", k4))
                                 if not math.isfinite(_mean([best_success(r) for r in rs]))],
                                groups))
    tp = [trials_to_level(r, level) for r in prop]
    t4 = [trials_to_level(r, level) for r in k4]
    bp, b4 = [best_success(r) for r in prop], [best_success(r) for r in k4]
    sp, s4 = [max_speed(r) for r in prop], [max_speed(r) for r in k4]
    p = _mwu_less(tp, t4)
    nums = [("level", _pct(level)),
            ("trials to the level, proposed, per seed",
             _trials([_censor(r, t) for r, t in zip(prop, tp)])),
            ("trials to the level, fixed-k4, per seed",
             _trials([_censor(r, t) for r, t in zip(k4, t4)])),
            ("Mann-Whitney U, one-sided p (proposed < fixed-k4)", f"{p:.3g}"),
            ("best smoothed success, proposed / fixed-k4", f"{_ci(bp)} / {_ci(b4)}"),
            ("top speed reached (mean), proposed / fixed-k4",
             f"{np.mean(sp):.2f} / {np.mean(s4):.2f} vmax")]
    # a top speed of 0 is no performance: 0.00 >= 0.00 must not count as "the same"
    faster = np.mean(sp) > 0 and np.mean(sp) >= np.mean(s4)
    perf = _mean(bp) >= _mean(b4) - C7_PERF_GAP or faster
    fewer = p < ALPHA
    return Claim("C7", text, _verdict(int(perf) + int(fewer), 2), rule, nums)


def post_growth_success(run: Run) -> float:
    """Mean success over the bins after the run's first added axis (NaN if none)."""
    ax = axis_changes(run)
    if not ax:
        return float("nan")
    m = (run.bin_end > float(ax[0]["trial"])) & run.full
    return float(run.success[m].mean()) if m.any() else float("nan")


def c8(groups) -> Claim:
    text = ("Both reasons for C7 separate: a smaller state space early, and the carried-over "
            "action values (vs the same schedule with Q reset to 0).")
    rule = ("(a) carried values: mean success after the first added axis, proposed > "
            f"proposed-reset (one-sided Mann-Whitney U, p < {ALPHA}); (b) smaller state space: "
            "trials to the C7 level, proposed-reset < fixed-k4 (the reset variant gets no "
            "carried values, so any gain is the state space's; one-sided Mann-Whitney U); "
            "reproduced if both hold, partly if one does")
    prop, reset, k4 = (groups.get(v, []) for v in ("proposed", "proposed-reset", "fixed-k4"))
    if not prop or not reset or not k4:
        return Claim("C8", text, NO_DATA, rule, [], "proposed, proposed-reset or fixed-k4 not run")
    gp = [post_growth_success(r) for r in prop]
    gr = [post_growth_success(r) for r in reset]
    gp_f, gr_f = [x for x in gp if math.isfinite(x)], [x for x in gr if math.isfinite(x)]
    level = c7_level(groups)
    tr = [trials_to_level(r, level) for r in reset]
    t4 = [trials_to_level(r, level) for r in k4]
    pa = _mwu_less(gr_f, gp_f) if gp_f and gr_f else float("nan")
    pb = _mwu_less(tr, t4)
    nums = [("seeds that added an axis, proposed / proposed-reset",
             f"{len(gp_f)} / {len(gr_f)} of {len(prop)}"),
            ("(a) success after the first added axis, proposed", _ci(gp_f)),
            ("(a) the same, proposed-reset", _ci(gr_f)),
            ("(a) Mann-Whitney U, one-sided p (reset < proposed)", f"{pa:.3g}"),
            ("(b) trials to the C7 level, proposed-reset, per seed",
             _trials([_censor(r, t) for r, t in zip(reset, tr)])),
            ("(b) Mann-Whitney U, one-sided p (reset < fixed-k4)", f"{pb:.3g}")]
    part_a = None if not (gp_f and gr_f) else ("ok" if pa < ALPHA else "not")
    part_b = None if not math.isfinite(level) else ("ok" if pb < ALPHA else "not")
    claim = _combine("C8", text, rule, nums, {"(a) carried values": part_a,
                                              "(b) smaller state space": part_b})
    if part_a is None:
        claim.note = "(a): no data, no run added an axis" + (
            "; (b): no data" if part_b is None else "")
    return claim


def _too_short(variants, groups) -> str:
    """Why a variant has no rate: how many of its bins are at the full start distribution."""
    parts = []
    for v in variants:
        runs = groups.get(v, [])
        full = [int(r.full.sum()) for r in runs]
        parts.append(f"{v} has {min(full) if full else 0}-{max(full) if full else 0} bins at "
                     f"the full start distribution per run, fewer than the {SMOOTH_BINS} a "
                     "smoothed rate needs (the runs are too short to leave the easy missions)")
    return "; ".join(parts)


def _verdict(n_ok: int, n: int) -> str:
    return "reproduced" if n_ok == n else ("partly" if n_ok else "not")


def all_claims(runs: list[Run]) -> list[Claim]:
    groups = by_variant(runs)
    return [f(groups) for f in (c1, c2, c3, c4, c5, c6, c7, c8)]


def curve_summary(runs: list[Run]) -> dict[str, dict]:
    """Per variant: seeds, best success, final smoothed success/collision, top speed, dims."""
    out = {}
    for v, rs in by_variant(runs).items():
        fin_s = [smoothed(r.success, r.full)[-1] for r in rs]
        fin_c = [smoothed(r.collision, r.full)[-1] for r in rs]
        out[v] = {"seeds": len(rs), "trials": rs[0].trials,
                  "best": _ci([best_success(r) for r in rs]), "final_success": _ci(fin_s),
                  "final_collision": _ci(fin_c),
                  "top_speed": f"{np.mean([max_speed(r) for r in rs]):.2f}",
                  "final_dim": f"{np.mean([r.dim[-1] for r in rs]):.1f}",
                  "wall_s": f"{np.nanmean([r.wall_s for r in rs]):.0f}"}
    return out
