"""Voxel sensors, vectorised over the robot: area, touch, velocity, lidar.

Every control step :class:`SensorBank` reads all bodies in one batch call and
computes every voxel's ``a, t, vx, vy, l1, l2, l3`` with a handful of numpy calls
(numpy's per-call overhead, not arithmetic, is the cost at this size), then
gathers the configured entries into the observation. All values are in [0, 1].

Planar vectors are complex numbers: rotations are products, no trigonometry.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch as pbatch
from pymunk._chipmunk_cffi import ffi, lib

from wnchl.tasks.vsr.robot import SENSOR_ORDER, RobotSpec
from wnchl.tasks.vsr.voxel import BL, BR, GROUND_CATEGORY, SIDE, TL, TR, BuiltRobot

TOUCH_WINDOW = 16  # readings: 0.25 s at 60 Hz (both ends included)
VELOCITY_WINDOW = 31  # readings: 0.5 s at 60 Hz
VELOCITY_SCALE = 4.0  # 0.5 + 0.5·tanh(v / 4): soft normalisation over ±8 m/s
AREA_GAIN = 4.0  # 0.5 + 0.5·tanh(4 (ar − 1))
LIDAR_RANGE = 10.0  # m
LIDAR_ANGLES = np.deg2rad([-30.0, 0.0, 30.0])  # around the voxel's east axis
_RAY = LIDAR_RANGE * np.exp(1j * LIDAR_ANGLES)
_NULL = ffi.NULL
_FIELDS = (
    pbatch.BodyFields.POSITION
    | pbatch.BodyFields.ANGLE
    | pbatch.BodyFields.VELOCITY
    | pbatch.BodyFields.ANGULAR_VELOCITY
)
_LAYOUT = pbatch.get_body_layout(_FIELDS)
_STRIDE = _LAYOUT.float_stride
COL_ANGLE = _LAYOUT[pbatch.BodyFields.ANGLE][0]
COL_POS = _LAYOUT[pbatch.BodyFields.POSITION][0]
COL_VEL = _LAYOUT[pbatch.BodyFields.VELOCITY][0]
COL_W = _LAYOUT[pbatch.BodyFields.ANGULAR_VELOCITY][0]



def observation_index(robot: RobotSpec) -> np.ndarray:
    """Observation order as flat indices into the (N, 7) table ``[a, t, vx, vy, l1, l2, l3]``."""
    col = {"a": (0,), "t": (1,), "v": (2, 3), "l": (4, 5, 6)}
    idx = []
    for i, cell in enumerate(robot.sensors):
        for s in SENSOR_ORDER:
            if s in cell:
                idx.extend(i * 7 + c for c in col[s])
    return np.array(idx, dtype=np.intp)


def area_value(ar: float) -> float:
    """The ``a`` sensor for area ratio ``ar``."""
    return 0.5 + 0.5 * math.tanh(AREA_GAIN * (ar - 1.0))


class SensorBank:
    """Senses one robot. ``attach`` to each episode's freshly built robot, then ``sense``."""

    def __init__(self, robot: RobotSpec) -> None:
        self.robot = robot
        n = self.n = robot.n_voxels
        self.obs_index = observation_index(robot)
        # Internal flat feature vector F = [tanh-normalised a (N), vx (N), vy (N) | t (N) |
        # l (3N)]; map the (N, 7) table's flat index to F.
        v, c = np.divmod(np.arange(7 * n), 7)
        to_f = np.select(
            [c == 0, c == 1, c == 2, c == 3],
            [v, 3 * n + v, n + v, 2 * n + v],
            4 * n + 3 * v + (c - 4),
        )
        self._gather = to_f[self.obs_index]
        self._table_gather = to_f.reshape(n, 7)
        self.lidar_voxels = np.array([i for i, s in enumerate(robot.sensors) if "l" in s], np.intp)
        self._lidar_slots = (4 * n + 3 * self.lidar_voxels[:, None] + np.arange(3)).ravel()
        self._f = np.ones(7 * n)
        self._pre = np.zeros(3 * n)
        self._touch = np.zeros((TOUCH_WINDOW, n))
        self._vel = np.zeros((VELOCITY_WINDOW, n), dtype=np.complex128)
        # Window means as dot products with 1/k weights, for k = 1..window readings.
        self._touch_w = [np.full(k, 1.0 / k) for k in range(1, TOUCH_WINDOW + 1)]
        self._vel_w = [
            np.full(k, 1.0 / (k * VELOCITY_SCALE)) for k in range(1, VELOCITY_WINDOW + 1)
        ]
        self._count = 0
        self._buffer = pbatch.Buffer()
        self.lidar_filter = pymunk.ShapeFilter(mask=GROUND_CATEGORY)
        # Direct C calls for the lidar: pymunk's wrapper builds result objects per ray.
        self._flt = ffi.new("cpShapeFilter *", tuple(self.lidar_filter))[0]
        self._info = ffi.new("cpSegmentQueryInfo *")
        self._segq = lib.cpSpaceSegmentQueryFirst
        # One linear map from the 4N corner positions to e1, e2, centre, d1, d2 (N each):
        # bottom edge, top edge, centre, and the two diagonals (area = ½ |d1 × d2|).
        m = np.zeros((5 * n, 4 * n))
        for i in range(n):
            b = 4 * i
            m[i, [b + BR, b + BL]] = (1, -1)
            m[n + i, [b + TR, b + TL]] = (1, -1)
            m[2 * n + i, b : b + 4] = 0.25
            m[3 * n + i, [b + TR, b + BL]] = (1, -1)
            m[4 * n + i, [b + TL, b + BR]] = (1, -1)
        self._geom = m.astype(np.complex128)
        self._corner_sum = np.kron(np.eye(n), np.full((1, 4), 0.25)).astype(np.complex128)
        # Last reading, for the renderer, the fitness and the tests.
        self.corners_c = np.zeros(4 * n, dtype=np.complex128)
        self.centres_c = np.zeros(n, dtype=np.complex128)
        self.axis = np.ones(n, dtype=np.complex128)
        self.area_ratio = np.ones(n)
        self.touching = np.zeros(n, dtype=bool)

    def attach(self, space: pymunk.Space, built: BuiltRobot) -> None:
        """Bind to a freshly built robot and clear the windows."""
        self.space = space
        self.built = built
        # The batch read lists bodies in insertion order; map them to ours.
        order = {b: k for k, b in enumerate(space.bodies)}
        self._batch_row = np.array([order[b] for b in built.bodies], dtype=np.intp)
        self._corner_rows = self._batch_row[built.corner_body.ravel()]
        cog = np.array([tuple(b.center_of_gravity) for b in built.bodies])
        # i · (offset of each corner square's centre from its body's centre of gravity).
        arm = (built.corner_centre - cog[built.corner_body]).reshape(-1, 2)
        self._iarm = 1j * (arm[:, 0] + 1j * arm[:, 1])
        self._shape_voxel = {
            s: i for i, shapes in enumerate(built.corner_shapes) for s in shapes
        }
        self._contacts = np.zeros(self.n, dtype=np.int64)  # ground contacts per voxel
        self._count = 0
        self._touch[:] = 0.0
        self._vel[:] = 0.0
        self._f[:] = 1.0

    # Collision callbacks (robot shape vs ground): count contacts per voxel.
    def on_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        a, b = arbiter.shapes
        i = self._shape_voxel.get(a, self._shape_voxel.get(b))
        if i is not None:
            self._contacts[i] += 1

    def on_separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        a, b = arbiter.shapes
        i = self._shape_voxel.get(a, self._shape_voxel.get(b))
        if i is not None and self._contacts[i] > 0:
            self._contacts[i] -= 1

    def _read_raw(self) -> np.ndarray:
        buf = self._buffer
        buf.clear()
        pbatch.get_space_bodies(self.space, _FIELDS, buf)
        return np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, _STRIDE)

    def read_state(self) -> np.ndarray:
        """(V, 6) rows [angle, x, y, vx, vy, ω] per body in ``built.bodies`` order.

        Positions are body origins (= lattice vertices); velocities are those of
        the centres of gravity.
        """
        return self._read_raw()[self._batch_row]

    def sense(self) -> np.ndarray:
        """Read the world, update the windows; return the observation (all in [0, 1])."""
        n = self.n
        cs = self._read_raw()[self._corner_rows]  # (4N, 6): corners BL BR TR TL per voxel
        z = np.ascontiguousarray(cs[:, COL_POS : COL_POS + 2]).view(np.complex128).ravel()
        self.corners_c = z
        g = self._geom @ z
        e1, e2, centre, d1, d2 = g[:n], g[n : 2 * n], g[2 * n : 3 * n], g[3 * n : 4 * n], g[4 * n :]
        self.centres_c = centre
        ar = (d1.conj() * d2).imag * (0.5 / (SIDE * SIDE))
        self.area_ratio = ar
        # Voxel axis: mean direction of its bottom and top edges.
        with np.errstate(invalid="ignore", divide="ignore"):  # NaN state: env ends the episode
            u = e1 / np.abs(e1) + e2 / np.abs(e2)
            u /= np.abs(u)
        self.axis = u
        # Corner-mass centres' velocity v_cog + iω·e^{iα}·arm, mean per voxel, in its frame.
        v = np.ascontiguousarray(cs[:, COL_VEL : COL_VEL + 2]).view(np.complex128).ravel()
        v += cs[:, COL_W] * (np.exp(1j * cs[:, COL_ANGLE]) * self._iarm)
        self._vel[self._count % VELOCITY_WINDOW] = (self._corner_sum @ v) * u.conj()
        self.touching = self._contacts > 0
        self._touch[self._count % TOUCH_WINDOW] = self.touching
        self._count += 1
        nv = min(self._count, VELOCITY_WINDOW)
        nt = min(self._count, TOUCH_WINDOW)
        pre = self._pre
        pre[:n] = AREA_GAIN * (ar - 1.0)
        pre[n:] = (self._vel_w[nv - 1] @ self._vel[:nv]).view(np.float64).reshape(n, 2).T.ravel()
        f = self._f
        f[: 3 * n] = 0.5 + 0.5 * np.tanh(pre)
        f[3 * n : 4 * n] = self._touch_w[nt - 1] @ self._touch[:nt]
        if len(self.lidar_voxels):
            self._lidar(u)
        return f[self._gather]

    @property
    def features(self) -> np.ndarray:
        """(N, 7) table ``[a, t, vx, vy, l1, l2, l3]`` of the last reading (lidar = 1 if unused)."""
        return self._f[self._table_gather]

    @property
    def corners(self) -> np.ndarray:
        """(N, 4, 2) outer corners (BL, BR, TR, TL) of every voxel at the last reading."""
        return self.corners_c.view(np.float64).reshape(self.n, 4, 2)

    @property
    def centres(self) -> np.ndarray:
        """(N, 2) voxel centres at the last reading."""
        return self.centres_c.view(np.float64).reshape(self.n, 2)

    @property
    def angles(self) -> np.ndarray:
        """(N,) voxel axis angles (rad) at the last reading."""
        return np.angle(self.axis)

    def lidar_rays(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """(start, hit point or range end) of every lidar ray at the last reading."""
        out = []
        lv = self.lidar_voxels
        vals = self._f[self._lidar_slots].reshape(-1, 3)
        for k, i in enumerate(lv):
            c = self.centres_c[i]
            for j in range(3):
                e = c + self.axis[i] * _RAY[j] * vals[k, j]
                out.append(((c.real, c.imag), (e.real, e.imag)))
        return out

    def _lidar(self, u: np.ndarray) -> None:
        lv = self.lidar_voxels
        start = np.repeat(self.centres_c[lv], 3)
        end = start + (u[lv][:, None] * _RAY).ravel()
        out = []
        query, space, flt, info, null = self._segq, self.space._space, self._flt, self._info, _NULL
        for s, e in zip(start.tolist(), end.tolist(), strict=True):
            hit = query(space, (s.real, s.imag), (e.real, e.imag), 0.0, flt, info)
            out.append(1.0 if hit == null else info.alpha)
        self._f[self._lidar_slots] = out
