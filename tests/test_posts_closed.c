/* Suite: posts_closed — the sweep grid's posts in closed form from the
 * heights (posts_closed.h) against the formula and against the posts the
 * voxels give (render_sweep_build_sub over vtm's splatted tiles, the volume
 * path's own iso height and shading), on analytic height fields: a level
 * plane, a tilted plane, a Gaussian hill (its splatted iso follows the
 * hill blurred by the splat's Gaussian: sigma^2 added to the hill's);
 * one and two posts a column; a steep slope and the hard fill; the same
 * bytes for any pool width; vtm_voxelize_rect's strips; bad input refused. Tolerances (measured, then about 2x margin, stated per check):
 * heights in voxels (dz), lit colours in 8-bit levels. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pool.h"
#include "posts_closed.h"
#include "render_rig.h"
#include "scene.h"
#include "terrain_map.h"
#include "testutil.h"
#include "volume.h"
#include "vtm.h"

#define MEM_BYTES ((size_t)192 << 20)
static arena A;
static void setup(void) { rig_arena(&A, MEM_BYTES); }

enum { W = 72, H = 60, SP = 10 }; /* posts, metres a post (= dz: cubic voxels) */

enum field { PLANE, TILT, HILL, STEEP };
#define HILL_S 6.0   /* hill sigma, posts */
#define HILL_A 150.0 /* hill height, metres */

/* The height of field f at post (I, J), J from the south, metres. */
static double field_h(enum field f, double I, double J)
{
    switch (f) {
    case PLANE:
        return 123.4;
    case TILT:
        return 200.0 + 0.3 * I * SP + 0.2 * J * SP;
    case STEEP: /* 3 voxels a post east, 0.5 north */
        return 200.0 + 3.0 * I * SP + 0.5 * J * SP;
    default: {
        double dx = I - W / 2.0, dy = J - H / 2.0;
        return 100.0 + HILL_A * exp(-(dx * dx + dy * dy) / (2 * HILL_S * HILL_S));
    }
    }
}

/* The formula for the splatted iso height: the field convolved with the
 * splat's Gaussian (sigma 1 post): planes unchanged, the hill's sigma^2
 * grows by 1 and its peak drops by the same ratio. */
static double field_iso(enum field f, double I, double J)
{
    if (f != HILL)
        return field_h(f, I, J);
    double s2 = HILL_S * HILL_S, t2 = s2 + 1.0;
    double dx = I - W / 2.0, dy = J - H / 2.0;
    return 100.0 + HILL_A * (s2 / t2) * exp(-(dx * dx + dy * dy) / (2 * t2));
}

typedef struct grids {
    vtm_plan plan;
    raster elev, col;
    scene s;
    render_sweep *vox, *closed;
    int z0[4];
} grids;

static float elev_px[W * H], col_px[W * H];

/* f voxelized (2 x 2 tiles, splat sigma 1, a grey colour raster) into a
 * scene, its voxel-posts grid and its closed-form grid, sub posts a column,
 * the closed form on a pool of `threads` (0: inline). */
static double splat = 1.0;  /* build's vtm splat sigma */
static double rough = -1.0; /* build's posts_closed `rough` (-1: the model everywhere) */

