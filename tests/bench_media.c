/* bench_media — the cost and accuracy of media and height fog in the
 * flythrough.
 *
 * The bundled terrain (resident, line sweep) flown at 1280x720, `balanced`,
 * 2 threads (the caller + 1 worker), over N poses spread over the whole
 * assets/default.path loop, three ways: the terrain alone; with the height
 * fog of assets/clouds/flight.scene; with that fog and its six clouds
 * (three on the path, three above it).
 *  - full quality (a 1 s budget: every frame at ladder step 0; a warning
 *    if not): each pose rendered by the three flights in turn (the order
 *    rotating), REPS passes over the loop: median frame time of each flight
 *    per pass and over all; the fog's cost (fog / terrain, target <= +5 %)
 *    and the clouds' (fog + clouds / fog, target <= 1.5);
 *  - the 60 Hz budget (16.67 ms): median, p99, missed frames, mean ladder
 *    step of each flight (each pose jumps 1/N of the loop from the last, so
 *    the controller sees a new view every frame), and the frames the cloudy
 *    flight missed that the terrain alone made (target 0);
 *  - accuracy: at 4 poses, PSNR of the full-quality frames (fog + clouds,
 *    fog only) against the volume path's `reference` render of the same
 *    scene from the same camera (target >= 35 dB); and at the same poses
 *    the PSNR each media level of the ladder and the guard costs (the media
 *    pass at that level over one terrain frame).
 * At 60 Hz the repetitions (REPS) alternate the flights; each
 * repetition's medians are printed. Writes out/bench/media.md and out/bench/media.csv.
 * VF_BENCH_QUICK=1: 60 poses and one reference pose. VF_BENCH_MEDIA_GRIDS=1: only
 * the empty-space grids' A/B (each pose with and without them, alternating).
 * VF_BENCH_MEDIA_LEVELS_AT=I: only the media levels' PSNR and pass steps at pose I.
 * VF_BENCH_MEDIA_LOG=1: each 60 Hz frame's probe (render_media_estimate) and pass. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "arena.h"
#include "camera.h"
#include "engine_internal.h"
#include "fly_media.h"
#include "load.h"
#include "media.h"
#include "packer.h"
#include "path.h"
#include "plat.h"
#include "render.h"
#include "render_media.h"
#include "scene.h"
#include "testutil.h"
#include "vfly.h"

#define W 1280
#define H 720
#define REPS 3

typedef struct flight {
    vf_engine *e;
    void *mem;
    size_t bytes;
} flight;

static int open_flight(flight *f, packer_mem *pm, fly_media *fm, const vf_fog *fog, arena *a)
{
    f->bytes = (size_t)512 << 20;
    f->mem = plat_mem_reserve(f->bytes);
    vf_config cfg = {.memory = f->mem, .memory_size = f->bytes, .threads = 1,
                     .quality = VF_QUALITY_BALANCED};
    if (!f->mem || vf_engine_create(&cfg, &f->e) != VF_OK)
        return 1;
    if (fm && fly_media_volumes(fm, f->e, a))
        return 1;
    vf_pack_desc pd = {.read = packer_mem_reader, .user = pm, .max_width = W, .max_height = H,
                       .loaders = 0};
    if (vf_engine_load_pack(f->e, &pd) != VF_OK) {
        fprintf(stderr, "bench_media: %s\n", vf_engine_error(f->e));
        return 1;
    }
    if (fm && fly_media_add(fm, f->e))
        return 1;
    if (fog && vf_engine_set_fog(f->e, fog) != VF_OK)
        return 1;
    return 0;
}

static void close_flight(flight *f)
{
    vf_engine_destroy(f->e);
    plat_mem_release(f->mem, f->bytes);
}

/* One full-quality frame of flight f at pose i of n; returns its ms (and
 * the media pass's in *mms). */
