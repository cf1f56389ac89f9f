"""Helpers that the tests and the benchmarks share: synthetic scenes with a real camera's
faults (:mod:`~sim.testing.scenes`), the two simulators played side by side
(:mod:`~sim.testing.agreement`), and the numpy oracles of the compiled kernels
(:mod:`~sim.testing.reference_projection`, :mod:`~sim.testing.numpy_physics`,
:mod:`~sim.testing.robot_contact`). Nothing in the robot's code path imports them.
"""
