/* Suite: offline — vfly.h's offline calls on a generated terrain: the
 * voxelizer (whole scenes and tile by tile, dense planes), views on every
 * path, the sweep-only view of a voxelizer (the same image, less memory), frames that do not depend on the thread count and allocate
 * nothing, marks and rewinds, and the errors of bad input. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "testutil.h"
#include "vfly.h"

enum { TW = 96, TH = 80, FW = 64, FH = 40 };

static float heights[TW * TH];
static float colour[TW * TH * 3];

/* Rolling hills 100..400 m, a ridge across; colour from the height. */
static void make_terrain(void)
{
    for (int y = 0; y < TH; y++)
        for (int x = 0; x < TW; x++) {
            double h = 250 + 100 * sin(x * 0.15) * cos(y * 0.11) + 50 * exp(-0.02 * (y - 40) * (y - 40));
            heights[y * TW + x] = (float)h;
            for (int c = 0; c < 3; c++)
                colour[(y * TW + x) * 3 + c] = (float)fmod(h * (c + 1), 255.0);
        }
}

static vf_raster elev_r(void)
{
    vf_raster r = {.data = heights, .width = TW, .height = TH, .channels = 1};
    return r;
}

static vf_engine *engine(void **mem, int threads)
{
    size_t bytes = 64u << 20;
    *mem = aligned_alloc(64, bytes);
    ck_assert_ptr_nonnull(*mem);
    vf_config cfg = {.memory = *mem, .memory_size = bytes, .threads = threads};
    vf_engine *e;
    ck_assert_int_eq(vf_engine_create(&cfg, &e), VF_OK);
    return e;
}

/* One frame of the generated terrain on path p at threads into out
 * (FW x FH x 3); returns the path taken and the allocations of 4 frames. */
static vf_path frame(int threads, vf_path p, vf_quality q, uint8_t *out, uint64_t *allocs)
{
    void *mem;
    vf_engine *e = engine(&mem, threads);
    vf_raster er = elev_r();
    vf_raster cr = {.data = colour, .width = TW, .height = TH, .channels = 3};
    vf_voxelize_desc vd = {.elev = &er, .color = &cr, .tiles_x = 2, .tiles_y = 1,
                           .spacing_x = 30, .spacing_y = 30, .zscale = 10, .splat_sigma = 1};
    vf_voxelizer *vz;
    vf_voxelize_info vi;
    vf_scene *sc;
    ck_assert_msg(vf_engine_voxelizer(e, &vd, &vz, &vi) == VF_OK, "%s", vf_engine_error(e));
    ck_assert_int_eq(vi.tiles_x, 2);
    ck_assert_int_eq(vi.width, TW);
    ck_assert_msg(vf_voxelizer_scene(e, vz, &sc) == VF_OK, "%s", vf_engine_error(e));
    ck_assert_int_eq(vf_scene_count(sc), 2);
    vf_render_desc rd = {.scene = sc, .path = p, .quality = q, .width = FW, .height = FH};
    vf_view *v;
    vf_view_info info;
    ck_assert_msg(vf_engine_view(e, &rd, &v, &info) == VF_OK, "%s", vf_engine_error(e));
    vf_framebuffer fb = {out, FW, FH, FW * 3};
    vf_render_stats st;
    int bad = 0; /* no ck_assert in the loop: Check's marks allocate */
    uint64_t a0 = test_alloc_count();
    for (int i = 0; i < 4; i++)
        bad |= vf_engine_render(e, v, &rd, &fb, &st) != VF_OK;
    *allocs = test_alloc_count() - a0;
    ck_assert_msg(!bad, "%s", vf_engine_error(e));
    ck_assert_int_eq(st.instances, 2);
    ck_assert_uint_eq(st.rays, (uint64_t)FW * FH);
    ck_assert_uint_lt(st.misses, st.rays); /* the terrain is in view */
    ck_assert_int_eq(st.path, info.path);
    vf_engine_destroy(e);
    free(mem);
    return st.path;
}

