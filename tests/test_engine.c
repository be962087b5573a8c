/* Suite: engine — the public handle: creation, bad configs, two engines in
 * one process, status strings. */
#include <check.h>
#include <stdlib.h>
#include <string.h>

#include "vfly.h"

static _Alignas(64) unsigned char mem_a[4 << 20], mem_b[4 << 20];

START_TEST(create_and_destroy)
{
    for (int t = 0; t <= 2; t++) {
        vf_config cfg;
        memset(&cfg, 0, sizeof cfg);
        cfg.memory = mem_a;
        cfg.memory_size = sizeof mem_a;
        cfg.threads = t;
        vf_engine *e = NULL;
        ck_assert_int_eq(vf_engine_create(&cfg, &e), VF_OK);
        ck_assert_ptr_nonnull(e);
        ck_assert_uint_gt(vf_engine_arena_used(e), 0);
        ck_assert_uint_ge(vf_engine_arena_high(e), vf_engine_arena_used(e));
        ck_assert_str_eq(vf_engine_error(e), "");
        vf_engine_destroy(e);
    }
}
END_TEST

START_TEST(two_engines)
{
    vf_config a = {.memory = mem_a, .memory_size = sizeof mem_a, .threads = 1};
    vf_config b = {.memory = mem_b, .memory_size = sizeof mem_b, .threads = -1};
    vf_engine *ea, *eb;
    ck_assert_int_eq(vf_engine_create(&a, &ea), VF_OK);
    ck_assert_int_eq(vf_engine_create(&b, &eb), VF_OK);
    ck_assert_ptr_ne(ea, eb);
    vf_engine_destroy(eb);
    vf_engine_destroy(ea);
}
END_TEST

START_TEST(bad_configs)
{
    vf_engine *e = (vf_engine *)1;
    ck_assert_int_eq(vf_engine_create(NULL, &e), VF_ERR_INVALID);
    ck_assert_ptr_null(e);
    vf_config c = {.memory = NULL, .memory_size = sizeof mem_a};
    ck_assert_int_eq(vf_engine_create(&c, &e), VF_ERR_INVALID);
    c.memory = mem_a;
    c.memory_size = 1000; /* below the documented minimum */
    ck_assert_int_eq(vf_engine_create(&c, &e), VF_ERR_INVALID);
    c.memory_size = sizeof mem_a;
    c.threads = -5;
    ck_assert_int_eq(vf_engine_create(&c, &e), VF_ERR_INVALID);
    c.threads = 0;
    c.quality = VF_QUALITY_COUNT;
    ck_assert_int_eq(vf_engine_create(&c, &e), VF_ERR_INVALID);
    c.quality = 0;
    c.pin_threads = 2; /* 0 or 1 */
    ck_assert_int_eq(vf_engine_create(&c, &e), VF_ERR_INVALID);
    c.pin_threads = -1;
    ck_assert_int_eq(vf_engine_create(&c, &e), VF_ERR_INVALID);
    ck_assert_int_eq(vf_engine_create(&c, NULL), VF_ERR_INVALID);
    vf_engine_destroy(NULL); /* harmless */
}
END_TEST

START_TEST(status_strings)
{
    for (int s = 0; s < VF_STATUS_COUNT; s++) {
        const char *str = vf_status_str((vf_status)s);
        ck_assert_ptr_nonnull(str);
        ck_assert_uint_gt(strlen(str), 0);
    }
    ck_assert_str_eq(vf_status_str((vf_status)999), "unknown status");
    ck_assert_str_eq(vf_status_str(VF_OK), "ok");
}
END_TEST

int main(void)
{
    Suite *s = suite_create("engine");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, create_and_destroy);
    tcase_add_test(tc, two_engines);
    tcase_add_test(tc, bad_configs);
    tcase_add_test(tc, status_strings);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
