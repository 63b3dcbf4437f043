"""The pinhole model against MuJoCo: intrinsics, camera poses, back-projection of its depth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.mj import mujoco
from pipeline.perception.camera import (
    PERSPECTIVE,
    Intrinsics,
    backproject,
    camera_pose,
    intrinsics_of,
    project,
)
from pipeline.perception.observe import DepthSegRenderer
from pipeline.robot.kinematics import forward_kinematics
from pipeline.robot.model import standalone_model
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.robot.state import quat_to_rot, rot_to_quat, rot_z

W, H = 96, 72
WALL_X = 3.0  # the wall's face toward the probe camera is the plane x = WALL_X
BALL = np.array([2.0, 0.45, 1.3])
BALL_R = 0.2


def _rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _probe_xml() -> str:
    """A camera at (0.2, -0.1, 1.0) looking forward, a little left and down, a wall
    filling its view and a ball in front of the wall."""
    look = np.array([1.0, 0.15, -0.1])
    look /= np.linalg.norm(look)
    right = np.cross(look, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, look)
    axes = " ".join(f"{v:.9f}" for v in (*right, *up))
    return f"""
<mujoco>
  <visual><global offwidth="{W}" offheight="{H}"/></visual>
  <worldbody>
    <camera name="probe" pos="0.2 -0.1 1.0" xyaxes="{axes}" fovy="90"/>
    <camera name="flat" pos="0 0 1" projection="orthographic" fovy="2"/>
    <geom name="wall" type="box" pos="{WALL_X + 0.05} 0 1" size="0.05 6 6"/>
    <geom name="ball" type="sphere" pos="{BALL[0]} {BALL[1]} {BALL[2]}" size="{BALL_R}"/>
  </worldbody>
