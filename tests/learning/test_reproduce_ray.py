"""The sweep on a local Ray instance: each run a Ray task, results gathered as locally."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from learning.reproduce.executors import RayExecutor
from learning.reproduce.results import load_runs
from learning.reproduce.sweep import run_sweep

ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'soccerbot[ray]')")

from tests.learning.reproduce_fixtures import check_sweep_output, tiny_plan  # noqa: E402


@pytest.fixture
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_tiny_sweep_on_local_ray(local_ray, tmp_path):
    plan = tiny_plan(("fixed-k1", "proposed-reset"))
    log = io.StringIO()
    ex = RayExecutor()
    summary = run_sweep(plan, tmp_path, ex, stream=log)
    assert summary["executor"] == "ray" and summary["runs"] == 2
    check_sweep_output(tmp_path, plan)
    assert "runs 2/2" in log.getvalue().strip().splitlines()[-1]
    # the instance was started by the test, not by the executor: it stays up
    ex.shutdown()
    assert ray.is_initialized()
    assert len(load_runs(tmp_path)) == 2


def test_cluster_executor_ships_this_checkout():
    from learning.reproduce.executors import make_executor

    ex = make_executor("ray", address="head:6379")
    assert ex.address == "head:6379"
    assert (Path(ex.runtime_env["working_dir"]) / "learning" / "reproduce").is_dir()
    assert ".venv" in ex.runtime_env["excludes"]