static void build(grids *g, enum field f, int sub, int threads)
{
    for (int r = 0; r < H; r++)
        for (int c = 0; c < W; c++) {
            elev_px[r * W + c] = (float)field_h(f, c, H - 1 - r); /* row 0 north */
            col_px[r * W + c] = 200.0f;
        }
    memset(g, 0, sizeof *g);
    g->elev = (raster){.width = W, .height = H, .channels = 1, .type = VF_TYPE_F32, .data = elev_px};
    g->col = (raster){.width = W, .height = H, .channels = 1, .type = VF_TYPE_F32, .data = col_px};
    vtm_params vp = {.tiles_x = 2, .tiles_y = 2, .splat_sigma = splat, .spacing_x = SP,
                     .spacing_y = SP};
    vf_err e;
    err_clear(&e);
    ck_assert_msg(vtm_plan_init(&g->plan, &g->elev, &g->col, &vp, &e) == VF_OK, "%s", e.msg);
    vtm_result res;
    ck_assert_msg(vtm_voxelize(&g->plan, &A, NULL, &res, &e) == VF_OK, "%s", e.msg);
    ck_assert_int_eq(scene_init(&g->s, &A, res.count, &e), VF_OK);
    scene_set_sun(&g->s, 135.0, 40.0);
    for (int i = 0; i < res.count; i++)
        g->z0[i] = res.tiles[i].z0;
    for (int i = 0; i < res.count; i++) {
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &res.vols[i]};
        ck_assert_int_eq(scene_add(&g->s, &d, &e), VF_OK);
    }
    surface_map *hf;
    ck_assert_int_eq(surface_map_build(&A, &g->s, 127.5f, &hf, &e), VF_OK);
    ck_assert_msg(render_sweep_build_sub(&A, &g->s, hf, NULL, sub, &g->vox, &e) == VF_OK, "%s",
                  e.msg);
    pool *p = NULL;
    if (threads)
        ck_assert_int_eq(pool_create(&A, threads, &p, &e), VF_OK);
    render_sweep_stream b;
    ck_assert_int_eq(render_sweep_stream_begin(&A, &g->s, 127.5f, sub, &b, &e), VF_OK);
    ck_assert_msg(posts_closed_fill(&b, &g->plan, g->z0, rough, p, &e) == VF_OK, "%s",
                  e.msg);
    ck_assert_msg(render_sweep_stream_end(&b, p, &g->closed, &e) == VF_OK, "%s", e.msg);
    if (p)
        pool_destroy(p);
}

static int chan_diff(uint32_t a, uint32_t b)
{
    int m = 0;
    for (int i = 0; i < 3; i++) {
        int d = abs((int)((a >> (8 * i)) & 255) - (int)((b >> (8 * i)) & 255));
        m = d > m ? d : m;
    }
    return m;
}

/* Max differences over the posts at least `margin` posts inside the grid
 * (the edge's clamped posts blur differently from the formula): closed vs
 * formula (voxels), closed vs voxel posts (voxels), lit colours closed vs
 * voxel posts (levels) and vs the formula's shading of the plane's normal
 * (levels, planes only). */
typedef struct diffs {
    double formula, vox;
    int lit_vox, lit_formula;
} diffs;

static diffs compare(const grids *g, enum field f, int margin)
{
    const render_sweep *c = g->closed, *v = g->vox;
    ck_assert_int_eq(c->nx, v->nx);
    ck_assert_int_eq(c->ny, v->ny);
    ck_assert_int_eq(c->sub, v->sub);
    diffs d = {0, 0, 0, 0};
    double dz = g->plan.dz;
    for (int q = margin * c->sub; q < c->ny - margin * c->sub; q++)
        for (int p = margin * c->sub; p < c->nx - margin * c->sub; p++) {
            size_t at = (size_t)(q + 1) * (size_t)c->bw + (size_t)p + 1;
            double zc = c->z[at] + c->gz0, zv = v->z[at] + v->gz0;
            double zf = field_iso(f, (double)p / c->sub, (double)q / c->sub);
            d.formula = fmax(d.formula, fabs(zc - zf) / dz);
            d.vox = fmax(d.vox, fabs(zc - zv) / dz);
            d.lit_vox = chan_diff(c->lit[at], v->lit[at]) > d.lit_vox
                            ? chan_diff(c->lit[at], v->lit[at]) : d.lit_vox;
            if (f != HILL) {
                /* the plane's normal, shade.h's ambient + diffuse, grey 200 */
                double n[3] = {f == TILT ? -0.3 : 0, f == TILT ? -0.2 : 0, 1};
                double nl = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
                double lam = (n[0] * c->sun[0] + n[1] * c->sun[1] + n[2] * c->sun[2]) / nl;
                double k = AMBIENT + DIFFUSE * (lam > 0 ? lam : 0);
                int want = (int)(fmin(1.0, 200.0 / 255.0 * k) * 255.0 + 0.5);
                int got = (int)(c->lit[at] & 255);
                d.lit_formula = abs(got - want) > d.lit_formula ? abs(got - want) : d.lit_formula;
            }
        }
    return d;
}

