/* Suite: stability — numerical extremes of modeling and rendering, each with
 * its tolerance stated next to the assertion:
 *   - a camera 10^7 m from the origin renders what it renders at the origin;
 *   - terrains of 1x1 posts and of the largest side a tile allows;
 *   - elevations at the limits of s16, u16 and f32;
 *   - straight-down, straight-up and grazing rays hit where geometry says;
 *   - vanishing and huge vertical scales give flat terrain or a clean error;
 *   - geographic posts near a pole (0.8 x 93 m) get a bounded voxel height;
 *   - 10^6 frames along a looping path: the pose is a function of the frame
 *     number, so frame 10^6 is exactly frame 0 (no accumulated drift). */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "camera.h"
#include "path.h"
#include "pool.h"
#include "render.h"
#include "scene.h"
#include "testutil.h"
#include "vtm.h"

#define MEM_BYTES ((size_t)256 << 20)

typedef struct world {
    unsigned char *mem;
    arena a;
    raster r;
    vtm_plan plan;
    vtm_result vr;
    scene s;
    render_ctx *rc;
} world;

static void world_open(world *w)
{
    memset(w, 0, sizeof *w);
    w->mem = malloc(MEM_BYTES);
    ck_assert_ptr_nonnull(w->mem);
    arena_init(&w->a, w->mem, MEM_BYTES, "stability");
}

static void world_close(world *w)
{
    free(w->mem);
}

static void raster_new(world *w, int width, int height, vf_type type)
{
    memset(&w->r, 0, sizeof w->r);
    w->r.width = width;
    w->r.height = height;
    w->r.channels = 1;
    w->r.type = type;
    w->r.data = arena_push_array(&w->a, (size_t)width * height, sizeof(float), 64);
    ck_assert_ptr_nonnull(w->r.data);
}

/* Voxelizes w->r with spacing 30 m and the given vertical step, adds it to a
 * new scene at translate (NULL: its own origin), and makes a renderer. */
static vf_status world_build(world *w, double zscale, double exag, const double *translate,
                             vf_err *e)
{
    vtm_params p = {.spacing_x = 30, .spacing_y = 30, .zscale = zscale, .exaggeration = exag};
    vf_status st = vtm_plan_init(&w->plan, &w->r, NULL, &p, e);
    if (st == VF_OK)
        st = vtm_voxelize(&w->plan, &w->a, NULL, &w->vr, e);
    if (st != VF_OK)
        return st;
    ck_assert_int_eq(scene_init(&w->s, &w->a, 2, e), VF_OK);
    double t[3];
    if (translate)
        for (int i = 0; i < 3; i++)
            t[i] = w->vr.vols[0].origin[i] + translate[i];
    scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &w->vr.vols[0], .translate = translate ? t : NULL};
    ck_assert_int_eq(scene_add(&w->s, &d, e), VF_OK);
    render_desc rd = {.max_w = 256, .max_h = 256, .max_instances = 2, .workers = 1};
    ck_assert_int_eq(render_ctx_create(&w->a, &rd, &w->rc, e), VF_OK);
    return VF_OK;
}

static void render(world *w, const camera *c, vf_quality q, uint8_t *rgb, int width, int height)
{
    render_opts o;
    render_opts_preset(&o, q);
    vf_err e;
    vf_status st = render_frame(w->rc, NULL, &w->s, c, &o, rgb, width, height, (size_t)width * 3,
                                NULL, &e);
    ck_assert_msg(st == VF_OK, "render: %s", e.msg);
}

/* Distance to the hit through the image centre. */
static double pick_centre(world *w, const camera *c, vf_quality q)
{
    static uint8_t rgb[16 * 16 * 3];
    render(w, c, q, rgb, 16, 16);
    return render_pick(w->rc, 8.0, 8.0);
}

static double hill(int x, int y)
{
    return 300.0 + 120.0 * sin(x * 0.21) * cos(y * 0.17) + 2.0 * x;
}

