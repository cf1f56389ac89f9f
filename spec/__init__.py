"""What every part of the stack agrees on, defined once: the field and the robot's geometry and
limits (:mod:`spec.field`), the action table and the 4-wheel-steering kinematics
(:mod:`spec.kinematics`), the layout of the 20 image features (:mod:`spec.features`), and the
one way numba kernels are compiled (:mod:`spec.numba_jit`).

This package imports nothing of ours (numpy, and numba for the compile helper), so that the
simulators, perception, the learner, the HAL drivers and safety all import it without
importing each other.
"""
