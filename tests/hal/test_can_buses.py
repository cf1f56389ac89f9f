"""CanDrive on other buses: across processes through a python-can ``remote`` hub, and SocketCAN.

The remote interface is the ``python-can-remote`` package (the ``test`` extra): a hub process
(``python -m can_remote``) serves a virtual bus over WebSocket on 127.0.0.1; the simulated
nodes run in a second process and the drive in the test process, both as remote clients.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from hal.can_drive import CanDrive, CanDriveConfig
from tests.hal.drive_contract import uniform

ROOT = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, proc: subprocess.Popen, timeout_s: float = 15.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the CAN hub exited with {proc.returncode}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise RuntimeError(f"the CAN hub did not listen on 127.0.0.1:{port} in {timeout_s} s")


@pytest.fixture
def remote_hub():
    pytest.importorskip("can_remote", reason="python-can-remote is not installed "
                        "(pip install 'soccerbot[test]')")
    port = _free_port()
    hub = subprocess.Popen(
        [sys.executable, "-m", "can_remote", "-i", "virtual", "-c", f"hub-{uuid.uuid4().hex}",
         "-H", "127.0.0.1", "-p", str(port), "-v"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    try:
        _wait_port(port, hub)
        yield f"ws://127.0.0.1:{port}/"
    finally:
        hub.terminate()
        hub.wait(timeout=10)


def test_drive_and_nodes_in_two_processes_through_a_remote_hub(remote_hub):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    nodes = subprocess.Popen(
        [sys.executable, "-m", "hal.can_sim_node", "--interface", "remote", "--channel",
         remote_hub], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=ROOT,
        env=env)
    try:
        assert nodes.stdout.readline().strip() == "ready"
        drive = CanDrive(CanDriveConfig(interface="remote", channel=remote_hub,
                                        configure_timeout_s=5.0))
        with drive:
            drive.activate()
            end = time.monotonic() + 0.6
            while time.monotonic() < end:
                drive.write(uniform(0.3, 0.2))
                time.sleep(0.01)
            state = drive.read()
            assert not state.has_fault, state.all_faults()
            for m in state.modules:
                assert m.speed_mps == pytest.approx(0.3, abs=0.05)
                assert m.steer_rad == pytest.approx(0.2, abs=0.05)
        assert drive.stats["rx_frames"] > 100
    finally:
        nodes.stdin.close()
        try:
            nodes.wait(timeout=10)
        except subprocess.TimeoutExpired:
            nodes.kill()
            nodes.wait()
        nodes.stdout.close()


VCAN = Path("/sys/class/net/vcan0")


@pytest.mark.skipif(not VCAN.exists(), reason="no vcan0 on this machine (as root: modprobe vcan "
                    "&& ip link add dev vcan0 type vcan && ip link set up vcan0)")
def test_drive_on_socketcan_vcan0():
    from hal.can_sim_node import SimMotorControllers

    with SimMotorControllers(interface="socketcan", channel="vcan0") as nodes:
        nodes.start()
        with CanDrive(CanDriveConfig(interface="socketcan", channel="vcan0")) as drive:
            drive.activate()
            for _ in range(40):
                drive.write(uniform(0.2, -0.1))
                time.sleep(0.01)
            state = drive.read()
            assert not state.has_fault, state.all_faults()
            assert state.modules[0].speed_mps == pytest.approx(0.2, abs=0.05)
