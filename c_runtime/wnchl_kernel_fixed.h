/*
 * wnchl C runtime: the control step of a plastic controller in integer fixed point.
 * Hand-written, part of the wnchl package (wnchl/c_runtime/wnchl_kernel_fixed.h). C99, no
 * malloc, no recursion, no VLA, no floating point except at the interface (float
 * observations in, float actions out). The Python twin is wnchl/fixedpoint/models.py:
 * both compute the same integers, so the actions are bit-identical on every target.
 * docs/export.md ("Fixed-point arithmetic") states every format, rounding and bound.
 *
 * A generated NAME.c holds the data (integer rule tables, the tanh table), defines the
 * configuration below, includes this header and writes NAME_step as one call per layer.
 *
 *   WNCHL_MODEL_HL, WNCHL_MODEL_NCHL or WNCHL_MODEL_WNCHL   defined (to 1): the model
 *   WNCHL_QBITS        7 (Q7 activations, int8 rules) or 15 (Q15, int16 rules)
 *   WNCHL_ACT          int8_t / int16_t: activations and rules
 *   WNCHL_WIDE         int16_t / int32_t: WNcHL post operands (one bit of headroom)
 *   WNCHL_DWIDE        int32_t / int64_t: WIDE x ACT products
 *   WNCHL_SUM          int32_t / int64_t (or a narrower type that provably holds every
 *                      layer sum, e.g. __int24 on AVR): WNcHL pre-synaptic sums
 *   WNCHL_WB           bits a post operand may use (wide bits - 2)
 *   WNCHL_ZFRAC        tanh input format F_z; WNCHL_ZMAX its saturation |z|
 *   WNCHL_INTERP       0: direct tanh table; k > 0: linear interpolation, knots 2^k apart
 *   WNCHL_TANH_T       the table (WNCHL_ACT, non-negative z), WNCHL_TANH_LAST its last index
 *   WNCHL_PHI_CAP      largest block exponent Φ
 *   WNCHL_F_ETA, WNCHL_F_A, WNCHL_F_B, WNCHL_F_C, WNCHL_F_D   rule exponents (NcHL, WNcHL)
 *   WNCHL_F_EA .. WNCHL_F_ED                                 HL: exponents of η·A .. η·D
 *   WNCHL_ETA(g), WNCHL_A, WNCHL_B, WNCHL_C, WNCHL_D, WNCHL_EA .. WNCHL_ED, WNCHL_W0
 *                      the integer tables (as in the float kernel; W0 in Q16)
 *   WNCHL_STATE, WNCHL_INDEX, WNCHL_INPUT_TANH, WNCHL_N_IN, WNCHL_N_OUT,
 *   WNCHL_N_NEURONS, WNCHL_N_SYNAPSES, WNCHL_MW, WNCHL_LG (= ceil(log2 M_w))
 *
 * Signed right shifts are arithmetic (floor) on every compiler wnchl targets; the
 * typedef below refuses to compile anywhere they are not.
 */
#ifndef WNCHL_KERNEL_FIXED_H
#define WNCHL_KERNEL_FIXED_H

#include <math.h>
#include <stdint.h>

#include "wnchl_math.h"

typedef char wnchl_arithmetic_shift_check[((-3 >> 1) == -2) ? 1 : -1];

#if defined(__GNUC__)
#define WNCHL_INLINE static inline __attribute__((always_inline))
#else
#define WNCHL_INLINE static inline
#endif

/* Integer constant tables: PROGMEM on AVR, read with pgm_read_*. */
#if defined(__AVR__)
#define WNCHL_ROM_I8(p) ((int8_t)pgm_read_byte(p))
#define WNCHL_ROM_I16(p) ((int16_t)pgm_read_word(p))
#define WNCHL_ROM_I32(p) ((int32_t)pgm_read_dword(p))
#else
#define WNCHL_ROM_I8(p) (*(p))
#define WNCHL_ROM_I16(p) (*(p))
#define WNCHL_ROM_I32(p) (*(p))
#endif

#if WNCHL_QBITS == 7
#define WNCHL_RD(t, i) WNCHL_ROM_I8(&(t)[i])
#define WNCHL_AMAX 127
#elif WNCHL_QBITS == 15
#define WNCHL_RD(t, i) WNCHL_ROM_I16(&(t)[i])
#define WNCHL_AMAX 32767
#else
#error "WNCHL_QBITS must be 7 or 15"
#endif

