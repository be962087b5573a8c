/* pool — a fixed pthread worker pool with a lock-free job counter.
 *
 * One run = one batch of `count` jobs. The owner publishes the batch under the
 * mutex (fn, ctx, count, a fresh epoch) and wakes the workers; then every
 * thread, the owner included, claims job indices from `next` with a
 * compare-and-swap until the counter passes `count`. No lock is taken per job.
 *
 * A run ends when its jobs have finished, not when every worker has checked
 * in: a worker the OS has not scheduled yet (another process on its core, a
 * slow wake-up) costs the frame nothing once the others have claimed every
 * job. So a worker that wakes late must not claim from a later run with an
 * earlier run's fn: `next` carries the run's epoch (low 32 bits) in its high
 * half, and a claim succeeds only while that tag is the epoch the worker read
 * fn and ctx under. A thread that runs out of claims adds the jobs it
 * finished to `finished` (acq_rel, once per run); the owner returns once it
 * reads `count` there (acquire), so every job's writes happen-before pool_run
 * returns. The thread whose add completes the count wakes the owner under the
 * mutex.
 *
 * Between runs workers sleep on `wake` (no spinning). The pool lives in the
 * arena given to pool_create; the threads are joined by pool_destroy. */
#include "pool.h"

#include "plat_thread.h"

#include <pthread.h>
#include <stdatomic.h>
#include <string.h>

#define POOL_MAX_THREADS 256

struct pool {
    pthread_mutex_t mu;
    pthread_cond_t wake; /* owner -> workers: a new epoch or stop */
    pthread_cond_t done; /* last job -> owner: finished reached count */
    int nthreads;
    int started;
    int stop;
    uint64_t epoch;      /* guarded by mu */
    pool_job_fn fn;      /* guarded by mu (published with the epoch) */
    void *ctx;
    uint32_t count;
    /* The scanline queue: (epoch tag << 32) | the next unclaimed index. The
     * batch it indexes was published under mu before any thread could read
     * the tag, so claiming itself needs no ordering (relaxed). */
    _Atomic uint64_t next;
    _Atomic uint32_t finished; /* jobs of the current run that have returned, added by
                                  each thread when it runs out of claims */
    struct worker_arg {
        pool *p;
        uint32_t id;
    } args[POOL_MAX_THREADS];
    pthread_t threads[POOL_MAX_THREADS];
};

/* Claims the next job of the run tagged `tag`; 0 when that run has none left
 * (or is over). */
static int claim(pool *p, uint32_t tag, uint32_t count, uint32_t *index)
{
    uint64_t v = atomic_load_explicit(&p->next, memory_order_relaxed);
    for (;;) {
        if ((uint32_t)(v >> 32) != tag || (uint32_t)v >= count)
            return 0;
        if (atomic_compare_exchange_weak_explicit(&p->next, &v, v + 1, memory_order_relaxed,
                                                  memory_order_relaxed)) {
            *index = (uint32_t)v;
            return 1;
        }
    }
}

static void drain(pool *p, uint32_t tag, pool_job_fn fn, void *ctx, uint32_t count,
                  uint32_t worker)
{
    uint32_t i, ran = 0;
    while (claim(p, tag, count, &i)) {
        fn(ctx, i, worker);
        ran++;
    }
    /* one add per thread and run: the jobs this thread finished */
    if (ran && atomic_fetch_add_explicit(&p->finished, ran, memory_order_acq_rel) + ran == count) {
        pthread_mutex_lock(&p->mu); /* the owner checks finished under mu */
        pthread_cond_signal(&p->done);
        pthread_mutex_unlock(&p->mu);
    }
}

