/*
 * The plastic update of a single Python NcHL controller (wnchl/models/nchl_update.py),
 * compiled from the export's own kernel: wnchl_update_rows of c_runtime's
 * wnchl_kernel_float.h, with the rule tables passed at run time instead of an export's
 * constants. Python and the exported C so apply the same update, operation for
 * operation, and its bits depend on no CPU feature (no BLAS, no FMA contraction).
 * nchl_update.py compiles this file twice, with NK_REAL float and double.
 */
#include <stdint.h>

#ifndef NK_REAL
#error "NK_REAL must be float or double"
#endif

/* The rule columns of the layer being updated (wnchl_update_rows reads them by macro).
 * One set per thread: cffi releases the GIL during a call, so two threads stepping two
 * controllers must not see each other's rules. */
#if defined(__GNUC__) || defined(__clang__)
#define NK_TLS __thread
#else
#define NK_TLS /* a compiler without thread-local storage: one thread at a time */
#endif
static NK_TLS const NK_REAL *nk_eta, *nk_a, *nk_b, *nk_c, *nk_d;

typedef struct {
    NK_REAL *w;
    NK_REAL *act;
} nk_state;

#define WNCHL_MODEL_NCHL 1
#define WNCHL_REAL NK_REAL
#define WNCHL_F64 NK_F64
#define WNCHL_QBITS 0 /* activations arrive as reals (a Q7 / Q15 value's exact real) */
#define WNCHL_ACT NK_REAL
#define WNCHL_STATE nk_state
#define WNCHL_INDEX uint32_t
#define WNCHL_INPUT_TANH 1
#define WNCHL_OBS_BOUND 1e4
/* B is passed for every neuron, so its index needs no offset; the kernel's other
 * functions (unused here) read the sizes, which a constant 0 would turn into warnings. */
static const uint32_t nk_none = 0u;
#define WNCHL_N_IN nk_none
#define WNCHL_N_OUT nk_none
#define WNCHL_N_NEURONS nk_none
#define WNCHL_N_SYNAPSES nk_none
#define WNCHL_ETA(g) nk_eta[g]
#define WNCHL_A nk_a
#define WNCHL_B nk_b
#define WNCHL_C nk_c
#define WNCHL_D nk_d
#include "wnchl_kernel_float.h"

#define NK_SET_RULES()                                                                   \
    do {                                                                                 \
        nk_eta = eta;                                                                    \
        nk_a = a;                                                                        \
        nk_b = b;                                                                        \
        nk_c = c;                                                                        \
        nk_d = d;                                                                        \
        (void)wnchl_init; /* the export's reset, not needed here */                     \
    } while (0)

/* x86-64: one clone per vector width, picked at load time by the CPU (the update is
 * elementwise, so every clone gives the same bits; FMA stays off). */
#if defined(NK_CLONES) && defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define NK_TARGETS __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define NK_TARGETS
#endif

/* w (n_in x n_out, row-major) += ΔW of the layer from neuron pre to pre + n_in + n_out,
 * for this step's activations act (all neurons) and the per-neuron rule columns. */
NK_TARGETS void NK_NAME(NK_REAL *w, const NK_REAL *act, const NK_REAL *eta, const NK_REAL *a,
    const NK_REAL *b, const NK_REAL *c, const NK_REAL *d, uint32_t pre, uint32_t n_in,
    uint32_t n_out)
{
    NK_SET_RULES();
    wnchl_update_rows(act, w, pre, n_in, n_out);
}

/* The same for one layer of one net, its sizes constant as in an export: gcc then
 * streams the rows ~3x faster (ant-high's 256 x 128 layer: 34 vs 106 µs on an AVX2
 * EPYC); the operations, and so the bits, are the same. nchl_update.py appends one
 * NK_LAYER(name, pre, n_in, n_out) line per layer. */
#define NK_LAYER(name, pre, n_in, n_out)                                                 \
    NK_TARGETS void name(NK_REAL *w, const NK_REAL *act, const NK_REAL *eta, const NK_REAL *a,      \
        const NK_REAL *b, const NK_REAL *c, const NK_REAL *d)                            \
    {                                                                                    \
        NK_SET_RULES();                                                                  \
        wnchl_update_rows(act, w, pre, n_in, n_out);                                     \
    }
