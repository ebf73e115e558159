"""The plastic update of a single NcHL controller: compiled C, or numpy with the same bits.

``Δw_ij = ½(η_i + η_j)(A_i p_i + B_j q_j + C_i C_j p_i q_j + D_i D_j)`` for every synapse
of a layer, added to W in place. The C is the export's own loop (``nchl_kernel.c`` builds
``wnchl_update_rows`` of ``c_runtime/wnchl_kernel_float.h`` with the rules as run-time
arrays), so a Python controller and its export update their weights alike. The numpy
form repeats its operations in its order (no fused multiply-add on either side), so the
two give the same bits, on any CPU: no BLAS kernel is involved, whose summation order
would depend on the machine (docs/reproducibility.md).

Why not one BLAS product (``W += ½ U Vᵀ``, rank 8): on an AVX2 EPYC it took 200-450 µs
for ant-high's 256 x 128 layer in float64 (sgemm: 24 µs), against 34 µs for this loop
with its sizes constant (106 µs generic); and its rounding changes with the BLAS kernel.
Without a C compiler (or with ``WNCHL_NCHL_KERNEL=0``) the numpy form runs: same bits,
~8 passes over W.
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

SOURCE = Path(__file__).with_name("nchl_kernel.c")
# Nets with at least this many synapses get their own build, the layer sizes constant
# (nchl_kernel.c, NK_LAYER: ~3x faster rows); smaller ones share the generic build.
SPECIALISE_FROM = 4096
_ARGS = (
    "{r} *w, const {r} *act, const {r} *eta, const {r} *a, const {r} *b, const {r} *c, const {r} *d"
)
_TYPES = (("double", "f64"), ("float", "f32"))
Layers = tuple[tuple[int, int, int], ...]  # (first pre neuron, n_in, n_out) per layer


def _layer_name(tag: str, layer: tuple[int, int, int]) -> str:
    return f"nk_{tag}_" + "_".join(map(str, layer))


@cache
def _load(layers: Layers) -> tuple[Any, Any] | None:
    from wnchl import cbridge
    from wnchl.c_runtime import RUNTIME_HEADERS, read

    text = SOURCE.read_text(encoding="utf-8")
    files = {name: read(name) for name in RUNTIME_HEADERS}
    cdef = []
    for real, tag in _TYPES:
        head = f"#define NK_REAL {real}\n#define NK_F64 {int(tag == 'f64')}\n"
        body = [head + f"#define NK_NAME nk_update_{tag}\n" + text]
        cdef.append(
            f"void nk_update_{tag}({_ARGS.format(r=real)}, "
            "uint32_t pre, uint32_t n_in, uint32_t n_out);"
        )
        for layer in layers:
            name = _layer_name(tag, layer)
            body.append("NK_LAYER({}, {}u, {}u, {}u)\n".format(name, *layer))
            cdef.append(f"void {name}({_ARGS.format(r=real)});")
        files[f"nk_{tag}.c"] = "".join(body)
    # The sizes are run-time values in the generic function: the dynamic cost model
    # vectorises its row loop across j (the same bits), with AVX2 and AVX-512 clones
    # (ant-high's single step 0.77x, ant-medium's 0.80x on an AVX-512 EPYC, 2026-12-25).
    return cbridge.load_kernel(
        files,
        ["nk_f64.c", "nk_f32.c"],
        "libnchl_update.so",
        "\n".join(cdef),
        "NK_CLONES",
        "NcHL update",
    )


def load(layers: Layers = ()) -> tuple[Any, Any] | None:
    """(ffi, lib) of the compiled update with specialised functions for ``layers``, or
    None (no compiler, or WNCHL_NCHL_KERNEL=0)."""
    if os.environ.get("WNCHL_NCHL_KERNEL", "1") == "0":
        return None
    return _load(tuple(layers))


class NetUpdate:
    """The plastic update of one controller, every layer: the weights ``ws`` (per layer
    (n_in, n_out), C order, float32 or float64) and the network's rule columns ``rules``
    (η, A, B, C, D, each (N,), contiguous, W's type) are bound once; ``__call__(act)``
    applies this step's update for the activations ``act`` (N,) of every neuron.
    ``compiled=False`` runs the numpy form (the reference the C is tested against);
    ``specialise`` picks the build with constant sizes (default: from SPECIALISE_FROM
    synapses)."""

    def __init__(
        self,
        ws: list[np.ndarray],
        rules: tuple[np.ndarray, ...],
        offsets: tuple[int, ...] | list[int],
        *,
        compiled: bool = True,
        specialise: bool | None = None,
    ) -> None:
        for w in ws:
            if not (w.ndim == 2 and w.flags.c_contiguous and w.dtype == rules[0].dtype):
                raise ValueError(
                    "each W must be a C-contiguous (n_in, n_out) array of the rules' type"
                )
        self.ws, self.rules = ws, rules
        self.layers: Layers = tuple(
            (int(offsets[l]), int(w.shape[0]), int(w.shape[1])) for l, w in enumerate(ws)
        )
        self._numpy_terms = [
            _terms(w.dtype.type, rules, layer) for w, layer in zip(ws, self.layers, strict=True)
        ]
        self._c: Any = None
        big = sum(w.size for w in ws) >= SPECIALISE_FROM if specialise is None else specialise
        got = load(self.layers if big else ()) if compiled else None
        if got is not None:
            ffi, lib = got
            real, tag = _TYPES[0] if ws[0].dtype == np.float64 else _TYPES[1]
            cast = lambda a: ffi.cast(f"{real} *", ffi.from_buffer(a))  # noqa: E731
            cols = [cast(r) for r in rules]
            calls: list[tuple[Any, tuple[Any, ...], tuple[int, ...]]] = []
            for w, layer in zip(ws, self.layers, strict=True):
                wp = ffi.cast(f"{real} *", ffi.from_buffer(w, require_writable=True))
                if big:
                    calls.append((getattr(lib, _layer_name(tag, layer)), (wp, *cols), ()))
                else:
                    calls.append((getattr(lib, f"nk_update_{tag}"), (wp, *cols), layer))
            self._c = (cast, calls)

    @property
    def compiled(self) -> bool:
        return self._c is not None

    def __call__(self, act: np.ndarray) -> None:
        if self._c is None:
            for w, terms in zip(self.ws, self._numpy_terms, strict=True):
                _numpy_update(w, act, *terms)
            return
        cast, calls = self._c
        ap = cast(act)
        for fn, (wp, *cols), sizes in calls:
            fn(wp, ap, *cols, *sizes)


def _terms(dt: Any, rules: tuple[np.ndarray, ...], layer: tuple[int, int, int]) -> tuple:
    """The numpy form's per-layer constants: the pre and post slices, A, C, D of the pre
    neurons, B, C, D of the post ones, and ½(η_i + η_j) (it has no activation in it)."""
    pre, n_in, n_out = layer
    pr, po = slice(pre, pre + n_in), slice(pre + n_in, pre + n_in + n_out)
    eta, a, b, c, d = rules
    esum = dt(0.5) * (eta[pr, None] + eta[None, po])
    return pr, po, a[pr], c[pr], d[pr, None], b[po], c[None, po], d[None, po], esum


def _numpy_update(
    w: np.ndarray,
    act: np.ndarray,
    pr: slice,
    po: slice,
    a_i: np.ndarray,
    c_i: np.ndarray,
    d_i: np.ndarray,
    b_h: np.ndarray,
    c_h: np.ndarray,
    d_h: np.ndarray,
    esum: np.ndarray,
) -> None:
    # The C's wi[j] += 0.5 * (ei + eh) * (ap + bh * q + cp * ch * q + di * dh), in its
    # order: ((ap + bq) + (cp * ch) * q) + di * dh, then times 0.5 * (ei + eh).
    p, q = act[pr], act[po]
    ap, cp, bq = a_i * p, c_i * p, b_h * q
    t = ap[:, None] + bq[None, :]
    t += (cp[:, None] * c_h) * q[None, :]
    t += d_i * d_h
    t *= esum
    w += t
