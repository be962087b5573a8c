/* Suite: media_fly — media volumes in the flythrough (vfly.h "media",
 * engine/media.c, engine/render_media.c): the swept terrain with media
 * composited over it against the volume path's `reference` render of the
 * same scene (terrain + media), for a camera inside a medium, media
 * crossing the terrain, overlapping media and media beyond the far plane;
 * add / move / remove between frames with nothing allocated; the same
 * bytes for any thread count; `vfly fly --media` errors. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "arena.h"
#include "camera.h"
#include "engine_internal.h"
#include "fly_rig.h"
#include "pack.h"
#include "packer.h"
#include "render.h"
#include "media_occ.h"
#include "render_media.h"
#include "scene.h"
#include "testutil.h"
#include "vfly.h"

int cmd_fly(int argc, char **argv);

#define W 128
#define H 72
#define BLOB 32

/* A soft blob of density (up to 230 in the middle, 0 outside a sphere). */
static uint8_t blob[BLOB * BLOB * BLOB];
static void make_blob(void)
{
    for (int z = 0; z < BLOB; z++)
        for (int y = 0; y < BLOB; y++)
            for (int x = 0; x < BLOB; x++) {
                double dx = (x + 0.5) / BLOB - 0.5, dy = (y + 0.5) / BLOB - 0.5,
                       dz = (z + 0.5) / BLOB - 0.5;
                double r2 = (dx * dx + dy * dy + dz * dz) / 0.25;
                double v = r2 < 1 ? 230 * (1 - r2) * (1 - r2) : 0;
                blob[(z * BLOB + y) * BLOB + x] = (uint8_t)(v + 0.5);
            }
}

typedef struct rig {
    packer_mem pack;
    void *mem;
    vf_engine *e;
    int vol;
} rig;

/* An engine over the generated 256^2 pack (2.56 km of 10 m posts, heights
 * 200-400 m), resident, with the blob registered (15 m voxels: 480 m). */
static void rig_open_mode(rig *r, int threads, int resident, int tile_sweep)
{
    pack_info pi;
    r->pack = fly_rig_pack(256, 64, 0, &pi);
    r->e = fly_rig_engine(&r->mem, 96u << 20, threads, VF_QUALITY_BALANCED);
    make_blob();
    vf_media_grid g = {.density = blob, .nx = BLOB, .ny = BLOB, .nz = BLOB,
                       .spacing = {15, 15, 15}};
    ck_assert_int_eq(vf_engine_media_volume(r->e, &g, &r->vol), VF_OK);
    vf_pack_desc pd = {.read = packer_mem_reader, .user = &r->pack, .max_width = W, .max_height = H,
                       .flags = (resident < 0 ? VF_PACK_NO_RESIDENT : 0u) |
                                (tile_sweep < 0 ? VF_PACK_NO_TILE_SWEEP : 0u)};
    ck_assert_msg(vf_engine_load_pack(r->e, &pd) == VF_OK, "%s", vf_engine_error(r->e));
    vf_terrain_info ti;
    ck_assert_int_eq(vf_engine_terrain(r->e, &ti), VF_OK);
    ck_assert_msg(ti.resident == (resident >= 0), "resident %d: %s", ti.resident,
                  ti.resident_why);
}

static void rig_open(rig *r, int threads)
{
    rig_open_mode(r, threads, 0, 0);
}

static void rig_close(rig *r)
{
    vf_engine_destroy(r->e);
    free(r->mem);
    free(r->pack.buf);
}

static const double EYE[3] = {700, 600, 560}, FWD[3] = {1, 0.8, -0.35}, UP[3] = {0, 0, 1};

static void frame(rig *r, uint8_t *rgb, vf_frame_stats *st)
{
    ck_assert_int_eq(vf_engine_set_camera(r->e, EYE, FWD, UP, 60, NULL), VF_OK);
    vf_framebuffer fb = {rgb, W, H, (size_t)W * 3};
    ck_assert_msg(vf_engine_frame(r->e, &fb, 1000, st) == VF_OK, "%s", vf_engine_error(r->e));
    ck_assert_int_eq(st->quality_step, 0);
}

/* The volume path's `reference` render of the resident terrain plus the
 * engine's live media, from the engine's camera. */
static void reference(rig *r, uint8_t *rgb)
{
    camera cam;
    const scene *ts = frame_resident_scene(r->e, &cam);
    ck_assert_ptr_nonnull(ts);
    const scene_inst *const *mi;
    int nm = media_instances(r->e, &mi);
    static unsigned char mem[8u << 20];
    arena a;
    arena_init(&a, mem, sizeof mem, "ref");
    scene s = *ts;
    s.cap = s.count = ts->count + nm;
    s.inst = arena_push_array(&a, (size_t)s.cap, sizeof(scene_inst), 64);
    ck_assert_ptr_nonnull(s.inst);
    memcpy(s.inst, ts->inst, (size_t)ts->count * sizeof(scene_inst));
    for (int k = 0; k < nm; k++)
        s.inst[ts->count + k] = *mi[k];
    render_desc rd = {.max_w = W, .max_h = H, .max_instances = s.count, .workers = 1};
    render_ctx *rc;
    vf_err e;
    ck_assert_int_eq(render_ctx_create(&a, &rd, &rc, &e), VF_OK);
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_REFERENCE);
    ck_assert_int_eq(render_frame(rc, NULL, &s, &cam, &o, rgb, W, H, (size_t)W * 3, NULL, &e),
                     VF_OK);
}

