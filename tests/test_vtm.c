/* Suite: vtm — column counts against the heights, splat footprint sums and
 * symmetry, tiled union == untiled, LOD against an independent average,
 * thin sheet == dense wherever it matters, determinism over thread counts,
 * and the extremes (flat, 1x1, spike, s16 limits, voids, zscale). */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "plat.h"
#include "pool.h"
#include "testutil.h"
#include "vtm.h"

#define BIG ((size_t)1 << 30)

static unsigned char *big_mem;
static arena big;

static void big_reset(void)
{
    if (!big_mem)
        big_mem = plat_mem_reserve(BIG);
    ck_assert_ptr_nonnull(big_mem);
    arena_init(&big, big_mem, BIG, "test");
}

static raster make_raster(int w, int h, int ch)
{
    raster r;
    memset(&r, 0, sizeof r);
    r.width = w;
    r.height = h;
    r.channels = ch;
    r.type = VF_TYPE_S16;
    r.data = calloc((size_t)w * h * ch, sizeof(float));
    return r;
}

static void random_heights(raster *r, uint64_t seed, int lo, int hi)
{
    for (int i = 0; i < r->width * r->height; i++)
        r->data[i] = (float)(lo + (int)(test_rand(&seed) % (uint64_t)(hi - lo + 1)));
}

/* A smooth-ish random terrain: sum of a few bumps plus noise. */
static void hilly(raster *r, uint64_t seed, double amp)
{
    for (int y = 0; y < r->height; y++)
        for (int x = 0; x < r->width; x++) {
            double v =
                amp * (0.5 + 0.3 * sin(x * 0.31) * cos(y * 0.23) + 0.2 * sin((x + y) * 0.11));
            v += (double)(test_rand(&seed) % 100) / 100.0 * amp * 0.1;
            r->data[(size_t)y * r->width + x] = (float)floor(v);
        }
}

static vtm_result voxelize_ok(const raster *el, const raster *col, const vtm_params *p, pool *pl,
                              vtm_plan *plan)
{
    vf_err e;
    ck_assert_msg(vtm_plan_init(plan, el, col, p, &e) == VF_OK, "%s", e.msg);
    vtm_result res;
    ck_assert_msg(vtm_voxelize(plan, &big, pl, &res, &e) == VF_OK, "%s", e.msg);
    return res;
}

/* Voxel at global level post (I, J) and global voxel index K, from the tile
 * that holds the column. */
static uint32_t global_get(const vtm_result *res, int I, int J, int K)
{
    for (int n = 0; n < res->count; n++) {
        const vtm_tile *t = &res->tiles[n];
        if (I >= t->col0 && I < t->col0 + t->nx && J >= t->j0 && J < t->j0 + t->ny)
            return volume_get(&res->vols[n], I - t->col0, J - t->j0, K - t->z0);
    }
    ck_abort_msg("no tile holds %d,%d", I, J);
    return 0;
}

