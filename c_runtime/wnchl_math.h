/*
 * wnchl C runtime: helpers shared by every controller that `wnchl export` generates
 * (the step itself is in wnchl_kernel_float.h, which includes this header).
 * Hand-written, part of the wnchl package (wnchl/c_runtime/wnchl_math.h). C99, no malloc.
 *
 * Both precisions are defined so that float32 and float64 exports can live in the
 * same firmware. Every helper is `static inline`: unused ones cost nothing.
 */
#ifndef WNCHL_MATH_H
#define WNCHL_MATH_H

#include <math.h>
#include <stdint.h>
#include <string.h>

/* 1 on CPUs with vector units and data caches (x86 with SSE2, Arm with NEON, ...), 0 on
 * the microcontrollers: loop layouts (wnchl_kernel_float.h) and the float32 tanh's form
 * follow it. */
#if defined(__SSE2__) || defined(_M_X64) || defined(__ARM_NEON) || defined(__ALTIVEC__)       \
    || defined(__riscv_vector)
#define WNCHL_VECTOR_CPU 1
#else
#define WNCHL_VECTOR_CPU 0
#endif

/* Constant tables (rules, W0, recorded observations): on AVR they must be declared PROGMEM to stay in
 * flash (otherwise avr-gcc copies them to the 2 kB of SRAM at start-up) and read with
 * pgm_read_*; elsewhere `static const` already lands in flash and a plain read works. */
#if defined(__AVR__)
#include <avr/pgmspace.h>
#define WNCHL_ROM PROGMEM
#define WNCHL_ROM_F32(p) pgm_read_float(p)
#define WNCHL_ROM_F64(p) pgm_read_float(p) /* avr-gcc: double is 32-bit */
#else
#define WNCHL_ROM
#define WNCHL_ROM_F32(p) (*(p))
#define WNCHL_ROM_F64(p) (*(p))
#endif

/* Non-finite observation values (NaN, +-inf) are replaced by 0 and counted in *bad:
 * a broken sensor then reads as "no signal" instead of poisoning the plastic state. */
static inline float wnchl_finite_or_zero_f32(float x, int *bad)
{
    if (isfinite(x) != 0) { /* MISRA C 14.4: an explicit test, isfinite returns int */
        return x;
    }
    ++*bad;
    return 0.0f;
}

static inline double wnchl_finite_or_zero_f64(double x, int *bad)
{
    if (isfinite(x) != 0) {
        return x;
    }
    ++*bad;
    return 0.0;
}

/* tanh in float32 without libm: the same bits on every target (IEEE float, built with
 * -ffp-contract=off; libm's tanhf differs between glibc, newlib and avr-libc), and on
 * vector CPUs a loop of it vectorises (the kernel's tanh pass: ~22 instructions a neuron
 * with SSE2 instead of glibc's ~90). Below |x| = 0.625: x + x^3 P(x^2); above:
 * 1 - 2 / (2^t + 1), t = 2|x| log2(e) clamped at 26 (tanh(9.011) rounds to 1.0f), as
 * 2^n 2^f with n = round(t), |f| <= 1/2. P and the 2^f polynomial are least-squares fits
 * (tools/tanh32.py refits them and checks every float). Error: at most 1.6 ulp (numpy's
 * float32 tanh: 1.4). NaN stays NaN, +-inf gives +-1, |x| < 2^-12 gives x (so -0 stays
 * -0). */
