"""The world's MJCF, built in code from the hand's geometry (one definition: tilde_sdk.hand.geometry).

Frames: MuJoCo works in metres; the world frame is the hand frame (mm, tilde_sdk.hand.geometry) scaled to
metres and raised by the palm height, so the table top is the plane z = 0 and the palm sits at
z = palm_height. World x, y are hand x, y. The hand body is fixed; each fingertip is a sphere on its
own x/y/z slide joints inside it, driven by force-limited position servos (coupling.py) toward the FK
of the measured joints.

Visual groups: 0 scene and objects, 1 the hand's static body (palm, finger bases), 2 fingertips.
Geoms in group 1 never collide.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..hand.kinematics import HandKinematics
from .mjcf import MM, values

# Fingertip colours (RGB 0..1), the same as the stand-in camera's (sim/hand_camera.py).
FINGER_RGBA = (
    (0.90, 0.24, 0.24, 1.0),
    (0.24, 0.78, 0.24, 1.0),
    (0.24, 0.35, 0.90, 1.0),
    (0.90, 0.78, 0.16, 1.0),
)


@dataclass(frozen=True)
class CouplingConfig:
    """The compliant, force-limited fingertip coupling (see coupling.py for why these figures)."""

    stiffness_n_per_m: float = 400.0  # 0.4 N/mm: the soft finger's lateral stiffness
    damping_ratio: float = 1.0  # critically damped: settles in ~20 ms, no overshoot
    force_limit_n: float = 4.5  # per axis; the paper's lateral force at 10 mm actuation (4.51 N)
    tip_mass_kg: float = 0.010  # the moving part of a finger (platform, tip, a share of the legs)
    # The servo target slews toward the commanded one at most this fast (tip speed). The actuators
    # run 28 mm/s (firmware/sim/models/actuator_plant.hpp), ~3x that at the tip, so FK of measured
    # joints never hits it; it keeps a far target (set_fingertip_targets) from flinging the tip into
    # an obstacle at metres per second, whose impact would exceed the force limit.
    max_speed_mm_s: float = 250.0
    slew_period_s: float = 0.002  # how often the slewed target is updated while it moves

    @property
    def damping_ns_per_m(self) -> float:
        return 2.0 * self.damping_ratio * float(np.sqrt(self.stiffness_n_per_m * self.tip_mass_kg))


@dataclass(frozen=True)
class TipConfig:
    """A rubber-coated sphere: high friction, a soft contact."""

    radius_mm: float = 7.0
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)  # sliding, torsional, rolling
    # Contact time constant 6 ms, averaged with the other geom's 2 ms: a damped skin that gives
    # ~0.6 mm under the 4.5 N force limit (a firm rubber coat), against ~0.2 mm for hard pairs.
    solref: tuple[float, float] = (0.006, 1.0)
    solimp: tuple[float, float, float] = (0.9, 0.95, 0.002)


@dataclass(frozen=True)
class WorldConfig:
    """Everything the world's model depends on besides the task."""

    timestep_s: float = 0.001  # 1 kHz physics: small, stiff contacts stay stable
    coupling: CouplingConfig = field(default_factory=CouplingConfig)
    tip: TipConfig = field(default_factory=TipConfig)
    # How far a fingertip at full stroke (all three joints at the stroke end) would sink below the
    # table top: > 0 so the fingers can press on the table (the coupling then limits the force).
    press_mm: float = 4.0
    palm_height_mm: float | None = None  # None: from the geometry, press_mm and the tip radius
    table_friction: float = 0.4
    # Every other geom's contact softness (MuJoCo averages a pair's figures): firm, 2 ms.
    contact_solref: tuple[float, float] = (0.002, 1.0)
    camera_fovy_deg: float = 60.0
    camera_size: tuple[int, int] = (240, 320)  # (height, width)

    def palm_height(self, kin: HandKinematics) -> float:
        """Palm height above the table top, mm."""
        if self.palm_height_mm is not None:
            return self.palm_height_mm
        g = kin.geometry
        reach = g.home_depth_mm + g.stroke_mm + g.tip_offset_mm  # FK depth of the tip at full stroke
        return reach + self.tip.radius_mm - self.press_mm


