"""Suite-wide guard: no test leaves a control loop's camera thread running.

A ``ControlLoop`` reads its camera on a thread until :meth:`robot.loop.ControlLoop.shutdown`.
On a fake camera that does not pace itself that thread never blocks, so one left behind
holds the GIL for the rest of the session and every later test slows down (timing-
sensitive ones, such as the CAN link to a simulator process, then fail for no fault of
their own). The guard fails the test that left it, by name.
"""

from __future__ import annotations

import threading
import time

import pytest

from robot.loop import CaptureThread


def _capture_threads() -> set[threading.Thread]:
    return {t for t in threading.enumerate()
            if t.name == CaptureThread.THREAD_NAME and t.is_alive()}


@pytest.fixture(autouse=True)
def _no_capture_thread_left_behind():
    before = _capture_threads()
    yield
    deadline = time.monotonic() + 2.0  # CaptureThread.stop joins for up to 2 s
    while (left := _capture_threads() - before) and time.monotonic() < deadline:
        time.sleep(0.01)
    if left:
        pytest.fail(f"{len(left)} camera capture thread(s) still running after the test: "
                    "call ControlLoop.shutdown() when the loop is done", pytrace=False)