#define WNCHL_WEIGHT_FRAC 16 /* HL / NcHL weights: int32 in Q16 */
#define WNCHL_GUARD 8        /* their update is aligned to Q(16 + 8) before rounding */
#define WNCHL_WEIGHT_MAX INT32_MAX

/* ---- rounding: floor (shr) and round half up (rnd); s < 0 multiplies by 2^-s -------- */

static inline int32_t wnchl_shr32(int32_t v, int s)
{
    if (s >= 0) {
        return v >> (s > 31 ? 31 : s);
    }
    return v * ((int32_t)1 << -s);
}

static inline int32_t wnchl_rnd32(int32_t v, int s)
{
    if (s <= 0) {
        return wnchl_shr32(v, s);
    }
    if (s > 31) {
        return 0; /* |v| < 2^31 <= 2^(s-1): v / 2^s rounds to 0 */
    }
    return (int32_t)(((int64_t)v + ((int64_t)1 << (s - 1))) >> s);
}

static inline int64_t wnchl_shr64(int64_t v, int s)
{
    if (s >= 0) {
        return v >> (s > 62 ? 62 : s);
    }
    return v * ((int64_t)1 << -s);
}

static inline int64_t wnchl_rnd64(int64_t v, int s)
{
    if (s <= 0) {
        return wnchl_shr64(v, s);
    }
    if (s > 62) {
        return 0;
    }
    return (v + ((int64_t)1 << (s - 1))) >> s;
}

/* v / 2^s rounded half up, for a v known to lie well inside int32 (no widening). */
static inline int32_t wnchl_rnd32n(int32_t v, int s)
{
    return (s <= 0) ? wnchl_shr32(v, s) : (v + ((int32_t)1 << (s - 1))) >> s;
}

/* ---- tanh: an odd-symmetric table lookup (the table comes from wnchl.fixedpoint) ---- */

WNCHL_INLINE int32_t wnchl_tanh_u(int32_t z) /* z >= 0, format F_z -> Q(B) */
{
#if WNCHL_INTERP == 0
    return WNCHL_RD(WNCHL_TANH_T, z > WNCHL_TANH_LAST ? WNCHL_TANH_LAST : z);
#else
    const int32_t i = z >> WNCHL_INTERP;
    int32_t lo, hi, frac;
    if (i >= WNCHL_TANH_LAST) {
        return WNCHL_RD(WNCHL_TANH_T, WNCHL_TANH_LAST);
    }
    lo = WNCHL_RD(WNCHL_TANH_T, i);
    hi = WNCHL_RD(WNCHL_TANH_T, i + 1);
    frac = z & (((int32_t)1 << WNCHL_INTERP) - 1);
    return lo + wnchl_rnd32n((hi - lo) * frac, WNCHL_INTERP);
#endif
}

WNCHL_INLINE WNCHL_ACT wnchl_tanh_q(int32_t z) /* |z| <= WNCHL_ZMAX */
{
    return (WNCHL_ACT)(z < 0 ? -wnchl_tanh_u(-z) : wnchl_tanh_u(z));
}

#if defined(WNCHL_DWIDE_64)
#define WNCHL_RND_D(v, s) wnchl_rnd64((v), (s))
#else
#define WNCHL_RND_D(v, s) wnchl_rnd32n((v), (s)) /* |v| < 2^30: no overflow in v + 2^(s-1) */
#endif

/* 2z in format Φ -> z in format F_z (s = Φ + 1 - F_z), saturated to ±ZMAX. */
WNCHL_INLINE int32_t wnchl_to_z(WNCHL_DWIDE two_z, int s)
{
    WNCHL_DWIDE z;
    if (s < 0) {
        const WNCHL_DWIDE lim = (WNCHL_DWIDE)((WNCHL_ZMAX >> (-s > 30 ? 30 : -s)) + 1);
        z = two_z > lim ? lim : (two_z < -lim ? -lim : two_z);
        z = z * ((WNCHL_DWIDE)1 << -s);
    } else {
        z = WNCHL_RND_D(two_z, s);
    }
    return (int32_t)(z > WNCHL_ZMAX ? WNCHL_ZMAX : (z < -WNCHL_ZMAX ? -WNCHL_ZMAX : z));
}