START_TEST(column_counts_exact)
{
    big_reset();
    raster el = make_raster(37, 23, 1);
    random_heights(&el, 7, -40, 300);
    raster col = make_raster(37, 23, 3);
    for (int i = 0; i < 37 * 23 * 3; i++)
        col.data[i] = (float)(i * 7 % 256);
    vtm_params p = {.zscale = 1.7};
    vtm_plan plan;
    vtm_result res = voxelize_ok(&el, &col, &p, NULL, &plan);
    ck_assert_int_eq(res.count, 1);
    const volume *v = &res.vols[0];
    const vtm_tile *t = &res.tiles[0];
    ck_assert_int_eq(v->nx, 37);
    ck_assert_int_eq(v->ny, 23);
    ck_assert(fabs(v->spacing[2] - 1.7f) < 1e-6);
    ck_assert(fabs(v->spacing[0] - 1.0f) < 1e-6); /* no georef: 1 unit per post */
    ck_assert(fabs(v->origin[2] - t->z0 * 1.7) < 1e-9);
    int hmin = 1 << 30, hmax = -(1 << 30);
    for (int row = 0; row < 23; row++)
        for (int c = 0; c < 37; c++) {
            double h = raster_at(&el, c, row, 0);
            int H = (int)floor(h / 1.7 + 0.5);
            hmin = H < hmin ? H : hmin;
            hmax = H > hmax ? H : hmax;
            int j = 22 - row; /* row 0 is north */
            uint32_t rgb =
                vox_pack((unsigned)raster_at(&col, c, row, 0), (unsigned)raster_at(&col, c, row, 1),
                         (unsigned)raster_at(&col, c, row, 2), 0);
            int count = 0;
            for (int K = t->z0 - 3; K < t->z0 + t->nz + 3; K++) {
                uint32_t vx = volume_get(v, c, j, K - t->z0);
                unsigned d = vox_density(vx);
                ck_assert_msg(d == 0 || d == 255, "hard fill has only 0 and 255");
                ck_assert_msg((d == 255) == (K < H), "col %d row %d K %d H %d", c, row, K, H);
                if (d) {
                    ck_assert_uint_eq(vx & 0xFFFFFFu, rgb);
                    count += K >= t->z0;
                } else {
                    ck_assert_uint_eq(vx, 0); /* empty voxels are all zero */
                }
            }
            ck_assert_int_eq(count, H - t->z0);
            ck_assert_int_eq(v->top[(size_t)j * 37 + c], H - t->z0);
        }
    /* the z range spans only the heights: one solid voxel below the lowest */
    ck_assert_int_eq(t->z0, hmin - 1);
    ck_assert_int_eq(t->nz, hmax - hmin + 1);
    /* the pyramid built in the pass matches a rebuild from the voxels */
    volume copy = *v;
    uint16_t *top = malloc((size_t)37 * 23 * 2);
    memcpy(top, v->top, (size_t)37 * 23 * 2);
    volume_build_accel(&copy);
    ck_assert_int_eq(memcmp(top, v->top, (size_t)37 * 23 * 2), 0);
    ck_assert_int_eq(v->maxmip[v->levels - 1][0], hmax - t->z0);
    free(top);
    free(el.data);
    free(col.data);
}
END_TEST

START_TEST(spacing_from_georef)
{
    big_reset();
    raster el = make_raster(4, 5, 1);
    el.g.valid = 1;
    el.g.geographic = 1;
    el.g.south = 44.5;
    el.g.north = 45.5;
    el.g.west = 7;
    el.g.east = 8;
    el.g.dx = 6;
    el.g.dy = 3;
    vtm_plan plan;
    vf_err e;
    vtm_params p = {0};
    ck_assert_int_eq(vtm_plan_init(&plan, &el, NULL, &p, &e), VF_OK);
    double m = 2 * M_PI * 6371008.8 / 1296000.0;
    ck_assert(fabs(plan.sy - 3 * m) < 1e-3);
    ck_assert(fabs(plan.sx - 6 * m * cos(45 * M_PI / 180)) < 1e-3);
    ck_assert(fabs(plan.dz - plan.sy) < 1e-9 || fabs(plan.dz - plan.sx) < 1e-9);
    ck_assert(plan.dz <= plan.sx && plan.dz <= plan.sy);
    p.lod = 1;
    ck_assert_int_eq(vtm_plan_init(&plan, &el, NULL, &p, &e), VF_OK);
    ck_assert(fabs(plan.sy - 6 * m) < 1e-3);
    ck_assert_int_eq(plan.w, 2);
    ck_assert_int_eq(plan.h, 3);
    el.g.geographic = 0;
    el.g.dx = 30;
    el.g.dy = 25;
    p.lod = 0;
    p.exaggeration = 2;
    ck_assert_int_eq(vtm_plan_init(&plan, &el, NULL, &p, &e), VF_OK);
    ck_assert(plan.sx == 30 && plan.sy == 25 && plan.dz == 25);
    ck_assert(fabs(plan.vscale - 2.0 / 25) < 1e-12);
    p.spacing_x = 10;
    ck_assert_int_eq(vtm_plan_init(&plan, &el, NULL, &p, &e), VF_OK);
    ck_assert(plan.sx == 10 && plan.sy == 10);
    free(el.data);
}
END_TEST