START_TEST(analytic_fields_match_formula_and_voxels)
{
    static const char *name[3] = {"plane", "tilted plane", "Gaussian hill"};
    /* tolerances [sub - 1][field] (measured: plane, tilted, hill at sub 1 /
     * sub 2): heights vs the formula 0.025, 0.025, 0.053 / 0.025, 0.27,
     * 0.15 voxels (two posts a column: a post on a tile seam takes its
     * tile's edge column, as the voxels do, half a post's rise off the
     * plane); vs the voxel posts 0, 0.012, 0.078 / 0, 0.012, 0.10; lit
     * vs the voxel posts 0, 2, 8 / 0, 3, 11 levels; the tilted plane's lit
     * vs its exact normal 15 / 22 levels (the volume path's own central
     * differences over the splat's profile, which the closed form follows) */
    static const double tol_f[2][3] = {{0.05, 0.05, 0.1}, {0.05, 0.4, 0.25}};
    static const double tol_v[2][3] = {{0.005, 0.025, 0.15}, {0.005, 0.025, 0.2}};
    static const int tol_lv[2][3] = {{1, 4, 14}, {1, 5, 18}};
    static const int tol_lf[2][3] = {{1, 25, 0}, {1, 32, 0}};
    for (int sub = 1; sub <= 2; sub++)
        for (int f = PLANE; f <= HILL; f++) {
            arena_mark mk = arena_get_mark(&A);
            grids g;
            build(&g, (enum field)f, sub, 0);
            diffs d = compare(&g, (enum field)f, 3);
            if (getenv("VF_TEST_VERBOSE"))
                printf("%s sub %d: formula %.4f vox %.4f lit_vox %d lit_formula %d\n", name[f], sub, d.formula, d.vox, d.lit_vox, d.lit_formula);
            ck_assert_msg(d.formula <= tol_f[sub - 1][f], "%s sub %d: %.4f voxels from the formula",
                          name[f], sub, d.formula);
            ck_assert_msg(d.vox <= tol_v[sub - 1][f], "%s sub %d: %.4f voxels from the voxel posts",
                          name[f], sub, d.vox);
            ck_assert_msg(d.lit_vox <= tol_lv[sub - 1][f], "%s sub %d: lit %d levels from the voxel posts",
                          name[f], sub, d.lit_vox);
            if (f != HILL)
                ck_assert_msg(d.lit_formula <= tol_lf[sub - 1][f], "%s sub %d: lit %d levels from the formula",
                              name[f], sub, d.lit_formula);
            /* the bottom-face shades (seen from below the terrain only):
             * the voxels' within a level, or ambient (grey 200 x 0.35 = 70)
             * where the voxel path's shade point sits on the tile's lowest
             * voxel and a one-level density step there turns its
             * normalised gradient up (the model's densities are flat) */
            int sides = 0, amb = 0;
            for (size_t k = 0; k < (size_t)g.closed->cols_x * (size_t)g.closed->cols_y; k++) {
                int ok = chan_diff(g.closed->side[k], g.vox->side[k]) <= 1;
                amb += !ok && g.closed->side[k] == 0x464646u;
                sides += ok;
                ck_assert_msg(ok || g.closed->side[k] == 0x464646u,
                              "%s sub %d: column %zu side %06x vs %06x", name[f], sub, k,
                              g.closed->side[k], g.vox->side[k]);
            }
            if (getenv("VF_TEST_VERBOSE"))
                printf("  sides equal %d, ambient for lit %d\n", sides, amb);
            arena_rewind(&A, mk);
        }
}
END_TEST

START_TEST(same_bytes_for_any_pool_width)
{
    for (int sub = 1; sub <= 2; sub++) {
        arena_mark mk = arena_get_mark(&A);
        grids g0, g2, g3;
        build(&g0, HILL, sub, 0);
        build(&g2, HILL, sub, 2);
        build(&g3, HILL, sub, 3);
        size_t n = (size_t)g0.closed->bw * (size_t)g0.closed->bh;
        ck_assert(!memcmp(g0.closed->z, g2.closed->z, n * sizeof(float)));
        ck_assert(!memcmp(g0.closed->z, g3.closed->z, n * sizeof(float)));
        ck_assert(!memcmp(g0.closed->lit, g2.closed->lit, n * sizeof(uint32_t)));
        ck_assert(!memcmp(g0.closed->lit, g3.closed->lit, n * sizeof(uint32_t)));
        size_t nc = (size_t)g0.closed->cols_x * (size_t)g0.closed->cols_y;
        ck_assert(!memcmp(g0.closed->side, g3.closed->side, nc * sizeof(uint32_t)));
        arena_rewind(&A, mk);
    }
}
END_TEST