static double psnr(const uint8_t *a, const uint8_t *b)
{
    return render_psnr(a, b, W, H, (size_t)W * 3);
}

static vf_media_id add(rig *r, double x, double y, double z)
{
    vf_media_desc d = {.volume = r->vol, .translate = {x, y, z}, .sigma = 0.02f};
    vf_media_id id = 0;
    ck_assert_msg(vf_engine_media_add(r->e, &d, &id) == VF_OK, "%s", vf_engine_error(r->e));
    ck_assert_uint_ne(id, 0);
    return id;
}

/* Media case: the frame with media against the reference with media must
 * be close, and closer by a margin than the frame without media (so the
 * media are there and matter). */
static void check_case(const char *name, rig *r, const uint8_t *bare, int drawn)
{
    static uint8_t fly[W * H * 3], ref[W * H * 3];
    vf_frame_stats st;
    frame(r, fly, &st);
    ck_assert_int_eq(st.media, drawn);
    reference(r, ref);
    double with = psnr(fly, ref), without = psnr(bare, ref), change = psnr(fly, bare);
    fprintf(stderr, "media_fly: %-22s %.2f dB vs reference (without media %.2f dB; media change "
                    "the frame by %.2f dB)\n",
            name, with, without, change);
    ck_assert_msg(with >= 30.0, "%s: %.2f dB", name, with);
    ck_assert_msg(with >= without + 3.0, "%s: %.2f dB with, %.2f without", name, with, without);
    ck_assert_msg(change < 35.0, "%s: media change nothing (%.2f dB)", name, change);
}

START_TEST(media_against_reference)
{
    rig r;
    rig_open(&r, 1);
    static uint8_t bare[W * H * 3];
    vf_frame_stats st;
    frame(&r, bare, &st);
    ck_assert_int_eq(st.media, 0);
    /* the camera inside a medium */
    vf_media_id a = add(&r, EYE[0] - 240, EYE[1] - 240, EYE[2] - 240);
    check_case("camera inside", &r, bare, 1);
    ck_assert_int_eq(vf_engine_media_remove(r.e, a), VF_OK);
    /* a medium crossing the terrain, ahead of the camera (ground at 200-400 m) */
    vf_media_id b = add(&r, 1150, 950, 80);
    check_case("crossing the terrain", &r, bare, 1);
    ck_assert_int_eq(vf_engine_media_remove(r.e, b), VF_OK);
    /* two overlapping media above the ground */
    add(&r, 1100, 900, 330);
    add(&r, 1300, 1050, 380);
    check_case("overlapping", &r, bare, 2);
    rig_close(&r);
}
END_TEST

/* Height fog: the swept frame with fog against the volume path's
 * reference with the same fog (and media), closer than the frame without
 * fog; bad fog values refused; clearing it gives the fog-free frame back. */
START_TEST(height_fog_against_reference)
{
    rig r;
    rig_open(&r, 1);
    static uint8_t bare[W * H * 3], fly[W * H * 3], ref[W * H * 3];
    vf_frame_stats st;
    frame(&r, bare, &st);
    vf_fog fog = {.density = 2e-3, .scale = 150, .base = 200, .rgb = {0.8f, 0.8f, 0.85f}};
    ck_assert_int_eq(vf_engine_set_fog(r.e, &fog), VF_OK);
    frame(&r, fly, &st);
    reference(&r, ref);
    double with = psnr(fly, ref), without = psnr(bare, ref);
    fprintf(stderr, "media_fly: height fog             %.2f dB vs reference (without fog %.2f dB)\n",
            with, without);
    ck_assert_msg(with >= 30.0 && with >= without + 3.0, "%.2f / %.2f dB", with, without);
    /* with a medium in front too */
    add(&r, 1100, 900, 330);
    check_case("fog and a medium", &r, bare, 1);
    vf_fog bad = fog;
    bad.scale = 0;
    ck_assert_int_eq(vf_engine_set_fog(r.e, &bad), VF_ERR_INVALID);
    bad = fog;
    bad.rgb[1] = 2;
    ck_assert_int_eq(vf_engine_set_fog(r.e, &bad), VF_ERR_INVALID);
    bad.density = NAN;
    ck_assert_int_eq(vf_engine_set_fog(r.e, &bad), VF_ERR_INVALID);
    const scene_inst *const *mi;
    ck_assert_int_eq(media_instances(r.e, &mi), 1);
    ck_assert_int_eq(vf_engine_media_remove(r.e, 1u << 16 | 1u), VF_OK);
    ck_assert_int_eq(vf_engine_set_fog(r.e, NULL), VF_OK);
    frame(&r, fly, &st);
    ck_assert_int_eq(memcmp(fly, bare, sizeof fly), 0);
    rig_close(&r);
}
END_TEST

/* Media wholly beyond the far plane draw nothing: the frame is the terrain
 * alone, byte for byte (the media pass at the render level, far = 900 m). */