START_TEST(camera_far_from_origin)
{
    /* The same terrain and view, once at the origin and once shifted by
     * (1e7, 1e7, 0) m. Cameras keep the eye in double and the renderer works
     * relative to it, so the images must agree. Tolerance: every channel
     * within 2 of 255 and at least 99% of pixels identical. */
    enum { W = 96, H = 64 };
    static uint8_t near_img[W * H * 3], far_img[W * H * 3];
    const double shift[3] = {1e7, 1e7, 0};
    double dist[2];
    for (int k = 0; k < 2; k++) {
        world w;
        vf_err e;
        world_open(&w);
        raster_new(&w, 64, 64, VF_TYPE_F32);
        for (int y = 0; y < 64; y++)
            for (int x = 0; x < 64; x++)
                w.r.data[y * 64 + x] = (float)hill(x, y);
        ck_assert_int_eq(world_build(&w, 5.0, 0, k ? shift : NULL, &e), VF_OK);
        double eye[3] = {960, -300, 900}, look[3] = {960, 1300, 200}, up[3] = {0, 0, 1};
        if (k)
            for (int i = 0; i < 3; i++) {
                eye[i] += shift[i];
                look[i] += shift[i];
            }
        camera c;
        ck_assert_int_eq(camera_look_at(&c, eye, look, up, 60, &e), VF_OK);
        render(&w, &c, VF_QUALITY_BALANCED, k ? far_img : near_img, W, H);
        dist[k] = render_pick(w.rc, W / 2.0, H / 2.0);
        world_close(&w);
    }
    int same = 0, maxd = 0;
    for (int i = 0; i < W * H; i++) {
        int eq = 1;
        for (int ch = 0; ch < 3; ch++) {
            int d = abs(near_img[3 * i + ch] - far_img[3 * i + ch]);
            maxd = d > maxd ? d : maxd;
            eq &= d == 0;
        }
        same += eq;
    }
    ck_assert_msg(maxd <= 2, "max channel difference %d", maxd);
    ck_assert_msg(same >= W * H * 99 / 100, "%d of %d pixels identical", same, W * H);
    /* The hit distance agrees to a millimetre. */
    ck_assert(isfinite(dist[0]));
    ck_assert_msg(fabs(dist[0] - dist[1]) < 1e-3, "pick %.6f vs %.6f", dist[0], dist[1]);
}
END_TEST

START_TEST(one_post_terrain)
{
    /* 1x1 posts: a single 30 m column of height 100 m (zscale 1 m). Looking
     * straight down from 500 m the hit is at 400 m, within one voxel (1 m). */
    world w;
    vf_err e;
    world_open(&w);
    raster_new(&w, 1, 1, VF_TYPE_S16);
    w.r.data[0] = 100.0f;
    ck_assert_int_eq(world_build(&w, 1.0, 0, NULL, &e), VF_OK);
    const volume *v = &w.vr.vols[0];
    ck_assert_int_eq(v->nx, 1);
    ck_assert_int_eq(v->ny, 1);
    ck_assert(v->nz >= 1);
    double eye[3] = {15, 15, 500};
    camera c;
    ck_assert_int_eq(camera_from_angles(&c, eye, 0, -90, 0, 20, &e), VF_OK);
    double d = pick_centre(&w, &c, VF_QUALITY_BALANCED);
    ck_assert_msg(fabs(d - 400.0) <= 1.0, "hit at %g m", d);
    world_close(&w);
}
END_TEST

START_TEST(largest_tile_side)
{
    /* VOLUME_MAX_SIDE posts across in one tile works; one more is refused
     * with a reason (and works as two tiles). */
    world w;
    vf_err e;
    world_open(&w);
    raster_new(&w, VOLUME_MAX_SIDE, 2, VF_TYPE_U8);
    for (int i = 0; i < VOLUME_MAX_SIDE * 2; i++)
        w.r.data[i] = (float)(i % 7);
    vtm_params p = {.spacing_x = 30, .spacing_y = 30, .zscale = 1};
    ck_assert_int_eq(vtm_plan_init(&w.plan, &w.r, NULL, &p, &e), VF_OK);
    ck_assert_int_eq(vtm_voxelize(&w.plan, &w.a, NULL, &w.vr, &e), VF_OK);
    ck_assert_int_eq(w.vr.vols[0].nx, VOLUME_MAX_SIDE);
    world_close(&w);

    world_open(&w);
    raster_new(&w, VOLUME_MAX_SIDE + 1, 2, VF_TYPE_U8);
    memset(w.r.data, 0, sizeof(float) * (VOLUME_MAX_SIDE + 1) * 2);
    vf_status st = vtm_plan_init(&w.plan, &w.r, NULL, &p, &e);
    if (st == VF_OK)
        st = vtm_voxelize(&w.plan, &w.a, NULL, &w.vr, &e);
    ck_assert_int_eq(st, VF_ERR_RANGE);
    ck_assert(e.msg[0] != 0);
    p.tiles_x = 2;
    ck_assert_int_eq(vtm_plan_init(&w.plan, &w.r, NULL, &p, &e), VF_OK);
    ck_assert_int_eq(vtm_voxelize(&w.plan, &w.a, NULL, &w.vr, &e), VF_OK);
    ck_assert_int_eq(w.vr.count, 2);
    ck_assert_int_eq(w.vr.vols[0].nx + w.vr.vols[1].nx, VOLUME_MAX_SIDE + 1);
    world_close(&w);
}
END_TEST

