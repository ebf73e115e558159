"""A voxel robot's observations and actions as :class:`~wnchl.tasks.signals.Signal` s.

Inputs go voxel by voxel in grid order (bottom row first, left to right) and, within a
voxel, ``a, t, vx, vy, l1, l2, l3`` (:mod:`wnchl.tasks.vsr.robot`); every value is in
[0, 1] (:mod:`wnchl.tasks.vsr.sensors`). Outputs: one contraction signal per voxel, in
the same voxel order. ``tests/test_signals.py`` checks the scalings against the env.
"""

from __future__ import annotations

import math

from wnchl.tasks.signals import Signal
from wnchl.tasks.vsr.robot import SENSOR_ORDER, RobotSpec
from wnchl.tasks.vsr.sensors import (
    AREA_GAIN,
    LIDAR_ANGLES,
    LIDAR_RANGE,
    TOUCH_WINDOW,
    VELOCITY_SCALE,
    VELOCITY_WINDOW,
)

_HZ = 60.0  # readings per second (one per control step)


def _voxel(i: int, xy: tuple[int, int], sensor: str) -> list[Signal]:
    where = f"voxel {i} (x={xy[0]}, y={xy[1]})"
    if sensor == "a":
        return [
            Signal(
                f"v{i}.area",
                f"{where}: area over its rest area",
                "ratio",
                0.0,
                1.0,
                f"0.5 + 0.5 * tanh({AREA_GAIN:g} * (x - 1))",
                neutral=1.0,
            )
        ]
    if sensor == "t":
        secs = (TOUCH_WINDOW - 1) / _HZ
        return [
            Signal(
                f"v{i}.touch",
                f"{where}: touches the ground, mean over the last {secs:g} s",
                "0/1 (mean)",
                0.0,
                1.0,
            )
        ]
    if sensor == "v":
        secs = (VELOCITY_WINDOW - 1) / _HZ
        return [
            Signal(
                f"v{i}.v{axis}",
                f"{where}: velocity along its own {axis} axis, mean over the last {secs:g} s",
                "m/s",
                0.0,
                1.0,
                f"0.5 + 0.5 * tanh(x / {VELOCITY_SCALE:g})",
            )
            for axis in "xy"
        ]
    rays = [round(math.degrees(a)) for a in LIDAR_ANGLES]
    return [
        Signal(
            f"v{i}.lidar{k + 1}",
            f"{where}: distance to the ground along a ray at {deg:+d} deg from its x axis, "
            f"at most {LIDAR_RANGE:g} m (no hit: {LIDAR_RANGE:g})",
            "m",
            0.0,
            1.0,
            f"x / {LIDAR_RANGE:g}",
            neutral=LIDAR_RANGE,
        )
        for k, deg in enumerate(rays)
    ]


def observations(robot: RobotSpec) -> tuple[Signal, ...]:
    out: list[Signal] = []
    for i, (xy, cell) in enumerate(zip(robot.voxels, robot.sensors, strict=True)):
        for s in SENSOR_ORDER:
            if s in cell:
                out += _voxel(i, xy, s)
    return tuple(out)


def actions(robot: RobotSpec) -> tuple[Signal, ...]:
    return tuple(
        Signal(
            f"v{i}.contract",
            f"voxel {i} (x={x}, y={y}): +1 shortens its springs to their shortest rest "
            "length (the voxel shrinks), -1 lengthens them to their longest",
            "1",
            -1.0,
            1.0,
        )
        for i, (x, y) in enumerate(robot.voxels)
    )