START_TEST(media_beyond_the_far_plane)
{
    rig r;
    rig_open(&r, 0);
    add(&r, 1500, 1300, 350); /* ~1.1 km ahead */
    camera cam;
    const scene *ts = frame_resident_scene(r.e, NULL);
    ck_assert_ptr_nonnull(ts);
    double look[3] = {EYE[0] + FWD[0], EYE[1] + FWD[1], EYE[2] + FWD[2]};
    vf_err e;
    ck_assert_int_eq(camera_look_at(&cam, EYE, look, UP, 60, &e), VF_OK);
    static unsigned char mem[4u << 20];
    arena a;
    arena_init(&a, mem, sizeof mem, "far");
    render_desc rd = {.max_w = W, .max_h = H, .max_instances = ts->count, .workers = 1};
    render_ctx *rc;
    render_media *rm;
    ck_assert_int_eq(render_ctx_create(&a, &rd, &rc, &e), VF_OK);
    ck_assert_int_eq(render_media_create(&a, 4, ts->count, 1, W, H, &rm, &e), VF_OK);
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_BALANCED);
    const scene_inst *const *mi;
    ck_assert_int_eq(media_instances(r.e, &mi), 1);
    static uint8_t img[2][W * H * 3];
    double fars[2] = {900, 5000};
    int drawn[2];
    for (int k = 0; k < 2; k++) {
        ck_assert_int_eq(camera_set_range(&cam, 0.5, fars[k], &e), VF_OK);
        static uint8_t bare[W * H * 3];
        ck_assert_int_eq(render_frame(rc, NULL, ts, &cam, &o, bare, W, H, W * 3, NULL, &e),
                         VF_OK);
        memcpy(img[k], bare, sizeof bare);
        render_media_stats ms;
        ck_assert_int_eq(render_media_run(rm, rc, NULL, mi, NULL, NULL, 1, o.media_step, 1, &ms, &e), VF_OK);
        drawn[k] = ms.drawn;
        /* the guard's probe: nothing beyond the far plane, a part of the frame in view */
        render_media_est est;
        ck_assert_int_eq(render_media_estimate(rm, rc, mi, NULL, NULL, 1, o.media_step, &est, &e),
                         VF_OK);
        double cv = est.area / (W * H);
        if (k == 0)
            ck_assert(cv == 0.0);
        else
            ck_assert_msg(cv > 0.0 && cv < 1.0, "cover %g", cv);
        if (k == 0)
            ck_assert_int_eq(memcmp(img[0], bare, sizeof bare), 0);
        else
            ck_assert_int_ne(memcmp(img[1], bare, sizeof bare), 0);
        memcpy(img[k], bare, sizeof bare);
    }
    ck_assert_int_eq(drawn[0], 0);
    ck_assert_int_eq(drawn[1], 1);
    rig_close(&r);
}
END_TEST

/* Between frames: add, move, remove allocate nothing; a move changes the
 * frame, a removal gives the bare frame back byte for byte; stale ids and
 * a full table are refused. */
START_TEST(add_move_remove_allocate_nothing)
{
    rig r;
    rig_open(&r, 1);
    static uint8_t bare[W * H * 3], img[W * H * 3], prev[W * H * 3];
    vf_frame_stats st;
    frame(&r, bare, &st);
    /* nothing from Check inside the counted loop: results are kept, then asserted */
    int bad = 0, media[12];
    uint64_t a0 = test_alloc_count();
    vf_media_desc dk = {.volume = r.vol, .translate = {1100, 900, 330}, .sigma = 0.02f};
    vf_media_desc dm = dk;
    vf_media_id keep = 0, id = 0;
    bad += vf_engine_media_add(r.e, &dk, &keep) != VF_OK;
    int changed = 0;
    vf_framebuffer fb = {img, W, H, (size_t)W * 3};
    for (int f = 0; f < 12; f++) {
        dm.translate[0] = 1000 + 20 * f;
        dm.translate[1] = 1000;
        dm.translate[2] = 300;
        bad += vf_engine_media_add(r.e, &dm, &id) != VF_OK;
        double t[3] = {1100 + 15 * f, 900, 330};
        bad += vf_engine_media_move(r.e, keep, t) != VF_OK;
        bad += vf_engine_set_camera(r.e, EYE, FWD, UP, 60, NULL) != VF_OK;
        bad += vf_engine_frame(r.e, &fb, 1000, &st) != VF_OK;
        media[f] = st.media;
        if (f > 0)
            changed += memcmp(img, prev, sizeof img) != 0;
        memcpy(prev, img, sizeof img);
        bad += vf_engine_media_remove(r.e, id) != VF_OK;
        bad += vf_engine_media_remove(r.e, id) != VF_ERR_NOT_FOUND;
        bad += vf_engine_media_move(r.e, id, t) != VF_ERR_NOT_FOUND;
    }
    bad += vf_engine_media_remove(r.e, keep) != VF_OK;
    bad += vf_engine_set_camera(r.e, EYE, FWD, UP, 60, NULL) != VF_OK;
    bad += vf_engine_frame(r.e, &fb, 1000, &st) != VF_OK;
    uint64_t a1 = test_alloc_count();
    ck_assert_int_eq(bad, 0);
    for (int f = 0; f < 12; f++)
        ck_assert_int_eq(media[f], 2);
    ck_assert_uint_eq(a1 - a0, 0);
    ck_assert_int_eq(changed, 11);
    ck_assert_int_eq(st.media, 0);
    ck_assert_int_eq(memcmp(img, bare, sizeof img), 0);
    /* the table holds max_media (16) instances */
    vf_media_desc d = {.volume = r.vol, .translate = {0, 0, 2000}};
    for (int k = 0; k < 16; k++)
        ck_assert_int_eq(vf_engine_media_add(r.e, &d, &id), VF_OK);
    ck_assert_int_eq(vf_engine_media_add(r.e, &d, &id), VF_ERR_NOMEM);
    d.volume = 7;
    ck_assert_int_eq(vf_engine_media_add(r.e, &d, &id), VF_ERR_INVALID);
    rig_close(&r);
}
END_TEST

