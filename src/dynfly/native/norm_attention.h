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

/* floats of scratch one thread's attention needs: the softmax weights [tokens][pad16(tokens)], 16-lane
 * accumulators per query and the queries' 1 / sums */
static inline int64_t attention_floats(int tokens) {
    const int64_t padded = (tokens + 15) / 16 * 16;
    return tokens * (padded + 16) + padded;
}

/* Softmax attention of each sample's `tokens` rows over themselves, per head, for samples [first_sample,
 * end_sample). qkv [M, 3 d] (q | k | v, heads side by side in each), out [M, d]; `scratch` has
 * attention_floats(tokens) floats. Per head: every query's unnormalised weights e^(s - max) first, then the
 * values, eight keys' 16-lane slices at a time in registers, into every query's accumulator. */
static void attention(const float *qkv, operand out, int first_sample, int end_sample, int tokens, int d, int heads,
                      float *scratch) {
    const int dh = d / heads, padded = (tokens + 15) / 16 * 16;
    const float scale = 1.0f / sqrtf((float)dh);
    float *weights = scratch, *inverse = weights + (int64_t)tokens * padded, *acc = inverse + padded;
    for (int s = first_sample; s < end_sample; s++) {
        const float *base = qkv + (int64_t)s * tokens * 3 * d;
        for (int h = 0; h < heads; h++) {
            for (int i = 0; i < tokens; i++) {
                const float *q = base + (int64_t)i * 3 * d + h * dh;
                float *scores = weights + (int64_t)i * padded;
                /* scores of eight keys at a time: q . k_j in 16-lane partial sums, reduced together */
                for (int j0 = 0; j0 < tokens; j0 += 8) {
                    __m512 dots[8];
                    for (int j = 0; j < 8; j++) dots[j] = _mm512_setzero_ps();
                    for (int c = 0; c < dh; c += 16) {
                        const __mmask16 m = first(dh - c);
                        const __m512 qc = _mm512_maskz_loadu_ps(m, q + c);
                        for (int j = 0; j < 8; j++) {
                            const float *k = base + (int64_t)(j0 + j) * 3 * d + d + h * dh + c;
                            dots[j] = _mm512_fmadd_ps(qc, _mm512_maskz_loadu_ps(j0 + j < tokens ? m : 0, k), dots[j]);
                        }
                    }
                    _mm512_mask_storeu_ps(scores + j0, first(tokens - j0 < 8 ? tokens - j0 : 8),
                                          _mm512_mul_ps(reduce_add_8(dots), _mm512_set1_ps(scale)));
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
                inverse[i] = 1.0f / total;
            }
            for (int c = 0; c < dh; c += 16) {
                const __mmask16 m = first(dh - c);
                for (int j0 = 0; j0 < tokens; j0 += 8) {
                    const int keys = tokens - j0 < 8 ? tokens - j0 : 8;
                    __m512 v[8];
                    for (int j = 0; j < 8; j++)
                        v[j] = _mm512_maskz_loadu_ps(j < keys ? m : 0,
                                                     base + (int64_t)(j0 + j) * 3 * d + 2 * d + h * dh + c);
                    for (int i = 0; i < tokens; i++) {
                        const float *e = weights + (int64_t)i * padded + j0;
                        __m512 a = j0 ? _mm512_loadu_ps(acc + 16 * i) : _mm512_setzero_ps();
                        for (int j = 0; j < keys; j++) a = _mm512_fmadd_ps(_mm512_set1_ps(e[j]), v[j], a);
                        _mm512_storeu_ps(acc + 16 * i, a);
                    }
                }
                for (int i = 0; i < tokens; i++)
                    store16(operand_at(out, d, (int64_t)s * tokens + i, h * dh + c), out.bf16,
                            _mm512_mul_ps(_mm512_loadu_ps(acc + 16 * i), _mm512_set1_ps(inverse[i])), m);
            }
        }
    }
}
