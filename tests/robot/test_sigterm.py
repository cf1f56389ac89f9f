"""SIGTERM to a running ``soccerbot run`` (a subprocess, wall clock, fake devices): the motors
stop, the drive is deactivated, the recording is finished, and it exits with 0."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from logs import read_messages

ROOT = Path(__file__).resolve().parents[2]

CONFIG = """
[run]
clock = "wall"
[safety]
auto_arm = true
[drive]
backend = "fake"
[camera]
backend = "fake"
paced = true
"""


def test_sigterm_stops_motors_finishes_recording_and_exits_0(tmp_path):
    cfg = tmp_path / "fake.toml"
    cfg.write_text(CONFIG)
    log = tmp_path / "run.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "robot", "run", "--config", str(cfg),
                             "--record", str(log)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        end = time.monotonic() + 30
        while not any("loop running" in x for x in lines) and time.monotonic() < end:
            assert proc.poll() is None, "".join(lines)
            time.sleep(0.05)
        time.sleep(1.0)  # let it move
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(5)
    out = "".join(lines)
    assert code == 0, out
    assert "stopped by: SIGTERM" in out and "recording finished" in out, out
    commands = [m.value for m in read_messages(log, topics="/drive/command")]
    timing = [m.value for m in read_messages(log, topics="/loop/timing")]
    moving = [c for c in commands if any(abs(w["speed_mps"]) > 0 for w in c["modules"])]
    assert moving, "the robot never moved before the signal"
    assert all(w["speed_mps"] == 0 for w in commands[-1]["modules"])
    # The cycle after the signal already commanded the stop (within one cycle).
    assert "shutdown" in timing[-1]["stop_reasons"]
