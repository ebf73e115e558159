"""The VSR per-step C kernel (``vsr_kernel.c``): built once, cached, loaded through cffi.

The kernel repeats the Python/numpy reference operation for operation (no fused
multiply-add), so both give the same bits; ``tests/test_vsr_kernel.py`` checks it.
Without a C compiler (or with ``WNCHL_VSR_KERNEL=0``) the reference runs instead.

A control step is one call, ``vsr_step``: it calls chipmunk (cpSpaceStep, the body
reads and writes, the lidar's segment queries) through function pointers taken from
pymunk's library, so no Python runs between the physics and the observation; the
ground contacts are counted by C collision callbacks. One call instead of ~10 cffi
crossings and ~15 numpy calls per step (and no Python callbacks inside chipmunk's step)
is what made the step cheaper: the C work was already small.
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path
from typing import Any

HEADER = Path(__file__).with_name("vsr_kernel.h")  # also the cffi cdef
SOURCE = Path(__file__).with_name("vsr_kernel.c")


@cache
def _load() -> tuple[Any, Any] | None:
    from wnchl import cbridge

    header = HEADER.read_text(encoding="utf-8")
    # Plain -O2, as the kernel's figures were measured (docs/vsr.md, "Speed").
    return cbridge.load_kernel(
        {"vsr_kernel.c": SOURCE.read_text(encoding="utf-8"), "vsr_kernel.h": header},
        ["vsr_kernel.c"],
        "libvsr_kernel.so",
        header,
        None,
        "VSR step",
        instead="the numpy reference",
        vectorise=False,
    )


def load() -> tuple[Any, Any] | None:
    """(ffi, lib) of the compiled kernel, or None (no compiler, or WNCHL_VSR_KERNEL=0)."""
    if os.environ.get("WNCHL_VSR_KERNEL", "1") == "0":
        return None
    return _load()


def layout_ok() -> bool:
    """pymunk's batch float array is ``{int num, max; double *arr}`` (vsr_step reads it)."""
    from pymunk._chipmunk_cffi import ffi as pffi

    fields = dict(pffi.typeof("pmFloatArray").fields)
    return (
        pffi.sizeof("pmFloatArray") == 16
        and fields["num"].offset == 0
        and fields["arr"].offset == 8
        and pffi.sizeof("cpVect") == 16
    )


