"""The simulated motor-controller nodes, driven in lock-step time with tick()."""

from __future__ import annotations

import math
import time

import can
import pytest

from hal import can_protocol as cp
from hal.can_drive import CanDrive
from hal.can_sim_node import SimAxisConfig, SimAxisNode, SimMotorControllers
from tests.hal.can_fixtures import *  # noqa: F403  (pytest fixtures)
from tests.hal.can_fixtures import FAST_NODES, drive_config, eventually, listener
from tests.hal.drive_contract import uniform


def send(bus, msg):
    arb, data = cp.encode(msg)
    bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))


def drain(bus):
    out = []
    while (frame := bus.recv(timeout=0)) is not None:
        out.append(cp.decode(frame.arbitration_id, frame.data))
    return out


@pytest.fixture
def lockstep(channel):
    sim = SimMotorControllers({0: "drive", 4: "steer"}, channel=channel,
                              config=SimAxisConfig(watchdog_timeout_s=0.1))
    host = listener(channel)
    yield sim, host
    host.shutdown()
    sim.close()


def run(sim, host, t0, t1, dt=0.01, feed=()):
    t = t0
    while t < t1 - 1e-9:
        for msg in feed:
            send(host, msg)
        t += dt
        sim.tick(t)
    return t


def test_closed_loop_is_refused_while_an_error_is_set():
    node = SimAxisNode(0, "drive")
    node.handle(cp.SetAxisState(0, cp.AxisState.CLOSED_LOOP_CONTROL), 0.0)
    assert node.state == cp.AxisState.CLOSED_LOOP_CONTROL
    node.handle(cp.Estop(0), 0.1)
    assert node.state == cp.AxisState.IDLE and node.axis_error & cp.AxisError.ESTOP_REQUESTED
    node.handle(cp.SetAxisState(0, cp.AxisState.CLOSED_LOOP_CONTROL), 0.2)
    assert node.state == cp.AxisState.IDLE
    node.handle(cp.ClearErrors(0), 0.3)
    node.handle(cp.SetAxisState(0, cp.AxisState.CLOSED_LOOP_CONTROL), 0.3)
    assert node.state == cp.AxisState.CLOSED_LOOP_CONTROL


def test_drive_velocity_follows_a_first_order_response():
    cfg = SimAxisConfig(watchdog_timeout_s=0)
    node = SimAxisNode(0, "drive", cfg)
    node.advance(0.0)
    node.handle(cp.SetAxisState(0, cp.AxisState.CLOSED_LOOP_CONTROL), 0.0)
    node.handle(cp.SetInputVel(0, 2.0), 0.0)
    node.advance(cfg.velocity_time_constant_s)
    assert node.vel_turns_s == pytest.approx(2.0 * (1 - math.exp(-1)), rel=1e-9)
    node.advance(10 * cfg.velocity_time_constant_s)
    assert node.vel_turns_s == pytest.approx(2.0, rel=1e-3)


def test_steering_reaches_target_and_is_held_at_its_limit():
    cfg = SimAxisConfig(watchdog_timeout_s=0)
    node = SimAxisNode(4, "steer", cfg)
    node.advance(0.0)
    node.handle(cp.SetAxisState(4, cp.AxisState.CLOSED_LOOP_CONTROL), 0.0)
    node.handle(cp.SetInputPos(4, 0.05), 0.0)
    for k in range(1, 101):
        node.advance(k * 0.01)
    assert node.pos_turns == pytest.approx(0.05, abs=1e-4)
    node.handle(cp.SetInputPos(4, 3.0), 1.0)
    for k in range(101, 301):
        node.advance(k * 0.01)
    assert node.pos_turns == pytest.approx(cfg.steer_limit_turns, abs=1e-6)


def test_lockstep_rates_are_10hz_heartbeat_and_100hz_estimates(lockstep):
    sim, host = lockstep
    run(sim, host, 0.0, 1.0, dt=0.001)
    got = drain(host)
    beats = [m for m in got if isinstance(m, cp.Heartbeat) and m.node_id == 0]
    estimates = [m for m in got if isinstance(m, cp.EncoderEstimates) and m.node_id == 0]
    assert len(beats) in (10, 11)
    assert len(estimates) in (100, 101)


def test_watchdog_idles_the_axis_when_setpoints_stop(lockstep):
    sim, host = lockstep
    send(host, cp.SetAxisState(0, cp.AxisState.CLOSED_LOOP_CONTROL))
    t = run(sim, host, 0.0, 0.5, feed=[cp.SetInputVel(0, 1.0)])
    assert sim.node(0).state == cp.AxisState.CLOSED_LOOP_CONTROL
    assert sim.node(0).vel_turns_s == pytest.approx(1.0, rel=1e-3)
    t = run(sim, host, t, t + 0.09)
    assert sim.node(0).state == cp.AxisState.CLOSED_LOOP_CONTROL  # within its 0.1 s
    run(sim, host, t, t + 0.03)
    node = sim.node(0)
    assert node.state == cp.AxisState.IDLE
    assert node.axis_error & cp.AxisError.WATCHDOG_TIMER_EXPIRED
    drain(host)
    run(sim, host, t + 0.03, t + 0.25)
    beat = [m for m in drain(host) if isinstance(m, cp.Heartbeat) and m.node_id == 0]
    assert beat[-1].axis_state == cp.AxisState.IDLE
    assert "WATCHDOG_TIMER_EXPIRED" in cp.error_names(beat[-1].axis_error)


def test_every_axis_goes_idle_when_the_controller_stops_sending(channel, nodes):
    drive = CanDrive(drive_config(channel))
    try:
        drive.configure()
        drive.activate()
        drive.write(uniform(0.2, 0.1))
        t0 = time.monotonic()
        assert eventually(lambda: all(n.state == cp.AxisState.IDLE
                                      for n in nodes.nodes.values()))
        assert time.monotonic() - t0 >= FAST_NODES.watchdog_timeout_s * 0.9
        for node in nodes.nodes.values():
            assert node.state == cp.AxisState.IDLE, node.node_id
            assert node.axis_error & cp.AxisError.WATCHDOG_TIMER_EXPIRED
    finally:
        drive.close()


def test_delayed_replies_arrive_late(lockstep):
    sim, host = lockstep
    sim.delay_replies(0, 0.05)
    run(sim, host, 0.0, 0.04, dt=0.01)
    assert not [m for m in drain(host) if m.node_id == 0]
    run(sim, host, 0.04, 0.07, dt=0.01)
    assert [m for m in drain(host) if m.node_id == 0]


def test_silenced_node_sends_nothing_but_others_do(lockstep):
    sim, host = lockstep
    sim.silence(4)
    run(sim, host, 0.0, 0.3)
    ids = {m.node_id for m in drain(host)}
    assert ids == {0}


def test_setpoints_get_one_estimate_each(lockstep):
    sim, host = lockstep
    send(host, cp.SetAxisState(0, cp.AxisState.CLOSED_LOOP_CONTROL))
    run(sim, host, 0.0, 0.05)
    drain(host)
    t = 0.05
    for k in range(20):
        send(host, cp.SetInputVel(0, 0.5))
        sim.tick(t + 0.0001)  # the node handles the set-point
        replies = [m for m in drain(host) if isinstance(m, cp.EncoderEstimates)
                   and m.node_id == 0]
        assert len(replies) == 1, k
        t += 0.01
        sim.tick(t)
        drain(host)
