"""The main job end to end, at a tiny size: every stage runs and says where its files went."""

import json

from logs import read_messages
from robot.cli import main


def test_demo_runs_every_stage_and_writes_its_files(tmp_path, capsys):
    out = tmp_path / "demo"
    code = main(["demo", "--out", str(out), "--trials", "300", "--loop-trials", "1"])
    assert code == 0
    text = capsys.readouterr().out
    summary = json.loads((out / "demo_summary.json").read_text())
    for key in ("model", "train_result", "policy", "mcap"):
        assert str(summary["files"][key]) in text
    assert (out / "model" / "quantiser.npz").is_file()
    assert (out / "train" / "policy.npz").is_file()
    assert summary["closed_loop"]["trials"] == 1
    assert summary["orders"] == {"ball": 4, "goal": 2, "keeper": 4}
    topics = {m.topic for m in read_messages(out / "demo.mcap", topics=["/trial/event"])}
    assert topics == {"/trial/event"}