/* The same bytes on 1 and 2 threads (media crossing the terrain and over it). */
START_TEST(media_frames_do_not_depend_on_threads)
{
    static uint8_t img[2][4][W * H * 3];
    for (int t = 0; t < 2; t++) {
        rig r;
        rig_open(&r, t);
        add(&r, 1150, 950, 80);
        add(&r, 1100, 900, 330);
        for (int f = 0; f < 4; f++) {
            double eye[3] = {EYE[0] + 40 * f, EYE[1] + 30 * f, EYE[2]};
            ck_assert_int_eq(vf_engine_set_camera(r.e, eye, FWD, UP, 60, NULL), VF_OK);
            vf_framebuffer fb = {img[t][f], W, H, (size_t)W * 3};
            vf_frame_stats st;
            ck_assert_int_eq(vf_engine_frame(r.e, &fb, 1000, &st), VF_OK);
            ck_assert_int_eq(st.media, 2);
        }
        rig_close(&r);
    }
    ck_assert_int_eq(memcmp(img[0], img[1], sizeof img[0]), 0);
}
END_TEST

/* The streamed paths (the tiles' own sweep grids, and the per-ray surface
 * maps): media drawn, the same bytes on 1 and 2 threads, close to the
 * resident flight's frames (inline loads, so the flights are
 * deterministic once the tiles are in). */
START_TEST(media_on_streamed_paths)
{
    static uint8_t res[W * H * 3], img[2][2][W * H * 3];
    {
        rig r;
        rig_open(&r, 1);
        add(&r, 1150, 950, 80);
        vf_frame_stats st;
        frame(&r, res, &st);
        rig_close(&r);
    }
    for (int m = 0; m < 2; m++)
        for (int t = 0; t < 2; t++) {
            rig r;
            rig_open_mode(&r, t, -1, m ? -1 : 0);
            add(&r, 1150, 950, 80);
            vf_frame_stats st;
            for (int f = 0; f < 30; f++) /* until the view's tiles are in */
                frame(&r, img[m][t], &st);
            ck_assert_int_eq(st.media, 1);
            ck_assert_int_eq(st.swept, !m);
            rig_close(&r);
        }
    for (int m = 0; m < 2; m++) {
        ck_assert_int_eq(memcmp(img[m][0], img[m][1], sizeof img[m][0]), 0);
        double p = psnr(img[m][0], res);
        fprintf(stderr, "media_fly: streamed %s vs resident: %.2f dB\n",
                m ? "ray path" : "tile sweep", p);
        ck_assert_msg(p >= 28.0, "%.2f dB", p);
    }
}
END_TEST

/* The ladder with media live: its first two steps coarsen only the media
 * (step 1: twice the sample spacing, step 2 also the ray grid) at full
 * resolution and the terrain's full quality; later steps are the terrain
 * ladder's, all ten (the ladder has twelve steps). Over a budget the frame
 * cannot keep, the per-frame guard coarsens the media further. Driven down by a tiny budget, then back up one step at a time
 * by a generous one: every step is seen. */
START_TEST(budget_degrades_media_first)
{
    rig r;
    rig_open(&r, 0);
    add(&r, 1100, 900, 330);
    static uint8_t img[W * H * 3];
    vf_framebuffer fb = {img, W, H, (size_t)W * 3};
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_BALANCED);
    int seen[16] = {0};
    for (int f = 0; f < 700; f++) {
        vf_frame_stats st;
        ck_assert_int_eq(vf_engine_set_camera(r.e, EYE, FWD, UP, 60, NULL), VF_OK);
        ck_assert_int_eq(vf_engine_frame(r.e, &fb, f < 20 ? 1e-3 : 1000, &st), VF_OK);
        int s = st.quality_step;
        ck_assert(s >= 0 && s < 12);
        seen[s] = 1;
        ck_assert_int_eq(st.media, 1);
        /* the flight's spacing is twice the preset's; from the second frame
         * over the tiny budget the guard takes the media to its own level
         * (spacing x4) whatever the step */
        float want = 2.0f * o.media_step * (s >= 1 ? 2.0f : 1.0f);
        if (f >= 1 && f < 20)
            want = 2.0f * o.media_step * 4.0f;
        ck_assert_msg(st.media_step == want, "frame %d step %d: media step %g, want %g", f, s,
                      (double)st.media_step, (double)want);
        if (s <= 2)
            ck_assert_float_eq(st.res_scale, 1.0f);
    }
    int n = 0;
    for (int s = 0; s < 12; s++)
        n += seen[s];
    ck_assert_msg(seen[0] && seen[1] && seen[2] && n >= 6, "%d steps seen", n);
    /* the ladder is two steps longer: the terrain's coarsest step stays in reach */
    ck_assert_msg(seen[11], "the media ladder's last step (11) not reached");
    rig_close(&r);
}
END_TEST

/* Registering: bad grids are refused; adding before a pack is refused. */
START_TEST(media_api_refuses_bad_input)
{
    void *mem;
    vf_engine *e = fly_rig_engine(&mem, 16u << 20, 0, VF_QUALITY_FAST);
    make_blob();
    int v;
    vf_media_grid g = {.density = blob, .nx = BLOB, .ny = BLOB, .nz = 0};
    ck_assert_int_eq(vf_engine_media_volume(e, &g, &v), VF_ERR_INVALID);
    g.nz = BLOB;
    g.spacing[1] = NAN;
    ck_assert_int_eq(vf_engine_media_volume(e, &g, &v), VF_ERR_INVALID);
    g.spacing[1] = 0;
    ck_assert_int_eq(vf_engine_media_volume(e, &g, &v), VF_OK);
    ck_assert_int_eq(v, 0);
    vf_media_desc d = {.volume = 0};
    vf_media_id id;
    ck_assert_int_eq(vf_engine_media_add(e, &d, &id), VF_ERR_INVALID); /* no pack yet */
    ck_assert_ptr_nonnull(strstr(vf_engine_error(e), "before vf_engine_load_pack"));
    vf_engine_destroy(e);
    free(mem);
}
END_TEST

