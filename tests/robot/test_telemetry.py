"""The MAVLink link against real peers on loopback: a pymavlink GCS and MAVProxy."""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hal.errors import ConfigError
from robot.cli import main
from robot.safety import SafetyMonitor
from robot.telemetry import COUNTER_NAMES, MavlinkLink, TelemetryConfig, load_key, parse_url
from robot.testing import (
    ACCEPTED,
    DENIED,
    PASS,
    UNSUPPORTED,
    Gcs,
    free_port,
    start_link,
    wait_until,
    write_key,
)
from robot.timing import IdleWindow

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def gcs(link):
    g = Gcs(link.port, PASS)
    yield g
    g.close()


def test_gcs_sees_signed_rover_heartbeat_status_and_counters(link, gcs):
    gcs.heartbeat()
    hb = gcs.wait_for("HEARTBEAT")
    assert hb is not None and hb.type == 10 and hb.get_signed()
    assert gcs.wait_for("SYS_STATUS") is not None
    nv = gcs.wait_for("NAMED_VALUE_FLOAT", lambda m: m.name == "loop_p99ms")
    assert nv is not None and nv.value == pytest.approx(1.5)
    for name in [*COUNTER_NAMES.values(), "link_rst"]:
        counter = gcs.wait_for("NAMED_VALUE_INT", lambda m, n=name: m.name == n)
        assert counter is not None and counter.value == 0, name
    assert link.gcs_heartbeat_ns() is not None


def test_signed_arm_and_disarm_are_accepted_and_acknowledged(link, gcs):
    gcs.heartbeat()
    gcs.arm(True)
    assert gcs.ack().result == ACCEPTED and link.safety.armed
    assert gcs.wait_for("HEARTBEAT", lambda m: m.base_mode & 128) is not None
    gcs.arm(False)
    assert gcs.ack().result == ACCEPTED and not link.safety.armed


def test_udpout_link_announces_itself_to_a_listening_gcs(key):
    listen = free_port()
    g = Gcs(None, PASS, listen_port=listen)
    ln = start_link(key, url=f"udpout:127.0.0.1:{listen}")
    try:
        hb = g.wait_for("HEARTBEAT")  # nothing sent by the GCS yet
        assert hb is not None and hb.get_signed() and hb.type == 10
        g.arm(True)
        assert g.ack().result == ACCEPTED and ln.safety.armed
    finally:
        ln.close()
        g.close()


def test_replayed_arm_within_a_run_is_refused(link, gcs):
    gcs.arm(True)
    assert gcs.ack().result == ACCEPTED
    signed_arm = gcs.sent[-1]
    gcs.arm(False)
    assert gcs.ack().result == ACCEPTED
    gcs.send_raw(signed_arm)  # a recorded, validly signed arm, sent again
    assert gcs.ack(timeout=0.5) is None
    assert not link.safety.armed and link.rejected["old_timestamp"] == 1


def test_forced_disarm_latches_estop_until_local_reset(link, gcs):
    gcs.arm(True)
    assert gcs.ack().result == ACCEPTED
    gcs.arm(False, force=True)
    assert gcs.ack().result == ACCEPTED
    assert link.safety.estop_latched and not link.safety.armed
    hb = gcs.wait_for("HEARTBEAT", lambda m: m.system_status == 6)  # MAV_STATE_EMERGENCY
    assert hb is not None
    gcs.arm(True)
    assert gcs.ack().result == DENIED and not link.safety.armed
    assert gcs.wait_for("STATUSTEXT", lambda m: "refused" in m.text) is not None
    link.safety.local_reset()
    gcs.arm(True)
    assert gcs.ack().result == ACCEPTED and link.safety.armed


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
    gcs.command(0, command=31000)
    ack = gcs.ack(31000)
    assert ack is not None and ack.result == UNSUPPORTED


