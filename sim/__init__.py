"""The simulated world: field geometry, camera model, 4WS kinematics, the pybullet world and
a batched numpy simulator of the same world.

Nothing is imported eagerly: ``import sim`` must not pull in pybullet, because the fast
simulator and the geometry are used on machines without the ``sim`` extra.
"""
