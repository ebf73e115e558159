"""Voxel sensors, vectorised over the robot: area, touch, velocity, lidar.

Every control step :class:`SensorBank` reads all bodies in one C call and
computes every voxel's ``a, t, vx, vy, l1, l2, l3`` with a few dozen numpy calls
into preallocated buffers (numpy's per-call overhead, not arithmetic, is the
cost at this size), then gathers the configured entries into the observation.
All values are in [0, 1].

Planar vectors are complex numbers: rotations are products, no trigonometry.
The arithmetic (operations, operand order, BLAS calls) is fixed: episodes are
chaotic, so any change of rounding would change fitness values
(``tools/check_vsr_bitwise.py`` guards this).
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch as pbatch
from pymunk._chipmunk_cffi import ffi, lib
from scipy.special import expit

from wnchl.tasks.vsr.robot import SENSOR_ORDER, RobotSpec
from wnchl.tasks.vsr.voxel import BL, BR, GROUND_CATEGORY, SIDE, TL, TR, BuiltRobot

TOUCH_INTERVAL = 0.25  # s: Average(Touch, 0.25)
VELOCITY_INTERVAL = 0.5  # s: Average(Velocity, 0.5)
TOUCH_WINDOW = 16  # most readings a window holds: 0.25 s at 60 Hz, both ends included
VELOCITY_WINDOW = 31  # 0.5 s at 60 Hz
VELOCITY_SCALE = 4.0  # 0.5 + 0.5·tanh(v / 4): soft normalisation over ±8 m/s
AREA_GAIN = 4.0  # 0.5 + 0.5·tanh(4 (ar − 1))
LIDAR_RANGE = 10.0  # m
LIDAR_ANGLES = np.deg2rad([-30.0, 0.0, 30.0])  # around the voxel's east axis
_RAY = LIDAR_RANGE * np.exp(1j * LIDAR_ANGLES)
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
_BODY_ITER = ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched")
# cpSegmentQueryInfo as float64 words: alpha's word index and the struct's size in words.
_INFO_WORDS = ffi.sizeof("cpSegmentQueryInfo") // 8
_ALPHA_WORD = ffi.offsetof("cpSegmentQueryInfo", "alpha") // 8
_QUIET = {"invalid": "ignore", "divide": "ignore"}  # NaN state: the env ends the episode


def observation_index(robot: RobotSpec) -> np.ndarray:
    """Observation order as flat indices into the (N, 7) table ``[a, t, vx, vy, l1, l2, l3]``."""
    col = {"a": (0,), "t": (1,), "v": (2, 3), "l": (4, 5, 6)}
    idx = []
    for i, cell in enumerate(robot.sensors):
        for s in SENSOR_ORDER:
            if s in cell:
                idx.extend(i * 7 + c for c in col[s])
    return np.array(idx, dtype=np.intp)


def window_lengths(interval: float, count: int, dt: float = 1.0 / 60.0) -> np.ndarray:
    """Readings held by the Java simulator's ``AggregatorSensor`` at readings 1 … count.

    Java keys readings by the time ``t`` (accumulated as ``t = t + dt`` in floating
    point) and drops the oldest while its key is ``< t − interval``; rounding makes
    the count alternate (15 / 16 for 0.25 s, 30 / 31 for 0.5 s at 60 Hz).
    """
    times = np.empty(count)
    t = 0.0
    for k in range(count):
        t = t + dt
        times[k] = t
    first = np.searchsorted(times, times - interval, side="left")
    return np.arange(1, count + 1) - first


def area_value(ar: float) -> float:
    """The ``a`` sensor for area ratio ``ar``."""
    return 0.5 + 0.5 * math.tanh(AREA_GAIN * (ar - 1.0))


class SensorBank:
    """Senses one robot. ``attach`` to each episode's freshly built robot, then ``sense``."""

    def __init__(self, robot: RobotSpec, h: float = 1.0 / 60.0) -> None:
        self.robot = robot
        self.h = h
        n = self.n = robot.n_voxels
        self.obs_index = observation_index(robot)
        self.lidar_voxels = np.array([i for i, s in enumerate(robot.sensors) if "l" in s], np.intp)
        nl = len(self.lidar_voxels)
        # Internal flat feature vector F = [vx, vy interleaved (2N) | a (N) | t (N) |
        # lidar (3N): lidar voxels first, the others stay 1]; the first 3N go through expit.
        # Map the (N, 7) table's flat index to F.
        rank = np.empty(n, np.intp)
        others = np.setdiff1d(np.arange(n), self.lidar_voxels)
        rank[self.lidar_voxels] = np.arange(nl)
        rank[others] = np.arange(nl, n)
        v, c = np.divmod(np.arange(7 * n), 7)
        to_f = np.select(
            [c == 0, c == 1, c == 2, c == 3],
            [2 * n + v, 3 * n + v, 2 * v, 2 * v + 1],
            4 * n + 3 * rank[v] + (c - 4),
        )
        self._gather = to_f[self.obs_index]
        self._table_gather = to_f.reshape(n, 7)
        self._lidar_slots = (4 * n + 3 * rank[self.lidar_voxels][:, None] + np.arange(3)).ravel()
        self._f = np.ones(7 * n)
        self._pre = np.zeros(3 * n)
        self._pre_v = self._pre[: 2 * n].view(np.complex128)  # velocity window means
        self._pre_a = self._pre[2 * n :]
        self._f_tanh = self._f[: 3 * n]
        self._f_touch = self._f[3 * n : 4 * n]
        self._f_lidar = self._f[4 * n : 4 * n + 3 * nl]
        # Ring buffers written twice (slots s and s + W) so that the last L readings
        # are always one contiguous block.
        self._touch = np.zeros((2 * TOUCH_WINDOW, n))
        self._vel = np.zeros((2 * VELOCITY_WINDOW, n), dtype=np.complex128)
        self._lengths(4096)
        # Window means as dot products with 1/k weights, for k = 1..window readings
        # (velocity weights stored complex: the same BLAS call without a cast per step).
        self._touch_w = [np.full(k, 1.0 / k) for k in range(1, TOUCH_WINDOW + 1)]
        # 0.5 + 0.5·tanh(x) = expit(2x): the 2 is folded into the weights / geometry.
        self._vel_w = [
            np.full(k, 2.0 / (k * VELOCITY_SCALE), dtype=np.complex128)
            for k in range(1, VELOCITY_WINDOW + 1)
        ]
        self._count = 0
        self._buffer = pbatch.Buffer()
        self._batch = ffi.new("pmBatchedData *")
        self._batch.fields = _FIELDS.value
        self._batch.floatArray = self._buffer._float_arr
        self._batch.intArray = self._buffer._int_arr
        self._raw_ptr = None
        self.lidar_filter = pymunk.ShapeFilter(mask=GROUND_CATEGORY)
        # Direct C calls for the lidar: pymunk's wrapper builds result objects per ray.
        # Rays' ends and results live in C arrays that numpy views write and read.
        self._flt = ffi.new("cpShapeFilter *", tuple(self.lidar_filter))[0]
        self._segq = lib.cpSpaceSegmentQueryFirst
        k = max(1, 3 * nl)
        self._ray_ab = ffi.new("cpVect[]", 2 * k)
        self._ray_info = ffi.new("cpSegmentQueryInfo[]", k)
        ab = np.frombuffer(ffi.buffer(self._ray_ab), dtype=np.complex128)
        self._ray_start, self._ray_end = ab[:k], ab[k:]
        words = np.frombuffer(ffi.buffer(self._ray_info), dtype=np.float64)
        self._ray_alpha = words.reshape(k, _INFO_WORDS)[:, _ALPHA_WORD]
        self._rays = [
            (self._ray_ab[j], self._ray_ab[k + j], self._ray_info + j) for j in range(3 * nl)
        ]
        self._lidar_voxels3 = np.repeat(self.lidar_voxels, 3)
        self._ray_dir = np.tile(_RAY, nl)
        self._ray_tmp = np.zeros(3 * nl, dtype=np.complex128)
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
        m[3 * n : 4 * n] *= AREA_GAIN / (SIDE * SIDE)  # see sense(): the area, pre-scaled
        self._geom = m.astype(np.complex128)
        self._corner_sum = np.kron(np.eye(n), np.full((1, 4), 0.25)).astype(np.complex128)
        # Per-step buffers (the last reading is kept in them).
        self._cs = np.zeros((4 * n, _STRIDE))  # corner bodies' rows, BL BR TR TL per voxel
        self._g = np.zeros(5 * n, dtype=np.complex128)
        self._e12 = self._g[: 2 * n]
        self._centre = self._g[2 * n : 3 * n]
        self._centre_x = self._centre.real
        self._d1, self._d2 = self._g[3 * n : 4 * n], self._g[4 * n :]
        self._r12 = np.zeros(2 * n)
        self._q12 = np.zeros(2 * n, dtype=np.complex128)
        self._q1, self._q2 = self._q12[:n], self._q12[n:]
        self._ru = np.zeros(n)
        self._u = np.ones(n, dtype=np.complex128)
        self._uc = np.ones(n, dtype=np.complex128)
        self._tmp_n = np.zeros(n, dtype=np.complex128)
        self._tmp_imag = self._tmp_n.imag
        self._v = np.zeros(4 * n, dtype=np.complex128)
        self._rot = np.zeros(4 * n, dtype=np.complex128)
        self.corner_rot = np.ones(4 * n, dtype=np.complex128)  # e^{iθ} of each corner body
        self.corner_origin = np.zeros(4 * n, dtype=np.complex128)  # its origin, predicted
        # Strided views into the corner rows (the strided matmul gives the same bits).
        self._z = self._cs[:, COL_POS : COL_POS + 2].view(np.complex128)[:, 0]
        self._cs_vel = self._cs[:, COL_VEL : COL_VEL + 2].view(np.complex128)[:, 0]
        self._cs_angle = self._cs[:, COL_ANGLE]
        self._cs_w = self._cs[:, COL_W]

    def attach(self, space: pymunk.Space, built: BuiltRobot) -> None:
        """Bind to a freshly built robot and clear the windows."""
        self.space = space
        self._space_ptr = space._space
        self.built = built
        # The batch read lists bodies in insertion order; map them to ours.
        order = {b: k for k, b in enumerate(space.bodies)}
        self._batch_row = np.array([order[b] for b in built.bodies], dtype=np.intp)
        self._corner_rows = self._batch_row[built.corner_body.ravel()]
        cog = np.array([tuple(b.center_of_gravity) for b in built.bodies])
        # i · (offset of each corner square's centre from its body's centre of gravity).
        arm = (built.corner_centre - cog[built.corner_body]).reshape(-1, 2)
        self._iarm = 1j * (arm[:, 0] + 1j * arm[:, 1])
        cogs = cog[built.corner_body.ravel()]
        self._mic = -1j * (cogs[:, 0] + 1j * cogs[:, 1])
        # Corner row of each body (its first appearance), for the springs.
        first = {}
        for r, b in enumerate(built.corner_body.ravel().tolist()):
            first.setdefault(b, r)
        self.body_corner_row = np.array([first[b] for b in range(len(built.bodies))], np.intp)
        self._shape_voxel = {s: i for i, shapes in enumerate(built.corner_shapes) for s in shapes}
        self._contacts = np.zeros(self.n)  # ground contacts per voxel (float: no cast per step)
        self._count = 0
        self._touch[:] = 0.0
        self._vel[:] = 0.0
        self._f[:] = 1.0
        self._raw_ptr = None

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
        """(bodies, stride) batch rows of the space, in its insertion order.

        pymunk's ``get_space_bodies`` made fresh cffi objects per call; we call the
        same C iterator with a reused header and keep a numpy view of the array,
        rebuilt only if the C side reallocated it.
        """
        arr = self._buffer._float_arr
        arr.num = 0
        lib.cpSpaceEachBody(self._space_ptr, _BODY_ITER, self._batch)
        if arr.arr != self._raw_ptr or arr.num != self._raw_num:
            self._raw_ptr, self._raw_num = arr.arr, arr.num
            raw = np.frombuffer(ffi.buffer(arr.arr, 8 * arr.num), dtype=np.float64)
            self._raw = raw.reshape(-1, _STRIDE)
        return self._raw

    def read_state(self) -> np.ndarray:
        """(V, 6) rows [angle, x, y, vx, vy, ω] per body in ``built.bodies`` order.

        Positions are body origins (= lattice vertices); velocities are those of
        the centres of gravity.
        """
        return self._read_raw()[self._batch_row]

    def predict(self) -> None:
        """Read the world: each corner body's rotation and its origin one step ahead.

        pymunk integrates positions at the *start* of its step, so after a step its
        bodies sit where dyn4j's were one step earlier: dyn4j's state is pymunk's
        position plus h·velocity (see ``springs.py``). We sense that state, to first
        order in the rotation (error (hω)²·|cog| / 2, under 1 mm below 3 rad/s).
        """
        cs = self._cs
        self._read_raw().take(self._corner_rows, axis=0, out=cs, mode="clip")
        rot, zp = self.corner_rot, self.corner_origin
        np.multiply(1j, self._cs_angle, out=rot)
        np.exp(rot, out=rot)
        np.multiply(rot, self._mic, out=zp)  # origin's velocity: v_cog − iω·R·cog
        np.multiply(zp, self._cs_w, out=zp)
        np.add(zp, self._cs_vel, out=zp)
        np.multiply(zp, self.h, out=zp)
        np.add(zp, self._z, out=zp)

    def sense(self) -> np.ndarray:
        """Read the world, update the windows; return the observation (all in [0, 1])."""
        self.predict()
        g = self._g
        np.matmul(self._geom, self.corner_origin, out=g)
        tmp = self._tmp_n
        # d1 carries 2·AREA_GAIN·½/side²: Im(conj(d1)·d2) = 2·AREA_GAIN·ar.
        np.conjugate(self._d1, out=tmp)
        np.multiply(tmp, self._d2, out=tmp)
        np.subtract(self._tmp_imag, 2.0 * AREA_GAIN, out=self._pre_a)
        # Voxel axis: mean direction of its bottom and top edges.
        u, r12, q12, ru = self._u, self._r12, self._q12, self._ru
        np.abs(self._e12, out=r12)
        # Entering np.errstate costs as much as three ufunc calls: only a non-finite state
        # (then the env ends the episode) can make these divisions warn.
        if math.isfinite(r12 @ r12):
            np.divide(self._e12, r12, out=q12)
            np.add(self._q1, self._q2, out=u)
            np.abs(u, out=ru)
            np.divide(u, ru, out=u)
        else:
            with np.errstate(**_QUIET):
                np.divide(self._e12, r12, out=q12)
                np.add(q12[: self.n], q12[self.n :], out=u)
                np.abs(u, out=ru)
                np.divide(u, ru, out=u)
        # Corner-mass centres' velocity v_cog + iω·e^{iα}·arm, mean per voxel, in its frame.
        rot, v = self._rot, self._v
        np.multiply(self.corner_rot, self._iarm, out=rot)
        np.multiply(self._cs_w, rot, out=rot)
        np.add(self._cs_vel, rot, out=v)
        k = self._count
        np.matmul(self._corner_sum, v, out=tmp)
        np.conjugate(u, out=self._uc)
        sv = k % VELOCITY_WINDOW + VELOCITY_WINDOW
        st = k % TOUCH_WINDOW + TOUCH_WINDOW
        vel, touch = self._vel, self._touch
        # Rows s and s + W at once (a strided (2, n) view).
        np.multiply(tmp, self._uc, out=vel[sv - VELOCITY_WINDOW : sv + 1 : VELOCITY_WINDOW])
        np.minimum(self._contacts, 1.0, out=touch[st - TOUCH_WINDOW : st + 1 : TOUCH_WINDOW])
        if k >= len(self._nv):
            self._lengths(2 * k)
        nv, nt = self._nv[k], self._nt[k]
        k += 1
        self._count = k
        np.matmul(self._vel_w[nv - 1], vel[sv + 1 - nv : sv + 1], out=self._pre_v)
        expit(self._pre, out=self._f_tanh)
        np.matmul(self._touch_w[nt - 1], touch[st + 1 - nt : st + 1], out=self._f_touch)
        if self._rays:
            self._lidar()
        return self._f.take(self._gather)

    def x_sum(self) -> float:
        """Sum of the voxel centres' x at the last reading (the env scales it to the mean)."""
        return float(np.add.reduce(self._centre_x))

    # -- the last reading (copies), for the renderer, the fitness and the tests ----------
    @property
    def features(self) -> np.ndarray:
        """(N, 7) table ``[a, t, vx, vy, l1, l2, l3]`` of the last reading (lidar = 1 if unused)."""
        return self._f[self._table_gather]

    @property
    def corners_c(self) -> np.ndarray:
        """(4N,) outer corners as complex numbers, BL BR TR TL per voxel."""
        return self.corner_origin.copy()

    @property
    def centres_c(self) -> np.ndarray:
        return self._centre.copy()

    @property
    def axis(self) -> np.ndarray:
        """(N,) unit vectors (complex) of the voxels' axes."""
        return self._u.copy()

    @property
    def area_ratio(self) -> np.ndarray:
        return self._pre_a / (2.0 * AREA_GAIN) + 1.0

    @property
    def touching(self) -> np.ndarray:
        """(N,) bool: voxel in contact with the ground at the last reading."""
        return self._touch[(self._count - 1) % TOUCH_WINDOW] > 0.0

    @property
    def window_counts(self) -> tuple[int, int]:
        """(touch, velocity) readings averaged at the last reading."""
        k = self._count - 1
        return int(self._nt[k]), int(self._nv[k])

    def _lengths(self, count: int) -> None:
        self._nt = window_lengths(TOUCH_INTERVAL, count).tolist()
        self._nv = window_lengths(VELOCITY_INTERVAL, count).tolist()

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
        return np.angle(self._u)

    def lidar_rays(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """(start, hit point or range end) of every lidar ray at the last reading."""
        out = []
        lv = self.lidar_voxels
        vals = self._f[self._lidar_slots].reshape(-1, 3)
        for k, i in enumerate(lv):
            c = self._centre[i]
            for j in range(3):
                e = c + self._u[i] * _RAY[j] * vals[k, j]
                out.append(((c.real, c.imag), (e.real, e.imag)))
        return out

    def _lidar(self) -> None:
        # start = voxel centre, end = start + axis · ray; alpha stays 1 on a miss.
        self._centre.take(self._lidar_voxels3, out=self._ray_start, mode="clip")
        self._u.take(self._lidar_voxels3, out=self._ray_tmp, mode="clip")
        np.multiply(self._ray_tmp, self._ray_dir, out=self._ray_tmp)
        np.add(self._ray_start, self._ray_tmp, out=self._ray_end)
        query, space, flt = self._segq, self._space_ptr, self._flt
        for a, b, info in self._rays:
            query(space, a, b, 0.0, flt, info)
        self._f_lidar[:] = self._ray_alpha
