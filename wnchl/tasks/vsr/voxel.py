"""Voxel physics on pymunk: corner masses, 18 spring-dampers, min-distance joints.

One body per lattice vertex carries the corner squares of every voxel meeting
there (an exact rigid weld with fewer bodies). A voxel's outer corners are the
lattice vertices themselves, so each body's origin is placed on its vertex:
the voxel polygon is read straight from the bodies' positions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from wnchl.tasks.vsr.robot import RobotSpec
from wnchl.tasks.vsr.springs import SoftSprings

SIDE = 3.0  # voxel side (m)
MASS_SIDE = 1.2  # corner mass side (m): ratio 0.40
CORNER_MASS = 0.36  # kg per corner square (0.25 kg/m² · 1.2²)
CORNER_MOMENT = CORNER_MASS * (2 * MASS_SIDE**2) / 12.0
SPRING_F = 8.0  # Hz
SPRING_ZETA = 0.3
AREA_DELTA = 0.225  # rest lengths span area ratio 1 ± 0.225
MIN_MASS_DISTANCE = MASS_SIDE  # adjacent corner-mass centres never closer than this
# pymunk multiplies the two shapes' values; dyn4j takes sqrt(f1 f2) of the voxel's 10 and
# the ground's default 0.2: robot-ground sqrt(2) = 1.414, robot-robot 10 (self-contact).
FRICTION = math.sqrt(10.0)
GROUND_FRICTION = math.sqrt(0.2)
ELASTICITY = math.sqrt(0.1)  # restitution 0.1 for every pair (dyn4j: max of 0.1 and 0)
DAMPING_PER_S = 0.1  # linear and angular velocity damping (1/s)

# Corner order inside a voxel: counter-clockwise from bottom-left (for the shoelace area).
BL, BR, TR, TL = 0, 1, 2, 3
_CORNER_OFFSET = ((0, 0), (1, 0), (1, 1), (0, 1))  # lattice offsets of the corners
# Spring groups (for rest-length tables and for reporting).
EXTERNAL, INTERNAL, CROSS, CENTRAL = 0, 1, 2, 3

ROBOT_CATEGORY = 0b10
GROUND_CATEGORY = 0b01
ROBOT_COLLISION = 1
GROUND_COLLISION = 2


def _corner_square(corner: int, side: float) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) of a corner square in a voxel of ``side`` with origin at (0, 0)."""
    m = MASS_SIDE
    x0 = 0.0 if corner in (BL, TL) else side - m
    y0 = 0.0 if corner in (BL, BR) else side - m
    return x0, y0, x0 + m, y0 + m


_Point = tuple[float, float]


def spring_anchors(side: float) -> list[tuple[int, int, int, _Point, _Point]]:
    """The 18 springs of a voxel of ``side``: (group, corner_a, corner_b, anchor_a, anchor_b).

    Anchors are in voxel coordinates (origin at the bottom-left outer corner).
    Per side: one spring between the facing outer corners of the two masses, one
    between the inner corners, two crossing; plus the two centre-to-centre diagonals.
    """
    m, L = MASS_SIDE, side
    out = []
    # (corner_a, corner_b, outer anchor pair, inner anchor pair)
    sides = (
        (BL, BR, ((m, 0.0), (L - m, 0.0)), ((m, m), (L - m, m))),  # bottom
        (TL, TR, ((m, L), (L - m, L)), ((m, L - m), (L - m, L - m))),  # top
        (BL, TL, ((0.0, m), (0.0, L - m)), ((m, m), (m, L - m))),  # left
        (BR, TR, ((L, m), (L, L - m)), ((L - m, m), (L - m, L - m))),  # right
    )
    for a, b, (oa, ob), (ia, ib) in sides:
        out.append((EXTERNAL, a, b, oa, ob))
        out.append((INTERNAL, a, b, ia, ib))
    for a, b, (oa, ob), (ia, ib) in sides:
        out.append((CROSS, a, b, oa, ib))
        out.append((CROSS, a, b, ia, ob))
    squares = [_corner_square(c, L) for c in range(4)]
    centre = [((s[0] + s[2]) / 2, (s[1] + s[3]) / 2) for s in squares]
    out.append((CENTRAL, BL, TR, centre[BL], centre[TR]))
    out.append((CENTRAL, BR, TL, centre[BR], centre[TL]))
    return out


