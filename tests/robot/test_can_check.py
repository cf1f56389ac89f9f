"""``soccerbot can-check`` against simulated nodes on a virtual bus."""

from __future__ import annotations

import uuid

import pytest

from hal import can_protocol as cp
from hal.can_sim_node import SimMotorControllers
from robot.cli import main


@pytest.fixture
def bus_setup(tmp_path):
    channel = f"check-{uuid.uuid4().hex}"
    path = tmp_path / "robot.toml"
    path.write_text(f'[drive]\nbackend = "can"\ninterface = "virtual"\nchannel = "{channel}"\n'
                    "bitrate = 1000000\n")
    with SimMotorControllers(channel=channel) as nodes:
        nodes.start()
        yield nodes, path


def test_all_nodes_present_exits_zero(bus_setup, capsys):
    nodes, path = bus_setup
    assert main(["can-check", "--config", str(path), "--listen-s", "0.35"]) == 0
    out = capsys.readouterr().out
    assert "OK: all 8 nodes seen" in out
    assert "rear_right_steer" in out and "IDLE" in out and "bus load" in out


def test_missing_node_and_errors_are_named_and_exit_nonzero(bus_setup, capsys):
    nodes, path = bus_setup
    nodes.silence(5)
    nodes.inject_error(2, cp.AxisError.DC_BUS_UNDER_VOLTAGE)
    assert main(["can-check", "--config", str(path), "--listen-s", "0.35"]) == 1
    out = capsys.readouterr().out
    assert "MISSING: 1 of 8 nodes" in out and "node 5 (front_right_steer)" in out
    assert "node 2 (rear_left_drive): DC_BUS_UNDER_VOLTAGE" in out


def test_config_without_drive_table_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "robot.toml"
    path.write_text("[camera]\nbackend = 'fake'\n")
    assert main(["can-check", "--config", str(path)]) == 2
    assert "no [drive] table" in capsys.readouterr().err
