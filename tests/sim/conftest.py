"""The simulator tests compare the compiled physics with its numpy oracle: importing the
oracle registers it as ``FastSim(physics="numpy")``."""

import sim.testing.numpy_physics  # noqa: F401