START_TEST(voids_rule)
{
    big_reset();
    raster el = make_raster(5, 4, 1);
    for (int i = 0; i < 20; i++)
        el.data[i] = (float)(10 + i);
    el.data[1 * 5 + 2] = NAN; /* row 1, col 2: neighbours all valid */
    el.data[3 * 5 + 0] = NAN;
    el.data[3 * 5 + 1] = NAN;
    el.data[2 * 5 + 0] = NAN;
    el.data[2 * 5 + 1] = NAN;
    vtm_plan plan;
    vf_err e;
    vtm_params p = {.zscale = 1};
    ck_assert_int_eq(vtm_plan_init(&plan, &el, NULL, &p, &e), VF_OK);
    ck_assert(plan.hmin == 10 && plan.hmax == 29);
    /* (col 2, row 1) is J = 2: mean of the 8 neighbours */
    double want = (11 + 12 + 13 + 16 + 18 + 22 + 23) / 7.0; /* (1,2) is void too */
    ck_assert(fabs(vtm_height_at(&plan, 2, 2) - want) < 1e-12);
    /* (col 0, row 3) = J 0: neighbours (1,3) (0,2) (1,2) void, none valid -> hmin */
    ck_assert(vtm_height_at(&plan, 0, 0) == 10);
    /* (col 1, row 3) = J 0, I 1: valid neighbours (2,2) = 22 and (2,3) = 27 */
    double w2 = (27 + 22) / 2.0;
    ck_assert(fabs(vtm_height_at(&plan, 1, 0) - w2) < 1e-12);
    vtm_result res;
    ck_assert_int_eq(vtm_voxelize(&plan, &big, NULL, &res, &e), VF_OK);
    int H = (int)floor(want + 0.5);
    ck_assert_int_eq(res.vols[0].top[2 * 5 + 2], H - res.tiles[0].z0);
    /* all void: height 0 everywhere */
    for (int i = 0; i < 20; i++)
        el.data[i] = NAN;
    ck_assert_int_eq(vtm_plan_init(&plan, &el, NULL, &p, &e), VF_OK);
    ck_assert(vtm_height_at(&plan, 3, 3) == 0);
    free(el.data);
}
END_TEST

/* Density profile of column (I, J) between global K0 and K1 as 0..1. */
static double column_mass(const vtm_result *res, int I, int J, int K0, int K1)
{
    double m = 0;
    for (int K = K0; K < K1; K++)
        m += vox_density(global_get(res, I, J, K)) / 255.0;
    return m;
}

