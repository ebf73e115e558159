"""Ground profiles: ``flat`` and ``hilly-H-W-SEED``, as the Java VSR simulator builds them."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from wnchl.errors import WnchlError
from wnchl.tasks.vsr.jrandom import JavaRandom

# Depth of the ground quads below the lowest profile point (m): thick bodies, no tunnelling.
GROUND_DEPTH = 50.0
_HILLY = re.compile(r"^hilly-(\d+(?:\.\d+)?)-(\d+(?:\.\d+)?)-(-?\d+)$")


@dataclass(frozen=True)
class Terrain:
    """A polyline ground profile, x strictly increasing, in metres."""

    name: str
    xs: np.ndarray
    ys: np.ndarray

    def height_at(self, x: float | np.ndarray) -> float | np.ndarray:
        """Ground height under ``x`` (linear between profile points)."""
        return np.interp(x, self.xs, self.ys)

    @property
    def bottom(self) -> float:
        return float(self.ys.min()) - GROUND_DEPTH

    def points(self) -> list[tuple[float, float]]:
        return list(zip(self.xs.tolist(), self.ys.tolist(), strict=True))


def flat() -> Terrain:
    """The simulator's flat ground: walls at both ends, floor at y = 5."""
    xs = np.array([0.0, 10.0, 1990.0, 2000.0])
    return Terrain("flat", xs, np.array([100.0, 5.0, 5.0, 100.0]))


def hilly(h: float, w: float, seed: int) -> Terrain:
    """Random hills: steps of width ~W (±25 %, at least 1 m) and height N(0, H²).

    Same construction and draw order as the Java simulator, so one seed gives
    the same hills there and here.
    """
    rnd = JavaRandom(seed)
    xs = [0.0, 10.0]
    ys = [100.0, 0.0]
    while xs[-1] < 1990.0:
        g1 = rnd.next_gaussian()
        g2 = rnd.next_gaussian()
        xs.append(xs[-1] + max(1.0, (g1 * 0.25 + 1.0) * w))
        ys.append(ys[-1] + g2 * h)
    xs.append(xs[-1] + 10.0)
    ys.append(100.0)
    return Terrain(f"hilly-{_fmt(h)}-{_fmt(w)}-{seed}", np.array(xs), np.array(ys))


def _fmt(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else str(v)


def parse_terrain(name: str) -> Terrain:
    """``"flat"`` or ``"hilly-H-W-SEED"`` (H, W in metres, SEED an int) to a profile."""
    if name == "flat":
        return flat()
    m = _HILLY.match(name)
    if m is None:
        raise WnchlError(
            f"unknown terrain {name!r} (use 'flat' or 'hilly-H-W-SEED', e.g. hilly-3-30-0)"
        )
    h, w = float(m.group(1)), float(m.group(2))
    if w <= 0:
        raise WnchlError(f"terrain {name!r}: hill width must be > 0")
    return hilly(h, w, int(m.group(3)))
