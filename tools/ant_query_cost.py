"""Time an Ant step's pybullet calls through the C kernel and through Python, side by side.

Four loops over the same 300 torques from the same reset, interleaved over 7 rounds
(medians, µs per step): bare physics (torques + ``stepSimulation``), the kernel's step
(the same plus one state and one contact request, ``wnchl/tasks/ant_kernel.c``), the
same calls through pybullet's Python API, and the whole ``env.step``. Usage:
``python tools/ant_query_cost.py`` (docs/benchmarks.md quotes it).
"""

from __future__ import annotations

import time

import numpy as np
import pybullet as pb

import wnchl
from wnchl.tasks.ant import _REV


def main() -> None:
    env = wnchl.make_task("ant-medium").make_env(0)
    kernel = env._kernel
    if kernel is None:
        raise SystemExit("the Ant kernel is not bound here (no C compiler, or WNCHL_ANT_KERNEL=0)")
    cid, robot, floor = env.client, env.robot, env.floor
    forces = (250 * np.random.default_rng(0).uniform(-0.3, 0.3, (300, 8))).tolist()

    def raw() -> None:
        for f in forces:
            pb.setJointMotorControlArray(
                robot, _REV, pb.TORQUE_CONTROL, forces=f, physicsClientId=cid
            )
            pb.stepSimulation(physicsClientId=cid)

    def through_c() -> None:
        for f in forces:
            kernel.step(f)

    def through_python() -> None:
        for f in forces:
            pb.setJointMotorControlArray(
                robot, _REV, pb.TORQUE_CONTROL, forces=f, physicsClientId=cid
            )
            pb.stepSimulation(physicsClientId=cid)
            env._read_state()
            pb.getContactPoints(robot, floor, physicsClientId=cid)

    def env_step() -> None:
        for f in forces:
            env.step(np.array(f) / 250)

    loops = {
        "bare physics": raw,
        "kernel step + queries": through_c,
        "Python calls": through_python,
        "env.step": env_step,
    }
    times: dict[str, list[float]] = {k: [] for k in loops}
    for _ in range(7):
        for name, fn in loops.items():
            env.reset(seed=1)
            t0 = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - t0) / len(forces) * 1e6)
    base = float(np.median(times["bare physics"]))
    for name, ts in times.items():
        m = float(np.median(ts))
        print(f"{name:24s} {m:7.1f} µs/step  {m / base:5.3f}x bare physics")
    env.close()


if __name__ == "__main__":
    main()
