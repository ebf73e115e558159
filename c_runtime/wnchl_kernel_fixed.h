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

#include <stdint.h>
#include <string.h>

#include "wnchl_math.h"

typedef char wnchl_arithmetic_shift_check[((-3 >> 1) == -2) ? 1 : -1];
typedef char wnchl_float32_check[(sizeof(float) == 4) ? 1 : -1]; /* IEEE binary32 I/O */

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

/* floor(|v|·2^frac + 1/2) for a float32 v with |v| <= the clamp (bits of the clamp: 8.0f
 * or 1.0f), computed exactly from v's bits: no floating point on chips without an FPU.
 * Sets *nonfinite for NaN / ±inf (then 0). */
WNCHL_INLINE int32_t wnchl_obs_q(float v, int frac, uint32_t clamp_bits, int32_t clamp_q,
    int *nonfinite)
{
    uint32_t u, mag;
    int32_t q;
    int e;
    memcpy(&u, &v, sizeof u);
    mag = u & 0x7FFFFFFFul;
    e = (int)(mag >> 23);
    if (e == 0xFF) {
        *nonfinite = 1;
        return 0;
    }
    *nonfinite = 0;
    if (mag > clamp_bits) {
        q = clamp_q;
    } else if (e == 0) {
        q = 0; /* zero or denormal: |v|·2^frac < 1/2 */
    } else {
        uint32_t m = (mag & 0x7FFFFFul) | 0x800000ul; /* |v| = m·2^(e - 150) */
        int k = e - 150 + frac;
        if (k >= 0) {
            q = (int32_t)(m << k); /* |v| <= the clamp: at most 2^19 */
        } else if (k < -24) {
            q = 0;
        } else {
            /* floor(m / 2^-k + 1/2) = (floor(m / 2^(-k-1)) + 1) >> 1, whole bytes first */
            k = -k - 1;
            while (k >= 8) {
                m >>= 8;
                k -= 8;
            }
            q = (int32_t)(((m >> k) + 1u) >> 1);
        }
    }
    return (u >> 31) != 0u ? -q : q;
}

/* Layer 0 from float observations, exactly as wnchl.fixedpoint.formats.observations: a
 * non-finite value is used as 0 and counted; |v| is clamped (8 for tanh, 1 for identity)
 * and rounded, q = floor(|v|·2^k + 1/2), then mapped by the tanh table or clipped to
 * ±(2^B - 1), with v's sign. */