static inline uint32_t wnchl_f32_bits(float x)
{
    uint32_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static inline float wnchl_f32_from_bits(uint32_t u)
{
    float x;
    memcpy(&x, &u, sizeof x);
    return x;
}

/* |x| < 0.625 */
static inline float wnchl_tanh_small_f32(float x)
{
    const float s = x * x;
    const float p = (((-0x1.76cc26p-8f * s + 0x1.526174p-6f) * s - 0x1.b846b6p-5f) * s
                        + 0x1.110786p-3f) * s - 0x1.555536p-2f;
    return x + (x * s) * p;
}

/* a >= 0.625 and t = min(2 log2(e) a, 26): tanh(a) */
static inline float wnchl_tanh_big_f32(float t)
{
    const int32_t n = (int32_t)(t + 0.5f); /* t >= 0: round half up */
    const float f = t - (float)n;          /* exact: n is within 1/2 of t */
    const float q = (((((0x1.41a6fep-13f * f + 0x1.5f44f0p-10f) * f + 0x1.3b2dfep-7f) * f
                          + 0x1.c6aed6p-5f) * f + 0x1.ebfbdap-3f) * f + 0x1.62e430p-1f) * f
                    + 1.0f;
    const float scale = wnchl_f32_from_bits((uint32_t)(n + 127) << 23); /* 2^n, n <= 26 */
    return 1.0f - 2.0f / (q * scale + 1.0f);
}

#define WNCHL_TANH_2LOG2E 0x1.715476p+1f /* 2 log2(e), rounded to float */

/* WNCHL_TANH_SCALAR defined: the scalar CPUs' form everywhere (tests compare the two). */
#if WNCHL_VECTOR_CPU && !defined(WNCHL_TANH_SCALAR)
/* Both forms, then the choices as bit masks (all ones where taken): a compiler that keeps
 * floating-point traps (the default) would not turn ?: on floats into vector selects. */
static inline float wnchl_tanh_f32(float x)
{
    const uint32_t xb = wnchl_f32_bits(x);
    const float a = wnchl_f32_from_bits(xb & 0x7fffffffu);
    const float t2 = a * WNCHL_TANH_2LOG2E;
    const uint32_t under = 0u - (uint32_t)(t2 < 26.0f); /* NaN: 26, never converted */
    const float t = wnchl_f32_from_bits((wnchl_f32_bits(t2) & under) | (0x41d00000u & ~under));
    const uint32_t big = wnchl_f32_bits(wnchl_tanh_big_f32(t)) | (xb & 0x80000000u);
    const uint32_t lo = 0u - (uint32_t)(a < 0.625f);
    const uint32_t r = (wnchl_f32_bits(wnchl_tanh_small_f32(x)) & lo) | (big & ~lo);
    const uint32_t keep = 0u - (uint32_t)((x != x) | (a < 0x1p-12f));
    return wnchl_f32_from_bits((xb & keep) | (r & ~keep));
}
#else
/* Scalar CPUs (AVR, Cortex-M): only the form needed; the same bits as the masked one. */
static inline float wnchl_tanh_f32(float x)
{
    const float a = x < 0.0f ? -x : x;
    float t;
    float y;
    if (x != x || a < 0x1p-12f) {
        return x;
    }
    if (a < 0.625f) {
        return wnchl_tanh_small_f32(x);
    }
    t = a * WNCHL_TANH_2LOG2E;
    y = wnchl_tanh_big_f32(t < 26.0f ? t : 26.0f);
    return x < 0.0f ? -y : y;
}
#endif

static inline double wnchl_tanh_f64(double x) { return tanh(x); }

static inline float wnchl_identity_f32(float x) { return x; }

/* x clamped to [-b, b] (x finite: non-finite observations were replaced by 0 first). */
static inline float wnchl_clamp_f32(float x, float b) { return x > b ? b : (x < -b ? -b : x); }

static inline double wnchl_clamp_f64(double x, double b) { return x > b ? b : (x < -b ? -b : x); }

static inline double wnchl_identity_f64(double x) { return x; }

/* Stored-activation formats Q7 (int8) and Q15 (int16), scale S = 2^7 / 2^15:
 * q = clip(floor(x*S + 0.5), -S, S - 1), value = q / S. The same float operations as
 * wnchl.models.base.quantize (x*S and q/S are exact; build with -ffp-contract=off so
 * x*S + 0.5 is not fused), so C and Python round every activation identically. */
static inline int8_t wnchl_q7_f32(float x)
{
    float q = floorf(x * 128.0f + 0.5f);
    q = q < -128.0f ? -128.0f : (q > 127.0f ? 127.0f : q);
    return (int8_t)(q == q ? q : 0.0f); /* NaN (never from finite inputs): 0, not UB */
}

static inline int16_t wnchl_q15_f32(float x)
{
    float q = floorf(x * 32768.0f + 0.5f);
    q = q < -32768.0f ? -32768.0f : (q > 32767.0f ? 32767.0f : q);
    return (int16_t)(q == q ? q : 0.0f);
}

static inline int8_t wnchl_q7_f64(double x)
{
    double q = floor(x * 128.0 + 0.5);
    q = q < -128.0 ? -128.0 : (q > 127.0 ? 127.0 : q);
    return (int8_t)(q == q ? q : 0.0);
}

static inline int16_t wnchl_q15_f64(double x)
{
    double q = floor(x * 32768.0 + 0.5);
    q = q < -32768.0 ? -32768.0 : (q > 32767.0 ? 32767.0 : q);
    return (int16_t)(q == q ? q : 0.0);
}

static inline float wnchl_unq7_f32(int8_t q) { return (float)q * 0.0078125f; }

static inline float wnchl_unq15_f32(int16_t q) { return (float)q * 3.0517578125e-05f; }

static inline double wnchl_unq7_f64(int8_t q) { return (double)q * 0.0078125; }

static inline double wnchl_unq15_f64(int16_t q) { return (double)q * 3.0517578125e-05; }

#endif /* WNCHL_MATH_H */