def spring_lengths(side: float) -> np.ndarray:
    """Length of each of the 18 springs in a voxel of ``side`` at rest (same order)."""
    return np.array([math.dist(pa, pb) for _, _, _, pa, pb in spring_anchors(side)])


def spring_ranges() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(min, rest, max) length per spring: from voxels of area ratio 0.775 / 1 / 1.225."""
    lo = spring_lengths(SIDE * math.sqrt(1.0 - AREA_DELTA))
    rest = spring_lengths(SIDE)
    hi = spring_lengths(SIDE * math.sqrt(1.0 + AREA_DELTA))
    return lo, rest, hi


def spring_effective_masses() -> np.ndarray:
    """Effective mass per spring, as dyn4j computes it for its joint between two corner masses.

    ``1/m_eff = Σ_ends (1/m + (r × n)² / I)`` with r the anchor's offset from its
    corner-mass centre and n the spring direction at rest. The Java simulator
    tunes each spring's stiffness from this value (8 Hz on the bare corner masses);
    we keep the same stiffness even though our welded bodies are heavier.
    """
    out = []
    for _, ca, cb, pa, pb in spring_anchors(SIDE):
        n = np.subtract(pb, pa) / math.dist(pa, pb)
        inv = 0.0
        for c, p in ((ca, pa), (cb, pb)):
            sq = _corner_square(c, SIDE)
            r = (p[0] - (sq[0] + sq[2]) / 2, p[1] - (sq[1] + sq[3]) / 2)
            cr = r[0] * n[1] - r[1] * n[0]
            inv += 1.0 / CORNER_MASS + cr * cr / CORNER_MOMENT
        out.append(1.0 / inv)
    return np.array(out)


@dataclass
class BuiltRobot:
    """Handles and index tables of one robot placed in a space (rebuilt on every reset).

    Attributes:
        bodies: one per lattice vertex, in the order of ``vertices``.
        vertices: (V, 2) int lattice coordinates of the bodies.
        corner_body: (N, 4) body index of each voxel's corners (BL, BR, TR, TL).
        corner_centre: (N, 4, 2) local offset (from the body origin) of each corner
            square's centre.
        corner_shapes: per voxel, its 4 corner squares (same corner order).
        springs: the 18·N springs, voxel-major; ``spring_voxel`` maps them to voxels.
        soft: their per-step dyn4j stiffness and damping (see ``springs.py``).
    """

    bodies: list[pymunk.Body]
    vertices: np.ndarray
    corner_body: np.ndarray
    corner_centre: np.ndarray
    corner_shapes: list[list[pymunk.Poly]]
    springs: list[pymunk.DampedSpring]
    spring_voxel: np.ndarray
    soft: SoftSprings


def build_robot(
    space: pymunk.Space, robot: RobotSpec, origin: tuple[float, float], h: float
) -> BuiltRobot:
    """Add ``robot`` to ``space`` with its bottom-left outer corner at ``origin`` (m).

    ``h`` is the physics step (s), for the springs' soft-constraint parameters.
    """
    ox, oy = origin
    n = robot.n_voxels
    # Lattice vertices used by some voxel, in a fixed order (determinism).
    verts: dict[tuple[int, int], int] = {}
    for x, y in robot.voxels:
        for dx, dy in _CORNER_OFFSET:
            verts.setdefault((x + dx, y + dy), len(verts))
    bodies = []
    for vx, vy in verts:
        b = pymunk.Body()
        b.position = (ox + vx * SIDE, oy + vy * SIDE)
        bodies.append(b)
    corner_body = np.zeros((n, 4), dtype=np.intp)
    corner_centre = np.zeros((n, 4, 2))
    corner_shapes: list[list[pymunk.Poly]] = []
    shape_filter = pymunk.ShapeFilter(categories=ROBOT_CATEGORY)
    for i, (x, y) in enumerate(robot.voxels):
        shapes = []
        for c, (dx, dy) in enumerate(_CORNER_OFFSET):
            bi = verts[(x + dx, y + dy)]
            corner_body[i, c] = bi
            x0, y0, x1, y1 = _corner_square(c, SIDE)
            # Local coordinates relative to the body origin = this lattice vertex.
            lx, ly = dx * SIDE, dy * SIDE
            poly = pymunk.Poly(
                bodies[bi],
                [(x0 - lx, y0 - ly), (x1 - lx, y0 - ly), (x1 - lx, y1 - ly), (x0 - lx, y1 - ly)],
            )
            poly.mass = CORNER_MASS
            poly.friction = FRICTION
            poly.elasticity = ELASTICITY
            poly.filter = shape_filter
            poly.collision_type = ROBOT_COLLISION
            shapes.append(poly)
            corner_centre[i, c] = ((x0 + x1) / 2 - lx, (y0 + y1) / 2 - ly)
        corner_shapes.append(shapes)
    space.add(*bodies)
    space.add(*(s for shapes in corner_shapes for s in shapes))

    _, rest, _ = spring_ranges()
    m_eff = spring_effective_masses()
    w = 2.0 * math.pi * SPRING_F
    anchors = spring_anchors(SIDE)
    springs = []
    joints = []
    n_springs = n * len(anchors)
    ends = np.zeros((2, n_springs), dtype=np.intp)
    local = np.zeros((2, n_springs), dtype=np.complex128)
    bare = np.zeros((2, n_springs), dtype=np.complex128)
    k = 0
    for i in range(n):
        for s, (_, ca, cb, pa, pb) in enumerate(anchors):
            ba, bb = corner_body[i, ca], corner_body[i, cb]
            la = (pa[0] - _CORNER_OFFSET[ca][0] * SIDE, pa[1] - _CORNER_OFFSET[ca][1] * SIDE)
            lb = (pb[0] - _CORNER_OFFSET[cb][0] * SIDE, pb[1] - _CORNER_OFFSET[cb][1] * SIDE)
            # Initial stiffness / damping: rest geometry (rewritten before every step).
            spring = pymunk.DampedSpring(
                bodies[ba],
                bodies[bb],
                la,
                lb,
                float(rest[s]),
                float(m_eff[s] * w * w),
                float(2.0 * m_eff[s] * SPRING_ZETA * w),
            )
            springs.append(spring)
            ends[:, k] = (ba, bb)
            local[:, k] = (complex(*la), complex(*lb))
            bare[:, k] = (complex(*corner_centre[i, ca]), complex(*corner_centre[i, cb]))
            k += 1
        for ca, cb in ((BL, BR), (TL, TR), (BL, TL), (BR, TR)):
            joints.append(
                pymunk.SlideJoint(
                    bodies[corner_body[i, ca]],
                    bodies[corner_body[i, cb]],
                    tuple(corner_centre[i, ca]),
                    tuple(corner_centre[i, cb]),
                    MIN_MASS_DISTANCE,
                    math.inf,
                )
            )
    for constraint in springs + joints:
        constraint.collide_bodies = False
    space.add(*springs, *joints)
    cog = np.array([complex(*b.center_of_gravity) for b in bodies])
    soft = SoftSprings(
        ends,
        local,
        bare,
        cog,
        np.array([1.0 / b.mass for b in bodies]),
        np.array([1.0 / b.moment for b in bodies]),
        CORNER_MASS,
        CORNER_MOMENT,
        SPRING_F,
        SPRING_ZETA,
        h,
    )
    return BuiltRobot(
        bodies=bodies,
        vertices=np.array(list(verts), dtype=np.intp),
        corner_body=corner_body,
        corner_centre=corner_centre,
        corner_shapes=corner_shapes,
        springs=springs,
        spring_voxel=np.repeat(np.arange(n), len(anchors)),
        soft=soft,
    )


def rest_lengths(
    f: np.ndarray, spring_voxel: np.ndarray, lo: np.ndarray, rest: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """Rest length of every spring for voxel signals ``f`` (clipped to [-1, 1]; +1 = contract).

    ``lo``, ``rest``, ``hi`` hold each spring's min / rest / max length (one entry per
    spring, e.g. ``np.tile(spring_ranges()[k], n_voxels)``).
    """
    fs = np.clip(f, -1.0, 1.0)[spring_voxel]
    return np.where(fs >= 0.0, rest - (rest - lo) * fs, rest + (hi - rest) * (-fs))
