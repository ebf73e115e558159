"""The batched NcHL fold (wnchl/models/nchl_fold.py): both compiled builds against a numpy
loop in the C's order (the same bits), strided views, the batch against its numpy form,
and the loops under the sanitizers."""

from __future__ import annotations

import numpy as np
import pytest
from sanitized import require_sanitizers, run_driver

import wnchl
from wnchl.models import nchl_fold
from wnchl.models.nchl import NcHL
from wnchl.models.options import ControllerOptions

LIB = nchl_fold.load()
needs_c = pytest.mark.skipif(LIB is None, reason="no C compiler: the fold runs in numpy")


def _reference(m: np.ndarray, a: np.ndarray, b: np.ndarray, k: int) -> np.ndarray:
    """m + Σ_r a[:, r, :, None] b[:, r, None, :] in the C's order: the sum first, r after r."""
    s = a[:, 0, :, None] * b[:, 0, None, :]
    for r in range(1, k):
        s = s + a[:, r, :, None] * b[:, r, None, :]
    return m + s


def _case(p: int, rows: int, n: int, rank: int, dtype, seed: int):
    rng = np.random.default_rng(seed)
    m = rng.uniform(-1, 1, (p, rows, n)).astype(dtype)
    # Factor tables wider than the layer (columns past it belong to other layers), as
    # the batch's UT / VT column views are.
    a = rng.uniform(-1, 1, (p, rank, rows + 3)).astype(dtype)[:, :, 2 : 2 + rows]
    b = rng.uniform(-1, 1, (p, rank, n + 5)).astype(dtype)[:, :, 1 : 1 + n]
    return m, a, b


@needs_c
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("wide", [False, True])
# n: under one vector, whole blocks, blocks + vectors + a scalar tail (both vector sizes).
@pytest.mark.parametrize("rows,n", [(3, 5), (4, 64), (5, 128), (2, 85), (7, 151)])
def test_both_builds_give_the_numpy_loops_bits(dtype, wide: bool, rows: int, n: int) -> None:
    ffi, lib = LIB
    tag = "f64" if dtype == np.float64 else "f32"
    if wide and not getattr(lib, f"nf_avx512_{tag}")():
        pytest.skip("no AVX-512 here: the 64-byte build is not run")
    for k in (1, 2, 7, 22):
        m, a, b = _case(3, rows, n, 22, dtype, seed=rows * n + k)
        want = _reference(m, a, b, k)
        fold = nchl_fold.LayerFold(LIB, m, a, b)
        fold._fn = getattr(lib, f"nf_fold_{tag}_512" if wide else f"nf_fold_{tag}")
        fold(k)
        np.testing.assert_array_equal(m, want)


@needs_c
def test_a_fold_of_nothing_leaves_w_and_bad_views_are_refused() -> None:
    m, a, b = _case(2, 4, 9, 6, np.float64, seed=1)
    before = m.copy()
    nchl_fold.LayerFold(LIB, m, a, b)(0)
    np.testing.assert_array_equal(m, before)
    with pytest.raises(ValueError, match="k must be in 0..6"):
        nchl_fold.LayerFold(LIB, m, a, b)(7)
    with pytest.raises(ValueError, match="C-contiguous"):
        nchl_fold.LayerFold(LIB, m.transpose(0, 2, 1), b, a)
    with pytest.raises(ValueError, match="does not fit"):
        nchl_fold.LayerFold(LIB, m, a.astype(np.float32), b)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("sizes,p", [((3, 40, 130, 2), 4), ((1, 5, 1), 1)])
def test_the_c_fold_and_numpys_give_the_same_controller(dtype, sizes, p, monkeypatch) -> None:
    # 3-40-130-2: the first two layers fold into W's rows, the last into Wᵀ's; 1-5-1 with
    # one member: layers of one row or one column. 20 steps cross folds at flush_every =
    # 3. The two forms round apart (BLAS), within ~1e-6 of float32 (1e-12 of float64).
    rng = np.random.default_rng(7)
    n = sum(sizes)
    rules = rng.uniform(-1, 1, (p, n, 5)) * [0.1, 1, 1, 1, 1]
    obs = rng.normal(size=(20, p, sizes[0]))
    opts = ControllerOptions(w0="uniform", seed=3, dtype=np.dtype(dtype))
    runs = []
    for env in ("1", "0"):
        monkeypatch.setenv("WNCHL_FOLD_KERNEL", env)
        batch = NcHL(sizes, rules, opts, batched=True, flush_every=3)
        assert (batch._fold_lib is not None) == (env == "1" and LIB is not None)
        batch.reset()
        out = np.stack([batch.step(o) for o in obs])
        runs.append((out, [w.copy() for w in batch.weights]))
    tol = 1e-5 if dtype == np.float32 else 1e-12
    assert np.max(np.abs(runs[0][0] - runs[1][0])) < tol
    for w_c, w_np in zip(runs[0][1], runs[1][1], strict=True):
        assert np.max(np.abs(w_c - w_np)) < tol
    assert np.std(runs[0][0]) > 1e-3


_DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
#include <stddef.h>
void nf_fold_f64(uint32_t members, uint32_t rows, uint32_t n, double *m, size_t ldm_p,
    const double *a, size_t lda_p, size_t lda_r, const double *b, size_t ldb_p,
    size_t ldb_r, uint32_t k);
static double u(void) { return (double)rand() / RAND_MAX - 0.5; }
int main(void)
{
    /* 2 members, rows x n of every tail shape, factor tables wider than the layer. */
    const uint32_t ns[4] = {1u, 8u, 37u, 70u};
    for (uint32_t t = 0; t < 4; t++) {
        const uint32_t p = 2u, rows = 3u, n = ns[t], rank = 5u, la = rows + 2u, lb = n + 1u;
        double *m = malloc(sizeof(double) * p * rows * n);
        double *want = malloc(sizeof(double) * p * rows * n);
        double *a = malloc(sizeof(double) * p * rank * la);
        double *b = malloc(sizeof(double) * p * rank * lb);
        for (uint32_t i = 0; i < p * rows * n; i++) want[i] = m[i] = u();
        for (uint32_t i = 0; i < p * rank * la; i++) a[i] = u();
        for (uint32_t i = 0; i < p * rank * lb; i++) b[i] = u();
        for (uint32_t q = 0; q < p; q++)
            for (uint32_t i = 0; i < rows; i++)
                for (uint32_t j = 0; j < n; j++) {
                    double s = a[q * rank * la + i] * b[q * rank * lb + j];
                    for (uint32_t r = 1; r < rank; r++)
                        s += a[q * rank * la + r * la + i] * b[q * rank * lb + r * lb + j];
                    want[(q * rows + i) * n + j] += s;
                }
        nf_fold_f64(p, rows, n, m, rows * n, a, rank * la, la, b, rank * lb, lb, rank);
        for (uint32_t i = 0; i < p * rows * n; i++)
            if (m[i] != want[i]) { printf("n=%u: %u differs\n", n, i); return 1; }
        free(m); free(want); free(a); free(b);
    }
    puts("ok");
    return 0;
}
"""


def test_the_fold_is_clean_under_the_sanitizers() -> None:
    # The 32-byte build with and without GNU vectors (NF_VECTORS=0: the scalar path
    # alone), against the definition in the C's order, under address and UB sanitizers.
    require_sanitizers()
    text = nchl_fold.SOURCE.read_text(encoding="utf-8")
    for vectors in ("1", "0"):
        head = f"#define NF_REAL double\n#define NF_TAG f64\n#define NF_VECTORS {vectors}\n"
        run_driver({"k.c": head + text, "d.c": _DRIVER}, ["k.c", "d.c"], f"nf{vectors}")


@pytest.mark.parametrize("kernel", ["1", "0"])
def test_a_batch_member_folds_alike_whatever_the_batch(kernel: str, monkeypatch) -> None:
    # The fold runs member by member, in C and in numpy: one policy's actions are bitwise
    # the same alone and beside others (in C a 40 x 130 layer folds into W's rows, 130 x 2
    # into Wᵀ's).
    monkeypatch.setenv("WNCHL_FOLD_KERNEL", kernel)
    rng = np.random.default_rng(3)
    sizes = (3, 40, 130, 2)
    shape = (sum(sizes), 5)
    mine = wnchl.make_policy("nchl", sizes, rng.uniform(-1, 1, shape), eta=0.05)
    others = [
        wnchl.make_policy("nchl", sizes, rng.uniform(-1, 1, shape), eta=0.05) for _ in range(3)
    ]
    obs = rng.normal(size=(17, 3))
    runs = []
    for members in ([mine], [others[0], mine, *others[1:]]):
        batch = wnchl.batch_controller(members, np.float32)
        batch.reset()
        at = members.index(mine)
        runs.append(np.stack([batch.step(np.tile(o, (len(members), 1)))[at] for o in obs]))
    np.testing.assert_array_equal(runs[0], runs[1])