START_TEST(splat_footprint)
{
    big_reset();
    vtm_plan plan;
    vf_err e;
    raster el = make_raster(21, 21, 1);
    for (int i = 0; i < 21 * 21; i++)
        el.data[i] = 10.3f;
    vtm_params p = {.zscale = 1, .splat_sigma = 1.0};
    ck_assert_int_eq(vtm_plan_init(&plan, &el, NULL, &p, &e), VF_OK);
    ck_assert_int_eq(plan.radius, 2);
    double gs = 0;
    for (int w = 0; w <= 2 * plan.radius; w++) {
        gs += plan.g[w];
        ck_assert(fabs(plan.g[w] - plan.g[2 * plan.radius - w]) < 1e-15);
    }
    ck_assert(fabs(gs - 1) < 1e-12);
    vtm_result flat = voxelize_ok(&el, NULL, &p, NULL, &plan);
    int z0 = flat.tiles[0].z0;
    /* mass: a flat column holds exactly its height (quantization aside) */
    double m = column_mass(&flat, 10, 10, z0, z0 + flat.tiles[0].nz) + z0;
    ck_assert_msg(fabs(m - 10.3) < 0.02, "mass %g", m);
    /* fractional density appears: the surface voxel is neither 0 nor 255 */
    unsigned d = vox_density(global_get(&flat, 10, 10, 10));
    ck_assert(d > 0 && d < 255);
    /* iso 0.5 by linear interpolation between voxel centres sits at the height */
    double prev = 1, iso = NAN;
    for (int K = z0; K < z0 + flat.tiles[0].nz + 1; K++) {
        double cur = vox_density(global_get(&flat, 10, 10, K)) / 255.0;
        if (prev >= 0.5 && cur < 0.5) {
            iso = (K - 0.5) + (prev - 0.5) / (prev - cur);
            break;
        }
        prev = cur;
    }
    ck_assert_msg(fabs(iso - 10.3) < 0.1, "iso %g", iso);

    /* a single spike: symmetric footprint, excess mass = spike excess */
    el.data[10 * 21 + 10] = 30.0f;
    arena_mark mk = arena_get_mark(&big);
    vtm_result sp = voxelize_ok(&el, NULL, &p, NULL, &plan);
    int zs0 = sp.tiles[0].z0, zs1 = zs0 + sp.tiles[0].nz;
    double excess = 0;
    for (int J = 0; J < 21; J++)
        for (int I = 0; I < 21; I++) {
            excess += column_mass(&sp, I, J, zs0, zs1) - column_mass(&flat, I, J, zs0, zs1);
            for (int K = zs0; K < zs1; K++) {
                uint32_t a = vox_density(global_get(&sp, I, J, K));
                ck_assert_uint_eq(a, vox_density(global_get(&sp, 20 - I, J, K)));
                ck_assert_uint_eq(a, vox_density(global_get(&sp, I, 20 - J, K)));
                ck_assert_uint_eq(a, vox_density(global_get(&sp, J, I, K)));
            }
        }
    ck_assert_msg(fabs(excess - (30.0 - 10.3)) < 0.3, "excess %g", excess);
    /* the spike spreads exactly radius posts: beyond it columns are flat */
    ck_assert(column_mass(&sp, 12, 10, zs0, zs1) > column_mass(&flat, 12, 10, zs0, zs1) + 0.1);
    ck_assert(fabs(column_mass(&sp, 13, 10, zs0, zs1) - column_mass(&flat, 13, 10, zs0, zs1)) <
              1e-9);
    arena_rewind(&big, mk);
    free(el.data);
}
END_TEST

static void compare_tiled(const raster *el, vtm_params p, int tx, int ty)
{
    big_reset();
    vtm_plan plan;
    vtm_result whole = voxelize_ok(el, NULL, &p, NULL, &plan);
    p.tiles_x = tx;
    p.tiles_y = ty;
    vtm_plan plan2;
    vtm_result tiled = voxelize_ok(el, NULL, &p, NULL, &plan2);
    ck_assert_int_eq(tiled.count, tx * ty);
    const vtm_tile *w = &whole.tiles[0];
    size_t covered = 0;
    for (int n = 0; n < tiled.count; n++) {
        const vtm_tile *t = &tiled.tiles[n];
        covered += (size_t)t->nx * t->ny;
        ck_assert(t->z0 >= w->z0);
        ck_assert(t->z0 + t->nz <= w->z0 + w->nz);
        ck_assert(fabs(t->origin[0] - t->col0 * plan2.sx) < 1e-9);
        ck_assert(fabs(t->origin[1] - t->j0 * plan2.sy) < 1e-9);
    }
    ck_assert_uint_eq(covered, (size_t)plan.w * plan.h);
    for (int J = 0; J < plan.h; J++)
        for (int I = 0; I < plan.w; I++)
            for (int K = w->z0 - 2; K < w->z0 + w->nz + 2; K++)
                ck_assert_msg(global_get(&tiled, I, J, K) == global_get(&whole, I, J, K),
                              "voxel %d,%d,%d differs", I, J, K);
}

START_TEST(tiled_equals_untiled)
{
    raster el = make_raster(50, 41, 1);
    hilly(&el, 3, 60);
    compare_tiled(&el, (vtm_params){.zscale = 1}, 3, 2);
    compare_tiled(&el, (vtm_params){.zscale = 0.7, .splat_sigma = 0.8}, 4, 3);
    compare_tiled(&el, (vtm_params){.zscale = 1, .splat_sigma = 1.2, .thin = 1}, 5, 4);
    compare_tiled(&el, (vtm_params){.zscale = 2, .thin = 1, .lod = 1}, 2, 3);
    free(el.data);
}
END_TEST