/* ---- reset ------------------------------------------------------------------------ */

static void wnchl_init(WNCHL_STATE *s)
{
    WNCHL_INDEX i;
#if defined(WNCHL_MODEL_WNCHL)
    WNCHL_INDEX k;
    for (k = 0u; k < WNCHL_MW; ++k) {
        for (i = 0u; i < WNCHL_N_NEURONS; ++i) {
            s->window[k][i] = 0;
        }
    }
    s->head = 0u;
    s->filled = 0u;
#else
    for (i = 0u; i < WNCHL_N_SYNAPSES; ++i) {
#if defined(WNCHL_W0)
        s->w[i] = WNCHL_ROM_I32(&WNCHL_W0[i]);
#else
        s->w[i] = 0;
#endif
    }
#endif
    for (i = 0u; i < WNCHL_N_NEURONS; ++i) {
        s->act[i] = 0;
    }
}

/* ---- input and output ------------------------------------------------------------- */

/* Layer 0 from float observations (float32 operations, as wnchl.fixedpoint.formats.
 * observations): a non-finite value is used as 0 and counted; |v| is clamped (8 for
 * tanh, 1 for identity), scaled by 2^F_z or 2^B (exact), rounded half away from zero by
 * truncating |v|·2^k + 0.5, then mapped by the tanh table or clipped to ±(2^B - 1). */
WNCHL_INLINE int wnchl_input(WNCHL_STATE *s, const float *obs)
{
    WNCHL_INDEX i;
    int bad = 0;
    for (i = 0u; i < WNCHL_N_IN; ++i) {
        float v = obs[i];
        float m;
        int32_t q;
        if (isfinite(v) == 0) {
            ++bad;
            v = 0.0f;
        }
        m = fabsf(v);
#if WNCHL_INPUT_TANH
        m = m > 8.0f ? 8.0f : m;
        q = wnchl_tanh_u((int32_t)(m * (float)(1L << WNCHL_ZFRAC) + 0.5f));
#else
        m = m > 1.0f ? 1.0f : m;
        q = (int32_t)(m * (float)(1L << WNCHL_QBITS) + 0.5f);
        q = q > WNCHL_AMAX ? WNCHL_AMAX : q;
#endif
        s->act[i] = (WNCHL_ACT)(v < 0.0f ? -q : q);
    }
    return bad;
}

/* The actions: the last layer's activations as floats q / 2^B (exact). */
WNCHL_INLINE void wnchl_output(const WNCHL_STATE *s, float *act)
{
    WNCHL_INDEX j;
    for (j = 0u; j < WNCHL_N_OUT; ++j) {
        act[j] = (float)s->act[WNCHL_N_NEURONS - WNCHL_N_OUT + j] * (1.0f / (float)(1L << WNCHL_QBITS));
    }
}

/* ---- WNcHL: the low-rank identity in integers ------------------------------------- */

#if defined(WNCHL_MODEL_WNCHL)

#if defined(WNCHL_SUM_64)
typedef uint64_t wnchl_umag_t;
#else
typedef uint32_t wnchl_umag_t;
#endif

/* Number of bits of |v| (0 for 0). */
static int wnchl_bitlen(wnchl_umag_t u)
{
    int b = 0;
    while (u != 0u) {
        u >>= 1;
        ++b;
    }
    return b;
}

static inline wnchl_umag_t wnchl_mag(WNCHL_SUM v) /* |v|: sums never reach the type's minimum */
{
    return (wnchl_umag_t)(v < 0 ? -v : v);
}

/* Post operand: the layer sum v in the block format, floor-shifted by e (e < 0: exact). */
static inline WNCHL_WIDE wnchl_operand(WNCHL_SUM v, int e)
{
#if defined(WNCHL_SUM_64)
    return (WNCHL_WIDE)wnchl_shr64((int64_t)v, e);
#else
    return (WNCHL_WIDE)wnchl_shr32((int32_t)v, e);
#endif
}



/* Block exponent Φ of a layer (the largest format in which every post operand fits WB
 * bits) and the operands themselves: v = sum floor-shifted by f''_X - Φ. The sums come
 * as (t: activations x, s: x~ = rnd(η·x, B)) pairs per part A, 1, C_k, D. */
