"""The voxels' spring-dampers as dyn4j's soft distance joints, hosted on pymunk springs.

The Java simulator's springs are dyn4j ``DistanceJoint``s with a frequency and a
damping ratio: soft constraints (Catto). Each step, for the joint's effective
mass ``m`` (between the two *bare* corner masses, at the current geometry) it
sets ``k = m ω²``, ``c = 2 m ζ ω``, ``γ = 1 / (h (c + h k))`` and a bias
``x h k γ``; the solver's fixed point is backward Euler for the spring-damper:
``M v' = M v − h (k (x + h v') + c v')``, ``x' = x + h v'``.

A pymunk ``DampedSpring`` applies ``k x`` explicitly at the positions it has just
integrated (``y = X + h V``), then decays the relative velocity by
``exp(−c' h / M)`` (``M``: its own effective mass, on our welded bodies). In the
variable ``y`` its step is ``v' = e (v − h k y / M)``, ``y' = y + h v'``: the same
map as dyn4j's when the stiffness is ``k`` and ``e = 1 / (1 + h (c + h k) / M)``.
So every control step we recompute, for every spring at once, dyn4j's ``k`` from
the current geometry and the damping ``c' = M ln(1 + h (c + h k) / M) / h``, and
write them, with the rest lengths, straight into chipmunk's spring structs.

That write goes to private memory: the field offsets are probed once (by setting
values through pymunk and finding them), every view is checked against the C
getters, and on any doubt the writer falls back to pymunk's setters (slow but
exact). Verified on the pymunk versions pinned in ``pyproject.toml``.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

FIELDS = ("rest_length", "stiffness", "damping")


def _probe_offsets() -> tuple[int, ...] | None:
    """Byte offsets of restLength, stiffness, damping inside cpDampedSpring, or None."""
    from pymunk._chipmunk_cffi import ffi

    a, b = pymunk.Body(1, 1), pymunk.Body(1, 1)
    spring = pymunk.DampedSpring(a, b, (0, 0), (0, 0), 1.0, 1.0, 0.0)
    raw = ffi.buffer(ffi.cast("char *", spring._constraint), 512)
    out = []
    for name in FIELDS:
        found = None
        for probe in (1234.5678125, -8765.4321875):
            setattr(spring, name, probe)
            words = np.frombuffer(raw, dtype=np.float64)
            hits = set(np.flatnonzero(words == probe).tolist())
            found = hits if found is None else found & hits
        if not found or len(found) != 1:
            return None
        out.append(8 * found.pop())
    return tuple(out) if len(set(out)) == len(out) else None


_OFFSETS: list[tuple[int, ...] | None] = []


class SpringFieldWriter:
    """Writes rest length, stiffness and damping of many springs with one assignment.

    ``write(values)`` takes a (3, S) array: rows in ``FIELDS`` order, columns in
    the order of ``springs``. Keep the springs alive while the writer is used.
    """

    def __init__(self, springs: list[pymunk.DampedSpring], fast: bool = True) -> None:
        from pymunk._chipmunk_cffi import ffi

        self._springs = springs
        self._view: np.ndarray | None = None
        if not _OFFSETS:
            _OFFSETS.append(_probe_offsets())
        offs = _OFFSETS[0]
        if not fast or offs is None or not springs:
            return
        base_addr = np.array(
            [int(ffi.cast("uintptr_t", s._constraint)) for s in springs], np.uint64
        )
        addr = base_addr[None, :] + np.array(offs, dtype=np.uint64)[:, None]
        base = int(addr.min())
        span = int(addr.max()) - base + 8
        # One view from the lowest to the highest field: only our fields are ever
        # written, so its span (the heap's spread, large under valgrind) does not matter.
        if np.any((addr - base) % 8):
            return
        view = np.frombuffer(ffi.buffer(ffi.cast("char *", base), span), dtype=np.float64)
        idx = ((addr - base) // 8).astype(np.intp)
        old = view[idx].copy()
        probe = old + 0.125
        view[idx] = probe
        ok = all(
            getattr(s, name) == probe[f, j]
            for f, name in enumerate(FIELDS)
            for j, s in enumerate(springs)
        )
        view[idx] = old
        if ok:
            self._view, self._idx = view, idx

    @property
    def fast(self) -> bool:
        return self._view is not None

    def write(self, values: np.ndarray) -> None:
        if self._view is not None:
            self._view[self._idx] = values
            return
        for f, name in enumerate(FIELDS):
            for s, v in zip(self._springs, values[f].tolist(), strict=True):
                setattr(s, name, v)


class SoftSprings:
    """Per-step dyn4j stiffness and damping for every spring of a built robot.

    Args:
        ends: (2, S) body index (into the robot's bodies) of each spring's two ends.
        anchors: (2, S) complex anchor points, local to each end's body origin.
        bare_centres: (2, S) complex centre of the corner square each anchor belongs to
            (body-local): dyn4j's joint sees that square alone as its body.
        cog: (V,) complex centre of gravity of each body (body-local).
        inv_mass, inv_moment: (V,) of our (welded) bodies.
        bare_mass, bare_moment: of one corner square.
        frequency, damping_ratio: dyn4j's joint settings; h: the step (s).
    """

    def __init__(
        self,
        ends: np.ndarray,
        anchors: np.ndarray,
        bare_centres: np.ndarray,
        cog: np.ndarray,
        inv_mass: np.ndarray,
        inv_moment: np.ndarray,
        bare_mass: float,
        bare_moment: float,
        frequency: float,
        damping_ratio: float,
        h: float,
    ) -> None:
        s = ends.shape[1]
        self.n = s
        self.ends = ends
        w = 2.0 * math.pi * frequency
        # k = m_bare ω² = ω² / inv_b, c = 2 ζ ω / inv_b, so h (c + h k) / M = hh · inv_o / inv_b
        # and c' = M ln(1 + h (c + h k) / M) / h = log1p(hh · inv_o / inv_b) / (h · inv_o).
        self.w2 = w * w
        self.hh = h * (2.0 * damping_ratio * w + h * w * w)
        self.h = h
        self.bare_inv_m2 = 2.0 / bare_mass
        self.bare_inv_i = 1.0 / bare_moment

        # Per spring end (end-major: A of every spring, then B): anchor from the body
        # origin, lever from the body's cog and from the bare square's centre, 1/m, 1/I.
        def xy(z: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(np.stack([z.real, z.imag], axis=-1))

        self.anchor = xy(anchors)
        self.lever_o = xy(anchors - cog[ends])
        self.lever_b = xy(anchors - bare_centres)
        self.inv_m = np.ascontiguousarray(inv_mass[ends])
        self.inv_i = np.ascontiguousarray(inv_moment[ends])
        self.rows = np.array(ends)

    def bind(self, rows: np.ndarray) -> None:
        """Map body indices to the rows of the state arrays given to ``parameters``."""
        self.rows = np.asarray(rows, dtype=np.intp)[self.ends]

    def parameters(self, rot: np.ndarray, origin: np.ndarray, out: np.ndarray) -> None:
        """Write stiffness into ``out[0]`` and pymunk damping into ``out[1]`` (each (S,)).

        ``rot`` (e^{iθ}) and ``origin`` (complex): the bodies' rotations and origin
        positions, in the rows given to ``bind``. The numpy reference of the kernel's
        ``vsr_springs`` (same operations in the same order).
        """
        c, sn = rot.real[self.rows], rot.imag[self.rows]  # (2, S)
        ox, oy = origin.real[self.rows], origin.imag[self.rows]
        ax, ay = self.anchor[..., 0], self.anchor[..., 1]
        px = ox + (c * ax - sn * ay)  # world anchors
        py = oy + (sn * ax + c * ay)
        dx, dy = px[1] - px[0], py[1] - py[0]
        length = np.sqrt(dx * dx + dy * dy)
        nx, ny = dx / length, dy / length
        lx, ly = self.lever_o[..., 0], self.lever_o[..., 1]
        cro = (c * lx - sn * ly) * ny - (sn * lx + c * ly) * nx  # r × n, our bodies
        bx, by = self.lever_b[..., 0], self.lever_b[..., 1]
        crb = (c * bx - sn * by) * ny - (sn * bx + c * by) * nx  # the bare squares
        inv_o = (self.inv_m[0] + self.inv_m[1]) + (
            cro[0] * cro[0] * self.inv_i[0] + cro[1] * cro[1] * self.inv_i[1]
        )
        inv_b = self.bare_inv_m2 + (
            crb[0] * crb[0] * self.bare_inv_i + crb[1] * crb[1] * self.bare_inv_i
        )
        x = self.hh * inv_o / inv_b
        out[0] = self.w2 / inv_b
        out[1] = [math.log1p(v) for v in x.tolist()]  # libm, as the kernel's
        out[1] /= self.h * inv_o