/* vfly fly --media: a bad argument is a usage error (exit 2), a missing
 * file a runtime error (exit 1, `vfly: FILE: ...`); a good one draws. */
START_TEST(fly_media_option)
{
    static const char *bad[] = {"cloud.slc", "cloud.slc@1,2", "cloud.slc@1,2,x",
                                "cloud.slc@1,2,3,0", "@1,2,3", "cloud.slc@1,2,3,4,5"};
    for (size_t k = 0; k < sizeof bad / sizeof *bad; k++) {
        char *argv[] = {"fly", "--frames", "1", "--size", "64x36", "--media", (char *)bad[k],
                        NULL};
        char msg[4096];
        int rc = test_run_captured(cmd_fly, 7, argv, 1, msg, sizeof msg);
        ck_assert_msg(rc == 2, "%s: exit %d", bad[k], rc);
        ck_assert_msg(strstr(msg, "vfly: fly: --media expects FILE.slc@X,Y,Z[,SCALE]"),
                      "%s: %s", bad[k], msg);
    }
    {
        char *argv[] = {"fly", "--frames", "1", "--size", "64x36", "--media",
                        "/nonexistent/cloud.slc@1,2,3", NULL};
        char msg[4096];
        int rc = test_run_captured(cmd_fly, 7, argv, 1, msg, sizeof msg);
        ck_assert_int_eq(rc, 1);
        ck_assert_msg(strstr(msg, "vfly: /nonexistent/cloud.slc: "), "%s", msg);
    }
    {
        /* a scene INPUT (terrain from its `flight` line) plus one more cloud
         * right in front of the path's first pose */
        char *argv[] = {"fly", "assets/clouds/flight.scene", "--frames", "2", "--size",
                        "96x54", "--threads", "1", "--media",
                        "assets/clouds/cloud.slc@5000,3500,1000,800", NULL};
        char out[8192];
        int rc = test_run_captured(cmd_fly, 10, argv, 0, out, sizeof out);
        ck_assert_msg(rc == 0, "exit %d: %s", rc, out);
        int media = -1;
        const char *m = strstr(out, "\nmedia: ");
        ck_assert_msg(m && sscanf(m, "\nmedia: %d", &media) == 1, "%s", out);
        ck_assert_int_ge(media, 1);
        ck_assert_ptr_nonnull(strstr(out, "allocs_in_loop: 0"));
    }
}
END_TEST

/* The sky across the horizon without fog: looking level out over the
 * terrain's far edge (the ground beyond the bottom of the frame, so every
 * row below the horizon sees past the edge), a sky column must change
 * smoothly from the haze below the horizon to the sky above it: from row
 * to row its colour changes by at most 2 levels, and that change itself
 * by at most 1 level between neighbouring rows (a hard line at the
 * horizon, the flat haze meeting a steep sky gradient, is a jump of 3 or
 * more). On the swept frame and the volume path's reference. A frame
 * 8 x 720 (60 degrees tall): the rows of a 1280 x 720 view. */
#define SKY_W 8
#define SKY_H 720
static void sky_check(const char *name, const uint8_t *rgb)
{
    int worst_d = 0, worst_dd = 0, at = 0;
    for (int c = 0; c < 3; c++)
        for (int x = 0; x < SKY_W; x++) {
            int prev = 0;
            for (int y = SKY_H / 2 - 60; y < SKY_H / 2 + 60; y++) {
                int a = rgb[((size_t)y * SKY_W + x) * 3 + c];
                int b = rgb[((size_t)(y + 1) * SKY_W + x) * 3 + c];
                int d = b - a;
                if (abs(d) > worst_d)
                    worst_d = abs(d), at = y;
                if (y > SKY_H / 2 - 60 && abs(d - prev) > worst_dd)
                    worst_dd = abs(d - prev), at = y;
                prev = d;
            }
        }
    fprintf(stderr, "media_fly: sky across the horizon (%s): largest row step %d, largest "
                    "change of step %d (row %d)\n",
            name, worst_d, worst_dd, at);
    ck_assert_msg(worst_d <= 2 && worst_dd <= 1, "%s: a line at the horizon (row %d: step %d, "
                  "change of step %d)", name, at, worst_d, worst_dd);
}

