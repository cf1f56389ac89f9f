"""``soccerbot run`` as a child process on fake devices and the wall clock, for the tests that
signal or kill it."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: wall clock, fake drive and paced fake camera, armed at once; no floor measurement
FAKE_WALL = """
[run]
clock = "wall"
floor_s = 0
[safety]
auto_arm = true
[drive]
backend = "fake"
[camera]
backend = "fake"
paced = true
"""


class RunChild:
    """``python -m robot run ARGS`` with its output collected on a thread."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "robot", "run", *args], cwd=ROOT,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
        self.lines: list[str] = []
        self._reader = threading.Thread(target=lambda: self.lines.extend(self.proc.stdout),
                                        daemon=True)
        self._reader.start()

    def wait_running(self, timeout_s: float = 30.0) -> None:
        """Until the loop says it runs (fails if the child exits first)."""
        end = time.monotonic() + timeout_s
        while not any("loop running" in x for x in self.lines) and time.monotonic() < end:
            assert self.proc.poll() is None, self.output
            time.sleep(0.05)

    def signal(self, sig: int, timeout_s: float = 20.0) -> int:
        """Send ``sig``, wait for the exit; returns the exit code (kills it if it hangs)."""
        try:
            self.proc.send_signal(sig)
            return self.proc.wait(timeout=timeout_s)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            self._reader.join(5)

    @property
    def output(self) -> str:
        return "".join(self.lines)
