/*
 * wnchl C runtime: helpers shared by every controller that `wnchl export` generates.
 * Hand-written, part of the wnchl package (wnchl/c_runtime/wnchl_math.h). C99, no malloc.
 *
 * Both precisions are defined so that float32 and float64 exports can live in the
 * same firmware. Every helper is `static inline`: unused ones cost nothing.
 */
#ifndef WNCHL_MATH_H
#define WNCHL_MATH_H

#include <math.h>

/* Non-finite observation values (NaN, +-inf) are replaced by 0 and counted in *bad:
 * a broken sensor then reads as "no signal" instead of poisoning the plastic state. */
static inline float wnchl_finite_or_zero_f32(float x, int *bad)
{
    if (isfinite(x)) {
        return x;
    }
    ++*bad;
    return 0.0f;
}

static inline double wnchl_finite_or_zero_f64(double x, int *bad)
{
    if (isfinite(x)) {
        return x;
    }
    ++*bad;
    return 0.0;
}

static inline float wnchl_tanh_f32(float x) { return tanhf(x); }

static inline double wnchl_tanh_f64(double x) { return tanh(x); }

static inline float wnchl_identity_f32(float x) { return x; }

static inline double wnchl_identity_f64(double x) { return x; }

#endif /* WNCHL_MATH_H */