</mujoco>"""


@pytest.fixture(scope="module")
def probe():
    model = mujoco.MjModel.from_xml_string(_probe_xml())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with DepthSegRenderer(model, W, H, cameras=("probe",)) as renderer:
        view = renderer.views(data)["probe"]
    return model, data, view


def test_intrinsics_follow_mujocos_vertical_fov_and_centred_principal_point():
    intr = Intrinsics(160, 120, 90.0)
    assert intr.fy == pytest.approx(60.0) and intr.fx == intr.fy
    assert (intr.cx, intr.cy) == (80.0, 60.0)
    narrow = Intrinsics(160, 120, 40.0)
    assert narrow.fy == pytest.approx(60.0 / math.tan(math.radians(20.0)))
    with pytest.raises(ValueError, match="size must be positive, got 0x120"):
        Intrinsics(0, 120, 60.0)
    with pytest.raises(ValueError, match=r"fovy_deg must be in \(0, 180\), got 180"):
        Intrinsics(160, 120, 180.0)


def test_intrinsics_of_reads_the_models_camera(probe):
    model, _, _ = probe
    assert PERSPECTIVE == int(mujoco.mjtProjection.mjPROJ_PERSPECTIVE)
    assert intrinsics_of(model, "probe", W, H) == Intrinsics(W, H, 90.0)
    with pytest.raises(ValueError, match=r"camera 'belly' not in model \(cameras: \['probe'"):
        intrinsics_of(model, "belly", W, H)
    with pytest.raises(ValueError, match="camera 'flat' is orthographic"):
        intrinsics_of(model, "flat", W, H)


def test_backproject_and_project_are_inverse():
    rng = np.random.default_rng(0)
    intr, R, pos = Intrinsics(40, 30, 70.0), _rotation(rng), rng.normal(size=3)
    depth = rng.uniform(0.3, 4.0, (30, 40))
    mask = rng.random((30, 40)) < 0.3
    pts = backproject(depth, mask, intr, pos, R)
    assert pts.shape == (mask.sum(), 3)
    uv, d = project(pts, intr, pos, R)
    rows, cols = np.nonzero(mask)
    np.testing.assert_allclose(uv, np.c_[cols + 0.5, rows + 0.5], atol=1e-9)
    np.testing.assert_allclose(d, depth[mask], atol=1e-12)


def test_a_known_point_is_backprojected_where_it_is():
    """A point 2 m straight ahead of a camera at the origin, seen at the pixel centre just
    right of and below the image centre."""
    intr = Intrinsics(4, 4, 90.0)  # f = 2 px
    R = np.eye(3)  # looking along world -z, x right, y up
    depth = np.full((4, 4), 2.0)
    mask = np.zeros((4, 4), bool)
    mask[2, 2] = True  # pixel centre (2.5, 2.5): 0.5 px right and below the centre
    (p,) = backproject(depth, mask, intr, np.zeros(3), R)
    np.testing.assert_allclose(p, [0.5 / 2 * 2.0, -0.5 / 2 * 2.0, -2.0])


def test_mujoco_depth_is_metric_distance_along_the_optical_axis(probe):
    """Every wall pixel back-projects onto the wall's plane: the renderer's depth is along
    the camera's -z axis (distance along each ray would bend the far corners, at 90 deg
    fovy up to 1.5x, away from the plane)."""
    model, _, view = probe
    wall = view.geom == model.geom("wall").id
    assert wall.sum() > 0.5 * W * H
    pts = backproject(view.depth, wall, view.intr, view.pos, view.R)
    np.testing.assert_allclose(pts[:, 0], WALL_X, atol=2e-3)
    ray = np.linalg.norm(pts - view.pos, axis=1)
    assert ray.max() > 1.4 * view.depth[wall].min()  # the rays do differ from the depth


def test_mujoco_pixels_backproject_onto_the_ball_they_show(probe):
    """The ball's pixels (rows top-down, columns left-right, centres at +0.5) land on its
    surface, and its centre projects onto one of them."""
    model, _, view = probe
    ball = view.geom == model.geom("ball").id
    pts = backproject(view.depth, ball, view.intr, view.pos, view.R)
    off = np.abs(np.linalg.norm(pts - BALL, axis=1) - BALL_R)
    # MuJoCo draws the sphere as a polygon mesh, about 2 mm inside it; pixel centres half
    # a pixel off, or rows bottom-up, put points 3 cm or more off the sphere
    assert ball.sum() > 30 and off.max() < 5e-3, f"off the sphere by up to {off.max():.4f} m"
    uv, _ = project(BALL[None], view.intr, view.pos, view.R)
    u, v = uv[0]
    assert ball[int(v), int(u)]


def test_camera_pose_is_the_robots_camera_frame_in_the_world():
    model = standalone_model(offscreen=(64, 64))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    c, s = math.cos(0.05), math.sin(0.05)
    r_base = rot_z(0.7) @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])  # yaw, roll
    quat = rot_to_quat(r_base)
    base = model.joint(C.BASE_JOINT).qposadr[0]
    data.qpos[base : base + 7] = [0.3, -0.2, 1.1, *quat]
    theta = (0.4, 0.7, 0.3)
    for name, value in zip(C.ARM_JOINTS, theta, strict=True):
        data.qpos[model.joint(name).qposadr[0]] = value
    mujoco.mj_forward(model, data)
    frames = forward_kinematics(DEFAULT_PARAMS, data.qpos[base : base + 3], r_base, theta)
    for cam, body in ((C.CAMERA_BASE, "base"), (C.CAMERA_WRIST, "wrist")):
        i = model.camera(cam).id
        p_body, r_body = frames.body(body)
        pos, R = camera_pose(model, data, cam)
        np.testing.assert_allclose(pos, p_body + r_body @ model.cam_pos[i], atol=1e-9)
        np.testing.assert_allclose(R, r_body @ quat_to_rot(model.cam_quat[i]), atol=1e-9)
    _, R = camera_pose(model, data, C.CAMERA_BASE)
    tilt = math.radians(35.0)  # the base camera looks forward, 35 deg below the horizon
    ahead = r_base @ np.array([math.cos(tilt), 0.0, -math.sin(tilt)])
    np.testing.assert_allclose(-R[:, 2], ahead, atol=1e-6)  # the MJCF prints 6 digits
    with pytest.raises(ValueError, match="camera 'belly' not in model"):
        camera_pose(model, data, "belly")


def test_backproject_and_project_name_what_is_wrong():
    intr, pos, R = Intrinsics(8, 6, 60.0), np.zeros(3), np.eye(3)
    depth, mask = np.ones((6, 8)), np.ones((6, 8), bool)
    with pytest.raises(ValueError, match=r"depth image shape \(6, 7\) and mask shape \(6, 8\)"):
        backproject(np.ones((6, 7)), mask, intr, pos, R)
    with pytest.raises(ValueError, match="mask must be bool, got int64"):
        backproject(depth, mask.astype(np.int64), intr, pos, R)
    holes = depth.copy()
    holes[0, :3] = np.nan
    with pytest.raises(ValueError, match="3 masked pixels have no finite positive depth"):
        backproject(holes, mask, intr, pos, R)
    with pytest.raises(ValueError, match=r"camera pose must be pos \(3,\) and R \(3, 3\)"):
        backproject(depth, mask, intr, pos[:2], R)
    with pytest.raises(ValueError, match=r"project: points must have shape \(N, 3\)"):
        project(np.zeros(3), intr, pos, R)
