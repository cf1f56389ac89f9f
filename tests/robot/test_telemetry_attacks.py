"""The MAVLink link under bad input and simple attacks, on loopback against the running link.

Each test sends what an outside sender could send (junk, forged, unsigned, replayed and
out-of-range frames) and then checks that the real ground station is still answered at once.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from hal.errors import ConfigError
from hal.fake import FakeCamera, FakeDrive
from robot.loop import ControlLoop, LoopConfig
from robot.mavlink_wire import TICKS_PER_S, signing_timestamp_now, state_path_for
from robot.rule_controllers import FORWARD, ConstantController
from robot.safety import SafetyMonitor
from robot.telemetry import MavlinkLink, TelemetryConfig
from robot.testing import ACCEPTED, DENIED, PASS, Gcs, start_link, wait_until
from robot.timing import WallClock


@pytest.fixture
def gcs(link):
    g = Gcs(link.port, PASS)
    g.heartbeat()  # the station the robot answers from now on
    assert g.wait_for("HEARTBEAT") is not None
    yield g
    g.close()


def bad_crc(frame: bytes) -> bytes:
    """``frame`` with one CRC byte changed."""
    i = len(frame) - 13 - 2 if frame[2] & 1 else len(frame) - 2
    return frame[:i] + bytes([frame[i] ^ 0x5A]) + frame[i + 1:]


JUNK = {
    "empty": b"",
    "fd ff 01": b"\xfd\xff\x01",
    "random": bytes(np.random.default_rng(1).integers(0, 256, 300, dtype=np.uint8)),
    "start bytes": b"\xfd" * 40 + b"\xfe" * 20,
}


@pytest.mark.parametrize("name", [*JUNK, "bad crc", "truncated"])
def test_signed_command_after_a_junk_datagram_is_answered_at_once(link, gcs, name):
    junk = JUNK.get(name)
    if junk is None:
        frame = gcs.packed_command(1.0)
        junk = bad_crc(frame) if name == "bad crc" else frame[:-5]
    for arm in (True, False, True):
        gcs.send_raw(junk)
        gcs.arm(arm)
        ack = gcs.ack(timeout=1.0)
        assert ack is not None and ack.result == ACCEPTED, name
        assert link.safety.armed == arm
    assert link.rejected["malformed"] == 3 and link.datagrams == 7


def test_junk_before_a_signed_command_in_one_datagram_costs_only_itself(link, gcs):
    rng = np.random.default_rng(2)
    for n in (1, 3, 20, 200):
        junk = bytes(rng.integers(0, 256, n, dtype=np.uint8))
        gcs.send_raw(junk + b"\xfd\x09" + gcs.packed_command(1.0))
        ack = gcs.ack(timeout=1.0)
        assert ack is not None and ack.result == ACCEPTED, n
        gcs.arm(False)
        assert gcs.ack(timeout=1.0).result == ACCEPTED
    assert link.rejected["malformed"] == 4


@pytest.mark.parametrize("param1, param2", [
    (math.nan, 0.0), (1.0, math.nan), (0.0, math.inf), (-math.inf, 0.0), (0.5, 0.0), (2.0, 0.0)])
def test_bad_command_parameter_is_denied_counted_and_the_link_stays_up(link, gcs, param1,
                                                                      param2):
    gcs.arm(True)
    assert gcs.ack().result == ACCEPTED
    gcs.command(param1, param2)
    ack = gcs.ack(timeout=1.0)
    assert ack is not None and ack.result == DENIED
    assert link.safety.armed  # changed nothing
    assert link.rejected["bad_param"] == 1 and link.alive and link.faults == 0
    gcs.received.clear()
    assert gcs.wait_for("HEARTBEAT", timeout=1.0) is not None  # still beating
    gcs.arm(False)
    assert gcs.ack().result == ACCEPTED and not link.safety.armed


def forged(gcs: Gcs, stamp: int, signed: bool = True) -> bytes:
    """A frame with the real station's ids and link id, the timestamp ``stamp`` and a
    signature made without the key (or no signature at all)."""
    other = Gcs(gcs.addr[1], "not-the-key" if signed else None, link_id=1, timestamp=stamp)
    try:
        return other.packed_command(1.0)
    finally:
        other.close()


def test_forged_frame_cannot_block_the_real_stations_commands(link, gcs):
    gcs.arm(True)
    assert gcs.ack().result == ACCEPTED
    gcs.send_raw(forged(gcs, (1 << 48) - 2))  # the largest timestamp there is
    gcs.send_raw(forged(gcs, (1 << 48) - 2, signed=False))
    assert gcs.ack(timeout=0.5) is None  # forged frames get no answer
    gcs.arm(False)
    assert gcs.ack().result == ACCEPTED and not link.safety.armed
    gcs.arm(False, force=True)
    assert gcs.ack().result == ACCEPTED and link.safety.estop_latched
    assert link.rejected["bad_signature"] == 1 and link.rejected["unsigned"] == 1


@pytest.mark.parametrize("passphrase", [None, "not-the-key"])
def test_unauthenticated_sender_gets_nothing_back(link, gcs, passphrase):
    stranger = Gcs(link.port, passphrase)
    try:
        stranger.heartbeat()
        stranger.arm(True)
        stranger.mav.param_request_list_send(1, 1)
        assert stranger.poll(1.0) == []  # five heartbeat periods: not a single datagram
        assert not link.safety.armed
        cause = "unsigned" if passphrase is None else "bad_signature"
        assert link.rejected[cause] == 3
        assert link.peer == ("127.0.0.1", gcs.port)
        gcs.received.clear()
        assert gcs.wait_for("HEARTBEAT", timeout=1.0) is not None
    finally:
        stranger.close()


def test_replay_after_a_restart_is_refused(key, tmp_path):
    first = start_link(key)
    g = Gcs(first.port, PASS)
    g.arm(True)
    assert g.ack().result == ACCEPTED
    captured = g.sent[-1]
    g.arm(False)
    assert g.ack().result == ACCEPTED
    first.close()
    g.close()
    second = start_link(key)  # the next run: same key, same state file
    attacker = Gcs(second.port, None)
    try:
        attacker.send_raw(captured)  # within the minute a new stream would be allowed
        assert attacker.ack(timeout=0.5) is None and not second.safety.armed
        assert second.rejected["old_timestamp"] == 1
        real = Gcs(second.port, PASS)  # the real station, its clock moving on
        real.arm(True)
        assert real.ack().result == ACCEPTED and second.safety.armed
        real.close()
    finally:
        attacker.close()
        second.close()


def test_new_stream_more_than_a_minute_behind_is_refused(link):
    now = signing_timestamp_now()
    late = Gcs(link.port, PASS, link_id=3, timestamp=now - 61 * TICKS_PER_S)
    recent = Gcs(link.port, PASS, link_id=4, timestamp=now - 30 * TICKS_PER_S)
    try:
        late.arm(True)
        assert late.ack(timeout=0.5) is None and not link.safety.armed
        assert link.rejected["old_timestamp"] == 1
        recent.arm(True)
        assert recent.ack().result == ACCEPTED and link.safety.armed
    finally:
        late.close()
        recent.close()


def test_own_timestamp_follows_the_wall_clock_and_state_is_kept_beside_the_key(key, gcs, link):
    t0 = signing_timestamp_now()
    gcs.received.clear()
    hb = gcs.wait_for("HEARTBEAT")
    stamp = int.from_bytes(hb.get_msgbuf()[-12:-6], "little")
    assert abs(stamp - t0) < 2 * TICKS_PER_S
    gcs.arm(True)
    assert gcs.ack().result == ACCEPTED
    doc = json.loads(state_path_for(key).read_text())  # stored before the arm took effect
    assert [s[:3] for s in doc["streams"]] == [[1, 255, 190]]
    assert doc["streams"][0][3] == int.from_bytes(gcs.sent[-1][-12:-6], "little")
    assert doc["timestamp"] >= doc["streams"][0][3]
    assert not [p for p in os.listdir(key.parent) if p.endswith(".tmp")]
    assert os.stat(state_path_for(key)).st_mode & 0o077 == 0


def test_wall_clock_ahead_of_the_stored_state_starts_from_the_wall_clock(key):
    base = signing_timestamp_now()
    state_path_for(key).write_text(json.dumps(
        {"version": 1, "timestamp": base - 5 * TICKS_PER_S, "streams": []}))
    ln = MavlinkLink(TelemetryConfig(enabled=True, key_file=str(key)), SafetyMonitor(),
                     time.monotonic_ns)
    assert abs(ln.signing.timestamp - base) < 2 * TICKS_PER_S
    later = (base + 3600 * TICKS_PER_S) / TICKS_PER_S + 1420070400  # the clock an hour on
    ln = MavlinkLink(TelemetryConfig(enabled=True, key_file=str(key)), SafetyMonitor(),
                     time.monotonic_ns, wall=lambda: later)
    assert abs(ln.signing.timestamp - (base + 3600 * TICKS_PER_S)) < 2 * TICKS_PER_S


def test_corrupt_state_file_is_a_one_line_error(key):
    state_path_for(key).write_text("{not json")
    with pytest.raises(ConfigError, match="corrupt") as err:
        MavlinkLink(TelemetryConfig(enabled=True, key_file=str(key)), SafetyMonitor(),
                    time.monotonic_ns)
    assert "\n" not in str(err.value)


def test_rejection_counters_reach_the_ground_station(link, gcs):
    gcs.send_raw(b"\xfd\xff\x01")
    gcs.send_raw(forged(gcs, signing_timestamp_now(), signed=False))
    gcs.send_raw(forged(gcs, signing_timestamp_now()))
    gcs.command(math.nan)
    gcs.arm(True)
    assert gcs.ack(timeout=1.0).result == DENIED  # the NaN
    assert gcs.ack(timeout=1.0).result == ACCEPTED
    gcs.send_raw(gcs.sent[-1])  # replayed
    # The counters go out about once a second; a report sent before the link has handled
    # every datagram above shows less, so wait for the one that has them all (or time out).
    want = {"rej_malfor": 1, "rej_unsign": 1, "rej_badsig": 1, "rej_param": 1, "rej_oldts": 1}
    for name, n in want.items():
        m = gcs.wait_for("NAMED_VALUE_INT", lambda m, name=name, n=n: m.name == name
                         and m.value >= n, timeout=5.0)
        assert m is not None and m.value == n, name
    status = gcs.wait_for("SYS_STATUS", lambda m: m.errors_comm >= 5, timeout=5.0)
    assert status is not None and status.errors_comm == 5


# ---- supervision --------------------------------------------------------------------------
class Killed(Exception):
    """Raised inside the link's thread from outside (a stand-in for any bug there)."""