def build_mjcf(kin: HandKinematics, config: WorldConfig, task_xml: str = "", task_assets: str = "") -> str:
    """The world's MJCF text: table, hand (palm, in-hand camera, four fingertips), `task_xml` bodies."""
    g = kin.geometry
    c = config.coupling
    t = config.tip
    palm_z = config.palm_height(kin) * MM
    home = kin.home() * MM  # (4, 3) hand frame, m
    h, w = config.camera_size
    bases = []
    tips = []
    acts = []
    for f in range(len(home)):
        cx, cy = kin.centres[f][:2] * MM
        # The finger's body seen from below: a disc around its towers (visual only).
        bases.append(
            f'<geom name="finger{f}_base" type="cylinder" group="1" contype="0" conaffinity="0" '
            f'size="{values((g.base_radius_mm + 4.0) * MM)} 0.003" pos="{values((cx, cy, -0.003))}" '
            f'rgba="0.25 0.25 0.28 1"/>'
        )
        joints = "".join(
            f'<joint name="tip{f}_{a}" type="slide" axis="{ax}" armature="0.0005" limited="false"/>'
            for a, ax in (("x", "1 0 0"), ("y", "0 1 0"), ("z", "0 0 1"))
        )
        tips.append(
            f'<body name="tip{f}" pos="{values(home[f])}" gravcomp="1">{joints}'
            f'<geom name="tip{f}" type="sphere" size="{values(t.radius_mm * MM)}" mass="{values(c.tip_mass_kg)}" '
            f'group="2" condim="4" friction="{values(t.friction)}" solref="{values(t.solref)}" '
            f'solimp="{values(t.solimp)}" '
            f'rgba="{values(FINGER_RGBA[f])}"/>'
            f'<site name="tip{f}" size="0.001"/></body>'
        )
        for a in "xyz":
            acts.append(
                f'<position name="tip{f}_{a}" joint="tip{f}_{a}" kp="{values(c.stiffness_n_per_m)}" '
                f'kv="{values(c.damping_ns_per_m)}" forcerange="{values((-c.force_limit_n, c.force_limit_n))}"/>'
            )
    return f"""<mujoco model="tilde_world">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{values(config.timestep_s)}" integrator="implicitfast" cone="elliptic" impratio="5"/>
  <default><geom solref="{values(config.contact_solref)}"/></default>
  <visual>
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="{max(w, 640)}" offheight="{max(h, 480)}" fovy="{values(config.camera_fovy_deg)}"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.78 0.76 0.72"
             rgb2="0.70 0.68 0.64"/>
    <material name="table" texture="grid" texrepeat="20 20" texuniform="false"/>
    {task_assets}
  </asset>
  <worldbody>
    <light name="palm_light" pos="0 0 {values(palm_z)}" dir="0 0 -1" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <geom name="table" type="plane" size="0.3 0.3 0.01" material="table"
          friction="{values(config.table_friction)} 0.005 0.0001"/>
    <body name="hand" pos="0 0 {values(palm_z)}">
      <camera name="in_hand" pos="0 0 0" mode="fixed" fovy="{values(config.camera_fovy_deg)}"/>
      <geom name="palm" type="cylinder" group="1" contype="0" conaffinity="0"
            size="{values((g.finger_radius_mm + g.base_radius_mm + 6.0) * MM)} 0.002" pos="0 0 0.004"
            rgba="0.2 0.2 0.22 1"/>
      {"".join(bases)}
      {"".join(tips)}
    </body>
    {task_xml}
  </worldbody>
  <actuator>
    {"".join(acts)}
  </actuator>
</mujoco>
"""
