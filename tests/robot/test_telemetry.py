"""The MAVLink link against real peers on loopback: a pymavlink GCS and MAVProxy."""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from robot.safety import SafetyConfig, SafetyMonitor
from robot.telemetry import MavlinkLink, TelemetryConfig, load_key, parse_url
from tests.robot.gcs_peer import Gcs

PASS = "soccerbot-test-key"
ARM = 400
ACCEPTED, DENIED = 0, 2


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.fixture
def link(tmp_path):
    key = tmp_path / "mavlink.key"
    key.write_text(PASS + "\n")
    port = free_port()
    safety = SafetyMonitor(SafetyConfig())
    cfg = TelemetryConfig(enabled=True, url=f"udpin:127.0.0.1:{port}", key_file=str(key),
                          heartbeat_hz=5.0)
    ln = MavlinkLink(cfg, safety, time.monotonic_ns, figures=lambda: {"loop_p99ms": 1.5},
                     params={"LOOP_RATE_HZ": 30.0, "GCS_TO_S": 3.0}).start()
    ln.port = port
    yield ln
    ln.close()


@pytest.fixture
def gcs(link):
    g = Gcs(link.port, PASS)
    yield g
    g.close()


def ack_of(g):
    return g.wait_for("COMMAND_ACK", lambda m: m.command == ARM)


def test_gcs_sees_signed_rover_heartbeat_and_status(link, gcs):
    gcs.heartbeat()
    hb = gcs.wait_for("HEARTBEAT")
    assert hb is not None and hb.type == 10 and hb.get_signed()
    assert gcs.wait_for("SYS_STATUS") is not None
    nv = gcs.wait_for("NAMED_VALUE_FLOAT", lambda m: m.name == "loop_p99ms")
    assert nv is not None and nv.value == pytest.approx(1.5)
    assert link.gcs_heartbeat_ns() is not None


def test_signed_arm_and_disarm_are_accepted_and_acknowledged(link, gcs):
    gcs.heartbeat()
    gcs.arm(True)
    assert ack_of(gcs).result == ACCEPTED and link.safety.armed
    armed_hb = gcs.wait_for("HEARTBEAT", lambda m: m.base_mode & 128)
    assert armed_hb is not None
    gcs.arm(False)
    assert ack_of(gcs).result == ACCEPTED and not link.safety.armed


def test_unsigned_arm_is_rejected_counted_and_denied(link):
    g = Gcs(link.port, passphrase=None)
    try:
        g.heartbeat()
        g.arm(True)
        ack = ack_of(g)
        assert ack is not None and ack.result == DENIED
        assert not link.safety.armed
        assert link.rejected_unsigned >= 2  # the heartbeat and the command
        assert link.gcs_heartbeat_ns() is None  # unsigned heartbeats do not feed the watchdog
    finally:
        g.close()


def test_wrong_key_arm_is_rejected(link):
    g = Gcs(link.port, passphrase="not-the-key")
    try:
        g.arm(True)
        assert ack_of(g).result == DENIED and not link.safety.armed
        assert link.rejected_bad_signature >= 1
    finally:
        g.close()


def test_replayed_arm_is_rejected(link, gcs):
    gcs.arm(True)
    assert ack_of(gcs).result == ACCEPTED
    signed_arm = gcs.sent[-1]
    gcs.arm(False)
    assert ack_of(gcs).result == ACCEPTED
    gcs.sock.sendto(signed_arm, gcs.addr)  # a recorded, validly signed arm, sent again
    ack = ack_of(gcs)
    assert ack is not None and ack.result == DENIED
    assert not link.safety.armed and link.rejected_bad_signature >= 1


def test_forced_disarm_latches_estop_until_local_reset(link, gcs):
    gcs.arm(True)
    assert ack_of(gcs).result == ACCEPTED
    gcs.arm(False, force=True)
    assert ack_of(gcs).result == ACCEPTED
    assert link.safety.estop_latched and not link.safety.armed
    hb = gcs.wait_for("HEARTBEAT", lambda m: m.system_status == 6)  # MAV_STATE_EMERGENCY
    assert hb is not None
    gcs.arm(True)
    assert ack_of(gcs).result == DENIED and not link.safety.armed
    text = gcs.wait_for("STATUSTEXT", lambda m: "refused" in m.text)
    assert text is not None
    link.safety.local_reset()
    gcs.arm(True)
    assert ack_of(gcs).result == ACCEPTED and link.safety.armed


def test_parameter_list_and_unknown_command(link, gcs):
    gcs.mav.param_request_list_send(1, 1)
    names = set()
    end = time.monotonic() + 3
    while len(names) < 2 and time.monotonic() < end:
        m = gcs.wait_for("PARAM_VALUE", timeout=0.5)
        if m is not None:
            names.add(m.param_id)
            assert m.param_count == 2
    assert names == {"LOOP_RATE_HZ", "GCS_TO_S"}
    gcs.mav.command_long_send(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = gcs.wait_for("COMMAND_ACK", lambda m: m.command == 31000)
    assert ack is not None and ack.result == 3  # MAV_RESULT_UNSUPPORTED


def test_statustext_queue_is_sent(link, gcs):
    gcs.heartbeat()
    gcs.wait_for("HEARTBEAT")
    link.statustext("stopped: frame_stale", 4)
    m = gcs.wait_for("STATUSTEXT", lambda m: "frame_stale" in m.text)
    assert m is not None and m.severity == 4


def test_bad_config_and_key_file_errors(tmp_path):
    with pytest.raises(ValueError, match="udpin"):
        parse_url("tcp:1.2.3.4:5")
    with pytest.raises(ValueError, match="key_file"):
        TelemetryConfig(enabled=True, key_file="")
    with pytest.raises(ValueError, match="cannot be read"):
        load_key(tmp_path / "missing.key")
    (tmp_path / "empty.key").write_text("\n")
    with pytest.raises(ValueError, match="empty"):
        load_key(tmp_path / "empty.key")


MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")


@pytest.mark.skipif(not Path(MAVPROXY).exists(), reason="mavproxy.py (MAVProxy) not installed")
def test_mavproxy_sees_heartbeat_arms_and_disarms_with_the_key(link, tmp_path):
    proc = subprocess.Popen(
        [sys.executable, MAVPROXY, f"--master=udpout:127.0.0.1:{link.port}", "--no-state",
         "--nowait", "--default-modules=signing,arm,param,cmdlong"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=tmp_path)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()

    def send(cmd):
        proc.stdin.write(cmd + "\n")
        proc.stdin.flush()

    def wait(pred, timeout=15.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            time.sleep(0.05)
        return False

    try:
        assert wait(lambda: any("Detected vehicle 1:1" in x for x in lines)), lines
        send(f"signing key {PASS}")
        assert wait(lambda: any("Setup signing key" in x for x in lines)), lines
        assert wait(lambda: link.gcs_heartbeats > 0), "no signed GCS heartbeat from MAVProxy"
        send("arm throttle")
        assert wait(lambda: link.safety.armed), lines
        assert wait(lambda: any(x.strip() == "ARMED" for x in lines)), lines
        send("disarm")
        assert wait(lambda: not link.safety.armed), lines
        assert wait(lambda: any(x.strip() == "DISARMED" for x in lines)), lines
    finally:
        proc.kill()
        proc.wait(10)
        proc.stdout.close()
        proc.stdin.close()