START_TEST(sky_continuous_across_the_horizon)
{
    pack_info pi;
    packer_mem pm = fly_rig_pack(256, 64, 0, &pi);
    void *mem;
    vf_engine *e = fly_rig_engine(&mem, 64u << 20, 1, VF_QUALITY_BALANCED);
    vf_pack_desc pd = {.read = packer_mem_reader, .user = &pm, .max_width = SKY_W, .max_height = SKY_H};
    ck_assert_msg(vf_engine_load_pack(e, &pd) == VF_OK, "%s", vf_engine_error(e));
    /* 600 m from the east edge, 1.5 km up (ground 200-400 m): the edge is
     * 60 degrees below the horizon, out of the frame */
    const double eye[3] = {1960, 1280, 1500}, fwd[3] = {1, 0, 0}, up[3] = {0, 0, 1};
    static uint8_t img[SKY_W * SKY_H * 3], ref[SKY_W * SKY_H * 3];
    ck_assert_int_eq(vf_engine_set_camera(e, eye, fwd, up, 60, NULL), VF_OK);
    vf_framebuffer fb = {img, SKY_W, SKY_H, (size_t)SKY_W * 3};
    vf_frame_stats st;
    ck_assert_msg(vf_engine_frame(e, &fb, 1000, &st) == VF_OK, "%s", vf_engine_error(e));
    ck_assert_int_eq(st.swept, 1);
    sky_check("swept", img);
    camera cam;
    const scene *ts = frame_resident_scene(e, &cam);
    ck_assert_ptr_nonnull(ts);
    static unsigned char amem[4u << 20];
    arena a;
    arena_init(&a, amem, sizeof amem, "ref");
    render_desc rd = {.max_w = SKY_W, .max_h = SKY_H, .max_instances = ts->count, .workers = 1};
    render_ctx *rc;
    vf_err er;
    ck_assert_int_eq(render_ctx_create(&a, &rd, &rc, &er), VF_OK);
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_REFERENCE);
    ck_assert_int_eq(render_frame(rc, NULL, ts, &cam, &o, ref, SKY_W, SKY_H, (size_t)SKY_W * 3,
                                  NULL, &er),
                     VF_OK);
    sky_check("reference", ref);
    vf_engine_destroy(e);
    free(mem);
    free(pm.buf);
}
END_TEST

/* The empty-space grid (media_occ.h) on a known medium: two puffs at the
 * ends of a 64x32x32 box with nothing between. Every sample whose brick
 * (or anything within 1.4 voxels of it) reads zero, and every sample
 * outside the occupied extent, has all 8 trilinear voxels zero; the media
 * pass with the grid skips samples (fewer steps) and gives the same bytes
 * as without it, at full and at reduced resolution. */
