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
#include <string.h>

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

/* h0 = sum_r s[r] v_r and h1 = sum_r t[r] v_r over the first ``rows`` rows of v (row
 * stride ldv), row 0 first and then four rows a pass: the order the products' and the
 * window's bits both follow (numpy's fallbacks sum the same way). Inlined into each
 * target clone of its callers. */
#if defined(__GNUC__) || defined(__clang__)
__attribute__((always_inline))
#endif
static inline void wk_combine(const WK_REAL *restrict s, const WK_REAL *restrict t,
                              const WK_REAL *restrict v, uint32_t ldv, uint32_t rows,
                              uint32_t n_out, WK_REAL *restrict h0, WK_REAL *restrict h1)
{
    uint32_t r, j;
    for (j = 0; j < n_out; j++) {
        h0[j] = s[0] * v[j];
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
            WK_REAL p = h0[j], q = h1[j];
            p += sa * va[j];
            q += ta * va[j];
            p += sb * vb[j];
            q += tb * vb[j];
            p += sc * vc[j];
            q += tc * vc[j];
            p += sd * vd[j];
            q += td * vd[j];
            h0[j] = p;
            h1[j] = q;
        }
    }
    for (; r < rows; r++) {
        const WK_REAL sr = s[r], tr = t[r];
        const WK_REAL *restrict vr = v + (size_t)r * ldv;
        for (j = 0; j < n_out; j++) {
            h0[j] += sr * vr[j];
            h1[j] += tr * vr[j];
        }
    }
}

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

    wk_combine(s, t, v, ldv, rows, n_out, z, h1);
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

/* WK_ROWS for `members` controllers: member m's rows start m·ldm, its out m·ldo
 * elements after the first's (the window sums' block sums and P̄). */