START_TEST(lod_matches_average)
{
    big_reset();
    raster el = make_raster(33, 21, 1);
    random_heights(&el, 11, 0, 500);
    el.data[5] = NAN;
    for (int lod = 1; lod <= 3; lod++) {
        int f = 1 << lod;
        vtm_params p = {.zscale = 1.3, .lod = lod};
        vtm_plan plan;
        vtm_result res = voxelize_ok(&el, NULL, &p, NULL, &plan);
        ck_assert_int_eq(plan.w, (33 + f - 1) / f);
        ck_assert_int_eq(plan.h, (21 + f - 1) / f);
        ck_assert(fabs(res.vols[0].spacing[0] - f) < 1e-6);
        for (int J = 0; J < plan.h; J++)
            for (int I = 0; I < plan.w; I++) {
                /* independent block mean: block rows counted from the south */
                double s = 0;
                int n = 0;
                for (int rs = J * f; rs < J * f + f && rs < 21; rs++)
                    for (int c = I * f; c < I * f + f && c < 33; c++) {
                        float v = el.data[(size_t)(20 - rs) * 33 + c];
                        if (!isnan(v)) {
                            s += v;
                            n++;
                        }
                    }
                double mean = s / n;
                ck_assert(fabs(vtm_height_at(&plan, I, J) - mean) < 1e-9);
                int H = (int)floor(mean / 1.3 + 0.5);
                ck_assert_int_eq(res.vols[0].top[(size_t)J * plan.w + I], H - res.tiles[0].z0);
            }
        /* decimation picks the block's south-west post */
        p.lod_filter = VTM_LOD_DECIMATE;
        ck_assert_int_eq(vtm_plan_init(&plan, &el, NULL, &p, NULL), VF_OK);
        ck_assert(vtm_height_at(&plan, 2, 1) == el.data[(size_t)(20 - f) * 33 + 2 * f]);
        /* the Gaussian average stays within the block neighbourhood's range */
        p.lod_filter = VTM_LOD_GAUSS;
        ck_assert_int_eq(vtm_plan_init(&plan, &el, NULL, &p, NULL), VF_OK);
        double g = vtm_height_at(&plan, 1, 1);
        ck_assert(g > 0 && g < 500);
        vtm_result gr;
        ck_assert_int_eq(vtm_voxelize(&plan, &big, NULL, &gr, NULL), VF_OK);
    }
    free(el.data);
}
END_TEST

/* "Visible" = density > 0 with an empty 6-neighbour; lateral neighbours
 * beyond the terrain's edge count as empty. */
static void check_thin(const raster *el, vtm_params p)
{
    big_reset();
    vtm_plan plan;
    vtm_result dense = voxelize_ok(el, NULL, &p, NULL, &plan);
    p.thin = 1;
    vtm_result thin = voxelize_ok(el, NULL, &p, NULL, &plan);
    const volume *d = &dense.vols[0], *t = &thin.vols[0];
    ck_assert_int_eq(t->sparse, 1);
    ck_assert_int_eq(thin.tiles[0].z0, dense.tiles[0].z0);
    ck_assert_int_eq(t->nz, d->nz);
    ck_assert_uint_lt(volume_stored_voxels(t), volume_stored_voxels(d));
    ck_assert_int_eq(memcmp(t->top, d->top, (size_t)d->nx * d->ny * 2), 0);
    size_t visible = 0;
    static const int nb[6][3] = {{1, 0, 0},  {-1, 0, 0}, {0, 1, 0},
                                 {0, -1, 0}, {0, 0, 1},  {0, 0, -1}};
    for (int j = 0; j < d->ny; j++)
        for (int i = 0; i < d->nx; i++) {
            size_t c = (size_t)j * d->nx + i;
            for (int k = -1; k <= d->nz; k++) {
                uint32_t dv = volume_get(d, i, j, k);
                ck_assert_uint_eq(volume_get(t, i, j, k), dv);
                if (!vox_density(dv) || k < 0 || k >= d->nz)
                    continue;
                int seen = 0;
                for (int n = 0; n < 6; n++) {
                    int ii = i + nb[n][0], jj = j + nb[n][1], kk = k + nb[n][2];
                    int outside = ii < 0 || jj < 0 || ii >= d->nx || jj >= d->ny;
                    if (outside || vox_density(volume_get(d, ii, jj, kk)) == 0)
                        seen = 1;
                }
                if (seen) {
                    visible++;
                    ck_assert_msg(k >= t->col_lo[c] && k < t->col_lo[c] + t->col_n[c],
                                  "visible voxel %d,%d,%d not stored", i, j, k);
                }
            }
        }
    ck_assert_uint_gt(visible, 0);
}

