"""The compact-caches WNcHL products (wnchl/models/wnchl_products.py): the compiled loops
and their numpy form give the same bits, which are the sums of the definition; a single
controller steps alike with and without a compiler."""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
import sys

import numpy as np
import pytest
from sanitized import require_sanitizers, run_driver

import wnchl
from wnchl import cbridge
from wnchl.models import wnchl_products
from wnchl.models.wnchl_products import LayerProducts
from wnchl.nets import Net


def _layer(n_in: int, n_out: int, width: int, dtype, seed: int):
    """Views as the controller has them: x and η slices of longer vectors, the pre table
    a block of rows of a wider one, the post table a block of columns."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, n_in + 3).astype(dtype)[2 : 2 + n_in]
    eta = rng.uniform(-1, 1, n_in + 1).astype(dtype)[1:]
    et = rng.uniform(-1, 1, (n_in + 5, width)).astype(dtype)[3 : 3 + n_in]
    v = rng.uniform(-1, 1, (width, n_out + 6)).astype(dtype)[:, 4 : 4 + n_out]
    eta_post = rng.uniform(-1, 1, n_out).astype(dtype)
    return x, eta, et, v, eta_post


# Widths and row counts below, at and past the unrolled passes' four, with remainders.
@pytest.mark.parametrize("n_in,n_out,rows", [(1, 1, 1), (3, 2, 4), (5, 7, 6), (28, 256, 100)])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_compiled_and_numpy_products_give_the_same_bits_and_the_sums(
    n_in, n_out, rows, dtype
) -> None:
    x, eta, et, v, eta_post = _layer(n_in, n_out, rows + 3, dtype, seed=n_in + rows)
    compiled = LayerProducts(x, eta, et, v, eta_post, np.zeros(n_out, dtype))
    numpy = LayerProducts(x, eta, et, v, eta_post, np.zeros(n_out, dtype), compiled=False)
    if shutil.which("cc") or shutil.which("gcc"):
        assert compiled.compiled
    assert not numpy.compiled
    for r in sorted({1, rows}):
        got, want = compiled(r).copy(), numpy(r).copy()
        assert got.dtype == dtype and got.tobytes() == want.tobytes(), r
        # The definition, summed in float64 term by term.
        x64, e64, v64 = (a.astype(np.float64) for a in (x, et[:, :r], v[:r]))
        s = [sum(float(eta[i]) * float(x[i]) * e64[i, k] for i in range(n_in)) for k in range(r)]
        t = [sum(x64[i] * e64[i, k] for i in range(n_in)) for k in range(r)]
        z = [
            sum(s[k] * v64[k, j] for k in range(r))
            + float(eta_post[j]) * sum(t[k] * v64[k, j] for k in range(r))
            for j in range(n_out)
        ]
        tol = 1e-12 if dtype == np.float64 else 1e-4
        np.testing.assert_allclose(got, z, rtol=tol, atol=tol)


def test_the_sums_run_first_term_first() -> None:
    # A fixed order, not one that changes with the vector width or the unrolled passes:
    # 1e16 at term i, 1 at i + 1 and -1e16 at i + d sum to 0 left to right (1e16 + 1
    # rounds to 1e16), and to 1 in any order that cancels the big terms first, as lanes
    # of width d or a pairwise tree would. Every position i, d = 2, 4, 8, on both sides.
    n = 19
    for d in (2, 4, 8):
        for i in range(n - d):
            terms = np.zeros(n)
            terms[[i, i + 1, i + d]] = [1e16, 1.0, -1e16]
            for compiled in (True, False):
                # the pre sums: over 19 pre neurons, one row of factors
                pre = LayerProducts(
                    terms,
                    np.ones(n),
                    np.ones((n, 1)),
                    np.ones((1, 1)),
                    np.zeros(1),
                    np.zeros(1),
                    compiled=compiled,
                )
                assert pre(1)[0] == 0.0 and pre.s[0] == 0.0 and pre.t[0] == 0.0, (d, i)
                # the post sums: one pre neuron, 19 rows
                post = LayerProducts(
                    np.ones(1),
                    np.ones(1),
                    terms[None, :],
                    np.ones((n, 3)),
                    np.ones(3),
                    np.zeros(3),
                    compiled=compiled,
                )
                assert np.all(post(n) == 0.0), (d, i, compiled)
    with pytest.raises(ValueError, match="rows must be in"):
        post(n + 1)


def test_views_that_do_not_chain_are_refused() -> None:
    x, eta, et, v, eta_post = _layer(4, 3, 5, np.float64, seed=0)
    with pytest.raises(ValueError, match="do not chain"):
        LayerProducts(x, eta, et[:3], v, eta_post, np.zeros(3))
    with pytest.raises(ValueError, match="unit column strides"):
        LayerProducts(x, eta, et[:, ::2], v[::2], eta_post, np.zeros(3))
    with pytest.raises(ValueError, match="type"):
        LayerProducts(x, eta, et, v.astype(np.float32), eta_post, np.zeros(3))


@pytest.mark.parametrize("mw", [11, 40])
def test_a_single_controller_steps_alike_with_and_without_the_compiler(monkeypatch, mw) -> None:
    rng = np.random.default_rng(mw)
    sizes = (28, 64, 32, 8)
    n = Net(sizes).n_neurons
    rules = rng.uniform(-1, 1, (n, 5)) * [1.0 / mw, 1, 1, 1, 1]
    policy = wnchl.make_policy("wnchl", sizes, rules, mw=mw)
    obs = rng.normal(size=(mw + 30, 28))

    def run() -> bytes:
        ctrl = policy.controller()
        assert ctrl.form == "compact caches"
        ctrl.reset()
        return np.array([ctrl.step(o) for o in obs]).tobytes()

    compiled = run()
    monkeypatch.setenv("WNCHL_PRODUCTS_KERNEL", "0")
    assert wnchl_products.load() is None
    assert run() == compiled


def test_a_kernel_that_cannot_be_built_or_loaded_is_a_note_and_numpy(monkeypatch, capsys) -> None:
    sizes = (4, 6, 2)
    rules = np.random.default_rng(0).uniform(-0.5, 0.5, (Net(sizes).n_neurons, 5))
    policy = wnchl.make_policy("wnchl", sizes, rules, mw=12)
    obs = np.random.default_rng(1).normal(size=(30, 4))

    def run() -> bytes:
        ctrl = policy.controller()
        ctrl.reset()
        return np.array([ctrl.step(o) for o in obs]).tobytes()

    want = run()

    def unwritable(*args, **kwargs):
        raise PermissionError(13, "Permission denied", "/home/ro/.cache/wnchl")

    monkeypatch.setattr(cbridge, "build", unwritable)
    wnchl_products._load.cache_clear()
    try:
        assert run() == want
        assert "WNcHL products kernel is not available here" in capsys.readouterr().err
    finally:
        wnchl_products._load.cache_clear()


@pytest.mark.skipif(platform.machine() != "x86_64", reason="OpenBLAS x86 core names")
def test_the_compact_caches_and_window_sums_do_not_follow_the_blas_kernel() -> None:
    # Two OpenBLAS kernels round x @ A differently (tests/test_provenance.py); a compact-
    # caches controller and a window-sums one step to the same bits under both (until
    # 2026-12-25 the window sums took BLAS's products and rounded as each kernel did).
    code = (
        "import sys, numpy as np, wnchl\n"
        "from wnchl.nets import Net; import wnchl.models.wnchl as f\n"
        "if sys.argv[1] == 'window': f.COMPACT_CACHE_MAX_BYTES = 0\n"
        "s = (28, 256, 128, 8); r = np.random.default_rng(0)\n"
        "rules = r.uniform(-1, 1, (Net(s).n_neurons, 5)) * [0.02, 1, 1, 1, 1]\n"
        "c = wnchl.make_policy('wnchl', s, rules, mw=40).controller(); c.reset()\n"
        "assert c.form == ('window' if sys.argv[1] == 'window' else 'compact caches')\n"
        "print(np.array([c.step(o) for o in r.normal(size=(60, 28))]).tobytes().hex())\n"
    )

    def run(core: str, form: str) -> str:
        env = {**os.environ, "OPENBLAS_CORETYPE": core, "OPENBLAS_NUM_THREADS": "1"}
        out = subprocess.run(
            [sys.executable, "-c", code, form], env=env, capture_output=True, text=True
        )
        assert out.returncode == 0, out.stderr
        return out.stdout

    from wnchl import provenance

    if not any("openblas" in b for b in provenance.arithmetic()["blas"]):
        pytest.skip("numpy is not linked to OpenBLAS here")
    assert run("Nehalem", "compact") == run("SandyBridge", "compact")
    assert run("Nehalem", "window") == run("SandyBridge", "window")


_DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
void wk_products_f64(const double *x, const double *eta, const double *et, uint32_t lde,
    uint32_t n_in, uint32_t rows, const double *v, uint32_t ldv, const double *eta_post,
    uint32_t n_out, double *s, double *t, double *h1, double *z);
void wk_rows_f64(const double *rows, uint32_t n_rows, uint32_t n, double *out);
void wk_before_f64(const double *blocks, uint32_t nb, uint32_t n, double *pbar, double *ecol,
    uint32_t lde, const double *e_a, uint32_t n_pre, double *vrow, const double *v_b,
    uint32_t n0, uint32_t n_post);
void wk_after_f64(const double *act, uint32_t n, double *wrow, double *ecol, uint32_t lde,
    const double *e_c, uint32_t n_pre, double *vrow, const double *v_c, uint32_t n0,
    uint32_t n_post, double *block, const double *rows, uint32_t n_rows);
static double u(void) { return (double)rand() / RAND_MAX - 0.5; }
/* Exactly-sized heap blocks, so that any read or write past a table's end is caught. */
static double *fill(size_t n) {
    double *a = malloc(n * sizeof *a);
    for (size_t i = 0; i < n; i++) a[i] = u();
    return a;
}
int main(void) {
    const uint32_t shapes[][3] = {{1, 1, 1}, {3, 2, 4}, {5, 7, 6}, {9, 13, 11}, {4, 4, 8}};
    for (unsigned c = 0; c < sizeof shapes / sizeof shapes[0]; c++) {
        const uint32_t n_in = shapes[c][0], n_out = shapes[c][1], rows = shapes[c][2];
        /* Row strides wider than the rows in use, as the controller's tables have. */
        const uint32_t lde = rows + 3, ldv = n_out + 2;
        double *x = fill(n_in), *eta = fill(n_in), *et = fill((size_t)(n_in - 1) * lde + rows);
        double *v = fill((size_t)(rows - 1) * ldv + n_out), *ep = fill(n_out);
        double *s = fill(rows), *t = fill(rows), *h1 = fill(n_out), *z = fill(n_out);
        wk_products_f64(x, eta, et, lde, n_in, rows, v, ldv, ep, n_out, s, t, h1, z);
        for (uint32_t j = 0; j < n_out; j++) {   /* the definition, in the same order */
            double h0 = 0, hh = 0;
            for (uint32_t r = 0; r < rows; r++) {
                double sr = eta[0] * x[0] * et[r], tr = x[0] * et[r];
                for (uint32_t i = 1; i < n_in; i++) {
                    sr += (eta[i] * x[i]) * et[(size_t)i * lde + r];
                    tr += x[i] * et[(size_t)i * lde + r];
                }
                h0 = r ? h0 + sr * v[(size_t)r * ldv + j] : sr * v[j];
                hh = r ? hh + tr * v[(size_t)r * ldv + j] : tr * v[j];
            }
            if (z[j] != h0 + ep[j] * hh) { printf("mismatch %u %u\n", c, j); return 1; }
        }
        /* A slot's bookkeeping: the last of 3 rows of a block written, the block re-summed. */
        const uint32_t n = n_in + n_out;
        double *act = fill(n), *win = fill(3 * (size_t)n), *block = fill(n), *sum = fill(n);
        double *ecol = fill((size_t)n_in * rows), *vrow = fill(n_out);
        double *ec = fill(n_in), *vc = fill(n_out);
        wk_after_f64(act, n, win + 2 * (size_t)n, ecol + (rows - 1), rows, ec, n_in, vrow, vc,
            n_in, n_out, block, win, 3);
        wk_rows_f64(win, 3, n, sum);
        /* P̄ from 3 block sums, the A∘P̄ column (stride lde) and the ½B∘Q̄ row. */
        double *pbar = fill(n), *tab = fill((size_t)(n_in - 1) * lde + 1), *row0 = fill(n_out);
        double *ea = fill(n_in), *vb = fill(n_out);
        wk_before_f64(win, 3, n, pbar, tab, lde, ea, n_in, row0, vb, n_in, n_out);
        for (uint32_t g = 0; g < n; g++)
            if (pbar[g] != (win[g] + win[n + g]) + win[2 * (size_t)n + g]) return 4;
        for (uint32_t i = 0; i < n_in; i++)
            if (tab[(size_t)i * lde] != ea[i] * pbar[i]) return 5;
        for (uint32_t j = 0; j < n_out; j++)
            if (row0[j] != vb[j] * pbar[n_in + j]) return 6;
        free(pbar); free(tab); free(row0); free(ea); free(vb);
        for (uint32_t i = 0; i < n_in; i++)
            if (ecol[(size_t)i * rows + rows - 1] != ec[i] * act[i]) return 2;
        for (uint32_t j = 0; j < n_out; j++)
            if (vrow[j] != vc[j] * act[n_in + j] || win[2 * (size_t)n + n_in + j] != act[n_in + j])
                return 3;
        for (uint32_t g = 0; g < n; g++)
            if (block[g] != sum[g] || block[g] != (win[g] + win[n + g]) + act[g]) {
                printf("block %u\n", g);
                return 1;
            }
        free(x); free(eta); free(et); free(v); free(ep); free(s); free(t); free(h1); free(z);
        free(act); free(win); free(block); free(sum); free(ecol); free(vrow); free(ec); free(vc);
    }
    puts("ok");
    return 0;
}
"""