#define WK_ROWS_BATCH WK_CAT(wk_rows_batch_, WK_TAG)
WK_CLONE_ATTR void WK_ROWS_BATCH(const WK_REAL *restrict rows, uint32_t n_rows, uint32_t n,
                                 size_t ldm, WK_REAL *restrict out, size_t ldo,
                                 uint32_t members)
{
    uint32_t m;
    for (m = 0; m < members; m++) {
        WK_ROWS(rows + m * ldm, n_rows, n, out + m * ldo);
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

/*
 * WK_WINDOW: one layer of a window-sums step (wnchl/models/wnchl.py, "window sums"), for
 * `members` controllers one after the other. Per controller, with x the layer's n_in
 * pre activations (cur + pre), the window's k filled slots (slot-major rows of n
 * neurons), pc the rows [ηC; C], cf the 12 coefficient rows and yc the rows [½C; ½ηC]
 * (each n neurons long):
 *
 *     xc_r = pc_r[pre] ∘ x                       g_r[s] = xc_r · window[s][pre]
 *     h_r[j] = Σ_s g_r[s] window[s][post + j]    c6[r] = cf_r[pre] · x     (r < 6)
 *     z[j] = Σ_{r<6} c6[r] cf_{6+r}[post + j] + yc_0[post + j] h_0[j] + yc_1[post + j] h_1[j]
 *
 * A sum along a row (g, c6) is taken in WK_LANES partial sums (lane l adds the terms
 * i ≡ l mod WK_LANES in order, from 0), then the lanes halve pairwise (l += l +
 * WK_LANES/2, ...): one fixed order whatever the vector width. The sums across rows (h,
 * z) run first term first. Two slots at a time share the loads of x, and each window row
 * is read once for both rows of a product. Member m's arrays start m·n (cur), m·mw·n
 * (window), m·2n (pc, yc), m·12n (cf), m·2·n_in (xc), m·2·mw (g), m·2·n_out (h) and
 * m·ldz (z) elements after the first's.
 */
#define WK_LANES 16
#define WK_WINDOW WK_CAT(wk_window_, WK_TAG)

/* gcc and clang keep the lanes in vector registers as two 8-wide vectors (generic
 * vectors: split into what the target has); other compilers (or WK_VECTORS=0) add
 * into arrays. Either way lane l adds the same terms in the same order. */
#if !defined(WK_VECTORS) && (defined(__GNUC__) || defined(__clang__))
#define WK_VECTORS 1
#endif
#if WK_VECTORS
typedef WK_REAL wk_v8 __attribute__((vector_size(8 * sizeof(WK_REAL))));
#define WK_LOAD(v, p) memcpy(&(v), (p), sizeof(v))
#define WK_STORE(p, v) memcpy((p), &(v), sizeof(v))
/* out = the halving of lanes lo + hi (the first halving already done by the caller). */
#define WK_TREE(out, v)                                                                  \
    do {                                                                                 \
        const wk_v8 t_ = (v);                                                            \
        WK_REAL h_[8];                                                                   \
        WK_STORE(h_, t_);                                                                \
        (out) = ((h_[0] + h_[4]) + (h_[2] + h_[6])) + ((h_[1] + h_[5]) + (h_[3] + h_[7])); \
    } while (0)
/* The last, partial chunk as whole vectors: the terms past the row's end are +0 · +0,
 * and adding +0 leaves a lane as it was (a lane starts from +0, so it is never -0). */
#define WK_TAIL(dst, src, i, n)                                                          \
    do {                                                                                 \
        uint32_t q_;                                                                     \
        for (q_ = 0; q_ < WK_LANES; q_++) {                                              \
            (dst)[q_] = (i) + q_ < (n) ? (src)[(i) + q_] : (WK_REAL)0;                   \
        }                                                                                \
    } while (0)
#endif

#if !WK_VECTORS
/* The end of a sum along a row: lanes a[0..15] hold the chunks up to i; add the last,
 * partial chunk's terms u[i + l] v[i + l] (l < n - i) to their lanes, then halve the
 * lanes pairwise. */
static WK_REAL wk_finish(WK_REAL *a, const WK_REAL *u, const WK_REAL *v, uint32_t i,
                         uint32_t n)
{
    uint32_t l, w;
    for (l = 0; i + l < n; l++) {
        a[l] += u[i + l] * v[i + l];
    }
    for (w = WK_LANES / 2; w > 0; w /= 2) {
        for (l = 0; l < w; l++) {
            a[l] += a[l + w];
        }
    }
    return a[0];
}
#endif

/* u · v in the lanes' order (the rule above). */
static WK_REAL wk_lane_dot(const WK_REAL *restrict u, const WK_REAL *restrict v, uint32_t n)
{
    const uint32_t full = n - n % WK_LANES;
    uint32_t i = 0;
#if WK_VECTORS
    wk_v8 a0 = {0}, a1 = {0};
/* One chunk of 16 terms of u · v (pu, pv: its first elements) into the lanes a0, a1. */
#define WK_DOT_CHUNK(pu, pv)                                                             \
    do {                                                                                 \
        wk_v8 u0_, u1_, v0_, v1_;                                                        \
        WK_LOAD(u0_, (pu));                                                              \
        WK_LOAD(u1_, (pu) + 8);                                                          \
        WK_LOAD(v0_, (pv));                                                              \
        WK_LOAD(v1_, (pv) + 8);                                                          \
        a0 += u0_ * v0_;                                                                 \
        a1 += u1_ * v1_;                                                                 \
    } while (0)
    for (; i < full; i += WK_LANES) {
        WK_DOT_CHUNK(u + i, v + i);
    }
    if (i < n) {
        WK_REAL ut[WK_LANES], vt[WK_LANES];
        WK_TAIL(ut, u, i, n);
        WK_TAIL(vt, v, i, n);
        WK_DOT_CHUNK(ut, vt);
    }
#undef WK_DOT_CHUNK
    {
        WK_REAL out;
        WK_TREE(out, a0 + a1);
        return out;
    }
#else
    WK_REAL a[WK_LANES];
    uint32_t l;
    for (l = 0; l < WK_LANES; l++) {
        a[l] = 0;
    }
    for (; i < full; i += WK_LANES) {
        for (l = 0; l < WK_LANES; l++) {
            a[l] += u[i + l] * v[i + l];
        }
    }
    return wk_finish(a, u, v, i, n);
#endif
}

WK_CLONE_ATTR void WK_WINDOW(const WK_REAL *restrict cur, uint32_t n, uint32_t pre,
                             uint32_t n_in, uint32_t post, uint32_t n_out,
                             const WK_REAL *restrict pc, const WK_REAL *restrict cf,
                             const WK_REAL *restrict yc, const WK_REAL *restrict window,
                             uint32_t mw, uint32_t k, WK_REAL *restrict xc,
                             WK_REAL *restrict g, WK_REAL *restrict h, WK_REAL *restrict z,
                             uint32_t ldz, uint32_t members)
{
    uint32_t m;
    const uint32_t full = n_in - n_in % WK_LANES;
    for (m = 0; m < members; m++) {
        const WK_REAL *restrict x = cur + (size_t)m * n + pre;
        const WK_REAL *restrict win = window + (size_t)m * mw * n;
        const WK_REAL *restrict pcm = pc + (size_t)m * 2u * n;
        const WK_REAL *restrict cfm = cf + (size_t)m * 12u * n;
        const WK_REAL *restrict ycm = yc + (size_t)m * 2u * n;
        WK_REAL *restrict x0 = xc + (size_t)m * 2u * n_in;
        WK_REAL *restrict x1 = x0 + n_in;
        WK_REAL *restrict g0 = g + (size_t)m * 2u * mw;
        WK_REAL *restrict g1 = g0 + mw;
        WK_REAL *restrict h0 = h + (size_t)m * 2u * n_out;
        WK_REAL *restrict h1 = h0 + n_out;
        WK_REAL *restrict zm = z + (size_t)m * ldz;
        WK_REAL c6[6];
#if WK_VECTORS
        WK_REAL xt0[WK_LANES], xt1[WK_LANES]; /* x0, x1 past `full`, then +0 */
#endif
        uint32_t s, i, j, r;
#if !WK_VECTORS
        uint32_t l;
#endif

        for (i = 0; i < n_in; i++) {
            x0[i] = pcm[pre + i] * x[i];
            x1[i] = pcm[n + pre + i] * x[i];
        }
#if WK_VECTORS
        WK_TAIL(xt0, x0, full, n_in);
        WK_TAIL(xt1, x1, full, n_in);
#endif
        /* Two slots at a time share the loads of x. */
        for (s = 0; s < k; s += 2) {
            const uint32_t two = s + 1 < k;
            const WK_REAL *restrict row = win + (size_t)s * n + pre;
            const WK_REAL *restrict nxt = two ? row + n : row;
            i = 0;
#if WK_VECTORS
            {
                wk_v8 a0 = {0}, a1 = {0}, b0 = {0}, b1 = {0};
                wk_v8 c0 = {0}, c1 = {0}, d0 = {0}, d1 = {0};
/* One chunk of 16 pre neurons (px, py: x0 and x1 there; pr, pn: the two window rows)
 * into the four sums' lanes: each load serves two of them. */
#define WK_WINDOW_CHUNK(px, py, pr, pn)                                                  \
    do {                                                                                 \
        wk_v8 xa, xb, ya, yb, ra, rb, na, nb;                                            \
        WK_LOAD(xa, (px));                                                               \
        WK_LOAD(xb, (px) + 8);                                                           \
        WK_LOAD(ya, (py));                                                               \
        WK_LOAD(yb, (py) + 8);                                                           \
        WK_LOAD(ra, (pr));                                                               \
        WK_LOAD(rb, (pr) + 8);                                                           \
        WK_LOAD(na, (pn));                                                               \
        WK_LOAD(nb, (pn) + 8);                                                           \
        a0 += xa * ra;                                                                   \
        a1 += xb * rb;                                                                   \
        b0 += ya * ra;                                                                   \
        b1 += yb * rb;                                                                   \
        c0 += xa * na;                                                                   \
        c1 += xb * nb;                                                                   \
        d0 += ya * na;                                                                   \
        d1 += yb * nb;                                                                   \
    } while (0)
                for (; i < full; i += WK_LANES) {
                    WK_WINDOW_CHUNK(x0 + i, x1 + i, row + i, nxt + i);
                }
                if (i < n_in) {
                    WK_REAL rt[WK_LANES], nt[WK_LANES];
                    WK_TAIL(rt, row, i, n_in);
                    WK_TAIL(nt, nxt, i, n_in);
                    WK_WINDOW_CHUNK(xt0, xt1, rt, nt);
                }
#undef WK_WINDOW_CHUNK
                WK_TREE(g0[s], a0 + a1);
                WK_TREE(g1[s], b0 + b1);
                if (two) {
                    WK_TREE(g0[s + 1], c0 + c1);
                    WK_TREE(g1[s + 1], d0 + d1);
                }
            }
#else
            WK_REAL a[WK_LANES], b[WK_LANES], c[WK_LANES], d[WK_LANES];
            for (l = 0; l < WK_LANES; l++) {
                a[l] = b[l] = c[l] = d[l] = 0;
            }
            for (; i < full; i += WK_LANES) {
                for (l = 0; l < WK_LANES; l++) {
                    a[l] += x0[i + l] * row[i + l];
                    b[l] += x1[i + l] * row[i + l];
                    c[l] += x0[i + l] * nxt[i + l];
                    d[l] += x1[i + l] * nxt[i + l];
                }
            }
            g0[s] = wk_finish(a, x0, row, i, n_in);
            g1[s] = wk_finish(b, x1, row, i, n_in);
            if (two) {
                g0[s + 1] = wk_finish(c, x0, nxt, i, n_in);
                g1[s + 1] = wk_finish(d, x1, nxt, i, n_in);
            }
#endif
        }

        wk_combine(g0, g1, win + post, n, k, n_out, h0, h1);

        for (r = 0; r < 6; r++) {
            c6[r] = wk_lane_dot(cfm + (size_t)r * n + pre, x, n_in);
        }
        for (j = 0; j < n_out; j++) {
            zm[j] = c6[0] * cfm[6u * n + post + j];
        }
        for (r = 1; r < 6; r++) {
            const WK_REAL cr = c6[r];
            const WK_REAL *restrict row = cfm + (size_t)(6u + r) * n + post;
            for (j = 0; j < n_out; j++) {
                zm[j] += cr * row[j];
            }
        }
        for (j = 0; j < n_out; j++) {
            WK_REAL t = zm[j] + ycm[post + j] * h0[j];
            zm[j] = t + ycm[n + post + j] * h1[j];
        }
    }
}