START_TEST(thin_keeps_visible)
{
    raster el = make_raster(30, 26, 1);
    hilly(&el, 5, 80);
    el.data[13 * 30 + 14] = 300; /* spike */
    el.data[4 * 30 + 4] = -50;   /* pit */
    check_thin(&el, (vtm_params){.zscale = 1});
    check_thin(&el, (vtm_params){.zscale = 0.5, .splat_sigma = 0.7});
    check_thin(&el, (vtm_params){.zscale = 1, .splat_sigma = 1.5, .splat_radius = 3});
    free(el.data);
}
END_TEST

START_TEST(deterministic_threads)
{
    raster el = make_raster(64, 48, 1);
    hilly(&el, 9, 120);
    raster col = make_raster(16, 12, 3); /* a smaller colour image: nearest pixel */
    random_heights(&col, 4, 0, 255);
    static const vtm_params ps[] = {{.zscale = 1, .tiles_x = 2, .tiles_y = 2},
                                    {.zscale = 0.8, .splat_sigma = 1.0, .thin = 1},
                                    {.zscale = 1, .splat_sigma = 0.6, .lod = 1}};
    static unsigned char pool_mem[1 << 16];
    for (size_t k = 0; k < sizeof ps / sizeof ps[0]; k++) {
        big_reset();
        vtm_plan plan;
        vtm_result ref = voxelize_ok(&el, &col, &ps[k], NULL, &plan);
        static const int threads[] = {1, 2, 7};
        for (int ti = 0; ti < 3; ti++) {
            arena pa;
            vf_err e;
            pool *pl;
            arena_init(&pa, pool_mem, sizeof pool_mem, "pool");
            ck_assert_int_eq(pool_create(&pa, threads[ti] - 1, &pl, &e), VF_OK);
            arena_mark m = arena_get_mark(&big);
            ck_assert_int_eq(vtm_plan_init(&plan, &el, &col, &ps[k], &e), VF_OK);
            vtm_result got;
            uint64_t before = test_alloc_count();
            vf_status st = vtm_voxelize(&plan, &big, pl, &got, &e);
            uint64_t after = test_alloc_count();
            ck_assert_int_eq(st, VF_OK);
            ck_assert_uint_eq(after, before); /* no heap use */
            for (int n = 0; n < ref.count; n++) {
                const volume *a = &ref.vols[n], *b = &got.vols[n];
                ck_assert_uint_eq(volume_stored_voxels(a), volume_stored_voxels(b));
                ck_assert_int_eq(memcmp(a->vox, b->vox, volume_stored_voxels(a) * 4), 0);
                ck_assert_int_eq(memcmp(a->top, b->top, (size_t)a->nx * a->ny * 2), 0);
            }
            arena_rewind(&big, m);
            pool_destroy(pl);
        }
    }
    free(el.data);
    free(col.data);
}
END_TEST

/* Large odd-sized tiles take the pooled pyramid (row bands over six levels)
 * and the SIMD column paths: the pyramid must equal a serial rebuild from the
 * voxels and the output must not depend on the pool. */