static double one(flight *f, const path *p, int i, int n, uint8_t *fb, double *mms)
{
    vf_framebuffer b = {fb, W, H, (size_t)W * 3};
    path_pose q;
    path_at_time(p, p->duration * i / n, &q);
    vf_frame_stats st;
    if (vf_engine_set_camera(f->e, q.eye, q.fwd, q.up, 60, NULL) != VF_OK ||
        vf_engine_frame(f->e, &b, 1000, &st) != VF_OK) {
        fprintf(stderr, "bench_media: %s\n", vf_engine_error(f->e));
        exit(1);
    }
    if (st.quality_step != 0)
        fprintf(stderr, "bench_media: warning: ladder step %d at full quality\n", st.quality_step);
    *mms = st.media_ms;
    return st.ms;
}

/* Flies the poses; ms[i] each frame's time; returns missed frames (and the
 * mean ladder step in *step, media drawn in the last frame's *media). */
static int fly(flight *f, const path *p, int n, double budget, uint8_t *fb, uint8_t *keep,
               const int *keep_at, int nkeep, double *ms, double *step, double *mmed,
               unsigned char *missed_at)
{
    vf_framebuffer b = {fb, W, H, (size_t)W * 3};
    int missed = 0, k = 0;
    double steps = 0;
    double *mm = malloc(sizeof(double) * (size_t)n);
    for (int i = 0; i < n; i++) {
        path_pose q;
        path_at_time(p, p->duration * i / n, &q);
        vf_frame_stats st;
        if (vf_engine_set_camera(f->e, q.eye, q.fwd, q.up, 60, NULL) != VF_OK ||
            vf_engine_frame(f->e, &b, budget, &st) != VF_OK) {
            fprintf(stderr, "bench_media: %s\n", vf_engine_error(f->e));
            exit(1);
        }
        ms[i] = st.ms;
        mm[i] = st.media_ms;
        missed += st.missed;
        if (missed_at)
            missed_at[i] = (unsigned char)st.missed;
        if (st.missed && getenv("VF_BENCH_MEDIA_MISSES")) /* which poses miss, and how */
            fprintf(stderr, "bench_media: missed: pose %d, %.2f ms (render %.2f, media %.2f), "
                            "step %d, media %d\n",
                    i, st.ms, st.render_ms, st.media_ms, st.quality_step, st.media);
        if (getenv("VF_BENCH_MEDIA_LOG") && st.media_ms > 0) { /* the pass against its estimate */
            render_media_est es;
            render_media_stats ps;
            media_last(f->e, &es, &ps);
            fprintf(stderr, "bench_media: log %d %.3f %d %.2f %.0f %.4f %.4f %.2f %.2f %llu %llu %.3f %.3f %.1f %d\n",
                    i, budget, st.quality_step, (double)st.media_step, es.area, es.hit, es.cut,
                    es.terrain_steps, es.media_steps, (unsigned long long)ps.steps,
                    (unsigned long long)ps.pixels, st.media_ms, st.ms, es.instances, es.opaque);
        }
        steps += st.quality_step;
        if (keep && k < nkeep && keep_at[k] == i)
            memcpy(keep + (size_t)k++ * W * H * 3, fb, (size_t)W * H * 3);
    }
    *step = steps / n;
    *mmed = test_quantile(mm, n, 0.5);
    free(mm);
    return missed;
}

/* The reference render (volume path) of flight f's terrain + live media
 * at pose q. */
static void reference(flight *f, const path_pose *q, uint8_t *rgb, arena *a)
{
    vf_framebuffer b = {rgb, W, H, (size_t)W * 3};
    vf_frame_stats st;
    vf_engine_set_camera(f->e, q->eye, q->fwd, q->up, 60, NULL);
    vf_engine_frame(f->e, &b, 1000, &st); /* sets the camera state */
    camera cam;
    const scene *ts = frame_resident_scene(f->e, &cam);
    const scene_inst *const *mi;
    int nm = media_instances(f->e, &mi);
    arena_mark m = arena_get_mark(a);
    scene s = *ts;
    s.cap = s.count = ts->count + nm;
    s.inst = arena_push_array(a, (size_t)s.cap, sizeof(scene_inst), 64);
    memcpy(s.inst, ts->inst, (size_t)ts->count * sizeof(scene_inst));
    for (int k = 0; k < nm; k++)
        s.inst[ts->count + k] = *mi[k];
    render_desc rd = {.max_w = W, .max_h = H, .max_instances = s.count, .workers = 2};
    render_ctx *rc;
    vf_err e;
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_REFERENCE);
    if (render_ctx_create(a, &rd, &rc, &e) != VF_OK ||
        render_frame(rc, f->e->pool, &s, &cam, &o, rgb, W, H, (size_t)W * 3, NULL, &e) != VF_OK) {
        fprintf(stderr, "bench_media: reference: %s\n", e.msg);
        exit(1);
    }
    arena_rewind(a, m);
}