START_TEST(elevation_type_limits)
{
    /* s16 -32768..32767 and u16 0..65535: exact heights (tolerance 0) at a
     * vertical step that fits 65535 voxels; a step that does not fit is a
     * clean VF_ERR_RANGE. f32 +-3.4e38 is refused, never overflowed. */
    static const struct {
        vf_type type;
        float lo, hi;
    } lim[2] = {{VF_TYPE_S16, -32768.0f, 32767.0f}, {VF_TYPE_U16, 0.0f, 65535.0f}};
    for (int k = 0; k < 2; k++) {
        world w;
        vf_err e;
        world_open(&w);
        raster_new(&w, 4, 4, lim[k].type);
        for (int i = 0; i < 16; i++)
            w.r.data[i] = (i & 1) ? lim[k].hi : lim[k].lo;
        vtm_params p = {.spacing_x = 30, .spacing_y = 30, .zscale = 4};
        ck_assert_int_eq(vtm_plan_init(&w.plan, &w.r, NULL, &p, &e), VF_OK);
        ck_assert(w.plan.hmin == lim[k].lo && w.plan.hmax == lim[k].hi);
        ck_assert(vtm_height_at(&w.plan, 0, 3) == lim[k].lo); /* row 0 = north = J 3 */
        ck_assert(vtm_height_at(&w.plan, 1, 3) == lim[k].hi);
        ck_assert_int_eq(vtm_voxelize(&w.plan, &w.a, NULL, &w.vr, &e), VF_OK);
        ck_assert(w.vr.vols[0].nz <= 65535);
        p.zscale = 0.5; /* 131070 voxels: too tall */
        vf_status st = vtm_plan_init(&w.plan, &w.r, NULL, &p, &e);
        if (st == VF_OK)
            st = vtm_voxelize(&w.plan, &w.a, NULL, &w.vr, &e);
        ck_assert_int_eq(st, VF_ERR_RANGE);
        world_close(&w);
    }
    world w;
    vf_err e;
    world_open(&w);
    raster_new(&w, 2, 1, VF_TYPE_F32);
    w.r.data[0] = -3.4e38f;
    w.r.data[1] = 3.4e38f;
    vtm_params p = {.spacing_x = 30, .spacing_y = 30};
    vf_status st = vtm_plan_init(&w.plan, &w.r, NULL, &p, &e);
    if (st == VF_OK)
        st = vtm_voxelize(&w.plan, &w.a, NULL, &w.vr, &e);
    ck_assert_int_eq(st, VF_ERR_RANGE);
    /* all void: plans, voxelizes flat at 0 */
    w.r.data[0] = w.r.data[1] = NAN;
    w.r.voids = 2;
    ck_assert_int_eq(vtm_plan_init(&w.plan, &w.r, NULL, &p, &e), VF_OK);
    ck_assert(vtm_height_at(&w.plan, 0, 0) == 0.0);
    world_close(&w);
}
END_TEST

static void flat_world(world *w, double h, double exag)
{
    vf_err e;
    world_open(w);
    raster_new(w, 64, 64, VF_TYPE_F32);
    for (int i = 0; i < 64 * 64; i++)
        w->r.data[i] = (float)h;
    ck_assert_int_eq(world_build(w, 1.0, exag, NULL, &e), VF_OK);
}

/* A geographic grid near the pole: 3" posts at 89.5 N are 0.8 x 92.7 m.
 * The voxel height is 1/8 of the coarser spacing there (volume_terrain_dz),
 * so a column of 1000 m of relief is ~86 voxels, not ~1200; at 45 degrees
 * (1.5:1 posts) it stays the finer spacing. Both voxelize and render. */