START_TEST(every_path_renders_the_same_for_any_thread_count)
{
    make_terrain();
    static const vf_path paths[4] = {VF_PATH_AUTO, VF_PATH_VOLUME, VF_PATH_SURFACE,
                                     VF_PATH_SWEEP};
    static const vf_path taken[4] = {VF_PATH_SWEEP, VF_PATH_VOLUME, VF_PATH_SURFACE,
                                     VF_PATH_SWEEP};
    static uint8_t a[FW * FH * 3], b[FW * FH * 3], vol[FW * FH * 3];
    for (int i = 0; i < 4; i++) {
        uint64_t n0, n1;
        ck_assert_int_eq(frame(0, paths[i], VF_QUALITY_BALANCED, a, &n0), taken[i]);
        ck_assert_int_eq(frame(2, paths[i], VF_QUALITY_BALANCED, b, &n1), taken[i]);
        ck_assert_msg(!memcmp(a, b, sizeof a), "path %d differs with the thread count", i);
        ck_assert_uint_eq(n0, 0);
        ck_assert_uint_eq(n1, 0);
        if (i == 1)
            memcpy(vol, a, sizeof vol);
    }
    /* the sweep is not the volume path's image, but close to it */
    ck_assert_msg(memcmp(vol, a, sizeof a) != 0, "sweep == volume image");
    /* auto without the sweep's presets: the volume path */
    uint64_t n;
    ck_assert_int_eq(frame(1, VF_PATH_AUTO, VF_QUALITY_HIGH, a, &n), VF_PATH_VOLUME);
}
END_TEST

/* One frame of the generated terrain (3 x 3 tiles: every kind of outer
 * face and an inner tile) from eye/look (NULL: the default view) through
 * the whole scene (stream 0: vf_voxelizer_scene + vf_engine_view) or the
 * sweep-only view of the voxelizer, its posts from the voxels (stream 1:
 * VF_RENDER_POSTS_VOXEL) or in closed form (stream 2, the default);
 * returns the arena bytes the view holds, *path the path taken. */
static size_t view_frame(int threads, int stream, vf_path p, vf_quality q, const double *eye,
                         const double *look, uint8_t *out, vf_path *path, uint64_t *allocs)
{
    void *mem;
    vf_engine *e = engine(&mem, threads);
    vf_raster er = elev_r();
    vf_raster cr = {.data = colour, .width = TW, .height = TH, .channels = 3};
    vf_voxelize_desc vd = {.elev = &er, .color = &cr, .tiles_x = 3, .tiles_y = 3,
                           .spacing_x = 30, .spacing_y = 30, .zscale = 10, .splat_sigma = 1};
    vf_voxelizer *vz;
    ck_assert_msg(vf_engine_voxelizer(e, &vd, &vz, NULL) == VF_OK, "%s", vf_engine_error(e));
    size_t used0 = vf_engine_arena_used(e);
    vf_render_desc rd = {.path = p, .quality = q, .width = FW, .height = FH, .eye = eye,
                         .look = look, .flags = stream == 1 ? VF_RENDER_POSTS_VOXEL : 0};
    vf_view *v;
    vf_view_info info;
    vf_scene *sc;
    if (stream) {
        ck_assert_msg(vf_engine_view_voxelizer(e, vz, &rd, &sc, &v, &info) == VF_OK, "%s",
                      vf_engine_error(e));
    } else {
        ck_assert_msg(vf_voxelizer_scene(e, vz, &sc) == VF_OK, "%s", vf_engine_error(e));
        rd.scene = sc;
        ck_assert_msg(vf_engine_view(e, &rd, &v, &info) == VF_OK, "%s", vf_engine_error(e));
    }
    size_t held = vf_engine_arena_used(e) - used0;
    ck_assert_int_eq(vf_scene_count(sc), 9);
    rd.scene = sc;
    vf_framebuffer fb = {out, FW, FH, FW * 3};
    vf_render_stats st;
    int bad = 0;
    uint64_t a0 = test_alloc_count();
    for (int i = 0; i < 3; i++)
        bad |= vf_engine_render(e, v, &rd, &fb, &st) != VF_OK;
    *allocs = test_alloc_count() - a0;
    ck_assert_msg(!bad, "%s", vf_engine_error(e));
    int ground = 0; /* the terrain fills much of the frame: pixels unlike the top left's sky */
    for (int k = 0; k < FW * FH; k++)
        ground += memcmp(out + 3 * k, out, 3) != 0;
    ck_assert_int_gt(ground, FW * FH / 4);
    ck_assert_int_eq(st.path, info.path);
    *path = st.path;
    vf_engine_destroy(e);
    free(mem);
    return held;
}

/* The sweep-only view builds the grid tile by tile and keeps no volumes
 * but the outer faces' voxels: the same image as the whole scene's view,
 * for any thread count and view (side faces S, W from the default view,
 * N, E from the north-east), in less memory; other presets fall back to
 * the whole scene. */
