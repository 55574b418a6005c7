"""`sim.physics: mujoco`: the base's motion over the floor from MuJoCo's physics.

The Robotino's body (11 kg, Ø370 mm: a uniform disc) moves in the floor's plane (two
slide joints and a hinge about the vertical). Each of its three omni wheels is a MuJoCo
velocity actuator on a site at the wheel's contact point, acting along the wheel's drive
direction only (the rollers roll freely across it): the force is `kv` times the
difference between the wheel's rim speed and the contact point's velocity along that
direction (the tyre's slip), clipped to the wheel's friction: set so that the body
driven forward can accelerate at `sim.body.traction_mm_s2` at most (sideways, with all
three wheels pushing, 15 % more). The wheels' rim speeds are the simulator's motor
model (velocity lag, acceleration limits: what the encoders count); what the body does
with them (inertia, the three forces, slip when they exceed the traction) is MuJoCo's,
integrated with its implicit-in-velocity integrator.

gridbt's kinematic body model (`sim.physics: gridbt`) adds slowly varying curving and
side slip; here the path is the physics' only (the odometry's errors stay the encoders').
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gridbt.control.kinematics import DEFAULT_GEOMETRY, OmniGeometry
from gridbt.errors import ConfigError
from gridbt.hw.interfaces import Pose

#: the lab's Robotino (1/2): about 11 kg, Ø370 mm
MASS_KG = 11.0
RADIUS_M = 0.185
#: the tyre's stiffness against slip, N per m/s at one wheel (a slip of 1 mm/s: 3 N)
KV_N_PER_M_S = 3000.0
#: MuJoCo steps at most this long, s
MAX_STEP_S = 0.002


def _model_xml(geom: OmniGeometry, traction_mm_s2: float) -> str:
    """The base as MJCF: the disc on its planar joints and one actuator per wheel."""
    rb = geom.base_radius_mm / 1000.0
    # three wheels at 120°, each at its friction limit, push the body forward (between two
    # wheels: 2·cos 30° = √3 of one) less than sideways (along one: 2 of one): the traction
    # is the weaker direction's, sideways it is 2/√3 = 1.15 of it
    force = MASS_KG * traction_mm_s2 / 1000.0 / math.sqrt(3.0)
    sites, actuators = [], []
    for i, a in enumerate(np.radians(geom.wheel_angles_deg)):
        sites.append(f'<site name="wheel{i}" pos="{rb * math.cos(a):.6f} '
                     f'{rb * math.sin(a):.6f} 0"/>')
        actuators.append(f'<velocity name="wheel{i}" site="wheel{i}" kv="{KV_N_PER_M_S:g}" '
                         f'gear="{-math.sin(a):.6f} {math.cos(a):.6f} 0 0 0 0" '
                         f'forcelimited="true" forcerange="{-force:.4f} {force:.4f}"/>')
    inertia = 0.5 * MASS_KG * RADIUS_M ** 2        # a uniform disc about its axis
    diag = f"{inertia / 2:.6f} {inertia / 2:.6f} {inertia:.6f}"
    return f"""<mujoco model="robotino base">
  <option timestep="{MAX_STEP_S}" gravity="0 0 0" integrator="implicitfast"/>
  <worldbody>
    <body name="base">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{MASS_KG}" diaginertia="{diag}"/>
      {' '.join(sites)}
    </body>
  </worldbody>
  <actuator>
    {' '.join(actuators)}
  </actuator>
</mujoco>"""


def load_physics() -> Any:
    """The mujoco module (one ConfigError line naming the extra when it is missing)."""
    from gridbt.hw.sim.mjrender import load_mujoco

    try:
        return load_mujoco()
    except ConfigError as exc:
        raise ConfigError("sim.physics", exc.message) from None


class MujocoBody:
    """The base in MuJoCo: `step` drives its wheels for a while and says where it went."""

    def __init__(self, start: Pose, traction_mm_s2: float,
                 geom: OmniGeometry = DEFAULT_GEOMETRY) -> None:
        self.mujoco = load_physics()
        self.geom = geom
        self.model = self.mujoco.MjModel.from_xml_string(_model_xml(geom, traction_mm_s2))
        self.data = self.mujoco.MjData(self.model)
        self.place(start)
        rb = geom.base_radius_mm / 1000.0
        a = np.radians(geom.wheel_angles_deg)
        #: robot velocity (m/s, m/s, rad/s) -> rim speeds (m/s), as gridbt.control.kinematics
        self._rim = np.stack([-np.sin(a), np.cos(a), np.full(3, rb)], axis=1)

    def place(self, pose: Pose) -> None:
        """Put the body at `pose` (mm, deg), at rest."""
        self.data.qpos[:] = (pose.x / 1000.0, pose.y / 1000.0, math.radians(pose.phi_deg))
        self.data.qvel[:] = 0.0
        self.mujoco.mj_forward(self.model, self.data)

    def halt(self, pose: Pose) -> None:
        """The body stopped where it was (against an obstacle): at rest at `pose`."""
        self.place(pose)

    def step(self, wheels: np.ndarray, dt: float) -> tuple[Pose, np.ndarray]:
        """Drive the wheels at the rim speeds of robot velocity `wheels` (mm/s, mm/s, deg/s)
        for dt s: the body's pose after it (mm, deg) and its mean velocity over the step in
        the robot frame at the step's middle heading (mm/s, mm/s, deg/s)."""
        v = np.array([wheels[0] / 1000.0, wheels[1] / 1000.0, math.radians(wheels[2])])
        self.data.ctrl[:] = self._rim @ v
        n = max(1, math.ceil(dt / MAX_STEP_S - 1e-9))
        self.model.opt.timestep = dt / n
        q0 = self.data.qpos.copy()
        for _ in range(n):
            self.mujoco.mj_step(self.model, self.data)
        q1 = self.data.qpos
        pose = Pose(float(q1[0]) * 1000.0, float(q1[1]) * 1000.0, math.degrees(float(q1[2])))
        mid = 0.5 * (q0[2] + q1[2])
        dx, dy = (q1[0] - q0[0]) * 1000.0, (q1[1] - q0[1]) * 1000.0
        c, s = math.cos(mid), math.sin(mid)
        mean = np.array([c * dx + s * dy, -s * dx + c * dy,
                         math.degrees(float(q1[2] - q0[2]))]) / dt
        return pose, mean


__all__ = ["MujocoBody", "load_physics"]
