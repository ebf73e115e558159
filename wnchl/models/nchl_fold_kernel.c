/*
 * The fold of a batch of NcHL controllers' deferred updates into their weights
 * (wnchl/models/nchl_fold.py): for every member, a rank-k product added to W,
 *
 *     M[i, :] += sum over r < k of A[r, i] * B[r, :]      (the sum first, r in order),
 *
 * with M one layer's W or its transpose (whichever has the longer rows), A and B the
 * pending sum's factor rows. Member after member, each output's sum in one fixed order,
 * vectorised across outputs and never along a sum: a member's bits depend on neither the
 * batch nor the CPU (no BLAS kernel, no FMA contraction).
 *
 * Member p's row i of M at m + p*ldm_p + i*n; factor r of row i at a + p*lda_p + r*lda_r
 * + i; factor row r at b + p*ldb_p + r*ldb_r. nchl_fold.py compiles this file for
 * NF_REAL float and double, each with NF_VBYTES 32 (the function nf_fold_TAG) and 64
 * (nf_fold_TAG_512, for AVX-512), and nf_avx512() says which one the CPU should run.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#ifndef NF_REAL
#error "NF_REAL must be float or double"
#endif
#define NF_CAT_(a, b) a##_##b
#define NF_CAT(a, b) NF_CAT_(a, b)
#ifndef NF_VBYTES
#define NF_VBYTES 32u
#endif
#if NF_VBYTES == 64
#define NF_FOLD NF_CAT(NF_CAT(nf_fold, NF_TAG), 512)
#else
#define NF_FOLD NF_CAT(nf_fold, NF_TAG)
#endif

/* x86-64: the 64-byte build for AVX-512 alone, the 32-byte one cloned for AVX2 and the
 * baseline (a 64-byte vector is two AVX2 registers, which gcc keeps in memory). Every
 * build adds the same terms in the same order: the same bits; FMA stays off. */
#if defined(NF_CLONES) && defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define NF_X86 1
#if NF_VBYTES == 64
#define NF_TARGETS __attribute__((target("avx512f")))
#else
#define NF_TARGETS __attribute__((target_clones("avx2", "default")))
#endif
#else
#define NF_X86 0
#define NF_TARGETS
#endif

/* A block's partial sums stay in registers while r runs: four GNU vectors of NF_VBYTES
 * (one register each on the target they are built for) a block. The rest of a row, and other compilers (or NF_VECTORS=0), take the same terms
 * in the same order one output at a time. */
#if !defined(NF_VECTORS) && (defined(__GNUC__) || defined(__clang__))
#define NF_VECTORS 1
#endif
#define NF_W (NF_VBYTES / sizeof(NF_REAL)) /* outputs a vector */
#if NF_VECTORS
typedef NF_REAL nf_vec __attribute__((vector_size(NF_VBYTES)));
/* Macros, not functions: a vector argument or result would change the x86-64 ABI. */
#define NF_LOAD(v, p) memcpy(&(v), (p), sizeof(v))
#define NF_STORE(p, v) memcpy((p), &(v), sizeof(v))
#endif

/* Column blocks outside, rows inside: a block's k factor rows of B (k x 64 outputs,
 * 11 KB of doubles at k = 22) stay in the L1 cache across all the rows of M, where whole
 * rows of B (45 KB for 256 doubles) would stream from L2 once a row. */
NF_TARGETS void NF_FOLD(uint32_t members, uint32_t rows, uint32_t n, NF_REAL *restrict m,
    size_t ldm_p, const NF_REAL *restrict a, size_t lda_p, size_t lda_r,
    const NF_REAL *restrict b, size_t ldb_p, size_t ldb_r, uint32_t k)
{
    if (k == 0)
        return;
    for (uint32_t p = 0; p < members; p++) {
        const NF_REAL *ap = a + p * lda_p;
        const NF_REAL *bp = b + p * ldb_p;
        NF_REAL *mp = m + p * ldm_p;
        uint32_t j = 0;
#if NF_VECTORS
        for (; j + 4u * NF_W <= n; j += 4u * NF_W) {
            for (uint32_t i = 0; i < rows; i++) {
                NF_REAL *row = mp + (size_t)i * n + j;
                const NF_REAL *ai = ap + i, *b0 = bp + j;
                const NF_REAL u0 = ai[0];
                nf_vec s0, s1, s2, s3, v0, v1, v2, v3;
                NF_LOAD(v0, b0);
                NF_LOAD(v1, b0 + NF_W);
                NF_LOAD(v2, b0 + 2u * NF_W);
                NF_LOAD(v3, b0 + 3u * NF_W);
                s0 = u0 * v0;
                s1 = u0 * v1;
                s2 = u0 * v2;
                s3 = u0 * v3;
                for (uint32_t r = 1; r < k; r++) {
                    const NF_REAL ur = ai[r * lda_r];
                    const NF_REAL *br = b0 + r * ldb_r;
                    NF_LOAD(v0, br);
                    NF_LOAD(v1, br + NF_W);
                    NF_LOAD(v2, br + 2u * NF_W);
                    NF_LOAD(v3, br + 3u * NF_W);
                    s0 += ur * v0;
                    s1 += ur * v1;
                    s2 += ur * v2;
                    s3 += ur * v3;
                }
                NF_LOAD(v0, row);
                NF_LOAD(v1, row + NF_W);
                NF_LOAD(v2, row + 2u * NF_W);
                NF_LOAD(v3, row + 3u * NF_W);
                v0 += s0;
                v1 += s1;
                v2 += s2;
                v3 += s3;
                NF_STORE(row, v0);
                NF_STORE(row + NF_W, v1);
                NF_STORE(row + 2u * NF_W, v2);
                NF_STORE(row + 3u * NF_W, v3);
            }
        }
        for (; j + NF_W <= n; j += NF_W) {
            for (uint32_t i = 0; i < rows; i++) {
                NF_REAL *row = mp + (size_t)i * n + j;
                const NF_REAL *ai = ap + i;
                nf_vec s0, v0;
                NF_LOAD(v0, bp + j);
                s0 = ai[0] * v0;
                for (uint32_t r = 1; r < k; r++) {
                    NF_LOAD(v0, bp + r * ldb_r + j);
                    s0 += ai[r * lda_r] * v0;
                }
                NF_LOAD(v0, row);
                v0 += s0;
                NF_STORE(row, v0);
            }
        }
#endif
        for (uint32_t i = 0; i < rows; i++) {
            NF_REAL *row = mp + (size_t)i * n;
            const NF_REAL *ai = ap + i;
            for (uint32_t jj = j; jj < n; jj++) {
                NF_REAL s = ai[0] * bp[jj];
                for (uint32_t r = 1; r < k; r++)
                    s += ai[r * lda_r] * bp[r * ldb_r + jj];
                row[jj] += s;
            }
        }
    }
}

#if NF_VBYTES != 64
/* 1 where nf_fold_TAG_512 should run (an AVX-512 CPU and a build that targets it). */
int NF_CAT(nf_avx512, NF_TAG)(void)
{
#if NF_X86
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx512f") ? 1 : 0;
#else
    return 0;
#endif
}
#endif
