/* bf16 products on AMX tiles (compiled where the CPU has AMX-BF16), and bf16 row conversions. */
#pragma once

#include <stdint.h>

#include "kernel_types.h"
#include "operands.h"
#include "panel_threads.h"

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
