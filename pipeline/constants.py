"""Project-wide constants: feature keys, frame conventions, the 8-D layouts.

These are data contracts (see ``docs/architecture.md``): change them only
everywhere at once.  Units are SI, angles radians, world frame z-up, MuJoCo
quaternion order (w, x, y, z).  The yaw-aligned body frame B is the world
frame rotated by the base yaw psi.
"""

from __future__ import annotations

import math

# --- LeRobot feature keys -------------------------------------------------
OBS_IMAGE_BASE = "observation.images.base"
OBS_IMAGE_WRIST = "observation.images.wrist"
OBS_STATE = "observation.state"
ACTION = "action"  # per frame: the world-frame target at t + CHUNK_DT (WORLD_ACTION_NAMES)
# Project features that stock LeRobot policies ignore (neither observation.* nor action.*):
TARGET_CHUNK = "target.action_chunk"  # (CHUNK_LEN, ACTION_DIM) the paper's a_{t,0..9}, trained form
# (stored flat, CHUNK_LEN * ACTION_DIM values; meta/stats.json has its per-entry stats there)
# meta/stats.json only: the chunk's non-padded entries per action dimension (ACTION_DIM,),
# what the policy's quantile normalisation uses (pipeline/data/lerobot_export.py)
TARGET_CHUNK_STATS = "target.action_chunk.per_action"
TARGET_CHUNK_PAD = "target.action_chunk_is_pad"  # (CHUNK_LEN,) bool, True = held final state
ANCHOR_POSE = "anchor.base_pose"  # (4,) measured [x, y, z, psi] at t: the chunk's one anchor
SOURCE = "source"  # (1,) int64 per frame of an aggregated dataset: 0 expert, r aggregation round r
ROBOT_TYPE = "uam_quadrotor_3dof_arm"  # LeRobot's robot_type of the datasets written here

# --- 8-D proprioception z_t (paper, section IV) -----------------------------
STATE_NAMES = (
    "theta_1",
    "theta_2",
    "theta_3",
    "v_B_x",
    "v_B_y",
    "v_B_z",
    "roll",
    "pitch",
)
STATE_DIM = len(STATE_NAMES)

# --- 8-D action a_{t,k} -------------------------------------------------------
ACTION_NAMES = (
    "theta_star_1",
    "theta_star_2",
    "theta_star_3",
    "gripper",
    "dp_B_x",
    "dp_B_y",
    "dp_B_z",
    "dpsi",
)
ACTION_DIM = len(ACTION_NAMES)
# The per-frame ``action`` feature: absolute targets in the world frame, so that
# a stock LeRobot policy can chunk it with delta_timestamps and the project's
# processor re-anchors the chunk exactly (pipeline/data/encoding.py).
WORLD_ACTION_NAMES = (
    "theta_star_1",
    "theta_star_2",
    "theta_star_3",
    "gripper",
    "p_x",
    "p_y",
    "p_z",
    "psi",
)
BASE_POSE_NAMES = ("x", "y", "z", "psi")
CHUNK_LEN = 10  # k = 0..9
CHUNK_DT = 0.25  # s_k = (k + 1) * CHUNK_DT
GRIPPER_CLOSE_THRESHOLD = 0.5  # g > 0.5 means close

# --- robot naming (shared by the MJCF builder, controller and runner) -------
BASE_BODY = "uam_base"
BASE_JOINT = "uam_free"
ARM_JOINTS = ("arm_j1", "arm_j2", "arm_j3")
FINGER_JOINTS = ("finger_left", "finger_right")
PAD_GEOMS = ("pad_left", "pad_right")
TCP_SITE = "tcp"
THRUST_SITE = "thrust_site"
BASE_ACTUATORS = ("thrust", "moment_x", "moment_y", "moment_z")
ARM_ACTUATORS = ("servo_j1", "servo_j2", "servo_j3")
FINGER_ACTUATORS = ("grip_left", "grip_right")
CAMERA_BASE = "base"
CAMERA_WRIST = "wrist"
CAMERAS = (CAMERA_BASE, CAMERA_WRIST)
UAM_PREFIX = "uam_"  # every body/geom of the robot starts with this or a name above

# --- the paper's physical predicates (section VII-B) -----------------------
GRASP_MIN_PAD_FORCE = 0.20  # N on each finger pad
WATER_MAX_HORIZONTAL_DIST = 0.22  # m, end effector to pot centre
WATER_MIN_THETA3 = math.pi / 2 - 0.03  # rad
WATER_MIN_DURATION = 3.0  # s, continuously
STORE_SETTLE_DELAY = 0.35  # s after the gripper opens
STORE_MAX_DX = 0.20  # m
STORE_MAX_DY = 0.22  # m
STORE_MAX_SPEED = 0.15  # m/s

GRAVITY = 9.81
PHYSICS_TIMESTEP = 0.002  # s (500 Hz); the controller runs at this rate too

# --- scene vocabulary ---------------------------------------------------------
ASSET_CATEGORIES = (
    "bottle",
    "plant_pot",
    "storage_box",
    "trash_bin",
    "rect_block",
    "fan_block",
    "cup",  # distractor-only category
    "ball",  # distractor-only category
)
STATIC_KINDS = ("floor", "wall", "table", "shelf", "obstacle")
COLORS = {  # name -> linear RGBA
    "red": (0.80, 0.10, 0.10, 1.0),
    "green": (0.10, 0.65, 0.15, 1.0),
    "blue": (0.10, 0.25, 0.85, 1.0),
    "yellow": (0.90, 0.80, 0.10, 1.0),
    "orange": (0.95, 0.45, 0.05, 1.0),
    "purple": (0.50, 0.15, 0.65, 1.0),
    "white": (0.92, 0.92, 0.92, 1.0),
    "black": (0.08, 0.08, 0.08, 1.0),
    "brown": (0.45, 0.28, 0.12, 1.0),
    "grey": (0.55, 0.55, 0.55, 1.0),
}
SITES = ("site_a", "site_b")

# --- local skills -----------------------------------------------------------------
SKILLS = (
    "grasp_bottle",
    "grasp_rect_block",
    "grasp_fan_block",
    "water_plant",
    "store_block",
    "discard_bottle",
)
MISSIONS = (
    "water_plant",
    "water_then_discard",
    "discard_empty_bottle",
    "store_rect_block",
    "store_fan_block",
)
# Mission scenes are the first seeds from a base whose layout joins, looked for within
# this many seeds (pipeline.scenegraph.mission.mission_scene.mission_seeds); the config's check that
# training and evaluation never share a seed counts the whole window.
MISSION_SEED_WINDOW = 200