def test_statustext_queue_is_sent(link, gcs):
    gcs.heartbeat()
    gcs.wait_for("HEARTBEAT")
    link.statustext("stopped: frame_stale", 4)
    m = gcs.wait_for("STATUSTEXT", lambda m: "frame_stale" in m.text)
    assert m is not None and m.severity == 4


def test_bad_url_and_missing_key_setting_are_refused():
    with pytest.raises(ValueError, match="udpout"):
        parse_url("tcp:1.2.3.4:5")
    with pytest.raises(ValueError, match="key_file"):
        TelemetryConfig(enabled=True, key_file="")


@pytest.mark.parametrize("case, needle", [
    ("missing", "does not exist"), ("empty", "is empty"), ("group", "chmod 600"),
    ("others", "chmod 600"), ("folder", "not a regular file")])
def test_bad_key_file_is_refused_at_start_with_one_line(tmp_path, case, needle):
    path = tmp_path / "mavlink.key"
    if case == "empty":
        write_key(tmp_path, "  ")
    elif case in ("group", "others"):
        write_key(tmp_path, mode=0o640 if case == "group" else 0o604)
    elif case == "folder":
        path.mkdir()
    with pytest.raises(ConfigError, match=needle) as err:
        load_key(path)
    assert "\n" not in str(err.value) and PASS not in str(err.value)
    cfg = TelemetryConfig(enabled=True, url=f"udpin:127.0.0.1:{free_port()}",
                          key_file=str(path))
    with pytest.raises(ConfigError, match=needle):
        MavlinkLink(cfg, SafetyMonitor(), time.monotonic_ns)


def test_port_in_use_is_a_one_line_error_at_start(link, key):
    cfg = TelemetryConfig(enabled=True, url=f"udpin:127.0.0.1:{link.port}", key_file=str(key))
    second = MavlinkLink(cfg, SafetyMonitor(), time.monotonic_ns)
    with pytest.raises(ConfigError, match=f"port {link.port} is already in use") as err:
        second.start()
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("option", ["SO_REUSEADDR", "SO_REUSEPORT"])
def test_no_other_socket_can_share_the_link_port(link, gcs, option):
    thief = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        thief.setsockopt(socket.SOL_SOCKET, getattr(socket, option), 1)
        with pytest.raises(OSError):
            thief.bind(("127.0.0.1", link.port))
    finally:
        thief.close()
    gcs.arm(True)
    assert gcs.ack().result == ACCEPTED  # the traffic still reaches the link


def documented_mavproxy_line() -> str:
    """The MAVProxy command line of the robot's page (docs/robot.md)."""
    lines = [x.strip() for x in (ROOT / "docs" / "robot.md").read_text().splitlines()
             if x.strip().startswith("mavproxy.py --master=")]
    assert len(lines) == 1, lines
    return lines[0]


MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")