def kill_thread(thread: threading.Thread) -> None:
    n = ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread.ident),
                                                   ctypes.py_object(Killed))
    assert n == 1


def test_killed_link_thread_stops_the_motors_reports_and_comes_back(link, gcs, logs):
    clock = WallClock()
    drive, camera = FakeDrive(clock=clock.now_ns), FakeCamera(clock=clock.now_ns)
    drive.configure()
    camera.configure()
    ahead = np.zeros(20)
    ahead[0:4] = (0.05, 0.0, 0.2, 0.1)
    loop = ControlLoop(drive, camera, ConstantController(FORWARD), clock,
                       LoopConfig(capture="inline"), link.safety,
                       perceive=lambda _image: ahead.copy(), link=link)
    runner = threading.Thread(target=loop.run, kwargs={"duration_s": 30.0, "end_events": ()})
    runner.start()
    try:
        gcs.arm(True)
        assert gcs.ack().result == ACCEPTED
        assert wait_until(lambda: np.abs(drive.last_applied.speeds()).max() > 0.1)  # moving
        kill_thread(link._thread)
        assert wait_until(lambda: not link.safety.armed, 1.0)
        assert wait_until(lambda: np.abs(drive.last_applied.speeds()).max() == 0.0, 1.0)
        assert link.faults == 1 and "Killed" in link.last_fault
        assert any("link fault" in x and "disarmed" in x for x in logs), logs
        text = gcs.wait_for("STATUSTEXT", lambda m: "link fault" in m.text)
        assert text is not None and text.severity == 2
        assert link.alive
        gcs.arm(True)  # the link is back
        ack = gcs.ack()
        assert ack is not None and ack.result == ACCEPTED
        assert wait_until(lambda: np.abs(drive.last_applied.speeds()).max() > 0.1)
    finally:
        loop.request_stop()
        runner.join(5)
        loop.shutdown()
        drive.close()
        camera.close()


