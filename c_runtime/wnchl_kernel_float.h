/*
 * wnchl C runtime: the control step of a plastic controller, in floating point.
 * Hand-written, part of the wnchl package (wnchl/c_runtime/wnchl_kernel_float.h). C99, no
 * malloc, no recursion, no VLA. Arithmetic in float or double; stored activations (the
 * WNcHL window and this step's values) in the real type or in Q15 / Q7 fixed point.
 *
 * A generated NAME.c holds the data (rule tables), defines the configuration below,
 * includes this header and writes NAME_step as one call per layer, e.g. for NcHL:
 *
 *     bad = wnchl_input(s, obs);
 *     wnchl_forward(s, 0u, 6u, 9u, 0u);     (layer 1: pre, n_in, n_out, w_off)
 *     ...
 *     wnchl_output(s, act);
 *     wnchl_update(s, 0u, 6u, 9u, 0u);      (the plastic update, layer by layer)
 *
 * The layer functions are inlined where called, so each layer compiles with its sizes
 * as constants (a loop over a layer table with sizes read at run time costs up to 13 %
 * more cycles on AVR); the source stays one function per job. One export per
 * translation unit (the functions are static).
 *
 *   WNCHL_MODEL_HL, WNCHL_MODEL_NCHL or WNCHL_MODEL_WNCHL   defined (to 1): the model
 *   WNCHL_NAIVE        defined: WNcHL rebuilds every weight (benchmark baseline only)
 *   WNCHL_REAL         the arithmetic type, float or double (NAME_real_t)
 *   WNCHL_F64          0 for float, 1 for double: which wnchl_math.h helpers to call
 *   WNCHL_QBITS        0: activations stored as WNCHL_REAL; 15 / 7: as Q15 / Q7
 *   WNCHL_ACT          the stored-activation type (NAME_act_t)
 *   WNCHL_STATE        the state struct (NAME_state_t): act[], and window[][], head,
 *                      filled (WNcHL) or w[] (HL, NcHL)
 *   WNCHL_INDEX        unsigned type that holds every neuron and synapse index
 *   WNCHL_INPUT_TANH   1: layer 0 = tanh(obs); 0: layer 0 = obs clamped to ±WNCHL_OBS_BOUND
 *   WNCHL_N_IN, WNCHL_N_OUT, WNCHL_N_NEURONS, WNCHL_N_SYNAPSES, WNCHL_MW
 *   WNCHL_ETA(g)       η of neuron g (NcHL, WNcHL)
 *   WNCHL_A, WNCHL_B, WNCHL_C, WNCHL_D      rule tables of NcHL / WNcHL: A for neurons
 *                      [0, N - n_L), B for [n_0, N) indexed g - n_0, C and D for all
 *   WNCHL_EA .. WNCHL_ED   HL: η·A .. η·D per synapse
 *   WNCHL_W0           defined: the initial weights per synapse (HL, NcHL)
 *   WNCHL_JAM          optional, default 1: HL / NcHL rows of W per pass (below); 0 for
 *                      the smallest code. Never changes a result bit.
 *   WNCHL_TANH_PASS, WNCHL_PRE_BY_SLOT, WNCHL_POST_BLOCK   optional: WNcHL loop layouts
 *                      (below), on by default where there are vector units and caches.
 *                      None changes a result bit.
 *
 * Neurons are numbered layer by layer (inputs first); a layer maps neurons
 * [pre, pre + n_in) to [pre + n_in, pre + n_in + n_out). Synapses are numbered layer by
 * layer (layer l from w_off), then by pre-synaptic neuron i, then post-synaptic j. Every
 * sum runs in the order the Python models (wnchl.models) use, so a float64 export
 * matches them to rounding.
 */
#ifndef WNCHL_KERNEL_FLOAT_H
#define WNCHL_KERNEL_FLOAT_H

#include "wnchl_math.h"

/* ---- helpers in this export's precision and activation format ---------------------- */

#if WNCHL_F64
#define WNCHL_R(x) x /* a literal of type WNCHL_REAL */
#define WNCHL_TANH(x) wnchl_tanh_f64(x)
#define WNCHL_FINITE(x, bad) wnchl_finite_or_zero_f64((x), (bad))
#define WNCHL_RD(t, i) WNCHL_ROM_F64(&(t)[i]) /* constant tables: PROGMEM on AVR */
#else
#define WNCHL_R(x) x##f
#define WNCHL_TANH(x) wnchl_tanh_f32(x)
#define WNCHL_FINITE(x, bad) wnchl_finite_or_zero_f32((x), (bad))
#define WNCHL_RD(t, i) WNCHL_ROM_F32(&(t)[i])
#endif