@pytest.mark.skipif(not Path(MAVPROXY).exists(), reason="mavproxy.py (MAVProxy) not installed")
def test_mavproxy_with_the_documented_command_line_signs_arms_and_disarms(tmp_path):
    home = tmp_path / "home"
    folder = home / ".config" / "soccerbot"
    folder.mkdir(parents=True)
    key = write_key(folder)
    port = free_port()
    ln = start_link(key, url=f"udpout:127.0.0.1:{port}")
    line = documented_mavproxy_line()
    assert "14550" in line
    env = dict(os.environ, HOME=str(home),
               PATH=f"{Path(MAVPROXY).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    proc = subprocess.Popen(["bash", "-c", "exec " + line.replace("14550", str(port))],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=tmp_path, env=env)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()

    def send(cmd):
        proc.stdin.write(cmd + "\n")
        proc.stdin.flush()

    def wait(pred):
        return wait_until(pred, 30.0, 0.05)

    try:
        assert wait(lambda: any("Detected vehicle 1:1" in x for x in lines)), lines
        assert wait(lambda: ln.gcs_heartbeats > 0), "no signed GCS heartbeat from MAVProxy"
        send("arm throttle")
        assert wait(lambda: ln.safety.armed), lines
        assert wait(lambda: any(x.strip() == "ARMED" for x in lines)), lines
        send("disarm")
        assert wait(lambda: not ln.safety.armed), lines
        assert wait(lambda: any(x.strip() == "DISARMED" for x in lines)), lines
        assert sum(ln.rejected.values()) == 0, ln.rejected
    finally:
        proc.kill()
        proc.wait(10)
        proc.stdout.close()
        proc.stdin.close()
        ln.close()


FAKE_RUN = """
[run]
clock = "wall"
duration_s = 2.0
[safety]
auto_arm = false
[drive]
backend = "fake"
[camera]
backend = "fake"
paced = true
"""


def test_run_flags_turn_the_signed_link_on_and_the_key_stays_secret(tmp_path, capfd):
    secret = "never-show-this-passphrase"
    key = write_key(tmp_path, secret)
    config = tmp_path / "fake.toml"
    config.write_text(FAKE_RUN)
    record = tmp_path / "run.mcap"
    listen = free_port()
    g = Gcs(None, secret, listen_port=listen)
    seen: list = []

    def station():
        end = time.monotonic() + 8
        while time.monotonic() < end and not any(m.get_type() == "COMMAND_ACK" for m in seen):
            got = g.poll(0.1)
            seen.extend(got)
            if g.addr is not None and not any(m.get_type() == "COMMAND_ACK" for m in seen):
                g.heartbeat()
                g.arm(True)

    t = threading.Thread(target=station)
    t.start()
    code = main(["run", "--config", str(config), "--record", str(record),
                 "--telemetry", f"udpout:127.0.0.1:{listen}", "--key-file", str(key)])
    t.join()
    g.close()
    out, err = capfd.readouterr()
    assert code == 0, err
    assert f"udpout:127.0.0.1:{listen}" in out and "signing on" in out
    assert any(m.get_type() == "HEARTBEAT" and m.get_signed() for m in seen)
    assert any(m.get_type() == "COMMAND_ACK" and m.result == ACCEPTED for m in seen)
    texts = [m.text for m in seen if m.get_type() == "STATUSTEXT"]
    assert texts and not any(secret in x for x in texts)
    assert secret not in out + err
    assert secret.encode() not in record.read_bytes()
    state = Path(str(key) + ".state").read_text()
    assert secret not in state and re.search(r'"streams": \[\[1, 255, 190, \d+\]\]', state)


def test_run_flag_errors_are_one_line(tmp_path, capfd):
    config = tmp_path / "fake.toml"
    config.write_text(FAKE_RUN)
    code = main(["run", "--config", str(config), "--telemetry", "udpout:127.0.0.1:14550"])
    _, err = capfd.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--key-file" in err
    key = write_key(tmp_path, mode=0o644)
    code = main(["run", "--config", str(config), "--telemetry", "udpout:127.0.0.1:14550",
                 "--key-file", str(key)])
    _, err = capfd.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1 and "chmod 600" in err


class Cycles:
    """What the link reads of a ``ControlLoop``: its ``idle`` window."""

    def __init__(self) -> None:
        self.idle = IdleWindow()


def test_link_handles_datagrams_between_loop_cycles_and_despite_a_hung_loop(key):
    cycles = Cycles()
    ln = start_link(key, loop=cycles)
    g = Gcs(ln.port, PASS)
    try:
        g.arm(True)
        assert g.ack().result == ACCEPTED
        cycles.idle.close()  # a cycle starts
        g.arm(False)
        time.sleep(0.003)
        assert ln.safety.armed  # not handled while the cycle runs
        cycles.idle.open(time.monotonic_ns() + 10**9)  # the loop sleeps for a second
        assert g.ack().result == ACCEPTED and not ln.safety.armed
        cycles.idle.close()  # and now the loop hangs in a cycle
        t0 = time.monotonic()
        g.arm(True)
        assert g.ack().result == ACCEPTED and ln.safety.armed
        assert time.monotonic() - t0 < 0.5
    finally:
        g.close()
        ln.close()