START_TEST(voxelizer_view_streams_the_sweep_with_the_same_image)
{
    make_terrain();
    static uint8_t a[FW * FH * 3], b[FW * FH * 3];
    const double ne_eye[3] = {TW * 30 + 300, TH * 30 + 300, 1200}, ne_look[3] = {1440, 1200, 200};
    const double sw_eye[3] = {-300, -300, 1200}, sw_look[3] = {1440, 1200, 200};
    const double *eyes[3] = {NULL, ne_eye, sw_eye}, *looks[3] = {NULL, ne_look, sw_look};
    static const struct {
        vf_path p;
        vf_quality q;
    } cases[4] = {{VF_PATH_AUTO, VF_QUALITY_BALANCED}, {VF_PATH_AUTO, VF_QUALITY_FAST},
                  {VF_PATH_SWEEP, VF_QUALITY_REFERENCE}, {VF_PATH_AUTO, VF_QUALITY_HIGH}};
    for (int c = 0; c < 4; c++)
        for (int v = 0; v < 3; v++)
            for (int t = 0; t < 3; t += 2) {
                vf_path pa, pb;
                uint64_t na, nb;
                size_t whole = view_frame(t, 0, cases[c].p, cases[c].q, eyes[v], looks[v], a,
                                          &pa, &na);
                size_t part = view_frame(t, 1, cases[c].p, cases[c].q, eyes[v], looks[v], b,
                                         &pb, &nb);
                ck_assert_int_eq(pa, pb);
                ck_assert_int_eq(pa, c == 3 ? VF_PATH_VOLUME : VF_PATH_SWEEP);
                ck_assert_msg(!memcmp(a, b, sizeof a), "case %d view %d threads %d: images differ",
                              c, v, t);
                ck_assert_uint_eq(na, 0);
                ck_assert_uint_eq(nb, 0);
                if (c == 3)
                    ck_assert_uint_eq(part, whole);
                else /* no volumes: the grid, the pyramids, the outer faces' voxels */
                    ck_assert_msg(part < whole * 3 / 4, "held %zu of %zu bytes", part, whole);
            }
}
END_TEST

/* The closed-form posts (the default of the sweep-only view): close to
 * the voxel posts' image (PSNR over 40 dB on this terrain; measured
 * 42.7-55.2), the same bytes for any thread count, holding no more arena
 * than the voxel posts' view (the scratch of either is rewound); the
 * presets that do not sweep render the whole scene as before. */
START_TEST(voxelizer_view_closed_posts)
{
    make_terrain();
    static uint8_t a[FW * FH * 3], b[FW * FH * 3], c1[FW * FH * 3];
    const double ne_eye[3] = {TW * 30 + 300, TH * 30 + 300, 1200}, ne_look[3] = {1440, 1200, 200};
    const double *eyes[2] = {NULL, ne_eye}, *looks[2] = {NULL, ne_look};
    for (int q = 0; q < 2; q++)
        for (int v = 0; v < 2; v++) {
            vf_quality qq = q ? VF_QUALITY_FAST : VF_QUALITY_BALANCED;
            vf_path pa, pb, pc;
            uint64_t na, nb, nc;
            size_t vox = view_frame(1, 1, VF_PATH_AUTO, qq, eyes[v], looks[v], a, &pa, &na);
            size_t cl = view_frame(1, 2, VF_PATH_AUTO, qq, eyes[v], looks[v], b, &pb, &nb);
            view_frame(3, 2, VF_PATH_AUTO, qq, eyes[v], looks[v], c1, &pc, &nc);
            ck_assert_int_eq(pb, VF_PATH_SWEEP);
            ck_assert_int_eq(pa, pb);
            ck_assert_int_eq(pc, pb);
            ck_assert_msg(!memcmp(b, c1, sizeof b), "quality %d view %d: threads change it", q, v);
            ck_assert_uint_eq(nb, 0);
            double se = 0;
            for (size_t k = 0; k < sizeof a; k++)
                se += ((double)a[k] - b[k]) * ((double)a[k] - b[k]);
            double psnr = se > 0 ? 10 * log10(255.0 * 255.0 * (double)sizeof a / se) : 99;
            if (getenv("VF_TEST_VERBOSE"))
                printf("closed vs voxel posts q %d v %d: %.2f dB, %zu vs %zu bytes\n", q, v, psnr, cl, vox);
            ck_assert_msg(psnr > 40, "quality %d view %d: closed vs voxel posts %.2f dB", q, v,
                          psnr);
            ck_assert_msg(memcmp(a, b, sizeof a) != 0, "the closed form is not the voxel posts");
            ck_assert_uint_le(cl, vox);
        }
    /* the volume path still voxelizes every tile (the same bytes either way) */
    vf_path pv;
    uint64_t nv;
    view_frame(1, 0, VF_PATH_AUTO, VF_QUALITY_HIGH, NULL, NULL, a, &pv, &nv);
    ck_assert_int_eq(pv, VF_PATH_VOLUME);
    view_frame(1, 2, VF_PATH_AUTO, VF_QUALITY_HIGH, NULL, NULL, b, &pv, &nv);
    ck_assert_int_eq(pv, VF_PATH_VOLUME);
    ck_assert(!memcmp(a, b, sizeof a));
}
END_TEST

