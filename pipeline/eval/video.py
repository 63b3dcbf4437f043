"""Rollout videos: a recorded ``qpos`` trace rendered from a camera that follows the UAM.

:func:`render_video` compiles the scene's USD stage with an offscreen buffer of
the video's size, replays the trace (``t``, ``qpos`` from
:class:`~pipeline.sim.runner.Trace`) at ``fps`` through kinematics only, renders
a free camera that looks at the base steeply from above the walls
(its aim filtered with a 0.5 s time constant, so the picture does not shake)
with the fast preset (no shadows, no MSAA), and encodes H.264 MP4 with PyAV's OpenH264
encoder on one thread, written to a temporary file and renamed.  Not x264: with one thread
and the same frames, x264 still wrote different bytes in 5 of 27 encodes inside an
evaluation trial on a loaded machine (never in a bare process), and OpenH264 the same bytes
in 21 of 21 (the files are about 4x larger at 150 kbit/s).
:func:`keyframe_strip` writes a strip of keyframes as PNG for readers that cannot play
video.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PIL import Image

from pipeline.infra.atomic import write_with


def _frames(
    stage,
    t: np.ndarray,
    qpos: np.ndarray,
    width: int,
    height: int,
    fps: float,
    distance: float,
    elevation: float,
    smoothing: float = 0.5,
):
    from pipeline.mj import mujoco  # lazy: loads mujoco
    from pipeline.robot.mjio import UAMInterface  # lazy: loads mujoco
    from pipeline.scene.compiler import compile_stage  # lazy: loads mujoco, pxr, trimesh

    t, qpos = np.asarray(t, float), np.asarray(qpos, float)
    if t.ndim != 1 or qpos.ndim != 2 or len(t) != len(qpos) or len(t) < 2:
        raise ValueError(
            f"a trace needs matching t (n,) and qpos (n, nq), n >= 2; "
            f"got {t.shape} and {qpos.shape}"
        )
    scene = compile_stage(stage, offscreen=(width, height))
    model = scene.model
    if qpos.shape[1] != model.nq:
        raise ValueError(f"trace qpos has {qpos.shape[1]} columns, the scene's model {model.nq}")
    model.vis.quality.shadowsize, model.vis.quality.offsamples = 0, 0
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, height, width)
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    option = mujoco.MjvOption()
    for group in (3, 4, 5):
        option.geomgroup[group] = 0
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.elevation = float(distance), float(elevation)
    cam.azimuth = 90.0  # looking north, from high above the walls
    times = np.arange(t[0], t[-1] + 1e-9, 1.0 / fps)
    rows = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    keep = 1.0 - math.exp(-1.0 / (fps * smoothing))  # a first-order filter of time constant
    base = UAMInterface(model).base_qadr
    look = qpos[rows[0], base : base + 3].copy()
    try:
        for k in rows:
            data.qpos[:] = qpos[k]
            mujoco.mj_kinematics(model, data)
            look += keep * (qpos[k, base : base + 3] - look)
            cam.lookat[:] = look
            renderer.update_scene(data, camera=cam, scene_option=option)
            yield renderer.render().copy()
    finally:
        renderer.close()


def render_video(
    stage,
    t,
    qpos,
    path: str | Path,
    *,
    width: int = 320,
    height: int = 240,
    fps: float = 10.0,
    distance: float = 3.2,
    elevation: float = -62.0,
) -> Path:
    """The trace as an H.264 MP4 at ``path`` (module doc); returns the path."""
    import av  # lazy: av, only on this path

    if width % 2 or height % 2:
        raise ValueError(f"video size must be even for yuv420p, got {width}x{height}")
    frames = _frames(stage, t, qpos, width, height, fps, distance, elevation)

    def write(tmp: str) -> None:
        with av.open(tmp, "w", format="mp4") as out:
            stream = out.add_stream("libopenh264", rate=round(fps))
            stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
            stream.options = {"b": "150k", "threads": "1"}  # one thread: the bytes repeat
            for img in frames:
                for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                    out.mux(packet)
            for packet in stream.encode():
                out.mux(packet)

    return write_with(path, write)


def keyframe_strip(stage, t, qpos, path: str | Path, n: int = 6, size=(240, 180)) -> Path:
    """``n`` evenly spaced frames of the trace side by side as one PNG."""
    t = np.asarray(t, float)
    fps = (n - 1) / max(t[-1] - t[0], 1e-6)
    imgs = list(_frames(stage, t, qpos, size[0], size[1], fps, 3.2, -62.0, smoothing=1e-3))[:n]
    strip = np.concatenate(imgs, axis=1)
    return write_with(path, lambda tmp: Image.fromarray(strip).save(tmp, format="PNG"))
