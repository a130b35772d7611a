/* The layouts the kernels share: packed layers and blocks, epilogues, panel and prefetch sizes. */
#pragma once

#include <immintrin.h>
#include <stdint.h>

#define PANEL 32
#define ROWS 8
/* software prefetch distances: into L2 far ahead, into L1 a kilobyte ahead */
#define PREFETCH_L2_BYTES 8192
#define PREFETCH_L1_BYTES 1024

/* the 128 bytes (two cache lines) the next iterations read from `at` onwards (a macro: GCC 12 drops the
 * prefetches of an inline helper) */
#define PREFETCH_128(at)                                                 \
    do {                                                                 \
        const char *p_ = (const char *)(at);                             \
        _mm_prefetch(p_ + PREFETCH_L2_BYTES, _MM_HINT_T1);               \
        _mm_prefetch(p_ + PREFETCH_L2_BYTES + 64, _MM_HINT_T1);          \
        _mm_prefetch(p_ + PREFETCH_L1_BYTES, _MM_HINT_T0);               \
        _mm_prefetch(p_ + PREFETCH_L1_BYTES + 64, _MM_HINT_T0);          \
    } while (0)

/* One linear layer as column panels: w [ceil(out / 32)][in][32] (float32), b [ceil(out / 32) * 32]. */
typedef struct {
    const void *w; /* float32 panels, or bf16 AMX tiles (see amx_panels.h) */
    const float *b;
    int in, out;
} dynfly_panels;

/* A pre-norm encoder block; qkv and fc1 carry the folded LN1 / LN2 affine parameters. */
typedef struct {
    dynfly_panels qkv, proj, fc1, fc2;
    int dim, heads;
    float eps1, eps2;
} dynfly_block;

enum epilogue { PLAIN = 0, GELU = 1, RESIDUAL = 2 };