# ---- random input -------------------------------------------------------------------------
JUNK_OPS = st.one_of(
    st.tuples(st.just("bytes"), st.binary(max_size=300)),
    st.tuples(st.just("bytes"), st.binary(max_size=30).map(lambda b: b"\xfd" + b)),
    st.tuples(st.just("bytes"), st.binary(max_size=30).map(lambda b: b"\xfe" + b)),
    st.tuples(st.just("bytes"), st.sampled_from([b"", b"\xfd\xff\x01", b"\xfd" * 12])),
    st.tuples(st.just("flip"), st.integers(0, 60), st.integers(1, 255)),
    st.tuples(st.just("cut"), st.integers(0, 60)),
    st.tuples(st.just("unsigned"), st.floats(width=32)),
    st.tuples(st.just("wrong_key"), st.floats(width=32)),
    st.tuples(st.just("replay"), st.integers(0, 100)),
)
COMMAND_OPS = st.one_of(
    st.tuples(st.just("command"), st.sampled_from([0.0, 1.0])),
    st.tuples(st.just("bad_param"), st.sampled_from([math.nan, math.inf, -1.0, 0.25, 3.0])),
    st.tuples(st.just("junk+command"), st.binary(max_size=40), st.sampled_from([0.0, 1.0])),
)
#: about one datagram in ten a command to be answered: each costs a round trip and, when it
#: acts, a stored signing state, so the junk is where the volume is
OPS = st.one_of(*([JUNK_OPS] * 9), COMMAND_OPS)
DATAGRAMS_PER_EXAMPLE = 50
EXAMPLES = 200  # 10,000 datagrams, about 1,000 of them commands