/* Identity inputs are clamped to ±WNCHL_OBS_BOUND (wnchl.models.bounds.OBS_BOUND): one
 * observation of 1e308 / 3e38 no longer turns every later action into NaN. */
#if WNCHL_INPUT_TANH
#define WNCHL_PHI(x) WNCHL_TANH(x)
#elif WNCHL_F64
#define WNCHL_PHI(x) wnchl_clamp_f64((x), WNCHL_OBS_BOUND)
#else
#define WNCHL_PHI(x) wnchl_clamp_f32((x), (float)WNCHL_OBS_BOUND)
#endif

/* ST rounds a real to the stored format, LD reads a stored value back (both exact). */
#if WNCHL_QBITS == 0
#define WNCHL_ST(x) (x)
#define WNCHL_LD(q) (q)
#elif WNCHL_QBITS == 7 && WNCHL_F64
#define WNCHL_ST(x) wnchl_q7_f64(x)
#define WNCHL_LD(q) wnchl_unq7_f64(q)
#elif WNCHL_QBITS == 7
#define WNCHL_ST(x) wnchl_q7_f32(x)
#define WNCHL_LD(q) wnchl_unq7_f32(q)
#elif WNCHL_QBITS == 15 && WNCHL_F64
#define WNCHL_ST(x) wnchl_q15_f64(x)
#define WNCHL_LD(q) wnchl_unq15_f64(q)
#elif WNCHL_QBITS == 15
#define WNCHL_ST(x) wnchl_q15_f32(x)
#define WNCHL_LD(q) wnchl_unq15_f32(q)
#else
#error "WNCHL_QBITS must be 0, 7 or 15"
#endif

/* The parts of the step: inlined at each call, so a layer's sizes compile as constants. */
#if defined(__GNUC__)
#define WNCHL_INLINE static inline __attribute__((always_inline))
#else
#define WNCHL_INLINE static inline
#endif

/* The arrays a layer loop reads and the one it writes are disjoint (slices of act, the
 * weights): saying so with restrict on the parameters of the inner functions lets the
 * compiler keep values in registers and vectorise without run-time overlap checks
 * (gcc keeps the restrict of an inlined function's parameters). */
#if defined(__cplusplus)
#define WNCHL_RESTRICT __restrict
#else
#define WNCHL_RESTRICT restrict
#endif

/* WNCHL_JAM 1: the HL / NcHL row loops take 4 (forward) or 2 (update) rows of W per
 * pass, so y or the post-neuron values are loaded once per 4 or 2 rows instead of once
 * per row. Every weight and every sum is still computed by the same operations in the
 * same order (the same bits either way); only the loads and the loop overhead change.
 * Fewer instructions on every target measured (docs/targets.md: Cortex-M4 -21 %,
 * Cortex-M0+ and AVR -4 % for NcHL), so it is on everywhere; 0 gives the smallest code
 * (NcHL on AVR: 2 kB less flash, 40 B less stack). */
#ifndef WNCHL_JAM
#define WNCHL_JAM 1
#endif

/* The WNcHL switches below reorder loops for a CPU with vector units and data caches
 * (WNCHL_VECTOR_CPU, wnchl_math.h); on the microcontrollers (no vector unit, no data
 * cache) they would add loads and stores and save nothing, so there they default to off.
 * None of them changes a result bit (same operations, same order): the tests build both
 * ways. */

/* WNCHL_TANH_PASS 1: the post loop stores z / 2 and a second pass takes the tanh, so the
 * loop that forms z has no call in it and vectorises (the stored z / 2 is exact). Real
 * stored activations only (a Q7 / Q15 slot cannot hold z). */
#ifndef WNCHL_TANH_PASS
#define WNCHL_TANH_PASS (WNCHL_VECTOR_CPU && WNCHL_QBITS == 0)
#endif

/* WNCHL_PRE_BY_SLOT 1: the pre sums are formed slot by slot, each window row read in
 * order and its 2 sums kept in registers, instead of all 2·M_w + 6 sums being updated
 * for every pre neuron while M_w rows are read with a stride of N (which stops fitting
 * in L1 as M_w grows: 1.8x faster at M_w = 128 on the host). From M_w = 3: below, all
 * the sums fit in registers and the neuron-by-neuron loop takes fewer instructions
 * (host, callgrind: 27.1 k vs 28.3 k at M_w = 2, 50.9 k vs 40.2 k at M_w = 3). */
