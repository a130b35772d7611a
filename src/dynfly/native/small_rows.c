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
 * bf16 blocks (compiled where the CPU has AMX-BF16) run the products on AMX tiles; see the bf16 section, which
 * also holds the attention that larger bf16 batches run between oneDNN's products.
 * Needs AVX-512F; the Python loader (small_rows.py) compiles this file only where the CPU has it.
 */
#include <immintrin.h>
#include <math.h>
#include <omp.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <sys/syscall.h>
#include <unistd.h>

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
    const void *w; /* float32 panels, or bf16 AMX tiles (see the bf16 section) */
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

/* ---------------------------------------------------------------------------------------------- vector math */
static inline __mmask16 first(int n) {
    return n >= 16 ? (__mmask16)0xFFFF : n > 0 ? (__mmask16)((1u << n) - 1) : 0;
}

/* e^x, |relative error| < 2e-7 on [-87, 88]: 2^n 2^f with f in [-1/2, 1/2], 2^f by its degree-6 Taylor series */
static inline __m512 exp16(__m512 x) {
    x = _mm512_min_ps(_mm512_max_ps(x, _mm512_set1_ps(-87.0f)), _mm512_set1_ps(88.0f));
    const __m512 y = _mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f));
    const __m512 n = _mm512_roundscale_ps(y, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    const __m512 f = _mm512_mul_ps(_mm512_sub_ps(y, n), _mm512_set1_ps(0.69314718055994531f));
    __m512 p = _mm512_set1_ps(1.0f / 720);
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f / 120));
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f / 24));
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f / 6));
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.5f));
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f));
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f));
    return _mm512_scalef_ps(p, n);
}

/* 0.5 v (1 + erf(v / sqrt 2)) */
static inline __m512 gelu16(__m512 v) {
    const __m512 x = _mm512_mul_ps(v, _mm512_set1_ps(0.70710678118654752f));
    const __m512 ax = _mm512_abs_ps(x);
    const __m512 t = _mm512_div_ps(_mm512_set1_ps(1.0f), _mm512_fmadd_ps(ax, _mm512_set1_ps(0.3275911f),
                                                                           _mm512_set1_ps(1.0f)));
    __m512 p = _mm512_set1_ps(1.061405429f);
    p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(-1.453152027f));
    p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(1.421413741f));
    p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(-0.284496736f));
    p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(0.254829592f));
    p = _mm512_mul_ps(p, t);
    const __m512 e = exp16(_mm512_mul_ps(_mm512_sub_ps(_mm512_setzero_ps(), ax), ax));
    __m512 erf_abs = _mm512_fnmadd_ps(p, e, _mm512_set1_ps(1.0f));
    const __mmask16 negative = _mm512_cmp_ps_mask(x, _mm512_setzero_ps(), _CMP_LT_OQ);
    const __m512 erf = _mm512_mask_sub_ps(erf_abs, negative, _mm512_setzero_ps(), erf_abs);
    return _mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(0.5f), v), _mm512_add_ps(_mm512_set1_ps(1.0f), erf));
}

/* Lane j < 8 of the result: the sum of acc[j]'s 16 lanes, added in the order of GCC's _mm512_reduce_add_ps (lane
 * i + lane i + 8, then i + i + 4, i + i + 2, i + i + 1), so that eight sums at once equal eight reductions. */
static inline __m512 reduce_add_8(const __m512 acc[8]) {
    __m512 t[4], u[2];
    for (int p = 0; p < 4; p++) /* per source: lanes i + i + 8, two sources per vector */
        t[p] = _mm512_add_ps(_mm512_shuffle_f32x4(acc[2 * p], acc[2 * p + 1], _MM_SHUFFLE(1, 0, 1, 0)),
                             _mm512_shuffle_f32x4(acc[2 * p], acc[2 * p + 1], _MM_SHUFFLE(3, 2, 3, 2)));
    for (int p = 0; p < 2; p++) /* i + i + 4: 128-bit lane k of u[p] holds source 4 p + k */
        u[p] = _mm512_add_ps(_mm512_shuffle_f32x4(t[2 * p], t[2 * p + 1], _MM_SHUFFLE(2, 0, 2, 0)),
                             _mm512_shuffle_f32x4(t[2 * p], t[2 * p + 1], _MM_SHUFFLE(3, 1, 3, 1)));
    /* i + i + 2, then i + i + 1: lane 4 k holds the sum of source k, lane 4 k + 1 that of source 4 + k */
    const __m512 s = _mm512_add_ps(_mm512_shuffle_ps(u[0], u[1], _MM_SHUFFLE(1, 0, 1, 0)),
                                   _mm512_shuffle_ps(u[0], u[1], _MM_SHUFFLE(3, 2, 3, 2)));
    const __m512 r = _mm512_add_ps(_mm512_shuffle_ps(s, s, _MM_SHUFFLE(2, 0, 2, 0)),
                                   _mm512_shuffle_ps(s, s, _MM_SHUFFLE(3, 1, 3, 1)));
    return _mm512_permutexvar_ps(_mm512_set_epi32(15, 14, 11, 10, 7, 6, 3, 2, 13, 9, 5, 1, 12, 8, 4, 0), r);
}

