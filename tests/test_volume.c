/* Suite: volume — dense and sparse voxel tiles, bounds rules of volume_get,
 * the max-height pyramid against a brute-force maximum, and size refusals. */
#include <check.h>
#include <stdlib.h>
#include <string.h>

#include "testutil.h"
#include "volume.h"

static unsigned char mem[8 << 20];

static arena fresh(size_t size)
{
    arena a;
    arena_init(&a, mem, size, "t");
    return a;
}

START_TEST(dense_create_get)
{
    arena a = fresh(sizeof mem);
    vf_err e;
    volume v;
    ck_assert_int_eq(volume_create_dense(&a, 5, 3, 7, &v, &e), VF_OK);
    ck_assert_int_eq(v.nx, 5);
    ck_assert_int_eq(v.sparse, 0);
    ck_assert(a.used <= volume_dense_bytes(5, 3, 7));
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < 5; i++)
            for (int k = 0; k < 7; k++)
                ck_assert_uint_eq(volume_get(&v, i, j, k), 0);
    v.vox[((size_t)2 * 5 + 4) * 7 + 6] = vox_pack(1, 2, 3, 200);
    ck_assert_uint_eq(volume_get(&v, 4, 2, 6), vox_pack(1, 2, 3, 200));
    ck_assert_uint_eq(vox_density(volume_get(&v, 4, 2, 6)), 200);
    /* outside is empty, except below the floor which is solid ground */
    ck_assert_uint_eq(volume_get(&v, 5, 2, 0), 0);
    ck_assert_uint_eq(volume_get(&v, -1, 0, 0), 0);
    ck_assert_uint_eq(volume_get(&v, 0, 3, 0), 0);
    ck_assert_uint_eq(volume_get(&v, 4, 2, 7), 0);
    v.vox[((size_t)2 * 5 + 4) * 7 + 0] = vox_pack(9, 8, 7, 10);
    ck_assert_uint_eq(volume_get(&v, 4, 2, -1), vox_pack(9, 8, 7, 255));
    ck_assert_uint_eq(vox_density(volume_get(&v, 0, 0, -5)), 255);
}
END_TEST

START_TEST(accel_matches_bruteforce)
{
    static const int sizes[][3] = {{1, 1, 1}, {1, 9, 4}, {13, 1, 3}, {17, 11, 40}, {64, 64, 8}};
    uint64_t rng = 42;
    for (size_t s = 0; s < sizeof sizes / sizeof sizes[0]; s++) {
        arena a = fresh(sizeof mem);
        vf_err e;
        volume v;
        int nx = sizes[s][0], ny = sizes[s][1], nz = sizes[s][2];
        ck_assert_int_eq(volume_create_dense(&a, nx, ny, nz, &v, &e), VF_OK);
        int *want = calloc((size_t)nx * ny, sizeof *want);
        for (int c = 0; c < nx * ny; c++) {
            int h = (int)(test_rand(&rng) % (uint64_t)(nz + 1)); /* 0..nz */
            want[c] = h;
            for (int k = 0; k < h; k++) /* gaps below h must not matter */
                v.vox[(size_t)c * nz + k] = (k == h - 1 || test_rand(&rng) % 2) ? 0xFF000000u : 0;
        }
        volume_build_accel(&v);
        for (int c = 0; c < nx * ny; c++)
            ck_assert_int_eq(v.top[c], want[c]);
        ck_assert_ptr_eq(v.maxmip[0], v.top);
        ck_assert_int_eq(v.mip_w[v.levels - 1], 1);
        ck_assert_int_eq(v.mip_h[v.levels - 1], 1);
        for (int l = 1; l < v.levels; l++) {
            ck_assert_int_eq(v.mip_w[l], (v.mip_w[l - 1] + 1) / 2);
            for (int y = 0; y < v.mip_h[l]; y++)
                for (int x = 0; x < v.mip_w[l]; x++) {
                    int m = 0, span = 1 << l;
                    for (int jj = y * span; jj < (y + 1) * span && jj < ny; jj++)
                        for (int ii = x * span; ii < (x + 1) * span && ii < nx; ii++)
                            m = want[jj * nx + ii] > m ? want[jj * nx + ii] : m;
                    ck_assert_int_eq(v.maxmip[l][y * v.mip_w[l] + x], m);
                }
        }
        free(want);
    }
}
END_TEST

