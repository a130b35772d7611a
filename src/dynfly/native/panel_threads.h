/* A product's column panels split over torch's OpenMP threads. */
#pragma once

#include <omp.h>
#include "kernel_types.h"
#include "operands.h"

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
