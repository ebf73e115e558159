"""Voxel sensors, vectorised over the robot: area, touch, velocity, lidar.

Every control step :class:`SensorBank` reads all bodies in one C call and
computes every voxel's ``a, t, vx, vy, l1, l2, l3`` into preallocated buffers,
then gathers the configured entries into the observation. All values are in [0, 1].

Two implementations give the same bits: the compiled kernel (``vsr_kernel.c``,
loaded by :mod:`wnchl.tasks.vsr.kernel`) and the numpy reference here, its
fallback when there is no C compiler. The reference fixes the operations and their
order (plain real arithmetic, sequential sums, libm's cos / sin / exp) exactly as
the kernel does them; episodes are chaotic, so any change of rounding changes
fitness values (``tests/test_vsr_kernel.py`` and ``tools/check_vsr_bitwise.py``
guard this).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pymunk
import pymunk.batch as pbatch
from pymunk._chipmunk_cffi import ffi, lib

from wnchl.tasks.vsr.robot import SENSOR_ORDER, RobotSpec
from wnchl.tasks.vsr.voxel import BL, BR, GROUND_CATEGORY, SIDE, TL, TR, BuiltRobot

if TYPE_CHECKING:
    from wnchl.tasks.vsr.kernel import StepKernel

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
    idx: list[int] = []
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
        # Ring buffers written twice (slots s and s + W) so that the last L readings
        # are always one contiguous block.
        self._touch = np.zeros((2 * TOUCH_WINDOW, n))
        self._vel = np.zeros((2 * VELOCITY_WINDOW, n, 2))
        self._lengths(4096)
        self._count = 0
        self._buffer = pbatch.Buffer()
        self._batch = ffi.new("pmBatchedData *")
        self._batch.fields = _FIELDS.value
        self._batch.floatArray = self._buffer._float_arr
        self._batch.intArray = self._buffer._int_arr
        self._raw_ptr = None
        self._raw_num = 0
        self.lidar_filter = pymunk.ShapeFilter(mask=GROUND_CATEGORY)
        # Direct C calls for the lidar: pymunk's wrapper builds result objects per ray.
        # Rays' ends and results live in C arrays that numpy views write and read.
        self._flt = ffi.new("cpShapeFilter *", tuple(self.lidar_filter))[0]
        self._segq = lib.cpSpaceSegmentQueryFirst
        k = max(1, 3 * nl)
        self._ray_ab = ffi.new("cpVect[]", 2 * k)
        self._ray_info = ffi.new("cpSegmentQueryInfo[]", k)
        ab = np.frombuffer(ffi.buffer(self._ray_ab), dtype=np.float64).reshape(2, k, 2)
        self._ray_start, self._ray_end = ab[0], ab[1]
        words = np.frombuffer(ffi.buffer(self._ray_info), dtype=np.float64)
        self._ray_alpha = words.reshape(k, _INFO_WORDS)[:, _ALPHA_WORD]
        self._rays = [
            (self._ray_ab[j], self._ray_ab[k + j], self._ray_info + j) for j in range(3 * nl)
        ]
        self._ray = np.stack([_RAY.real, _RAY.imag], axis=1)  # (3, 2) directions
        # Per-step buffers (the last reading is kept in them), per corner row (BL BR TR
        # TL per voxel) and per voxel. The complex views share their memory.
        self._cs = np.zeros((4 * n, 6))  # angle, origin x, y, cog vx, vy, ω of its body
        self._rot = np.zeros((4 * n, 2))  # cos, sin of its body's angle
        self._org = np.zeros((4 * n, 2))  # its body origin, predicted (dyn4j's state)
        self._sv = np.zeros((4 * n, 2))  # velocity of the corner square's centre
        self._rot[:, 0] = 1.0
        self.corner_rot = self._rot.view(np.complex128)[:, 0]
        self.corner_origin = self._org.view(np.complex128)[:, 0]
        self._centre = np.zeros((n, 2))
        self._u = np.zeros((n, 2))
        self._u[:, 0] = 1.0
        self._pre_a = np.zeros(n)
        self._cols = np.array([COL_ANGLE, COL_POS, COL_POS + 1, COL_VEL, COL_VEL + 1, COL_W])
        self.kernel: StepKernel | None = None  # a kernel.StepKernel: the compiled path (same bits)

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
        # Per corner row: its body's centre of gravity, and the corner square's centre
        # relative to it (body coordinates).
        self._cog = np.ascontiguousarray(cog[built.corner_body.ravel()])
        self._arm = np.ascontiguousarray(
            (built.corner_centre - cog[built.corner_body]).reshape(-1, 2)
        )
        # Corner row of each body (its first appearance), for the springs.
        first: dict[int, int] = {}
        for r, b in enumerate(built.corner_body.ravel().tolist()):
            first.setdefault(b, r)
        self.body_corner_row = np.array([first[b] for b in range(len(built.bodies))], np.intp)
        self._shape_voxel: dict[pymunk.Shape, int] = {
            s: i for i, shapes in enumerate(built.corner_shapes) for s in shapes
        }
        self._contacts = np.zeros(self.n)  # ground contacts per voxel (float: no cast per step)
        self._count = 0
        self._touch[:] = 0.0
        self._vel[:] = 0.0
        self._f[:] = 1.0
        self._raw_ptr = None
        self.kernel = None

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
        raw = self._read_raw()
        if self.kernel is not None:
            self.kernel.predict(raw)
            return
        cs = self._cs
        cs[:] = raw[self._corner_rows[:, None], self._cols]
        a, x, y, vx, vy, w = cs.T
        # cos / sin from libm, as the kernel's (numpy's may use other implementations)
        angles = a.tolist()
        c = np.array([math.cos(v) for v in angles])
        sn = np.array([math.sin(v) for v in angles])
        self._rot[:, 0], self._rot[:, 1] = c, sn
        gx, gy = self._cog.T
        ax, ay = self._arm.T
        rgx, rgy = c * gx - sn * gy, sn * gx + c * gy
        rax, ray = c * ax - sn * ay, sn * ax + c * ay
        h = self.h
        # origin's velocity: v_cog − iω·R·cog; the square centre's: v_cog + iω·R·arm
        self._org[:, 0] = x + h * (vx + w * rgy)
        self._org[:, 1] = y + h * (vy - w * rgx)
        self._sv[:, 0] = vx - w * ray
        self._sv[:, 1] = vy + w * rax

    def sense(self, predicted: bool = False) -> np.ndarray:
        """Read the world, update the windows; return the observation (all in [0, 1]).

        ``predicted``: ``predict()`` has just run on the current state (skip the read).
        """
        if not predicted:
            self.predict()
        k = self._count
        if k >= len(self._nv):
            self._lengths(2 * k)
        nv, nt = self._nv[k], self._nt[k]
        self._count = k + 1
        if self.kernel is not None:
            self._xsum = self.kernel.sense(k, nt, nv)
            return self._f.take(self._gather)
        with np.errstate(invalid="ignore", divide="ignore"):  # NaN state: the env ends it
            self._sense_reference(k, nt, nv)
        return self._f.take(self._gather)

    def _sense_reference(self, k: int, nt: int, nv: int) -> None:
        """The numpy reference of the kernel's ``vsr_sense`` (same operations, same order)."""
        n = self.n
        o = self._org.reshape(n, 4, 2)
        v = self._sv.reshape(n, 4, 2)
        e1, e2 = o[:, BR] - o[:, BL], o[:, TR] - o[:, TL]
        d1, d2 = o[:, TR] - o[:, BL], o[:, TL] - o[:, BR]
        self._centre[:] = ((o[:, BL] + o[:, BR]) + (o[:, TR] + o[:, TL])) * 0.25
        r1 = np.sqrt(e1[:, 0] * e1[:, 0] + e1[:, 1] * e1[:, 1])
        r2 = np.sqrt(e2[:, 0] * e2[:, 0] + e2[:, 1] * e2[:, 1])
        u = e1 / r1[:, None] + e2 / r2[:, None]  # voxel axis: mean direction of its edges
        ru = np.sqrt(u[:, 0] * u[:, 0] + u[:, 1] * u[:, 1])
        u = u / ru[:, None]
        self._u[:] = u
        vm = ((v[:, BL] + v[:, BR]) + (v[:, TR] + v[:, TL])) * 0.25
        lx = vm[:, 0] * u[:, 0] + vm[:, 1] * u[:, 1]  # in the voxel's frame
        ly = vm[:, 1] * u[:, 0] - vm[:, 0] * u[:, 1]
        # area ratio = ½ |d1 × d2| / side²; the a sensor is expit(8 (ar − 1))
        cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
        self._pre_a[:] = (cross * (0.5 / (SIDE * SIDE)) - 1.0) * (2.0 * AREA_GAIN)
        tw, vw = TOUCH_WINDOW, VELOCITY_WINDOW
        st, sv = k % tw + tw, k % vw + vw
        self._touch[st] = self._touch[st - tw] = np.minimum(self._contacts, 1.0)
        self._vel[sv, :, 0] = self._vel[sv - vw, :, 0] = lx
        self._vel[sv, :, 1] = self._vel[sv - vw, :, 1] = ly
        # window means: plain sums from the oldest reading (cumsum is sequential)
        vsum = np.cumsum(self._vel[sv + 1 - nv : sv + 1], axis=0)[-1]
        tsum = np.cumsum(self._touch[st + 1 - nt : st + 1], axis=0)[-1]
        # 0.5 + 0.5·tanh(v / 4) = expit(v / 2)
        self._pre[: 2 * n] = (vsum / nv * (2.0 / VELOCITY_SCALE)).ravel()
        self._pre[2 * n :] = self._pre_a
        self._f[3 * n : 4 * n] = tsum / nt
        self._f[: 3 * n] = [1.0 / (1.0 + math.exp(-x)) for x in self._pre.tolist()]
        if self._rays:
            self._lidar()

    def _lidar(self) -> None:
        # start = voxel centre, end = start + axis · ray; alpha stays 1 on a miss.
        lv = self.lidar_voxels
        c = np.repeat(self._centre[lv], 3, axis=0)
        u = np.repeat(self._u[lv], 3, axis=0)
        r = np.tile(self._ray, (len(lv), 1))
        self._ray_start[:] = c
        self._ray_end[:, 0] = c[:, 0] + (u[:, 0] * r[:, 0] - u[:, 1] * r[:, 1])
        self._ray_end[:, 1] = c[:, 1] + (u[:, 0] * r[:, 1] + u[:, 1] * r[:, 0])
        query, space, flt = self._segq, self._space_ptr, self._flt
        for a, b, info in self._rays:
            query(space, a, b, 0.0, flt, info)
        self._f[4 * self.n : 4 * self.n + len(self._rays)] = self._ray_alpha[: len(self._rays)]

    def x_sum(self) -> float:
        """Sum of the voxel centres' x at the last reading (the env scales it to the mean)."""
        if self.kernel is not None:
            return self._xsum
        return float(np.cumsum(self._centre[:, 0])[-1])  # sequential, as the kernel's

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
        return self._centre.view(np.complex128)[:, 0].copy()

    @property
    def axis(self) -> np.ndarray:
        """(N,) unit vectors (complex) of the voxels' axes."""
        return self._u.view(np.complex128)[:, 0].copy()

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
        # int arrays for the compiled step, lists for the reference (cheap to index)
        self._nt_arr = window_lengths(TOUCH_INTERVAL, count).astype(np.intc)
        self._nv_arr = window_lengths(VELOCITY_INTERVAL, count).astype(np.intc)
        self._nt, self._nv = self._nt_arr.tolist(), self._nv_arr.tolist()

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
        return np.arctan2(self._u[:, 1], self._u[:, 0])

    def lidar_rays(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """(start, hit point or range end) of every lidar ray at the last reading."""
        out = []
        lv = self.lidar_voxels
        vals = self._f[self._lidar_slots].reshape(-1, 3)
        centre, axis = self.centres_c, self.axis
        for k, i in enumerate(lv):
            c = centre[i]
            for j in range(3):
                e = c + axis[i] * _RAY[j] * vals[k, j]
                out.append(((c.real, c.imag), (e.real, e.imag)))
        return out
