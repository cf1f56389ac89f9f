"""The world in a child process (robot.sim_process): the parent's CanDrive moves the child's
robot, frames arrive, shutdown leaves no process behind (also when the parent raises or is
killed), and the child dying stops the motors and is reported. Short wall-time runs; no timed
assertions (bounds are generous, see tests.hal.can_fixtures.eventually)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet", reason="the simulator (sim extra) is not installed")
pytest.importorskip("can_remote", reason="python-can-remote is not installed "
                    "(pip install 'soccerbot[test]')")

from hal.can_drive import CanDrive, CanDriveConfig  # noqa: E402
from hal.errors import ConfigError, DeviceNotConnectedError, DriveFaultError  # noqa: E402
from hal.types import DriveCommand  # noqa: E402
from robot.assemble import run_config  # noqa: E402
from robot.config import config_from_dict  # noqa: E402
from robot.sim_process import (  # noqa: E402
    LINK_HEARTBEAT_TIMEOUT_S,
    SimLinkDriveConfig,
    SimProcess,
)
from sim.world import WorldConfig  # noqa: E402
from tests.hal.can_fixtures import eventually  # noqa: E402
from tests.processes import gone  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def _forward(drive: CanDrive, speed: float, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        drive.write(DriveCommand.from_arrays([speed] * 4, [0.0] * 4))
        time.sleep(0.02)


@pytest.fixture(scope="module")
def sim():
    with SimProcess(WorldConfig(seed=3), width=160, height=120) as s:
        yield s


def test_parent_can_drive_moves_the_robot_in_the_child_as_commanded(sim):
    before = sim.poses()["learner"]
    with CanDrive(sim.drive_config()) as drive:
        drive.activate()
        _forward(drive, 0.4, 0.8)
        state = drive.read()
        drive.stop()
    after = sim.poses()["learner"]
    assert not state.faults, state.faults
    assert all(m.speed_mps == pytest.approx(0.4, abs=0.05) for m in state.modules)
    x0, y0, yaw = before
    along = (after[0] - x0) * math.cos(yaw) + (after[1] - y0) * math.sin(yaw)
    across = -(after[0] - x0) * math.sin(yaw) + (after[1] - y0) * math.cos(yaw)
    assert along > 0.1  # forward, along its heading
    assert abs(across) < 0.5 * along


def test_frames_arrive_rendered_in_the_child_with_wall_clock_stamps(sim):
    cam = sim.camera()
    with cam:
        t0 = time.monotonic_ns()
        a, b = cam.read(), cam.read()
        t1 = time.monotonic_ns()
    assert a.image.shape == b.image.shape == (120, 160, 3)
    assert b.seq == a.seq + 1
    assert t0 <= a.stamp_ns < b.stamp_ns <= t1
    assert a.image.std() > 0  # a rendered scene, not an empty buffer
    assert cam.sim_time_ns > 0


def test_reset_starts_a_trial_in_the_child(sim):
    start = sim.reset()
    pose = sim.poses()["learner"]
    assert pose[0] == pytest.approx(start["learner_x"], abs=0.02)
    assert pose[1] == pytest.approx(start["learner_y"], abs=0.02)


def test_close_leaves_no_process_when_the_parent_raises():
    with pytest.raises(RuntimeError, match="boom"):
        with SimProcess(WorldConfig(), width=64, height=48) as s:
            pid = s.pid
            assert not gone(pid)
            raise RuntimeError("boom")
    assert gone(pid)
    assert not s.alive


def test_child_exits_when_its_parent_is_killed(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(
        "import os, signal, sys\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "from robot.sim_process import SimProcess\n"
        "from sim.world import WorldConfig\n"
        "if __name__ == '__main__':\n"
        "    s = SimProcess(WorldConfig(), width=64, height=48).start()\n"
        "    print(s.pid, flush=True)\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=60, cwd=ROOT)
    assert out.returncode == -signal.SIGKILL
    pid = int(out.stdout.split()[0])
    assert eventually(lambda: gone(pid), timeout_s=10.0), f"simulator {pid} outlived its parent"


def test_child_death_stops_the_motors_and_is_reported():
    reports: list[str] = []
    with SimProcess(WorldConfig(), width=64, height=48) as s:
        s.on_exit(reports.append)
        cam = s.camera()
        cam.configure()
        with CanDrive(s.drive_config()) as drive:
            drive.activate()
            _forward(drive, 0.3, 0.3)
            os.kill(s.pid, signal.SIGKILL)
            assert eventually(lambda: bool(drive.read().faults), timeout_s=5.0)
            assert any("lost" in f for f in drive.read().faults)
            with pytest.raises(DriveFaultError):
                drive.write(DriveCommand.from_arrays([0.3] * 4, [0.0] * 4))
            drive.stop()  # a stop is still accepted (best effort, no exception)
            with pytest.raises(DeviceNotConnectedError, match="killed by SIGKILL"):
                cam.read()
        cam.close()
        assert eventually(lambda: bool(reports), timeout_s=5.0)
    assert "killed by SIGKILL" in reports[0] and str(s.pid) in reports[0]


def test_a_frozen_child_is_lost_on_the_link_watchdog_and_the_motors_stop():
    with SimProcess(WorldConfig(), width=64, height=48) as s:
        config = s.drive_config()
        assert config.heartbeat_timeout_s == LINK_HEARTBEAT_TIMEOUT_S
        with CanDrive(config) as drive:
            drive.activate()
            _forward(drive, 0.3, 0.2)
            os.kill(s.pid, signal.SIGSTOP)  # hung, not dead: the socket stays open
            try:
                assert eventually(lambda: bool(drive.read().faults),
                                  timeout_s=LINK_HEARTBEAT_TIMEOUT_S + 5.0)
                assert any("no heartbeat" in f for f in drive.read().faults)
                with pytest.raises(DriveFaultError, match="motors stopped"):
                    drive.write(DriveCommand.from_arrays([0.3] * 4, [0.0] * 4))
            finally:
                os.kill(s.pid, signal.SIGCONT)


def test_only_a_simulator_link_may_wait_longer_than_the_robot_watchdog():
    with pytest.raises(ValueError, match=r"heartbeat_timeout_s must be in \(0, 0.3\]"):
        CanDriveConfig(heartbeat_timeout_s=LINK_HEARTBEAT_TIMEOUT_S)
    assert SimLinkDriveConfig(heartbeat_timeout_s=LINK_HEARTBEAT_TIMEOUT_S)
    with pytest.raises(ValueError, match=r"heartbeat_timeout_s must be in \(0, 2.0\]"):
        SimLinkDriveConfig(heartbeat_timeout_s=5.0)


def _process_config(**run) -> dict:
    return {
        "run": {"clock": "wall", **run},
        "loop": {"rate_hz": 30.0, "capture": "thread"},
        "safety": {"auto_arm": True},
        "drive": {"backend": "can_pybullet", "interface": "virtual", "channel": "t"},
        "camera": {"backend": "pybullet", "width": 160, "height": 120},
        "controller": {"kind": "scripted"},
        "sim": {"seed": 1, "trial_timeout_s": 3600.0, "process": True},
    }


def test_run_config_with_the_world_in_a_process_runs_the_loop(tmp_path):
    cfg = config_from_dict(_process_config(duration_s=1.5, record=str(tmp_path / "r.mcap")))
    assert cfg.sim_process
    seen = {}
    result = run_config(cfg, log=lambda line: None, on_loop=lambda loop: seen.update(loop=loop))
    loop = seen["loop"]
    assert result.stopped_by == "duration"
    assert result.summary["cycles"] > 10
    assert loop._capture is None  # shut down
    assert loop.clock.sim.pid is not None and gone(loop.clock.sim.pid)
    assert loop.drive.stats["rx_frames"] > 100
    assert loop._frame_seq > 3  # frames from the child were perceived
    assert (tmp_path / "r.mcap").stat().st_size > 0


def test_run_config_stops_and_reports_when_the_simulator_dies():
    cfg = config_from_dict(_process_config(duration_s=20.0))
    lines: list[str] = []

    def kill_later(loop) -> None:
        threading.Timer(1.0, os.kill, (loop.clock.sim.pid, signal.SIGKILL)).start()

    result = run_config(cfg, log=lines.append, on_loop=kill_later)
    assert "killed by SIGKILL" in result.stopped_by
    assert any(line.startswith("FAULT: the simulator process") for line in lines)
    assert result.summary["cycles"] < 20 * 30  # it did not run on to the duration


@pytest.mark.parametrize("change, fragment", [
    ({"sim": {"process": "yes"}}, "sim.process must be true or false"),
    ({"run": {"clock": "sim"}}, 'needs [run] clock = "wall"'),
    ({"drive": {"backend": "pybullet"}}, 'needs [drive] backend = "can_pybullet"'),
    ({"camera": {"backend": "fake"}}, 'needs [camera] backend = "pybullet"'),
])
def test_sim_process_config_rejects_what_cannot_work(change, fragment):
    data = _process_config(duration_s=1.0)
    for table, values in change.items():
        data[table] = values if table in ("drive", "camera") else {**data[table], **values}
    with pytest.raises(ConfigError) as err:
        config_from_dict(data)
    assert fragment in str(err.value)


def test_sim_process_is_off_by_default():
    data = _process_config(duration_s=1.0)
    del data["sim"]["process"]
    assert not config_from_dict(data).sim_process
    assert np.isfinite(config_from_dict(data).sim.physics_step_s)


def test_wall_clock_trials_reset_the_world_in_the_child_and_keep_the_nodes_alive():
    data = _process_config(duration_s=0.0, trials=2)
    data["sim"]["trial_timeout_s"] = 1.0
    result = run_config(config_from_dict(data), log=lambda line: None)
    # the second trial needs the nodes' heartbeats across the reset (else: node lost)
    assert result.outcomes == ["timeout", "timeout"]
    assert result.stopped_by == "trials done"