class StepKernel:
    """Binds the kernel to one episode's world and buffers (sensors, springs, CCD, chipmunk).

    Every pointer goes to an array that the sensors, springs, CCD or env own (kept alive
    here too), so the compiled step and the reference read and write the same memory.
    ``step`` is the whole control step in one call (``vsr_step``); the ground contacts
    are then counted by C collision callbacks installed on the space (``arm``), which
    this object disarms when it goes (the space may outlive it and still report
    separations when it is freed).
    """

    def __init__(self, kern: tuple[Any, Any], env: Any) -> None:
        import numpy as np
        from pymunk._chipmunk_cffi import ffi as pffi
        from pymunk._chipmunk_cffi import lib as plib

        from wnchl.tasks.vsr import ccd as ccd_mod
        from wnchl.tasks.vsr import sensors as sm

        ffi, lib = kern
        self.ffi, self.lib = ffi, lib
        self._keep: list[Any] = []
        k = ffi.new("vsr_t *")
        self.k = k

        def ptr(arr: Any, ctype: str = "double") -> Any:
            assert arr.flags.c_contiguous
            self._keep.append(arr)
            return ffi.cast(f"{ctype} *", ffi.from_buffer(arr))

        def fn(name: str, ctype: str) -> Any:  # a chipmunk / pymunk function, by address
            return ffi.cast(ctype, int(pffi.cast("uintptr_t", pffi.addressof(plib, name))))

        def addr(cdata: Any, ctype: str = "void *") -> Any:  # a pymunk pointer, for our ffi
            return ffi.cast(ctype, int(pffi.cast("uintptr_t", cdata)))

        s, soft, writer = env.sensors, env._soft, env._writer
        n = s.n
        k.n_vox, k.n_springs, k.stride = n, soft.n, sm._STRIDE
        k.col_angle, k.col_pos, k.col_vel, k.col_w = sm.COL_ANGLE, sm.COL_POS, sm.COL_VEL, sm.COL_W
        k.h = s.h
        k.batch_row = ptr(np.ascontiguousarray(s._corner_rows, dtype=np.intc), "int")
        k.cog, k.arm = ptr(s._cog), ptr(s._arm)
        k.cs, k.rot, k.org, k.sv = ptr(s._cs), ptr(s._rot), ptr(s._org), ptr(s._sv)
        k.centre, k.axis, k.pre_a = ptr(s._centre), ptr(s._u), ptr(s._pre_a)
        k.touch_ring, k.vel_ring = ptr(s._touch), ptr(s._vel)
        k.contacts = ptr(s._contacts)
        k.touch_window, k.vel_window = sm.TOUCH_WINDOW, sm.VELOCITY_WINDOW
        k.f, k.pre = ptr(s._f), ptr(s._pre)
        k.n_lidar = len(s.lidar_voxels)
        k.lidar_voxels = ptr(np.ascontiguousarray(s.lidar_voxels, dtype=np.intc), "int")
        k.ray = ptr(np.ascontiguousarray(s._ray))
        k.space = addr(s._space_ptr)
        k.query = fn("cpSpaceSegmentQueryFirst", "vsr_query_fn")
        k.filter.group = int(s._flt.group)
        k.filter.categories = int(s._flt.categories)
        k.filter.mask = int(s._flt.mask)
        k.info = addr(s._ray_info, "vsr_query_info *")
        self._info_owner = s._ray_info
        k.spring_row = ptr(np.ascontiguousarray(soft.rows.T, dtype=np.intc), "int")
        k.anchor = ptr(np.ascontiguousarray(soft.anchor.transpose(1, 0, 2)))
        k.lever_o = ptr(np.ascontiguousarray(soft.lever_o.transpose(1, 0, 2)))
        k.lever_b = ptr(np.ascontiguousarray(soft.lever_b.transpose(1, 0, 2)))
        k.inv_m = ptr(np.ascontiguousarray(soft.inv_m.T))
        k.inv_i = ptr(np.ascontiguousarray(soft.inv_i.T))
        k.bare_inv_m2, k.bare_inv_i = soft.bare_inv_m2, soft.bare_inv_i
        k.w2, k.hh, k.h_damp = soft.w2, soft.hh, soft.h
        k.stiff, k.damp = ptr(env._fields[1]), ptr(env._fields[2])
        view, idx = writer._view, writer._idx
        self._view = view
        k.field_base = ffi.cast("double *", ffi.from_buffer(view))
        k.field_index = ptr(np.ascontiguousarray(idx, dtype=np.int64), "long long")
        k.rest0 = ptr(np.ascontiguousarray(env._rest.ravel()))
        k.span0 = ptr(np.ascontiguousarray(np.tile(env._span[0], n)))
        k.span1 = ptr(np.ascontiguousarray(np.tile(env._span[1], n)))
        self._rest_out = ptr(env._fields[0])
        self._ffi_from = ffi.from_buffer

        # -- the whole step ---------------------------------------------------------
        self.act_in, self.act = np.zeros(n), np.zeros(n)
        k.act_in, k.act, k.rest_out = ptr(self.act_in), ptr(self.act), self._rest_out
        k.space_step = fn("cpSpaceStep", "vsr_space_step_fn")
        k.dt, k.substeps = env.physics_step, env.substeps
        k.each_body = fn("cpSpaceEachBody", "vsr_each_body_fn")
        k.body_iter = fn("pmSpaceBodyGetIteratorFuncBatched", "void *")
        k.batch = addr(s._batch)
        float_arr = s._buffer._float_arr  # pmFloatArray *: its data moves when it grows
        self._batch_owner = (s._buffer, s._batch)
        k.raw_num = addr(pffi.addressof(float_arr, "num"), "int *")
        k.raw_arr = addr(pffi.addressof(float_arr, "arr"), "double **")
        self.bind_lengths(s)
        self.obs = np.zeros(len(s._gather))
        k.obs, k.n_obs = ptr(self.obs), len(self.obs)
        k.obs_index = ptr(np.ascontiguousarray(s._gather, dtype=np.int64), "long long")
        built = env.built
        bodies = built.bodies
        k.body_mass = ptr(np.array([b.mass for b in bodies], dtype=np.float64))
        k.body_moment = ptr(np.array([b.moment for b in bodies], dtype=np.float64))
        self._body_ptrs = ffi.new("void *[]", [addr(b._body) for b in bodies])
        k.body_ptr = self._body_ptrs
        k.get_angle = fn("cpBodyGetAngle", "vsr_get_angle_fn")
        k.set_angle = fn("cpBodySetAngle", "vsr_set_angle_fn")
        k.get_pos = fn("cpBodyGetPosition", "vsr_get_pos_fn")
        k.set_pos = fn("cpBodySetPosition", "vsr_set_pos_fn")
        self._moves = np.zeros(3 * len(bodies))
        k.moves = ptr(self._moves)
        k.move_order = ptr(np.zeros(len(bodies), dtype=np.intc), "int")
        k.move_slot = ptr(np.full(len(bodies), -1, dtype=np.intc), "int")
        ccd = env._ccd
        k.ccd = int(ccd is not None)
        if ccd is not None:
            sq_row, sq_body, sq_off, cog_a, quads_a, boxes_a = ccd._tables
            k.n_squares, k.n_quads = len(ccd.squares), len(ccd.quads)
            k.sq_row, k.sq_body = ptr(sq_row, "int"), ptr(sq_body, "int")
            k.sq_off, k.body_cog = ptr(sq_off), ptr(cog_a)
            k.quads, k.qbox = ptr(quads_a), ptr(boxes_a)
            k.touch = ptr(ccd.touching, "unsigned char")
            k.events = ptr(ccd._out)
            k.ccd_h = ccd.h
            k.sq_half, k.sq_radius = ccd_mod.SQUARE * 0.5, ccd_mod.SQUARE_RADIUS
            k.sq_inv_m, k.sq_inv_i = ccd_mod.SQUARE_INV_M, ccd_mod.SQUARE_INV_I
            k.sq_mass, k.sq_inertia = ccd_mod._MASS, ccd_mod._INERTIA
        # Contact tables: robot shapes -> (voxel, CCD square), ground shapes -> quad.
        robot = [
            (int(pffi.cast("uintptr_t", shp._shape)), i, 4 * i + j)
            for i, shapes in enumerate(built.corner_shapes)
            for j, shp in enumerate(shapes[c] for c in ccd_mod.JAVA_CORNERS)
        ]
        robot.sort()
        ground = sorted(
            (int(pffi.cast("uintptr_t", q._shape)), j) for j, q in enumerate(env._quads)
        )
        k.arb_shapes = fn("cpArbiterGetShapes", "vsr_shapes_fn")
        k.n_robot_shapes, k.n_ground_shapes = len(robot), len(ground)
        k.robot_shape = ptr(np.array([r[0] for r in robot], dtype=np.uintp), "uintptr_t")
        k.robot_voxel = ptr(np.array([r[1] for r in robot], dtype=np.intc), "int")
        k.robot_square = ptr(np.array([r[2] for r in robot], dtype=np.intc), "int")
        k.ground_shape = ptr(np.array([g[0] for g in ground], dtype=np.uintp), "uintptr_t")
        k.ground_quad = ptr(np.array([g[1] for g in ground], dtype=np.intc), "int")
        self._step = lib.vsr_step
        self._id = 0

    def arm(self, space: Any, type_a: int, type_b: int) -> bool:
        """Count the ground contacts of ``space`` (collision types a, b) in C; False if
        the kernel's table of live kernels is full (then count them in Python)."""
        from pymunk._chipmunk_cffi import ffi as pffi
        from pymunk._chipmunk_cffi import lib as plib

        def cfn(name: str) -> Any:
            return pffi.cast(
                "cpCollisionBeginFunc", int(self.ffi.cast("uintptr_t", getattr(self.lib, name)))
            )

        self._id = int(self.lib.vsr_register(self.k))
        if self._id == 0:
            return False
        h = plib.cpSpaceAddCollisionHandler(space._space, type_a, type_b)
        h.userData = pffi.cast("void *", self._id)
        h.beginFunc = cfn("vsr_on_begin")
        h.separateFunc = cfn("vsr_on_separate")
        return True

    def __del__(self) -> None:
        # Leave the table before our memory goes: later callbacks do nothing.
        if self._id:
            self.lib.vsr_unregister(self._id)

    def bind_lengths(self, s: Any) -> None:
        """Point the kernel at the sensors' window-length tables (after they grow)."""
        self._nt, self._nv = s._nt_arr, s._nv_arr
        self.k.nt_len = self.ffi.cast("int *", self.ffi.from_buffer(self._nt))
        self.k.nv_len = self.ffi.cast("int *", self.ffi.from_buffer(self._nv))

    def step(self, sensors: Any, first: bool) -> float:
        """One control step on ``act_in`` (see vsr_step), counted as one more reading of
        ``sensors``; returns Σ centre x."""
        count = sensors._count
        if count >= len(self._nt):  # the window-length tables cover count
            sensors._lengths(2 * count)
            self.bind_lengths(sensors)
        sensors._count = count + 1
        return self._step(self.k, count, first)

    def predict(self, raw: Any) -> None:
        self.lib.vsr_predict(self.k, self.ffi.cast("double *", self._ffi_from(raw)))

    def sense(self, count: int, nt: int, nv: int) -> float:
        """Sense, then the springs' parameters for the state just read; returns Σ centre x."""
        x = self.lib.vsr_sense(self.k, count, nt, nv)
        self.lib.vsr_springs(self.k)
        return float(x)
