/* Per-thread scratch that grows, is kept between calls and is unmapped at thread exit. */
#pragma once

#include <pthread.h>
#include <stdlib.h>
#include <sys/mman.h>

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