#ifndef WNCHL_PRE_BY_SLOT
#if WNCHL_VECTOR_CPU && defined(WNCHL_MW) && WNCHL_MW >= 3
#define WNCHL_PRE_BY_SLOT 1
#else
#define WNCHL_PRE_BY_SLOT 0
#endif
#endif

/* WNCHL_POST_BLOCK B > 0: the post neurons are taken B at a time with the slots inside,
 * so each window row is read B values at a time instead of one value per neuron with a
 * stride of N. Pays from M_w ~ 16 (M_w = 1000: 1.6x faster than the pre sums by slot
 * alone); below, the neuron-by-neuron loop with its slots unrolled is faster. */
#ifndef WNCHL_POST_BLOCK
#if WNCHL_VECTOR_CPU && defined(WNCHL_MW) && WNCHL_MW >= 16
#define WNCHL_POST_BLOCK 16
#else
#define WNCHL_POST_BLOCK 0
#endif
#endif

/* ---- reset ------------------------------------------------------------------------ */

static void wnchl_init(WNCHL_STATE *s)
{
    WNCHL_INDEX i;
#if defined(WNCHL_MODEL_WNCHL)
    WNCHL_INDEX k;
    for (k = 0u; k < WNCHL_MW; ++k) {
        for (i = 0u; i < WNCHL_N_NEURONS; ++i) {
            s->window[k][i] = WNCHL_ST(WNCHL_R(0.0));
        }
    }
    s->head = 0u;
    s->filled = 0u;
#else
    for (i = 0u; i < WNCHL_N_SYNAPSES; ++i) {
#if defined(WNCHL_W0)
        s->w[i] = WNCHL_RD(WNCHL_W0, i);
#else
        s->w[i] = WNCHL_R(0.0);
#endif
    }
#endif
    for (i = 0u; i < WNCHL_N_NEURONS; ++i) {
        s->act[i] = WNCHL_ST(WNCHL_R(0.0));
    }
}

/* ---- input and output ------------------------------------------------------------- */

/* Layer 0 = φ(obs). Non-finite observation values are used as 0; returns their count. */
WNCHL_INLINE int wnchl_input(WNCHL_STATE *s, const WNCHL_REAL *obs)
{
    WNCHL_INDEX i;
    int bad = 0;
    for (i = 0u; i < WNCHL_N_IN; ++i) {
        s->act[i] = WNCHL_ST(WNCHL_PHI(WNCHL_FINITE(obs[i], &bad)));
    }
    return bad;
}

/* The actions: the last layer's activations. */
WNCHL_INLINE void wnchl_output(const WNCHL_STATE *s, WNCHL_REAL *act)
{
    WNCHL_INDEX j;
    for (j = 0u; j < WNCHL_N_OUT; ++j) {
        act[j] = WNCHL_LD(s->act[WNCHL_N_NEURONS - WNCHL_N_OUT + j]);
    }
}

/* ---- forward pass of one layer ---------------------------------------------------- */

#if defined(WNCHL_MODEL_WNCHL) && !defined(WNCHL_NAIVE)
/* K = min(t, M_w), the number of valid window slots, as a real. */
WNCHL_INLINE WNCHL_REAL wnchl_window_count(const WNCHL_STATE *s)
{
    return (WNCHL_REAL)s->filled;
}

/* 2 z_h of post neuron h from the pre sums, its C sum over the slots
 * zc = Σ_k q_k (S_C^k + η_h T_C^k) and its window sum qsum = Σ_k q_k; one order for
 * every loop layout. */
WNCHL_INLINE WNCHL_REAL wnchl_post_z(const WNCHL_REAL *sum, WNCHL_REAL kr, WNCHL_INDEX h,
    WNCHL_REAL zc, WNCHL_REAL qsum)
{
    const WNCHL_REAL e = WNCHL_ETA(h);
    WNCHL_REAL z = kr * WNCHL_RD(WNCHL_D, h) * (sum[2] + e * sum[3]);
    z += sum[4] + e * sum[5];
    z += WNCHL_RD(WNCHL_C, h) * zc;
    z += WNCHL_RD(WNCHL_B, h - WNCHL_N_IN) * qsum * (sum[0] + e * sum[1]);
    return z;
}

#if WNCHL_POST_BLOCK > 0
/* The post neurons [h0, h0 + nb) of the low-rank forward (nb <= WNCHL_POST_BLOCK): the
 * same sums as the neuron-by-neuron loop of wnchl_forward, in the same order. */
