"""The flat-gait comparison with the Java simulator (``tools/vsr_fidelity.py``, tests).

The Java results (``vsr_java_gaits_flat.json``) hold 24 open-loop PhaseSin gaits
run for 30 s in 2D-VSR-Sim on dyn4j 3.3.0, each with a perturbation ensemble
(the initial x shifted by 0 … ±1e-3 m). :func:`run_gait` runs one of them here
exactly as Java measures it.
"""

from __future__ import annotations

import math

import numpy as np

STEPS = 1800  # env steps after reset: 1801 physics steps, as Java's 30 s loop


def java_angle(corners: np.ndarray) -> np.ndarray:
    """Per-voxel angle as Java's ``Voxel.getAngle``: mean of its top and bottom edges' angles."""
    top = corners[:, 2] - corners[:, 3]
    bottom = corners[:, 1] - corners[:, 0]
    return (np.arctan2(top[:, 1], top[:, 0]) + np.arctan2(bottom[:, 1], bottom[:, 0])) / 2.0


def run_gait(
    shape: str, f: float, phi: float, offset: float = 0.0, steps: int = STEPS
) -> tuple[float, bool]:
    """(distance, flipped) of one flat-ground PhaseSin run, the placement shifted by ``offset`` m.

    Distance: the robot's centre x from the first observation (after physics step 1)
    to the last; flipped: the mean voxel angle exceeded π/2 at some step.
    """
    from wnchl.tasks import make_task
    from wnchl.tasks.vsr import env as vsr_env
    from wnchl.tasks.vsr import make_baseline

    task = make_task(f"vsr-{shape}-low", terrain="flat", episode_steps=steps)
    ctrl = make_baseline(f"phasesin:f={f},phi={phi},a=1", task)
    env = task.make_env(0)
    assert isinstance(env, vsr_env.VSREnv)  # a vsr task's env
    saved = vsr_env.PLACE_X
    vsr_env.PLACE_X = saved + offset
    try:
        obs, info = env.reset(seed=0)
    finally:
        vsr_env.PLACE_X = saved
    ctrl.reset()
    x_first = info["x"]
    flipped = False
    for _ in range(steps):
        obs, _, term, _, info = env.step(ctrl.step(obs))
        if not flipped and abs(java_angle(env.sensors.corners).mean()) > math.pi / 2:
            flipped = True
        if term:
            break
    return float(info["x"] - x_first), flipped
