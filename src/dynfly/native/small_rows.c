/* Transformer inference at few to moderate rows on AVX-512 CPUs: the Spline-DiT's pre-norm encoder block, fused.
 *
 * The batch-1 sampler runs 8 control-point tokens through every block, 10 times per trajectory. At so few rows
 * the linear layers are bound by streaming their weights, and the small operations between them (layer norms,
 * 8 x 8 attention, GELU) by per-call overhead rather than arithmetic. One call here runs a whole block:
 *
 *     h = LN1(x);  x = x + Proj(Attn(QKV(h)));  h = LN2(x);  x = x + FC2(GELU(FC1(h)))
 *
 * Linear layers read their weights once, front to back, from column panels ``[ceil(N / 32)][K][32]`` (the last
 * one zero-padded), with software prefetch ahead of the loads; each panel is multiplied into 8 rows at a time
 * held in 16 zmm accumulators. The layer norms' affine parameters are folded into the following layer's weights
 * by the caller, so the norms here only centre and scale. GELU is the erf form, with erf by Abramowitz & Stegun
 * 7.1.26 (absolute error < 1.5e-7, the approximation PyTorch's vectorised CPU erf uses).
 * bf16 blocks (compiled where the CPU has AMX-BF16) run the products on AMX tiles (amx_panels.h); where the CPU has
 * AVX512-BF16 without AMX, bf16 blocks multiply on oneDNN around this file's attention.
 * Needs AVX-512F; the Python loader (small_rows.py) compiles this file only where the CPU has it.
 *
 * This file holds the block and the exported entry points; the headers beside it, one job each:
 * kernel_types.h (the packed layouts), vector_math.h, operands.h (the rows a product reads, its epilogue),
 * float32_panels.h, amx_panels.h, panel_threads.h (splitting a product over threads), norm_attention.h and
 * thread_scratch.h.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/syscall.h>
#include <unistd.h>

#include "float32_panels.h"
#include "kernel_types.h"
#include "norm_attention.h"
#include "operands.h"
#include "panel_threads.h"
#include "thread_scratch.h"
#include "vector_math.h"
#ifdef __AMX_BF16__
#include "amx_panels.h"
#endif

/* ------------------------------------------------------------------------------------------------- block */
/* One product of the block: y = epilogue(x W^T + b) on operand rows x (float32, or the AMX block's bf16) */
typedef void (*product)(const dynfly_panels *layer, operand x, const float *res, operand y, int M, enum epilogue epi,
                        int threads);

static void float32_product(const dynfly_panels *layer, operand x, const float *res, operand y, int M,
                            enum epilogue epi, int threads) {
    over_threads(linear_panels, layer, x.rows, res, y, M, epi, threads);
}

/* The block's intermediate rows: its normalised rows h, attention output a, MLP hidden rows f (the inputs of its
 * products: float32, or bf16 in the AMX block, where a shares h's rows), and float32 qkv [M, 3 d] */
typedef struct {
    operand h, a, f;
    float *qkv, *scores;
} block_scratch;

/* threads for the norms and the attention: whole samples each, at least SAMPLES_PER_THREAD of them (a parallel
 * region costs microseconds, a batch-1 block's norms less) */
#define SAMPLES_PER_THREAD 4

static int sample_parts(int samples, int threads) {
    const int most = samples / SAMPLES_PER_THREAD;
    return most < threads ? (most > 1 ? most : 1) : threads;
}

/* normalise_rows of `samples` samples of `tokens` rows, split by samples over `parts` threads */
static void normalise_samples(const float *x, operand out, int samples, int tokens, int d, float eps, int parts) {
#pragma omp parallel num_threads(parts) if (parts > 1)
    {
        const int part = omp_get_thread_num(), count = omp_get_num_threads();
        const int64_t r0 = (int64_t)samples * part / count * tokens;
        const int64_t r1 = (int64_t)samples * (part + 1) / count * tokens;
        normalise_rows(x + r0 * d, operand_rows(out, d, r0), (int)(r1 - r0), d, eps);
    }
}

