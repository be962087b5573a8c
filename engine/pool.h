/* pool — the fixed worker pool and its lock-free job queue.
 *
 * Workers are created once (pool_create) and joined once (pool_destroy).
 * pool_run(fn, ctx, count) runs fn(ctx, i, worker) for every i in [0, count)
 * exactly once: job indices are claimed from one atomic counter (the
 * scanline queue), the calling thread works too, and pool_run returns when
 * every job has finished. No allocation and no lock per job. Between runs the
 * workers sleep on a condition variable.
 *
 * `worker` is in [0, pool_width(p)): 0 is the calling thread. Use it to index
 * per-worker scratch. Results must not depend on which worker ran a job. */
#ifndef VF_POOL_H
#define VF_POOL_H

#include <stdint.h>

#include "arena.h"

typedef void (*pool_job_fn)(void *ctx, uint32_t index, uint32_t worker);
typedef struct pool pool;

/* threads: worker threads besides the caller (0 = everything inline).
 * The pool lives in arena a. Fails with VF_ERR_SYSTEM if a thread cannot be
 * started (the ones already started are joined). Call from one thread. */
vf_status pool_create(arena *a, int threads, pool **out, vf_err *e);

/* Binds worker w (1..threads) to CPU slot w of the calling thread's allowed
 * set (plat_thread_pin), leaving slot 0 to the caller: call it from the
 * owner before the owner pins itself. Returns the workers pinned. */
int pool_pin(pool *p);

/* Runs count jobs and waits for them. Call from the owner thread only; not
 * reentrant (a job must not call pool_run on the same pool). p NULL: the
 * jobs run in order on the calling thread, as worker 0. */
void pool_run(pool *p, pool_job_fn fn, void *ctx, uint32_t count);

/* Number of distinct `worker` values: threads + 1. */
uint32_t pool_width(const pool *p);

/* Stops and joins the workers. The arena memory stays the caller's. */
void pool_destroy(pool *p);

#endif
