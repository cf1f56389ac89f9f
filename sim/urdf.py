"""The one URDF of both 4WS robots (learner and goalkeeper), generated from :mod:`spec.field`.

The shipped files ``sim/data/robot4ws.urdf`` (the keeper; the learner with
``WorldConfig.learner_pocket=False``) and ``sim/data/learner4ws.urdf`` (the learner, with its
ball pocket) are the output of :func:`robot_urdf`; a test checks that they agree, so the
geometry lives only in ``spec/field.py``. Regenerate them with ``python -m sim.urdf``.

Structure (link frames):
    * ``chassis`` (the base link): a box ``ROBOT_LENGTH_M x ROBOT_WIDTH_M x ROBOT_HEIGHT_M``
      whose frame is at the box's centre, ``CHASSIS_CENTRE_Z_M`` above the ground when the
      robot stands on its wheels. Its front face (+x) is the flat bumper that pushes the ball.
    * per module ``<name>_steer``: a revolute joint about z at the module position
      (:data:`~spec.field.MODULE_POSITIONS_M`), at the wheel-axle height, limited to
      ``+-MODULE_STEER_LIMIT_RAD``; positive = to the left.
    * per module ``<name>_wheel``: a continuous joint about the steering link's y axis;
      positive rotation rolls the wheel forward (rim speed = rate * WHEEL_RADIUS_M).
    * the learner's only (``pocket=True``), after the modules (so the module joints keep
      their indices 0..7): ``guide_left`` and ``guide_right``, fixed links carrying a box
      ``POCKET_GUIDE_LENGTH_M x POCKET_GUIDE_THICKNESS_M x POCKET_GUIDE_HEIGHT_M`` each, from
      the front bumper face forward at the chassis' front corners, flush with its sides and
      its underside (:data:`sim.rules.POCKET_GUIDES`; low enough for the camera not to see
      them, :data:`spec.field.POCKET_GUIDE_HEIGHT_M`): the ball pocket. Fixed
      links, not extra shapes of the chassis link, so contacts say which part touched.

Colours are not in the file: the world sets them per robot at load time.
"""

from __future__ import annotations

from pathlib import Path

from spec.field import (
    MODULE_POSITIONS_M,
    MODULE_STEER_LIMIT_RAD,
    POCKET_GUIDE_HEIGHT_M,
    POCKET_GUIDE_LENGTH_M,
    POCKET_GUIDE_THICKNESS_M,
    ROBOT_CLEARANCE_M,
    ROBOT_HEIGHT_M,
    ROBOT_LENGTH_M,
    ROBOT_MASS_KG,
    ROBOT_WIDTH_M,
    WHEEL_RADIUS_M,
    WHEEL_WIDTH_M,
)

#: Module names in the order of hal.types.MODULE_NAMES (sim imports nothing of ours).
URDF_MODULE_NAMES = ("front_left", "front_right", "rear_left", "rear_right")
CHASSIS_CENTRE_Z_M = ROBOT_CLEARANCE_M + ROBOT_HEIGHT_M / 2
WHEEL_MASS_KG = 0.15
STEER_LINK_MASS_KG = 0.05
#: Chassis mass so that the whole robot weighs ROBOT_MASS_KG.
CHASSIS_MASS_KG = ROBOT_MASS_KG - 4 * (WHEEL_MASS_KG + STEER_LINK_MASS_KG)
URDF_PATH = Path(__file__).with_name("data") / "robot4ws.urdf"
LEARNER_URDF_PATH = Path(__file__).with_name("data") / "learner4ws.urdf"
GUIDE_MASS_KG = 0.05  #: each pocket guide; the learner's chassis is lighter by both
GUIDE_NAMES = ("guide_left", "guide_right")


def yaw_inertia_kgm2(pocket: bool = False) -> float:
    """The robot's moment of inertia about the vertical axis through the chassis centre
    (kg m^2), as the URDF's links give it: the chassis box, each wheel module (steering link
    and wheel) as a point mass at its position, and with ``pocket`` the two guide boxes."""
    chassis = CHASSIS_MASS_KG - (2 * GUIDE_MASS_KG if pocket else 0.0)
    total = chassis * (ROBOT_LENGTH_M ** 2 + ROBOT_WIDTH_M ** 2) / 12
    total += sum((WHEEL_MASS_KG + STEER_LINK_MASS_KG) * (x * x + y * y)
                 for x, y in MODULE_POSITIONS_M)
    if pocket:
        gl, gt = POCKET_GUIDE_LENGTH_M, POCKET_GUIDE_THICKNESS_M
        x, y = ROBOT_LENGTH_M / 2 + gl / 2, ROBOT_WIDTH_M / 2 - gt / 2
        total += 2 * GUIDE_MASS_KG * ((gl * gl + gt * gt) / 12 + x * x + y * y)
    return total