/* ----------------------------------------------------------------------------------------------- operands */
static inline int pad32(int n) { return (n + 31) / 32 * 32; }

/* bf16 values from one bf16 operand row to the next: pad32(width) and one cache line more, so that the 16 rows of
 * a tile do not share one L1 set (at width 2048 they would lie exactly 4 KiB apart) */
static inline int bf16_stride(int width) { return pad32(width) + 32; }

/* Rows a step writes: float32 [M, width], or bf16 [M, bf16_stride(width)] (the AMX block's product inputs,
 * written directly by the step before the product; columns width .. pad32(width) stay zero) */
typedef struct {
    void *rows;
    int bf16;
} operand;

static inline operand float_rows(float *rows) { return (operand){rows, 0}; }

/* `o` from row `row` on */
static inline operand operand_rows(operand o, int width, int64_t row) {
    return o.bf16 ? (operand){(uint16_t *)o.rows + row * bf16_stride(width), 1}
                  : (operand){(float *)o.rows + row * width, 0};
}

/* where row `row`, column `col` of `o` (of `width` columns) lies */
static inline void *operand_at(operand o, int width, int64_t row, int col) {
    return o.bf16 ? (void *)((uint16_t *)o.rows + row * bf16_stride(width) + col)
                  : (void *)((float *)o.rows + row * width + col);
}

/* v's lanes `m` to at[0 .. 16), float32 or rounded to bf16 (nearest even) */
static inline void store16(void *at, int bf16, __m512 v, __mmask16 m) {
#ifdef __AVX512BF16__
    if (bf16) {
        _mm256_mask_storeu_epi16(at, m, (__m256i)_mm512_cvtneps_pbh(v));
        return;
    }
#endif
    _mm512_mask_storeu_ps(at, m, v);
}

/* ------------------------------------------------------------------------------------------------- linear */
/* Stores one row's 32 panel columns (masks m0, m1: the real ones) after the epilogue, at y (float32 or bf16). */
static inline void finish_row(__m512 lo, __m512 hi, const float *res, void *y, int y_bf16, __mmask16 m0,
                              __mmask16 m1, enum epilogue epi) {
    if (epi == GELU) {
        lo = gelu16(lo);
        hi = gelu16(hi);
    } else if (epi == RESIDUAL) {
        lo = _mm512_add_ps(lo, _mm512_maskz_loadu_ps(m0, res));
        hi = _mm512_add_ps(hi, _mm512_maskz_loadu_ps(m1, res + 16));
    }
    store16(y, y_bf16, lo, m0);
    store16(y_bf16 ? (void *)((uint16_t *)y + 16) : (void *)((float *)y + 16), y_bf16, hi, m1);
}

/* One panel (32 columns, `cols` of them real) times `m` <= 8 rows of x [.., K]; y, res [.., N]. Always inlined
 * with a literal `m`, so the accumulators stay in registers. */
static inline __attribute__((always_inline)) void panel_rows(
    const float *x, int K, const int m, const float *w, const float *b, const float *res, float *y, int N,
    int cols, enum epilogue epi) {
    __m512 lo[ROWS], hi[ROWS];
    const __m512 b0 = _mm512_loadu_ps(b), b1 = _mm512_loadu_ps(b + 16);
    for (int i = 0; i < m; i++) { lo[i] = b0; hi[i] = b1; }
    for (int k = 0; k < K; k++) {
        const float *wk = w + (int64_t)PANEL * k;
        PREFETCH_128(wk);
        const __m512 w0 = _mm512_loadu_ps(wk), w1 = _mm512_loadu_ps(wk + 16);
        for (int i = 0; i < m; i++) {
            const __m512 xv = _mm512_set1_ps(x[(int64_t)i * K + k]);
            lo[i] = _mm512_fmadd_ps(xv, w0, lo[i]);
            hi[i] = _mm512_fmadd_ps(xv, w1, hi[i]);
        }
    }
    const __mmask16 m0 = first(cols), m1 = cols > 16 ? first(cols - 16) : 0;
    for (int i = 0; i < m; i++)
        finish_row(lo[i], hi[i], res ? res + (int64_t)i * N : 0, y + (int64_t)i * N, 0, m0, m1, epi);
}

