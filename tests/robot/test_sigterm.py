"""SIGTERM to a running ``soccerbot run`` (a subprocess, wall clock, fake devices): the motors
stop, the drive is deactivated, the recording is finished, and it exits with 0."""

from __future__ import annotations

import signal
import time

from logs import read_messages
from tests.robot.run_child import FAKE_WALL, RunChild


def test_sigterm_stops_motors_finishes_recording_and_exits_0(tmp_path):
    cfg = tmp_path / "fake.toml"
    cfg.write_text(FAKE_WALL)
    log = tmp_path / "run.mcap"
    child = RunChild("--config", str(cfg), "--record", str(log))
    child.wait_running()
    time.sleep(1.0)  # let it move
    code = child.signal(signal.SIGTERM)
    out = child.output
    assert code == 0, out
    assert "stopped by: SIGTERM" in out and "recording finished" in out, out
    commands = [m.value for m in read_messages(log, topics="/drive/command")]
    timing = [m.value for m in read_messages(log, topics="/loop/timing")]
    moving = [c for c in commands if any(abs(w["speed_mps"]) > 0 for w in c["modules"])]
    assert moving, "the robot never moved before the signal"
    assert all(w["speed_mps"] == 0 for w in commands[-1]["modules"])
    # The cycle after the signal already commanded the stop (within one cycle).
    assert "shutdown" in timing[-1]["stop_reasons"]