_WINDOW_DRIVER = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
#include <stddef.h>
void wk_window_f64(const double *cur, uint32_t n, uint32_t pre, uint32_t n_in, uint32_t post,
    uint32_t n_out, const double *pc, const double *cf, const double *yc, const double *window,
    uint32_t mw, uint32_t k, double *xc, double *g, double *h, double *z, uint32_t ldz,
    uint32_t members);
void wk_rows_batch_f64(const double *rows, uint32_t n_rows, uint32_t n, size_t ldm,
    double *out, size_t ldo, uint32_t members);
static double u(void) { return (double)rand() / RAND_MAX - 0.5; }
static double *fill(size_t n) {  /* exactly sized: a read past the end is caught */
    double *a = malloc(n * sizeof *a);
    for (size_t i = 0; i < n; i++) a[i] = u();
    return a;
}
int main(void) {
    /* n_in below, at and past the 16 lanes; n_out past the post pass's four slots. */
    const uint32_t shapes[][4] = {{1, 1, 1, 1}, {5, 19, 6, 5}, {16, 8, 9, 9}, {37, 3, 12, 10}};
    const uint32_t p = 2, n0 = 2;
    for (unsigned c = 0; c < sizeof shapes / sizeof shapes[0]; c++) {
        const uint32_t n_in = shapes[c][0], n_out = shapes[c][1], mw = shapes[c][2];
        const uint32_t k = shapes[c][3], n = n0 + n_in + n_out, pre = n0, post = n0 + n_in;
        double *cur = fill((size_t)p * n), *pc = fill((size_t)p * 2 * n);
        double *cf = fill((size_t)p * 12 * n), *yc = fill((size_t)p * 2 * n);
        double *win = fill((size_t)p * mw * n), *xc = fill((size_t)p * 2 * n_in);
        double *g = fill((size_t)p * 2 * mw), *h = fill((size_t)p * 2 * n_out);
        double *z = fill((size_t)p * (n - n0));
        wk_window_f64(cur, n, pre, n_in, post, n_out, pc, cf, yc, win, mw, k, xc, g, h,
            z + (post - n0), n - n0, p);
        for (uint32_t m = 0; m < p; m++) {
            const double *x = cur + (size_t)m * n + pre, *w = win + (size_t)m * mw * n;
            const double *pcm = pc + (size_t)m * 2 * n, *cfm = cf + (size_t)m * 12 * n;
            const double *ycm = yc + (size_t)m * 2 * n;
            for (uint32_t j = 0; j < n_out; j++) {
                double want = 0, scale = 0;
                for (uint32_t r = 0; r < 6; r++) {
                    double c6 = 0;
                    for (uint32_t i = 0; i < n_in; i++) c6 += cfm[r * n + pre + i] * x[i];
                    want += c6 * cfm[(6 + r) * n + post + j];
                }
                for (uint32_t r = 0; r < 2; r++) {
                    double hr = 0;
                    for (uint32_t s = 0; s < k; s++) {
                        double gs = 0;
                        for (uint32_t i = 0; i < n_in; i++)
                            gs += pcm[r * n + pre + i] * x[i] * w[(size_t)s * n + pre + i];
                        hr += gs * w[(size_t)s * n + post + j];
                    }
                    want += ycm[r * n + post + j] * hr;
                }
                scale = fabs(want) > 1 ? fabs(want) : 1;
                if (fabs(z[(size_t)m * (n - n0) + (post - n0) + j] - want) > 1e-12 * scale) {
                    printf("window %u %u %u\n", c, m, j);
                    return 1;
                }
            }
        }
        double *sum = fill((size_t)p * n);
        wk_rows_batch_f64(win, k, n, (size_t)mw * n, sum, n, p);
        for (uint32_t m = 0; m < p; m++)
            for (uint32_t q = 0; q < n; q++) {
                double want = win[(size_t)m * mw * n + q];
                for (uint32_t s = 1; s < k; s++) want += win[(size_t)m * mw * n + s * n + q];
                if (sum[(size_t)m * n + q] != want) return 2;
            }
        free(cur); free(pc); free(cf); free(yc); free(win); free(xc); free(g); free(h);
        free(z); free(sum);
    }
    puts("ok");
    return 0;
}
"""


def test_the_kernel_is_clean_under_the_sanitizers() -> None:
    # The products' loops (their unrolled passes and remainders) and the slot bookkeeping
    # against the definition, under address and undefined-behaviour sanitizers.
    require_sanitizers()
    kernel = "#define WK_REAL double\n#define WK_TAG f64\n" + wnchl_products.SOURCE.read_text(
        encoding="utf-8"
    )
    run_driver({"k.c": kernel, "d.c": _DRIVER}, ["k.c", "d.c"], "wk")
    # The window sums' layer and block sums, against the definition.
    run_driver({"k.c": kernel, "w.c": _WINDOW_DRIVER}, ["k.c", "w.c"], "ww")


# --- the window sums' layer (WindowLayer) and block sums (RowSums) --------------------


def _window_case(p: int, m: int, sizes: tuple[int, int, int], dtype, seed: int):
    """One layer's arrays as a window-sums controller has them: n0 inputs before the
    layer's n_in pre neurons, its n_out post neurons, then a few more neurons."""
    n0, n_in, n_out = sizes
    n = n0 + n_in + n_out + 3
    rng = np.random.default_rng(seed)
    u = lambda *s: rng.uniform(-1, 1, s).astype(dtype)  # noqa: E731
    arrays = dict(
        cur=u(p, n),
        pc=u(p, 2, n),
        cf=u(p, 12, n),
        yc=u(p, 2, n),
        window=np.tanh(u(p, m, n) * 2),
        xc=np.zeros((p, 2, n_in), dtype),
        g=np.zeros((p, 2, m), dtype),
        h=np.zeros((p, 2, n_out), dtype),
    )
    pre, post = slice(n0, n0 + n_in), slice(n0 + n_in, n0 + n_in + n_out)
    return arrays, pre, post, n0, n


