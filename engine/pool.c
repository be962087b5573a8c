/* pool — a fixed pthread worker pool with a lock-free job counter.
 *
 * One run = one batch of `count` jobs. The owner publishes the batch under the
 * mutex (fn, ctx, count, a fresh epoch) and wakes the workers; then every
 * thread, the owner included, claims job indices with one atomic fetch-add on
 * `next` until the counter passes `count`. No lock is taken per job. A worker
 * that runs out of jobs reports once per run under the mutex; the owner waits
 * until all have reported, so every job's writes happen-before pool_run
 * returns (the mutex unlock/lock pair orders them).
 *
 * Between runs workers sleep on `wake` (no spinning). The pool lives in the
 * arena given to pool_create; the threads are joined by pool_destroy. */
#include "pool.h"

#include <pthread.h>
#include <stdatomic.h>
#include <string.h>

#define POOL_MAX_THREADS 256

struct pool {
    pthread_mutex_t mu;
    pthread_cond_t wake; /* owner -> workers: a new epoch or stop */
    pthread_cond_t done; /* workers -> owner: pending reached 0 */
    int nthreads;
    int started;
    int stop;
    uint64_t epoch;      /* guarded by mu */
    int pending;         /* workers still in this epoch; guarded by mu */
    pool_job_fn fn;      /* guarded by mu (published with the epoch) */
    void *ctx;
    uint32_t count;
    /* The scanline queue: the next unclaimed job index. Relaxed is enough
     * for claiming (fetch_add hands out each value once); the batch it
     * indexes was published under mu before any thread could see it. */
    _Atomic uint32_t next;
    struct worker_arg {
        pool *p;
        uint32_t id;
    } args[POOL_MAX_THREADS];
    pthread_t threads[POOL_MAX_THREADS];
};

static void drain(pool *p, pool_job_fn fn, void *ctx, uint32_t count, uint32_t worker)
{
    for (;;) {
        uint32_t i = atomic_fetch_add_explicit(&p->next, 1, memory_order_relaxed);
        if (i >= count)
            break;
        fn(ctx, i, worker);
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
        drain(p, fn, ctx, count, arg->id);
        pthread_mutex_lock(&p->mu);
        if (--p->pending == 0)
            pthread_cond_signal(&p->done);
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
    if (p->nthreads == 0 || count == 1) {
        for (uint32_t i = 0; i < count; i++)
            fn(ctx, i, 0);
        return;
    }
    pthread_mutex_lock(&p->mu);
    p->fn = fn;
    p->ctx = ctx;
    p->count = count;
    atomic_store_explicit(&p->next, 0, memory_order_relaxed);
    p->pending = p->nthreads;
    p->epoch++;
    pthread_cond_broadcast(&p->wake);
    pthread_mutex_unlock(&p->mu);

    drain(p, fn, ctx, count, 0);

    pthread_mutex_lock(&p->mu);
    while (p->pending > 0)
        pthread_cond_wait(&p->done, &p->mu);
    pthread_mutex_unlock(&p->mu);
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