typedef struct {
    WNCHL_WIDE at, as, t1, s1, dt, ds, ct[WNCHL_MW], cs[WNCHL_MW];
    int sz; /* Φ + 1 - F_z: the shift of 2z to the tanh input */
} wnchl_operands_t;

WNCHL_INLINE void wnchl_block(wnchl_operands_t *o, WNCHL_SUM ta, WNCHL_SUM sa, WNCHL_SUM t1,
    WNCHL_SUM s1, WNCHL_SUM td, WNCHL_SUM sd, const WNCHL_SUM *tc, const WNCHL_SUM *sc)
{
    const int pa = WNCHL_F_A + WNCHL_F_ETA;
    const int p1 = WNCHL_F_ETA + WNCHL_F_B - WNCHL_LG;
    const int pc = 2 * WNCHL_F_C + WNCHL_F_ETA - WNCHL_LG;
    const int pd = 2 * WNCHL_F_D + WNCHL_F_ETA - WNCHL_LG;
    wnchl_umag_t orc = 0u;
    int phi = WNCHL_PHI_CAP, b;
    WNCHL_INDEX k;
    for (k = 0u; k < WNCHL_MW; ++k) {
        orc |= wnchl_mag(tc[k]) | wnchl_mag(sc[k]);
    }
    b = pa + WNCHL_WB - wnchl_bitlen(wnchl_mag(ta) | wnchl_mag(sa));
    phi = b < phi ? b : phi;
    b = p1 + WNCHL_WB - wnchl_bitlen(wnchl_mag(t1) | wnchl_mag(s1));
    phi = b < phi ? b : phi;
    b = pc + WNCHL_WB - wnchl_bitlen(orc);
    phi = b < phi ? b : phi;
    b = pd + WNCHL_WB - wnchl_bitlen(wnchl_mag(td) | wnchl_mag(sd));
    phi = b < phi ? b : phi;
    o->at = wnchl_operand(ta, pa - phi);
    o->as = wnchl_operand(sa, pa - phi);
    o->t1 = wnchl_operand(t1, p1 - phi);
    o->s1 = wnchl_operand(s1, p1 - phi);
    o->dt = wnchl_operand(td, pd - phi);
    o->ds = wnchl_operand(sd, pd - phi);
    for (k = 0u; k < WNCHL_MW; ++k) {
        o->ct[k] = wnchl_operand(tc[k], pc - phi);
        o->cs[k] = wnchl_operand(sc[k], pc - phi);
    }
    o->sz = phi + 1 - WNCHL_ZFRAC;
}

#if WNCHL_QBITS == 7
/* Q7, every target: only 8 x 8 -> 16-bit products (MULS / MULSU on AVR) and 16-bit
 * intermediates. A product of an int8 e and an int16 v = 256·vh + vl (vh signed, vl the
 * unsigned low byte) is formed from e·vh and e·vl by exact identities, e.g.
 * rnd(e·v, 7) = 2·e·vh + rnd(e·vl, 7): the same integers as the plain products of the
 * Python model (tests/test_fixedpoint.py checks them on every target). */

/* The two 8 x 8 -> 16-bit products, exact. On AVR, avr-gcc 5 turns many of these into
 * 16 x 16 multiplies (three MULs and a library call's worth of moves), so they are one
 * MULS / MULSU instruction there (r0:r1 hold the product; r1 is gcc's zero register). */
#if defined(__AVR__) && defined(__GNUC__) && !defined(WNCHL_NO_ASM)
WNCHL_INLINE int16_t wnchl_mss(int8_t a, int8_t b)
{
    int16_t r;
    __asm__("muls %1, %2\n\tmov %A0, r0\n\tmov %B0, r1\n\tclr r1" : "=r"(r) : "a"(a), "a"(b));
    return r;
}

WNCHL_INLINE int16_t wnchl_msu(int8_t a, uint8_t b)
{
    int16_t r;
    __asm__("mulsu %1, %2\n\tmov %A0, r0\n\tmov %B0, r1\n\tclr r1" : "=r"(r) : "a"(a), "a"(b));
    return r;
}
#else
WNCHL_INLINE int16_t wnchl_mss(int8_t a, int8_t b) { return (int16_t)(a * b); }

WNCHL_INLINE int16_t wnchl_msu(int8_t a, uint8_t b) { return (int16_t)(a * b); }
#endif