/* Panels [first_panel, end_panel) of y [M, N] = epilogue(x [M, K] W^T + b); with RESIDUAL, y = res + x W^T + b
 * (res may be y itself). */
static void linear_panels(const dynfly_panels *layer, const void *x_rows, const float *res, operand y_rows, int M,
                          enum epilogue epi, int first_panel, int end_panel) {
    const int K = layer->in, N = layer->out;
    const float *x = x_rows;
    float *y = y_rows.rows;
    for (int p = first_panel; p < end_panel; p++) {
        const int cols = N - p * PANEL < PANEL ? N - p * PANEL : PANEL;
        const int64_t col = (int64_t)p * PANEL;
        const float *w = (const float *)layer->w + col * K, *b = layer->b + col;
        for (int r = 0; r < M; r += ROWS) {
            const float *xr = x + (int64_t)r * K, *rr = res ? res + (int64_t)r * N + col : 0;
            float *yr = y + (int64_t)r * N + col;
            switch (M - r < ROWS ? M - r : ROWS) {
#define ROWS_CASE(m) case m: panel_rows(xr, K, m, w, b, rr, yr, N, cols, epi); break;
                ROWS_CASE(8) ROWS_CASE(7) ROWS_CASE(6) ROWS_CASE(5) ROWS_CASE(4) ROWS_CASE(3) ROWS_CASE(2)
                ROWS_CASE(1)
#undef ROWS_CASE
            }
        }
    }
}

/* ------------------------------------------------------------------------------------------------ threads */
/* A product over panels [first_panel, end_panel) of its columns; x is float32 rows or the bf16 rows of the AMX path */
typedef void (*panel_range)(const dynfly_panels *layer, const void *x, const float *res, operand y, int M,
                            enum epilogue epi, int first_panel, int end_panel);

/* run(...) over all panels, split over `threads` OpenMP threads. The library is linked against libgomp.so.1, the
 * soname of the runtime PyTorch loads first, so these are torch's own intra-op threads: they neither compete
 * with torch's spinning workers nor behave differently from torch's kernels after a fork. */
static void over_threads(panel_range run, const dynfly_panels *layer, const void *x, const float *res, operand y,
                         int M, enum epilogue epi, int threads) {
    const int panels = (layer->out + PANEL - 1) / PANEL;
    const int parts = threads < panels ? threads : panels;
    if (parts <= 1) {
        run(layer, x, res, y, M, epi, 0, panels);
        return;
    }
#pragma omp parallel num_threads(parts)
    {
        const int part = omp_get_thread_num(), count = omp_get_num_threads();
        run(layer, x, res, y, M, epi, (int)((int64_t)panels * part / count),
            (int)((int64_t)panels * (part + 1) / count));
    }
}

static void linear(const dynfly_panels *layer, const float *x, const float *res, float *y, int M, enum epilogue epi,
                   int threads) {
    over_threads(linear_panels, layer, x, res, float_rows(y), M, epi, threads);
}

/* ------------------------------------------------------------------------------------- norm and attention */
/* out [M, d] = (x - mean) / sqrt(var + eps) per row (biased variance, two passes as torch's layer_norm) */
static void normalise_rows(const float *x, operand out, int M, int d, float eps) {
    for (int r = 0; r < M; r++) {
        const float *xr = x + (int64_t)r * d;
        __m512 sum = _mm512_setzero_ps();
        for (int i = 0; i < d; i += 16) sum = _mm512_add_ps(sum, _mm512_maskz_loadu_ps(first(d - i), xr + i));
        const __m512 mean = _mm512_set1_ps(_mm512_reduce_add_ps(sum) / d);
        __m512 sq = _mm512_setzero_ps();
        for (int i = 0; i < d; i += 16) {
            const __mmask16 m = first(d - i);
            const __m512 c = _mm512_maskz_sub_ps(m, _mm512_maskz_loadu_ps(m, xr + i), mean);
            sq = _mm512_fmadd_ps(c, c, sq);
        }
        const __m512 scale = _mm512_set1_ps(1.0f / sqrtf(_mm512_reduce_add_ps(sq) / d + eps));
        for (int i = 0; i < d; i += 16) {
            const __mmask16 m = first(d - i);
            store16(operand_at(out, d, r, i), out.bf16,
                    _mm512_mul_ps(_mm512_sub_ps(_mm512_maskz_loadu_ps(m, xr + i), mean), scale), m);
        }
    }
}

