"""Shared pytest fixtures of the CAN tests: unique virtual channels and a bus leak check."""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable

import can
import pytest

from hal.can_drive import CanDrive, CanDriveConfig
from hal.can_sim_node import SimAxisConfig, SimMotorControllers

__all__ = ["FAST_NODES", "can_drive", "channel", "drive_config", "eventually", "listener",
           "no_bus_left_open", "nodes"]

#: Short timeouts keep the fault tests fast (heartbeats stay at 10 Hz).
FAST_NODES = SimAxisConfig(watchdog_timeout_s=0.15)


def drive_config(channel: str, **overrides) -> CanDriveConfig:
    values = dict(channel=channel, heartbeat_timeout_s=0.25, configure_timeout_s=1.0,
                  activate_timeout_s=0.6)
    values.update(overrides)
    return CanDriveConfig(**values)


@pytest.fixture
def channel() -> str:
    """A virtual channel name no other test uses (no cross-talk)."""
    return f"test-{uuid.uuid4().hex}"


def _open_buses() -> set[int]:
    from can.interfaces import virtual

    return {id(q) for queues in virtual.channels.values() for q in queues}


@pytest.fixture(autouse=True)
def no_bus_left_open():
    """Fail a test that leaves a virtual bus open (every bus must be shut down)."""
    before = _open_buses()
    yield
    from can.interfaces import virtual

    left = {name: len(qs) for name, qs in virtual.channels.items()
            if any(id(q) not in before for q in qs)}
    assert not left, f"virtual CAN buses left open: {left}"


@pytest.fixture
def nodes(channel):
    with SimMotorControllers(channel=channel, config=FAST_NODES) as sim:
        sim.start()
        yield sim


@pytest.fixture
def can_drive(channel, nodes):
    """A configured CanDrive talking to the simulated nodes on a fresh virtual channel."""
    drive = CanDrive(drive_config(channel))
    drive.configure()
    yield drive
    drive.close()


def listener(channel: str, **kwargs) -> can.BusABC:
    return can.Bus(interface="virtual", channel=channel, receive_own_messages=False, **kwargs)


def eventually(condition: Callable[[], bool], timeout_s: float = 3.0,
               between: Callable[[], None] | None = None) -> bool:
    """Poll ``condition`` (calling ``between`` in the gaps) until true or ``timeout_s`` passed.

    The bound is generous on purpose: threads on a loaded machine may be starved; exact
    timing is tested in lock-step simulated time instead.
    """
    end = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > end:
            return False
        if between is not None:
            between()
        time.sleep(0.005)
    return True
