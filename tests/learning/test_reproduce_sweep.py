"""A tiny sweep end to end (real identification and training, tiny trial counts), the
executors' plumbing, and the plan's bad input."""

from __future__ import annotations

import io

import pytest

from learning.profile import Profile
from learning.reproduce.adapter import identify_seed
from learning.reproduce.executors import LocalExecutor, SweepError, make_executor
from learning.reproduce.plan import SweepPlan, make_plan
from learning.reproduce.sweep import Progress, run_sweep
from tests.learning.reproduce_fixtures import check_sweep_output, tiny_plan, tiny_profile
from tests.processes import gone


def test_tiny_sweep_end_to_end_in_a_process_pool(tmp_path):
    plan = tiny_plan()
    log = io.StringIO()
    summary = run_sweep(plan, tmp_path, LocalExecutor(workers=2), stream=log)
    assert summary["runs"] == 2
    check_sweep_output(tmp_path, plan)
    lines = log.getvalue().strip().splitlines()
    assert lines and "runs 2/2" in lines[-1] and "200/200" in lines[-1]


def test_resume_keeps_finished_runs(tmp_path):
    plan = tiny_plan(("fixed-k1",))
    run_sweep(plan, tmp_path, LocalExecutor(workers=0), stream=None, report=False)
    path = tmp_path / "runs" / "fixed-k1-s0.json"
    stamp = path.stat().st_mtime_ns
    summary = run_sweep(plan, tmp_path, LocalExecutor(workers=0), stream=None, resume=True,
                        report=False)
    assert summary["runs"] == 0 and path.stat().st_mtime_ns == stamp


def test_resume_recomputes_missing_baselines_on_the_seeds_saved_model(tmp_path):
    """A resumed sweep whose only missing files are a seed's baselines builds the expert's
    table on that seed's saved model, leaves the runs alone, and keeps the earlier pass's
    wall time beside its own."""
    import dataclasses
    import json

    plan = dataclasses.replace(tiny_plan(("fixed-k1",)), baselines=("forward", "expert-table"))
    run_sweep(plan, tmp_path, LocalExecutor(workers=0), stream=None, report=False)
    base = tmp_path / "baselines" / "baselines-s0.json"
    first = json.loads(base.read_text())
    assert set(first["evaluation"]) == {"forward", "expert-table"}
    run = tmp_path / "runs" / "fixed-k1-s0.json"
    stamp = run.stat().st_mtime_ns
    base.unlink()
    summary = run_sweep(plan, tmp_path, LocalExecutor(workers=0), stream=None, resume=True)
    assert summary["runs"] == 0 and run.stat().st_mtime_ns == stamp
    again = json.loads(base.read_text())
    assert again["evaluation"] == first["evaluation"]  # the same model, the same figures
    sweep = json.loads((tmp_path / "sweep.json").read_text())
    assert [p["runs"] for p in sweep["earlier"]] == [1]
    assert "resumed: 1 earlier pass(es) ran 1 of the runs" in (tmp_path / "REPORT.md").read_text()


def _boom(x):
    raise RuntimeError(f"bad {x}")


def _square(x, progress=None):
    if progress is not None:
        progress(f"r{x}", 100 * x)
    return x * x


def test_local_pool_returns_results_in_order_with_progress():
    seen = []
    res = LocalExecutor(workers=2).run([(f"t{i}", _square, (i,)) for i in range(5)],
                                       on_progress=lambda rid, t: seen.append((rid, t)))
    assert res == [0, 1, 4, 9, 16]
    assert sorted(seen) == [(f"r{i}", 100 * i) for i in range(5)]


def test_failed_task_names_itself():
    with pytest.raises(SweepError, match="task t1 failed"):
        LocalExecutor(workers=1).run([("t1", _boom, (3,))])


def test_progress_line_counts_trials_and_runs():
    p = Progress(1000, 2, stream=None)
    p.update("a", 300)
    p.update("a", 200)  # out-of-order report does not go backwards
    p.run_done("b", 500)
    line = p.line()
    assert "800/1,000" in line and "runs 1/2" in line


@pytest.mark.parametrize("kwargs, msg", [
    ({"seeds": ()}, "at least one seed"),
    ({"seeds": (1, 1)}, "distinct"),
    ({"seeds": (0,), "variants": ("fixed-k9",)}, "unknown variant"),
])
def test_bad_plan_is_a_clear_error(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        SweepPlan(trials=200, profile={}, **kwargs)


def test_bad_executor_and_sizes_are_clear_errors():
    with pytest.raises(ValueError, match="unknown executor"):
        make_executor("slurm")
    with pytest.raises(ValueError, match="--address is for --executor ray"):
        make_executor("local", address="x:1")
    with pytest.raises(ValueError, match="--seeds"):
        make_plan(Profile.load("best"), 0)
    with pytest.raises(ValueError, match="at least 100 trials"):
        make_plan(Profile.load("best"), 1, trials=50).runs()


def test_each_seed_identifies_its_own_model():
    """Seeds 0 and 1 explore differently and so identify different models (and the same seed
    the same model again)."""
    prof = tiny_profile().to_dict()
    a, b, a2 = identify_seed(0, prof), identify_seed(1, prof), identify_seed(0, prof)
    assert a["fingerprint"] != b["fingerprint"]
    assert a["fingerprint"] == a2["fingerprint"]


def test_quick_plan_is_small_and_uses_the_profile():
    plan = make_plan(Profile.load("best"), 5, quick=True)
    assert plan.seeds == (0, 1) and plan.trials == 300
    assert plan.profile["name"] == "best" and plan.profile["identify"]["trials"] < 2000
    full = make_plan(Profile.load("best"), 5)
    assert full.trials == 80_000 and len(full.evaluation.speeds) == 11
    assert full.evaluation.trials == 2000
    assert {s.variant for s in full.runs()} >= {"speed0-only", "direct-0.2", "direct-0.4"}


_KILLED_DRIVER = """
import os, sys, time
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from learning.reproduce.executors import exit_with_parent

if __name__ == "__main__":
    pool = ProcessPoolExecutor(2, mp_context=mp.get_context("spawn"),
                               initializer=exit_with_parent, initargs=(os.getpid(),))
    futures = [pool.submit(time.sleep, 120) for _ in range(2)]
    while len(pool._processes) < 2:  # both workers started and busy
        time.sleep(0.05)
    time.sleep(0.5)
    print(" ".join(str(p) for p in pool._processes), flush=True)
    time.sleep(120)
"""


def test_pool_workers_busy_with_a_task_exit_when_their_driver_is_killed(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    script = tmp_path / "driver.py"
    script.write_text(_KILLED_DRIVER)
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True,
                            cwd=root, env={**os.environ, "PYTHONPATH": str(root)})
    try:
        workers = [int(p) for p in proc.stdout.readline().split()]
        assert len(workers) == 2 and not any(gone(p) for p in workers)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        end = time.monotonic() + 15
        while not all(gone(p) for p in workers) and time.monotonic() < end:
            time.sleep(0.1)
        assert all(gone(p) for p in workers), "a worker outlived its killed driver"
    finally:
        proc.kill()
        proc.wait()
