"""dyn4j 3.3.0's continuous collision detection, reproduced (the Java simulator runs it).

The Java simulator keeps dyn4j's default ``ContinuousDetectionMode.ALL``: after
each step, every dynamic body (each corner square) is swept from its start-of-step
transform along its velocity against every static body (ground quad) whose swept
AABB overlaps its own and that it is not already touching. Conservative advancement
(GJK distance, 30 iterations) finds the first time of impact t in [0, 1]; the body
is then put back to its transform at t and pushed by ``TimeOfImpactSolver`` (up to
0.2 m along the separation normal, mass-normalised, with the matching rotation).

Two things follow, both part of the Java results:

- fast landings (feet hitting the ground at several m/s) stop at the surface
  instead of sinking into it for a step;
- spurious events. dyn4j's GJK distance does not always converge against the tall
  end-wall quad (x from 0 to 10 m, top edge from y = 100 to the floor); after its
  30 iterations it returns a negative distance, conservative advancement reports an
  impact at t = 0 and the solver shifts the square by up to 0.2 m / K and turns it
  by up to ~0.2 rad. In the Java biped this kicks a foot corner about 5 times a second.

This module is a literal port (same operations in the same order, no fused
multiply-add) of ``Gjk.distance``, ``ConservativeAdvancement.getTimeOfImpact``,
``Transform.lerp`` / ``rotate``, ``TimeOfImpactSolver.solve`` and the loop of
``World.solveTOI``, for one rectangle against static convex polygons. The same
code, in C, is in ``vsr_kernel.c`` (``wnchl.tasks.vsr.kernel``); this Python version is
the reference and the fallback, and the tests check that both give the same bits.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from wnchl.tasks.vsr import kernel


def _epsilon() -> float:
    e = 0.5  # dyn4j's Epsilon.compute()
    while 1.0 + e > 1.0:
        e *= 0.5
    return e


E = _epsilon()
GJK_EPS = math.sqrt(E)  # Gjk.DEFAULT_DISTANCE_EPSILON
CA_EPS = 4.806217383937352e-06  # ConservativeAdvancement: Math.cbrt(Epsilon.E), as Java prints it
MAX_ITER = 30  # both Gjk and ConservativeAdvancement
LINEAR_TOLERANCE = 0.005  # Settings defaults
MAX_LINEAR_CORRECTION = 0.2
INV_3 = 1.0 / 3.0
TWO_PI = 2.0 * math.pi

# A transform is (m00, m01, m10, m11, x, y), as dyn4j's Transform.


def _closest_on_segment(ax: float, ay: float, bx: float, by: float) -> tuple[float, float]:
    """Segment.getPointOnSegmentClosestToPoint(ORIGIN, a, b)."""
    px, py = 0.0 - ax, 0.0 - ay
    lx, ly = bx - ax, by - ay
    ab2 = lx * lx + ly * ly
    ap_ab = px * lx + py * ly
    if ab2 <= E:
        return ax, ay
    t = ap_ab / ab2
    t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
    return lx * t + ax, ly * t + ay


def _farthest(verts: tuple, tx: tuple, dx: float, dy: float) -> tuple[float, float]:
    """Polygon.getFarthestPoint: the vertex farthest along (dx, dy), in world coordinates."""
    m00, m01, m10, m11, x, y = tx
    lx = m00 * dx + m10 * dy
    ly = m01 * dx + m11 * dy
    vx, vy = verts[0]
    best = lx * vx + ly * vy
    for ux, uy in verts[1:]:
        p = lx * ux + ly * uy
        if p > best:
            vx, vy, best = ux, uy, p
    return m00 * vx + m01 * vy + x, m10 * vx + m11 * vy + y


def _support(v1: tuple, t1: tuple, v2: tuple, t2: tuple, dx: float, dy: float) -> tuple:
    """MinkowskiSum.getSupportPoints: (point, support point 1, support point 2)."""
    s1 = _farthest(v1, t1, dx, dy)
    s2 = _farthest(v2, t2, -dx, -dy)
    return (s1[0] - s2[0], s1[1] - s2[1]), s1, s2


def _closest_points(a: tuple, b: tuple) -> tuple[tuple[float, float], tuple[float, float]]:
    """Gjk.findClosestPoints for the segment a-b of the Minkowski difference."""
    lx, ly = b[0][0] - a[0][0], b[0][1] - a[0][1]
    if abs(lx) <= E and abs(ly) <= E:
        return a[1], a[2]
    ll = lx * lx + ly * ly
    l2 = -(lx * a[0][0] + ly * a[0][1]) / ll
    l1 = 1 - l2
    if l1 < 0:
        return b[1], b[2]
    if l2 < 0:
        return a[1], a[2]
    p1 = (a[1][0] * l1 + b[1][0] * l2, a[1][1] * l1 + b[1][1] * l2)
    p2 = (a[2][0] * l1 + b[2][0] * l2, a[2][1] * l1 + b[2][1] * l2)
    return p1, p2


def _normalize(x: float, y: float) -> tuple[float, float, float]:
    """Vector2.normalize: (x, y) scaled to length 1 and the old length (unchanged if ~0)."""
    m = math.sqrt(x * x + y * y)
    if m <= E:
        return x, y, 0.0
    k = 1.0 / m
    return x * k, y * k, m


def gjk_distance(v1: tuple, c1: tuple, t1: tuple, v2: tuple, c2: tuple, t2: tuple) -> tuple | None:
    """Gjk.distance: None if the shapes overlap, else (distance, normal, point1, point2).

    ``v*``: local vertices, ``c*``: local centre, ``t*``: transforms.
    """
    ax_, ay_ = c1
    c1x = t1[0] * ax_ + t1[1] * ay_ + t1[4]
    c1y = t1[2] * ax_ + t1[3] * ay_ + t1[5]
    bx_, by_ = c2
    c2x = t2[0] * bx_ + t2[1] * by_ + t2[4]
    c2y = t2[2] * bx_ + t2[3] * by_ + t2[5]
    dx, dy = c2x - c1x, c2y - c1y
    if abs(dx) <= E and abs(dy) <= E:
        return None
    a = _support(v1, t1, v2, t2, dx, dy)
    dx, dy = -dx, -dy
    b = _support(v1, t1, v2, t2, dx, dy)
    dx, dy = _closest_on_segment(b[0][0], b[0][1], a[0][0], a[0][1])
    c = a
    for _ in range(MAX_ITER):
        dx, dy = -dx, -dy
        if dx * dx + dy * dy <= E:
            return None
        c = _support(v1, t1, v2, t2, dx, dy)
        (pax, pay), (pbx, pby), (pcx, pcy) = a[0], b[0], c[0]
        sa = pax * pby - pay * pbx
        sb = pbx * pcy - pby * pcx
        sc = pcx * pay - pcy * pax
        if sa * sb > 0 and sa * sc > 0:
            return None
        projection = pcx * dx + pcy * dy
        if (projection - (pax * dx + pay * dy)) < GJK_EPS:
            nx, ny, _ = _normalize(dx, dy)
            return (-(pcx * nx + pcy * ny), (nx, ny), *_closest_points(a, b))
        p1 = _closest_on_segment(pax, pay, pcx, pcy)
        p2 = _closest_on_segment(pcx, pcy, pbx, pby)
        p1m = p1[0] * p1[0] + p1[1] * p1[1]
        p2m = p2[0] * p2[0] + p2[1] * p2[1]
        if p1m <= E:
            nx, ny, _ = _normalize(dx, dy)
            _, _, dist = _normalize(*p1)
            return (dist, (nx, ny), *_closest_points(a, c))
        if p2m <= E:
            nx, ny, _ = _normalize(dx, dy)
            _, _, dist = _normalize(*p2)
            return (dist, (nx, ny), *_closest_points(c, b))
        if p1m < p2m:
            b = c
            dx, dy = p1
        else:
            a = c
            dx, dy = p2
    nx, ny, _ = _normalize(dx, dy)
    return (-(c[0][0] * nx + c[0][1] * ny), (nx, ny), *_closest_points(a, b))


def rotate(tx: tuple, theta: float, x: float, y: float) -> tuple:
    """Transform.rotate(theta, x, y): rotate the transform about the point (x, y)."""
    m00, m01, m10, m11, cx, cy = tx
    cos, sin = math.cos(theta), math.sin(theta)
    rx = x - cos * x + sin * y
    ry = y - sin * x - cos * y
    return (
        cos * m00 - sin * m10,
        cos * m01 - sin * m11,
        sin * m00 + cos * m10,
        sin * m01 + cos * m11,
        cos * cx - sin * cy + rx,
        sin * cx + cos * cy + ry,
    )


def _lerp_motion(tx: tuple, dpx: float, dpy: float, da: float, alpha: float) -> tuple:
    """Transform.lerp(dp, da, alpha): translate by dp·alpha, then rotate about the new origin."""
    m00, m01, m10, m11, x, y = tx
    x += dpx * alpha
    y += dpy * alpha
    return rotate((m00, m01, m10, m11, x, y), da * alpha, x, y)


def time_of_impact(
    v1: tuple,
    c1: tuple,
    r1: float,
    t1: tuple,
    dp: tuple[float, float],
    da: float,
    v2: tuple,
    c2: tuple,
    t2: tuple,
    l_max: float,
) -> tuple | None:
    """ConservativeAdvancement.getTimeOfImpact of a moving shape against a static one.

    Returns None or (t, distance, normal, point1, point2). ``r1``: the moving shape's
    rotation radius; the static shape's motion is zero (its radius drops out).
    """
    sep = gjk_distance(v1, c1, t1, v2, c2, t2)
    if sep is None:
        return None
    d = sep[0]
    if d < CA_EPS:
        return (0.0, *sep)
    nx, ny = sep[1]
    rvx, rvy = dp[0] - 0.0, dp[1] - 0.0
    rvl = math.sqrt(rvx * rvx + rvy * rvy)
    amax = r1 * abs(da) + 0.0
    if rvl + amax == 0.0:
        return None
    lo = 0.0
    l0 = lo
    it = 0
    while d > CA_EPS and it < MAX_ITER:
        drel = (rvx * nx + rvy * ny) + amax
        if drel <= E:
            return None
        lo += d / drel
        if lo < 0.0 or lo > l_max:
            return None
        if lo <= l0:
            break
        l0 = lo
        it += 1
        moved = _lerp_motion(t1, dp[0], dp[1], da, lo)
        s = gjk_distance(v1, c1, moved, v2, c2, t2)
        if s is None:
            # dyn4j leaves the last separation in place when the shapes overlap
            lo -= 0.5 * CA_EPS / drel
            moved = _lerp_motion(t1, dp[0], dp[1], da, lo)
            s = gjk_distance(v1, c1, moved, v2, c2, t2)
            if s is not None:
                sep = s
            d = sep[0]
            break
        sep = s
        nx, ny = sep[1]
        d = sep[0]
    return (lo, *sep)


def lerp_transform(t0: tuple, t1: tuple, alpha: float) -> tuple:
    """Transform.lerp(end, alpha, result): translation and rotation angle interpolated."""
    a1 = 1.0 - alpha
    x = a1 * t0[4] + alpha * t1[4]
    y = a1 * t0[5] + alpha * t1[5]
    rs = math.atan2(t0[2], t0[0])
    re = math.atan2(t1[2], t1[0])
    diff = re - rs
    if diff < -math.pi:
        diff += TWO_PI
    if diff > math.pi:
        diff -= TWO_PI
    a = diff * alpha + rs
    cos, sin = math.cos(a), math.sin(a)
    # identity().rotate(a).translate(x, y)
    return (
        cos * 1.0 - sin * 0.0,
        cos * 0.0 - sin * 1.0,
        sin * 1.0 + cos * 0.0,
        sin * 0.0 + cos * 1.0,
        x,
        y,
    )


def solve_toi(tx: tuple, inv_m: float, inv_i: float, toi: tuple) -> tuple:
    """TimeOfImpactSolver.solve for a body of mass-normalised inverse mass and inertia
    (``m·(1/m)``, ``m·(1/I)``) against a static one; ``tx``: its transform, origin = centre.

    Returns the new transform.
    """
    _, dist, (nx, ny), (p1x, p1y), _ = toi
    c1x, c1y = tx[4], tx[5]
    r1x, r1y = p1x - c1x, p1y - c1y
    cval = dist - LINEAR_TOLERANCE
    cval = -MAX_LINEAR_CORRECTION if cval < -MAX_LINEAR_CORRECTION else min(cval, 0.0)
    rn1 = r1x * ny - r1y * nx
    k = inv_m + 0.0 + inv_i * rn1 * rn1 + 0.0
    impulse = -cval / k if k > 0.0 else 0.0
    jx, jy = nx * impulse, ny * impulse
    m00, m01, m10, m11, x, y = tx
    moved = (m00, m01, m10, m11, x + jx * inv_m, y + jy * inv_m)
    return rotate(moved, inv_i * (r1x * jy - r1y * jx), c1x, c1y)


# -- the world's TOI pass for our robot on a terrain ------------------------------------

SQUARE = 1.2  # side of a corner square (m): dyn4j's Rectangle(1.2, 1.2)
_H = SQUARE * 0.5
SQUARE_VERTS = ((-_H, -_H), (_H, -_H), (_H, _H), (-_H, _H))
SQUARE_RADIUS = math.sqrt(-_H * -_H + -_H * -_H)  # vertices[0].getMagnitude()
_MASS = 0.25 * SQUARE * SQUARE  # density · height · width
_INERTIA = _MASS * (SQUARE * SQUARE + SQUARE * SQUARE) / 12.0
SQUARE_INV_M = _MASS * (1.0 / _MASS)  # mass-normalised, as TimeOfImpactSolver
SQUARE_INV_I = _MASS * (1.0 / _INERTIA)


def polygon_centre(verts: tuple) -> tuple[float, float]:
    """Geometry.getAreaWeightedCenter (also the body's centre of mass)."""
    n = len(verts)
    acx = acy = 0.0
    for x, y in verts:
        acx += x
        acy += y
    acx *= 1.0 / n
    acy *= 1.0 / n
    cx = cy = area = 0.0
    for k in range(n):
        p1, p2 = verts[k], verts[(k + 1) % n]
        ax, ay = p1[0] - acx, p1[1] - acy
        bx, by = p2[0] - acx, p2[1] - acy
        ta = 0.5 * (ax * by - ay * bx)
        area += ta
        cx += (ax + bx) * INV_3 * ta
        cy += (ay + by) * INV_3 * ta
    if abs(area) <= E:
        return verts[0]
    cx *= 1.0 / area
    cy *= 1.0 / area
    return cx + acx, cy + acy


def ground_quads(xs: list[float], ys: list[float], depth: float) -> list[tuple]:
    """The Java ``Ground``'s bodies: per segment (local vertices, centre, radius, transform).

    Each quad is built in local coordinates and translated by its left x, as Java does.
    """
    base = min(ys) - depth
    out = []
    for i in range(1, len(xs)):
        w = xs[i] - xs[i - 1]
        verts = ((0.0, ys[i - 1]), (0.0, base), (w, base), (w, ys[i]))
        c = polygon_centre(verts)
        r2 = 0.0
        for x, y in verts:
            dx, dy = x - c[0], y - c[1]
            r2 = max(r2, dx * dx + dy * dy)
        out.append((verts, c, math.sqrt(r2), (1.0, 0.0, 0.0, 1.0, xs[i - 1], 0.0)))
    return out


def quad_boxes(quads: list[tuple]) -> list[tuple[float, float, float, float]]:
    """Per quad (x + r, x − r, y + r, y − r) of its world centre and radius: the box that
    dyn4j's swept-AABB test compares with (the quads are static: computed once)."""
    out = []
    for _, c, rad, tq in quads:
        gx = tq[0] * c[0] + tq[1] * c[1] + tq[4]
        gy = tq[2] * c[0] + tq[3] * c[1] + tq[5]
        out.append((gx + rad, gx - rad, gy + rad, gy - rad))
    return out


def square_toi(
    t0: tuple,
    t1: tuple,
    dp: tuple[float, float],
    da: float,
    quads: list[tuple],
    skip: list,
    boxes: list[tuple[float, float, float, float]] | None = None,
) -> tuple[int, tuple] | None:
    """World.solveTOI for one corner square: (quad index, toi) of the earliest impact or None.

    ``t0``/``t1``: the square's transforms at the start / end of the step; ``dp``, ``da``:
    its velocity and angular velocity times the step; ``skip[q]`` true: it touches quad q;
    ``boxes``: ``quad_boxes(quads)`` (computed here if not given).
    """
    r = SQUARE_RADIUS
    lo_x, hi_x = min(t0[4], t1[4]) - r, max(t0[4], t1[4]) + r
    lo_y, hi_y = min(t0[5], t1[5]) - r, max(t0[5], t1[5]) + r
    best, t2 = None, 1.0
    if boxes is None:
        boxes = quad_boxes(quads)
    for q, (verts, c, _, tq) in enumerate(quads):
        xr, xl, yr, yl = boxes[q]
        if lo_x > xr or hi_x < xl or lo_y > yr or hi_y < yl or skip[q]:
            continue
        toi = time_of_impact(SQUARE_VERTS, (0.0, 0.0), r, t0, dp, da, verts, c, tq, t2)
        if toi is not None and toi[0] < t2:
            t2, best = toi[0], (q, toi)
    return best


JAVA_CORNERS = (3, 2, 1, 0)  # dyn4j's vertex bodies NW, NE, SE, SW = our TL, TR, BR, BL


class RobotCCD:
    """dyn4j's TOI pass over one built robot's corner squares (the Python reference).

    Our adjacent voxels share one rigid body per lattice vertex; dyn4j's squares are
    separate bodies welded together. A lone square (e.g. a foot's outer corners, where
    most events happen) gets exactly dyn4j's correction; a square welded to others
    moves its whole body by the share a weld would pass on: its displacement times
    m_square / M and its rotation weighted by inertia (``_share``).

    Args:
        quads: the terrain's ground quads (``ground_quads``).
        corner_body, corner_centre: the built robot's tables (body of each voxel corner,
            square centre relative to the body origin).
        cog, mass, moment: per body (centre of gravity in body coordinates).
        h: the step (s).
        use_kernel: run the compiled kernel when there is one (same results).
    """

    def __init__(
        self,
        quads: list[tuple],
        corner_body: list[list[int]],
        corner_centre: list[list[tuple[float, float]]],
        cog: list[tuple[float, ...]],
        mass: list[float],
        moment: list[float],
        h: float,
        use_kernel: bool = True,
    ) -> None:
        self.quads = quads
        self.h = h
        # Squares in dyn4j's world order: voxel by voxel, NW NE SE SW; each as (corner row
        # in our (voxel, BL BR TR TL) order, body, offset from the body origin).
        self.squares = []
        for i, (bodies, offsets) in enumerate(zip(corner_body, corner_centre, strict=True)):
            for c in JAVA_CORNERS:
                self.squares.append((4 * i + c, bodies[c], offsets[c]))
        self.cog, self.mass, self.moment = cog, mass, moment
        # Contacts (begin − separate) per square and quad, as the kernel reads them.
        self.touching = np.zeros((len(self.squares), len(quads)), dtype=np.uint8)
        self.boxes = quad_boxes(quads)
        self._kernel = kernel.load() if use_kernel else None
        if self._kernel is not None:
            ffi = self._kernel[0]
            self._tables = (
                np.array([r for r, _, _ in self.squares], dtype=np.intc),
                np.array([b for _, b, _ in self.squares], dtype=np.intc),
                np.array([o for _, _, o in self.squares], dtype=np.float64),
                np.array(cog, dtype=np.float64),
                np.array(
                    [[*np.ravel(v), *c, r, t[4], t[5]] for v, c, r, t in quads], dtype=np.float64
                ),
                np.array(self.boxes, dtype=np.float64),
            )
            self._out = np.zeros((len(self.squares), 13))
            # The call's arguments after ``rows``, built once (cffi casts cost µs each).
            sq_row, sq_body, sq_off, cog_a, quads_a, boxes_a = self._tables

            def ptr(a: np.ndarray, ctype: str) -> object:
                return ffi.cast(ctype, ffi.from_buffer(a))

            self._args = (
                len(self.squares),
                ptr(sq_row, "int *"),
                ptr(sq_body, "int *"),
                ptr(sq_off, "double *"),
                ptr(cog_a, "double *"),
                self.h,
                _H,
                SQUARE_RADIUS,
                SQUARE_INV_M,
                SQUARE_INV_I,
                len(self.quads),
                ptr(quads_a, "double *"),
                ptr(boxes_a, "double *"),
                ptr(self.touching, "unsigned char *"),
                ptr(self._out, "double *"),
                len(self.squares),
            )
            self._rows: np.ndarray | None = None

    def contact(self, square: int, quad: int, delta: int) -> None:
        """Count a begin (+1) / separate (−1) between a square and a ground quad.

        chipmunk may report a separate without a begin (a pair that never touched
        while its boxes overlapped): the count stays at 0.
        """
        n = int(self.touching[square, quad]) + delta
        if n >= 0:
            self.touching[square, quad] = n

    def events(self, rows: np.ndarray | list[list[float]]) -> list[tuple[int, tuple, tuple]]:
        """(square, predicted transform, new transform) for every square with an impact
        this step.

        ``rows[k]``: (angle, origin x, origin y, cog vx, cog vy, ω) of corner row k's body
        (the kernel takes the (rows, 6) array, the Python reference its ``tolist()``).
        """
        if self._kernel is not None:
            return self._events_c(self._kernel, rows)
        h = self.h
        out = []
        touching = self.touching.tolist()
        for s, (row, body, (ox, oy)) in enumerate(self.squares):
            a, x, y, vx, vy, w = rows[row]
            t0, t1, dp, da = self._sweep(a, x, y, vx, vy, w, body, ox, oy, h)
            hit = square_toi(t0, t1, dp, da, self.quads, touching[s], self.boxes)
            if hit is not None:
                _, toi = hit
                moved = lerp_transform(t0, t1, toi[0])
                out.append((s, t1, solve_toi(moved, SQUARE_INV_M, SQUARE_INV_I, toi)))
        return out

    def _events_c(
        self, kern: tuple[Any, Any], rows: np.ndarray | list[list[float]]
    ) -> list[tuple[int, tuple, tuple]]:
        ffi, lib = kern
        if rows is not self._rows:  # the env passes the same state buffer every step
            rows = np.ascontiguousarray(rows, dtype=np.float64)
            self._rows, self._rows_ptr = rows, ffi.cast("double *", ffi.from_buffer(rows))
        out = self._out
        n = lib.vsr_toi(self._rows_ptr, *self._args)
        if n == 0:
            return []
        return [(int(o[0]), tuple(o[1:7].tolist()), tuple(o[7:13].tolist())) for o in out[:n]]

    def _sweep(
        self,
        a: float,
        x: float,
        y: float,
        vx: float,
        vy: float,
        w: float,
        body: int,
        ox: float,
        oy: float,
        h: float,
    ) -> tuple[tuple, tuple, tuple[float, float], float]:
        cos, sin = math.cos(a), math.sin(a)
        cx = x + (cos * ox - sin * oy)
        cy = y + (sin * ox + cos * oy)
        gx, gy = self.cog[body]
        # velocity of the square's centre: v_cog + ω × (centre − cog)
        rx = cx - (x + (cos * gx - sin * gy))
        ry = cy - (y + (sin * gx + cos * gy))
        sx, sy = vx - w * ry, vy + w * rx
        t0 = (cos, -sin, sin, cos, cx, cy)
        a1 = a + h * w
        c1, s1 = math.cos(a1), math.sin(a1)
        t1 = (c1, -s1, s1, c1, cx + h * sx, cy + h * sy)
        return t0, t1, (sx * h, sy * h), w * h

    def share(
        self, square: int, t1: tuple, new: tuple, rows: list[list[float]]
    ) -> tuple[int, float, float, float]:
        """(body, Δx, Δy, Δθ) of the body's predicted state for one square's correction."""
        row, body, _ = self.squares[square]
        dx, dy = new[4] - t1[4], new[5] - t1[5]
        dth = math.atan2(new[2], new[0]) - math.atan2(t1[2], t1[0])
        dth = (dth + math.pi) % TWO_PI - math.pi
        m, big_m, big_i = _MASS, self.mass[body], self.moment[body]
        if big_m <= m * 1.0000001:  # a lone square: dyn4j's correction as it is
            return body, dx, dy, dth
        a, x, y, vx, vy, w = rows[row]
        gx, gy = self.cog[body]
        cos, sin = math.cos(a + self.h * w), math.sin(a + self.h * w)
        rx = t1[4] - (x + self.h * vx + (cos * gx - sin * gy))
        ry = t1[5] - (y + self.h * vy + (sin * gx + cos * gy))
        k = m / big_m
        return body, dx * k, dy * k, (_INERTIA * dth + m * (rx * dy - ry * dx)) / big_i
