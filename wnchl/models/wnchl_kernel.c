/*
 * The two products of one layer of a single Python WNcHL controller's compact caches
 * (wnchl/models/wnchl.py, wnchl/models/wnchl_products.py). With x the layer's pre
 * activations, η its rule column, ET the pre table (n_in rows of `rows` factors, row
 * stride lde) and V the post table (`rows` rows of n_out, row stride ldv):
 *
 *     S = (η∘x) · ET,   T = x · ET                 (each table element read once)
 *     z = S · V + η_post ∘ (T · V)
 *
 * Each sum is taken in one fixed order, the first term first (S[r] = ex_0 ET[0][r] +
 * ex_1 ET[1][r] + ..., left to right; the post sums likewise over r), so the bits depend
 * on no BLAS kernel and no vector width: the loops vectorise across r and j, never along
 * a sum. The unrolled passes add four terms to each partial sum in that same order; they
 * only read and write the partial sums a quarter as often. No fused multiply-add (built
 * with -ffp-contract=off). Compiled twice, with WK_REAL float and double.
 */
#include <stddef.h>
#include <stdint.h>

#ifndef WK_REAL
#error "WK_REAL must be float or double"
#endif

#define WK_MAX_UNROLL 4

/* x86-64: one clone per vector width, picked at load time by the CPU (the bits are the
 * same in every clone: nothing is summed across lanes, and FMA stays off). */
#if defined(WK_CLONES) && defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define WK_CLONE_ATTR __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define WK_CLONE_ATTR
#endif

/* The names of this build's functions (one build per type). */
#define WK_CAT2(a, b) a##b
#define WK_CAT(a, b) WK_CAT2(a, b)
#define WK_NAME WK_CAT(wk_products_, WK_TAG)
#define WK_ROWS WK_CAT(wk_rows_, WK_TAG)
#define WK_BEFORE WK_CAT(wk_before_, WK_TAG)
#define WK_AFTER WK_CAT(wk_after_, WK_TAG)

WK_CLONE_ATTR void WK_NAME(const WK_REAL *restrict x, const WK_REAL *restrict eta, const WK_REAL *restrict et,
             uint32_t lde, uint32_t n_in, uint32_t rows, const WK_REAL *restrict v, uint32_t ldv,
             const WK_REAL *restrict eta_post, uint32_t n_out, WK_REAL *restrict s,
             WK_REAL *restrict t, WK_REAL *restrict h1, WK_REAL *restrict z)
{
    uint32_t i, r, j;
    WK_REAL ex[WK_MAX_UNROLL];

    ex[0] = eta[0] * x[0];
    for (r = 0; r < rows; r++) {
        s[r] = ex[0] * et[r];
        t[r] = x[0] * et[r];
    }
    for (i = 1; i + 3 < n_in; i += 4) {
        const WK_REAL xa = x[i], xb = x[i + 1], xc = x[i + 2], xd = x[i + 3];
        const WK_REAL *restrict ea = et + (size_t)i * lde;
        const WK_REAL *restrict eb = ea + lde;
        const WK_REAL *restrict ec = eb + lde;
        const WK_REAL *restrict ed = ec + lde;
        ex[0] = eta[i] * xa;
        ex[1] = eta[i + 1] * xb;
        ex[2] = eta[i + 2] * xc;
        ex[3] = eta[i + 3] * xd;
        for (r = 0; r < rows; r++) {
            WK_REAL sr = s[r], tr = t[r];
            sr += ex[0] * ea[r];
            tr += xa * ea[r];
            sr += ex[1] * eb[r];
            tr += xb * eb[r];
            sr += ex[2] * ec[r];
            tr += xc * ec[r];
            sr += ex[3] * ed[r];
            tr += xd * ed[r];
            s[r] = sr;
            t[r] = tr;
        }
    }
    for (; i < n_in; i++) {
        const WK_REAL xi = x[i], exi = eta[i] * x[i];
        const WK_REAL *restrict ei = et + (size_t)i * lde;
        for (r = 0; r < rows; r++) {
            s[r] += exi * ei[r];
            t[r] += xi * ei[r];
        }
    }

    for (j = 0; j < n_out; j++) {
        z[j] = s[0] * v[j];
        h1[j] = t[0] * v[j];
    }
    for (r = 1; r + 3 < rows; r += 4) {
        const WK_REAL sa = s[r], sb = s[r + 1], sc = s[r + 2], sd = s[r + 3];
        const WK_REAL ta = t[r], tb = t[r + 1], tc = t[r + 2], td = t[r + 3];
        const WK_REAL *restrict va = v + (size_t)r * ldv;
        const WK_REAL *restrict vb = va + ldv;
        const WK_REAL *restrict vc = vb + ldv;
        const WK_REAL *restrict vd = vc + ldv;
        for (j = 0; j < n_out; j++) {
            WK_REAL h0j = z[j], h1j = h1[j];
            h0j += sa * va[j];
            h1j += ta * va[j];
            h0j += sb * vb[j];
            h1j += tb * vb[j];
            h0j += sc * vc[j];
            h1j += tc * vc[j];
            h0j += sd * vd[j];
            h1j += td * vd[j];
            z[j] = h0j;
            h1[j] = h1j;
        }
    }
    for (; r < rows; r++) {
        const WK_REAL sr = s[r], tr = t[r];
        const WK_REAL *restrict vr = v + (size_t)r * ldv;
        for (j = 0; j < n_out; j++) {
            z[j] += sr * vr[j];
            h1[j] += tr * vr[j];
        }
    }
    for (j = 0; j < n_out; j++) {
        z[j] = z[j] + eta_post[j] * h1[j];
    }
}

