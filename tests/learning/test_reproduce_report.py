"""The report and its verdicts come from the result files (hand-made records, no training)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from learning.reproduce.claims import all_claims, c1, c7, c8
from learning.reproduce.figures import make_figures
from learning.reproduce.plan import VARIANTS
from learning.reproduce.report import render_report
from learning.reproduce.results import (
    ResultError,
    by_variant,
    load_run,
    load_runs,
    mean_band,
    settled_by_speed,
    smoothed,
    trials_to_level,
)
from learning.reproduce.summary import build_summary, write_summary
from tests.learning.reproduce_fixtures import (
    paper_grid,
    paper_like_sweep,
    record,
    write,
    write_baselines,
)


def _verdicts(out):
    return {c.cid: c.verdict for c in all_claims(load_runs(out))}


def test_report_and_summary_change_when_a_result_file_changes(tmp_path):
    paper_like_sweep(tmp_path)
    before, summary_before = render_report(tmp_path), build_summary(tmp_path)
    path = tmp_path / "runs" / "fixed-k2-s3.json"
    rec = json.loads(path.read_text())
    rec["bins"]["success"] = [min(1.0, s + 0.15) for s in rec["bins"]["success"]]
    rec["evaluation"][0]["success"] = 0.123
    path.write_text(json.dumps(rec))
    after, summary_after = render_report(tmp_path), build_summary(tmp_path)
    assert after != before
    assert "C1" in after
    row = next(r for r in summary_after["evaluation"] if r["policy"] == "fixed-k2"
               and r["keeper_speed"] == 0.0 and r["mode"] == "greedy")
    assert row["success"] == pytest.approx((4 * 0.8 + 0.123) / 5)
    assert summary_after != summary_before


def test_summary_has_the_documented_fields(tmp_path):
    paper_like_sweep(tmp_path, seeds=3)
    (tmp_path / "plan.json").write_text(json.dumps({"profile": {
        "name": "best", "world": {"pocket": True, "keeper": "guard"}}}))
    path = write_summary(tmp_path)
    s = json.loads(path.read_text())
    assert s["schema"] == "soccerbot.reproduce.summary" and s["version"] == 1
    assert s["seeds"] == [0, 1, 2] and s["trials_per_run"] == 6000
    assert s["target_difficulty"] == 1.0 and s["profile"] == "best"
    assert s["world"]["pocket"] is True
    assert set(s["verdicts"]) == {f"C{i}" for i in range(1, 9)}
    policies = {r["policy"] for r in s["evaluation"]}
    assert {"proposed", "fixed-k1", "fixed-k4", "proposed-reset", "speed0-only", "direct",
            "forward", "random", "expert"} <= policies
    for r in s["evaluation"]:
        assert r["mode"] in ("greedy", "epsilon")
        assert 0.0 <= r["ci95"][0] <= r["success"] <= r["ci95"][1] <= 1.0
        assert r["trials"] == 2000 * 3
    assert {r["keeper_speed"] for r in s["evaluation"] if r["policy"] == "direct"} == {0.2, 0.4}
    assert s["premise"]["verdict"] == "holds"
    assert s["deployment"]["verdict"] == "meets"


def test_state_ceiling_sets_the_learned_policies_beside_the_expert_tables(tmp_path):
    paper_like_sweep(tmp_path, seeds=3)
    assert "What the learner's own state holds" not in render_report(tmp_path)  # no tables
    for seed in range(3):
        write_baselines(tmp_path, seed, table=0.9)
    c = build_summary(tmp_path)["state_ceiling"]["speeds"]
    at = c["0.2"]
    # paper_grid: proposed 0.80-0.82 (seed jitter), speed0-only 0.58-0.60, direct 0.40
    assert at["proposed"] == pytest.approx(0.81)
    assert at["expert-table"] == pytest.approx(0.9)
    assert at["expert-table-nohold"] == pytest.approx(1.0)
    assert at["gap"] == pytest.approx(0.9 - 0.81)
    assert set(c) == {"0.0", "0.2", "0.4"}
    report = render_report(tmp_path)
    assert "What the learner's own state holds" in report and "+9.0" in report


def test_premise_does_not_hold_when_speed0_only_is_as_good(tmp_path):
    paper_like_sweep(tmp_path, seeds=3)
    for seed in range(3):
        p = tmp_path / "runs" / f"speed0-only-s{seed}.json"
        rec = json.loads(p.read_text())
        rec["evaluation"] = paper_grid(0.9)
        p.write_text(json.dumps(rec))
    prem = build_summary(tmp_path)["premise"]
    assert prem["verdict"] == "does not hold"
    assert prem["speeds"]["0.2"]["vs speed0-only"]["mean"] < 0


def test_verdict_flips_when_the_curves_say_otherwise(tmp_path):
    paper_like_sweep(tmp_path)
    assert _verdicts(tmp_path)["C1"] == "reproduced"
    # k = 1 now peaks at 30 %: "about 80 % whatever k" no longer holds
    for seed in range(5):
        p = tmp_path / "runs" / f"fixed-k1-s{seed}.json"
        rec = json.loads(p.read_text())
        rec["bins"]["success"] = [0.3 * s for s in rec["bins"]["success"]]
        p.write_text(json.dumps(rec))
    assert _verdicts(tmp_path)["C1"] == "not"


def test_paper_shaped_records_reproduce_the_claims(tmp_path):
    paper_like_sweep(tmp_path)
    assert set(_verdicts(tmp_path).values()) == {"reproduced"}


def test_collisions_above_success_break_c4_and_c6(tmp_path):
    paper_like_sweep(tmp_path)
    for k in range(1, 5):
        for seed in range(5):
            p = tmp_path / "runs" / f"fixed-k{k}-s{seed}.json"
            rec = json.loads(p.read_text())
            rec["bins"]["collision"] = [0.02] * len(rec["bins"]["collision"])
            if k == 4:
                rec["bins"]["collision"] = [0.9] * len(rec["bins"]["collision"])
            p.write_text(json.dumps(rec))
    v = _verdicts(tmp_path)
    assert v["C6"] == "not"
    # pooled over k, the bins' collisions (24 %) stay below success (50 %); the direct
    # measurement still shows the paper's crossing
    assert v["C4"] == "partly"


def test_c7_not_reproduced_when_proposed_is_slower(tmp_path):
    paper_like_sweep(tmp_path)
    groups = by_variant(load_runs(tmp_path))
    slow = []
    for r in groups["proposed"]:
        r.success = np.concatenate([np.zeros(40), r.success[:20] * 0.5])
        slow.append(r)
    groups["proposed"] = slow
    claim = c7(groups)
    assert claim.verdict in ("partly", "not")
    assert any("Mann-Whitney" in k for k, _ in claim.numbers)


def test_c8_part_a_has_no_data_without_an_added_axis(tmp_path):
    paper_like_sweep(tmp_path)
    groups = by_variant(load_runs(tmp_path))
    for v in ("proposed", "proposed-reset"):
        for r in groups[v]:
            r.changes = [c for c in r.changes if not c["reason"].endswith("axis")]
    claim = c8(groups)
    assert "(a): no data" in claim.note
    assert claim.verdict != "reproduced"


def test_missing_variant_is_no_data(tmp_path):
    paper_like_sweep(tmp_path, seeds=2)
    groups = by_variant(load_runs(tmp_path))
    del groups["fixed-k3"]
    claim = c1(groups)
    assert claim.verdict == "no data" and "fixed-k3 not run" in claim.note


def test_every_verdict_on_empty_data_is_no_data(tmp_path):
    """Runs that never left the easy missions (the --quick sweep): no claim has data."""
    for v in VARIANTS:
        for seed in range(2):
            write(tmp_path, record(v, seed, [0.1, 0.2, 0.3], difficulty=[0.0, 0.1, 0.2],
                                   evaluation=paper_grid()))
    runs = load_runs(tmp_path)
    assert {c.cid: c.verdict for c in all_claims(runs)} == {
        f"C{i}": "no data" for i in range(1, 9)}
    summary = build_summary(tmp_path)
    assert summary["premise"]["verdict"] == "no data"
    assert summary["deployment"]["verdict"] == "no data"
    assert summary["evaluation"] == []


def test_c1_says_too_few_bins_not_a_missing_variant(tmp_path):
    for k in range(1, 5):
        write(tmp_path, record(f"fixed-k{k}", 0, [0.5] * 8, difficulty=[0.5] * 5 + [1.0] * 3))
    claim = c1(by_variant(load_runs(tmp_path)))
    assert claim.verdict == "no data"
    assert "3-3 bins at the full start distribution" in claim.note
    assert "not run" not in claim.note


def test_c7_top_speed_zero_is_no_performance(tmp_path):
    """Both schedules stuck at speed 0 and the proposed one far below k = 4: 0.00 >= 0.00 vmax
    must not count as "almost the same performance"."""
    for seed in range(3):
        write(tmp_path, record("fixed-k4", seed, [0.8] * 30))
        write(tmp_path, record("proposed", seed, [0.3] * 30))
    claim = c7(by_variant(load_runs(tmp_path)))
    assert claim.verdict == "not"


def test_bad_result_file_gives_a_clear_error(tmp_path):
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "x.json").write_text(json.dumps({"schema": "other"}))
    with pytest.raises(ResultError, match="not a soccerbot.reproduce.run"):
        load_runs(tmp_path)
    with pytest.raises(ResultError, match="no run records"):
        load_runs(tmp_path / "empty")


def test_smoothed_ignores_windows_with_easy_missions():
    s = smoothed(np.array([1, 1, 1, 0.0, 0, 0, 0, 0]),
                 np.array([False, True, True, True, True, True, True, True]), window=3)
    assert np.isnan(s[:3]).all()
    assert s[3] == pytest.approx(2 / 3)
    assert s[-1] == 0.0


def test_trials_to_level_censors_runs_that_never_reach_it(tmp_path):
    rec = record("fixed-k1", 0, [0.0] * 10 + [0.9] * 10)
    run = load_run(write(tmp_path, rec))
    assert trials_to_level(run, 0.85) == 1500  # 5-bin mean reaches it at the 15th bin
    assert trials_to_level(run, 0.95) == run.trials + 100


def test_settled_rates_use_the_last_bins_at_each_speed(tmp_path):
    speed = [0.0] * 6 + [0.05] + [0.1] * 6
    succ = [0.2] * 6 + [0.5] + [0.6] * 6
    run = load_run(write(tmp_path, record("fixed-k1", 0, succ, speed=speed)))
    st = settled_by_speed(run)
    assert set(st) == {0.0, 0.1}  # the straddling bin (0.05) is left out
    assert st[0.1][0] == pytest.approx(0.6)


def test_mean_band_contains_the_mean_and_narrows_with_agreement():
    m, lo, hi = mean_band([np.array([0.1, 0.5]), np.array([0.3, 0.5])])
    assert np.all(lo <= m) and np.all(m <= hi)
    assert hi[1] - lo[1] == pytest.approx(0.0)
    assert hi[0] - lo[0] > 0


def test_figures_are_written_for_every_variant(tmp_path):
    paper_like_sweep(tmp_path, seeds=2)
    paths = make_figures(load_runs(tmp_path), tmp_path)
    names = {p.name for p in paths}
    assert {"fig4_fixed_k1.png", "fig7_fixed_k4.png", "fig8_proposed.png",
            "c8_q_reset.png", "speed_evaluation.png"} <= names
    assert all(p.stat().st_size > 5000 for p in paths)


def test_closedloop_gap_is_reported(tmp_path):
    paper_like_sweep(tmp_path, seeds=2)
    cl = tmp_path / "closedloop"
    cl.mkdir()
    rec = {"schema": "soccerbot.closedloop", "policy": "p.npz", "trials_per_speed": 10,
           "wall_s": 3.0, "settings": {"resolution": "160x120"},
           "speeds": [{"speed": 0.0,
                       "pybullet": {"success": 0.1, "collision": 0.0, "outcomes": {"goal": 1}},
                       "fastsim": {"success": 0.5, "collision": 0.0, "outcomes": {"goal": 5}}}]}
    (cl / "eval.json").write_text(json.dumps(rec))
    text = render_report(tmp_path)
    assert "differs from the fast simulator's by -40.0 points" in text
    rec["speeds"][0]["pybullet"]["success"] = 0.45
    (cl / "eval.json").write_text(json.dumps(rec))
    assert "within 15 points" in render_report(tmp_path)