#define WNCHL_HI(v) ((int8_t)((v) >> 8))      /* v = 256·hi + lo, hi signed */
#define WNCHL_LO(v) ((uint8_t)((v) & 0xFF))   /* lo: the unsigned low byte */

/* rnd(e·v, 7) for |v| <= 2^14 (|result| <= 16256). */
WNCHL_INLINE int16_t wnchl_r7(int8_t e, int16_t v)
{
    return (int16_t)(2 * wnchl_mss(e, WNCHL_HI(v)) + ((wnchl_msu(e, WNCHL_LO(v)) + 64) >> 7));
}

/* rnd(256·x + y, s) for s >= 7, exact: s = 7: 2x + rnd(y, 7); s >= 8: (x + rnd(y, 8) ...)
 * = floor((x + floor((y + 2^(s-1)) / 256)) / 2^(s-8)). */
WNCHL_INLINE int16_t wnchl_rxy(WNCHL_SUM x, WNCHL_SUM y, int s)
{
    if (s == 7) {
        return (int16_t)(2 * x + ((y + 64) >> 7));
    }
    return (int16_t)((x + ((y + ((WNCHL_SUM)1 << (s - 1))) >> 8)) >> (s - 8));
}

/* One post-synaptic neuron (rules η, b, c, d; window values q_k = qcol[k·N]):
 *   g_X = v_X,s + rnd(η·v_X,t, 7)  (X = A, 1, C_k, D),
 *   2z = g_A + b·rnd(Q·g_1, 7 + L) + c·rnd(Σ_k q_k·g_C,k, 7 + L) + d·rnd(K·g_D, L),
 * returned in format Φ. Each g and u fits int16; the products are split into bytes. */
static int32_t wnchl_post7(const wnchl_operands_t *o, const int8_t *qcol, int8_t eta,
    int8_t b, int8_t c, int8_t d, int8_t kfill)
{
    const int16_t g1 = (int16_t)(o->s1 + wnchl_r7(eta, o->t1));
    const int16_t gd = (int16_t)(o->ds + wnchl_r7(eta, o->dt));
    WNCHL_SUM x1 = 0, y1 = 0, xc = 0, yc = 0, hi, lo;
    int16_t u1, uc, ud;
    WNCHL_INDEX k;
    for (k = 0u; k < WNCHL_MW; ++k) {
        const int8_t q = qcol[k * WNCHL_N_NEURONS];
        const int16_t gc = (int16_t)(o->cs[k] + wnchl_r7(eta, o->ct[k]));
        x1 += wnchl_mss(q, WNCHL_HI(g1));
        y1 += wnchl_msu(q, WNCHL_LO(g1));
        xc += wnchl_mss(q, WNCHL_HI(gc));
        yc += wnchl_msu(q, WNCHL_LO(gc));
    }
    u1 = wnchl_rxy(x1, y1, 7 + WNCHL_LG);
    uc = wnchl_rxy(xc, yc, 7 + WNCHL_LG);
    {   /* rnd(K·g_D, L) = rnd(256·K·gdh + K·gdl, L), K <= M_w <= 2^L */
        const WNCHL_SUM xk = wnchl_mss(kfill, WNCHL_HI(gd));
        const WNCHL_SUM yk = wnchl_msu(kfill, WNCHL_LO(gd));
#if WNCHL_LG == 0
        ud = (int16_t)(xk * 256 + yk);
#else
        ud = (int16_t)(xk * (1 << (8 - WNCHL_LG)) + ((yk + (1 << (WNCHL_LG - 1))) >> WNCHL_LG));
#endif
    }
    hi = (WNCHL_SUM)wnchl_mss(b, WNCHL_HI(u1)) + wnchl_mss(c, WNCHL_HI(uc))
        + wnchl_mss(d, WNCHL_HI(ud));
    lo = (WNCHL_SUM)wnchl_msu(b, WNCHL_LO(u1)) + wnchl_msu(c, WNCHL_LO(uc))
        + wnchl_msu(d, WNCHL_LO(ud));
    return (int32_t)(int16_t)(o->as + wnchl_r7(eta, o->at)) + (int32_t)hi * 256 + (int32_t)lo;
}