WNCHL_INLINE void wnchl_post_block(WNCHL_STATE *s, const WNCHL_REAL *sum, WNCHL_REAL kr,
    WNCHL_INDEX h0, WNCHL_INDEX nb)
{
    WNCHL_REAL zc[WNCHL_POST_BLOCK], qsum[WNCHL_POST_BLOCK];
    WNCHL_INDEX j, k;
    for (j = 0u; j < nb; ++j) {
        zc[j] = WNCHL_R(0.0);
        qsum[j] = WNCHL_R(0.0);
    }
    for (k = 0u; k < WNCHL_MW; ++k) {
        const WNCHL_ACT *const row = s->window[k] + h0;
        for (j = 0u; j < nb; ++j) {
            const WNCHL_REAL q = WNCHL_LD(row[j]);
            zc[j] += q * (sum[6u + 2u * k] + WNCHL_ETA(h0 + j) * sum[7u + 2u * k]);
            qsum[j] += q;
        }
    }
    for (j = 0u; j < nb; ++j) {
        const WNCHL_INDEX h = h0 + j;
        const WNCHL_REAL zh = wnchl_post_z(sum, kr, h, zc[j], qsum[j]);
#if WNCHL_TANH_PASS
        s->act[h] = WNCHL_R(0.5) * zh;
#else
        s->act[h] = WNCHL_ST(WNCHL_TANH(WNCHL_R(0.5) * zh));
#endif
    }
}
#endif

/* The pre sums of one layer, sum[0..5] = S_1, T_1, S_D, T_D, S_A, T_A and
 * sum[6+2k], sum[7+2k] = S_C^k, T_C^k. The A terms do not depend on the post neuron's
 * window, so their M_w slot sums collapse into one over P̄ (the window's column sums,
 * added in slot order), as in wnchl.models.wnchl: 2·M_w + 6 sums, and the post loop does
 * half the work per slot. */
#define WNCHL_NSUM (2u * WNCHL_MW + 6u)

/* Pre neuron g's terms of the six sums that have no slot (activation x, η e, window
 * column sum pb): one expression for both loop layouts, so both give the same bits. */
WNCHL_INLINE void wnchl_pre6(
    WNCHL_REAL *sum, WNCHL_INDEX g, WNCHL_REAL x, WNCHL_REAL e, WNCHL_REAL pb)
{
    const WNCHL_REAL dx = WNCHL_RD(WNCHL_D, g) * x;
    const WNCHL_REAL apx = WNCHL_RD(WNCHL_A, g) * (pb * x);
    sum[0] += e * x;
    sum[1] += x;
    sum[2] += e * dx;
    sum[3] += dx;
    sum[4] += e * apx;
    sum[5] += apx;
}
#if WNCHL_PRE_BY_SLOT
/* Slot by slot: P̄ and the six sums in chunks of WNCHL_PRE_CHUNK pre neurons (each window
 * row read in order), then each slot's two C sums kept in registers. */