/* The media levels the flight uses (frame.c): sample spacing and ray grid
 * as multiples of the `balanced` preset's media_step and media_res. Level
 * "preset" is the preset's own spacing; 0-2 the ladder's, "guard fine"
 * and "guard coarse" the per-frame guard's levels. */
#define NLEV 6
static const char *const lev_name[NLEV] = {"preset", "0", "1", "2", "guard fine", "guard coarse"};
static const float lev_step[NLEV] = {1, 2, 4, 4, 8, 8};
static const int lev_res[NLEV] = {1, 1, 1, 2, 1, 4};
static uint64_t lev_steps[NLEV]; /* the last media_levels' pass steps */

/* PSNR against ref (the reference render at the pose cloudy last drew) of
 * the cloudy flight's media at each level over the same terrain frame (the
 * volume path at `balanced`, 53 dB from its reference, so the media's
 * error shows). Not timed: the terrain depth under the media comes from
 * the volume here, not from the surface maps as in the flight. */
static void media_levels(flight *cloudy, const uint8_t *ref, arena *a, double *db)
{
    camera cam;
    const scene *ts = frame_resident_scene(cloudy->e, &cam);
    const scene_inst *const *mi;
    int nm = media_instances(cloudy->e, &mi);
    arena_mark m = arena_get_mark(a);
    render_desc rd = {.max_w = W, .max_h = H, .max_instances = ts->count, .workers = 2};
    render_ctx *rc;
    render_media *rm;
    vf_err e;
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_BALANCED);
    uint8_t *bare = arena_push(a, (size_t)W * H * 3, 64), *img = arena_push(a, (size_t)W * H * 3, 64);
    if (!bare || !img || render_ctx_create(a, &rd, &rc, &e) != VF_OK ||
        render_media_create(a, nm, ts->count, 2, W, H, &rm, &e) != VF_OK ||
        render_frame(rc, cloudy->e->pool, ts, &cam, &o, img, W, H, (size_t)W * 3, NULL, &e) != VF_OK) {
        fprintf(stderr, "bench_media: media levels: %s\n", e.msg);
        exit(1);
    }
    memcpy(bare, img, (size_t)W * H * 3);
    for (int l = 0; l < NLEV; l++) {
        memcpy(img, bare, (size_t)W * H * 3);
        render_media_stats ms;
        if (render_media_run(rm, rc, cloudy->e->pool, mi, NULL, NULL, nm, o.media_step * lev_step[l],
                             o.media_res * lev_res[l], &ms, &e) != VF_OK) {
            fprintf(stderr, "bench_media: media levels: %s\n", e.msg);
            exit(1);
        }
        db[l] = render_psnr(img, ref, W, H, (size_t)W * 3);
        lev_steps[l] = ms.steps;
    }
    arena_rewind(a, m);
}

