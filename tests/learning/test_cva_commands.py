"""`soccerbot collect` and `soccerbot identify` end to end on a few short trials."""

from __future__ import annotations

import json

import numpy as np

from learning.local_model import LocalPredictiveModel
from robot.cli import main
from robot.commands.identify import load_mcap, load_npz


def test_collect_then_identify_from_mcap_and_npz(tmp_path):
    log, npz = tmp_path / "c.mcap", tmp_path / "c.npz"
    assert main(["collect", "--trials", "6", "--keeper-speed", "1.0", "--out", str(log),
                 "--npz", str(npz), "--batch", "3"]) == 0
    u_m, f_m = load_mcap(log)
    u_n, f_n = load_npz(npz)
    assert len(u_m) == 6 and all(np.array_equal(a, b) for a, b in zip(f_m, f_n))
    assert all(np.array_equal(a, b) for a, b in zip(u_m, u_n))
    assert all(u[0].tolist() == [0.0, 0.0] for u in u_m)  # aligned: nothing before the start
    out = tmp_path / "model"
    assert main(["identify", str(log), "--out", str(out), "--lag", "3",
                 "--min-segment", "10"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert set(report["objects"]) == {"keeper", "ball", "goal"}
    for obj, r in report["objects"].items():
        assert r["order"] == LocalPredictiveModel.load(out).order(obj)
        assert all(v is None or np.isfinite(v) for v in r["nrmse_k_step"].values())
        assert (out / f"aic_{obj}.png").stat().st_size > 0
        assert (out / f"cancorr_{obj}.png").stat().st_size > 0


def test_identify_bad_npz_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    np.savez(bad, features_0=np.zeros((50, 20)))
    assert main(["identify", str(bad), "--out", str(tmp_path / "m")]) == 2
    assert "actions_0" in capsys.readouterr().err