/* One layer, pre neurons [pre, pre + n_in) -> post neurons [pre + n_in, ...).
 * Pass 1 (pre-synaptic): exact sums of the activations x and of x~ = rnd(η·x, 7):
 *   T1 = Σx, TD = ΣD·x, TA = ΣA·Σ_k m_k, TC_k = ΣC·m_k  with m_k = rnd(x·p_k, 7),
 *   and S1, SD, SA, SC_k the same with x~ (p_k: window slot k, zeros when empty);
 *   one loop for T1 / TD, then one per window slot (4 sums each: few registers).
 * Block exponent Φ, operands v (wnchl_block).
 * Pass 2 (post-synaptic), per neuron with rules η, b, c, d and window values q_k:
 *   g_X = v_X,s + rnd(η·v_X,t, 7)  (X = A, 1, C_k, D),
 *   2z = g_A + b·rnd(Q·g_1, 7 + L) + c·rnd(Σ_k q_k·g_C,k, 7 + L) + d·rnd(K·g_D, L). */
WNCHL_INLINE void wnchl_forward(WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in,
    WNCHL_INDEX n_out)
{
    int8_t *const a = s->act;
    const WNCHL_INDEX post = pre + n_in;
    const int8_t kfill = (int8_t)s->filled; /* <= M_w <= 127 (codegen refuses more for Q7) */
    WNCHL_SUM t1 = 0, s1 = 0, td = 0, sd = 0, ta = 0, sa = 0;
    WNCHL_SUM tc[WNCHL_MW], sc[WNCHL_MW];
    wnchl_operands_t o;
    WNCHL_INDEX i, j, k;
    for (i = 0u; i < n_in; ++i) {
        const WNCHL_INDEX g = pre + i;
        const int8_t x = a[g];
        const int8_t xt = (int8_t)((wnchl_mss((int8_t)WNCHL_ETA(g), x) + 64) >> 7);
        const int8_t d = WNCHL_RD(WNCHL_D, g);
        t1 += x;
        s1 += xt;
        td += wnchl_mss(d, x);
        sd += wnchl_mss(d, xt);
    }
    for (k = 0u; k < WNCHL_MW; ++k) {
        const int8_t *const p = s->window[k] + pre;
        WNCHL_SUM tck = 0, sck = 0;
        for (i = 0u; i < n_in; ++i) {
            const WNCHL_INDEX g = pre + i;
            const int8_t x = a[g];
            const int8_t xt = (int8_t)((wnchl_mss((int8_t)WNCHL_ETA(g), x) + 64) >> 7);
            const int8_t m = (int8_t)((wnchl_mss(x, p[i]) + 64) >> 7);
            const int8_t mt = (int8_t)((wnchl_mss(xt, p[i]) + 64) >> 7);
            const int8_t aa = WNCHL_RD(WNCHL_A, g), cc = WNCHL_RD(WNCHL_C, g);
            ta += wnchl_mss(aa, m);
            sa += wnchl_mss(aa, mt);
            tck += wnchl_mss(cc, m);
            sck += wnchl_mss(cc, mt);
        }
        tc[k] = tck;
        sc[k] = sck;
    }
    wnchl_block(&o, ta, sa, t1, s1, td, sd, tc, sc);
    for (j = 0u; j < n_out; ++j) {
        const WNCHL_INDEX h = post + j;
        const int32_t two_z = wnchl_post7(&o, &s->window[0][h], (int8_t)WNCHL_ETA(h),
            WNCHL_RD(WNCHL_B, h - WNCHL_N_IN), WNCHL_RD(WNCHL_C, h), WNCHL_RD(WNCHL_D, h), kfill);
        a[h] = wnchl_tanh_q(wnchl_to_z(two_z, o.sz));
    }
}

#else
/* Q15: products of two Q15 values are 30-bit, so the sums are int64 and the post
 * operands int32; the same formulas as the Q7 path, with plain wide products. */