START_TEST(pooled_pyramid)
{
    raster el = make_raster(301, 263, 1);
    hilly(&el, 13, 90);
    static unsigned char pool_mem[1 << 16];
    static const vtm_params ps[] = {{.zscale = 0.9}, {.zscale = 1.1, .thin = 1}};
    for (size_t k = 0; k < sizeof ps / sizeof ps[0]; k++) {
        big_reset();
        vtm_plan plan;
        vtm_result ref = voxelize_ok(&el, NULL, &ps[k], NULL, &plan);
        arena pa;
        vf_err e;
        pool *pl;
        arena_init(&pa, pool_mem, sizeof pool_mem, "pool");
        ck_assert_int_eq(pool_create(&pa, 2, &pl, &e), VF_OK);
        vtm_result got = voxelize_ok(&el, NULL, &ps[k], pl, &plan);
        const volume *a = &ref.vols[0], *b = &got.vols[0];
        ck_assert_int_gt(b->levels, 7);
        ck_assert_int_eq(memcmp(a->vox, b->vox, volume_stored_voxels(a) * 4), 0);
        volume copy = *b;
        for (int l = 0; l < b->levels; l++) {
            size_t n = (size_t)b->mip_w[l] * b->mip_h[l];
            uint16_t *m = malloc(n * 2);
            memcpy(m, b->maxmip[l], n * 2);
            copy.maxmip[l] = m;
        }
        copy.top = copy.maxmip[0];
        volume_build_accel(&copy); /* serial, from the voxels */
        for (int l = 0; l < b->levels; l++) {
            size_t n = (size_t)b->mip_w[l] * b->mip_h[l];
            ck_assert_msg(memcmp(copy.maxmip[l], b->maxmip[l], n * 2) == 0, "level %d", l);
            ck_assert_int_eq(memcmp(a->maxmip[l], b->maxmip[l], n * 2), 0);
            free(copy.maxmip[l]);
        }
        pool_destroy(pl);
    }
    free(el.data);
}
END_TEST