static void *worker_main(void *argp)
{
    struct worker_arg *arg = argp;
    pool *p = arg->p;
    uint64_t seen = 0;
    pthread_mutex_lock(&p->mu);
    for (;;) {
        while (!p->stop && p->epoch == seen)
            pthread_cond_wait(&p->wake, &p->mu);
        if (p->stop)
            break;
        seen = p->epoch;
        pool_job_fn fn = p->fn;
        void *ctx = p->ctx;
        uint32_t count = p->count;
        pthread_mutex_unlock(&p->mu);
        drain(p, (uint32_t)seen, fn, ctx, count, arg->id);
        pthread_mutex_lock(&p->mu);
    }
    pthread_mutex_unlock(&p->mu);
    return NULL;
}

vf_status pool_create(arena *a, int threads, pool **out, vf_err *e)
{
    *out = NULL;
    if (threads < 0 || threads > POOL_MAX_THREADS)
        return err_set(e, VF_ERR_RANGE, "pool: %d threads (0..%d allowed)", threads,
                       POOL_MAX_THREADS);
    pool *p = arena_push_zero(a, sizeof *p, 64);
    if (!p)
        return err_set(e, VF_ERR_NOMEM, "pool: %s", a->error);
    if (pthread_mutex_init(&p->mu, NULL) != 0 || pthread_cond_init(&p->wake, NULL) != 0 ||
        pthread_cond_init(&p->done, NULL) != 0)
        return err_set(e, VF_ERR_SYSTEM, "pool: cannot create a mutex");
    atomic_init(&p->next, 0);
    atomic_init(&p->finished, 0);
    p->nthreads = threads;
    for (int i = 0; i < threads; i++) {
        p->args[i].p = p;
        p->args[i].id = (uint32_t)i + 1;
        if (pthread_create(&p->threads[i], NULL, worker_main, &p->args[i]) != 0) {
            p->nthreads = i;
            pool_destroy(p);
            return err_set(e, VF_ERR_SYSTEM, "pool: cannot start worker %d of %d", i + 1,
                           threads);
        }
    }
    p->started = 1;
    *out = p;
    return VF_OK;
}

void pool_run(pool *p, pool_job_fn fn, void *ctx, uint32_t count)
{
    if (count == 0)
        return;
    if (!p || p->nthreads == 0 || count == 1) {
        for (uint32_t i = 0; i < count; i++)
            fn(ctx, i, 0);
        return;
    }
    pthread_mutex_lock(&p->mu);
    p->fn = fn;
    p->ctx = ctx;
    p->count = count;
    p->epoch++;
    uint32_t tag = (uint32_t)p->epoch;
    atomic_store_explicit(&p->finished, 0, memory_order_relaxed);
    atomic_store_explicit(&p->next, (uint64_t)tag << 32, memory_order_relaxed);
    pthread_cond_broadcast(&p->wake);
    pthread_mutex_unlock(&p->mu);

    drain(p, tag, fn, ctx, count, 0);

    if (atomic_load_explicit(&p->finished, memory_order_acquire) != count) {
        pthread_mutex_lock(&p->mu);
        while (atomic_load_explicit(&p->finished, memory_order_acquire) != count)
            pthread_cond_wait(&p->done, &p->mu);
        pthread_mutex_unlock(&p->mu);
    }
}

int pool_pin(pool *p)
{
    int n = 0;
    for (int i = 0; i < p->nthreads; i++)
        n += plat_thread_pin(p->threads[i], p->args[i].id) == 0;
    return n;
}

uint32_t pool_width(const pool *p) { return (uint32_t)p->nthreads + 1; }

void pool_destroy(pool *p)
{
    if (!p)
        return;
    pthread_mutex_lock(&p->mu);
    p->stop = 1;
    pthread_cond_broadcast(&p->wake);
    pthread_mutex_unlock(&p->mu);
    for (int i = 0; i < p->nthreads; i++)
        pthread_join(p->threads[i], NULL);
    p->nthreads = 0;
    pthread_cond_destroy(&p->done);
    pthread_cond_destroy(&p->wake);
    pthread_mutex_destroy(&p->mu);
}
