"""Seeded runs of both learner set-ups give the recorded figures, bit for bit
(``tests/learning/seeded_runs.py`` says what is recorded and how to rewrite the record when
a change is meant to move them)."""

from __future__ import annotations

import json

import pytest

from tests.learning.seeded_runs import RECORD, SETUPS, compute, rollout


@pytest.fixture(scope="module")
def record() -> dict:
    return json.loads(RECORD.read_text())


@pytest.mark.parametrize("name", sorted(SETUPS))
def test_seeded_run_gives_the_recorded_tables_bins_and_evaluations(name, record):
    got = compute(name)
    want = record[name]
    for key in ("model", "thresholds", "steps", "bins", "changes", "lem_changes", "q",
                "keeper_dim", "evaluations", "baselines"):
        assert json.loads(json.dumps(got[key])) == want[key], key


@pytest.mark.parametrize("world", ["pocket-guard", "flat-box"])
def test_seeded_fast_simulator_rollout_gives_the_recorded_features_and_poses(world, record):
    shape, keeper = world.split("-")
    assert rollout(shape == "pocket", keeper) == record["fastsim"][world]