/* attention over `samples` samples split over `parts` threads; `scores` has attention_floats(tokens) per thread */
static void attention_samples(const float *qkv, operand out, int samples, int tokens, int d, int heads, float *scores,
                              int parts) {
#pragma omp parallel num_threads(parts) if (parts > 1)
    {
        const int part = omp_get_thread_num(), count = omp_get_num_threads();
        attention(qkv, out, (int)((int64_t)samples * part / count), (int)((int64_t)samples * (part + 1) / count),
                  tokens, d, heads, scores + part * attention_floats(tokens));
    }
}

/* out [M, d] (not x) = the block on float32 rows x [M, d], on `threads` threads: the products by `run` split by
 * columns, the norms and attention by samples */
static void block_rows(const dynfly_block *blk, const float *x, float *out, int M, int tokens, int threads,
                       product run, block_scratch t) {
    const int d = blk->dim, samples = M / tokens, parts = sample_parts(samples, threads);
    normalise_samples(x, t.h, samples, tokens, d, blk->eps1, parts);
    run(&blk->qkv, t.h, 0, float_rows(t.qkv), M, PLAIN, threads);
    attention_samples(t.qkv, t.a, samples, tokens, d, blk->heads, t.scores, parts);
    run(&blk->proj, t.a, x, float_rows(out), M, RESIDUAL, threads);
    normalise_samples(out, t.h, samples, tokens, d, blk->eps2, parts);
    run(&blk->fc1, t.h, 0, t.f, M, GELU, threads);
    run(&blk->fc2, t.f, out, float_rows(out), M, RESIDUAL, threads);
}

#ifdef __AMX_BF16__
/* 1 where this process may use AMX tiles (asked of the kernel once), else 0 */
int dynfly_amx_ready(void) { return syscall(SYS_arch_prctl, ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA) == 0; }

/* out [M, d] = the `count` blocks (of one width and MLP width) applied in turn to rows x [M, d] (bf16 where `io_bf16`,
 * else float32, and out the same), with bf16 AMX weights (dynfly_amx_ready() first); the residual stream stays
 * float32 from the first block to the last, and norms, attention and GELU run in float32. Rows go through in chunks
 * of whole samples, about BF16_CHUNK_ROWS each: a chunk's rows stay in L2 while the weights pass (at 2048 rows in
 * one piece they would not, and a block ran 30% slower than oneDNN's products). Returns 0, or -1 where scratch
 * memory could not be allocated. */
static int encoder_stack_bf16(const dynfly_block *blocks, int count, const void *x, void *out, int io_bf16, int M,
                              int tokens, int threads) {
    const int d = blocks[0].dim, hidden = blocks[0].fc1.out;
    const int chunk = tokens < BF16_CHUNK_ROWS ? BF16_CHUNK_ROWS / tokens * tokens : tokens;
    const int rows = M < chunk ? M : chunk;
    const int64_t floats = (int64_t)rows * 5 * d + attention_floats(tokens) * threads;
    const int64_t halves = (int64_t)rows * (bf16_stride(d) + bf16_stride(hidden));
    float *scratch = thread_scratch(sizeof(float) * floats + sizeof(uint16_t) * halves);
    if (!scratch) return -1;
    float *xf = scratch, *o = xf + (int64_t)rows * d, *qkv = o + (int64_t)rows * d;
    float *scores = qkv + (int64_t)rows * 3 * d;
    uint16_t *h = (uint16_t *)(scores + attention_floats(tokens) * threads), *f = h + (int64_t)rows * bf16_stride(d);
    zero_padding(h, rows, d);
    zero_padding(f, rows, hidden);
    const block_scratch t = {{h, 1}, {h, 1}, {f, 1}, qkv, scores};
    for (int r = 0; r < M; r += chunk) {
        const int m = M - r < chunk ? M - r : chunk;
        const int64_t first_value = (int64_t)r * d, values = (int64_t)m * d;
        float *in = xf, *result = o;
        if (io_bf16)
            widen_bf16((const uint16_t *)x + first_value, in, values);
        else
            memcpy(in, (const float *)x + first_value, sizeof(float) * values);
        for (int b = 0; b < count; b++) {
            block_rows(&blocks[b], in, result, m, tokens, threads, amx_product, t);
            float *done = result;
            result = in;
            in = done;
        }
        if (io_bf16)
            round_bf16(in, (uint16_t *)out + first_value, values);
        else
            memcpy((float *)out + first_value, in, sizeof(float) * values);
    }
    return 0;
}

