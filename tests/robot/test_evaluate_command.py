"""``soccerbot evaluate``: argument checks and policy resolution (the closed loop itself is
exercised by running the command; a trial takes seconds of pybullet time)."""

from __future__ import annotations

import json

import pytest

from robot.cli import main
from robot.commands.evaluate import _merge, _row, resolve_policy


def test_sweep_folder_resolves_to_the_proposed_policy_and_its_record(tmp_path):
    (tmp_path / "policies").mkdir()
    (tmp_path / "runs").mkdir()
    (tmp_path / "policies" / "proposed-s0.npz").write_bytes(b"x")
    (tmp_path / "runs" / "proposed-s0.json").write_text(
        json.dumps({"run_id": "proposed-s0", "target_difficulty": 0.25}))
    for arg in (tmp_path, tmp_path / "runs" / "proposed-s0.json",
                tmp_path / "policies" / "proposed-s0.npz"):
        path, rec = resolve_policy(str(arg))
        assert path == tmp_path / "policies" / "proposed-s0.npz"
        assert rec["target_difficulty"] == 0.25


def test_folder_without_a_policy_is_a_clear_error(tmp_path, capsys):
    assert main(["evaluate", "--policy", str(tmp_path), "--out", str(tmp_path)]) == 2
    assert "neither policy.npz nor policies/proposed-s0.npz" in capsys.readouterr().err


def test_missing_policy_file_is_a_clear_error(tmp_path, capsys):
    code = main(["evaluate", "--policy", str(tmp_path / "nope.npz"), "--out", str(tmp_path),
                 "--workers", "1"])
    assert code == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("flag, value, msg", [
    ("--speeds", "0,fast", "comma-separated numbers"),
    ("--speeds", "0,1.5", "fractions of vmax"),
    ("--resolution", "big", "WxH"),
    ("--trials", "0", "--trials must be >= 1"),
])
def test_bad_arguments_are_clear_errors(tmp_path, capsys, flag, value, msg):
    code = main(["evaluate", "--policy", str(tmp_path), "--out", str(tmp_path), flag, value])
    assert code == 2
    assert msg in capsys.readouterr().err


def test_tallies_merge_into_rates():
    part = {"trials": 2, "goals": 1, "collided": 1, "outcomes": {"goal": 1, "timeout": 1},
            "length_s": 40.0, "frames": 400, "code_mismatch": 40,
            "vis_mismatch": {"ball": 4, "goal": 0, "robot": 0},
            "abs_err": {"ball": 2.0, "goal": 1.0, "robot": 0.0},
            "err_frames": {"ball": 100, "goal": 100, "robot": 0}}
    row = _row(0.0, _merge([part, part]), {"success": 0.5})
    assert row["pybullet"]["success"] == 0.5 and row["pybullet"]["trials"] == 4
    assert row["pybullet"]["outcomes"] == {"goal": 2, "timeout": 2}
    assert row["state_code_mismatch"] == pytest.approx(0.1)
    assert row["feature_error"]["ball"]["mean_abs_error"] == pytest.approx(0.02)