#define WNCHL_PRE_CHUNK 32u
WNCHL_INLINE void wnchl_pre_sums(
    const WNCHL_STATE *s, WNCHL_REAL *WNCHL_RESTRICT sum, WNCHL_INDEX pre, WNCHL_INDEX n_in)
{
    const WNCHL_ACT *const a = s->act;
    WNCHL_REAL pb[WNCHL_PRE_CHUNK];
    WNCHL_INDEX i, c, k;
    for (k = 0u; k < 6u; ++k) {
        sum[k] = WNCHL_R(0.0);
    }
    for (i = 0u; i < n_in; i += WNCHL_PRE_CHUNK) {
        const WNCHL_INDEX nb = n_in - i < WNCHL_PRE_CHUNK ? n_in - i : WNCHL_PRE_CHUNK;
        const WNCHL_INDEX g0 = pre + i;
        for (c = 0u; c < nb; ++c) {
            pb[c] = WNCHL_LD(s->window[0][g0 + c]);
        }
        for (k = 1u; k < WNCHL_MW; ++k) {
            const WNCHL_ACT *const row = s->window[k] + g0;
            for (c = 0u; c < nb; ++c) {
                pb[c] += WNCHL_LD(row[c]);
            }
        }
        for (c = 0u; c < nb; ++c) {
            const WNCHL_INDEX g = g0 + c;
            wnchl_pre6(sum, g, WNCHL_LD(a[g]), WNCHL_ETA(g), pb[c]);
        }
    }
    /* Four slots per pass: 8 independent chains instead of 2 (each sum still adds its
     * terms in the order of i), and C·x formed once for the four. */
#if WNCHL_MW >= 4
    for (k = 0u; k < WNCHL_MW - WNCHL_MW % 4u; k += 4u) {
        const WNCHL_ACT *const r0 = s->window[k], *const r1 = s->window[k + 1u];
        const WNCHL_ACT *const r2 = s->window[k + 2u], *const r3 = s->window[k + 3u];
        WNCHL_REAL sc0 = WNCHL_R(0.0), sc1 = WNCHL_R(0.0), sc2 = WNCHL_R(0.0);
        WNCHL_REAL sc3 = WNCHL_R(0.0), tc0 = WNCHL_R(0.0), tc1 = WNCHL_R(0.0);
        WNCHL_REAL tc2 = WNCHL_R(0.0), tc3 = WNCHL_R(0.0);
        for (i = 0u; i < n_in; ++i) {
            const WNCHL_INDEX g = pre + i;
            const WNCHL_REAL e = WNCHL_ETA(g);
            const WNCHL_REAL cx = WNCHL_RD(WNCHL_C, g) * WNCHL_LD(a[g]);
            const WNCHL_REAL c0 = WNCHL_LD(r0[g]) * cx, c1 = WNCHL_LD(r1[g]) * cx;
            const WNCHL_REAL c2 = WNCHL_LD(r2[g]) * cx, c3 = WNCHL_LD(r3[g]) * cx;
            sc0 += e * c0;
            tc0 += c0;
            sc1 += e * c1;
            tc1 += c1;
            sc2 += e * c2;
            tc2 += c2;
            sc3 += e * c3;
            tc3 += c3;
        }
        sum[6u + 2u * k] = sc0;
        sum[7u + 2u * k] = tc0;
        sum[8u + 2u * k] = sc1;
        sum[9u + 2u * k] = tc1;
        sum[10u + 2u * k] = sc2;
        sum[11u + 2u * k] = tc2;
        sum[12u + 2u * k] = sc3;
        sum[13u + 2u * k] = tc3;
    }
#endif
#if WNCHL_MW % 4u != 0
    for (k = WNCHL_MW - WNCHL_MW % 4u; k < WNCHL_MW; ++k) {
        const WNCHL_ACT *const row = s->window[k];
        WNCHL_REAL sc = WNCHL_R(0.0), tc = WNCHL_R(0.0);
        for (i = 0u; i < n_in; ++i) {
            const WNCHL_INDEX g = pre + i;
            const WNCHL_REAL cpx = WNCHL_LD(row[g]) * (WNCHL_RD(WNCHL_C, g) * WNCHL_LD(a[g]));
            sc += WNCHL_ETA(g) * cpx;
            tc += cpx;
        }
        sum[6u + 2u * k] = sc;
        sum[7u + 2u * k] = tc;
    }
#endif
}
#else
/* Neuron by neuron: every sum updated for each pre neuron (all in registers when M_w is
 * small, as on the microcontrollers). */
WNCHL_INLINE void wnchl_pre_sums(
    const WNCHL_STATE *s, WNCHL_REAL *WNCHL_RESTRICT sum, WNCHL_INDEX pre, WNCHL_INDEX n_in)
{
    const WNCHL_ACT *const a = s->act;
    WNCHL_INDEX i, k;
    for (k = 0u; k < WNCHL_NSUM; ++k) {
        sum[k] = WNCHL_R(0.0);
    }
    for (i = 0u; i < n_in; ++i) {
        const WNCHL_INDEX g = pre + i;
        const WNCHL_REAL x = WNCHL_LD(a[g]);
        const WNCHL_REAL e = WNCHL_ETA(g);
        const WNCHL_REAL cx = WNCHL_RD(WNCHL_C, g) * x; /* once for every slot */
        WNCHL_REAL pb = WNCHL_LD(s->window[0][g]);
        for (k = 1u; k < WNCHL_MW; ++k) {
            pb += WNCHL_LD(s->window[k][g]);
        }
        wnchl_pre6(sum, g, x, e, pb);
        for (k = 0u; k < WNCHL_MW; ++k) {
            const WNCHL_REAL cpx = WNCHL_LD(s->window[k][g]) * cx;
            sum[6u + 2u * k] += e * cpx;
            sum[7u + 2u * k] += cpx;
        }
    }
}
#endif

