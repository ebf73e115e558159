"""The VSR per-step C kernel (``vsr_kernel.c``): built once, cached, loaded through cffi.

The kernel repeats the Python/numpy reference operation for operation (no fused
multiply-add), so both give the same bits; ``tests/test_vsr_kernel.py`` checks it.
Without a C compiler (or with ``WNCHL_VSR_KERNEL=0``) the reference runs instead.
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path
from typing import Any

CDEF = """
typedef struct { double x, y; } vsr_vect;
typedef struct { uintptr_t group; unsigned int categories; unsigned int mask; } vsr_filter;
typedef struct { void *shape; vsr_vect point; vsr_vect normal; double alpha; } vsr_query_info;
typedef void *(*vsr_query_fn)(void *space, vsr_vect a, vsr_vect b, double radius,
                              vsr_filter filter, vsr_query_info *out);
typedef struct {
    int n_vox, n_springs, stride, col_angle, col_pos, col_vel, col_w;
    double h;
    const int *batch_row;
    const double *cog, *arm;
    double *cs, *rot, *org, *sv;
    double *centre, *axis, *pre_a;
    double *touch_ring, *vel_ring;
    const double *contacts;
    int touch_window, vel_window;
    double *f, *pre;
    int n_lidar;
    const int *lidar_voxels;
    const double *ray;
    void *space;
    vsr_query_fn query;
    vsr_filter filter;
    vsr_query_info *info;
    const int *spring_row;
    const double *anchor, *lever_o, *lever_b, *inv_m, *inv_i;
    double bare_inv_m2, bare_inv_i, w2, hh, h_damp;
    double *stiff, *damp;
    double *field_base;
    const long long *field_index;
    const double *rest0, *span0, *span1;
} vsr_t;
void vsr_predict(vsr_t *k, const double *raw);
double vsr_sense(vsr_t *k, int count, int nt, int nv);
void vsr_springs(vsr_t *k);
void vsr_rest(vsr_t *k, const double *f, double *rest);
int vsr_toi(const double *rows, int n_squares, const int *sq_row, const int *sq_body,
            const double *sq_off, const double *cog, double h, double sq_half, double sq_radius,
            double inv_m, double inv_i, int n_quads, const double *quads, const double *qbox,
            const unsigned char *touch, double *out, int max_events);
"""
SOURCE = Path(__file__).with_name("vsr_kernel.c")


@cache
def _load() -> tuple[Any, Any] | None:
    import cffi

    from wnchl import cbridge

    text = SOURCE.read_text(encoding="utf-8")
    try:
        path = cbridge.build(
            {"vsr_kernel.c": text}, ["vsr_kernel.c"], kind="shared", output="libvsr_kernel.so"
        )
    except cbridge.BuildError:
        return None
    ffi = cffi.FFI()
    ffi.cdef(CDEF)
    return ffi, ffi.dlopen(str(path))


def load() -> tuple[Any, Any] | None:
    """(ffi, lib) of the compiled kernel, or None (no compiler, or WNCHL_VSR_KERNEL=0)."""
    if os.environ.get("WNCHL_VSR_KERNEL", "1") == "0":
        return None
    return _load()


class StepKernel:
    """Binds the kernel to one episode's buffers (sensors, springs, chipmunk's fields).

    Every pointer goes to an array that the sensors, springs or env own (kept alive
    here too), so both paths read and write the same memory.
    """

    def __init__(self, kern: tuple[Any, Any], sensors: Any, soft: Any, writer: Any, env: Any):
        import numpy as np
        from pymunk._chipmunk_cffi import ffi as pffi
        from pymunk._chipmunk_cffi import lib as plib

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

        s = sensors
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
        k.space = ffi.cast("void *", int(pffi.cast("uintptr_t", s._space_ptr)))
        fn = pffi.cast("uintptr_t", pffi.addressof(plib, "cpSpaceSegmentQueryFirst"))
        k.query = ffi.cast("vsr_query_fn", int(fn))
        k.filter.group = int(s._flt.group)
        k.filter.categories = int(s._flt.categories)
        k.filter.mask = int(s._flt.mask)
        k.info = ffi.cast("vsr_query_info *", int(pffi.cast("uintptr_t", s._ray_info)))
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

    def predict(self, raw: Any) -> None:
        self.lib.vsr_predict(self.k, self.ffi.cast("double *", self._ffi_from(raw)))

    def sense(self, count: int, nt: int, nv: int) -> float:
        """Sense, then the springs' parameters for the state just read; returns Σ centre x."""
        x = self.lib.vsr_sense(self.k, count, nt, nv)
        self.lib.vsr_springs(self.k)
        return float(x)

    def springs(self) -> None:
        self.lib.vsr_springs(self.k)

    def rest(self, f: Any) -> None:
        """Rest lengths for the clipped signals ``f`` into chipmunk's springs (and the env)."""
        self.lib.vsr_rest(self.k, self.ffi.cast("double *", self._ffi_from(f)), self._rest_out)
