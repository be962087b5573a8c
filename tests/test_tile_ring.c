/* Suite: tile_ring — LRU eviction order, pins, exhaustion, and concurrent
 * publish/acquire (run under TSan by `make sanitize`). */
#include <check.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#include "testutil.h"
#include "tile_ring.h"

static _Alignas(64) unsigned char mem[1 << 20];

static tile_ring *make_ring(uint32_t slots, size_t bytes)
{
    static arena a;
    vf_err e;
    tile_ring *r;
    arena_init(&a, mem, sizeof mem, "t");
    ck_assert_int_eq(tile_ring_create(&a, slots, bytes, &r, &e), VF_OK);
    return r;
}

static void load(tile_ring *r, uint64_t key, unsigned char fill)
{
    tile_ref ref;
    ck_assert_int_eq(tile_ring_claim(r, key, &ref), RING_CLAIMED);
    ck_assert_int_eq(tile_ring_state(r, key), TILE_LOADING);
    memset(ref.data, fill, tile_ring_slot_bytes(r));
    tile_ring_publish(r, &ref);
}

START_TEST(publish_then_acquire)
{
    tile_ring *r = make_ring(4, 256);
    uint64_t k = tile_key(2, 5, 7);
    tile_ref ref;
    ck_assert_int_eq(tile_ring_acquire(r, k, &ref), 0);
    ck_assert_int_eq(tile_ring_claim(r, k, &ref), RING_CLAIMED);
    ck_assert_int_eq(tile_ring_acquire(r, k, &ref), 0); /* loading: not visible */
    tile_ref again;
    ck_assert_int_eq(tile_ring_claim(r, k, &again), RING_PRESENT);
    memset(ref.data, 0x5a, 256);
    tile_ring_publish(r, &ref);
    tile_ref got;
    ck_assert_int_eq(tile_ring_acquire(r, k, &got), 1);
    ck_assert_uint_eq(((unsigned char *)got.data)[255], 0x5a);
    ck_assert_uint_eq((uintptr_t)got.data % 64, 0);
    tile_ring_release(r, &got);
    ck_assert_int_eq(tile_ring_claim(r, k, &again), RING_PRESENT);
}
END_TEST

START_TEST(lru_eviction_order)
{
    tile_ring *r = make_ring(3, 64);
    uint64_t a = tile_key(0, 0, 0), b = tile_key(0, 1, 0), c = tile_key(0, 2, 0);
    uint64_t d = tile_key(0, 3, 0), f = tile_key(0, 4, 0);
    load(r, a, 1);
    tile_ring_tick(r);
    load(r, b, 2);
    tile_ring_tick(r);
    load(r, c, 3);
    tile_ring_tick(r);
    tile_ref ref;
    /* touch a: b becomes the least recently used */
    ck_assert_int_eq(tile_ring_acquire(r, a, &ref), 1);
    tile_ring_release(r, &ref);
    tile_ring_tick(r);
    load(r, d, 4);
    ck_assert_int_eq(tile_ring_state(r, b), TILE_FREE);
    ck_assert_int_eq(tile_ring_state(r, a), TILE_READY);
    ck_assert_int_eq(tile_ring_state(r, c), TILE_READY);
    tile_ring_tick(r);
    load(r, f, 5); /* next oldest: c */
    ck_assert_int_eq(tile_ring_state(r, c), TILE_FREE);
    ck_assert_int_eq(tile_ring_state(r, a), TILE_READY);
    ck_assert_int_eq(tile_ring_acquire(r, f, &ref), 1);
    ck_assert_uint_eq(((unsigned char *)ref.data)[0], 5);
    tile_ring_release(r, &ref);
}
END_TEST

START_TEST(pinned_never_evicted_and_full)
{
    tile_ring *r = make_ring(2, 64);
    uint64_t a = tile_key(1, 0, 0), b = tile_key(1, 0, 1), c = tile_key(1, 1, 1);
    load(r, a, 1);
    load(r, b, 2);
    tile_ref pa, pb, ref;
    ck_assert_int_eq(tile_ring_acquire(r, a, &pa), 1);
    ck_assert_int_eq(tile_ring_acquire(r, b, &pb), 1);
    ck_assert_int_eq(tile_ring_claim(r, c, &ref), RING_FULL); /* all pinned */
    tile_ring_release(r, &pb);
    for (int i = 0; i < 5; i++)
        tile_ring_tick(r);
    ck_assert_int_eq(tile_ring_claim(r, c, &ref), RING_CLAIMED); /* b goes, a stays */
    ck_assert_int_eq(tile_ring_state(r, a), TILE_READY);
    ck_assert_int_eq(tile_ring_state(r, b), TILE_FREE);
    ck_assert_uint_eq(((unsigned char *)pa.data)[0], 1); /* pinned data untouched */
    tile_ring_abandon(r, &ref); /* a failed load frees the slot */
    ck_assert_int_eq(tile_ring_state(r, c), TILE_FREE);
    uint32_t ready, loading, pinned;
    tile_ring_counts(r, &ready, &loading, &pinned);
    ck_assert_uint_eq(ready, 1);
    ck_assert_uint_eq(loading, 0);
    ck_assert_uint_eq(pinned, 1);
    tile_ring_release(r, &pa);
}
END_TEST