/* Low-rank identity (docs/models.md): O(M_w (n_in + n_out)) work, no weight is ever
 * formed. Slots not yet filled hold zeros and add nothing, except to the D term, which
 * counts K = kr: so every loop runs over all M_w slots with a constant bound (unrolled). */
WNCHL_INLINE void wnchl_forward(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out)
{
    const WNCHL_REAL kr = wnchl_window_count(s);
    WNCHL_ACT *const a = s->act;
    const WNCHL_INDEX post = pre + n_in;
    WNCHL_REAL sum[WNCHL_NSUM];
    WNCHL_INDEX j;
    (void)a; /* read by the neuron-by-neuron loop and the tanh pass only */
    wnchl_pre_sums(s, sum, pre, n_in);
    /* a[h] is not read again in this layer (the pre sums are complete), so it can take
     * the pre-activation, or at once the activation (rounded for Q7 / Q15). */
#if WNCHL_POST_BLOCK > 0
    for (j = 0u; j + WNCHL_POST_BLOCK <= n_out; j += WNCHL_POST_BLOCK) {
        wnchl_post_block(s, sum, kr, post + j, WNCHL_POST_BLOCK);
    }
    if (j < n_out) {
        wnchl_post_block(s, sum, kr, post + j, n_out - j);
    }
#else
    for (j = 0u; j < n_out; ++j) {
        const WNCHL_INDEX h = post + j;
        const WNCHL_REAL e = WNCHL_ETA(h);
        WNCHL_REAL zc = WNCHL_R(0.0), qsum = WNCHL_R(0.0), z;
        WNCHL_INDEX k;
        for (k = 0u; k < WNCHL_MW; ++k) {
            const WNCHL_REAL q = WNCHL_LD(s->window[k][h]);
            zc += q * (sum[6u + 2u * k] + e * sum[7u + 2u * k]);
            qsum += q;
        }
        z = wnchl_post_z(sum, kr, h, zc, qsum);
#if WNCHL_TANH_PASS
        a[h] = WNCHL_R(0.5) * z;
#else
        a[h] = WNCHL_ST(WNCHL_TANH(WNCHL_R(0.5) * z));
#endif
    }
#endif
#if WNCHL_TANH_PASS
    for (j = 0u; j < n_out; ++j) {
        a[post + j] = WNCHL_TANH(a[post + j]);
    }
#endif
}

#elif defined(WNCHL_MODEL_WNCHL)
/* Naive: rebuild every weight from the window, O(M_w n_in n_out) (benchmark only). */
WNCHL_INLINE void wnchl_forward(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out)
{
    WNCHL_ACT *const a = s->act;
    const WNCHL_INDEX post = pre + n_in;
    const WNCHL_INDEX nk = s->filled;
    WNCHL_INDEX i, j, k;
    for (j = 0u; j < n_out; ++j) {
        a[post + j] = WNCHL_R(0.0);
    }
    for (i = 0u; i < n_in; ++i) {
        const WNCHL_INDEX g = pre + i;
        const WNCHL_REAL x = a[g];
        const WNCHL_REAL ei = WNCHL_ETA(g);
        for (j = 0u; j < n_out; ++j) {
            const WNCHL_INDEX h = post + j;
            const WNCHL_REAL half = WNCHL_R(0.5) * (ei + WNCHL_ETA(h));
            WNCHL_REAL w = WNCHL_R(0.0);
            for (k = 0u; k < nk; ++k) {
                const WNCHL_REAL p = s->window[k][g];
                const WNCHL_REAL q = s->window[k][h];
                w += half
                    * (WNCHL_RD(WNCHL_A, g) * p + WNCHL_RD(WNCHL_B, h - WNCHL_N_IN) * q
                        + WNCHL_RD(WNCHL_C, g) * WNCHL_RD(WNCHL_C, h) * p * q
                        + WNCHL_RD(WNCHL_D, g) * WNCHL_RD(WNCHL_D, h));
            }
            a[h] += x * w;
        }
    }
    for (j = 0u; j < n_out; ++j) {
        a[post + j] = WNCHL_TANH(a[post + j]);
    }
}

#elif WNCHL_QBITS != 0
/* HL / NcHL with fixed-point activations: each output sums in a real local; the sum
 * over i runs in the same order as the float export's (i outer) loop. */
