"""CanDrive on the python-can virtual bus against the simulated motor controllers."""

from __future__ import annotations

import math
import time

import pytest

from hal import can_protocol as cp
from hal.can_drive import CanDrive, CanDriveConfig
from hal.config import config_from_mapping
from hal.errors import ConfigError, DeviceTimeoutError, DriveFaultError
from hal.registry import load_backend
from hal.types import DriveCommand
from tests.hal.can_fixtures import *  # noqa: F403  (pytest fixtures)
from tests.hal.can_fixtures import FAST_NODES, drive_config, eventually, listener
from tests.hal.drive_contract import DriveContract, uniform


def run_loop(drive, seconds: float, command: DriveCommand | None = None) -> None:
    """What the control loop does: write (the last command) and read at 100 Hz."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if drive.is_active:
            try:
                drive.write(command or drive.last_applied)
            except DriveFaultError:
                pass
        drive.read()
        time.sleep(0.01)


class TestCanDriveContract(DriveContract):
    settle_s = 0.4

    @pytest.fixture
    def drive(self, can_drive):
        return can_drive

    def settle(self, drive, seconds):
        run_loop(drive, seconds)


def test_registry_backend_can_is_candrive():
    assert load_backend("drive", "can") is CanDrive


def test_config_from_toml_table_rejects_unknown_and_bad_keys():
    cfg = config_from_mapping(CanDriveConfig, {"interface": "socketcan", "channel": "can0",
                                               "drive_node_ids": [10, 11, 12, 13]}, "[drive]")
    assert cfg.drive_node_ids == (10, 11, 12, 13) and cfg.interface == "socketcan"
    with pytest.raises(ConfigError, match="bus_type"):
        config_from_mapping(CanDriveConfig, {"bus_type": "x"}, "[drive]")
    with pytest.raises(ConfigError, match="all 8"):
        config_from_mapping(CanDriveConfig, {"steer_node_ids": [0, 5, 6, 7]}, "[drive]")
    with pytest.raises(ConfigError, match="heartbeat_timeout_s"):
        config_from_mapping(CanDriveConfig, {"heartbeat_timeout_s": 0.5}, "[drive]")


def test_configure_names_the_missing_nodes_when_they_are_absent(channel, nodes):
    nodes.silence(3)
    nodes.silence(6)
    drive = CanDrive(drive_config(channel, configure_timeout_s=0.4))
    with pytest.raises(DeviceTimeoutError) as err:
        drive.configure()
    text = str(err.value)
    assert "node 3 (rear_right_drive" in text and "node 6 (rear_left_steer" in text
    assert "node 0" not in text
    drive.close()


def test_speed_and_steer_are_sent_in_axis_units(channel, can_drive, nodes):
    can_drive.activate()
    can_drive.write(DriveCommand.from_arrays([0.1, 0.2, -0.3, 0.4], [0.1, -0.2, 0.3, 0.0]))
    time.sleep(0.05)
    from spec.field import WHEEL_RADIUS_M

    for i, node_id in enumerate(cp.DEFAULT_DRIVE_NODE_IDS):
        want = [0.1, 0.2, -0.3, 0.4][i] / (2 * math.pi * WHEEL_RADIUS_M)
        assert nodes.node(node_id).input_vel == pytest.approx(want, rel=1e-6)
    for i, node_id in enumerate(cp.DEFAULT_STEER_NODE_IDS):
        want = [0.1, -0.2, 0.3, 0.0][i] / (2 * math.pi)
        assert nodes.node(node_id).input_pos == pytest.approx(want, rel=1e-6, abs=1e-9)


def test_lost_node_is_named_and_other_axes_stop(channel, can_drive, nodes):
    can_drive.activate()
    run_loop(can_drive, 0.3, uniform(0.3, 0.1))
    assert nodes.node(0).vel_turns_s > 0.5
    nodes.silence(2)
    lost_at = time.monotonic()
    while not can_drive.read().faults:
        try:
            can_drive.write(uniform(0.3, 0.1))
        except DriveFaultError:
            break
        assert time.monotonic() - lost_at < 3.0, "the lost node was never reported"
        time.sleep(0.01)
    faults = can_drive.read().faults
    assert any("node 2 (rear_left_drive) lost" in f for f in faults), faults
    with pytest.raises(DriveFaultError, match="node 2"):
        can_drive.write(uniform(0.3, 0.1))
    for node_id in (0, 1, 3):
        assert eventually(lambda n=node_id: nodes.node(n).input_vel == 0.0)
        assert eventually(lambda n=node_id: abs(nodes.node(n).vel_turns_s) < 0.05)


def test_axis_error_while_active_is_a_fault_naming_the_node(channel, can_drive, nodes):
    can_drive.activate()
    nodes.inject_error(5, cp.AxisError.MOTOR_OVER_TEMP)
    assert eventually(lambda: can_drive.read().faults, between=lambda: run_loop(
        can_drive, 0.01, uniform(0.2, 0.0)))
    faults = can_drive.read().all_faults()
    assert any("node 5 (front_right_steer) left closed loop" in f and "MOTOR_OVER_TEMP" in f
               for f in faults), faults
    assert can_drive.last_applied.speeds().tolist() == [0.0] * 4


def test_reactivate_clears_a_watchdog_fault(channel, can_drive, nodes):
    can_drive.activate()
    # the loop stalls: the node watchdogs (0.15 s) trip and the heartbeats say so
    assert eventually(lambda: can_drive.read().faults)
    can_drive.deactivate()
    can_drive.activate()
    run_loop(can_drive, 0.1, uniform(0.1, 0.0))
    assert not can_drive.read().has_fault


def test_failed_send_stops_and_reports(channel, can_drive):
    can_drive.activate()
    blocker = listener(channel, rx_queue_size=1)  # a receiver whose queue is full at once
    try:
        with pytest.raises(DriveFaultError, match="send failed"):
            for _ in range(3):
                can_drive.write(uniform(0.2, 0.0))
        assert can_drive.stats["send_errors"] >= 1
        assert can_drive.last_applied.speeds().tolist() == [0.0] * 4
        assert any("send failed" in f for f in can_drive.read().faults)
    finally:
        blocker.shutdown()


def test_malformed_frames_are_ignored_and_counted(channel, can_drive, nodes):
    can_drive.activate()
    before = can_drive.read()
    nodes.send_garbage(40, seed=1)
    nodes.send_error_frame()
    other = listener(channel)
    try:
        import can

        other.send(can.Message(arbitration_id=cp.arbitration_id(40, 9), data=bytes(8),
                               is_extended_id=False))  # a node that is not ours: filtered
    finally:
        other.shutdown()
    run_loop(can_drive, 0.1, uniform(0.1, 0.0))
    stats = can_drive.stats
    assert stats.get("malformed_wrong_dlc", 0) == 10
    assert stats.get("malformed_unknown_command", 0) == 10
    assert stats.get("malformed_non_finite", 0) == 20
    assert stats.get("malformed_error_frame", 0) == 1
    state = can_drive.read()
    assert not state.has_fault, state.all_faults()
    assert all(math.isfinite(m.speed_mps) for m in state.modules)
    assert state.stamp_ns > before.stamp_ns


def test_encoder_stamps_advance_and_are_never_in_the_future(can_drive):
    can_drive.activate()
    run_loop(can_drive, 0.05, uniform(0.1, 0.0))
    first = can_drive.read()
    run_loop(can_drive, 0.05, uniform(0.1, 0.0))
    second = can_drive.read()
    for a, b in zip(first.modules, second.modules):
        assert 0 < a.speed_stamp_ns < b.speed_stamp_ns <= second.stamp_ns
        assert 0 < a.steer_stamp_ns < b.steer_stamp_ns <= second.stamp_ns


class LockStep:
    """Simulated time shared by the drive (poll mode) and the nodes (tick)."""

    def __init__(self, nodes):
        self.t = 0.0
        self.nodes = nodes

    def clock(self) -> int:
        return int(round(self.t * 1e9))

    def sleep(self, seconds: float) -> None:
        end = self.t + seconds
        while self.t < end - 1e-12:
            self.t = min(end, self.t + 0.001)
            self.nodes.tick(self.t)


def test_lost_node_is_reported_within_300ms_of_simulated_time(channel):
    from hal.can_sim_node import SimMotorControllers

    with SimMotorControllers(channel=channel, config=FAST_NODES) as nodes:
        sim = LockStep(nodes)
        drive = CanDrive(drive_config(channel, receive_thread=False), clock=sim.clock,
                         sleep=sim.sleep)
        with drive:
            drive.activate()
            for _ in range(20):
                drive.write(uniform(0.3, 0.0))
                sim.sleep(0.01)
            nodes.silence(7)
            lost_at = sim.t
            while not drive.read().faults:
                drive.write(uniform(0.3, 0.0))
                sim.sleep(0.01)
                assert sim.t - lost_at < 1.0, "the lost node was never reported"
            assert sim.t - lost_at <= 0.3
            assert any("node 7 (rear_right_steer) lost" in f for f in drive.read().faults)
            assert drive.last_applied.speeds().tolist() == [0.0] * 4
            sim.sleep(0.2)
            for node_id in (0, 1, 2, 3):
                assert nodes.node(node_id).input_vel == 0.0


def _setpoint_frames(bus) -> list[int]:
    """Node ids of the set-point frames waiting on ``bus`` (a listener), in order."""
    out = []
    while (msg := bus.recv(0)) is not None:
        node, cmd = cp.split_id(msg.arbitration_id)
        if cmd in (cp.Command.SET_INPUT_VEL, cp.Command.SET_INPUT_POS):
            out.append(node)
    return out


def test_unchanged_setpoints_wait_for_their_keepalive_and_changed_ones_go_at_once(channel):
    from hal.can_sim_node import SimMotorControllers

    with SimMotorControllers(channel=channel, config=FAST_NODES) as nodes:
        sim = LockStep(nodes)
        drive = CanDrive(drive_config(channel, receive_thread=False,
                                      setpoint_keepalive_s=0.05),
                         clock=sim.clock, sleep=sim.sleep)
        with drive, listener(channel) as bus:
            drive.activate()
            forward = uniform(0.3, 0.0)
            drive.write(forward)
            _setpoint_frames(bus)
            sim.sleep(0.01)
            drive.write(forward)  # 10 ms later, nothing changed: nothing sent
            assert _setpoint_frames(bus) == []
            turned = DriveCommand.from_arrays([0.3] * 4, [0.2, 0.2, 0.0, 0.0])
            drive.write(turned)  # only the two front steering axes changed
            assert _setpoint_frames(bus) == [4, 5]
            sim.sleep(0.045)  # the drive axes' keep-alive (sent 55 ms ago) is due
            drive.write(turned)
            assert sorted(_setpoint_frames(bus)) == [0, 1, 2, 3, 6, 7]
            # held for 1 s (5x the nodes' 0.15 s watchdog) at 100 Hz: still in closed loop
            for _ in range(100):
                drive.write(turned)
                sim.sleep(0.01)
            state = drive.read()
            assert not state.faults, state.faults
            assert all(nodes.node(n).input_vel > 0 for n in cp.DEFAULT_DRIVE_NODE_IDS)


def test_a_keepalive_of_zero_sends_every_setpoint_on_every_write(channel):
    from hal.can_sim_node import SimMotorControllers

    with SimMotorControllers(channel=channel, config=FAST_NODES) as nodes:
        sim = LockStep(nodes)
        drive = CanDrive(drive_config(channel, receive_thread=False, setpoint_keepalive_s=0.0),
                         clock=sim.clock, sleep=sim.sleep)
        with drive, listener(channel) as bus:
            drive.activate()
            _setpoint_frames(bus)
            for _ in range(3):
                drive.write(uniform(0.3, 0.0))
            assert len(_setpoint_frames(bus)) == 3 * 8


def test_after_a_fault_stop_the_same_command_is_sent_again(channel):
    from hal.can_sim_node import SimMotorControllers

    with SimMotorControllers(channel=channel, config=FAST_NODES) as nodes:
        sim = LockStep(nodes)
        drive = CanDrive(drive_config(channel, receive_thread=False), clock=sim.clock,
                         sleep=sim.sleep)
        with drive, listener(channel) as bus:
            drive.activate()
            drive.write(uniform(0.3, 0.0))
            nodes.silence(7)
            sim.sleep(0.4)
            with pytest.raises(DriveFaultError):
                drive.write(uniform(0.3, 0.0))
            nodes.silence(7, False)
            drive.deactivate()
            drive.activate()
            _setpoint_frames(bus)  # activate sent every axis its held set-point
            drive.write(uniform(0.3, 0.0))  # as before the fault, but the fault's stop sent 0
            assert sorted(_setpoint_frames(bus)) == [0, 1, 2, 3]
            sim.sleep(0.02)
            assert all(nodes.node(n).input_vel > 0 for n in cp.DEFAULT_DRIVE_NODE_IDS)
