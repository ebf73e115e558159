"""The Ant's 28 observations and 8 actions as :class:`~wnchl.tasks.signals.Signal` s.

Read off ``AntBulletEnv-v0`` (``wnchl/tasks/ant.py``, pybullet's ``ant.xml``): every
observation is clipped to [-5, 5]; joint angles are scaled by their MJCF limits,
joint speeds by 0.1, torso velocities by 0.3; torques are 250 · clip(a, -1, 1).
``tests/test_signals.py`` checks the scalings against the env's observations.
"""

from __future__ import annotations

import math

from wnchl.tasks.signals import Signal

CLIP = 5.0  # the env clips every observation to [-5, 5]
POWER = 250.0  # torque per unit action (robot power 2.5 x joint power_coef 100)
# Revolute joints in action order and their limits in degrees (pybullet's ant.xml).
JOINTS = (
    ("hip_1", -40.0, 40.0),
    ("ankle_1", 30.0, 100.0),
    ("hip_2", -40.0, 40.0),
    ("ankle_2", -100.0, -30.0),
    ("hip_3", -40.0, 40.0),
    ("ankle_3", -100.0, -30.0),
    ("hip_4", -40.0, 40.0),
    ("ankle_4", 30.0, 100.0),
)
FEET = ("front_left", "front_right", "left_back", "right_back")


def _relative(mid: float, span: float) -> str:
    """The env's ``2 (q - mid) / span`` as a scale expression."""
    if mid == 0.0:
        return f"2 * x / {span!r}"
    sign = "-" if mid > 0 else "+"
    return f"2 * (x {sign} {abs(mid)!r}) / {span!r}"


def _joint(name: str, lo_deg: float, hi_deg: float) -> tuple[Signal, Signal]:
    lo, hi = math.radians(lo_deg), math.radians(hi_deg)
    mid, span = 0.5 * (lo + hi), hi - lo
    pos = Signal(
        f"{name}.angle",
        f"joint {name} angle, limits [{lo_deg:g}, {hi_deg:g}] deg mapped to [-1, 1]",
        "rad",
        -CLIP,
        CLIP,
        _relative(mid, span),
    )
    speed = Signal(
        f"{name}.speed", f"joint {name} angular velocity", "rad/s", -CLIP, CLIP, "0.1 * x"
    )
    return pos, speed


def _observations() -> tuple[Signal, ...]:
    torso = [
        Signal("z", "torso height above its height at reset", "m", -CLIP, CLIP),
        Signal(
            "heading.sin",
            "sine of the angle from the torso's heading to the target (x = 1000 m, y = 0)",
            "rad",
            -1.0,
            1.0,
            "sin(x)",
        ),
        Signal(
            "heading.cos",
            "cosine of that angle",
            "rad",
            -1.0,
            1.0,
            "cos(x)",
        ),
    ]
    for axis in "xyz":
        torso.append(
            Signal(
                f"v{axis}",
                f"torso velocity along {axis}, in the frame turned by the torso's yaw",
                "m/s",
                -CLIP,
                CLIP,
                "0.3 * x",
            )
        )
    torso += [
        Signal("roll", "torso roll", "rad", -CLIP, CLIP),
        Signal("pitch", "torso pitch", "rad", -CLIP, CLIP),
    ]
    joints = [s for j in JOINTS for s in _joint(*j)]
    feet = [
        Signal(
            f"{f}.contact",
            f"{f} foot touches the ground (as of the previous step)",
            "0/1",
            0.0,
            1.0,
            neutral=1.0,
        )
        for f in FEET
    ]
    return tuple(torso + joints + feet)


OBSERVATIONS = _observations()
ACTIONS = tuple(
    Signal(name, f"motor torque on joint {name}", "N·m", -POWER, POWER, f"{POWER:g} * x")
    for name, _, _ in JOINTS
)