/* encoder_stack_bf16 on bf16 rows */
int dynfly_encoder_stack_bf16(const dynfly_block *blocks, int count, const uint16_t *x, uint16_t *out, int M,
                              int tokens, int threads) {
    return encoder_stack_bf16(blocks, count, x, out, 1, M, tokens, threads);
}

/* encoder_stack_bf16 on float32 rows: the stream is not rounded to bf16 on the way in or out */
int dynfly_encoder_stack_bf16_f32_rows(const dynfly_block *blocks, int count, const float *x, float *out, int M,
                                       int tokens, int threads) {
    return encoder_stack_bf16(blocks, count, x, out, 0, M, tokens, threads);
}

/* ------------------------------------------------------------------------ bf16 between oneDNN products */
/* Beyond the rows where the block above wins, a bf16 block runs its products on oneDNN; its attention, which
 * PyTorch's bf16 SDPA is slow at for a few tokens per sample, runs here in float32, split over samples. */

/* out [M, d] = attention (as in the block) of bf16 rows qkv [M, 3 d], `tokens` rows per sample; each sample
 * widened to float32 and its output rounded to bf16 once. Returns 0, or -1 without scratch memory. */
int dynfly_attention_bf16(const uint16_t *qkv, uint16_t *out, int M, int tokens, int d, int heads, int threads) {
    const int samples = M / tokens;
    const int64_t per_thread = (int64_t)tokens * 4 * d + attention_floats(tokens);
    const int parts = threads < samples ? threads : samples > 0 ? samples : 1;
    float *scratch = malloc(sizeof(float) * per_thread * parts);
    if (!scratch) return -1;
#pragma omp parallel num_threads(parts)
    {
        const int part = omp_get_thread_num(), count = omp_get_num_threads();
        float *q = scratch + per_thread * part, *o = q + (int64_t)tokens * 3 * d, *scores = o + (int64_t)tokens * d;
        for (int s = (int)((int64_t)samples * part / count); s < (int)((int64_t)samples * (part + 1) / count); s++) {
            widen_bf16(qkv + (int64_t)s * tokens * 3 * d, q, (int64_t)tokens * 3 * d);
            attention(q, float_rows(o), 0, 1, tokens, d, heads, scores);
            round_bf16(o, out + (int64_t)s * tokens * d, (int64_t)tokens * d);
        }
    }
    free(scratch);
    return 0;
}
#endif

/* ---------------------------------------------------------------------------------------------- exported */
/* y [M, N] = x [M, K] W^T + b, then + res [M, N] where res is not NULL, else GELU where `gelu` is set; the
 * products on `threads` threads */
void dynfly_linear_f32(const dynfly_panels *layer, const float *x, const float *res, float *y, int M, int gelu,
                       int threads) {
    linear(layer, x, res, y, M, res ? RESIDUAL : gelu ? GELU : PLAIN, threads);
}

/* out [M, d] = the `count` blocks (of one width and MLP width) applied in turn to rows x [M, d] (`tokens` rows per
 * sample, sample-major), their products on `threads` threads. Returns 0, or -1 where scratch memory could not be
 * allocated (out untouched). */
int dynfly_encoder_stack_f32(const dynfly_block *blocks, int count, const float *x, float *out, int M, int tokens,
                             int threads) {
    const int d = blocks[0].dim, hidden = blocks[0].fc1.out;
    const int64_t floats = (int64_t)M * (6 * d + hidden) + attention_floats(tokens) * threads;
    float *scratch = thread_scratch(sizeof(float) * floats);
    if (!scratch) return -1;
    float *h = scratch, *qkv = h + (int64_t)M * d, *a = qkv + (int64_t)M * 3 * d, *f = a + (int64_t)M * d;
    float *between = f + (int64_t)M * hidden, *scores = between + (int64_t)M * d;
    const block_scratch t = {float_rows(h), float_rows(a), float_rows(f), qkv, scores};
    const float *in = x;
    for (int b = 0; b < count; b++) { /* ping-pong so that the last block writes `out` */
        float *result = (count - 1 - b) % 2 == 0 ? out : between;
        block_rows(&blocks[b], in, result, M, tokens, threads, float32_product, t);
        in = result;
    }
    return 0;
}