WNCHL_INLINE void wnchl_forward(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out, WNCHL_INDEX w_off)
{
    const WNCHL_ACT *const x = s->act + pre;
    WNCHL_ACT *const y = s->act + pre + n_in;
    WNCHL_INDEX i, j;
    for (j = 0u; j < n_out; ++j) {
        const WNCHL_REAL *const w = s->w + w_off + j;
        WNCHL_REAL z = WNCHL_R(0.0);
        for (i = 0u; i < n_in; ++i) {
            z += WNCHL_LD(x[i]) * w[i * n_out];
        }
        y[j] = WNCHL_ST(WNCHL_TANH(z));
    }
}

#else
/* HL / NcHL: y = tanh(x W), row by row of W. The inner loop streams one row of W and
 * y (contiguous) and every y_j still sums over i in order, so the compiler vectorises
 * it across j without reordering any sum: the same bits at every vector width. */
WNCHL_INLINE void wnchl_forward_rows(const WNCHL_REAL *WNCHL_RESTRICT x,
    const WNCHL_REAL *WNCHL_RESTRICT w, WNCHL_REAL *WNCHL_RESTRICT y, WNCHL_INDEX n_in,
    WNCHL_INDEX n_out)
{
    WNCHL_INDEX i, j;
    for (j = 0u; j < n_out; ++j) {
        y[j] = WNCHL_R(0.0);
    }
#if WNCHL_JAM
    const WNCHL_INDEX n_jam = n_in - n_in % 4u;
    for (i = 0u; i < n_jam; i += 4u) {
        const WNCHL_REAL x0 = x[i], x1 = x[i + 1u], x2 = x[i + 2u], x3 = x[i + 3u];
        const WNCHL_REAL *const w0 = w + i * n_out;
        const WNCHL_REAL *const w1 = w0 + n_out;
        const WNCHL_REAL *const w2 = w1 + n_out;
        const WNCHL_REAL *const w3 = w2 + n_out;
        for (j = 0u; j < n_out; ++j) {
            y[j] = y[j] + x0 * w0[j] + x1 * w1[j] + x2 * w2[j] + x3 * w3[j];
        }
    }
#else
    const WNCHL_INDEX n_jam = 0u;
#endif
    for (i = n_jam; i < n_in; ++i) {
        const WNCHL_REAL xi = x[i];
        const WNCHL_REAL *const wi = w + i * n_out;
        for (j = 0u; j < n_out; ++j) {
            y[j] += xi * wi[j];
        }
    }
    for (j = 0u; j < n_out; ++j) {
        y[j] = WNCHL_TANH(y[j]);
    }
}

WNCHL_INLINE void wnchl_forward(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out, WNCHL_INDEX w_off)
{
    wnchl_forward_rows(s->act + pre, s->w + w_off, s->act + pre + n_in, n_in, n_out);
}
#endif

/* ---- plasticity ------------------------------------------------------------------- */

#if defined(WNCHL_MODEL_WNCHL)
/* WNcHL: this step's activations a^t enter the window, replacing the oldest slot (the
 * sum over slots is order-free). */
WNCHL_INLINE void wnchl_push_window(WNCHL_STATE *s)
{
    const WNCHL_ACT *const a = s->act; /* (through a local, gcc -O2 keeps this a loop
                                          * instead of pulling in memmove) */
    WNCHL_INDEX i;
    for (i = 0u; i < WNCHL_N_NEURONS; ++i) {
        s->window[s->head][i] = a[i];
    }
    s->head = (uint16_t)((s->head + 1u == WNCHL_MW) ? 0u : s->head + 1u);
    if (s->filled < WNCHL_MW) {
        ++s->filled;
    }
}

#elif defined(WNCHL_MODEL_NCHL)
/* NcHL, one layer: Δw_ij = η_ij (A_i p_i + B_j q_j + C_i C_j p_i q_j + D_i D_j) with
 * η_ij = (η_i + η_j) / 2, from this step's activations; they act from the next step.
 * Row by row of W (contiguous in j: vectorised across j, each w_ij computed alone). */