START_TEST(geographic_posts_near_a_pole)
{
    const double lat[2] = {89.5, 45.0};
    for (int k = 0; k < 2; k++) {
        world w;
        vf_err e;
        world_open(&w);
        raster_new(&w, 48, 48, VF_TYPE_F32);
        for (int y = 0; y < 48; y++)
            for (int x = 0; x < 48; x++)
                w.r.data[y * 48 + x] = (float)(hill(x, y) * 3.0);
        w.r.g = (geo){.valid = 1, .geographic = 1, .west = 10, .east = 10 + 47 * 3 / 3600.0,
                      .north = lat[k], .south = lat[k] - 47 * 3 / 3600.0, .dx = 3, .dy = 3};
        vtm_params p = {.splat_sigma = 1};
        ck_assert_int_eq(vtm_plan_init(&w.plan, &w.r, NULL, &p, &e), VF_OK);
        double sx = w.plan.sx, sy = w.plan.sy;
        ck_assert(sx < sy);
        if (k == 0) {
            ck_assert_msg(sx > 0.7 && sx < 0.9 && sy > 92 && sy < 93.5, "%g x %g m", sx, sy);
            ck_assert_double_eq_tol(w.plan.dz, sy / VOLUME_DZ_ASPECT, 1e-12);
        } else {
            ck_assert_double_eq(w.plan.dz, sx);
        }
        ck_assert_int_eq(vtm_voxelize(&w.plan, &w.a, NULL, &w.vr, &e), VF_OK);
        double relief = w.plan.hmax - w.plan.hmin;
        ck_assert_int_le(w.vr.vols[0].nz, (int)(relief / w.plan.dz) + 16);
        ck_assert_int_eq(scene_init(&w.s, &w.a, 2, &e), VF_OK);
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &w.vr.vols[0]};
        ck_assert_int_eq(scene_add(&w.s, &d, &e), VF_OK);
        render_desc rd = {.max_w = 64, .max_h = 64, .max_instances = 2, .workers = 1};
        ck_assert_int_eq(render_ctx_create(&w.a, &rd, &w.rc, &e), VF_OK);
        const volume *v = &w.vr.vols[0];
        double cx = v->origin[0] + 0.5 * v->nx * v->spacing[0];
        double cy = v->origin[1] + 0.5 * v->ny * v->spacing[1];
        camera c;
        double eye[3] = {cx, cy, w.plan.hmax + 2000}, look[3] = {cx, cy + 1, w.plan.hmin};
        double up[3] = {0, 0, 1};
        ck_assert_int_eq(camera_look_at(&c, eye, look, up, 60.0, &e), VF_OK);
        ck_assert(isfinite(pick_centre(&w, &c, VF_QUALITY_BALANCED)));
        world_close(&w);
    }
}
END_TEST

START_TEST(vertical_and_grazing_rays)
{
    /* Flat ground at 200 m, 1 m voxels. Tolerance: the hit point's height is
     * within 0.5 m (half a voxel) of the surface for every ray below. */
    world w;
    vf_err e;
    flat_world(&w, 200.0, 0);
    /* the surface of a flat column sits at its height (splat-free: exact) */
    double eye[3] = {960, 960, 1000};
    camera c;
    ck_assert_int_eq(camera_from_angles(&c, eye, 0, -90, 0, 30, &e), VF_OK);
    double d = pick_centre(&w, &c, VF_QUALITY_BALANCED);
    ck_assert_msg(fabs((1000 - d) - 200) <= 0.5, "straight down: hit at z %g", 1000 - d);
    /* near-vertical: 0.5 degrees off the nadir, towards the north-east */
    ck_assert_int_eq(camera_from_angles(&c, eye, 45, -89.5, 0, 30, &e), VF_OK);
    d = pick_centre(&w, &c, VF_QUALITY_BALANCED);
    ck_assert_msg(fabs((1000 - d * sin(89.5 * M_PI / 180.0)) - 200) <= 0.5, "near-vertical: %g", d);
    ck_assert_int_eq(camera_from_angles(&c, eye, 0, 90, 0, 30, &e), VF_OK);
    ck_assert(isinf(pick_centre(&w, &c, VF_QUALITY_BALANCED))); /* straight up: sky */
    /* grazing: 10 m above the ground, 2 and 1 degrees down, looking north */
    static const double pitch[] = {-2.0, -1.0};
    for (int i = 0; i < 2; i++) {
        double low[3] = {960, 30, 210};
        ck_assert_int_eq(camera_from_angles(&c, low, 0, pitch[i], 0, 30, &e), VF_OK);
        d = pick_centre(&w, &c, VF_QUALITY_HIGH);
        double z = 210 + d * sin(pitch[i] * M_PI / 180.0);
        ck_assert_msg(fabs(z - 200) <= 0.5, "pitch %g: hit %g m away at z %g", pitch[i], d, z);
    }
    world_close(&w);
}
END_TEST

