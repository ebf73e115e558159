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

/* Low-rank identity (docs/models.md): O(M_w (n_in + n_out)) work, no weight is ever
 * formed. sum[0..3] = S_1, T_1, S_D, T_D; sum[4+4k..7+4k] = S_A^k, T_A^k, S_C^k, T_C^k.
 * Slots not yet filled hold zeros and add nothing, except to the D term, which counts
 * K = kr: so every loop runs over all M_w slots with a constant bound (unrolled). */
WNCHL_INLINE void wnchl_forward(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out)
{
    const WNCHL_REAL kr = wnchl_window_count(s);
    WNCHL_ACT *const a = s->act;
    const WNCHL_INDEX post = pre + n_in;
    WNCHL_REAL sum[4u * WNCHL_MW + 4u];
    WNCHL_INDEX i, j, k;
    for (k = 0u; k < 4u * WNCHL_MW + 4u; ++k) {
        sum[k] = WNCHL_R(0.0);
    }
    for (i = 0u; i < n_in; ++i) {
        const WNCHL_INDEX g = pre + i;
        const WNCHL_REAL x = WNCHL_LD(a[g]);
        const WNCHL_REAL e = WNCHL_ETA(g);
        const WNCHL_REAL ai = WNCHL_RD(WNCHL_A, g);
        const WNCHL_REAL ci = WNCHL_RD(WNCHL_C, g);
        const WNCHL_REAL dx = WNCHL_RD(WNCHL_D, g) * x;
        sum[0] += e * x;
        sum[1] += x;
        sum[2] += e * dx;
        sum[3] += dx;
        for (k = 0u; k < WNCHL_MW; ++k) {
            const WNCHL_REAL px = WNCHL_LD(s->window[k][g]) * x;
            const WNCHL_REAL apx = ai * px;
            const WNCHL_REAL cpx = ci * px;
            sum[4u + 4u * k] += e * apx;
            sum[5u + 4u * k] += apx;
            sum[6u + 4u * k] += e * cpx;
            sum[7u + 4u * k] += cpx;
        }
    }
    for (j = 0u; j < n_out; ++j) {
        const WNCHL_INDEX h = post + j;
        const WNCHL_REAL e = WNCHL_ETA(h);
        const WNCHL_REAL ch = WNCHL_RD(WNCHL_C, h);
        WNCHL_REAL z = kr * WNCHL_RD(WNCHL_D, h) * (sum[2] + e * sum[3]);
        WNCHL_REAL qsum = WNCHL_R(0.0);
        for (k = 0u; k < WNCHL_MW; ++k) {
            const WNCHL_REAL q = WNCHL_LD(s->window[k][h]);
            z += sum[4u + 4u * k] + e * sum[5u + 4u * k]
                + ch * q * (sum[6u + 4u * k] + e * sum[7u + 4u * k]);
            qsum += q;
        }
        z += WNCHL_RD(WNCHL_B, h - WNCHL_N_IN) * qsum * (sum[0] + e * sum[1]);
        /* a[h] is not read again in this layer (the pre sums are complete), so the new
         * activation is stored, and rounded for Q7 / Q15, at once. */
        a[h] = WNCHL_ST(WNCHL_TANH(WNCHL_R(0.5) * z));
    }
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
/* HL / NcHL: a_post = tanh(a_pre W), row by row of W (contiguous reads). */
WNCHL_INLINE void wnchl_forward(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out, WNCHL_INDEX w_off)
{
    const WNCHL_ACT *const x = s->act + pre;
    WNCHL_ACT *const y = s->act + pre + n_in;
    WNCHL_INDEX i, j;
    for (j = 0u; j < n_out; ++j) {
        y[j] = WNCHL_R(0.0);
    }
    for (i = 0u; i < n_in; ++i) {
        const WNCHL_REAL xi = x[i];
        const WNCHL_REAL *const w = s->w + w_off + i * n_out;
        for (j = 0u; j < n_out; ++j) {
            y[j] += xi * w[j];
        }
    }
    for (j = 0u; j < n_out; ++j) {
        y[j] = WNCHL_TANH(y[j]);
    }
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
 * η_ij = (η_i + η_j) / 2, from this step's activations; they act from the next step. */
WNCHL_INLINE void wnchl_update(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out, WNCHL_INDEX w_off)
{
    const WNCHL_ACT *const a = s->act;
    const WNCHL_INDEX post = pre + n_in;
    WNCHL_INDEX i, j;
    for (i = 0u; i < n_in; ++i) {
        const WNCHL_INDEX g = pre + i;
        const WNCHL_REAL p = WNCHL_LD(a[g]);
        const WNCHL_REAL ei = WNCHL_ETA(g);
        const WNCHL_REAL ap = WNCHL_RD(WNCHL_A, g) * p;
        const WNCHL_REAL cp = WNCHL_RD(WNCHL_C, g) * p;
        const WNCHL_REAL di = WNCHL_RD(WNCHL_D, g);
        WNCHL_REAL *const w = s->w + w_off + i * n_out;
        for (j = 0u; j < n_out; ++j) {
            const WNCHL_INDEX h = post + j;
            const WNCHL_REAL q = WNCHL_LD(a[h]);
            w[j] += WNCHL_R(0.5) * (ei + WNCHL_ETA(h))
                * (ap + WNCHL_RD(WNCHL_B, h - WNCHL_N_IN) * q
                    + cp * WNCHL_RD(WNCHL_C, h) * q + di * WNCHL_RD(WNCHL_D, h));
        }
    }
}

#else
/* HL, one layer: Δw_ij = ηA_ij p_i + ηB_ij q_j + ηC_ij p_i q_j + ηD_ij (the products
 * stored per synapse), from this step's activations; they act from the next step. */
WNCHL_INLINE void wnchl_update(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out, WNCHL_INDEX w_off)
{
    const WNCHL_ACT *const a = s->act;
    const WNCHL_INDEX post = pre + n_in;
    WNCHL_INDEX i, j;
    for (i = 0u; i < n_in; ++i) {
        const WNCHL_REAL p = WNCHL_LD(a[pre + i]);
        const WNCHL_INDEX base = w_off + i * n_out;
        const WNCHL_REAL *const ea = WNCHL_EA + base, *const eb = WNCHL_EB + base;
        const WNCHL_REAL *const ec = WNCHL_EC + base, *const ed = WNCHL_ED + base;
        WNCHL_REAL *const w = s->w + base;
        for (j = 0u; j < n_out; ++j) {
            const WNCHL_REAL q = WNCHL_LD(a[post + j]);
            w[j] += WNCHL_RD(ea, j) * p + WNCHL_RD(eb, j) * q + WNCHL_RD(ec, j) * (p * q)
                + WNCHL_RD(ed, j);
        }
    }
}
#endif

#endif /* WNCHL_KERNEL_FLOAT_H */
