/* float32 products on column panels with FMA, 8 rows at a time in registers. */
#pragma once

#include "kernel_types.h"
#include "operands.h"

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