/* The sweep-only view and its scene refuse what they cannot draw. */
START_TEST(voxelizer_view_refuses_other_paths)
{
    make_terrain();
    void *mem;
    vf_engine *e = engine(&mem, 2);
    vf_raster er = elev_r();
    vf_voxelize_desc vd = {.elev = &er, .tiles_x = 2, .tiles_y = 2};
    vf_voxelizer *vz;
    ck_assert_int_eq(vf_engine_voxelizer(e, &vd, &vz, NULL), VF_OK);
    vf_render_desc rd = {.width = 16, .height = 16};
    vf_view *v;
    vf_scene *sc;
    size_t used = vf_engine_arena_used(e);
    ck_assert_int_eq(vf_engine_view_voxelizer(e, NULL, &rd, &sc, &v, NULL), VF_ERR_INVALID);
    rd.width = 0;
    ck_assert_int_eq(vf_engine_view_voxelizer(e, vz, &rd, &sc, &v, NULL), VF_ERR_INVALID);
    ck_assert_uint_eq(vf_engine_arena_used(e), used);
    rd.width = 16;
    ck_assert_int_eq(vf_engine_view_voxelizer(e, vz, &rd, &sc, &v, NULL), VF_OK);
    static uint8_t px[16 * 16 * 3];
    vf_framebuffer fb = {px, 16, 16, 16 * 3};
    rd.scene = sc;
    ck_assert_int_eq(vf_engine_render(e, v, &rd, &fb, NULL), VF_OK);
    rd.path = VF_PATH_VOLUME;
    ck_assert_int_eq(vf_engine_render(e, v, &rd, &fb, NULL), VF_ERR_INVALID);
    ck_assert_ptr_nonnull(strstr(vf_engine_error(e), "no voxels"));
    rd.path = VF_PATH_SURFACE;
    ck_assert_int_eq(vf_engine_render(e, v, &rd, &fb, NULL), VF_ERR_INVALID);
    rd.path = VF_PATH_AUTO;
    rd.ssaa = 2;
    ck_assert_int_eq(vf_engine_render(e, v, &rd, &fb, NULL), VF_ERR_INVALID);
    rd.ssaa = 0;
    ck_assert_int_eq(vf_engine_render(e, v, &rd, &fb, NULL), VF_OK);
    vf_voxel_tile t;
    ck_assert_int_eq(vf_scene_tile(sc, 0, &t), VF_ERR_UNSUPPORTED);
    vf_view *v2;
    ck_assert_int_eq(vf_engine_view(e, &rd, &v2, NULL), VF_ERR_INVALID);
    ck_assert_str_ne(vf_engine_error(e), "");
    vf_engine_destroy(e);
    free(mem);
}
END_TEST

