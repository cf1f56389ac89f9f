"""A killed recorder loses at most about 1 s; a full disk stops it cleanly; SIGTERM finishes."""

from __future__ import annotations

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from logs.errors import LogTruncatedError
from logs.info import file_info
from logs.reader import read_messages
from logs.recover import recover

ROOT = Path(__file__).resolve().parents[2]
#: the recorder closes a chunk every 0.8 s (default): "about 1 s" with the writer's lag
MAX_LOSS_S = 1.3


def _start(mode: str, path: Path) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen([sys.executable, "-m", "tests.logs.recording_child", mode,
                             str(path)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert line.startswith("ready"), f"child did not start: {line!r}"
    return proc, int(line.split()[1])


@pytest.mark.parametrize("run", range(3))
def test_sigkill_at_a_random_moment_loses_at_most_about_1_s(tmp_path, run):
    path = tmp_path / "killed.mcap"
    proc, t0 = _start("crash", path)
    time.sleep(random.Random(run).uniform(0.6, 1.6))
    kill_ns = time.monotonic_ns()
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    with pytest.raises(LogTruncatedError, match="logs recover"):
        list(read_messages(path))
    report = recover(path, tmp_path / "fixed.mcap")
    assert not report.complete
    stamps = [m.stamp_ns for m in read_messages(tmp_path / "fixed.mcap", raw=True)]
    last = max(stamps, default=t0)
    loss_s = (kill_ns - last) / 1e9
    assert loss_s <= MAX_LOSS_S, f"lost {loss_s:.2f} s ({report})"
    info = file_info(tmp_path / "fixed.mcap")  # a normal, indexed file
    assert info.messages == len(stamps) == report.messages
    assert len(info.channels) >= (11 if stamps else 0)


def test_sigterm_with_handle_signals_leaves_a_complete_file(tmp_path):
    path = tmp_path / "term.mcap"
    proc, _ = _start("sigterm", path)
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(10) == -signal.SIGTERM  # the default action still ends the process
    info = file_info(path)  # summary present: finished
    assert info.messages > 0


def test_full_disk_stops_recording_with_clear_error_and_caller_keeps_running(tmp_path):
    path = tmp_path / "full.mcap"
    out = subprocess.run([sys.executable, "-m", "tests.logs.recording_child", "fsize",
                          str(path)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["loops"] == 600 and report["accepted_after"] is False
    assert report["error_type"] == "LogWriteError"
    assert "File too large" in report["error"] and "logs recover" in report["error"]
    assert report["lost"] > 0
    fixed = recover(path, tmp_path / "fixed.mcap")
    assert fixed.messages > 0
    assert len(list(read_messages(tmp_path / "fixed.mcap", raw=True))) == fixed.messages
