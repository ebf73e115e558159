"""The fold of a batched NcHL controller's deferred updates into W: compiled C, or None.

A batch (wnchl/models/nchl.py) holds the updates of F steps as a rank-(6 + 2F) sum
``UTᵀ VT`` and adds it to every member's W once every F steps. :class:`LayerFold` binds
one layer's views and adds the first k factor rows, member after member, every sum in
one fixed order (``nchl_fold_kernel.c``): a member's bits depend on neither the batch
nor the CPU. Without a C compiler (or with ``WNCHL_FOLD_KERNEL=0``) :func:`load` is
None and the batch folds with numpy's products, whose rounding follows the BLAS.

Why C: OpenBLAS's gemm at rank 22 ran ~10 multiply-adds a cycle on these shapes (it is
built for large ranks); the loop here keeps a 64-output block's sums in registers while
the rank runs, twice as fast without fused multiply-adds (docs/benchmarks.md).
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

SOURCE = Path(__file__).with_name("nchl_fold_kernel.c")
_TYPES = (("double", "f64"), ("float", "f32"))
_ARGS = (
    "uint32_t members, uint32_t rows, uint32_t n, {r} *m, size_t ldm_p, const {r} *a, "
    "size_t lda_p, size_t lda_r, const {r} *b, size_t ldb_p, size_t ldb_r, uint32_t k"
)


@cache
def _load() -> tuple[Any, Any] | None:
    from wnchl import cbridge

    text = SOURCE.read_text(encoding="utf-8")
    files, cdef = {}, []
    for real, tag in _TYPES:
        for vbytes, name in ((32, f"nf_fold_{tag}"), (64, f"nf_fold_{tag}_512")):
            head = f"#define NF_REAL {real}\n#define NF_TAG {tag}\n#define NF_VBYTES {vbytes}u\n"
            files[f"{name}.c"] = head + text
            cdef.append(f"void {name}({_ARGS.format(r=real)});")
        cdef.append(f"int nf_avx512_{tag}(void);")
    return cbridge.load_kernel(
        files, sorted(files), "libnchl_fold.so", "\n".join(cdef), "NF_CLONES", "batched NcHL fold"
    )


def load() -> tuple[Any, Any] | None:
    """(ffi, lib) of the compiled fold, or None (no compiler, or WNCHL_FOLD_KERNEL=0)."""
    if os.environ.get("WNCHL_FOLD_KERNEL", "1") == "0":
        return None
    return _load()


class LayerFold:
    """``m[p, i, :] += Σ_{r<k} a[p, r, i] · b[p, r, :]`` for every member p, over views
    fixed at construction: ``m`` (P, rows, n) C-contiguous, ``a`` (P, R, rows) and ``b``
    (P, R, n) with unit last strides, W's type; ``k`` ≤ R is given per call."""

    def __init__(self, lib: tuple[Any, Any], m: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
        ffi, c = lib
        p, rows, n = m.shape
        if m.dtype not in (np.float32, np.float64) or not m.flags.c_contiguous:
            raise ValueError("m must be a C-contiguous (P, rows, n) float32 or float64 array")
        for name, x, shape in (("a", a, (p, a.shape[1], rows)), ("b", b, (p, a.shape[1], n))):
            if (
                x.shape != shape
                or x.strides[-1] != x.itemsize
                or min(x.strides) <= 0
                or x.dtype != m.dtype
            ):
                raise ValueError(f"{name} {x.shape} {x.dtype} does not fit m {m.shape} {m.dtype}")
        real, tag = _TYPES[0] if m.dtype == np.float64 else _TYPES[1]
        step = m.itemsize

        def ptr(x: np.ndarray) -> Any:  # a view's first element; self keeps the arrays
            return ffi.cast(f"{real} *", x.ctypes.data)

        self.arrays = (m, a, b)
        self.rank = a.shape[1]
        wide = getattr(c, f"nf_avx512_{tag}")()  # the same bits either way, faster there
        self._fn = getattr(c, f"nf_fold_{tag}_512" if wide else f"nf_fold_{tag}")
        self._args = (
            p,
            rows,
            n,
            ptr(m),
            m.strides[0] // step,
            ptr(a),
            a.strides[0] // step,
            a.strides[1] // step,
            ptr(b),
            b.strides[0] // step,
            b.strides[1] // step,
        )

    def __call__(self, k: int) -> None:
        if not 0 <= k <= self.rank:
            raise ValueError(f"k must be in 0..{self.rank}, got {k}")
        self._fn(*self._args, k)