def _window_definition(a: dict, pre: slice, post: slice, k: int) -> np.ndarray:
    """The layer's pre-activations in float64, straight from the definition."""
    out = []
    for i in range(a["cur"].shape[0]):
        x = a["cur"][i, pre].astype(np.float64)
        win = a["window"][i, :k].astype(np.float64)
        xc = a["pc"][i, :, pre] * x
        h = (xc @ win[:, pre].T) @ win[:, post]
        c6 = a["cf"][i, 0:6, pre].astype(np.float64) @ x
        out.append(c6 @ a["cf"][i, 6:12, post] + (a["yc"][i, :, post] * h).sum(axis=0))
    return np.array(out)


# Pre widths below, at and past the 16 lanes with partial chunks; odd and even slot
# counts (the pre sums take two slots a pass, the post sums four), one slot.
@pytest.mark.parametrize(
    "sizes,m,k", [((2, 1, 1), 1, 1), ((3, 5, 19), 6, 5), ((1, 16, 8), 9, 9), ((4, 37, 3), 12, 10)]
)
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_window_layer_compiled_and_numpy_give_the_same_bits_and_the_sums(
    sizes, m, k, dtype
) -> None:
    from wnchl.models.wnchl_products import WindowLayer

    arrays, pre, post, n0, n = _window_case(3, m, sizes, dtype, seed=sum(sizes) + k)
    got = {}
    for compiled in (True, False):
        a = {key: v.copy() for key, v in arrays.items()}
        layer = WindowLayer(**a, pre=pre, post=post, n0=n0, compiled=compiled)
        if not compiled or shutil.which("cc") or shutil.which("gcc"):
            assert layer.compiled == compiled
        z = np.zeros((3, n - n0), dtype)
        layer(k, z)
        got[compiled] = (z[:, layer.zcols].copy(), a["g"][:, :, :k].copy(), a["h"].copy())
    for c, nump in zip(got[True], got[False], strict=True):
        assert c.dtype == dtype and c.tobytes() == nump.tobytes()
    tol = 1e-12 if dtype == np.float64 else 2e-5
    want = _window_definition(arrays, pre, post, k)
    assert np.abs(got[True][0] - want).max() <= tol * max(1.0, np.abs(want).max())
    with pytest.raises(ValueError, match="k must be in"):
        layer(m + 1, z)


