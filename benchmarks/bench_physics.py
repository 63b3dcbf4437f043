"""Physics throughput of the full task scene: raw mj_step vs the episode runner.

Prints steps per second (simulated seconds per wall second in brackets) for
  * raw ``mj_step`` of the full scene (UAM + table + objects + room) holding
    the hover control,
  * the episode runner: controller + mj_step + predicate/collision snapshot,
and the runner's cost as a ratio of raw physics, measured in one process; and the
microseconds of one contact/predicate snapshot (``StepInfoExtractor``, median of 400).
Run with ``python benchmarks/bench_physics.py``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks._scene import bench_scene
from pipeline.mj import mujoco
from pipeline.robot.state import WholeBodyReference
from pipeline.sim.episode import scene_runner


def raw_steps_per_s(model, n: int) -> float:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    start = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return n / (time.perf_counter() - start)


def runner_steps_per_s(scene, n: int) -> float:
    runner = scene_runner(scene)
    u = scene.layout.uam
    ref = WholeBodyReference.hold(u.pos, u.yaw, u.theta)
    start = time.perf_counter()
    for _ in range(n):
        runner.step(ref)
    return n / (time.perf_counter() - start)


def snapshot_us(scene, n: int = 400) -> tuple[float, int]:
    """(median microseconds of one snapshot extraction, contacts) at the scene's start."""
    runner = scene_runner(scene)
    samples = []
    for _ in range(n):
        t0 = time.perf_counter()
        runner.snapshot.extract(runner.data, 0.1, 1.0)
        samples.append(time.perf_counter() - t0)
    return float(np.median(samples)) * 1e6, int(runner.data.ncon)


def main() -> None:
    scene = bench_scene()
    m = scene.model
    dt = m.opt.timestep
    print(f"scene: {m.nbody} bodies, {m.ngeom} geoms, {m.nv} dofs, dt={dt * 1e3:.0f} ms")
    raw = np.median([raw_steps_per_s(m, 2000) for _ in range(3)])
    run = np.median([runner_steps_per_s(scene, 1000) for _ in range(3)])
    print(f"raw mj_step          : {raw:9.0f} steps/s  ({raw * dt:6.1f}x real time)")
    print(f"episode runner step  : {run:9.0f} steps/s  ({run * dt:6.1f}x real time)")
    print(f"runner / raw physics : {run / raw:9.3f}")
    us, ncon = snapshot_us(scene)
    print(f"snapshot extraction  : {us:9.1f} us per call ({ncon} contacts)")


if __name__ == "__main__":
    main()