/* The exact splat (rough 0: every post) gives the voxel posts' heights;
 * the model stays within 0.078 voxel of it on the hill (bound 0.12). */
START_TEST(exact_splat_option)
{
    arena_mark mk = arena_get_mark(&A);
    grids g;
    build(&g, HILL, 1, 0);
    vf_err e;
    render_sweep_stream b;
    render_sweep *ex;
    ck_assert_int_eq(render_sweep_stream_begin(&A, &g.s, 127.5f, 1, &b, &e), VF_OK);
    ck_assert_int_eq(posts_closed_fill(&b, &g.plan, g.z0, 0.0, NULL, &e), VF_OK);
    ck_assert_int_eq(render_sweep_stream_end(&b, NULL, &ex, &e), VF_OK);
    double m = 0, mv = 0;
    for (size_t k = 0; k < (size_t)ex->bw * (size_t)ex->bh; k++) {
        m = fmax(m, fabs(ex->z[k] - g.closed->z[k]) / g.plan.dz);
        mv = fmax(mv, fabs(ex->z[k] - g.vox->z[k]) / g.plan.dz);
    }
    if (getenv("VF_TEST_VERBOSE"))
        printf("exact vs model %.4f, vs voxel %.4f\n", m, mv);
    ck_assert_msg(m <= 0.12, "exact vs model %.4f voxels", m);
    ck_assert_msg(mv <= 0.002, "exact vs voxel posts %.4f voxels", mv); /* the same splat */
    arena_rewind(&A, mk);
}
END_TEST

/* Without the splat (hard fill: the iso steps at whole voxels) the model
 * is each column's own step: the voxel posts' heights, lit within 2. */
START_TEST(hard_fill_matches_voxels)
{
    splat = 0.0;
    for (int f = TILT; f <= HILL; f++) {
        arena_mark mk = arena_get_mark(&A);
        grids g;
        build(&g, (enum field)f, 1, 0);
        diffs d = compare(&g, (enum field)f, 3);
        if (getenv("VF_TEST_VERBOSE"))
            printf("hard fill field %d: vox %.4f lit_vox %d\n", f, d.vox, d.lit_vox);
        ck_assert_msg(d.vox <= 0.01, "field %d: %.4f voxels from the voxel posts", f, d.vox);
        ck_assert_msg(d.lit_vox <= 2, "field %d: lit %d levels from the voxel posts", f, d.lit_vox);
        arena_rewind(&A, mk);
    }
    splat = 1.0;
}
END_TEST

/* A steep slope (3 voxels a post): the model's iso and normal fail there
 * (the window's columns leave P's ramp); the default `rough`
 * (POSTS_CLOSED_ROUGH) takes the exact splat and gives the voxel posts
 * (measured: model lit 34 levels off; exact 0.029 voxel, lit 1). */
START_TEST(steep_slope_takes_the_exact_splat)
{
    for (int sub = 1; sub <= 2; sub++) {
        arena_mark mk = arena_get_mark(&A);
        grids g;
        build(&g, STEEP, sub, 0);
        diffs m = compare(&g, STEEP, 3);
        arena_rewind(&A, mk);
        rough = POSTS_CLOSED_ROUGH;
        build(&g, STEEP, sub, 2);
        diffs d = compare(&g, STEEP, 3);
        rough = -1.0;
        if (getenv("VF_TEST_VERBOSE"))
            printf("steep sub %d: model vox %.4f lit %d; default vox %.4f lit %d\n", sub, m.vox,
                   m.lit_vox, d.vox, d.lit_vox);
        ck_assert_msg(m.lit_vox > 8, "sub %d: the model's lit is off by %d only", sub, m.lit_vox);
        /* (vtm sums the splat in another order: a density level apart at
         * times, 1/18 voxel on this slope's spread-out profile) */
        ck_assert_msg(d.vox <= 0.06, "sub %d: %.4f voxels from the voxel posts", sub, d.vox);
        ck_assert_msg(d.lit_vox <= 2, "sub %d: lit %d levels from the voxel posts", sub, d.lit_vox);
        arena_rewind(&A, mk);
    }
}
END_TEST

/* vtm_voxelize_rect: a strip of a dense tile's columns on the tile's own z
 * range holds the whole tile's voxels; rectangles outside the tile are
 * refused. */