/*
 * A step's bookkeeping around the layers, in the same fixed orders (vectorised across
 * neurons, never along a sum):
 *
 * WK_BEFORE: P̄ = blocks[0] + blocks[1] + ... (the window's column sums, block by block
 * in order), then the pre table's A∘P̄ column and the post table's ½B∘Q̄ row.
 * WK_AFTER: slot k takes this step's activations: its window row, its pre-table column
 * C∘p and post-table row ½C∘q; then its block's sum, rows[0] + rows[1] + ... in order.
 * WK_ROWS: one block's sum alone (a rebuild from a restored window).
 */
WK_CLONE_ATTR void WK_ROWS(const WK_REAL *restrict rows, uint32_t n_rows, uint32_t n,
                           WK_REAL *restrict out)
{
    uint32_t b, g;
    for (g = 0; g < n; g++) {
        out[g] = rows[g];
    }
    for (b = 1; b < n_rows; b++) {
        const WK_REAL *restrict row = rows + (size_t)b * n;
        for (g = 0; g < n; g++) {
            out[g] += row[g];
        }
    }
}

WK_CLONE_ATTR void WK_BEFORE(const WK_REAL *restrict blocks, uint32_t nb, uint32_t n,
                             WK_REAL *restrict pbar, WK_REAL *restrict ecol, uint32_t lde,
                             const WK_REAL *restrict e_a, uint32_t n_pre, WK_REAL *restrict vrow,
                             const WK_REAL *restrict v_b, uint32_t n0, uint32_t n_post)
{
    uint32_t i, j;
    WK_ROWS(blocks, nb, n, pbar);
    for (i = 0; i < n_pre; i++) {
        ecol[(size_t)i * lde] = e_a[i] * pbar[i];
    }
    for (j = 0; j < n_post; j++) {
        vrow[j] = v_b[j] * pbar[n0 + j];
    }
}

WK_CLONE_ATTR void WK_AFTER(const WK_REAL *restrict act, uint32_t n, WK_REAL *wrow,
                            WK_REAL *restrict ecol, uint32_t lde, const WK_REAL *restrict e_c,
                            uint32_t n_pre, WK_REAL *restrict vrow, const WK_REAL *restrict v_c,
                            uint32_t n0, uint32_t n_post, WK_REAL *restrict block,
                            const WK_REAL *rows, uint32_t n_rows)
{
    uint32_t g, i, j;
    for (g = 0; g < n; g++) {
        wrow[g] = act[g];
    }
    for (i = 0; i < n_pre; i++) {
        ecol[(size_t)i * lde] = e_c[i] * act[i];
    }
    for (j = 0; j < n_post; j++) {
        vrow[j] = v_c[j] * act[n0 + j];
    }
    /* rows includes wrow (written above): neither is restrict. */
    for (g = 0; g < n; g++) {
        block[g] = rows[g];
    }
    for (i = 1; i < n_rows; i++) {
        const WK_REAL *row = rows + (size_t)i * n;
        for (g = 0; g < n; g++) {
            block[g] += row[g];
        }
    }
}
