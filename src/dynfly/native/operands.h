/* Where a step writes the rows a product reads (float32, or bf16 for AMX), and a product's epilogue. */
#pragma once

#include "kernel_types.h"
#include "vector_math.h"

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
#ifdef __AVX512BF16__
    if (y_bf16) { /* both halves rounded by one instruction and written by one store */
        const __mmask32 both = (__mmask32)m0 | (__mmask32)m1 << 16;
        _mm512_mask_storeu_epi16(y, both, (__m512i)_mm512_cvtne2ps_pbh(hi, lo));
        return;
    }
#endif
    store16(y, y_bf16, lo, m0);
    store16((float *)y + 16, y_bf16, hi, m1);
}
