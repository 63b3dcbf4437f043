"""MJCF of the articulated UAM, built from :class:`~pipeline.robot.params.UAMParams`.

Menagerie style: default classes, separate visual (group 2, no contacts) and
collision (group 3) geoms, explicit inertials, finger pads as their own geoms
so the normal force on each pad can be read, and a ``hover`` keyframe.

The base is a free body actuated only by a collective thrust along its body z
axis and three body moments (site transmission on ``thrust_site``, each with
limits and a first-order rotor lag), so roll and pitch arise from acceleration
exactly as in a real quadrotor.  The arm joints are position servos; the
torques they apply act between links, so the base feels the arm's reaction.

Use :func:`uam_spec` to get an ``MjSpec`` to attach into a scene (the scene
compiler does that) or :func:`standalone_model` for the robot over a floor.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline import constants as C
from pipeline.mj import mujoco
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams

PHYSICS_TIMESTEP = C.PHYSICS_TIMESTEP  # s (500 Hz); the controller runs at this rate too
HOVER_HEIGHT = 1.0
HOVER_ARM = (0.5, 0.6, 0.0)


def _f(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in np.atleast_1d(values))


def _rod_inertia(mass: float, length: float, radius: float) -> tuple[float, float, float]:
    """Diagonal inertia of a solid rod along z about its centre."""
    ixx = mass * (3 * radius**2 + length**2) / 12.0
    return ixx, ixx, 0.5 * mass * radius**2


def camera_base_xyaxes(tilt_deg: float = 35.0) -> str:
    """Camera axes looking forward (+x) and ``tilt_deg`` below the horizon."""
    a = math.radians(tilt_deg)
    return _f([0, -1, 0, math.sin(a), 0, math.cos(a)])


def uam_xml(params: UAMParams = DEFAULT_PARAMS) -> str:
    """MJCF string of the UAM alone (its worldbody holds only ``uam_base``)."""
    p = params
    jl = p.joint_limits
    r = p.rotor_arm
    l1i = _rod_inertia(p.link1_mass, p.l1, 0.015)
    l2i = _rod_inertia(p.link2_mass, p.l2, 0.015)
    wi = _rod_inertia(p.wrist_mass, 0.06, 0.03)
    rotors_vis = "\n".join(
        f'        <geom class="uam_visual" type="cylinder" size="{p.rotor_radius} 0.004" '
        f'pos="{sx * r} {sy * r} 0.035" rgba="0.6 0.6 0.65 0.5"/>\n'
        f'        <geom class="uam_visual" type="capsule" size="0.008" '
        f'fromto="0 0 0.01 {sx * r} {sy * r} 0.02" rgba="0.15 0.15 0.15 1"/>\n'
        f'        <geom class="uam_visual" type="cylinder" size="0.016 0.015" '
        f'pos="{sx * r} {sy * r} 0.02" rgba="0.1 0.1 0.1 1"/>'
        for sx in (1, -1)
        for sy in (1, -1)
    )
    rotors_col = "\n".join(
        f'        <geom class="uam_collision" name="uam_rotor_{i}" type="cylinder" '
        f'size="{p.rotor_radius + 0.005} 0.02" pos="{sx * r} {sy * r} 0.03"/>'
        for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)])
    )
    fingers = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        fingers.append(
            f"""
            <body name="uam_finger_{side}" pos="0 {sign * p.pad_gap:.6g} -0.035">
              <inertial pos="0 {sign * 0.008:.4g} -0.035" mass="{p.finger_mass}"
                        diaginertia="8e-6 8e-6 2e-6"/>
              <joint name="finger_{side}" type="slide" axis="0 {sign:.0f} 0"
                     range="0 {p.finger_travel}" armature="0.02" damping="0.5"/>
              <geom class="uam_visual" type="box" size="0.011 0.004 0.035"
                    pos="0 {sign * 0.008:.4g} -0.035" rgba="0.25 0.25 0.3 1"/>
              <geom class="uam_collision" name="uam_finger_{side}_col" type="box"
                    size="0.011 0.004 0.03" pos="0 {sign * 0.009:.4g} -0.03"/>
              <geom class="uam_pad" name="pad_{side}" type="box" size="0.012 0.002 0.02"
                    pos="0 {sign * 0.002:.4g} {-(p.tcp_offset - 0.035):.6g}"/>
            </body>"""
        )
    return f"""<mujoco model="uam">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="uam">
      <joint damping="{p.joint_damping}" armature="{p.joint_armature}"/>
      <default class="uam_visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="uam_collision">
        <geom contype="1" conaffinity="1" group="3" density="0" rgba="0.8 0.2 0.2 0.4"/>
      </default>
      <default class="uam_pad">
        <geom contype="1" conaffinity="1" group="3" density="0" condim="4" priority="1"
              friction="{p.pad_friction} 0.02 0.002" solref="0.004 1" rgba="0.9 0.5 0.1 1"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="{C.BASE_BODY}" pos="0 0 {HOVER_HEIGHT}" childclass="uam">
      <freejoint name="{C.BASE_JOINT}"/>
      <inertial pos="{_f(p.base_com)}" mass="{p.base_mass}"
                diaginertia="{_f(p.base_inertia)}"/>
      <site name="{C.THRUST_SITE}" pos="0 0 0" size="0.01" group="4"/>
      <site name="uam_imu" pos="0 0 0" size="0.01" group="4"/>
      <geom class="uam_visual" type="box" size="0.08 0.06 0.03" rgba="0.2 0.3 0.55 1"/>
      <geom class="uam_visual" type="box" size="0.05 0.04 0.015" pos="0 0 -0.04"
            rgba="0.85 0.85 0.2 1"/>
{rotors_vis}
      <geom class="uam_collision" name="uam_body_col" type="box" size="0.09 0.07 0.05"/>
{rotors_col}
      <camera name="{C.CAMERA_BASE}" pos="0.10 0 -0.03" xyaxes="{camera_base_xyaxes()}"
              fovy="80"/>
      <body name="uam_link1" pos="{_f(p.shoulder_pos)}">
        <inertial pos="0 0 {-p.l1 / 2}" mass="{p.link1_mass}" diaginertia="{_f(l1i)}"/>
        <joint name="{C.ARM_JOINTS[0]}" axis="0 -1 0"
               range="{jl.lower[0]} {jl.upper[0]}"/>
        <geom class="uam_visual" type="capsule" size="0.015" fromto="0 0 0 0 0 {-p.l1}"
              rgba="0.75 0.75 0.78 1"/>
        <geom class="uam_collision" name="uam_link1_col" type="capsule" size="0.016"
              fromto="0 0 -0.03 0 0 {-p.l1 + 0.01}"/>
        <body name="uam_link2" pos="0 0 {-p.l1}">
          <inertial pos="0 0 {-p.l2 / 2}" mass="{p.link2_mass}" diaginertia="{_f(l2i)}"/>
          <joint name="{C.ARM_JOINTS[1]}" axis="0 -1 0"
                 range="{jl.lower[1]} {jl.upper[1]}"/>
          <geom class="uam_visual" type="capsule" size="0.014" fromto="0 0 0 0 0 {-p.l2}"
                rgba="0.75 0.75 0.78 1"/>
          <geom class="uam_visual" type="cylinder" size="0.02 0.022" quat="0.7071 0.7071 0 0"
                rgba="0.2 0.2 0.2 1"/>
          <geom class="uam_collision" name="uam_link2_col" type="capsule" size="0.015"
                fromto="0 0 -0.03 0 0 {-p.l2 + 0.01}"/>
          <body name="uam_wrist" pos="0 0 {-p.l2}">
            <inertial pos="0 0 -0.03" mass="{p.wrist_mass}" diaginertia="{_f(wi)}"/>
            <joint name="{C.ARM_JOINTS[2]}" axis="0 0 1"
                   range="{jl.lower[2]} {jl.upper[2]}"/>
            <geom class="uam_visual" type="box" size="0.02 0.06 0.0175" pos="0 0 -0.0175"
                  rgba="0.2 0.2 0.25 1"/>
            <geom class="uam_collision" name="uam_palm_col" type="box" size="0.02 0.06 0.0175"
                  pos="0 0 -0.0175"/>
            <site name="{C.TCP_SITE}" pos="0 0 {-p.tcp_offset}" size="0.006" group="4"/>
            <camera name="{C.CAMERA_WRIST}" pos="0.045 0 -0.01" xyaxes="0 -1 0 0.9397 0 -0.342"
                    fovy="90"/>
            {"".join(fingers)}
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="{C.BASE_BODY}" body2="uam_link2"/>
    <exclude body1="uam_link2" body2="uam_finger_left"/>
    <exclude body1="uam_link2" body2="uam_finger_right"/>
    <exclude body1="uam_finger_left" body2="uam_finger_right"/>
  </contact>
  <actuator>
    <general name="thrust" site="{C.THRUST_SITE}" gear="0 0 1 0 0 0" dyntype="filter"
             dynprm="{p.thrust_time_constant}" ctrlrange="0 {p.max_thrust}"/>
    <general name="moment_x" site="{C.THRUST_SITE}" gear="0 0 0 1 0 0" dyntype="filter"
             dynprm="{p.thrust_time_constant}" ctrlrange="{-p.max_moment[0]} {p.max_moment[0]}"/>
    <general name="moment_y" site="{C.THRUST_SITE}" gear="0 0 0 0 1 0" dyntype="filter"
             dynprm="{p.thrust_time_constant}" ctrlrange="{-p.max_moment[1]} {p.max_moment[1]}"/>
    <general name="moment_z" site="{C.THRUST_SITE}" gear="0 0 0 0 0 1" dyntype="filter"
             dynprm="{p.thrust_time_constant}" ctrlrange="{-p.max_moment[2]} {p.max_moment[2]}"/>
{_servos(p)}
    <position name="grip_left" joint="finger_left" kp="{p.grip_kp}" dampratio="1"
              ctrlrange="0 {p.finger_travel}" forcerange="{-p.grip_max_force} {p.grip_max_force}"/>
    <position name="grip_right" joint="finger_right" kp="{p.grip_kp}" dampratio="1"
              ctrlrange="0 {p.finger_travel}" forcerange="{-p.grip_max_force} {p.grip_max_force}"/>
  </actuator>
