"""VSR fitness: x displacement of the robot's centre over the episode (m).

The centre is the mean of the voxel centres. Displacement runs from the
placement (t = 0) to the last step; velocity = displacement / elapsed time,
as the Java simulator also reports it.
"""

from __future__ import annotations


class DisplacementFitness:
    """Fitness tracker for :class:`~wnchl.tasks.vsr.env.VSREnv` episodes."""

    def __init__(self) -> None:
        self._x0 = self._x = 0.0
        self._t = 0.0
        self._unstable = False

    def start(self, info: dict) -> None:
        self._x0 = float(info["x0"])
        self._x = float(info["x"])
        self._t = float(info["t"])
        self._unstable = False

    def update(self, reward: float, info: dict) -> bool:
        self._x = float(info["x"])
        self._t = float(info["t"])
        self._unstable = self._unstable or bool(info.get("unstable", False))
        return False

    @property
    def value(self) -> float:
        return self._x - self._x0

    def extras(self) -> dict[str, float]:
        d = self.value
        return {
            "displacement": d,
            "velocity": d / self._t if self._t > 0 else 0.0,
            "seconds": self._t,
            "unstable": float(self._unstable),
        }
