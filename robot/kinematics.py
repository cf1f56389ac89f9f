"""4-wheel-steering kinematics of the robot (public face).

The pure functions live in :mod:`sim.kinematics` so that the fast simulator (package ``sim``,
which imports nothing of ours) uses exactly the same arithmetic; this module is where users of
the robot stack look for them. See that module for the conventions.
"""

from sim.kinematics import (
    ACTION_BY_NAME,
    ACTIONS,
    NUM_ACTIONS,
    Action,
    action_index,
    action_to_modules,
    action_to_twist,
    integrate_pose,
    modules_to_twist,
    twist_of_action,
    twist_to_modules,
    wrap_angle,
)

__all__ = [
    "ACTIONS",
    "ACTION_BY_NAME",
    "NUM_ACTIONS",
    "Action",
    "action_index",
    "action_to_modules",
    "action_to_twist",
    "integrate_pose",
    "modules_to_twist",
    "twist_of_action",
    "twist_to_modules",
    "wrap_angle",
]