def test_the_window_layer_adds_in_the_same_order_with_and_without_vector_types() -> None:
    # gcc and clang keep the lanes as vector types; other compilers add into arrays
    # (WK_VECTORS=0). Both builds, loaded side by side, give the same bits.
    import cffi

    from wnchl.models.wnchl_products import _WINDOW, WindowLayer

    text = wnchl_products.SOURCE.read_text(encoding="utf-8")
    head = "#define WK_VECTORS 0\n#define WK_REAL double\n#define WK_TAG f64\n"
    try:
        path = cbridge.build({"k.c": head + text}, ["k.c"], kind="shared", output="wk_arrays.so")
    except cbridge.BuildError:
        pytest.skip("no C compiler")
    ffi = cffi.FFI()
    ffi.cdef(f"void wk_window_f64({_WINDOW.format(r='double')});")
    lib = ffi.dlopen(str(path))
    arrays, pre, post, n0, n = _window_case(2, 40, (5, 37, 29), np.float64, seed=7)
    layer = WindowLayer(**arrays, pre=pre, post=post, n0=n0)
    assert layer.compiled
    z = np.zeros((2, n - n0))
    layer(33, z)
    z2 = np.zeros((2, n - n0))
    ptr = lambda a: ffi.cast("double *", ffi.from_buffer(a))  # noqa: E731
    a = {key: v.copy() for key, v in arrays.items()}
    lib.wk_window_f64(
        ptr(a["cur"]), n, pre.start, 37, post.start, 29, ptr(a["pc"]), ptr(a["cf"]),
        ptr(a["yc"]), ptr(a["window"]), 40, 33, ptr(a["xc"]), ptr(a["g"]), ptr(a["h"]),
        ptr(z2) + layer.zcols.start, n - n0, 2,
    )  # fmt: skip
    assert z.tobytes() == z2.tobytes()


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_row_sums_compiled_and_numpy_give_the_same_bits(dtype) -> None:
    from wnchl.models.wnchl_products import RowSums

    rng = np.random.default_rng(3)
    window = rng.uniform(-1, 1, (3, 7, 11)).astype(dtype)
    outs = []
    for compiled in (True, False):
        blocks = np.zeros((3, 2, 11), dtype)
        RowSums(window[:, 2:5], blocks[:, 1], compiled=compiled)()
        outs.append(blocks)
    assert outs[0].tobytes() == outs[1].tobytes()
    want = (window[:, 2] + window[:, 3]) + window[:, 4]
    assert outs[0][:, 1].tobytes() == want.tobytes() and not outs[0][:, 0].any()
