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
        # Constants folded into the two inverse effective masses so that
        #   inv_b = 1 / (m_bare ω²) = 1 / k              (stiffness = 1 / inv_b)
        #   inv_o = C / M, C = h (2 ζ ω + h ω²) / ω²     (h (c + h k) / M = inv_o / inv_b)
        # and the damping c' = M ln(1 + h (c + h k) / M) / h = C ln(1 + …) / (h inv_o).
        c = h * (2.0 * damping_ratio * w + h * w * w) / (w * w)
        scale = np.array([c, 1.0 / (w * w)])
        self._damp_scale = c / h
        self._flat_ends = ends.reshape(-1)
        # Levers: anchor from the body origin, from the body's cog, from the bare square's centre.
        self._a0 = anchors.reshape(-1)
        lever = np.stack([anchors - cog[ends], anchors - bare_centres])  # (kind, end, S)
        inv_i = np.stack([inv_moment[ends], np.full((2, s), 1.0 / bare_moment)])
        inv_m = np.stack([inv_mass[ends[0]] + inv_mass[ends[1]], np.full(s, 2.0 / bare_mass)])
        # (r × n)² with r = R·L, n = δ/|δ|: (Im(conj(L) · conj(R) n))² =
        # (|L|² − Re(conj(L)² · conj(R)² n²)) / 2, and conj(R)² n² = conj(R² · conj(n)²),
        # conj(n)² = conj(δ) / δ. So 1/m = Σ_ends (|L|²/2)/I + Σ 1/m_i − Re(Σ_ends K·R²·conj(n)²)
        # with K = conj(conj(L)²)/(2 I) = L² / (2 I).
        self._k = (lever**2 / 2.0 * inv_i) * scale[:, None, None]
        self._c0 = ((np.abs(lever) ** 2 / 2.0 * inv_i).sum(axis=1) + inv_m) * scale[:, None]
        # Work buffers.
        self._rot = np.zeros(2 * s, dtype=np.complex128)
        self._rot2 = self._rot.reshape(2, s)
        self._p = np.zeros(2 * s, dtype=np.complex128)
        self._delta = np.zeros(s, dtype=np.complex128)
        self._nc2 = np.zeros(s, dtype=np.complex128)
        self._h = np.zeros((2, 2, s), dtype=np.complex128)
        self._hs = np.zeros((2, s), dtype=np.complex128)
        self._inv = np.zeros((2, s))
        self._tmp = np.zeros(s)

    def bind(self, rows: np.ndarray) -> None:
        """Map body indices to the rows of the state arrays given to ``parameters``."""
        self._flat_ends = np.asarray(rows, dtype=np.intp)[self.ends].reshape(-1)

    def parameters(self, rot: np.ndarray, origin: np.ndarray, out: np.ndarray) -> None:
        """Write stiffness into ``out[0]`` and pymunk damping into ``out[1]`` (each (S,)).

        ``rot`` (e^{iθ}) and ``origin`` (complex): the bodies' rotations and origin
        positions, in the rows given to ``bind``.
        """
        rot_e, p, s = self._rot, self._p, self.n
        rot.take(self._flat_ends, out=rot_e)
        origin.take(self._flat_ends, out=p)
        np.multiply(rot_e, self._a0, out=self._h.reshape(-1)[: 2 * s])
        np.add(p, self._h.reshape(-1)[: 2 * s], out=p)  # world anchors
        delta, nc2 = self._delta, self._nc2
        np.subtract(p[s:], p[:s], out=delta)
        np.conjugate(delta, out=nc2)
        np.divide(nc2, delta, out=nc2)  # conj(n)²
        np.square(rot_e, out=rot_e)  # R²
        hh = self._h
        np.multiply(self._k, self._rot2, out=hh)
        hs = self._hs
        np.add(hh[:, 0], hh[:, 1], out=hs)
        np.multiply(hs, nc2, out=hs)
        inv = self._inv
        np.subtract(self._c0, hs.real, out=inv)
        inv_o, inv_b = inv[0], inv[1]
        np.divide(1.0, inv_b, out=out[0])  # k = m_bare ω²
        t = self._tmp
        np.divide(inv_o, inv_b, out=t)  # h (c + h k) / M
        np.log1p(t, out=t)
        np.divide(t, inv_o, out=t)
        np.multiply(t, self._damp_scale, out=out[1])
