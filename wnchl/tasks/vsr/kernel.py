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
int vsr_toi(const double *rows, int n_squares, const int *sq_row, const int *sq_body,
            const double *sq_off, const double *cog, double h, double sq_half, double sq_radius,
            double inv_m, double inv_i, int n_quads, const double *quads,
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