START_TEST(vertical_scales)
{
    /* A vanishing exaggeration (1e-12) flattens the hill to z = 0 (within
     * one 1 m voxel); a huge one (1e9) is a clean VF_ERR_RANGE; zero and
     * negative are refused as invalid. */
    world w;
    vf_err e;
    world_open(&w);
    raster_new(&w, 16, 16, VF_TYPE_F32);
    for (int y = 0; y < 16; y++)
        for (int x = 0; x < 16; x++)
            w.r.data[y * 16 + x] = (float)hill(x, y);
    ck_assert_int_eq(world_build(&w, 1.0, 1e-12, NULL, &e), VF_OK);
    double eye[3] = {240, 240, 100};
    camera c;
    ck_assert_int_eq(camera_from_angles(&c, eye, 0, -90, 0, 20, &e), VF_OK);
    double d = pick_centre(&w, &c, VF_QUALITY_BALANCED);
    ck_assert_msg(fabs(100 - d) <= 1.0, "flattened: hit at z %g", 100 - d);
    vtm_params p = {.spacing_x = 30, .spacing_y = 30, .zscale = 1, .exaggeration = 1e9};
    vf_status st = vtm_plan_init(&w.plan, &w.r, NULL, &p, &e);
    if (st == VF_OK)
        st = vtm_voxelize(&w.plan, &w.a, NULL, &w.vr, &e);
    ck_assert_int_eq(st, VF_ERR_RANGE);
    p.exaggeration = -1;
    ck_assert_int_eq(vtm_plan_init(&w.plan, &w.r, NULL, &p, &e), VF_ERR_INVALID);
    world_close(&w);
}
END_TEST

START_TEST(million_frame_path)
{
    /* A looping path of exactly 10 s flown at 50 frames/s: the pose of frame
     * n is path_at_time(n / 50.0), computed from the frame number, never by
     * adding 1/50 per frame. Frame 10^6 is 2000 loops: the eye must equal
     * frame 0's within 1e-6 m, and no step between frames may exceed the
     * path speed times 1/50 s by more than 1% (the arc-length table has 32
     * samples per segment, so the speed is constant to ~0.1%). Adding 1/50 a
     * million times is shown to drift, which is why the loop must not. */
    static const char text[] = "duration 10\nloop\n"
                               "key 0 0 500\nkey 3000 0 600\nkey 3000 3000 700\nkey 0 3000 600\n";
    static unsigned char mem[1 << 20];
    arena a;
    arena_init(&a, mem, sizeof mem, "path");
    path p;
    vf_err e;
    ck_assert_int_eq(path_parse(&a, text, sizeof text - 1, &p, &e), VF_OK);
    ck_assert_int_eq(path_resolve(&a, &p, 0, 0, 0, &e), VF_OK);
    const double fps = 50.0;
    int frames = test_under_tsan() ? 100000 : 1000000;
    path_pose first, prev, cur;
    path_at_time(&p, 0.0, &first);
    prev = first;
    double step_max = p.speed / fps * 1.01, worst = 0;
    for (int n = 1; n <= frames; n++) {
        path_at_time(&p, n / fps, &cur);
        double dx = cur.eye[0] - prev.eye[0], dy = cur.eye[1] - prev.eye[1],
               dz = cur.eye[2] - prev.eye[2];
        double step = sqrt(dx * dx + dy * dy + dz * dz);
        worst = step > worst ? step : worst;
        prev = cur;
    }
    ck_assert_msg(worst <= step_max, "largest step %.9g m > %.9g m", worst, step_max);
    for (int i = 0; i < 3; i++)
        ck_assert_msg(fabs(cur.eye[i] - first.eye[i]) <= 1e-6, "frame %d eye[%d] %.9f vs %.9f",
                      frames, i, cur.eye[i], first.eye[i]);
    /* the anti-pattern, for the record: t += 1/fps drifts */
    double t = 0;
    for (int n = 0; n < frames; n++)
        t += 1.0 / fps;
    ck_assert(t != frames / fps);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("stability");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, camera_far_from_origin);
    tcase_add_test(tc, one_post_terrain);
    tcase_add_test(tc, largest_tile_side);
    tcase_add_test(tc, elevation_type_limits);
    tcase_add_test(tc, geographic_posts_near_a_pole);
    tcase_add_test(tc, vertical_and_grazing_rays);
    tcase_add_test(tc, vertical_scales);
    tcase_add_test(tc, million_frame_path);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