</mujoco>
"""


def _servos(p: UAMParams) -> str:
    jl = p.joint_limits
    return "\n".join(
        f'    <position name="{C.ARM_ACTUATORS[i]}" joint="{C.ARM_JOINTS[i]}" '
        f'kp="{p.servo_kp[i]}" kv="{p.servo_kv[i]}" ctrlrange="{jl.lower[i]} {jl.upper[i]}" '
        f'forcerange="{-p.servo_max_torque[i]} {p.servo_max_torque[i]}"/>'
        for i in range(3)
    )


def uam_spec(params: UAMParams = DEFAULT_PARAMS) -> mujoco.MjSpec:
    """A fresh ``MjSpec`` of the UAM, ready to be attached into a scene spec."""
    return mujoco.MjSpec.from_string(uam_xml(params))


def configure_physics(spec: mujoco.MjSpec, offscreen: tuple[int, int] = (640, 480)) -> None:
    """Set the integrator, timestep and offscreen buffer the project uses everywhere."""
    spec.option.timestep = PHYSICS_TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.noslip_iterations = 3
    spec.visual.map.znear = 0.002  # x extent: ~1 cm, so the wrist camera sees the fingers
    spec.visual.global_.offwidth = max(int(offscreen[0]), 64)
    spec.visual.global_.offheight = max(int(offscreen[1]), 64)


def hover_qpos_ctrl(
    model: mujoco.MjModel,
    params: UAMParams = DEFAULT_PARAMS,
    base_pos=(0.0, 0.0, HOVER_HEIGHT),
    yaw: float = 0.0,
    arm=HOVER_ARM,
    grip_open: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(qpos, ctrl, act) of a hover at ``base_pos`` for any model containing the UAM."""
    qpos = model.qpos0.copy()
    ctrl = np.zeros(model.nu)
    act = np.zeros(model.na)
    adr = model.jnt_qposadr[model.joint(C.BASE_JOINT).id]
    qpos[adr : adr + 3] = base_pos
    qpos[adr + 3 : adr + 7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    for name, value in zip(C.ARM_JOINTS, arm, strict=True):
        qpos[model.jnt_qposadr[model.joint(name).id]] = value
    grip = params.finger_travel if grip_open else 0.0
    for name in C.FINGER_JOINTS:
        qpos[model.jnt_qposadr[model.joint(name).id]] = grip
    thrust_id = model.actuator(C.BASE_ACTUATORS[0]).id
    ctrl[thrust_id] = params.hover_thrust
    act[model.actuator_actadr[thrust_id]] = params.hover_thrust
    for name, value in zip(C.ARM_ACTUATORS, arm, strict=True):
        ctrl[model.actuator(name).id] = value
    for name in C.FINGER_ACTUATORS:
        ctrl[model.actuator(name).id] = grip
    return qpos, ctrl, act


def standalone_spec(params: UAMParams = DEFAULT_PARAMS, offscreen=(640, 480)) -> mujoco.MjSpec:
    """The UAM over a floor with a light: for robot-only tests and benchmarks."""
    spec = uam_spec(params)
    spec.modelname = "uam_standalone"
    configure_physics(spec, offscreen)
    tex = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, width=256, height=256)
    tex.builtin = mujoco.mjtBuiltin.mjBUILTIN_CHECKER
    tex.rgb1 = [0.3, 0.35, 0.4]
    tex.rgb2 = [0.2, 0.25, 0.3]
    mat = spec.add_material(name="grid")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    mat.texrepeat = [8, 8]
    spec.worldbody.add_light(
        pos=[0, 0, 5], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    )
    spec.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1], material="grid"
    )
    return spec


def add_hover_keyframe(spec_model: mujoco.MjModel, params: UAMParams = DEFAULT_PARAMS) -> None:
    """Write the hover state into keyframe 0 of a compiled model (which must have one)."""
    qpos, ctrl, act = hover_qpos_ctrl(spec_model, params)
    spec_model.key_qpos[0] = qpos
    spec_model.key_ctrl[0] = ctrl
    spec_model.key_act[0] = act


def standalone_model(params: UAMParams = DEFAULT_PARAMS, offscreen=(640, 480)) -> mujoco.MjModel:
    """Compiled robot-over-floor model with a ``hover`` keyframe (index 0)."""
    spec = standalone_spec(params, offscreen)
    spec.add_key(name="hover")
    model = spec.compile()
    add_hover_keyframe(model, params)
    return model