#define PX 64
#define PY 32
#define PZ 32
static uint8_t puffs[PX * PY * PZ];
static uint32_t occ_vox(const volume *v, int i, int j, int k)
{
    return k < 0 ? 0 : vox_density(volume_get(v, i, j, k)); /* media: 0 below, as shade_fetch */
}
static int occ_zero_at(const volume *v, float x, float y, float z)
{
    int i = (int)floorf(x - 0.5f), j = (int)floorf(y - 0.5f), k = (int)floorf(z - 0.5f);
    for (int c = 0; c < 8; c++)
        if (occ_vox(v, i + (c & 1), j + (c >> 1 & 1), k + (c >> 2 & 1)))
            return 0;
    return 1;
}
START_TEST(empty_space_grid_skips_and_keeps_the_image)
{
    for (int z = 0; z < PZ; z++)
        for (int y = 0; y < PY; y++)
            for (int x = 0; x < PX; x++) {
                double r2a = ((x - 9.5) * (x - 9.5) + (y - 15.5) * (y - 15.5) +
                              (z - 15.5) * (z - 15.5)) / 49.0;
                double r2b = ((x - 53.5) * (x - 53.5) + (y - 15.5) * (y - 15.5) +
                              (z - 12.5) * (z - 12.5)) / 64.0;
                double v = r2a < 1 ? 240 * (1 - r2a) : (r2b < 1 ? 200 * (1 - r2b) : 0);
                puffs[(z * PY + y) * PX + x] = (uint8_t)(v + 0.5);
            }
    rig r;
    pack_info pi;
    r.pack = fly_rig_pack(256, 64, 0, &pi);
    r.e = fly_rig_engine(&r.mem, 96u << 20, 0, VF_QUALITY_BALANCED);
    vf_media_grid g = {.density = puffs, .nx = PX, .ny = PY, .nz = PZ, .spacing = {10, 10, 10}};
    ck_assert_int_eq(vf_engine_media_volume(r.e, &g, &r.vol), VF_OK);
    vf_pack_desc pd = {.read = packer_mem_reader, .user = &r.pack, .max_width = W, .max_height = H};
    ck_assert_msg(vf_engine_load_pack(r.e, &pd) == VF_OK, "%s", vf_engine_error(r.e));
    vf_media_desc md = {.volume = r.vol, .translate = {900, 800, 450}, .sigma = 0.02f};
    vf_media_id id;
    ck_assert_int_eq(vf_engine_media_add(r.e, &md, &id), VF_OK);
    const scene_inst *const *mi;
    ck_assert_int_eq(media_instances(r.e, &mi), 1);
    const volume *v = mi[0]->vol;
    static unsigned char mem[4u << 20];
    arena a;
    arena_init(&a, mem, sizeof mem, "occ");
    media_occ oc;
    vf_err e;
    ck_assert_int_eq(media_occ_create(&a, v->nx, v->ny, v->nz, &oc, &e), VF_OK);
    media_occ_build(&oc, v);
    ck_assert_int_eq(oc.bw * oc.bh * oc.bd, 8 * 4 * 4);
    ck_assert_msg(oc.empty >= 16, "%llu empty bricks", (unsigned long long)oc.empty);
    /* the middle of the gap is empty, the puffs' centres are not */
    ck_assert_int_eq(media_occ_at(&oc, 4, 2, 2), 0);
    ck_assert_int_ne(media_occ_at(&oc, 1, 1, 1), 0);
    ck_assert_int_ne(media_occ_at(&oc, 6, 1, 1), 0);
    /* the bound: every point near an empty brick or outside the extent reads zero */
    int checked = 0;
    for (float z = 0.0f; z <= PZ; z += 0.35f)
        for (float y = 0.0f; y <= PY; y += 0.35f)
            for (float x = 0.0f; x <= PX; x += 0.35f) {
                const float p[3] = {x, y, z};
                int outside = 0;
                for (int c = 0; c < 3; c++)
                    outside |= p[c] < oc.lo[c] || p[c] > oc.hi[c];
                int empty_near = 0;
                for (int c = 0; c < 8 && !empty_near; c++) {
                    const float q[3] = {x + ((c & 1) ? 1.4f : -1.4f),
                                        y + ((c & 2) ? 1.4f : -1.4f),
                                        z + ((c & 4) ? 1.4f : -1.4f)};
                    /* p within 1.4 voxels of the brick holding q, every axis */
                    empty_near = media_occ_at(&oc, (int)floorf(q[0] / MEDIA_OCC_B),
                                              (int)floorf(q[1] / MEDIA_OCC_B),
                                              (int)floorf(q[2] / MEDIA_OCC_B)) == 0;
                }
                if (outside || empty_near || media_occ_at(&oc, (int)(x / MEDIA_OCC_B),
                                                          (int)(y / MEDIA_OCC_B),
                                                          (int)(z / MEDIA_OCC_B)) == 0) {
                    ck_assert_msg(occ_zero_at(v, x, y, z), "density at %g %g %g", (double)x,
                                  (double)y, (double)z);
                    checked++;
                }
            }
    ck_assert_int_gt(checked, 10000);
    /* the pass: along the box's long axis, through both puffs and the gap */
    camera cam;
    const scene *ts = frame_resident_scene(r.e, NULL);
    ck_assert_ptr_nonnull(ts);
    const double eye[3] = {760, 940, 640}, look[3] = {1400, 960, 600};
    ck_assert_int_eq(camera_look_at(&cam, eye, look, UP, 60, &e), VF_OK);
    render_desc rd = {.max_w = W, .max_h = H, .max_instances = ts->count, .workers = 1};
    render_ctx *rc;
    render_media *rm;
    ck_assert_int_eq(render_ctx_create(&a, &rd, &rc, &e), VF_OK);
    ck_assert_int_eq(render_media_create(&a, 4, ts->count, 1, W, H, &rm, &e), VF_OK);
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_BALANCED);
    static uint8_t buf[W * H * 3], bare[W * H * 3], img[2][W * H * 3];
    ck_assert_int_eq(render_frame(rc, NULL, ts, &cam, &o, buf, W, H, W * 3, NULL, &e), VF_OK);
    memcpy(bare, buf, sizeof buf);
    const media_occ *ol[1] = {&oc};
    /* bricks at 0.5 and 2 voxels a sample; at 4 (the flight's `balanced`) the extent only */
    const int res[3] = {1, 4, 4};
    const float step[3] = {0.5f, 2.0f, 4.0f};
    for (int c = 0; c < 3; c++) {
        render_media_stats st[2];
        for (int k = 0; k < 2; k++) {
            memcpy(buf, bare, sizeof bare); /* the pass composites over rc's frame: buf */
            ck_assert_int_eq(render_media_run(rm, rc, NULL, mi, NULL, k ? ol : NULL, 1, step[c],
                                              res[c], &st[k], &e),
                             VF_OK);
            memcpy(img[k], buf, sizeof buf);
            ck_assert_int_eq(st[k].drawn, 1);
        }
        fprintf(stderr, "media_fly: empty-space grid at res %d, step %.1f: %llu of %llu steps "
                        "(%.0f %% skipped), same bytes: %s\n",
                res[c], (double)step[c], (unsigned long long)st[1].steps,
                (unsigned long long)st[0].steps,
                100.0 * (1.0 - (double)st[1].steps / (double)st[0].steps),
                memcmp(img[0], img[1], sizeof bare) ? "no" : "yes");
        ck_assert_int_ne(memcmp(img[0], bare, sizeof bare), 0);
        ck_assert_int_eq(memcmp(img[0], img[1], sizeof bare), 0);
        ck_assert_msg(c == 2 ? st[1].steps < st[0].steps : st[1].steps * 10 < st[0].steps * 8,
                      "%llu of %llu steps", (unsigned long long)st[1].steps,
                      (unsigned long long)st[0].steps);
    }
    rig_close(&r);
}
END_TEST

/* The guard's probe (render_media_estimate) sees a medium the terrain
 * cuts, and none out of view; and what the guard's two levels (frame.c)
 * stand on: a coarse ray grid saves most of the pass where nothing cuts
 * the medium, little where the terrain does (there pixels cast their own
 * rays; at 1280x720 in the bundled flight a coarse grid costs more). */
