"""A compact-caches WNcHL step's sums: compiled C, or numpy with the same bits.

For one layer of a single controller (wnchl/models/wnchl.py, "compact caches"), with x
the layer's pre activations, η its rule column, ET the pre table (pre neurons x sums'
factors, row stride ``lde``) and V the post table (sums x post neurons, row stride
``ldv``), :class:`LayerProducts` forms::

    S = (η∘x) · ET[:, :rows],   T = x · ET[:, :rows],   z = S · V[:rows] + η_post∘(T · V[:rows])

:class:`StepBook` the step's bookkeeping around the layers (P̄ from the block sums,
a slot's window row, pre-table column and post-table row, its block's sum), and
:class:`WindowLayer` one layer of the window sums for a batch (or one controller past
the compact caches' cap), straight over the window.

``wnchl_kernel.c`` takes every sum in one fixed order (first term first, left to right)
and vectorises across the sums, never along one, so its bits depend on no BLAS kernel or
vector width; numpy's BLAS took them in the kernel's own order, which changes with the
CPU (docs/reproducibility.md). The numpy form here adds in the C's order too
(cumulative sums over the rows of the products, row after row): the same bits, a few
times slower. It runs without a C compiler, or with ``WNCHL_PRODUCTS_KERNEL=0``.

Why C: at M_w = W/N the two products are a step's work (2·(3 + K) multiply-adds per pre
and per post neuron), and BLAS's matrix-vector products read each table twice for its
two rows; the loops here read it once, adding into four partial rows at a time.
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

SOURCE = Path(__file__).with_name("wnchl_kernel.c")
_TYPES = (("double", "f64"), ("float", "f32"))
_ARGS = (
    "const {r} *x, const {r} *eta, const {r} *et, uint32_t lde, uint32_t n_in, uint32_t rows, "
    "const {r} *v, uint32_t ldv, const {r} *eta_post, uint32_t n_out, {r} *s, {r} *t, "
    "{r} *h1, {r} *z"
)

_ROWS = "const {r} *rows, uint32_t n_rows, uint32_t n, {r} *out"
_WINDOW = (
    "const {r} *cur, uint32_t n, uint32_t pre, uint32_t n_in, uint32_t post, uint32_t n_out, "
    "const {r} *pc, const {r} *cf, const {r} *yc, const {r} *window, uint32_t mw, uint32_t k, "
    "{r} *xc, {r} *g, {r} *h, {r} *z, uint32_t ldz, uint32_t members"
)
_ROWS_BATCH = (
    "const {r} *rows, uint32_t n_rows, uint32_t n, size_t ldm, {r} *out, size_t ldo, "
    "uint32_t members"
)
LANES = 16  # wnchl_kernel.c's WK_LANES: the window's pre sums' partial sums
_BEFORE = (
    "const {r} *blocks, uint32_t nb, uint32_t n, {r} *pbar, {r} *ecol, uint32_t lde, "
    "const {r} *e_a, uint32_t n_pre, {r} *vrow, const {r} *v_b, uint32_t n0, uint32_t n_post"
)
_AFTER = (
    "const {r} *act, uint32_t n, {r} *wrow, {r} *ecol, uint32_t lde, const {r} *e_c, "
    "uint32_t n_pre, {r} *vrow, const {r} *v_c, uint32_t n0, uint32_t n_post, {r} *block, "
    "const {r} *rows, uint32_t n_rows"
)


@cache
def _load() -> tuple[Any, Any] | None:
    from wnchl import cbridge

    text = SOURCE.read_text(encoding="utf-8")
    files = {
        f"wk_{tag}.c": f"#define WK_REAL {real}\n#define WK_TAG {tag}\n" + text
        for real, tag in _TYPES
    }
    cdef = []
    for real, tag in _TYPES:
        cdef.append(f"void wk_products_{tag}({_ARGS.format(r=real)});")
        cdef.append(f"void wk_rows_{tag}({_ROWS.format(r=real)});")
        cdef.append(f"void wk_before_{tag}({_BEFORE.format(r=real)});")
        cdef.append(f"void wk_after_{tag}({_AFTER.format(r=real)});")
        cdef.append(f"void wk_window_{tag}({_WINDOW.format(r=real)});")
        cdef.append(f"void wk_rows_batch_{tag}({_ROWS_BATCH.format(r=real)});")
    return cbridge.load_kernel(
        files, sorted(files), "libwnchl_products.so", "\n".join(cdef), "WK_CLONES", "WNcHL products"
    )


def load() -> tuple[Any, Any] | None:
    """(ffi, lib) of the compiled products, or None (no compiler, or
    WNCHL_PRODUCTS_KERNEL=0)."""
    if os.environ.get("WNCHL_PRODUCTS_KERNEL", "1") == "0":
        return None
    return _load()


class LayerProducts:
    """The pre sums ``S = (η∘x) · et``, ``T = x · et`` and ``z = S · v + η_post∘(T · v)``
    for one layer, over views fixed at construction: ``x``, ``eta`` (n_in,), ``et``
    (n_in, R) and ``v`` (R, n_out) with unit column strides, ``eta_post`` and ``z``
    (n_out,) contiguous; the rows in use (at most R) are given per call.
    ``compiled=False`` runs the numpy form (the reference the C is tested against)."""

    def __init__(
        self,
        x: np.ndarray,
        eta: np.ndarray,
        et: np.ndarray,
        v: np.ndarray,
        eta_post: np.ndarray,
        z: np.ndarray,
        *,
        compiled: bool = True,
    ) -> None:
        dt = x.dtype
        if dt not in (np.float64, np.float32):
            raise ValueError(f"float64 or float32 only, got {dt}")
        if any(a.dtype != dt for a in (eta, et, v, eta_post, z)):
            raise ValueError("every array must have x's type")
        for a in (et, v):
            if a.ndim != 2 or a.strides[1] != dt.itemsize:
                raise ValueError("et and v must be 2-D views with unit column strides")
        if not all(a.ndim == 1 and a.strides[0] == dt.itemsize for a in (x, eta, eta_post, z)):
            raise ValueError("x, eta, eta_post and z must be contiguous vectors")
        n_in, r, n_out = et.shape[0], et.shape[1], v.shape[1]
        if (x.shape[0], eta.shape[0], v.shape[0], eta_post.shape[0], z.shape[0]) != (
            n_in,
            n_in,
            r,
            n_out,
            n_out,
        ):
            raise ValueError(f"shapes do not chain: x {x.shape}, et {et.shape}, v {v.shape}")
        self.x, self.eta, self.et, self.v, self.eta_post, self.z = x, eta, et, v, eta_post, z
        self.max_rows = r
        self.s, self.t = np.zeros(r, dtype=dt), np.zeros(r, dtype=dt)
        self.h1 = np.zeros(n_out, dtype=dt)
        self._c: Any = None
        got = load() if compiled else None
        if got is not None:
            ffi, lib = got
            real, tag = _TYPES[0] if dt == np.float64 else _TYPES[1]
            fn = getattr(lib, f"wk_products_{tag}")
            # Strided views have no buffer of their own: their first element's address
            # (the arrays stay alive as attributes of this object and the controller).
            ptr = lambda a: ffi.cast(f"{real} *", a.ctypes.data)  # noqa: E731
            n = dt.itemsize
            self._c = (
                fn,
                (ptr(x), ptr(eta), ptr(et), et.strides[0] // n, n_in),
                (ptr(v), v.strides[0] // n, ptr(eta_post), n_out),
                (ptr(self.s), ptr(self.t), ptr(self.h1), ptr(z)),
            )

    @property
    def compiled(self) -> bool:
        return self._c is not None

    def __call__(self, rows: int) -> np.ndarray:
        """The ``z`` buffer, for the first ``rows`` rows of the tables."""
        if not 0 < rows <= self.max_rows:  # the C would read and write past its buffers
            raise ValueError(f"rows must be in 1..{self.max_rows}, got {rows}")
        z = self.z
        if self._c is None:
            et, v = self.et[:, :rows], self.v[:rows]
            s, t, h1 = self.s[:rows], self.t[:rows], self.h1
            # A cumulative sum over the rows adds row after row, as the C does (a reduce
            # may sum pairwise, e.g. when the rows are one column).
            s[...] = np.cumsum((self.eta * self.x)[:, None] * et, axis=0)[-1]
            t[...] = np.cumsum(self.x[:, None] * et, axis=0)[-1]
            z[...] = np.cumsum(s[:, None] * v, axis=0)[-1]
            h1[...] = np.cumsum(t[:, None] * v, axis=0)[-1]
            np.multiply(self.eta_post, h1, out=h1)
            np.add(z, h1, out=z)
            return z
        fn, pre, post, bufs = self._c
        fn(*pre, rows, *post, *bufs)
        return z


def _row_sum(rows: np.ndarray, out: np.ndarray) -> None:
    """out = rows[0] + rows[1] + ... in order (the C's WK_ROWS)."""
    if rows.shape[0] == 1:
        out[...] = rows[0]
    else:
        out[...] = np.cumsum(rows, axis=0)[-1]


class StepBook:
    """A compact-caches step's bookkeeping around its layers, in fixed orders (C, or numpy
    with the same bits): :meth:`before` forms P̄ from the block sums and the tables' A∘P̄
    column and ½B∘Q̄ row; :meth:`after` writes slot k (window row, C∘p column, ½C∘q row)
    and re-sums its block; :meth:`sum_block` re-sums one block (a rebuild).

    ``window`` (M, N), ``blocks`` (nb, N) and ``E`` (n_pre, L), ``V`` (L, n_post) are the
    controller's C-contiguous arrays; ``act`` (N,) its activations row; blocks are
    ``block`` consecutive slots."""

    def __init__(
        self,
        *,
        act: np.ndarray,
        window: np.ndarray,
        blocks: np.ndarray,
        pbar: np.ndarray,
        E: np.ndarray,
        V: np.ndarray,
        e_a: np.ndarray,
        e_c: np.ndarray,
        v_b: np.ndarray,
        v_c: np.ndarray,
        n0: int,
        block: int,
        compiled: bool = True,
    ) -> None:
        arrays = (act, window, blocks, pbar, E, V, e_a, e_c, v_b, v_c)
        dt = act.dtype
        if dt not in (np.float64, np.float32):
            raise ValueError(f"float64 or float32 only, got {dt}")
        if any(a.dtype != dt or not a.flags.c_contiguous for a in arrays):
            raise ValueError("every array must be C-contiguous, of act's type")
        m, n = window.shape
        n_pre, n_post = E.shape[0], V.shape[1]
        if not (
            act.shape == pbar.shape == (n,)
            and blocks.shape == (-(-m // block), n)
            and E.shape[1] == V.shape[0] >= 3 + m
            and e_a.shape == e_c.shape == (n_pre,)
            and v_b.shape == v_c.shape == (n_post,)
            and n_pre <= n
            and n0 + n_post == n
        ):
            raise ValueError("StepBook: the arrays' shapes do not fit one controller")
        self.act, self.window, self.blocks, self.pbar = act, window, blocks, pbar
        self.E, self.V, self.e_a, self.e_c, self.v_b, self.v_c = E, V, e_a, e_c, v_b, v_c
        self.n0, self.block = n0, block
        self.n_pre, self.n_post = n_pre, n_post
        self._c: Any = None
        got = load() if compiled else None
        if got is None:
            return
        ffi, lib = got
        real, tag = _TYPES[0] if dt == np.float64 else _TYPES[1]
        ptr = lambda a: ffi.cast(f"{real} *", a.ctypes.data)  # noqa: E731
        lde = E.shape[1]
        before = (
            getattr(lib, f"wk_before_{tag}"),
            (ptr(blocks), blocks.shape[0], n, ptr(pbar), ptr(E[:, 2]), lde, ptr(e_a)),
            (self.n_pre, ptr(V[0]), ptr(v_b), n0, self.n_post),
        )
        after = getattr(lib, f"wk_after_{tag}")
        slots = []
        for k in range(m):
            lo = k - k % block
            slots.append(
                (
                    (ptr(act), n, ptr(window[k]), ptr(E[:, 3 + k]), lde, ptr(e_c), self.n_pre),
                    (ptr(V[3 + k]), ptr(v_c), n0, self.n_post, ptr(blocks[k // block])),
                    (ptr(window[lo]), min(block, m - lo)),
                )
            )
        rows = getattr(lib, f"wk_rows_{tag}")
        self._c = (before, after, slots, rows, ptr)

    @property
    def compiled(self) -> bool:
        return self._c is not None

    def before(self) -> None:
        if self._c is None:
            _row_sum(self.blocks, self.pbar)
            np.multiply(self.e_a, self.pbar[: self.n_pre], out=self.E[:, 2])
            np.multiply(self.v_b, self.pbar[self.n0 :], out=self.V[0])
            return
        fn, a, b = self._c[0]
        fn(*a, *b)

    def after(self, k: int) -> None:
        if self._c is None:
            act = self.act
            self.window[k] = act
            np.multiply(self.e_c, act[: self.n_pre], out=self.E[:, 3 + k])
            np.multiply(self.v_c, act[self.n0 :], out=self.V[3 + k])
            self.sum_block(k // self.block)
            return
        a, b, c = self._c[2][k]
        self._c[1](*a, *b, *c)

    def sum_block(self, b: int) -> None:
        lo = b * self.block
        rows = self.window[lo : lo + self.block]
        if self._c is None:
            _row_sum(rows, self.blocks[b])
            return
        ptr = self._c[4]
        self._c[3](ptr(rows), rows.shape[0], rows.shape[1], ptr(self.blocks[b]))


class WindowLayer:
    """One layer of a window-sums step (wnchl/models/wnchl.py, "window sums") for every
    member of a batch, up to its pre-activations. Over the controller's arrays, bound at
    construction: ``cur`` (P, N) this step's activations (the layer's pre neurons set),
    ``pc`` (P, 2, N) the rows ``[ηC; C]``, ``cf`` (P, 12, N) the coefficient rows,
    ``yc`` (P, 2, N) the rows ``[½C; ½ηC]``, ``window`` (P, M, N), and the scratch ``xc``
    (P, 2, n_in), ``g`` (P, 2, M), ``h`` (P, 2, n_out); ``pre`` and ``post`` are the
    layer's neuron slices. A call with k filled slots writes the layer's pre-activations
    into ``z[:, post.start - n0 : post.stop - n0]`` of a (P, N - n0) array::

        xc = [ηC∘x; C∘x],   g_r[s] = xc_r · window[s, pre],   h_r = g_r · window[:k, post]
        z = Σ_{r<6} (cf_r[pre] · x) cf_{6+r}[post] + ½C∘h_0 + ½ηC∘h_1   (at post)

    Each window row is read once for both rows of a product, and every sum is taken in
    one fixed order (along a row: LANES partial sums halved pairwise; across rows: first
    term first; wnchl_kernel.c's WK_WINDOW), so the bits depend on no BLAS kernel,
    vector width or batch size. ``compiled=False`` runs the numpy form: the same bits."""

    def __init__(
        self,
        *,
        cur: np.ndarray,
        pc: np.ndarray,
        cf: np.ndarray,
        yc: np.ndarray,
        window: np.ndarray,
        pre: slice,
        post: slice,
        xc: np.ndarray,
        g: np.ndarray,
        h: np.ndarray,
        n0: int,
        compiled: bool = True,
    ) -> None:
        dt = window.dtype
        if dt not in (np.float64, np.float32):
            raise ValueError(f"float64 or float32 only, got {dt}")
        arrays = (cur, pc, cf, yc, window, xc, g, h)
        if any(a.dtype != dt or not a.flags.c_contiguous for a in arrays):
            raise ValueError("every array must be C-contiguous, of the window's type")
        p, m, n = window.shape
        n_in, n_out = pre.stop - pre.start, post.stop - post.start
        if not (
            cur.shape == (p, n)
            and pc.shape == yc.shape == (p, 2, n)
            and cf.shape == (p, 12, n)
            and 0 <= pre.start < pre.stop <= post.start < post.stop <= n
            and n0 <= post.start
            and xc.shape == (p, 2, n_in)
            and g.shape == (p, 2, m)
            and h.shape == (p, 2, n_out)
        ):
            raise ValueError("WindowLayer: the arrays' shapes do not fit one layer")
        self.cur, self.pc, self.cf, self.yc, self.window = cur, pc, cf, yc, window
        self.pre, self.post, self.xc, self.g, self.h = pre, post, xc, g, h
        self.zcols = slice(post.start - n0, post.stop - n0)
        self.n_z = n - n0
        self._c: Any = None
        got = load() if compiled else None
        if got is not None:
            ffi, lib = got
            real, tag = _TYPES[0] if dt == np.float64 else _TYPES[1]
            ptr = lambda a: ffi.cast(f"{real} *", a.ctypes.data)  # noqa: E731
            self._c = (
                getattr(lib, f"wk_window_{tag}"),
                (ptr(cur), n, pre.start, n_in, post.start, n_out),
                (ptr(pc), ptr(cf), ptr(yc), ptr(window), m),
                (ptr(xc), ptr(g), ptr(h)),
                self.zcols.start,
                self.n_z,
                p,
                lambda a: ffi.cast(f"{real} *", ffi.from_buffer(a, require_writable=True)),
            )

    @property
    def compiled(self) -> bool:
        return self._c is not None

    def __call__(self, k: int, z: np.ndarray) -> None:
        p, m, _ = self.window.shape
        if not 0 < k <= m:  # the C would read past the window
            raise ValueError(f"k must be in 1..{m}, got {k}")
        if z.shape != (p, self.n_z) or z.dtype != self.window.dtype or not z.flags.c_contiguous:
            raise ValueError(
                f"z must be a C-contiguous ({p}, {self.n_z}) array of the window's type"
            )
        if self._c is not None:
            fn, head, tables, bufs, z0, ldz, members, cast = self._c
            fn(*head, *tables, k, *bufs, cast(z) + z0, ldz, members)
            return
        pre, post = self.pre, self.post
        # Members in chunks (the temporaries hold 2·k·n values a member), each chunk's
        # operations the C's, elementwise across its members.
        n_max = max(pre.stop - pre.start, post.stop - post.start)
        step = max(1, (1 << 22) // (2 * k * n_max))
        for lo in range(0, p, step):
            m = slice(lo, min(p, lo + step))
            x, win, cf, yc = self.cur[m, pre], self.window[m, :k], self.cf[m], self.yc[m]
            xc = self.xc[m]
            np.multiply(self.pc[m, :, pre], x[:, None, :], out=xc)
            g = self.g[m, :, :k]
            g[...] = _lane_sum(xc[:, :, None, :] * win[:, None, :, pre])
            h = self.h[m]
            terms = g[..., None] * win[:, None, :, post]  # (members, 2, k, n_out)
            h[...] = terms[:, :, 0]
            for t in range(1, k):  # first term first (a loop: numpy's cumsum over a
                h += terms[:, :, t]  # middle axis was ~10x slower)
            c6 = _lane_sum(cf[:, 0:6, pre] * x[:, None, :])  # (members, 6)
            zi = c6[:, 0:1] * cf[:, 6, post]
            for r in range(1, 6):
                zi = zi + c6[:, r : r + 1] * cf[:, 6 + r, post]
            zi = zi + yc[:, 0, post] * h[:, 0]
            z[m, self.zcols] = zi + yc[:, 1, post] * h[:, 1]


def _lane_sum(prod: np.ndarray) -> np.ndarray:
    """Sums over the last axis in WK_WINDOW's order: LANES partial sums from 0 (lane l
    adds the terms i ≡ l mod LANES in order), then halved pairwise."""
    n = prod.shape[-1]
    full = n - n % LANES
    lanes = np.zeros((*prod.shape[:-1], LANES), dtype=prod.dtype)
    for i in range(0, full, LANES):
        lanes += prod[..., i : i + LANES]
    lanes[..., : n - full] += prod[..., full:]
    w = LANES // 2
    while w:
        lanes = lanes[..., :w] + lanes[..., w : 2 * w]
        w //= 2
    return lanes[..., 0]


class RowSums:
    """``out[i] = rows[i, 0] + rows[i, 1] + ...`` in order, for every member i (WK_ROWS:
    the window sums' block sums and P̄), over views fixed at construction: ``rows``
    (P, R, N) and ``out`` (P, N), each member's part contiguous. ``compiled=False`` runs
    the numpy form: the same bits."""

    def __init__(self, rows: np.ndarray, out: np.ndarray, *, compiled: bool = True) -> None:
        dt = rows.dtype
        if dt not in (np.float64, np.float32) or out.dtype != dt:
            raise ValueError("rows and out must be float64 or float32, of one type")
        if rows.ndim != 3 or out.shape != (rows.shape[0], rows.shape[2]):
            raise ValueError(f"rows (P, R, N) and out (P, N) do not fit: {rows.shape}, {out.shape}")
        if not all(r.flags.c_contiguous for r in rows) or not all(
            o.flags.c_contiguous for o in out
        ):
            raise ValueError("each member's rows and out must be contiguous")
        self.rows, self.out = rows, out
        self._c: Any = None
        got = load() if compiled else None
        if got is not None:
            ffi, lib = got
            real, tag = _TYPES[0] if dt == np.float64 else _TYPES[1]
            n = dt.itemsize
            p, r, m = rows.shape
            self._c = (
                getattr(lib, f"wk_rows_batch_{tag}"),
                ffi.cast(f"{real} *", rows.ctypes.data),
                r,
                m,
                rows.strides[0] // n,
                ffi.cast(f"{real} *", out.ctypes.data),
                out.strides[0] // n,
                p,
            )

    def __call__(self) -> None:
        if self._c is not None:
            fn, *args = self._c
            fn(*args)
            return
        for rows, out in zip(self.rows, self.out, strict=True):
            _row_sum(rows, out)