/* Softmax attention of each sample's `tokens` rows over themselves, per head, for samples [first_sample,
 * end_sample). qkv [M, 3 d] (q | k | v, heads side by side in each), out [M, d]; `scores` has room for `tokens`
 * floats (rounded up to 16). */
static void attention(const float *qkv, operand out, int first_sample, int end_sample, int tokens, int d, int heads,
                      float *scores) {
    const int dh = d / heads;
    const float scale = 1.0f / sqrtf((float)dh);
    for (int s = first_sample; s < end_sample; s++) {
        const float *base = qkv + (int64_t)s * tokens * 3 * d;
        for (int h = 0; h < heads; h++) {
            for (int i = 0; i < tokens; i++) {
                const float *q = base + (int64_t)i * 3 * d + h * dh;
                /* scores of eight keys at a time: q . k_j in 16-lane partial sums, reduced together */
                for (int j0 = 0; j0 < tokens; j0 += 8) {
                    __m512 acc[8];
                    for (int j = 0; j < 8; j++) acc[j] = _mm512_setzero_ps();
                    for (int c = 0; c < dh; c += 16) {
                        const __mmask16 m = first(dh - c);
                        const __m512 qc = _mm512_maskz_loadu_ps(m, q + c);
                        for (int j = 0; j < 8; j++) {
                            const float *k = base + (int64_t)(j0 + j) * 3 * d + d + h * dh + c;
                            acc[j] = _mm512_fmadd_ps(qc, _mm512_maskz_loadu_ps(j0 + j < tokens ? m : 0, k), acc[j]);
                        }
                    }
                    _mm512_mask_storeu_ps(scores + j0, first(tokens - j0 < 8 ? tokens - j0 : 8),
                                          _mm512_mul_ps(reduce_add_8(acc), _mm512_set1_ps(scale)));
                }
                float top = -INFINITY;
                for (int j = 0; j < tokens; j++) top = scores[j] > top ? scores[j] : top;
                float total = 0.0f;
                for (int j = 0; j < tokens; j += 16) {
                    const __mmask16 m = first(tokens - j);
                    const __m512 e = exp16(_mm512_sub_ps(_mm512_maskz_loadu_ps(m, scores + j), _mm512_set1_ps(top)));
                    _mm512_mask_storeu_ps(scores + j, m, e);
                    total += _mm512_mask_reduce_add_ps(m, e);
                }
                const int64_t row = (int64_t)s * tokens + i;
                for (int c = 0; c < dh; c += 16) {
                    const __mmask16 m = first(dh - c);
                    __m512 acc = _mm512_setzero_ps();
                    for (int j = 0; j < tokens; j++)
                        acc = _mm512_fmadd_ps(_mm512_set1_ps(scores[j]),
                                              _mm512_maskz_loadu_ps(m, base + (int64_t)j * 3 * d + 2 * d + h * dh + c),
                                              acc);
                    const __m512 weighted = _mm512_mul_ps(acc, _mm512_set1_ps(1.0f / total));
                    store16(operand_at(out, d, row, h * dh + c), out.bf16, weighted, m);
                }
            }
        }
    }
}

/* ----------------------------------------------------------------------------------------------- scratch */
/* A block's intermediates are megabytes at a few hundred rows; allocated afresh per call they cost their page
 * faults every time (a tenth of a 512-row bf16 block). Each calling thread keeps one growing buffer instead, in
 * transparent huge pages where the kernel allows them, unmapped when the thread exits. */
#define HUGE_PAGE (2u << 20)

typedef struct {
    void *at;
    size_t bytes;
} scratch_buffer;

static pthread_key_t scratch_key;
static pthread_once_t scratch_once = PTHREAD_ONCE_INIT;

