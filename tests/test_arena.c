/* Suite: arena — alignment, rewind, exhaustion, high-water, sub-arenas. */
#include <check.h>
#include <stdint.h>
#include <stdlib.h>

#include "arena.h"

static _Alignas(64) unsigned char block[1 << 16];

START_TEST(alignment)
{
    arena a;
    arena_init(&a, block + 3, sizeof block - 3, "t");
    ck_assert_uint_eq((uintptr_t)a.base % 64, 0);
    for (size_t al = 1; al <= 4096; al <<= 1) {
        arena_push(&a, 1, 1);
        void *p = arena_push(&a, 8, al);
        ck_assert_ptr_nonnull(p);
        ck_assert_uint_eq((uintptr_t)p % al, 0);
    }
    ck_assert_ptr_null(arena_push(&a, 8, 3)); /* not a power of two */
    ck_assert_ptr_null(arena_push(&a, 8, 8192));
}
END_TEST

START_TEST(rewind_and_high_water)
{
    arena a;
    arena_init(&a, block, sizeof block, "t");
    arena_push(&a, 100, 1);
    arena_mark m = arena_get_mark(&a);
    unsigned char *p = arena_push(&a, 1000, 1);
    ck_assert_uint_eq(a.high, 1100);
    arena_rewind(&a, m);
    ck_assert_uint_eq(a.used, 100);
    unsigned char *q = arena_push(&a, 10, 1);
    ck_assert_ptr_eq(p, q); /* memory is reused after rewind */
    ck_assert_uint_eq(a.high, 1100);
    arena_rewind(&a, 5000); /* a mark beyond used is ignored */
    ck_assert_uint_eq(a.used, 110);
}
END_TEST

START_TEST(exhaustion_is_an_error)
{
    arena a;
    arena_init(&a, block, 4096, "small");
    ck_assert_ptr_nonnull(arena_push(&a, 4000, 1));
    ck_assert_ptr_null(arena_push(&a, 200, 1));
    ck_assert_msg(a.error[0] != '\0', "exhaustion leaves a message");
    ck_assert_uint_eq(a.used, 4000); /* a failed push changes nothing */
    ck_assert_ptr_null(arena_push(&a, SIZE_MAX, 1));
    ck_assert_ptr_null(arena_push_array(&a, SIZE_MAX / 2, 4, 1));
    ck_assert_ptr_nonnull(arena_push(&a, arena_free_bytes(&a), 1)); /* exactly full */
    ck_assert_uint_eq(arena_free_bytes(&a), 0);
    arena empty;
    arena_init(&empty, NULL, 0, "none");
    ck_assert_ptr_null(arena_push(&empty, 1, 1));
}
END_TEST

START_TEST(sub_arenas)
{
    arena a, frame, tiles;
    vf_err e;
    arena_init(&a, block, sizeof block, "root");
    ck_assert_int_eq(arena_sub(&a, &frame, 1024, "frame", &e), VF_OK);
    ck_assert_int_eq(arena_sub(&a, &tiles, 2048, "tiles", &e), VF_OK);
    ck_assert_ptr_nonnull(arena_push(&frame, 1024, 1));
    ck_assert_ptr_null(arena_push(&frame, 1, 1)); /* child limits are its own */
    ck_assert_ptr_nonnull(arena_push(&tiles, 2048, 1));
    ck_assert_int_eq(arena_sub(&a, &tiles, sizeof block, "huge", &e), VF_ERR_NOMEM);
    ck_assert(e.msg[0] != '\0');
    unsigned char *z = arena_push_zero(&a, 64, 1);
    for (int i = 0; i < 64; i++)
        ck_assert_uint_eq(z[i], 0);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("arena");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, alignment);
    tcase_add_test(tc, rewind_and_high_water);
    tcase_add_test(tc, exhaustion_is_an_error);
    tcase_add_test(tc, sub_arenas);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