START_TEST(guard_probe_and_levels)
{
    rig r;
    rig_open(&r, 0);
    static uint8_t bare[W * H * 3], img[W * H * 3];
    vf_frame_stats st;
    vf_media_id b = add(&r, 1150, 950, 80); /* crossing the terrain */
    frame(&r, bare, &st);
    camera cam;
    const scene *ts = frame_resident_scene(r.e, &cam);
    ck_assert_ptr_nonnull(ts);
    static unsigned char mem[4u << 20];
    arena a;
    arena_init(&a, mem, sizeof mem, "guard");
    render_desc rd = {.max_w = W, .max_h = H, .max_instances = ts->count, .workers = 1};
    render_ctx *rc;
    render_media *rm;
    vf_err e;
    ck_assert_int_eq(render_ctx_create(&a, &rd, &rc, &e), VF_OK);
    ck_assert_int_eq(render_media_create(&a, 4, ts->count, 1, W, H, &rm, &e), VF_OK);
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_BALANCED);
    const scene_inst *const *mi;
    int nm = media_instances(r.e, &mi);
    ck_assert_int_eq(nm, 1);
    ck_assert_int_eq(render_frame(rc, NULL, ts, &cam, &o, bare, W, H, W * 3, NULL, &e), VF_OK);
    render_media_est est;
    ck_assert_int_eq(render_media_estimate(rm, rc, mi, NULL, NULL, nm, 8.0f, &est, &e), VF_OK);
    fprintf(stderr, "media_fly: probe: area %.0f px, %d rays, hit %.2f, cut %.2f, %.1f terrain + "
                    "%.1f media steps a ray\n",
            est.area, est.rays, est.hit, est.cut, est.terrain_steps, est.media_steps);
    ck_assert(est.area > 0 && est.area <= W * H);
    ck_assert(est.rays > 0 && est.rays <= 24 * 14);
    ck_assert(est.hit > 0 && est.cut > 0 && est.cut <= est.hit);
    ck_assert(est.terrain_steps > 0 && est.media_steps > 0);
    ck_assert_int_eq(render_media_estimate(rm, rc, mi, NULL, NULL, nm, 0.0f, &est, &e),
                     VF_ERR_INVALID);
    /* the guard's levels: spacing x4 of the flight's (16 voxels), rays every 2 or 8 pixels */
    uint64_t steps[2][2];
    for (int c = 0; c < 2; c++) {
        if (c == 1) { /* above the ground (below 400 m) */
            ck_assert_int_eq(vf_engine_media_remove(r.e, b), VF_OK);
            add(&r, 1100, 900, 450);
            frame(&r, bare, &st);
            nm = media_instances(r.e, &mi);
            ck_assert_int_eq(render_frame(rc, NULL, ts, &cam, &o, bare, W, H, W * 3, NULL, &e),
                             VF_OK);
            ck_assert_int_eq(render_media_estimate(rm, rc, mi, NULL, NULL, nm, 8.0f, &est, &e),
                             VF_OK);
            ck_assert_msg(est.hit > 0 && est.cut == 0, "hit %.2f cut %.2f", est.hit, est.cut);
        }
        for (int k = 0; k < 2; k++) {
            render_media_stats ms;
            memcpy(img, bare, sizeof bare);
            ck_assert_int_eq(render_frame(rc, NULL, ts, &cam, &o, img, W, H, W * 3, NULL, &e),
                             VF_OK);
            ck_assert_int_eq(render_media_run(rm, rc, NULL, mi, NULL, NULL, nm, 16.0f, k ? 8 : 2,
                                              &ms, &e),
                             VF_OK);
            ck_assert_int_eq(ms.drawn, 1);
            steps[c][k] = ms.steps;
        }
        fprintf(stderr, "media_fly: guard levels, %s: %llu steps with rays every 2 px, %llu every "
                        "8\n",
                c ? "above the ground" : "cut by the terrain", (unsigned long long)steps[c][0],
                (unsigned long long)steps[c][1]);
    }
    /* a coarse grid saves most of the pass above the ground, little where the terrain cuts */
    double cut_ratio = (double)steps[0][1] / (double)steps[0][0],
           open_ratio = (double)steps[1][1] / (double)steps[1][0];
    ck_assert_msg(open_ratio < 0.5 && cut_ratio > 3.0 * open_ratio, "coarse / fine %.2f cut, %.2f not",
                  cut_ratio, open_ratio);
    /* nothing in view: an empty estimate */
    camera away = cam;
    const double back[3] = {EYE[0] - FWD[0], EYE[1] - FWD[1], EYE[2] - FWD[2]};
    ck_assert_int_eq(camera_look_at(&away, EYE, back, UP, 60, &e), VF_OK);
    ck_assert_int_eq(render_frame(rc, NULL, ts, &away, &o, img, W, H, W * 3, NULL, &e), VF_OK);
    ck_assert_int_eq(render_media_estimate(rm, rc, mi, NULL, NULL, nm, 8.0f, &est, &e), VF_OK);
    ck_assert(est.area == 0 && est.rays == 0);
    rig_close(&r);
}
END_TEST

static Suite *suite(void)
{
    Suite *s = suite_create("media_fly");
    TCase *t = tcase_create("media");
    tcase_set_timeout(t, 120);
    tcase_add_test(t, media_against_reference);
    tcase_add_test(t, media_beyond_the_far_plane);
    tcase_add_test(t, height_fog_against_reference);
    tcase_add_test(t, add_move_remove_allocate_nothing);
    tcase_add_test(t, media_frames_do_not_depend_on_threads);
    tcase_add_test(t, media_on_streamed_paths);
    tcase_add_test(t, budget_degrades_media_first);
    tcase_add_test(t, media_api_refuses_bad_input);
    tcase_add_test(t, fly_media_option);
    tcase_add_test(t, sky_continuous_across_the_horizon);
    tcase_add_test(t, empty_space_grid_skips_and_keeps_the_image);
    tcase_add_test(t, guard_probe_and_levels);
    suite_add_tcase(s, t);
    return s;
}

int main(void)
{
    SRunner *r = srunner_create(suite());
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? 1 : 0;
}