START_TEST(extremes)
{
    big_reset();
    vtm_plan plan;
    vf_err e;
    /* 1x1 terrain */
    raster one = make_raster(1, 1, 1);
    one.data[0] = 12;
    vtm_result r1 = voxelize_ok(&one, NULL, &(vtm_params){.zscale = 1}, NULL, &plan);
    ck_assert_int_eq(r1.vols[0].nz, 1);
    ck_assert_int_eq(r1.tiles[0].z0, 11);
    ck_assert_int_eq(r1.vols[0].top[0], 1);
    ck_assert_int_eq(r1.vols[0].levels, 1);
    vtm_result r1s = voxelize_ok(
        &one, NULL, &(vtm_params){.zscale = 1, .splat_sigma = 1, .thin = 1}, NULL, &plan);
    ck_assert_int_eq(r1s.count, 1);
    /* 1x1 cannot be split */
    ck_assert_int_eq(vtm_plan_init(&plan, &one, NULL, &(vtm_params){.tiles_x = 2}, &e),
                     VF_ERR_INVALID);
    free(one.data);

    /* flat terrain: every column identical, nz 1 */
    raster flat = make_raster(9, 7, 1);
    for (int i = 0; i < 63; i++)
        flat.data[i] = 5;
    vtm_result rf = voxelize_ok(&flat, NULL, &(vtm_params){.zscale = 1}, NULL, &plan);
    ck_assert_int_eq(rf.vols[0].nz, 1);
    for (int c = 0; c < 63; c++)
        ck_assert_uint_eq(rf.vols[0].vox[c], rf.vols[0].vox[0]);
    vtm_result rft = voxelize_ok(&flat, NULL, &(vtm_params){.zscale = 1, .thin = 1}, NULL, &plan);
    ck_assert_uint_eq(volume_stored_voxels(&rft.vols[0]), 63);

    /* s16 limits in one tile: 65535 m at 1 m per voxel does not fit 65535 voxels */
    flat.data[0] = -32768;
    flat.data[62] = 32767;
    ck_assert_int_eq(vtm_plan_init(&plan, &flat, NULL, &(vtm_params){.zscale = 1}, &e), VF_OK);
    vtm_result rr;
    ck_assert_int_eq(vtm_voxelize(&plan, &big, NULL, &rr, &e), VF_ERR_RANGE);
    ck_assert_msg(strstr(e.msg, "65535") && strstr(e.msg, "zscale"), "%s", e.msg);
    /* at 2 m per voxel it fits, and the columns count exactly */
    vtm_result rl = voxelize_ok(&flat, NULL, &(vtm_params){.zscale = 2, .thin = 1}, NULL, &plan);
    ck_assert_int_eq(rl.tiles[0].z0, -16384 - 1);
    ck_assert_int_eq(rl.tiles[0].z0 + rl.vols[0].top[(size_t)6 * 9 + 0], -16384);
    ck_assert_int_eq(rl.tiles[0].z0 + rl.vols[0].top[8], (int)floor(32767 / 2.0 + 0.5));
    /* ... or split into tiles that each span less */
    vtm_result rs =
        voxelize_ok(&flat, NULL, &(vtm_params){.zscale = 1, .thin = 1, .tiles_x = 2}, NULL, &plan);
    ck_assert_int_eq(rs.count, 2);

    /* zscale tiny: refused with the reason; huge: everything in one voxel */
    ck_assert_int_eq(vtm_plan_init(&plan, &flat, NULL, &(vtm_params){.zscale = 1e-9}, &e),
                     VF_ERR_RANGE);
    ck_assert(strstr(e.msg, "too small") != NULL);
    vtm_result rh = voxelize_ok(&flat, NULL, &(vtm_params){.zscale = 1e9}, NULL, &plan);
    ck_assert_int_eq(rh.vols[0].nz, 1);
    /* a box that does not fit the arena: refused, nothing left allocated */
    for (int i = 0; i < 63; i++)
        flat.data[i] = (float)(i * 1000 % 30000);
    ck_assert_int_eq(vtm_plan_init(&plan, &flat, NULL, &(vtm_params){.zscale = 1}, &e), VF_OK);
    vtm_tile t;
    ck_assert_int_eq(vtm_tile_measure(&plan, 0, 0, &big, NULL, &t, &e), VF_OK);
    ck_assert_uint_gt(t.bytes, (size_t)63 * 29000 * 4);
    static unsigned char small_mem[1 << 20];
    arena small;
    arena_init(&small, small_mem, sizeof small_mem, "small");
    volume v;
    ck_assert_int_eq(vtm_voxelize_tile(&plan, &t, &small, NULL, &v, &e), VF_ERR_NOMEM);
    ck_assert(strstr(e.msg, "needs") != NULL);
    ck_assert_uint_eq(small.used, 0);
    vtm_result rn;
    ck_assert_int_eq(vtm_voxelize(&plan, &small, NULL, &rn, &e), VF_ERR_NOMEM);
    ck_assert_uint_eq(small.used, 0);

    /* bad parameters */
    ck_assert_int_eq(vtm_plan_init(&plan, &flat, NULL, &(vtm_params){.lod = 13}, &e),
                     VF_ERR_INVALID);
    ck_assert_int_eq(vtm_plan_init(&plan, &flat, NULL, &(vtm_params){.splat_sigma = -1}, &e),
                     VF_ERR_INVALID);
    ck_assert_int_eq(vtm_plan_init(&plan, &flat, NULL, &(vtm_params){.zscale = NAN}, &e),
                     VF_ERR_INVALID);
    ck_assert_int_eq(vtm_plan_init(&plan, &flat, NULL, &(vtm_params){.tiles_x = 10}, &e),
                     VF_ERR_INVALID);
    raster rgb = make_raster(9, 7, 3);
    ck_assert_int_eq(vtm_plan_init(&plan, &rgb, NULL, NULL, &e), VF_ERR_INVALID);
    free(rgb.data);
    free(flat.data);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("vtm");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, column_counts_exact);
    tcase_add_test(tc, spacing_from_georef);
    tcase_add_test(tc, voids_rule);
    tcase_add_test(tc, splat_footprint);
    tcase_add_test(tc, tiled_equals_untiled);
    tcase_add_test(tc, lod_matches_average);
    tcase_add_test(tc, thin_keeps_visible);
    tcase_add_test(tc, deterministic_threads);
    tcase_add_test(tc, pooled_pyramid);
    tcase_add_test(tc, extremes);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
