/* The block's layer norms (centre and scale) and its per-sample softmax attention. */
#pragma once

#include <math.h>
#include "operands.h"
#include "vector_math.h"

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
