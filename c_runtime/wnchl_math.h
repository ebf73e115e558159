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

static inline float wnchl_tanh_f32(float x) { return tanhf(x); }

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