def _box_inertia(m: float, x: float, y: float, z: float) -> str:
    ixx, iyy, izz = m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12
    return f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>'


def _module(name: str, x: float, y: float) -> str:
    z = WHEEL_RADIUS_M - CHASSIS_CENTRE_Z_M
    r, w = WHEEL_RADIUS_M, WHEEL_WIDTH_M
    i_axle = WHEEL_MASS_KG * r * r / 2
    i_diam = WHEEL_MASS_KG * (3 * r * r + w * w) / 12
    lim = MODULE_STEER_LIMIT_RAD
    return f"""
  <link name="{name}_steer">
    <inertial><mass value="{STEER_LINK_MASS_KG}"/>
      <inertia ixx="2e-5" ixy="0" ixz="0" iyy="2e-5" iyz="0" izz="2e-5"/></inertial>
  </link>
  <joint name="{name}_steer" type="revolute">
    <parent link="chassis"/><child link="{name}_steer"/>
    <origin xyz="{x:.6g} {y:.6g} {z:.6g}" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="{-lim:.9g}" upper="{lim:.9g}" effort="5" velocity="10"/>
    <dynamics damping="0.01" friction="0"/>
  </joint>
  <link name="{name}_wheel">
    <inertial><mass value="{WHEEL_MASS_KG}"/>
      <inertia ixx="{i_diam:.6g}" ixy="0" ixz="0" iyy="{i_axle:.6g}" iyz="0" izz="{i_diam:.6g}"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="{r}" length="{w}"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="{r}"/></geometry></collision>
  </link>
  <joint name="{name}_wheel" type="continuous">
    <parent link="{name}_steer"/><child link="{name}_wheel"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0.001" friction="0"/>
  </joint>"""


def _guide(name: str, side: float) -> str:
    gl, gt, h = POCKET_GUIDE_LENGTH_M, POCKET_GUIDE_THICKNESS_M, POCKET_GUIDE_HEIGHT_M
    x, y = ROBOT_LENGTH_M / 2 + gl / 2, side * (ROBOT_WIDTH_M / 2 - gt / 2)
    z = ROBOT_CLEARANCE_M + h / 2 - CHASSIS_CENTRE_Z_M  # underside flush with the chassis'
    box = f'<box size="{gl:.6g} {gt:.6g} {h:.6g}"/>'
    return f"""
  <link name="{name}">
    <inertial><mass value="{GUIDE_MASS_KG}"/>
      {_box_inertia(GUIDE_MASS_KG, gl, gt, h)}</inertial>
    <visual><geometry>{box}</geometry></visual>
    <collision><geometry>{box}</geometry></collision>
  </link>
  <joint name="{name}" type="fixed">
    <parent link="chassis"/><child link="{name}"/>
    <origin xyz="{x:.6g} {y:.6g} {z:.6g}" rpy="0 0 0"/>
  </joint>"""


def robot_urdf(pocket: bool = False) -> str:
    """The URDF text of the 4WS robot (no colours; see the module docstring); ``pocket``:
    the learner's, with the two ball-pocket guides."""
    lx, ly, lz = ROBOT_LENGTH_M, ROBOT_WIDTH_M, ROBOT_HEIGHT_M
    modules = "".join(
        _module(n, x, y) for n, (x, y) in zip(URDF_MODULE_NAMES, MODULE_POSITIONS_M)
    )
    guides = "".join(_guide(n, sd) for n, sd in zip(GUIDE_NAMES, (1.0, -1.0))) if pocket else ""
    mass = CHASSIS_MASS_KG - (2 * GUIDE_MASS_KG if pocket else 0.0)
    name = "soccerbot_4ws_learner" if pocket else "soccerbot_4ws"
    return f"""<?xml version="1.0"?>
<!-- Generated by sim/urdf.py from spec/field.py; do not edit by hand. -->
<robot name="{name}">
  <link name="chassis">
    <inertial><mass value="{mass:.6g}"/>
      {_box_inertia(mass, lx, ly, lz)}</inertial>
    <visual><geometry><box size="{lx} {ly} {lz}"/></geometry></visual>
    <collision><geometry><box size="{lx} {ly} {lz}"/></geometry></collision>
  </link>{modules}{guides}
</robot>
"""


def write_urdf(path: Path = URDF_PATH, pocket: bool = False) -> Path:
    """Write :func:`robot_urdf` to ``path`` (the shipped file by default)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(robot_urdf(pocket))
    return path


if __name__ == "__main__":
    print(f"wrote {write_urdf()}")
    print(f"wrote {write_urdf(LEARNER_URDF_PATH, pocket=True)}")