int main(void)
{
    int quick = getenv("VF_BENCH_QUICK") && atoi(getenv("VF_BENCH_QUICK"));
    int n = quick ? 60 : 160, nref = quick ? 1 : 4;
    size_t ab = (size_t)1 << 30;
    void *amem = plat_mem_reserve(ab);
    arena a;
    arena_init(&a, amem, ab, "bench");
    raster el, co;
    vf_err e;
    packer_mem pm;
    static fly_media fm;
    if (load_raster("assets/jacksboro_elev_403x344_s16le.raw", NULL, &a, &el, &e) != VF_OK ||
        load_raster("assets/jacksboro_color_403x344_rgb_planar.raw", NULL, &a, &co, &e) != VF_OK ||
        packer_build_mem(&el, &co, 64, &a, &pm, &e) != VF_OK) {
        fprintf(stderr, "bench_media: %s\n", e.msg);
        return 1;
    }
    if (fly_media_scene(&fm, "assets/clouds/flight.scene", &a))
        return 1;
    flight bare, foggy, cloudy;
    if (open_flight(&bare, &pm, NULL, NULL, &a) || open_flight(&foggy, &pm, NULL, &fm.fog, &a) ||
        open_flight(&cloudy, &pm, &fm, NULL, &a))
        return 1;
    vf_terrain_info ti;
    vf_engine_terrain(bare.e, &ti);
    path p;
    if (test_default_path(&a, ti.width_m, ti.height_m, ti.hmax, &p, &e) != VF_OK) {
        fprintf(stderr, "bench_media: path: %s\n", e.msg);
        return 1;
    }
    /* reference poses: frames of the cloudy flight with clouds covering most pixels */
    int keep_at[8];
    for (int k = 0; k < nref; k++)
        keep_at[k] = (int)((double)n * (0.06 + 0.23 * k));
    uint8_t *fb = malloc((size_t)W * H * 3);
    uint8_t *kc = malloc((size_t)W * H * 3 * (size_t)nref),
            *kb = malloc((size_t)W * H * 3 * (size_t)nref), *ref = malloc((size_t)W * H * 3);
    double *ms = malloc(sizeof(double) * (size_t)n);
    if (getenv("VF_BENCH_MEDIA_LEVELS_AT")) { /* only the media levels at this pose */
        int at = atoi(getenv("VF_BENCH_MEDIA_LEVELS_AT"));
        path_pose q;
        path_at_time(&p, p.duration * at / n, &q);
        double db[NLEV];
        reference(&cloudy, &q, ref, &a);
        media_levels(&cloudy, ref, &a, db);
        for (int l = 0; l < NLEV; l++)
            fprintf(stderr, "bench_media: pose %d level %s: %.2f dB, %llu steps\n", at,
                    lev_name[l], db[l], (unsigned long long)lev_steps[l]);
        return 0;
    }
    /* the empty-space grids (media_occ.h): each pose by the cloudy flight
     * with and without them in turn (the order alternating), same images */
    double *gm[2], *gf[2], *gr = malloc(sizeof(double) * (size_t)n);
    for (int g = 0; g < 2; g++) {
        gm[g] = malloc(sizeof(double) * (size_t)n);
        gf[g] = malloc(sizeof(double) * (size_t)n);
    }
    for (int i = 0; i < n; i++)
        for (int gg = 0; gg < 2; gg++) {
            int g = (gg + i) % 2; /* 0: with the grids, 1: without */
            media_use_grids(cloudy.e, !g);
            gf[g][i] = one(&cloudy, &p, i, n, fb, &gm[g][i]);
        }
    media_use_grids(cloudy.e, 1);
    for (int i = 0; i < n; i++)
        gr[i] = gm[1][i] > 0 ? gm[0][i] / gm[1][i] : 1.0;
    double grid_ratio = test_quantile(gr, n, 0.5), grid_m[2], grid_f[2];
    for (int g = 0; g < 2; g++) {
        grid_m[g] = test_quantile(gm[g], n, 0.5);
        grid_f[g] = test_quantile(gf[g], n, 0.5);
    }
    fprintf(stderr, "bench_media: empty-space grids: media pass %.2f ms with, %.2f without "
                    "(median of the poses' ratios %.3f); frame %.2f / %.2f ms\n",
            grid_m[0], grid_m[1], grid_ratio, grid_f[0], grid_f[1]);
    if (getenv("VF_BENCH_MEDIA_GRIDS") && atoi(getenv("VF_BENCH_MEDIA_GRIDS")))
        return 0; /* the grids' A/B only */
    /* c = 0: terrain alone, 1: with the scene's height fog, 2: fog and clouds */
    double full[3][REPS], b60[3][REPS], p99[3][REPS], stp[3][REPS], mmed[REPS], dummy;
    int miss[3][REPS];
    /* full quality: each pose rendered by the three flights in turn (the
     * same machine load for the three; the order rotating, so none always
     * meets the caches another warmed), REPS times over the loop */
    double *fq[3], *fmm = malloc(sizeof(double) * (size_t)n * REPS);
    for (int c = 0; c < 3; c++)
        fq[c] = malloc(sizeof(double) * (size_t)n * REPS);
    for (int r = 0; r < REPS; r++)
        for (int i = 0; i < n; i++)
            for (int cc = 0; cc < 3; cc++) {
                int c = (cc + i + r) % 3; /* the order rotates: none always first */
                flight *f = c == 2 ? &cloudy : c ? &foggy : &bare;
                double mm;
                fq[c][r * n + i] = one(f, &p, i, n, fb, &mm);
                if (c == 2)
                    fmm[r * n + i] = mm;
                int k = 0;
                while (k < nref && keep_at[k] != i)
                    k++;
                if (r == 0 && c && k < nref)
                    memcpy((c == 2 ? kc : kb) + (size_t)k * W * H * 3, fb, (size_t)W * H * 3);
            }
    for (int r = 0; r < REPS; r++) {
        for (int c = 0; c < 3; c++) {
            memcpy(ms, fq[c] + (size_t)r * n, sizeof(double) * (size_t)n);
            full[c][r] = test_quantile(ms, n, 0.5);
        }
        memcpy(ms, fmm + (size_t)r * n, sizeof(double) * (size_t)n);
        mmed[r] = test_quantile(ms, n, 0.5);
    }
    double all[3];
    for (int c = 0; c < 3; c++)
        all[c] = test_quantile(fq[c], n * REPS, 0.5);
    double allm = test_quantile(fmm, n * REPS, 0.5);
    fprintf(stderr, "bench_media: full quality, all reps: terrain %.2f ms, fog %.2f (%+.1f %%), "
                    "fog + clouds %.2f (x%.2f of fog), media pass %.2f\n",
            all[0], all[1], 100.0 * (all[1] / all[0] - 1), all[2], all[2] / all[1], allm);
    /* missed with clouds where the terrain-only flight (same rep) made it */
    unsigned char *mat[3];
    int extra[REPS];
    for (int c = 0; c < 3; c++)
        mat[c] = calloc((size_t)n, 1);
    for (int r = 0; r < REPS; r++) {
        for (int c = 0; c < 3; c++) {
            flight *f = c == 2 ? &cloudy : c ? &foggy : &bare;
            miss[c][r] = fly(f, &p, n, 1000.0 / 60, fb, NULL, NULL, 0, ms, &stp[c][r], &dummy,
                             mat[c]);
            b60[c][r] = test_quantile(ms, n, 0.5);
            p99[c][r] = test_quantile(ms, n, 0.99);
            fprintf(stderr, "bench_media: rep %d %s: full quality median %.2f ms; 60 Hz median "
                            "%.2f p99 %.2f missed %d mean step %.2f\n",
                    r, c == 2 ? "fog+clouds" : c ? "fog" : "bare", full[c][r], b60[c][r], p99[c][r], miss[c][r],
                    stp[c][r]);
        }
        extra[r] = 0;
        for (int i = 0; i < n; i++)
            extra[r] += mat[2][i] && !mat[0][i];
    }
    double pc[8], pb[8], lev_db[8][NLEV];
    for (int k = 0; k < nref; k++) {
        path_pose q;
        path_at_time(&p, p.duration * keep_at[k] / n, &q);
        reference(&cloudy, &q, ref, &a);
        pc[k] = render_psnr(kc + (size_t)k * W * H * 3, ref, W, H, (size_t)W * 3);
        media_levels(&cloudy, ref, &a, lev_db[k]);
        fprintf(stderr, "bench_media: pose %d media levels:", k);
        for (int l = 0; l < NLEV; l++)
            fprintf(stderr, " %s %.2f dB;", lev_name[l], lev_db[k][l]);
        fprintf(stderr, "\n");
        reference(&foggy, &q, ref, &a);
        pb[k] = render_psnr(kb + (size_t)k * W * H * 3, ref, W, H, (size_t)W * 3);
        fprintf(stderr, "bench_media: pose %d (frame %d): clouds %.2f dB, bare %.2f dB\n", k,
                keep_at[k], pc[k], pb[k]);
    }
    mkdir("out", 0755);
    mkdir("out/bench", 0755);
    FILE *md = fopen("out/bench/media.md", "w"), *csv = fopen("out/bench/media.csv", "w");
    if (!md || !csv)
        return 1;
    fprintf(md, "# bench_media: %dx%d balanced, 2 threads, %d poses over assets/default.path\n\n",
            W, H, n);
    fprintf(md, "Full quality (1 s budget, step 0; each pose by the three flights in turn): "
                "median frame ms.\n\n| rep | terrain | + fog "
                "| fog cost | + fog + clouds | clouds / fog-only | media pass ms |\n"
                "|---|---|---|---|---|---|---|\n");
    fprintf(csv, "rep,full_bare_ms,full_fog_ms,full_clouds_ms,media_ms,b60_bare_ms,b60_fog_ms,"
                 "b60_clouds_ms,p99_bare_ms,p99_fog_ms,p99_clouds_ms,missed_bare,missed_fog,"
                 "missed_clouds,step_bare,step_fog,step_clouds\n");
    for (int r = 0; r < REPS; r++) {
        fprintf(md, "| %d | %.2f | %.2f | %+.1f %% | %.2f | %.2f | %.2f |\n", r, full[0][r],
                full[1][r], 100.0 * (full[1][r] / full[0][r] - 1), full[2][r],
                full[2][r] / full[1][r], mmed[r]);
        fprintf(csv, "%d,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%d,%d,%d,%.3f,%.3f,%.3f\n",
                r, full[0][r], full[1][r], full[2][r], mmed[r], b60[0][r], b60[1][r], b60[2][r],
                p99[0][r], p99[1][r], p99[2][r], miss[0][r], miss[1][r], miss[2][r], stp[0][r],
                stp[1][r], stp[2][r]);
    }
    fprintf(md, "| all | %.2f | %.2f | %+.1f %% | %.2f | %.2f | %.2f |\n", all[0], all[1],
            100.0 * (all[1] / all[0] - 1), all[2], all[2] / all[1], allm);
    fprintf(md, "\nEmpty-space grids (each pose by the cloudy flight with and without them, "
                "alternating): media pass %.2f ms with, %.2f without, median per-pose ratio "
                "%.3f; frame %.2f / %.2f ms.\n",
            grid_m[0], grid_m[1], grid_ratio, grid_f[0], grid_f[1]);
    fprintf(md, "\n60 Hz budget: median / p99 ms, missed of %d, mean ladder step; missed with "
                "clouds where the terrain alone made it.\n\n| rep | terrain | + fog | + fog + "
                "clouds | clouds-only misses |\n|---|---|---|---|---|\n", n);
    for (int r = 0; r < REPS; r++) {
        fprintf(md, "| %d |", r);
        for (int c = 0; c < 3; c++)
            fprintf(md, " %.2f / %.2f, %d, %.2f |", b60[c][r], p99[c][r], miss[c][r], stp[c][r]);
        fprintf(md, " %d |\n", extra[r]);
    }
    fprintf(md, "\n| pose | PSNR fog + clouds vs reference dB | fog only vs reference dB |\n"
                "|---|---|---|\n");
    for (int k = 0; k < nref; k++)
        fprintf(md, "| %d | %.2f | %.2f |\n", keep_at[k], pc[k], pb[k]);
    fprintf(md, "\nMedia levels (frame.c) over the same `balanced` volume-path terrain frame: "
                "PSNR vs reference dB (sample spacing x, ray grid x of the preset's).\n\n"
                "| pose |");
    for (int l = 0; l < NLEV; l++)
        fprintf(md, " %s (x%g, x%d) |", lev_name[l], (double)lev_step[l], lev_res[l]);
    fprintf(md, "\n|---|");
    for (int l = 0; l < NLEV; l++)
        fprintf(md, "---|");
    fprintf(md, "\n");
    for (int k = 0; k < nref; k++) {
        fprintf(md, "| %d |", keep_at[k]);
        for (int l = 0; l < NLEV; l++)
            fprintf(md, " %.2f |", lev_db[k][l]);
        fprintf(md, "\n");
    }
    fclose(md);
    fclose(csv);
    test_print_file("out/bench/media.md");
    close_flight(&bare);
    close_flight(&foggy);
    close_flight(&cloudy);
    return 0;
}