WNCHL_INLINE void wnchl_forward(WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in,
    WNCHL_INDEX n_out)
{
    int16_t *const a = s->act;
    const WNCHL_INDEX post = pre + n_in;
    const int64_t kfill = (int64_t)s->filled;
    WNCHL_SUM t1 = 0, s1 = 0, td = 0, sd = 0, ta = 0, sa = 0;
    WNCHL_SUM tc[WNCHL_MW], sc[WNCHL_MW];
    wnchl_operands_t o;
    WNCHL_INDEX i, j, k;
    for (k = 0u; k < WNCHL_MW; ++k) {
        tc[k] = 0;
        sc[k] = 0;
    }
    for (i = 0u; i < n_in; ++i) {
        const WNCHL_INDEX g = pre + i;
        const int32_t x = a[g];
        const int32_t xt = wnchl_rnd32n((int32_t)WNCHL_ETA(g) * x, 15);
        const int32_t d = WNCHL_RD(WNCHL_D, g), aa = WNCHL_RD(WNCHL_A, g);
        const int32_t cc = WNCHL_RD(WNCHL_C, g);
        t1 += x;
        s1 += xt;
        td += d * x;
        sd += d * xt;
        for (k = 0u; k < WNCHL_MW; ++k) {
            const int32_t p = s->window[k][g];
            const int32_t m = wnchl_rnd32n(x * p, 15);
            const int32_t mt = wnchl_rnd32n(xt * p, 15);
            ta += aa * m;
            sa += aa * mt;
            tc[k] += cc * m;
            sc[k] += cc * mt;
        }
    }
    wnchl_block(&o, ta, sa, t1, s1, td, sd, tc, sc);
    for (j = 0u; j < n_out; ++j) {
        const WNCHL_INDEX h = post + j;
        const int64_t eta = WNCHL_ETA(h);
        const int64_t ga = o.as + wnchl_rnd64(eta * o.at, 15);
        const int64_t g1 = o.s1 + wnchl_rnd64(eta * o.t1, 15);
        const int64_t gd = o.ds + wnchl_rnd64(eta * o.dt, 15);
        int64_t qsum = 0, qgc = 0, two_z;
        for (k = 0u; k < WNCHL_MW; ++k) {
            const int64_t q = s->window[k][h];
            qsum += q;
            qgc += q * (o.cs[k] + wnchl_rnd64(eta * o.ct[k], 15));
        }
        two_z = ga
            + (int64_t)WNCHL_RD(WNCHL_B, h - WNCHL_N_IN) * wnchl_rnd64(qsum * g1, 15 + WNCHL_LG)
            + (int64_t)WNCHL_RD(WNCHL_C, h) * wnchl_rnd64(qgc, 15 + WNCHL_LG)
            + (int64_t)WNCHL_RD(WNCHL_D, h) * wnchl_rnd64(kfill * gd, WNCHL_LG);
        a[h] = wnchl_tanh_q(wnchl_to_z(two_z, o.sz));
    }
}
#endif

/* This step's activations enter the window, replacing the oldest slot. */
WNCHL_INLINE void wnchl_push_window(WNCHL_STATE *s)
{
    const WNCHL_ACT *const a = s->act;
    WNCHL_INDEX i;
    for (i = 0u; i < WNCHL_N_NEURONS; ++i) {
        s->window[s->head][i] = a[i];
    }
    s->head = (uint16_t)((s->head + 1u == WNCHL_MW) ? 0u : s->head + 1u);
    if (s->filled < WNCHL_MW) {
        ++s->filled;
    }
}

#else /* HL / NcHL: int32 weights in Q16 */

/* a_post = tanh(a_pre W): exact int64 sums, one rounding to F_z. */
WNCHL_INLINE void wnchl_forward(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out, WNCHL_INDEX w_off)
{
    const WNCHL_ACT *const x = s->act + pre;
    WNCHL_ACT *const y = s->act + pre + n_in;
    WNCHL_INDEX i, j;
    for (j = 0u; j < n_out; ++j) {
        const int32_t *const w = s->w + w_off + j;
        int64_t z = 0;
        for (i = 0u; i < n_in; ++i) {
            z += (int64_t)x[i] * w[i * n_out];
        }
        {
            const int sh = WNCHL_QBITS + WNCHL_WEIGHT_FRAC - WNCHL_ZFRAC;
            const int64_t zmax = WNCHL_ZMAX;
            int64_t zt = wnchl_rnd64(z, sh);
            zt = zt > zmax ? zmax : (zt < -zmax ? -zmax : zt);
            y[j] = wnchl_tanh_q((int32_t)zt);
        }
    }
}

static inline int32_t wnchl_sat_w(int64_t v)
{
    return (int32_t)(v > WNCHL_WEIGHT_MAX ? WNCHL_WEIGHT_MAX
                                          : (v < -WNCHL_WEIGHT_MAX ? -WNCHL_WEIGHT_MAX : v));
}