START_TEST(bad_sizes)
{
    arena a;
    vf_err e;
    tile_ring *r;
    arena_init(&a, mem, sizeof mem, "t");
    ck_assert_int_eq(tile_ring_create(&a, 0, 64, &r, &e), VF_ERR_RANGE);
    ck_assert_int_eq(tile_ring_create(&a, 4, 0, &r, &e), VF_ERR_RANGE);
    ck_assert_int_eq(tile_ring_create(&a, 64, sizeof mem, &r, &e), VF_ERR_NOMEM);
    ck_assert(e.msg[0] != '\0');
    ck_assert_uint_eq(tile_ring_bytes(65536, SIZE_MAX / 4), 0);
}
END_TEST

/* Every wait below yields: four spinning threads on a loaded (or one-core)
 * machine otherwise hand off once per scheduler quantum, and a CI run
 * timed out that way.
 *
 * Loader threads publish tiles whose bytes all equal a function of the key
 * while reader threads acquire them and verify every byte: a reader must
 * never see a partly written tile, nor one whose key changed under its pin. */
#define CONC_SLOTS 8
#define CONC_BYTES 512
#define CONC_KEYS 32

typedef struct {
    tile_ring *r;
    _Atomic int stop;
    _Atomic uint64_t seen, bad;
} conc_ctx;

static unsigned char key_byte(uint64_t k) { return (unsigned char)(k * 37u + 11u); }

static void *reader(void *p)
{
    conc_ctx *c = p;
    uint64_t s = (uint64_t)(uintptr_t)p;
    while (!atomic_load(&c->stop)) {
        uint64_t k = tile_key(0, (uint32_t)(test_rand(&s) % CONC_KEYS), 0);
        tile_ref ref;
        if (!tile_ring_acquire(c->r, k, &ref)) {
            sched_yield();
            continue;
        }
        const unsigned char *d = ref.data;
        for (int i = 0; i < CONC_BYTES; i++)
            if (d[i] != key_byte(k)) {
                atomic_fetch_add(&c->bad, 1);
                break;
            }
        atomic_fetch_add(&c->seen, 1);
        tile_ring_release(c->r, &ref);
    }
    return NULL;
}

typedef struct {
    conc_ctx *c;
    tile_ref ref;
    _Atomic int have; /* 1: job handed to the loader thread */
} load_job;

static void *loader(void *p)
{
    load_job *j = p;
    while (!atomic_load(&j->c->stop)) {
        if (!atomic_load_explicit(&j->have, memory_order_acquire)) {
            sched_yield();
            continue;
        }
        memset(j->ref.data, key_byte(j->ref.key), CONC_BYTES);
        tile_ring_publish(j->c->r, &j->ref);
        atomic_store_explicit(&j->have, 0, memory_order_release);
    }
    return NULL;
}

START_TEST(concurrent_publish_and_acquire)
{
    conc_ctx c;
    memset(&c, 0, sizeof c);
    c.r = make_ring(CONC_SLOTS, CONC_BYTES);
    load_job job;
    memset(&job, 0, sizeof job);
    job.c = &c;
    pthread_t rd[2], ld;
    for (int i = 0; i < 2; i++)
        pthread_create(&rd[i], NULL, reader, &c);
    pthread_create(&ld, NULL, loader, &job);
    /* This thread is the scheduler: it claims, hands off to the loader, ticks. */
    uint64_t s = 42;
    int rounds = test_under_tsan() ? 3000 : 30000;
    for (int n = 0; n < rounds; n++) {
        while (atomic_load_explicit(&job.have, memory_order_acquire))
            sched_yield();
        uint64_t k = tile_key(0, (uint32_t)(test_rand(&s) % CONC_KEYS), 0);
        if (tile_ring_claim(c.r, k, &job.ref) == RING_CLAIMED)
            atomic_store_explicit(&job.have, 1, memory_order_release);
        tile_ring_tick(c.r);
    }
    while (atomic_load_explicit(&job.have, memory_order_acquire))
        sched_yield();
    atomic_store(&c.stop, 1);
    for (int i = 0; i < 2; i++)
        pthread_join(rd[i], NULL);
    pthread_join(ld, NULL);
    ck_assert_uint_eq(atomic_load(&c.bad), 0);
    ck_assert_msg(atomic_load(&c.seen) > 0, "readers saw no tile at all");
}
END_TEST

int main(void)
{
    Suite *s = suite_create("tile_ring");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, publish_then_acquire);
    tcase_add_test(tc, lru_eviction_order);
    tcase_add_test(tc, pinned_never_evicted_and_full);
    tcase_add_test(tc, bad_sizes);
    tcase_add_test(tc, concurrent_publish_and_acquire);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