START_TEST(tiles_planes_and_rewinds)
{
    make_terrain();
    void *mem;
    vf_engine *e = engine(&mem, 1);
    vf_raster er = elev_r();
    vf_voxelize_desc vd = {.elev = &er, .tiles_x = 2, .tiles_y = 2, .thin = 1, .zscale = 5};
    vf_voxelizer *vz;
    ck_assert_int_eq(vf_engine_voxelizer(e, &vd, &vz, NULL), VF_OK);
    size_t used = vf_engine_arena_used(e);
    size_t total = 0;
    for (int t = 0; t < 4; t++) {
        size_t m = vf_engine_mark(e);
        vf_voxel_tile tile;
        ck_assert_msg(vf_voxelizer_tile(e, vz, t % 2, t / 2, &tile) == VF_OK, "%s",
                      vf_engine_error(e));
        ck_assert_int_eq(tile.dense, 0);
        ck_assert_uint_lt(tile.stored, (size_t)tile.nx * tile.ny * tile.nz);
        uint8_t *dens, *rgb;
        ck_assert_int_eq(vf_engine_tile_planes(e, &tile, &dens, &rgb), VF_OK);
        /* the bottom slice is solid, the top one empty over every column */
        size_t slice = (size_t)tile.nx * tile.ny, solid = 0, empty = 0;
        for (size_t i = 0; i < slice; i++) {
            solid += dens[i] == 255;
            empty += dens[(size_t)(tile.nz - 1) * slice + i] == 0;
        }
        ck_assert_uint_eq(solid, slice);
        ck_assert_uint_gt(empty, 0);
        total += (size_t)tile.nx * tile.ny;
        vf_engine_rewind(e, m);
        ck_assert_uint_eq(vf_engine_arena_used(e), used);
    }
    ck_assert_uint_eq(total, (size_t)TW * TH);
    vf_voxel_tile none;
    ck_assert_int_eq(vf_voxelizer_tile(e, vz, 2, 0, &none), VF_ERR_INVALID);
    ck_assert_uint_eq(vf_engine_arena_used(e), used);
    vf_engine_destroy(e);
    free(mem);
}
END_TEST

START_TEST(bad_input_is_refused_with_a_message)
{
    make_terrain();
    void *mem;
    vf_engine *e = engine(&mem, 0);
    size_t used = vf_engine_arena_used(e);
    vf_voxelizer *vz;
    vf_voxelize_desc none = {0};
    ck_assert_int_eq(vf_engine_voxelizer(e, &none, &vz, NULL), VF_ERR_INVALID);
    ck_assert_str_ne(vf_engine_error(e), "");
    vf_raster two = {.data = colour, .width = TW, .height = TH, .channels = 2};
    vf_voxelize_desc bad = {.elev = &two};
    ck_assert_int_ne(vf_engine_voxelizer(e, &bad, &vz, NULL), VF_OK);
    ck_assert_str_ne(vf_engine_error(e), "");
    ck_assert_uint_eq(vf_engine_arena_used(e), used);
    /* a frame larger than its view, a quality out of range */
    vf_raster er = elev_r();
    vf_voxelize_desc vd = {.elev = &er};
    vf_scene *sc;
    ck_assert_int_eq(vf_engine_voxelizer(e, &vd, &vz, NULL), VF_OK);
    ck_assert_int_eq(vf_voxelizer_scene(e, vz, &sc), VF_OK);
    vf_render_desc rd = {.scene = sc, .width = 16, .height = 16};
    vf_view *v;
    ck_assert_int_eq(vf_engine_view(e, &rd, &v, NULL), VF_OK);
    static uint8_t px[32 * 32 * 3];
    vf_framebuffer big = {px, 32, 32, 32 * 3};
    ck_assert_int_eq(vf_engine_render(e, v, &rd, &big, NULL), VF_ERR_INVALID);
    rd.quality = VF_QUALITY_COUNT;
    vf_framebuffer fb = {px, 16, 16, 16 * 3};
    ck_assert_int_eq(vf_engine_render(e, v, &rd, &fb, NULL), VF_ERR_INVALID);
    rd.quality = 0;
    double eye[3] = {1, 1, 1};
    rd.eye = rd.look = eye; /* eye == look */
    ck_assert_int_eq(vf_engine_render(e, v, &rd, &fb, NULL), VF_ERR_INVALID);
    ck_assert_str_ne(vf_engine_error(e), "");
    /* a scene file naming a volume that cannot be read */
    vf_file_io io = {0};
    ck_assert_int_eq(vf_engine_scene_file(e, "x.scene", "", 0, &io, &sc), VF_ERR_INVALID);
    vf_engine_destroy(e);
    free(mem);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("offline");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, every_path_renders_the_same_for_any_thread_count);
    tcase_add_test(tc, voxelizer_view_streams_the_sweep_with_the_same_image);
    tcase_add_test(tc, voxelizer_view_closed_posts);
    tcase_add_test(tc, voxelizer_view_refuses_other_paths);
    tcase_add_test(tc, tiles_planes_and_rewinds);
    tcase_add_test(tc, bad_input_is_refused_with_a_message);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