START_TEST(refusals)
{
    arena a = fresh(sizeof mem);
    vf_err e;
    volume v;
    ck_assert_int_eq(volume_create_dense(&a, 0, 1, 1, &v, &e), VF_ERR_RANGE);
    ck_assert_int_eq(volume_create_dense(&a, 1, -3, 1, &v, &e), VF_ERR_RANGE);
    ck_assert_int_eq(volume_create_dense(&a, 1, 1, 65536, &v, &e), VF_ERR_RANGE);
    ck_assert_int_eq(volume_create_dense(&a, VOLUME_MAX_SIDE + 1, 1, 1, &v, &e), VF_ERR_RANGE);
    ck_assert_int_eq(volume_dense_bytes(0, 1, 1), 0);
    /* 32768 x 32768 x 65535 x 4 bytes fits size_t but not this arena */
    ck_assert_uint_gt(volume_dense_bytes(32768, 32768, 65535), 0);
    ck_assert_int_eq(volume_create_dense(&a, 32768, 32768, 65535, &v, &e), VF_ERR_NOMEM);
    ck_assert(strstr(e.msg, "bytes") != NULL);
    ck_assert_uint_eq(a.used, 0); /* nothing left behind */
    arena small = fresh(4096);
    ck_assert_int_eq(volume_create_dense(&small, 16, 16, 16, &v, &e), VF_ERR_NOMEM);
    ck_assert_uint_eq(small.used, 0);
    /* the byte count is enough: exactly that much arena succeeds */
    size_t need = volume_dense_bytes(16, 16, 16);
    arena exact = fresh(need + 64); /* + arena_init's own base alignment */
    ck_assert_int_eq(volume_create_dense(&exact, 16, 16, 16, &v, &e), VF_OK);
}
END_TEST

START_TEST(sparse_columns)
{
    arena a = fresh(sizeof mem);
    vf_err e;
    volume v;
    /* 2x1 columns, nz 10: column 0 stores k 3..5, column 1 stores k 0..0 */
    ck_assert_int_eq(volume_create_sparse(&a, 2, 1, 10, 4, &v, &e), VF_OK);
    ck_assert(a.used <= volume_sparse_bytes(2, 1, 4));
    v.col_lo[0] = 3;
    v.col_n[0] = 3;
    v.col_off[0] = 0;
    v.vox[0] = vox_pack(10, 0, 0, 255);
    v.vox[1] = vox_pack(20, 0, 0, 255);
    v.vox[2] = vox_pack(30, 0, 0, 90);
    v.col_lo[1] = 0;
    v.col_n[1] = 1;
    v.col_off[1] = 3;
    v.vox[3] = vox_pack(0, 5, 0, 0); /* empty but stored */
    volume_build_accel(&v);
    ck_assert_uint_eq(volume_stored_voxels(&v), 4);
    ck_assert_int_eq(v.top[0], 6);
    ck_assert_int_eq(v.top[1], 0);
    ck_assert_int_eq(v.maxmip[1][0], 6);
    ck_assert_uint_eq(volume_get(&v, 0, 0, 4), vox_pack(20, 0, 0, 255));
    ck_assert_uint_eq(volume_get(&v, 0, 0, 5), vox_pack(30, 0, 0, 90));
    ck_assert_uint_eq(volume_get(&v, 0, 0, 6), 0);
    ck_assert_uint_eq(volume_get(&v, 0, 0, 0), vox_pack(10, 0, 0, 255)); /* hidden solid */
    ck_assert_uint_eq(volume_get(&v, 0, 0, -1), vox_pack(10, 0, 0, 255));
    ck_assert_uint_eq(volume_get(&v, 1, 0, 0), vox_pack(0, 5, 0, 0));
    ck_assert_uint_eq(volume_get(&v, 1, 0, 1), 0);
    ck_assert_uint_eq(volume_get(&v, 2, 0, 0), 0);
    ck_assert_int_eq(volume_create_sparse(&a, 2, 1, 10, 21, &v, &e), VF_ERR_RANGE);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("volume");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, dense_create_get);
    tcase_add_test(tc, accel_matches_bruteforce);
    tcase_add_test(tc, refusals);
    tcase_add_test(tc, sparse_columns);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
