"""The CAN drive in the simulator: simulated motor controllers that move the pybullet robot.

The control loop's drive is a real :class:`hal.can_drive.CanDrive`; the simulated nodes
(:mod:`hal.can_sim_node`) on the same (virtual) bus are an *external plant*: each physics step
they hand their axis outputs (drive axes turns/s, steering axes turns) to
:meth:`sim.world.PybulletWorld.apply_module_command` and report the joints measured by
:meth:`~sim.world.PybulletWorld.module_states` back in their encoder estimates. So the same CAN
code as on the robot runs in the simulator, in lock-step simulated time::

    world = PybulletWorld(WorldConfig())
    drive, clock = make_can_sim(world, CanDriveConfig(channel="sim"))
    with drive:                      # configure waits for heartbeats: the clock steps the world
        drive.activate()
        t = clock.time_ns()
        while ...:
            drive.write(cmd)
            t += period_ns
            clock.sleep_until(t)     # ticks the nodes and steps the physics
    clock.close()                    # closes the nodes' bus (not the world)

:class:`CanPybulletClock` has the interface of :class:`hal.pybullet_backends.SimClock`
(``time_ns``, ``sleep``, ``sleep_until``, ``events``, ``drain_events``), so the robot loop takes
it as its clock. The drive runs in poll mode (``receive_thread=False``) on this clock.

pybullet is only imported by :mod:`sim.world`, when the caller creates the world.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hal.can_drive import TWO_PI, CanDrive, CanDriveConfig
from hal.can_sim_node import SimAxisConfig, SimMotorControllers, default_nodes
from hal.pybullet_backends import SimClock


class CanPybulletClock(SimClock):
    """Lock-step clock that ticks the simulated CAN nodes and steps the world (a
    :class:`~hal.pybullet_backends.SimClock` whose every physics step also runs the nodes).

    Args:
        world: a :class:`sim.world.PybulletWorld` (not closed by this class).
        config: the drive's config (bus, node ids, wheel radius, gear ratios).
        node_config: behaviour of the simulated axes (watchdog, rates).
        robot: which robot of the world the nodes drive.
    """

    def __init__(self, world, config: CanDriveConfig, node_config: SimAxisConfig | None = None,
                 robot: str = "learner") -> None:
        super().__init__(world)
        self.robot = robot
        self.config = config
        self.nodes = SimMotorControllers(
            default_nodes(config.drive_node_ids, config.steer_node_ids),
            interface=config.interface, channel=config.channel, bitrate=config.bitrate,
            config=node_config)
        for node in self.nodes.nodes.values():
            node.external_plant = True
        self._drive = [self.nodes.node(n) for n in config.drive_node_ids]
        self._steer = [self.nodes.node(n) for n in config.steer_node_ids]
        self._k_v = config.drive_gear_ratio / (TWO_PI * config.wheel_radius_m)
        self._k_s = config.steer_gear_ratio / TWO_PI
        self._measure(0.0)
        self.nodes.tick(self.world.time_ns / 1e9)

    def _measure(self, dt: float) -> None:
        speed, steer = self.world.module_states(self.robot)
        for node, v in zip(self._drive, speed):
            vel = float(v) * self._k_v
            node.set_measured(node.pos_turns + vel * dt, vel)
        for node, a in zip(self._steer, steer):
            node.set_measured(float(a) * self._k_s, 0.0)

    def _apply(self) -> None:
        speed = np.array([n.output() / self._k_v for n in self._drive])
        steer = np.array([n.output() / self._k_s for n in self._steer])
        self.world.apply_module_command(self.robot, speed, steer)

    def step_once(self) -> list[str]:
        """One physics step: nodes -> joints, physics, joints -> nodes, nodes tick."""
        dt = self.world.config.physics_step_s
        self._apply()
        before = len(self.world.event_log)
        names = self.world.step(dt)
        self.events.extend(self.world.event_log[before:])
        self._measure(dt)
        self.nodes.tick(self.world.time_ns / 1e9)
        return names

    def sleep_until(self, deadline_ns: int) -> list[str]:
        """Step until ``time_ns() >= deadline_ns``; returns the events seen."""
        names: list[str] = []
        while self.world.time_ns < deadline_ns:
            names.extend(self.step_once())
        return names


    def close(self) -> None:
        """Close the nodes' bus (the world belongs to its creator)."""
        self.nodes.close()


def make_can_sim(world, config: CanDriveConfig | None = None,
                 node_config: SimAxisConfig | None = None,
                 robot: str = "learner") -> tuple[CanDrive, CanPybulletClock]:
    """A :class:`CanDrive` and the lock-step clock whose simulated nodes move ``robot``.

    ``config`` defaults to the virtual channel ``"soccerbot-sim"``; it is forced to poll mode
    (``receive_thread=False``). Close the drive first, then the clock.
    """
    config = config or CanDriveConfig(channel="soccerbot-sim")
    if config.interface != "virtual":
        raise ValueError(f"the simulated nodes run in this process: use interface 'virtual', "
                         f"got {config.interface!r}")
    config = dataclasses.replace(config, receive_thread=False)
    clock = CanPybulletClock(world, config, node_config, robot)
    drive = CanDrive(config, clock=clock.time_ns, sleep=clock.sleep)
    return drive, clock
