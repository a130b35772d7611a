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

/* q . k_j * scale for the eight keys j0 .. j0 + 7 of one query (lanes 0-7; keys past `tokens` read as zero), in
 * 16-lane partial sums reduced together */
static inline __m512 scores_8(const float *base, const float *q, int j0, int tokens, int d, int h, int dh,
                              float scale) {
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
    return _mm512_mul_ps(reduce_add_8(dots), _mm512_set1_ps(scale));
}

/* lanes j and j ^ 4, j ^ 2, j ^ 1 of each group of eight combined by `op`: every lane of a group ends with the
 * group's max or sum, added in the pairs of _mm512_reduce_add_ps over the group (zeros in the other lanes) */
#define OVER_GROUPS_OF_8(op, v)                                                    \
    do {                                                                           \
        v = op(v, _mm512_shuffle_f32x4(v, v, _MM_SHUFFLE(2, 3, 0, 1)));           \
        v = op(v, _mm512_shuffle_ps(v, v, _MM_SHUFFLE(1, 0, 3, 2)));              \
        v = op(v, _mm512_shuffle_ps(v, v, _MM_SHUFFLE(2, 3, 0, 1)));              \
    } while (0)

/* Softmax weights of one head for samples of at most eight tokens, two queries per vector (lanes 0-7: query i,
 * 8-15: query i + 1), so that the maxima, exponentials and sums of all queries overlap instead of following one
 * another: the same floats as the one-query-at-a-time loop of attention(). */
static void softmax_pairs(const float *base, int tokens, int d, int h, int dh, float scale, float *weights,
                          int padded, float *inverse) {
    for (int i = 0; i < tokens; i += 2) {
        const int pair = i + 1 < tokens;
        const float *q = base + (int64_t)i * 3 * d + h * dh;
        __m512 s = _mm512_zextps256_ps512(_mm512_castps512_ps256(scores_8(base, q, 0, tokens, d, h, dh, scale)));
        if (pair) /* AVX-512F's 256-bit insert and extract (the float32 ones need AVX-512DQ) */
            s = _mm512_castpd_ps(_mm512_insertf64x4(
                _mm512_castps_pd(s), _mm512_castpd512_pd256(_mm512_castps_pd(
                                         scores_8(base, q + 3 * d, 0, tokens, d, h, dh, scale))), 1));
        const __mmask16 valid = (__mmask16)(first(tokens) | (pair ? first(tokens) << 8 : 0));
        __m512 top = _mm512_mask_blend_ps(valid, _mm512_set1_ps(-INFINITY), s);
        OVER_GROUPS_OF_8(_mm512_max_ps, top);
        const __m512 e = _mm512_maskz_mov_ps(valid, exp16(_mm512_sub_ps(s, top)));
        __m512 total = e;
        OVER_GROUPS_OF_8(_mm512_add_ps, total);
        const __m512 inv = _mm512_div_ps(_mm512_set1_ps(1.0f), total);
        _mm256_storeu_ps(weights + (int64_t)i * padded, _mm512_castps512_ps256(e));
        inverse[i] = _mm512_cvtss_f32(inv);
        if (pair) {
            _mm256_storeu_ps(weights + (int64_t)(i + 1) * padded,
                             _mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(e), 1)));
            inverse[i + 1] = _mm512_cvtss_f32(_mm512_shuffle_f32x4(inv, inv, _MM_SHUFFLE(3, 2, 3, 2)));
        }
    }
}

/* Softmax attention of each sample's `tokens` rows over themselves, per head, for samples [first_sample,
 * end_sample). qkv [M, 3 d] (q | k | v, heads side by side in each), out [M, d]; `scratch` has
 * attention_floats(tokens) floats. Per head: every query's unnormalised weights e^(s - max) first (two queries per
 * vector where a sample has at most eight tokens), then the values, eight keys' 16-lane slices at a time in
 * registers, into every query's accumulator. */
static void attention(const float *qkv, operand out, int first_sample, int end_sample, int tokens, int d, int heads,
                      float *scratch) {
    const int dh = d / heads, padded = (tokens + 15) / 16 * 16;
    const float scale = 1.0f / sqrtf((float)dh);
    float *weights = scratch, *inverse = weights + (int64_t)tokens * padded, *acc = inverse + padded;
    for (int s = first_sample; s < end_sample; s++) {
        const float *base = qkv + (int64_t)s * tokens * 3 * d;
        for (int h = 0; h < heads; h++) {
            if (tokens <= 8) {
                softmax_pairs(base, tokens, d, h, dh, scale, weights, padded, inverse);
            } else {
                for (int i = 0; i < tokens; i++) {
                    const float *q = base + (int64_t)i * 3 * d + h * dh;
                    float *scores = weights + (int64_t)i * padded;
                    for (int j0 = 0; j0 < tokens; j0 += 8)
                        _mm512_mask_storeu_ps(scores + j0, first(tokens - j0 < 8 ? tokens - j0 : 8),
                                              scores_8(base, q, j0, tokens, d, h, dh, scale));
                    float top = -INFINITY;
                    for (int j = 0; j < tokens; j++) top = scores[j] > top ? scores[j] : top;
                    float total = 0.0f;
                    for (int j = 0; j < tokens; j += 16) {
                        const __mmask16 m = first(tokens - j);
                        const __m512 e =
                            exp16(_mm512_sub_ps(_mm512_maskz_loadu_ps(m, scores + j), _mm512_set1_ps(top)));
                        _mm512_mask_storeu_ps(scores + j, m, e);
                        total += _mm512_mask_reduce_add_ps(m, e);
                    }
                    inverse[i] = 1.0f / total;
                }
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
