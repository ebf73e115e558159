"""A naive, literal re-implementation of dyn4j 3.3.0's step for one free voxel (tests only).

Four 1.2 m corner squares of 0.36 kg, 18 ``DistanceJoint`` soft constraints
(8 Hz, damping ratio 0.3) in the Java ``Voxel.assemble`` order, no gravity, no
contacts (the rope joints stay slack in the actuation range). One step as
``Island.solve``: integrate velocities with damping, ``initializeConstraints``
(effective mass, γ, bias, warm start), 10 velocity iterations, integrate
positions. Plain Python loops: slow, but written to be read against dyn4j.
"""

from __future__ import annotations

import math

M, I = 0.36, 0.36 * (1.2**2 + 1.2**2) / 12.0
H = 1.0 / 60.0
F, ZETA, DAMP = 8.0, 0.3, 0.1
ITER = 10
HALF = 0.6  # half the corner square's side
C = 0.9  # corner-square centre offset from the voxel centre (3 / 2 - 0.6)


def _cross(a: complex, b: complex) -> float:
    return a.real * b.imag - a.imag * b.real


class Dyn4jVoxel:
    """State: centres ``p`` (complex), angles ``a``, velocities ``v``, ``w`` of NW, NE, SE, SW."""

    def __init__(self, centre: complex = 0j) -> None:
        self.p = [centre + complex(-C, C), centre + complex(C, C), centre + complex(C, -C)]
        self.p.append(centre + complex(-C, -C))
        self.a = [0.0] * 4
        self.v = [0j] * 4
        self.w = [0.0] * 4
        m = HALF
        # (body1, body2, anchor offset from body1's centre, from body2's centre), Java order.
        joints = [
            (0, 1, complex(m, -m), complex(-m, -m)),  # SIDE_INTERNAL
            (1, 2, complex(-m, -m), complex(-m, m)),
            (2, 3, complex(-m, m), complex(m, m)),
            (3, 0, complex(m, m), complex(m, -m)),
            (0, 1, complex(m, m), complex(-m, m)),  # SIDE_EXTERNAL
            (1, 2, complex(m, -m), complex(m, m)),
            (2, 3, complex(-m, -m), complex(m, -m)),
            (3, 0, complex(-m, m), complex(-m, -m)),
            (0, 1, complex(m, m), complex(-m, -m)),  # SIDE_CROSS
            (0, 1, complex(m, -m), complex(-m, m)),
            (1, 2, complex(m, -m), complex(-m, m)),
            (1, 2, complex(-m, -m), complex(m, m)),
            (2, 3, complex(-m, m), complex(m, -m)),
            (2, 3, complex(-m, -m), complex(m, m)),
            (3, 0, complex(-m, m), complex(m, -m)),
            (3, 0, complex(m, m), complex(-m, -m)),
            (0, 2, 0j, 0j),  # CENTRAL_CROSS
            (1, 3, 0j, 0j),
        ]
        self.joints = joints
        self.impulse = [0.0] * len(joints)

    def anchor(self, b: int, local: complex) -> complex:
        return self.p[b] + local * complex(math.cos(self.a[b]), math.sin(self.a[b]))

    def outer_corners(self) -> list[complex]:
        """Outer corners NW, NE, SE, SW (the voxel polygon)."""
        offs = [
            complex(-HALF, HALF),
            complex(HALF, HALF),
            complex(HALF, -HALF),
            complex(-HALF, -HALF),
        ]
        return [self.anchor(b, offs[b]) for b in range(4)]

    def area(self) -> float:
        q = self.outer_corners()
        s = 0.0
        for i in range(4):
            s += _cross(q[i], q[(i + 1) % 4])
        return abs(s) / 2.0

    def step(self, distances: list[float]) -> None:
        w = 2 * math.pi * F
        lin = 1.0 - H * DAMP
        self.v = [v * lin for v in self.v]
        self.w = [x * lin for x in self.w]
        state = []
        for j, (b1, b2, l1, l2) in enumerate(self.joints):
            r1 = l1 * complex(math.cos(self.a[b1]), math.sin(self.a[b1]))
            r2 = l2 * complex(math.cos(self.a[b2]), math.sin(self.a[b2]))
            n = (self.p[b1] + r1) - (self.p[b2] + r2)
            length = abs(n)
            n = n / length
            inv_mass = 2 / M + (_cross(r1, n) ** 2 + _cross(r2, n) ** 2) / I
            inv_k = 1.0 / inv_mass
            d = 2.0 * inv_k * ZETA * w
            k = inv_k * w * w
            gamma = 1.0 / (H * (d + H * k))
            bias = (length - distances[j]) * H * k * gamma
            inv_k = 1.0 / (inv_mass + gamma)
            state.append((r1, r2, n, inv_k, gamma, bias))
            self._apply(b1, b2, r1, r2, n * self.impulse[j])  # warm start (dt ratio 1)
        for _ in range(ITER):
            for j, (b1, b2, _, _) in enumerate(self.joints):
                r1, r2, n, inv_k, gamma, bias = state[j]
                v1 = self.v[b1] + 1j * r1 * self.w[b1]
                v2 = self.v[b2] + 1j * r2 * self.w[b2]
                jv = (v1 - v2).real * n.real + (v1 - v2).imag * n.imag
                lam = -inv_k * (jv + bias + gamma * self.impulse[j])
                self.impulse[j] += lam
                self._apply(b1, b2, r1, r2, n * lam)
        for b in range(4):
            self.p[b] += self.v[b] * H
            self.a[b] += self.w[b] * H

    def _apply(self, b1: int, b2: int, r1: complex, r2: complex, j: complex) -> None:
        self.v[b1] += j / M
        self.w[b1] += _cross(r1, j) / I
        self.v[b2] -= j / M
        self.w[b2] -= _cross(r2, j) / I