@pytest.mark.timeout(1200)  # 25 s here; the fsyncs make it slow on a busy disk
def test_random_datagrams_never_stall_or_kill_the_link(link, gcs):
    strangers = {"unsigned": Gcs(link.port, None), "wrong_key": Gcs(link.port, "x")}
    totals = {"datagrams": 0, "commands": 0}

    def settle() -> None:
        # generous: a command that acts first stores the signing state (an fsync), which a
        # busy disk can hold up for seconds
        assert wait_until(lambda: link.datagrams >= sent_before[0] + totals["datagrams"], 30.0)

    sent_before = [link.datagrams]

    # No shrinking: an example is a long exchange with the live link, and a failure is
    # reported with its whole datagram list as it was.
    @settings(max_examples=EXAMPLES, deadline=None, database=None,
              phases=(Phase.explicit, Phase.generate), suppress_health_check=list(HealthCheck))
    @given(st.lists(OPS, min_size=DATAGRAMS_PER_EXAMPLE, max_size=DATAGRAMS_PER_EXAMPLE))
    def run(ops):
        for op in ops:
            kind, expect = op[0], None
            if kind == "bytes":
                data = op[1]
            elif kind in ("flip", "cut"):
                frame = gcs.packed_command(1.0)
                if kind == "flip":
                    i = op[1] % len(frame)
                    data = frame[:i] + bytes([frame[i] ^ op[2]]) + frame[i + 1:]
                else:
                    data = frame[:op[1] % len(frame)]
            elif kind in ("unsigned", "wrong_key"):
                s = strangers[kind]
                data = s.packed_command(op[1])
            elif kind == "replay":
                data = gcs.sent[-1 - op[1] % len(gcs.sent)] if gcs.sent else b""
            elif kind == "command":
                data, expect = gcs.packed_command(op[1]), ACCEPTED
            elif kind == "bad_param":
                data, expect = gcs.packed_command(op[1]), DENIED
            else:
                data, expect = op[1] + gcs.packed_command(op[2]), ACCEPTED
            if expect is not None:
                settle()  # the junk before it is handled: nothing is lost to a full buffer
                gcs.received.clear()
            gcs.send_raw(data)
            totals["datagrams"] += 1
            if expect is not None:
                totals["commands"] += 1
                ack = gcs.ack(timeout=10.0)
                assert ack is not None and ack.result == expect, op
            elif totals["datagrams"] % 32 == 0:
                settle()
        settle()
        assert link.alive and link.faults == 0

    try:
        run()
    finally:
        for s in strangers.values():
            s.close()
    assert totals["datagrams"] >= 10_000 and totals["commands"] >= 500, totals
    assert link.alive and link.faults == 0
    assert all(link.rejected[c] > 0 for c in ("malformed", "unsigned", "bad_signature",
                                               "old_timestamp", "bad_param")), link.rejected