START_TEST(voxelize_rect_equals_the_tile)
{
    arena_mark mk = arena_get_mark(&A);
    grids g;
    build(&g, HILL, 1, 0);
    vf_err e;
    vtm_tile t;
    ck_assert_int_eq(vtm_tile_measure(&g.plan, 1, 0, &A, NULL, &t, &e), VF_OK);
    volume whole, strip;
    ck_assert_int_eq(vtm_voxelize_tile(&g.plan, &t, &A, NULL, &whole, &e), VF_OK);
    const int rect[3][4] = {{0, 0, t.nx, 2}, {t.nx - 2, 0, 2, t.ny}, {3, 4, 5, 6}};
    for (int r = 0; r < 3; r++) {
        arena_mark m2 = arena_get_mark(&A);
        ck_assert_int_eq(vtm_voxelize_rect(&g.plan, &t, rect[r][0], rect[r][1], rect[r][2],
                                           rect[r][3], &A, NULL, &strip, &e),
                         VF_OK);
        ck_assert_int_eq(strip.nz, whole.nz);
        ck_assert(fabs(strip.origin[0] - (whole.origin[0] + rect[r][0] * g.plan.sx)) < 1e-9);
        for (int j = 0; j < rect[r][3]; j++)
            for (int i = 0; i < rect[r][2]; i++)
                for (int k = 0; k < whole.nz; k++)
                    ck_assert_uint_eq(volume_get(&strip, i, j, k),
                                      volume_get(&whole, rect[r][0] + i, rect[r][1] + j, k));
        arena_rewind(&A, m2);
    }
    ck_assert_int_eq(vtm_voxelize_rect(&g.plan, &t, t.nx - 1, 0, 2, 1, &A, NULL, &strip, &e),
                     VF_ERR_INVALID);
    ck_assert_int_eq(vtm_voxelize_rect(&g.plan, &t, 0, 0, 0, 1, &A, NULL, &strip, &e),
                     VF_ERR_INVALID);
    arena_rewind(&A, mk);
}
END_TEST

START_TEST(bad_input_refused)
{
    arena_mark mk = arena_get_mark(&A);
    grids g;
    build(&g, PLANE, 1, 0);
    vf_err e;
    err_clear(&e);
    ck_assert_int_eq(posts_closed_fill(NULL, &g.plan, NULL, -1, NULL, &e), VF_ERR_INVALID);
    ck_assert_str_ne(e.msg, "");
    /* a plan of another size than the grid's terrain */
    static float small[8 * 8];
    raster r = {.width = 8, .height = 8, .channels = 1, .type = VF_TYPE_F32, .data = small};
    vtm_params vp = {.splat_sigma = 1.0, .spacing_x = SP, .spacing_y = SP};
    vtm_plan other;
    ck_assert_int_eq(vtm_plan_init(&other, &r, NULL, &vp, &e), VF_OK);
    render_sweep_stream b;
    ck_assert_int_eq(render_sweep_stream_begin(&A, &g.s, 127.5f, 1, &b, &e), VF_OK);
    size_t used = A.used;
    err_clear(&e);
    ck_assert_int_eq(posts_closed_fill(&b, &other, NULL, -1, NULL, &e), VF_ERR_UNSUPPORTED);
    ck_assert_ptr_nonnull(strstr(e.msg, "level grid"));
    ck_assert_uint_eq(A.used, used);
    /* an arena too small for the scratch: NOMEM, nothing kept */
    arena tiny;
    static unsigned char mem[4096];
    arena_init(&tiny, mem, sizeof mem, "tiny");
    render_sweep_stream b2 = b;
    b2.a = &tiny;
    ck_assert_int_eq(posts_closed_fill(&b2, &g.plan, NULL, -1, NULL, &e), VF_ERR_NOMEM);
    ck_assert_uint_eq(tiny.used, 0);
    arena_rewind(&A, mk);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("posts_closed");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 60);
    tcase_add_checked_fixture(tc, setup, NULL);
    tcase_add_test(tc, analytic_fields_match_formula_and_voxels);
    tcase_add_test(tc, same_bytes_for_any_pool_width);
    tcase_add_test(tc, exact_splat_option);
    tcase_add_test(tc, hard_fill_matches_voxels);
    tcase_add_test(tc, steep_slope_takes_the_exact_splat);
    tcase_add_test(tc, voxelize_rect_equals_the_tile);
    tcase_add_test(tc, bad_input_refused);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? 1 : 0;
}