#if defined(WNCHL_MODEL_NCHL)
/* Δw_ij = ½(η_i + η_j)(A_i p + B_j q + C_i C_j p q + D_i D_j): every term aligned to
 * Q(G), G = 16 + 8, then one rounding to Q16; the weight saturates at ±(2^31 - 1). */
WNCHL_INLINE void wnchl_update(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out, WNCHL_INDEX w_off)
{
    const WNCHL_ACT *const a = s->act;
    const WNCHL_INDEX post = pre + n_in;
    const int gq = WNCHL_WEIGHT_FRAC + WNCHL_GUARD;
    WNCHL_INDEX i, j;
    for (i = 0u; i < n_in; ++i) {
        const WNCHL_INDEX g = pre + i;
        const int32_t p = a[g];
        const int64_t ap = wnchl_rnd64((int64_t)WNCHL_RD(WNCHL_A, g) * p, WNCHL_F_A + WNCHL_QBITS - gq);
        const int32_t cp = wnchl_rnd32n(WNCHL_RD(WNCHL_C, g) * p, WNCHL_QBITS);
        const int32_t ei = WNCHL_ETA(g);
        const int32_t di = WNCHL_RD(WNCHL_D, g);
        int32_t *const w = s->w + w_off + i * n_out;
        for (j = 0u; j < n_out; ++j) {
            const WNCHL_INDEX h = post + j;
            const int32_t q = a[h];
            const int64_t bq = wnchl_rnd64(
                (int64_t)WNCHL_RD(WNCHL_B, h - WNCHL_N_IN) * q, WNCHL_F_B + WNCHL_QBITS - gq);
            const int32_t cq = wnchl_rnd32n(WNCHL_RD(WNCHL_C, h) * q, WNCHL_QBITS);
            const int64_t inner = ap + bq
                + wnchl_rnd64((int64_t)cp * cq, 2 * WNCHL_F_C - gq)
                + wnchl_rnd64((int64_t)di * WNCHL_RD(WNCHL_D, h), 2 * WNCHL_F_D - gq);
            const int64_t dw = wnchl_rnd64(
                (int64_t)(ei + WNCHL_ETA(h)) * inner, WNCHL_F_ETA + gq + 1 - WNCHL_WEIGHT_FRAC);
            w[j] = wnchl_sat_w((int64_t)w[j] + dw);
        }
    }
}

#else
/* HL: Δw = ηA p + ηB q + ηC rnd(p q, B) + ηD, terms aligned to Q(16 + 8), one rounding. */
WNCHL_INLINE void wnchl_update(
    WNCHL_STATE *s, WNCHL_INDEX pre, WNCHL_INDEX n_in, WNCHL_INDEX n_out, WNCHL_INDEX w_off)
{
    const WNCHL_ACT *const a = s->act;
    const WNCHL_INDEX post = pre + n_in;
    const int gq = WNCHL_WEIGHT_FRAC + WNCHL_GUARD;
    WNCHL_INDEX i, j;
    for (i = 0u; i < n_in; ++i) {
        const int32_t p = a[pre + i];
        const WNCHL_INDEX base = w_off + i * n_out;
        int32_t *const w = s->w + base;
        for (j = 0u; j < n_out; ++j) {
            const int32_t q = a[post + j];
            const int64_t acc
                = wnchl_rnd64((int64_t)WNCHL_RD(WNCHL_EA, base + j) * p, WNCHL_F_EA + WNCHL_QBITS - gq)
                + wnchl_rnd64((int64_t)WNCHL_RD(WNCHL_EB, base + j) * q, WNCHL_F_EB + WNCHL_QBITS - gq)
                + wnchl_rnd64((int64_t)WNCHL_RD(WNCHL_EC, base + j) * wnchl_rnd32n(p * q, WNCHL_QBITS),
                    WNCHL_F_EC + WNCHL_QBITS - gq)
                + wnchl_rnd64((int64_t)WNCHL_RD(WNCHL_ED, base + j), WNCHL_F_ED - gq);
            w[j] = wnchl_sat_w((int64_t)w[j] + wnchl_rnd64(acc, WNCHL_GUARD));
        }
    }
}
#endif

#endif /* model */

#endif /* WNCHL_KERNEL_FIXED_H */