WNCHL_INLINE int wnchl_input(WNCHL_STATE *s, const float *obs)
{
    WNCHL_INDEX i;
    int bad = 0;
    for (i = 0u; i < WNCHL_N_IN; ++i) {
        int nf;
#if WNCHL_INPUT_TANH
        const int32_t z = wnchl_obs_q(obs[i], WNCHL_ZFRAC, 0x41000000ul /* 8.0f */,
            (int32_t)8 << WNCHL_ZFRAC, &nf);
        s->act[i] = (WNCHL_ACT)(z < 0 ? -wnchl_tanh_u(-z) : wnchl_tanh_u(z));
#else
        int32_t q = wnchl_obs_q(obs[i], WNCHL_QBITS, 0x3F800000ul /* 1.0f */,
            (int32_t)1 << WNCHL_QBITS, &nf);
        q = q > WNCHL_AMAX ? WNCHL_AMAX : (q < -WNCHL_AMAX ? -WNCHL_AMAX : q);
        s->act[i] = (WNCHL_ACT)q;
#endif
        bad += nf;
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

/* The four rule bytes of a neuron's record (a 4-byte PROGMEM read on AVR). */
typedef struct {
    int8_t r[4];
} wnchl_rec_t;

WNCHL_INLINE wnchl_rec_t wnchl_rec(const int8_t *p)
{
    wnchl_rec_t v;
#if defined(__AVR__)
    const uint32_t w = pgm_read_dword(p); /* little-endian: byte 0 first */
    v.r[0] = (int8_t)(uint8_t)w;
    v.r[1] = (int8_t)(uint8_t)(w >> 8);
    v.r[2] = (int8_t)(uint8_t)(w >> 16);
    v.r[3] = (int8_t)(uint8_t)(w >> 24);
#else
    v.r[0] = p[0];
    v.r[1] = p[1];
    v.r[2] = p[2];
    v.r[3] = p[3];
#endif
    return v;
}

/* One post-synaptic neuron (record {η, b, c, d}; window values q_k = qcol[k·N]):
 *   g_X = v_X,s + rnd(η·v_X,t, 7)  (X = A, 1, C_k, D),
 *   2z = g_A + b·rnd(Q·g_1, 7 + L) + c·rnd(Σ_k q_k·g_C,k, 7 + L) + d·rnd(K·g_D, L),
 * returned in format Φ. Each g and u fits int16; the products are split into bytes. */
static int32_t wnchl_post7(
    const wnchl_operands_t *o, const int8_t *qcol, const int8_t *rec, int8_t kfill)
{
    const wnchl_rec_t rr = wnchl_rec(rec);
    const int8_t eta = rr.r[0], b = rr.r[1], c = rr.r[2], d = rr.r[3];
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

/* rnd(v, 7) of a 16-bit product (|v| <= 127·127: no overflow in v + 64). */
#define WNCHL_R7(v) ((int8_t)(((v) + 64) >> 7))

/* T1, S1, TD, SD over n pre neurons: activations x, records {η, A, C, D}. */
static __attribute__((unused)) void wnchl_pass0(
    const int8_t *x, const int8_t *rec, WNCHL_INDEX n, WNCHL_SUM *out)
{
    WNCHL_SUM t1 = 0, s1 = 0, td = 0, sd = 0;
    for (; n != 0u; --n) {
        const wnchl_rec_t r = wnchl_rec(rec);
        const int8_t xi = *x++;
        const int8_t xt = WNCHL_R7(wnchl_mss(r.r[0], xi));
        rec += 4;
        t1 += xi;
        s1 += xt;
        td += wnchl_mss(r.r[3], xi);
        sd += wnchl_mss(r.r[3], xt);
    }
    out[0] = t1;
    out[1] = s1;
    out[2] = td;
    out[3] = sd;
}

/* One window slot p over n pre neurons: ΣA·m, ΣA·m~, ΣC·m, ΣC·m~ with m = rnd(x·p, 7),
 * m~ = rnd(x~·p, 7): the loop streams the slot, the activations and the records once. */
static __attribute__((unused)) void wnchl_pass_slot(
    const int8_t *x, const int8_t *p, const int8_t *rec, WNCHL_INDEX n, WNCHL_SUM *out)
{
    WNCHL_SUM ta = 0, sa = 0, tc = 0, sc = 0;
    for (; n != 0u; --n) {
        const wnchl_rec_t r = wnchl_rec(rec);
        const int8_t xi = *x++;
        const int8_t pk = *p++;
        const int8_t xt = WNCHL_R7(wnchl_mss(r.r[0], xi));
        const int8_t m = WNCHL_R7(wnchl_mss(xi, pk));
        const int8_t mt = WNCHL_R7(wnchl_mss(xt, pk));
        rec += 4;
        ta += wnchl_mss(r.r[1], m);
        sa += wnchl_mss(r.r[1], mt);
        tc += wnchl_mss(r.r[2], m);
        sc += wnchl_mss(r.r[2], mt);
    }
    out[0] = ta;
    out[1] = sa;
    out[2] = tc;
    out[3] = sc;
}

#if defined(__AVR__) && defined(__GNUC__) && !defined(WNCHL_NO_ASM) && defined(WNCHL_SUM24)
/* The two pre-synaptic passes in AVR assembly (avr-gcc calling convention: arguments in
 * r24:25, r22:23, r20:21, r18:19, r16:17; r2-r17 and r28:29 saved; r1 zero on return).
 * They compute exactly the C loops above (the same integer operations; the 24-bit sums
 * cannot overflow, WNCHL_SUM24 says so), but in 52 / 77 cycles per neuron instead of
 * avr-gcc 5's ~120 / ~170, whose register allocation spills every loop. The Python
 * model and the C versions are checked against this code on simavr (tests). */
/* Each routine is file-scope assembly behind a C prototype (a naked C function has no
 * -fstack-usage figure, which -Werror refuses). Its symbol stays local to this object
 * (no .global), so two controllers can share a firmware; its frame (<= 20 B: 18 saved
 * registers and the return address) is inside the target's libcall_stack margin. */
#define WNCHL_ASM_BEGIN(f)                                                                \
    ".pushsection .text." #f ",\"ax\",@progbits\n\t.type " #f ", @function\n" #f ":\n\t"
#define WNCHL_ASM_END(f) ".size " #f ", .-" #f "\n\t.popsection\n\t"
#define WNCHL_ASM_R7(dst)                                                                 \
    "movw r24, r0\n\t"                                                                    \
    "subi r24, 0xC0\n\t"                                                                  \
    "sbci r25, 0xFF\n\t"                                                                  \
    "lsl r24\n\t"                                                                         \
    "rol r25\n\t"                                                                         \
    "mov " dst ", r25\n\t"
/* acc (3 bytes a0 a1 a2) += the signed 16-bit product in r1:r0 */
#define WNCHL_ASM_MAC(a0, a1, a2)                                                         \
    "add " a0 ", r0\n\t"                                                                  \
    "adc " a1 ", r1\n\t"                                                                  \
    "clr r0\n\t"                                                                          \
    "adc " a2 ", r0\n\t"                                                                  \
    "sbrc r1, 7\n\t"                                                                      \
    "dec " a2 "\n\t"
/* acc += a sign-extended byte */
#define WNCHL_ASM_ADD8(a0, a1, a2, v)                                                     \
    "mov r0, " v "\n\t"                                                                   \
    "lsl r0\n\t"                                                                          \
    "sbc r0, r0\n\t"                                                                      \
    "add " a0 ", " v "\n\t"                                                               \
    "adc " a1 ", r0\n\t"                                                                  \
    "adc " a2 ", r0\n\t"
/* r16:17 (the out pointer, an argument) are pushed last, so they come back first. */
#define WNCHL_ASM_PROLOGUE                                                                \
    "push r28\n\tpush r29\n\tpush r2\n\tpush r3\n\tpush r4\n\tpush r5\n\tpush r6\n\t"     \
    "push r7\n\tpush r8\n\tpush r9\n\tpush r10\n\tpush r11\n\tpush r12\n\tpush r13\n\t"   \
    "push r14\n\tpush r15\n\tpush r16\n\tpush r17\n\t"                                    \
    "clr r2\n\tclr r3\n\tclr r4\n\tclr r5\n\tclr r6\n\tclr r7\n\t"                        \
    "clr r8\n\tclr r9\n\tclr r10\n\tclr r11\n\tclr r12\n\tclr r13\n\t"
#define WNCHL_ASM_EPILOGUE                                                                \
    "pop r17\n\tpop r16\n\t"                                                               \
    "movw r30, r16\n\t"                                                                   \
    "st Z+, r2\n\tst Z+, r3\n\tst Z+, r4\n\tst Z+, r5\n\tst Z+, r6\n\tst Z+, r7\n\t"      \
    "st Z+, r8\n\tst Z+, r9\n\tst Z+, r10\n\tst Z+, r11\n\tst Z+, r12\n\tst Z+, r13\n\t"  \
    "pop r15\n\tpop r14\n\tpop r13\n\tpop r12\n\tpop r11\n\tpop r10\n\tpop r9\n\t"       \
    "pop r8\n\tpop r7\n\tpop r6\n\tpop r5\n\tpop r4\n\tpop r3\n\tpop r2\n\t"           \
    "pop r29\n\tpop r28\n\t"                                                               \
    "clr r1\n\t"                                                                          \
    "ret\n\t"

/* (x r24:25, rec r20:21, n r18:19, out r16:17): T1 S1 TD SD, records {η, A, C, D}. */
void wnchl_avr_pass0(
    const int8_t *x, int8_t dummy,
    const int8_t *rec, WNCHL_INDEX n,
    WNCHL_SUM *out);
__asm__(WNCHL_ASM_BEGIN(wnchl_avr_pass0)
    WNCHL_ASM_PROLOGUE
        "movw r26, r24\n\t"    /* X = x */
        "movw r30, r20\n\t"    /* Z = rec */
        "movw r14, r24\n\t"    /* end = x + n */
        "add r14, r18\n\t"
        "adc r15, r19\n\t"
        "cp r26, r14\n\t"
        "cpc r27, r15\n\t"
        "breq 2f\n\t"
        "1:\n\t"
        "lpm r16, Z+\n\t"      /* η */
        "adiw r30, 2\n\t"      /* A, C */
        "lpm r17, Z+\n\t"      /* D */
        "ld r19, X+\n\t"       /* x */
        "muls r16, r19\n\t" WNCHL_ASM_R7("r21") /* x~ */
        WNCHL_ASM_ADD8("r2", "r3", "r4", "r19")
        WNCHL_ASM_ADD8("r5", "r6", "r7", "r21")
        "muls r17, r19\n\t" WNCHL_ASM_MAC("r8", "r9", "r10")
        "muls r17, r21\n\t" WNCHL_ASM_MAC("r11", "r12", "r13")
        "cp r26, r14\n\t"
        "cpc r27, r15\n\t"
        "brne 1b\n\t"
        "2:\n\t" WNCHL_ASM_EPILOGUE
    WNCHL_ASM_END(wnchl_avr_pass0));

/* (x r24:25, p r22:23, rec r20:21, n r18:19, out r16:17): ΣA·m, ΣA·m~, ΣC·m, ΣC·m~. */
void wnchl_avr_pass_slot(
    const int8_t *x, const int8_t *p,
    const int8_t *rec, WNCHL_INDEX n,
    WNCHL_SUM *out);
__asm__(WNCHL_ASM_BEGIN(wnchl_avr_pass_slot)
    WNCHL_ASM_PROLOGUE
        "movw r26, r24\n\t"    /* X = x */
        "movw r28, r22\n\t"    /* Y = p */
        "movw r30, r20\n\t"    /* Z = rec */
        "movw r14, r24\n\t"    /* end = x + n */
        "add r14, r18\n\t"
        "adc r15, r19\n\t"
        "cp r26, r14\n\t"
        "cpc r27, r15\n\t"
        "breq 2f\n\t"
        "1:\n\t"
        "lpm r16, Z+\n\t"      /* η */
        "lpm r17, Z+\n\t"      /* A */
        "lpm r18, Z+\n\t"      /* C */
        "adiw r30, 1\n\t"      /* D */
        "ld r19, X+\n\t"       /* x */
        "ld r20, Y+\n\t"       /* p */
        "muls r16, r19\n\t" WNCHL_ASM_R7("r21") /* x~ = rnd(η·x, 7) */
        "muls r19, r20\n\t" WNCHL_ASM_R7("r22") /* m = rnd(x·p, 7) */
        "muls r21, r20\n\t" WNCHL_ASM_R7("r23") /* m~ = rnd(x~·p, 7) */
        "muls r17, r22\n\t" WNCHL_ASM_MAC("r2", "r3", "r4")
        "muls r17, r23\n\t" WNCHL_ASM_MAC("r5", "r6", "r7")
        "muls r18, r22\n\t" WNCHL_ASM_MAC("r8", "r9", "r10")
        "muls r18, r23\n\t" WNCHL_ASM_MAC("r11", "r12", "r13")
        "cp r26, r14\n\t"
        "cpc r27, r15\n\t"
        "brne 1b\n\t"
        "2:\n\t"
        WNCHL_ASM_EPILOGUE
    WNCHL_ASM_END(wnchl_avr_pass_slot));
#define WNCHL_PASS0(x, rec, n, out) wnchl_avr_pass0((x), 0, (rec), (n), (out))
#define WNCHL_PASS_SLOT(x, p, rec, n, out) wnchl_avr_pass_slot((x), (p), (rec), (n), (out))
#else
#define WNCHL_PASS0(x, rec, n, out) wnchl_pass0((x), (rec), (n), (out))
#define WNCHL_PASS_SLOT(x, p, rec, n, out) wnchl_pass_slot((x), (p), (rec), (n), (out))
#endif

#if defined(__AVR__) && defined(__GNUC__) && !defined(WNCHL_NO_ASM) && defined(WNCHL_SUM24) \
    && WNCHL_MW == 2
/* The post-synaptic pass for M_w = 2 in AVR assembly: per neuron, wnchl_post7 and then
 * a = tanh(clamp(rnd(2z, s), ±ZMAX)) for a block shift s >= 1 (the usual case; s <= 0
 * takes the C path), stored into act. The same integers as the C code (simavr tests),
 * in ~400 cycles per neuron instead of ~1000. Arguments (avr-gcc convention): o r24:25,
 * qcol = &window[0][first post neuron] r22:23, rec r20:21, n r18:19, K r16, s r14.
 * Operand offsets in wnchl_operands_t (int16, unpadded): at 0, as 2, t1 4, s1 6, dt 8,
 * ds 10, ct 12 14, cs 16 18. X walks window[0][h] -> window[1][h] -> act[h]. */
#define WNCHL_STR2(x) #x
#define WNCHL_STR(x) WNCHL_STR2(x)
/* r15:r14 = rnd(η·v, 7) = 2·η·vh + rnd(η·vl, 7), η r16, v = r23:r22 (|v| <= 2^14) */
#define WNCHL_ASM_R7W                                                                     \
    "muls r16, r23\n\tmovw r14, r0\n\tlsl r14\n\trol r15\n\t"                            \
    "mulsu r16, r22\n\tmovw r24, r0\n\tsubi r24, 0xC0\n\tsbci r25, 0xFF\n\t"             \
    "lsl r24\n\trol r25\n\tsbc r24, r24\n\t"                                              \
    "add r14, r25\n\tadc r15, r24\n\t"
/* 16-bit acc += r1:r0 (the sum provably fits 16 bits) */
#define WNCHL_ASM_MAC16(a0, a1) "add " a0 ", r0\n\tadc " a1 ", r1\n\t"
/* one window slot: g_C = cs + rnd(η·ct, 7); q = *X, X += N */
#define WNCHL_ASM_SLOT_G(ct, cs)                                                          \
    "ldd r23, Y+" #ct "+1\n\tldd r22, Y+" #ct "\n\t" WNCHL_ASM_R7W                        \
    "ldd r24, Y+" #cs "\n\tldd r25, Y+" #cs "+1\n\tadd r24, r14\n\tadc r25, r15\n\t"     \
    "movw r22, r24\n\t"                                                                   \
    "ld r17, X\n\t"                                                                       \
    "subi r26, lo8(-(" WNCHL_STR(WNCHL_N_RAW) "))\n\t"                                    \
    "sbci r27, hi8(-(" WNCHL_STR(WNCHL_N_RAW) "))\n\t"
/* slot 0 sets x1 y1 xc yc = q·(g1, g_C) (no clearing first); later slots add to them */
#define WNCHL_ASM_SLOT0(ct, cs)                                                           \
    WNCHL_ASM_SLOT_G(ct, cs)                                                              \
    "muls r17, r19\n\tmovw r2, r0\n\t"                                                    \
    "mulsu r17, r18\n\tmovw r4, r0\n\tclr r6\n\tsbrc r1, 7\n\tdec r6\n\t"                \
    "muls r17, r23\n\tmov r7, r0\n\tmov r8, r1\n\t"                                       \
    "mulsu r17, r22\n\tmov r9, r0\n\tmov r10, r1\n\tclr r11\n\tsbrc r1, 7\n\tdec r11\n\t"
#define WNCHL_ASM_SLOT(ct, cs)                                                            \
    WNCHL_ASM_SLOT_G(ct, cs)                                                              \
    "muls r17, r19\n\t" WNCHL_ASM_MAC16("r2", "r3")                                      \
    "mulsu r17, r18\n\t" WNCHL_ASM_MAC("r4", "r5", "r6")                                 \
    "muls r17, r23\n\t" WNCHL_ASM_MAC16("r7", "r8")                                      \
    "mulsu r17, r22\n\t" WNCHL_ASM_MAC("r9", "r10", "r11")

void wnchl_avr_post_layer(
    const wnchl_operands_t *o,
    int8_t *qcol, const int8_t *rec,
    WNCHL_INDEX n, int8_t kfill,
    int8_t sz);
__asm__(WNCHL_ASM_BEGIN(wnchl_avr_post_layer)
    "push r28\n\tpush r29\n\tpush r2\n\tpush r3\n\tpush r4\n\tpush r5\n\tpush r6\n\t"
        "push r7\n\tpush r8\n\tpush r9\n\tpush r10\n\tpush r11\n\tpush r12\n\tpush r13\n\t"
        "push r14\n\tpush r15\n\tpush r16\n\tpush r17\n\t"
        "movw r28, r24\n\t"  /* Y = o */
        "movw r26, r22\n\t"  /* X = &window[0][h] */
        "movw r30, r20\n\t"  /* Z = rec */
        "mov r20, r16\n\t"   /* K */
        "mov r21, r14\n\t"   /* s */
        "movw r12, r18\n\t"  /* end = rec + 4n */
        "lsl r12\n\trol r13\n\tlsl r12\n\trol r13\n\t"
        "add r12, r30\n\tadc r13, r31\n\t"
        "cp r30, r12\n\tcpc r31, r13\n\t"
        "brne 1f\n\t"
        "rjmp 99f\n\t"
        "1:\n\t"
        "lpm r16, Z+\n\t"    /* η; Z -> b */
        /* g1 = s1 + rnd(η·t1, 7) -> r19:r18 */
        "ldd r23, Y+5\n\tldd r22, Y+4\n\t" WNCHL_ASM_R7W
        "ldd r24, Y+6\n\tldd r25, Y+7\n\tadd r14, r24\n\tadc r15, r25\n\tmovw r18, r14\n\t"
        WNCHL_ASM_SLOT0(12, 16)
        WNCHL_ASM_SLOT(14, 18)
        /* u1 = x1 + ((y1 + 128) >> 8) -> r3:r2;  uc = xc + ((yc + 128) >> 8) -> r8:r7 */
        "ldi r24, 0x80\n\tclr r25\n\t"
        "add r4, r24\n\tadc r5, r25\n\tadc r6, r25\n\tadd r2, r5\n\tadc r3, r6\n\t"
        "add r9, r24\n\tadc r10, r25\n\tadc r11, r25\n\tadd r7, r10\n\tadc r8, r11\n\t"
        /* g_D = ds + rnd(η·dt, 7) -> r15:r14 */
        "ldd r23, Y+9\n\tldd r22, Y+8\n\t" WNCHL_ASM_R7W
        "ldd r24, Y+10\n\tldd r25, Y+11\n\tadd r14, r24\n\tadc r15, r25\n\t"
        /* u_D = rnd(K·g_D, 1) = 128·(K·gdh) + ((K·gdl + 1) >> 1) -> r4:r6 */
        "mov r22, r14\n\tmov r23, r15\n\t"
        "muls r20, r23\n\tmovw r4, r0\n\t"
        "mulsu r20, r22\n\tmovw r10, r0\n\t"
        "ldi r24, 1\n\tclr r25\n\tadd r10, r24\n\tadc r11, r25\n\tlsr r11\n\tror r10\n\t"
        "asr r5\n\tror r4\n\tclr r6\n\tror r6\n\tadd r6, r10\n\tadc r4, r25\n\t"
        /* g_A = as + rnd(η·at, 7) -> r11:r10 */
        "ldd r23, Y+1\n\tldd r22, Y+0\n\t" WNCHL_ASM_R7W
        "ldd r24, Y+2\n\tldd r25, Y+3\n\tadd r14, r24\n\tadc r15, r25\n\tmovw r10, r14\n\t"
        /* b c d -> r17 r18 r19; hi = Σ r·uh (r14:r9:r5), lo = Σ r·ul (r25:r24:r15) */
        "lpm r17, Z+\n\tlpm r18, Z+\n\tlpm r19, Z+\n\t"
        "clr r5\n\tclr r9\n\tclr r14\n\tclr r15\n\tclr r24\n\tclr r25\n\t"
        "mov r23, r3\n\tmov r22, r2\n\t"
        "muls r17, r23\n\t" WNCHL_ASM_MAC("r5", "r9", "r14")
        "mulsu r17, r22\n\t" WNCHL_ASM_MAC("r15", "r24", "r25")
        "mov r23, r8\n\tmov r22, r7\n\t"
        "muls r18, r23\n\t" WNCHL_ASM_MAC("r5", "r9", "r14")
        "mulsu r18, r22\n\t" WNCHL_ASM_MAC("r15", "r24", "r25")
        "mov r23, r4\n\tmov r22, r6\n\t"
        "muls r19, r23\n\t" WNCHL_ASM_MAC("r5", "r9", "r14")
        "mulsu r19, r22\n\t" WNCHL_ASM_MAC("r15", "r24", "r25")
        /* 2z = sext(lo) + sext(g_A) + (hi << 8) -> r6:r4:r3:r2 */
        "mov r2, r15\n\tmov r3, r24\n\tmov r4, r25\n\tmov r6, r25\n\tlsl r6\n\tsbc r6, r6\n\t"
        "mov r7, r11\n\tlsl r7\n\tsbc r7, r7\n\t"
        "add r2, r10\n\tadc r3, r11\n\tadc r4, r7\n\tadc r6, r7\n\t"
        "add r3, r5\n\tadc r4, r9\n\tadc r6, r14\n\t"
        /* z = rnd(2z, s) = (floor(2z / 2^(s-1)) + 1) >> 1, whole bytes first */
        "clr r25\n\t"
        "mov r24, r21\n\tdec r24\n\t"
        "2:\n\t"
        "cpi r24, 8\n\tbrlt 3f\n\t"
        "mov r2, r3\n\tmov r3, r4\n\tmov r4, r6\n\tlsl r6\n\tsbc r6, r6\n\t"
        "subi r24, 8\n\trjmp 2b\n\t"
        "3:\n\t"
        "tst r24\n\tbreq 5f\n\t"
        "4:\n\t"
        "asr r6\n\tror r4\n\tror r3\n\tror r2\n\tdec r24\n\tbrne 4b\n\t"
        "5:\n\t"
        "ldi r24, 1\n\tadd r2, r24\n\tadc r3, r25\n\tadc r4, r25\n\tadc r6, r25\n\t"
        "asr r6\n\tror r4\n\tror r3\n\tror r2\n\t"
        /* |z| -> r3:r2 saturated at ZMAX, the sign in T; a = ±table[|z|] */
        "bst r6, 7\n\t"
        "brtc 6f\n\t"
        "com r6\n\tcom r4\n\tcom r3\n\tcom r2\n\t" /* -z = ~z + 1 */
        "ldi r24, 1\n\tadd r2, r24\n\tadc r3, r25\n\tadc r4, r25\n\tadc r6, r25\n\t"
        "6:\n\t"
        "or r4, r6\n\t"
        "brne 7f\n\t"
        "ldi r24, lo8(" WNCHL_STR(WNCHL_TANH_LAST) ")\n\t"
        "ldi r25, hi8(" WNCHL_STR(WNCHL_TANH_LAST) ")\n\t"
        "cp r24, r2\n\tcpc r25, r3\n\t"
        "brsh 8f\n\t"
        "7:\n\t"
        "ldi r24, lo8(" WNCHL_STR(WNCHL_TANH_LAST) ")\n\tmov r2, r24\n\t"
        "ldi r24, hi8(" WNCHL_STR(WNCHL_TANH_LAST) ")\n\tmov r3, r24\n\t"
        "8:\n\t"
        "movw r10, r30\n\t" /* Z aside (r10:r11 are free here) */
        "ldi r30, lo8(" WNCHL_STR(WNCHL_TANH_T) ")\n\tldi r31, hi8(" WNCHL_STR(WNCHL_TANH_T) ")\n\t"
        "add r30, r2\n\tadc r31, r3\n\t"
        "lpm r24, Z\n\t"
        "movw r30, r10\n\t"
        "brtc 9f\n\t"
        "neg r24\n\t"
        "9:\n\t"
        "st X, r24\n\t"
        "subi r26, lo8(2*" WNCHL_STR(WNCHL_N_RAW) "-1)\n\t"
        "sbci r27, hi8(2*" WNCHL_STR(WNCHL_N_RAW) "-1)\n\t"
        "cp r30, r12\n\tcpc r31, r13\n\t"
        "breq 99f\n\t"
        "rjmp 1b\n\t"
        "99:\n\t"
        "pop r17\n\tpop r16\n\tpop r15\n\tpop r14\n\tpop r13\n\tpop r12\n\tpop r11\n\t"
        "pop r10\n\tpop r9\n\tpop r8\n\tpop r7\n\tpop r6\n\tpop r5\n\tpop r4\n\tpop r3\n\t"
        "pop r2\n\tpop r29\n\tpop r28\n\t"
        "clr r1\n\t"
        "ret\n\t"
    WNCHL_ASM_END(wnchl_avr_post_layer));
#define WNCHL_POST_LAYER 1
#endif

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
    WNCHL_SUM t1, s1, td, sd, ta = 0, sa = 0;
    WNCHL_SUM tc[WNCHL_MW], sc[WNCHL_MW], sums[4];
    wnchl_operands_t o;
    WNCHL_INDEX j, k;
    WNCHL_PASS0(a + pre, WNCHL_PRE_REC + 4u * pre, n_in, sums);
    t1 = sums[0];
    s1 = sums[1];
    td = sums[2];
    sd = sums[3];
    for (k = 0u; k < WNCHL_MW; ++k) {
        WNCHL_PASS_SLOT(a + pre, s->window[k] + pre, WNCHL_PRE_REC + 4u * pre, n_in, sums);
        ta += sums[0];
        sa += sums[1];
        tc[k] = sums[2];
        sc[k] = sums[3];
    }
    wnchl_block(&o, ta, sa, t1, s1, td, sd, tc, sc);
#if defined(WNCHL_POST_LAYER)
    if (o.sz > 0 && o.sz < 32) {
        wnchl_avr_post_layer(&o, &s->window[0][post], WNCHL_POST_REC + 4u * (post - WNCHL_N_IN),
            n_out, kfill, (int8_t)o.sz);
        return;
    }
#endif
    for (j = 0u; j < n_out; ++j) {
        const WNCHL_INDEX h = post + j;
        const int32_t two_z = wnchl_post7(
            &o, &s->window[0][h], WNCHL_POST_REC + 4u * (h - WNCHL_N_IN), kfill);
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