static void drop_scratch(void *buffer) {
    scratch_buffer *b = buffer;
    munmap(b->at, b->bytes);
    free(b);
}

static void make_scratch_key(void) { pthread_key_create(&scratch_key, drop_scratch); }

/* this thread's scratch of at least `bytes` (its contents undefined), or NULL where memory ran out */
static void *thread_scratch(size_t bytes) {
    pthread_once(&scratch_once, make_scratch_key);
    scratch_buffer *b = pthread_getspecific(scratch_key);
    if (b && b->bytes >= bytes) return b->at;
    const size_t size = (bytes + HUGE_PAGE - 1) / HUGE_PAGE * HUGE_PAGE;
    void *at = mmap(0, size, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (at == MAP_FAILED) return 0;
    madvise(at, size, MADV_HUGEPAGE);
    if (!b && !(b = calloc(1, sizeof *b))) {
        munmap(at, size);
        return 0;
    }
    if (b->at) munmap(b->at, b->bytes);
    b->at = at;
    b->bytes = size;
    pthread_setspecific(scratch_key, b);
    return at;
}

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

/* floats for the scores of one sample's attention */
static int64_t scores_floats(int tokens) { return (tokens + 15) / 16 * 16; }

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

/* attention over `samples` samples split over `parts` threads; `scores` has scores_floats(tokens) per thread */
static void attention_samples(const float *qkv, operand out, int samples, int tokens, int d, int heads, float *scores,
                              int parts) {
#pragma omp parallel num_threads(parts) if (parts > 1)
    {
        const int part = omp_get_thread_num(), count = omp_get_num_threads();
        attention(qkv, out, (int)((int64_t)samples * part / count), (int)((int64_t)samples * (part + 1) / count),
                  tokens, d, heads, scores + part * scores_floats(tokens));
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
/* ------------------------------------------------------------------------------------------ bf16 on AMX */
/* bf16 weights as AMX B tiles, [2 ceil(N / 32)][K32 / 32][16 k-pairs][16 columns][2] (K32: K rounded up to 32,
 * zero-padded like the columns): each 16-column group's tiles follow each other 1 KiB apart, so a panel of 32
 * columns streams two sequential runs. The residual stream and qkv stay float32; the rows each product multiplies
 * are written as bf16 (nearest even) by the step before it, and multiply into float32 tile accumulators. */
#define ARCH_REQ_XCOMP_PERM 0x1023
#define XFEATURE_XTILEDATA 18
#define TILE_ROWS 16
#define TILE_BYTES 1024
/* k blocks of 32 (32 KiB of a panel's weights) per pass over the panels, where a product has more */
#define K_CHUNK_BLOCKS 16
/* rows of a bf16 block per pass (rounded down to whole samples) */
#define BF16_CHUNK_ROWS 512

typedef struct {
    uint8_t palette, start_row, reserved[14];
    uint16_t colsb[16];
    uint8_t rows[16];
} tile_config;

/* tmm0, tmm1: the two column groups' m x 16 float32 accumulators; tmm2: m rows x 32 bf16 of x; tmm3, tmm4: the
 * groups' 16 k-pairs x 16 columns of weights */
static void configure_tiles(int m) {
    tile_config cfg = {0};
    cfg.palette = 1;
    for (int t = 0; t < 5; t++) {
        cfg.rows[t] = t < 3 ? m : 16;
        cfg.colsb[t] = 64;
    }
    _tile_loadconfig(&cfg);
}

/* y = res + b over panel p's real columns, rows [0, M) (res may be y) */
static void add_bias_panel(const dynfly_panels *layer, const float *res, float *y, int M, int p) {
    const int N = layer->out, cols = N - p * PANEL < PANEL ? N - p * PANEL : PANEL;
    const __mmask16 m0 = first(cols), m1 = first(cols - 16);
    const __m512 b0 = _mm512_loadu_ps(layer->b + p * PANEL), b1 = _mm512_loadu_ps(layer->b + p * PANEL + 16);
    for (int64_t r = 0; r < M; r++) {
        const int64_t at = r * N + p * PANEL;
        _mm512_mask_storeu_ps(y + at, m0, _mm512_add_ps(_mm512_maskz_loadu_ps(m0, res + at), b0));
        _mm512_mask_storeu_ps(y + at + 16, m1, _mm512_add_ps(_mm512_maskz_loadu_ps(m1, res + at + 16), b1));
    }
}

/* tmm0, tmm1 += x's tile rows (`stride` bf16 apart) times the two column groups' weight tiles w0, w1, over k blocks
 * [k0, k1) of 32 */
static inline void multiply_tiles(const uint16_t *x, int stride, const uint16_t *w0, const uint16_t *w1, int k0,
                                  int k1) {
    for (int kb = k0; kb < k1; kb++) {
        const int64_t k = (int64_t)kb * (TILE_BYTES / 2);
        _mm_prefetch((const char *)(w0 + k) + PREFETCH_L2_BYTES, _MM_HINT_T1);
        _mm_prefetch((const char *)(w1 + k) + PREFETCH_L2_BYTES, _MM_HINT_T1);
        _tile_loadd(2, x + kb * 32, stride * 2);
        _tile_loadd(3, w0 + k, 64);
        _tile_loadd(4, w1 + k, 64);
        _tile_dpbf16ps(0, 2, 3);
        _tile_dpbf16ps(1, 2, 4);
    }
}

static inline void configure_for(int m, int *configured) {
    if (m != *configured) {
        configure_tiles(m);
        *configured = m;
    }
}

/* A row block's accumulators, stored to `c` ([m][PANEL] float32), waiting for their vector epilogue */
typedef struct {
    const float *c;
    int row, m, panel, done;
} stored_block;

/* row `b->done` of the stored block (bias included) through the epilogue into y */
static inline void finish_next_row(const dynfly_panels *layer, stored_block *b, const float *res, operand y,
                                   enum epilogue epi) {
    const int N = layer->out, col = b->panel * PANEL, cols = N - col < PANEL ? N - col : PANEL, i = b->done++;
    const int64_t row = b->row + i;
    finish_row(_mm512_loadu_ps(b->c + i * PANEL), _mm512_loadu_ps(b->c + i * PANEL + 16),
               res ? res + row * N + col : 0, operand_at(y, N, row, col), y.bf16, first(cols), first(cols - 16), epi);
}

/* multiply_tiles over all k blocks, with the rows of the previous block's epilogue spread between the k steps:
 * the vector work runs while the tile unit works on this block instead of after it */
static inline void multiply_tiles_finishing(const uint16_t *x, int stride, const uint16_t *w0, const uint16_t *w1,
                                            int blocks, const dynfly_panels *layer, stored_block *waiting,
                                            const float *res, operand y, enum epilogue epi) {
    for (int kb = 0; kb < blocks; kb++) {
        multiply_tiles(x, stride, w0, w1, kb, kb + 1);
        if (waiting->done < waiting->m) finish_next_row(layer, waiting, res, y, epi);
    }
    while (waiting->done < waiting->m) finish_next_row(layer, waiting, res, y, epi);
}

/* Whole panels [first_panel, end_panel) of a float32 PLAIN or RESIDUAL product, accumulated in y over chunks of
 * K_CHUNK_BLOCKS k blocks, each chunk passing every panel: the chunk's columns of x (rows x 1 KiB) stay in L2
 * instead of all of x (2 MiB at 512 rows of K = 2048) being read again from L3 for every panel. */
static void amx_panels_in_k_chunks(const dynfly_panels *layer, const uint16_t *x, const float *res, float *y, int M,
                                   enum epilogue epi, int first_panel, int end_panel, int *configured) {
    const int N = layer->out, blocks = pad32(layer->in) / 32, stride = bf16_stride(layer->in);
    const uint16_t *w = layer->w;
    if (epi == RESIDUAL)
        for (int p = first_panel; p < end_panel; p++) add_bias_panel(layer, res, y, M, p);
    for (int k0 = 0; k0 < blocks; k0 += K_CHUNK_BLOCKS) {
        const int k1 = blocks < k0 + K_CHUNK_BLOCKS ? blocks : k0 + K_CHUNK_BLOCKS;
        for (int p = first_panel; p < end_panel; p++) {
            const uint16_t *w0 = w + (int64_t)2 * p * blocks * (TILE_BYTES / 2);
            const uint16_t *w1 = w0 + (int64_t)blocks * (TILE_BYTES / 2);
            for (int r = 0; r < M; r += TILE_ROWS) {
                const int64_t at = (int64_t)r * N + p * PANEL;
                configure_for(M - r < TILE_ROWS ? M - r : TILE_ROWS, configured);
                if (epi == RESIDUAL || k0 > 0) {
                    _tile_loadd(0, y + at, N * 4);
                    _tile_loadd(1, y + at + 16, N * 4);
                } else {
                    _tile_loadd(0, layer->b + p * PANEL, 0);
                    _tile_loadd(1, layer->b + p * PANEL + 16, 0);
                }
                multiply_tiles(x + (int64_t)r * stride, stride, w0, w1, k0, k1);
                _tile_stored(0, y + at, N * 4);
                _tile_stored(1, y + at + 16, N * 4);
            }
        }
    }
}

/* The accumulators start from the bias (a tile load with row stride 0) or, with RESIDUAL, from y = res + b;
 * where nothing but a store follows (float32 output, a whole panel) they are stored into y directly, else
 * through `c` and the vector epilogue. */
static void amx_panels(const dynfly_panels *layer, const void *x_rows, const float *res, operand y, int M,
                       enum epilogue epi, int first_panel, int end_panel) {
    const int K32 = pad32(layer->in), stride = bf16_stride(layer->in), N = layer->out, blocks = K32 / 32;
    const uint16_t *x = x_rows, *w = layer->w;
    float c[2][TILE_ROWS * PANEL]; /* the block being stored and the one waiting for its epilogue */
    stored_block waiting = {c[1], 0, 0, 0, 0};
    int configured = 0, p = first_panel;
    const int whole_end = N / PANEL < end_panel ? N / PANEL : end_panel;
    if (blocks > K_CHUNK_BLOCKS && !y.bf16 && epi != GELU && p < whole_end) {
        amx_panels_in_k_chunks(layer, x, res, y.rows, M, epi, p, whole_end, &configured);
        p = whole_end;
    }
    /* panels outer, rows inner: a panel's tiles (K32 x 32 bf16) stay in L2 while every row block passes */
    for (; p < end_panel; p++) {
        const uint16_t *w0 = w + (int64_t)2 * p * blocks * (TILE_BYTES / 2);
        const uint16_t *w1 = w0 + (int64_t)blocks * (TILE_BYTES / 2);
        const int cols = N - p * PANEL < PANEL ? N - p * PANEL : PANEL;
        const int direct = cols == PANEL && epi == PLAIN && !y.bf16;
        float *yf = y.rows;
        for (int r = 0; r < M; r += TILE_ROWS) {
            const int m = M - r < TILE_ROWS ? M - r : TILE_ROWS;
            const int64_t at = (int64_t)r * N + p * PANEL;
            configure_for(m, &configured);
            _tile_loadd(0, layer->b + p * PANEL, 0);
            _tile_loadd(1, layer->b + p * PANEL + 16, 0);
            if (direct) {
                multiply_tiles(x + (int64_t)r * stride, stride, w0, w1, 0, blocks);
                _tile_stored(0, yf + at, N * 4);
                _tile_stored(1, yf + at + 16, N * 4);
                continue;
            }
            multiply_tiles_finishing(x + (int64_t)r * stride, stride, w0, w1, blocks, layer, &waiting, res, y, epi);
            float *to = (float *)(waiting.c == c[0] ? c[1] : c[0]);
            _tile_stored(0, to, PANEL * 4);
            _tile_stored(1, to + 16, PANEL * 4);
            waiting = (stored_block){to, r, m, p, 0};
        }
    }
    while (waiting.done < waiting.m) finish_next_row(layer, &waiting, res, y, epi);
    _tile_release();
}

static void amx_product(const dynfly_panels *layer, operand x, const float *res, operand y, int M,
                        enum epilogue epi, int threads) {
    over_threads(amx_panels, layer, x.rows, res, y, M, epi, threads);
}

/* 1 where this process may use AMX tiles (asked of the kernel once), else 0 */
int dynfly_amx_ready(void) { return syscall(SYS_arch_prctl, ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA) == 0; }

/* bf16 values -> float32 (exact) */
static void widen_bf16(const uint16_t *x, float *out, int64_t n) {
    for (int64_t i = 0; i < n; i += 16) {
        const __mmask16 m = first((int)(n - i > 16 ? 16 : n - i));
        const __m512i wide = _mm512_cvtepu16_epi32(_mm256_maskz_loadu_epi16(m, x + i));
        _mm512_mask_storeu_ps(out + i, m, _mm512_castsi512_ps(_mm512_slli_epi32(wide, 16)));
    }
}

/* float32 values -> bf16 (nearest even) */
static void round_bf16(const float *x, uint16_t *out, int64_t n) {
    for (int64_t i = 0; i < n; i += 16) {
        const __mmask16 m = first((int)(n - i > 16 ? 16 : n - i));
        _mm256_mask_storeu_epi16(out + i, m, (__m256i)_mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(m, x + i)));
    }
}

/* zeroes columns width .. pad32(width) of bf16 operand rows (the tiles multiply them) */
static void zero_padding(uint16_t *rows, int M, int width) {
    for (int64_t r = 0; r < M; r++)
        for (int i = width; i < pad32(width); i++) rows[r * bf16_stride(width) + i] = 0;
}

/* The block on bf16 rows x -> out [M, d] with bf16 AMX weights (dynfly_amx_ready() first); the residual stream,
 * norms, attention and GELU in float32. Rows go through in chunks of whole samples, about BF16_CHUNK_ROWS each:
 * a chunk's rows stay in L2 while the weights pass (at 2048 rows in one piece they would not, and the block ran
 * 30% slower than oneDNN's products). Returns 0, or -1 where scratch memory could not be allocated. */
int dynfly_encoder_block_bf16(const dynfly_block *blk, const uint16_t *x, uint16_t *out, int M, int tokens,
                              int threads) {
    const int d = blk->dim, hidden = blk->fc1.out;
    const int chunk = tokens < BF16_CHUNK_ROWS ? BF16_CHUNK_ROWS / tokens * tokens : tokens;
    const int rows = M < chunk ? M : chunk;
    const int64_t floats = (int64_t)rows * 5 * d + scores_floats(tokens) * threads;
    const int64_t halves = (int64_t)rows * (bf16_stride(d) + bf16_stride(hidden));
    float *scratch = thread_scratch(sizeof(float) * floats + sizeof(uint16_t) * halves);
    if (!scratch) return -1;
    float *xf = scratch, *o = xf + (int64_t)rows * d, *qkv = o + (int64_t)rows * d;
    float *scores = qkv + (int64_t)rows * 3 * d;
    uint16_t *h = (uint16_t *)(scores + scores_floats(tokens) * threads), *f = h + (int64_t)rows * bf16_stride(d);
    zero_padding(h, rows, d);
    zero_padding(f, rows, hidden);
    const block_scratch t = {{h, 1}, {h, 1}, {f, 1}, qkv, scores};
    for (int r = 0; r < M; r += chunk) {
        const int m = M - r < chunk ? M - r : chunk;
        widen_bf16(x + (int64_t)r * d, xf, (int64_t)m * d);
        block_rows(blk, xf, o, m, tokens, threads, amx_product, t);
        round_bf16(o, out + (int64_t)r * d, (int64_t)m * d);
    }
    return 0;
}

/* ------------------------------------------------------------------------ bf16 between oneDNN products */
/* Beyond the rows where the block above wins, a bf16 block runs its products on oneDNN; its attention, which
 * PyTorch's bf16 SDPA is slow at for a few tokens per sample, runs here in float32, split over samples. */

/* out [M, d] = attention (as in the block) of bf16 rows qkv [M, 3 d], `tokens` rows per sample; each sample
 * widened to float32 and its output rounded to bf16 once. Returns 0, or -1 without scratch memory. */
int dynfly_attention_bf16(const uint16_t *qkv, uint16_t *out, int M, int tokens, int d, int heads, int threads) {
    const int samples = M / tokens;
    const int64_t per_thread = (int64_t)tokens * 4 * d + scores_floats(tokens);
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

/* out [M, d] = the block applied to rows x [M, d] (`tokens` rows per sample, sample-major), its products on
 * `threads` threads. Returns 0, or -1 where scratch memory could not be allocated (out untouched). */
int dynfly_encoder_block_f32(const dynfly_block *blk, const float *x, float *out, int M, int tokens, int threads) {
    const int d = blk->dim, hidden = blk->fc1.out;
    float *scratch = thread_scratch(sizeof(float) * ((int64_t)M * (5 * d + hidden) + scores_floats(tokens) * threads));
    if (!scratch) return -1;
    float *h = scratch, *qkv = h + (int64_t)M * d, *a = qkv + (int64_t)M * 3 * d, *f = a + (int64_t)M * d;
    const block_scratch t = {float_rows(h), float_rows(a), float_rows(f), qkv, f + (int64_t)M * hidden};
    block_rows(blk, x, out, M, tokens, threads, float32_product, t);
    return 0;
}