WNCHL_INLINE void wnchl_update_rows(const WNCHL_ACT *WNCHL_RESTRICT a,
    WNCHL_REAL *WNCHL_RESTRICT w, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out)
{
    const WNCHL_INDEX post = pre + n_in;
    WNCHL_INDEX i, j;
#if WNCHL_JAM
    const WNCHL_INDEX n_jam = n_in - n_in % 2u;
    for (i = 0u; i < n_jam; i += 2u) {
        const WNCHL_INDEX g = pre + i;
        const WNCHL_REAL p0 = WNCHL_LD(a[g]), p1 = WNCHL_LD(a[g + 1u]);
        const WNCHL_REAL e0 = WNCHL_ETA(g), e1 = WNCHL_ETA(g + 1u);
        const WNCHL_REAL ap0 = WNCHL_RD(WNCHL_A, g) * p0, ap1 = WNCHL_RD(WNCHL_A, g + 1u) * p1;
        const WNCHL_REAL cp0 = WNCHL_RD(WNCHL_C, g) * p0, cp1 = WNCHL_RD(WNCHL_C, g + 1u) * p1;
        const WNCHL_REAL d0 = WNCHL_RD(WNCHL_D, g), d1 = WNCHL_RD(WNCHL_D, g + 1u);
        WNCHL_REAL *const w0 = w + i * n_out;
        WNCHL_REAL *const w1 = w0 + n_out;
        for (j = 0u; j < n_out; ++j) {
            const WNCHL_INDEX h = post + j;
            const WNCHL_REAL q = WNCHL_LD(a[h]);
            const WNCHL_REAL eh = WNCHL_ETA(h);
            const WNCHL_REAL bq = WNCHL_RD(WNCHL_B, h - WNCHL_N_IN) * q;
            const WNCHL_REAL ch = WNCHL_RD(WNCHL_C, h), dh = WNCHL_RD(WNCHL_D, h);
            w0[j] += WNCHL_R(0.5) * (e0 + eh) * (ap0 + bq + cp0 * ch * q + d0 * dh);
            w1[j] += WNCHL_R(0.5) * (e1 + eh) * (ap1 + bq + cp1 * ch * q + d1 * dh);
        }
    }
#else
    const WNCHL_INDEX n_jam = 0u;
#endif
    for (i = n_jam; i < n_in; ++i) {
        const WNCHL_INDEX g = pre + i;
        const WNCHL_REAL p = WNCHL_LD(a[g]);
        const WNCHL_REAL ei = WNCHL_ETA(g);
        const WNCHL_REAL ap = WNCHL_RD(WNCHL_A, g) * p;
        const WNCHL_REAL cp = WNCHL_RD(WNCHL_C, g) * p;
        const WNCHL_REAL di = WNCHL_RD(WNCHL_D, g);
        WNCHL_REAL *const wi = w + i * n_out;
        for (j = 0u; j < n_out; ++j) {
            const WNCHL_INDEX h = post + j;
            const WNCHL_REAL q = WNCHL_LD(a[h]);
            wi[j] += WNCHL_R(0.5) * (ei + WNCHL_ETA(h))
                * (ap + WNCHL_RD(WNCHL_B, h - WNCHL_N_IN) * q
                    + cp * WNCHL_RD(WNCHL_C, h) * q + di * WNCHL_RD(WNCHL_D, h));
        }
    }
}

WNCHL_INLINE void wnchl_update(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out, WNCHL_INDEX w_off)
{
    wnchl_update_rows(s->act, s->w + w_off, pre, n_in, n_out);
}

#else
/* HL, one layer: Δw_ij = ηA_ij p_i + ηB_ij q_j + ηC_ij p_i q_j + ηD_ij (the products
 * stored per synapse), from this step's activations; they act from the next step. */
WNCHL_INLINE void wnchl_update_rows(const WNCHL_ACT *WNCHL_RESTRICT a,
    WNCHL_REAL *WNCHL_RESTRICT w, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out,
    WNCHL_INDEX w_off)
{
    const WNCHL_INDEX post = pre + n_in;
    WNCHL_INDEX i, j;
    for (i = 0u; i < n_in; ++i) {
        const WNCHL_REAL p = WNCHL_LD(a[pre + i]);
        const WNCHL_INDEX base = w_off + i * n_out;
        const WNCHL_REAL *const ea = WNCHL_EA + base, *const eb = WNCHL_EB + base;
        const WNCHL_REAL *const ec = WNCHL_EC + base, *const ed = WNCHL_ED + base;
        WNCHL_REAL *const wi = w + base;
        for (j = 0u; j < n_out; ++j) {
            const WNCHL_REAL q = WNCHL_LD(a[post + j]);
            wi[j] += WNCHL_RD(ea, j) * p + WNCHL_RD(eb, j) * q + WNCHL_RD(ec, j) * (p * q)
                + WNCHL_RD(ed, j);
        }
    }
}

WNCHL_INLINE void wnchl_update(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out, WNCHL_INDEX w_off)
{
    wnchl_update_rows(s->act, s->w, pre, n_in, n_out, w_off);
}
#endif

#endif /* WNCHL_KERNEL_FLOAT_H */
