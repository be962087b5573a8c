/* Benchmark: the terrain suite (issue 16). Terrain the presets were not tuned
 * on, generated or read here, each rendered the way `vfly render` renders
 * terrain (vtm with the default Gaussian splat, sigma 1 voxel, tiles of at
 * most 256 x 256 posts; the line sweep for `balanced` and `fast`), against
 * a Comanche-style column renderer in the same run and the anti-aliased
 * truth, `reference --ssaa 4` (the volume ray path, 16 samples a pixel).
 *
 * Terrains:
 *   - the six DEMs in ../shared/data (five DTED cells, one SRTM HGT);
 *   - rough fBm, 8 octaves of value noise (wavelengths 256 .. 2 posts, gain
 *     0.55), 1 m posts, heights scaled to 0..255 m: 1024^2 and a big side,
 *     VF_BENCH_BIG_SIDE posts (default 4096; 8192 takes ~10 GB of arena in
 *     this pipeline, 61 bytes a post of sweep grid alone, and minutes to
 *     build): the same noise, so the big grid is a larger area of the same
 *     roughness;
 *   - a DTED level 2 cell's size, 1201 x 3601 posts (3" x 1" apart at 40 N),
 *     made from the fractal DTED fixture (N40W105, 1201^2) stacked three
 *     times north-south with mirrored copies meeting at a shared row;
 *   - the steep 16-bit terrain 2000 + 800 sin(37x) cos(23y) + 300 sin(211x
 *     + 97y) m (x, y in [0, 1) across the grid, rounded to integers), 1 m
 *     posts, VF_BENCH_BIG_SIDE posts a side;
 *   - a 1x1 and a 3x2 terrain (heights 5 and 0..5 m, 10 m posts).
 * Views, each at 1280x720:
 *   - low: 300 post spacings above the ground under the eye (300 m over 1
 *     m posts), at the middle of the south-west..east span, 15 % of the
 *     extent north of the south edge, looking north 13 degrees down, 90
 *     degrees horizontal field of view;
 *   - default: `vfly render`'s default camera (tools/cmd_render.c).
 * Per view, 2 threads: `balanced` and `fast` (the sweep, as vfly render
 * takes it; `path` says which ran), the column renderer (bench_render.c's,
 * here over the posts' heights and top-voxel colours, horizon shift for
 * pitch), each VF_BENCH_TERRAIN_REPS (default 5) renders interleaved;
 * medians; PSNR and SSIM (luma, 8x8 windows every 4 pixels) against the
 * reference frame. Build times (voxelize, surface map, sweep grid) and the
 * arena bytes per terrain too.
 *
 * Writes out/bench/terrain.md and terrain.csv, and the DTED level 2 terrain
 * as out/bench/dted2_fractal_1201x3601_s16le.raw (+ .hdr, ENVI) for timing
 * `vfly render`'s first frame on it. VF_BENCH_TERRAIN=a,b runs
 * only the named terrains; VF_BENCH_TERRAIN_SSAA=N changes the reference's
 * N (default 4: 16 samples a pixel; a reference frame then takes 1-3 minutes
 * on 2 cores; 2 is 4x cheaper); VF_BENCH_TERRAIN_SKIP_BIG=1 skips the big
 * grids. Each view also renders balanced and fast at level 0 (sweep_lod 0, the
 * walk without the prefiltered levels) beside the presets' levels, with the
 * cells walked; VF_BENCH_TERRAIN_LOD=B[,F] sets balanced's and fast's
 * sweep_lod, VF_BENCH_TERRAIN_DUMP=1 writes every frame to out/bench/,
 * VF_BENCH_TERRAIN_SUB=N builds the sweep grid with N posts a column
 * (default: render_sweep_sub_for the frame, as vfly render).
 * VF_BENCH_TERRAIN_REF_DIR=DIR reads each view's truth from
 * DIR/NAME_VIEW_ssaaN.ppm when there (else renders and writes it);
 * VF_BENCH_TERRAIN_AA1=1 also prints `reference --ssaa 1` against the truth
 * (the one-ray-a-pixel floor); VF_BENCH_TERRAIN_KNOBS_{B,F,B0,F0} =
 * "spacing,tol,lod,vsub" set the sweep knobs of balanced, fast and their
 * level-0 pair over the presets' (-1 keeps one). VF_BENCH_TERRAIN_THREADS=N
 * renders on N threads instead of 2 (1: every instruction on the caller, for
 * callgrind --toggle-collect=render_sweep_run). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "camera.h"
#include "column_rig.h"
#include "load.h"
#include "plat.h"
#include "posts_closed.h"
#include "pool.h"
#include "render.h"
#include "render_surface.h"
#include "render_sweep.h"
#include "scene.h"
#include "testutil.h"
#include "vtm.h"

#define W 1280
#define H 720
#define MAX_REPS 15
#define M_PER_ARCSEC (2.0 * M_PI * 6371008.8 / 1296000.0) /* as vtm.c */

static double ms_since(uint64_t t0) { return (double)(plat_now_ns() - t0) / 1e6; }

/* CPU time of the whole process (both render threads), ms. */
static double proc_cpu_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec / 1e6;
}

/* ---- generated terrains --------------------------------------------------- */

static uint32_t hash2(uint32_t x, uint32_t y, uint32_t s)
{
    uint32_t h = x * 0x8da6b343u ^ y * 0xd8163841u ^ s * 0xcb1ab31fu;
    h ^= h >> 13;
    h *= 0x5bd1e995u;
    h ^= h >> 15;
    return h;
}

/* Value noise in [0, 1) at (x, y) with unit lattice, smoothstep blend. */
static double vnoise(double x, double y, uint32_t s)
{
    double fx = floor(x), fy = floor(y);
    uint32_t ix = (uint32_t)(int64_t)fx, iy = (uint32_t)(int64_t)fy;
    double u = x - fx, v = y - fy;
    u = u * u * (3 - 2 * u);
    v = v * v * (3 - 2 * v);
    double a = hash2(ix, iy, s) / 4294967296.0, b = hash2(ix + 1, iy, s) / 4294967296.0;
    double c = hash2(ix, iy + 1, s) / 4294967296.0, d = hash2(ix + 1, iy + 1, s) / 4294967296.0;
    return a + (b - a) * u + (c - a) * v + (a - b - c + d) * u * v;
}

typedef struct gen_ctx {
    raster *r;
    int kind; /* 0 fBm, 1 steep */
} gen_ctx;

static void gen_row(void *cv, uint32_t row, uint32_t worker)
{
    (void)worker;
    gen_ctx *g = cv;
    raster *r = g->r;
    float *o = r->data + (size_t)row * r->width;
    for (int c = 0; c < r->width; c++) {
        double v;
        if (g->kind == 0) {
            double amp = 1, f = 1.0 / 256, sum = 0;
            for (int k = 0; k < 8; k++, amp *= 0.55, f *= 2)
                sum += amp * vnoise(c * f, row * f, (uint32_t)k + 1);
            v = sum;
        } else {
            double x = (double)c / r->width, y = (double)(r->height - 1 - row) / r->height;
            v = floor(2000 + 800 * sin(37 * x) * cos(23 * y) + 300 * sin(211 * x + 97 * y) + 0.5);
        }
        o[c] = (float)v;
    }
}

static int gen_raster(arena *a, pool *p, raster *r, int w, int h, int kind)
{
    memset(r, 0, sizeof *r);
    r->width = w;
    r->height = h;
    r->channels = 1;
    r->type = kind ? VF_TYPE_U16 : VF_TYPE_F32;
    r->data = arena_push_array(a, (size_t)w * h, sizeof(float), 64);
    if (!r->data)
        return -1;
    gen_ctx g = {.r = r, .kind = kind};
    pool_run(p, gen_row, &g, (uint32_t)h);
    if (kind == 0) { /* scale to 0..255 m */
        size_t n = (size_t)w * h;
        float lo = INFINITY, hi = -INFINITY;
        for (size_t i = 0; i < n; i++) {
            lo = fminf(lo, r->data[i]);
            hi = fmaxf(hi, r->data[i]);
        }
        float s = hi > lo ? 255.0f / (hi - lo) : 0;
        for (size_t i = 0; i < n; i++)
            r->data[i] = (r->data[i] - lo) * s;
    }
    return 0;
}

/* A W x H RGB8 frame as a binary PPM (VF_BENCH_TERRAIN_DUMP). */
static void dump_ppm(const char *path, const uint8_t *rgb)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        return;
    fprintf(f, "P6\n%d %d\n255\n", W, H);
    fwrite(rgb, 1, (size_t)W * H * 3, f);
    fclose(f);
}

/* Reads a W x H binary PPM written by dump_ppm into rgb (the cached truth of
 * VF_BENCH_TERRAIN_REF_DIR); non-zero when absent or of another size. */
static int read_ppm(const char *path, uint8_t *rgb)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return -1;
    int w = 0, h = 0, m = 0;
    int ok = fscanf(f, "P6 %d %d %d", &w, &h, &m) == 3 && w == W && h == H && m == 255 &&
             fgetc(f) == '\n' && fread(rgb, 1, (size_t)W * H * 3, f) == (size_t)W * H * 3;
    fclose(f);
    return ok ? 0 : -1;
}

/* ---- SSIM ------------------------------------------------------------------ */

/* Mean SSIM of the luma of two W x H RGB8 frames over 8x8 windows every 4 px. */
static double ssim(const uint8_t *a, const uint8_t *b)
{
    const double c1 = 6.5025, c2 = 58.5225; /* (0.01 * 255)^2, (0.03 * 255)^2 */
    double sum = 0;
    int n = 0;
    for (int y = 0; y + 8 <= H; y += 4)
        for (int x = 0; x + 8 <= W; x += 4) {
            double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
            for (int j = 0; j < 8; j++)
                for (int i = 0; i < 8; i++) {
                    size_t o = ((size_t)(y + j) * W + x + i) * 3;
                    double la = 0.299 * a[o] + 0.587 * a[o + 1] + 0.114 * a[o + 2];
                    double lb = 0.299 * b[o] + 0.587 * b[o + 1] + 0.114 * b[o + 2];
                    sa += la, sb += lb, saa += la * la, sbb += lb * lb, sab += la * lb;
                }
            double ma = sa / 64, mb = sb / 64;
            double va = saa / 64 - ma * ma, vb = sbb / 64 - mb * mb, cv = sab / 64 - ma * mb;
            sum += (2 * ma * mb + c1) * (2 * cv + c2) / ((ma * ma + mb * mb + c1) * (va + vb + c2));
            n++;
        }
    return sum / n;
}

/* ---- one terrain ------------------------------------------------------------- */

/* Renders per view: balanced, fast, the column renderer, then balanced and
 * fast at level 0 everywhere (render_opts.sweep_lod = 0: the walk before
 * the level per footprint), for the before/after in one run. */
#define NK 5
typedef struct result {
    double ms[NK];
    double psnr[NK];
    double ssim[NK];
    int swept[NK];
    uint64_t cells[NK]; /* sweep cells walked (render_stats.steps) */
    double ref_ms;
} result;

/* Sweep knobs set over a preset's (< 0: the preset's; for the level-0 pair
 * lod < 0 is 0): "spacing,tol,lod,vsub". */
typedef struct knobs {
    float spacing, lod;
    int tol, vsub;
} knobs;

typedef struct suite {
    pool *p2;
    int reps, ssaa, views; /* views: bit 0 low, bit 1 default */
    FILE *md, *csv;
    uint8_t *ref, *img;
    double times[NK][MAX_REPS], cpu[NK][MAX_REPS];
    float lod[2]; /* VF_BENCH_TERRAIN_LOD=b,f: balanced's and fast's sweep_lod (< 0: preset) */
    knobs ov[4]; /* VF_BENCH_TERRAIN_KNOBS_{B,F,B0,F0}: balanced, fast, and their level-0
                    pair's sweep knobs */
} suite;

#define NT 13
static char rows_md[2][NT][512]; /* per view: the table rows */
static int nrows[2];
static char rows_lod[2][NT][512]; /* per view: level 0 against level per footprint */
static int nlod[2];

static int pick(const char *name)
{
    const char *only = getenv("VF_BENCH_TERRAIN");
    if (!only || !*only)
        return 1;
    size_t n = strlen(name);
    for (const char *s = only; *s;) {
        const char *c = strchr(s, ',');
        size_t m = c ? (size_t)(c - s) : strlen(s);
        if (m == n && !strncmp(s, name, n))
            return 1;
        s += m + (c != NULL);
    }
    return 0;
}

/* Renders elev (with spacing sx, sy when > 0, else from its georeference)
 * through both views; rewinds a to where it was. 0, or 1 on an error. */
static int run_terrain(suite *S, arena *a, const char *name, const char *desc, const raster *elev,
                       double sx_m, double sy_m)
{
    vf_err e;
    err_clear(&e);
    arena_mark mk = arena_get_mark(a);
    double load0 = test_load_avg();
    vtm_params vp;
    memset(&vp, 0, sizeof vp);
    vp.tiles_x = (elev->width + 255) / 256;
    vp.tiles_y = (elev->height + 255) / 256;
    vp.splat_sigma = 1.0;
    vp.thin = 1; /* dense columns of the 8192^2 grids would take tens of GB */
    vp.spacing_x = sx_m;
    vp.spacing_y = sy_m;
    vtm_plan plan;
    vtm_result res;
    scene s;
    uint64_t t0 = plat_now_ns();
    if (vtm_plan_init(&plan, elev, NULL, &vp, &e) || vtm_voxelize(&plan, a, S->p2, &res, &e) ||
        scene_init(&s, a, res.count, &e)) {
        fprintf(stderr, "bench_terrain: %s: %s\n", name, e.msg);
        return 1;
    }
    for (int i = 0; i < res.count; i++) {
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &res.vols[i]};
        if (scene_add(&s, &d, &e)) {
            fprintf(stderr, "bench_terrain: %s: %s\n", name, e.msg);
            return 1;
        }
    }
    double vox_ms = ms_since(t0);
    t0 = plat_now_ns();
    surface_map *hf;
    if (surface_map_build(a, &s, 127.5f, &hf, &e)) {
        fprintf(stderr, "bench_terrain: %s: %s\n", name, e.msg);
        return 1;
    }
    double hf_ms = ms_since(t0);
    t0 = plat_now_ns();
    render_sweep *sw = NULL;
    /* posts a column as vfly render picks them for a W x H frame */
    const char *fs = getenv("VF_BENCH_TERRAIN_SUB");
    int sub = fs && *fs ? atoi(fs) : render_sweep_sub_for(&s, W, H);
    if (render_sweep_build_sub(a, &s, hf, S->p2, sub, &sw, &e)) {
        printf("%s: sweep refused (%s): the volume path renders\n", name, e.msg);
        sw = NULL;
    }
    double sw_ms = ms_since(t0);
    /* VF_BENCH_TERRAIN_POSTS=1: a second grid beside it, its posts in closed
     * form from the heights (posts_closed.h; VF_BENCH_TERRAIN_ROUGH sets its
     * `rough`), balanced and fast drawn over it too against the same reference */
    render_sweep *swc = NULL;
    double swc_ms = 0;
    if (getenv("VF_BENCH_TERRAIN_POSTS") && sw) {
        const char *rv = getenv("VF_BENCH_TERRAIN_ROUGH");
        render_sweep_stream b;
        int *z0 = arena_push_array(a, (size_t)res.count, sizeof(int), 64);
        for (int i = 0; z0 && i < res.count; i++)
            z0[i] = res.tiles[i].z0;
        t0 = plat_now_ns();
        if (!z0 || render_sweep_stream_begin(a, &s, 127.5f, sub, &b, &e) ||
            posts_closed_fill(&b, &plan, z0, rv ? atof(rv) : POSTS_CLOSED_ROUGH, S->p2, &e) ||
            render_sweep_stream_end(&b, S->p2, &swc, &e)) {
            printf("%s: closed-form posts refused (%s)\n", name, e.msg);
            swc = NULL;
        }
        swc_ms = ms_since(t0);
        printf("%s: closed-form posts' grid %.0f ms (voxel posts' %.0f ms)\n", name, swc_ms, sw_ms);
    }
    /* the column renderer's map: heights and top-voxel colours per post */
    colmap cm = {.w = plan.w, .h = plan.h, .sx = plan.sx, .sy = plan.sy};
    float *hg = arena_push_array(a, (size_t)cm.w * cm.h, sizeof(float), 64);
    uint32_t *cl = arena_push_array(a, (size_t)cm.w * cm.h, sizeof(uint32_t), 64);
    if (!hg || !cl) {
        fprintf(stderr, "bench_terrain: %s: no memory for the column map\n", name);
        return 1;
    }
    for (int i = 0; i < res.count; i++) {
        const volume *v = &res.vols[i];
        int I0 = (int)lround(v->origin[0] / plan.sx), J0 = (int)lround(v->origin[1] / plan.sy);
        for (int j = 0; j < v->ny; j++)
            for (int ii = 0; ii < v->nx; ii++) {
                int I = I0 + ii, J = J0 + j;
                if (I < 0 || J < 0 || I >= cm.w || J >= cm.h)
                    continue;
                int k = v->top[(size_t)j * v->nx + ii];
                size_t at = (size_t)J * cm.w + I;
                double z = vtm_height_at(&plan, I, J);
                hg[at] = (float)(z == z ? z * plan.vscale * plan.dz : 0);
                cl[at] = k > 0 ? volume_get(v, ii, j, k - 1) : 0x00808080u;
            }
    }
    cm.hgt = hg;
    cm.col = cl;
    render_desc rd = {.max_w = W, .max_h = H, .max_instances = s.count, .workers = 2,
                      .sweep = sw != NULL};
    render_ctx *rc;
    if (render_ctx_create(a, &rd, &rc, &e)) {
        fprintf(stderr, "bench_terrain: %s: %s\n", name, e.msg);
        return 1;
    }
    size_t bytes = a->used - mk;
    printf("%s (%s): %dx%d posts, %.2f x %.2f m, %d tiles; voxelized %.0f ms, surface map "
           "%.0f ms, sweep grid %.0f ms; %.0f MB\n", name, desc, elev->width, elev->height,
           plan.sx, plan.sy, res.count, vox_ms, hf_ms, sw_ms, bytes / 1e6);
    fprintf(S->md, "| %s | %s | %dx%d | %.3g x %.3g | %.0f | %.0f | %.0f | %.0f | %.2f |\n", name,
            desc, elev->width, elev->height, plan.sx, plan.sy, vox_ms, hf_ms, sw_ms, bytes / 1e6,
            load0);
    fflush(stdout);

    double lo[3], hi[3];
    scene_bounds(&s, lo, hi);
    for (int vi = 0; vi < 2; vi++) {
        if (!(S->views >> vi & 1))
            continue;
        double eye[3], look[3], up[3] = {0, 0, 1};
        camera cam;
        double fov;
        double ex = hi[0] - lo[0], ey = hi[1] - lo[1], ez = hi[2] - lo[2];
        if (vi == 0) { /* low flight */
            eye[0] = lo[0] + 0.5 * ex;
            eye[1] = lo[1] + 0.15 * ey;
            int I = (int)((eye[0]) / plan.sx), J = (int)(eye[1] / plan.sy);
            I = I < 0 ? 0 : (I >= cm.w ? cm.w - 1 : I);
            J = J < 0 ? 0 : (J >= cm.h ? cm.h - 1 : J);
            eye[2] = hg[(size_t)J * cm.w + I] + 300 * fmin(plan.sx, plan.sy);
            fov = 2 * atan(tan(45 * M_PI / 180) * H / W) * 180 / M_PI;
            camera_from_angles(&cam, eye, 0, -13, 0, fov, &e);
        } else { /* vfly render's default */
            double span = ex > ey ? ex : ey;
            eye[0] = lo[0] + 0.5 * ex;
            eye[1] = lo[1] - 0.02 * ey;
            eye[2] = hi[2] + 0.12 * span;
            look[0] = eye[0];
            look[1] = lo[1] + 0.6 * ey;
            look[2] = lo[2] + 0.3 * ez;
            fov = CAMERA_DEFAULT_FOV_DEG;
            camera_look_at(&cam, eye, look, up, fov, &e);
        }
        double far_m = 0;
        for (int c = 0; c < 8; c++) {
            double d2 = 0;
            for (int i = 0; i < 3; i++) {
                double q2 = ((c >> i) & 1 ? hi[i] : lo[i]) - cam.eye[i];
                d2 += q2 * q2;
            }
            far_m = fmax(far_m, sqrt(d2));
        }
        far_m = fmax(far_m * 1.01, 1.0);
        camera_set_range(&cam, CAMERA_DEFAULT_NEAR, far_m, &e);
        render_opts ro;
        render_opts_preset(&ro, VF_QUALITY_REFERENCE);
        ro.ssaa = S->ssaa;
        result R;
        memset(&R, 0, sizeof R);
        t0 = plat_now_ns();
        char refp[512] = "";
        const char *rdir = getenv("VF_BENCH_TERRAIN_REF_DIR");
        if (rdir && *rdir && S->ssaa)
            snprintf(refp, sizeof refp, "%s/%s_%d_ssaa%d.ppm", rdir, name, vi, S->ssaa);
        if (!S->ssaa) {
            memset(S->ref, 0, (size_t)W * H * 3);
        } else if (!refp[0] || read_ppm(refp, S->ref)) {
            if (render_frame(rc, S->p2, &s, &cam, &ro, S->ref, W, H, W * 3, NULL, &e)) {
                fprintf(stderr, "bench_terrain: %s: %s\n", name, e.msg);
                return 1;
            }
            if (refp[0])
                dump_ppm(refp, S->ref);
        }
        R.ref_ms = ms_since(t0);
        if (getenv("VF_BENCH_TERRAIN_AA1")) { /* the point-sampling floor: one ray a pixel */
            ro.ssaa = 1;
            if (render_frame(rc, S->p2, &s, &cam, &ro, S->img, W, H, W * 3, NULL, &e)) {
                fprintf(stderr, "bench_terrain: %s: %s\n", name, e.msg);
                return 1;
            }
            printf("%s %-7s reference x1 against x%d: %.2f dB\n", name, vi ? "default" : "low",
                   S->ssaa, render_psnr(S->ref, S->img, W, H, W * 3));
            if (getenv("VF_BENCH_TERRAIN_DUMP")) {
                char fn[256];
                snprintf(fn, sizeof fn, "out/bench/%s_%d_ref1.ppm", name, vi);
                dump_ppm(fn, S->img);
            }
        }
        column_ctx cc = {.t = &cm, .yaw = atan2(cam.fwd[0], cam.fwd[1]),
                         .pitch = asin(fmax(-1, fmin(1, cam.fwd[2]))), .fov = cam.fov_y,
                         .w = W, .h = H, .img = S->img, .far_m = far_m,
                         .step_m = 0.5 * fmin(cm.sx, cm.sy)};
        memcpy(cc.eye, cam.eye, sizeof cc.eye);
        for (int r = 0; r < S->reps; r++)
            for (int k = 0; k < NK; k++) {
                double c0 = proc_cpu_ms();
                t0 = plat_now_ns();
                if (k == 2) {
                    pool_run(S->p2, column_job, &cc, W);
                } else {
                    render_opts o;
                    render_opts_preset(&o, k == 1 || k == 4 ? VF_QUALITY_FAST
                                                            : VF_QUALITY_BALANCED);
                    o.surface = hf;
                    o.sweep = sw;
                    if (k > 2)
                        o.sweep_lod = 0.0f;
                    else if (S->lod[k] >= 0.0f)
                        o.sweep_lod = S->lod[k];
                    const knobs *kn = &S->ov[k > 2 ? k - 1 : k];
                    if (kn->spacing >= 0)
                        o.sweep_spacing = kn->spacing;
                    if (kn->tol >= 0)
                        o.sweep_tol = kn->tol;
                    if (kn->lod >= 0)
                        o.sweep_lod = kn->lod;
                    if (kn->vsub >= 0)
                        o.sweep_vsub = kn->vsub;
                    render_stats st;
                    if (render_frame(rc, S->p2, &s, &cam, &o, S->img, W, H, W * 3, &st, &e)) {
                        fprintf(stderr, "bench_terrain: %s: %s\n", name, e.msg);
                        return 1;
                    }
                    R.swept[k] = st.swept;
                    R.cells[k] = st.steps;
                }
                S->times[k][r] = ms_since(t0);
                S->cpu[k][r] = proc_cpu_ms() - c0;
                if (r == 0 && getenv("VF_BENCH_TERRAIN_DUMP")) { /* a look at the frames */
                    char fn[256];
                    snprintf(fn, sizeof fn, "out/bench/%s_%d_%d.ppm", name, vi, k);
                    dump_ppm(fn, S->img);
                    snprintf(fn, sizeof fn, "out/bench/%s_%d_ref.ppm", name, vi);
                    dump_ppm(fn, S->ref);
                }
                if (r == 0) {
                    R.psnr[k] = render_psnr(S->ref, S->img, W, H, W * 3);
                    R.ssim[k] = ssim(S->ref, S->img);
                }
                if (r == 0 && swc && k < 2) { /* VF_BENCH_TERRAIN_POSTS */
                    render_opts o;
                    render_opts_preset(&o, k == 1 ? VF_QUALITY_FAST : VF_QUALITY_BALANCED);
                    o.surface = hf;
                    o.sweep = swc;
                    if (S->lod[k] >= 0.0f)
                        o.sweep_lod = S->lod[k];
                    if (render_frame(rc, S->p2, &s, &cam, &o, S->img, W, H, W * 3, NULL, &e)) {
                        fprintf(stderr, "bench_terrain: %s: %s\n", name, e.msg);
                        return 1;
                    }
                    printf("%s %s %s: closed-form posts %.2f dB, voxel posts %.2f dB (%+.2f)\n",
                           name, vi ? "default" : "low", k ? "fast" : "balanced",
                           render_psnr(S->ref, S->img, W, H, W * 3), R.psnr[k],
                           render_psnr(S->ref, S->img, W, H, W * 3) - R.psnr[k]);
                }
            }
        double cpu[NK];
        for (int k = 0; k < NK; k++) {
            qsort(S->times[k], (size_t)S->reps, sizeof(double), test_cmp_double);
            R.ms[k] = S->times[k][S->reps / 2];
            qsort(S->cpu[k], (size_t)S->reps, sizeof(double), test_cmp_double);
            cpu[k] = S->cpu[k][S->reps / 2];
        }
        if (getenv("VF_BENCH_TERRAIN_CPU")) /* CPU ms of both threads: steadier under load */
            printf("%s %-7s cpu ms: balanced %6.2f fast %6.2f column %6.2f balanced L0 %6.2f "
                   "fast L0 %6.2f; least: %6.2f %6.2f %6.2f %6.2f %6.2f\n", name,
                   vi ? "default" : "low", cpu[0], cpu[1], cpu[2], cpu[3], cpu[4], S->cpu[0][0],
                   S->cpu[1][0], S->cpu[2][0], S->cpu[3][0], S->cpu[4][0]);
        const char *vn = vi ? "default" : "low";
        printf("%s %-7s reference x%d %.0f ms | balanced %6.2f ms %5.2fx %5.2f dB %.3f %s | "
               "fast %6.2f ms %5.2fx %5.2f dB %.3f %s | column %6.2f ms %5.2f dB\n", name, vn,
               S->ssaa, R.ref_ms, R.ms[0], R.ms[0] / R.ms[2], R.psnr[0], R.ssim[0],
               R.swept[0] ? "sweep" : "ray", R.ms[1], R.ms[1] / R.ms[2], R.psnr[1], R.ssim[1],
               R.swept[1] ? "sweep" : "ray", R.ms[2], R.psnr[2]);
        printf("%s %-7s level 0: balanced %6.2f ms %5.2fx %5.2f dB %.3f | fast %6.2f ms %5.2fx "
               "%5.2f dB %.3f | cells walked balanced %.2f M (level 0: %.2f M), fast %.2f M "
               "(%.2f M)\n", name, vn, R.ms[3], R.ms[3] / R.ms[2], R.psnr[3], R.ssim[3], R.ms[4],
               R.ms[4] / R.ms[2], R.psnr[4], R.ssim[4], R.cells[0] / 1e6, R.cells[3] / 1e6,
               R.cells[1] / 1e6, R.cells[4] / 1e6);
        fflush(stdout);
        if (nlod[vi] < NT)
            snprintf(rows_lod[vi][nlod[vi]++], sizeof rows_lod[0][0],
                     "| %s | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f "
                     "| %.2f | %.2f |\n", name, R.ms[3], R.ms[3] / R.ms[2], R.psnr[3], R.ms[0],
                     R.ms[0] / R.ms[2], R.psnr[0], R.ms[4], R.ms[4] / R.ms[2], R.psnr[4], R.ms[1],
                     R.ms[1] / R.ms[2], R.psnr[1]);
        if (nrows[vi] < NT)
            snprintf(rows_md[vi][nrows[vi]++], sizeof rows_md[0][0],
                     "| %s | %.2f | %.2f | %.2f | %.3f | %.2f | %.2f | %.2f | %.3f | %.2f | %.2f | "
                     "%s |\n", name, R.ms[0], R.ms[0] / R.ms[2], R.psnr[0], R.ssim[0], R.ms[1],
                     R.ms[1] / R.ms[2], R.psnr[1], R.ssim[1], R.ms[2], R.psnr[2],
                     R.swept[0] && R.swept[1] ? "sweep" : (R.swept[0] || R.swept[1] ? "mixed"
                                                                                     : "ray"));
        fprintf(S->csv, "%s,%s,%d,%d,%.3f,%.3f,%.3f,%.4f,%.3f,%.3f,%.3f,%.4f,%.3f,%.3f,%.4f,%d,%d,%.0f\n",
                name, vn, elev->width, elev->height, R.ms[0], R.ms[0] / R.ms[2], R.psnr[0],
                R.ssim[0], R.ms[1], R.ms[1] / R.ms[2], R.psnr[1], R.ssim[1], R.ms[2], R.psnr[2],
                R.ssim[2], R.swept[0], R.swept[1], R.ref_ms);
        fflush(S->csv);
    }
    arena_rewind(a, mk);
    return 0;
}

/* The fractal fixture stacked into a 1201 x 3601 DTED level 2 cell. */
static int dted2_raster(arena *a, const raster *f, raster *out)
{
    *out = *f;
    out->height = 3 * f->height - 2;
    out->g.valid = 0;
    out->data = arena_push_array(a, (size_t)out->width * out->height, sizeof(float), 64);
    if (!out->data)
        return -1;
    for (int r = 0; r < out->height; r++) {
        int c = r / (f->height - 1), o = r % (f->height - 1);
        if (c == 3)
            c = 2, o = f->height - 1;
        int sr = c & 1 ? f->height - 1 - o : o;
        memcpy(out->data + (size_t)r * out->width, f->data + (size_t)sr * f->width,
               (size_t)f->width * sizeof(float));
    }
    return 0;
}

/* Writes r (integer heights) as an ENVI raw file, s16 little-endian, rows
 * north first, with a header that gives its 3" x 1" spacing at 40-41 N:
 * the input for timing `vfly render`'s first frame on 4.3 M posts. */
static int write_dted2_raw(arena *a, const raster *r, const char *path)
{
    vf_err e;
    arena_mark mk = arena_get_mark(a);
    size_t n = (size_t)r->width * r->height;
    uint8_t *b = arena_push(a, 2 * n, 64);
    if (!b)
        return -1;
    for (size_t i = 0; i < n; i++) {
        int v = (int)lrintf(r->data[i]);
        b[2 * i] = (uint8_t)(v & 255);
        b[2 * i + 1] = (uint8_t)((v >> 8) & 255);
    }
    char hp[256], hdr[512];
    snprintf(hp, sizeof hp, "%s.hdr", path);
    int hn = snprintf(hdr, sizeof hdr,
                      "ENVI\nsamples = %d\nlines   = %d\nbands   = 1\nheader offset = 0\n"
                      "file type = ENVI Standard\ndata type = 2\ninterleave = bsq\n"
                      "byte order = 0\nmap info = {Geographic Lat/Lon, 1, 1, -105.0, 41.0, "
                      "0.000833333333333333, 0.000277777777777778,WGS-84}\n",
                      r->width, r->height);
    int bad = plat_write_atomic(path, b, 2 * n, &e) != VF_OK ||
              plat_write_atomic(hp, hdr, (size_t)hn, &e) != VF_OK;
    if (bad)
        fprintf(stderr, "bench_terrain: %s\n", e.msg);
    arena_rewind(a, mk);
    return bad ? -1 : 0;
}

int main(void)
{
    size_t bytes = (size_t)20 << 30;
    unsigned char *mem = plat_mem_reserve(bytes);
    if (!mem) {
        fprintf(stderr, "bench_terrain: cannot reserve memory\n");
        return 1;
    }
    arena a;
    arena_init(&a, mem, bytes, "bench");
    vf_err e;
    suite S;
    memset(&S, 0, sizeof S);
    const char *tv = getenv("VF_BENCH_TERRAIN_THREADS"); /* default 2; 1: for callgrind */
    int threads = tv ? atoi(tv) : 2;
    threads = threads < 1 ? 1 : (threads > 64 ? 64 : threads);
    if (pool_create(&a, threads - 1, &S.p2, &e)) {
        fprintf(stderr, "bench_terrain: %s\n", e.msg);
        return 1;
    }
    const char *v = getenv("VF_BENCH_TERRAIN_REPS");
    S.reps = v ? atoi(v) : 5;
    S.reps = S.reps < 1 ? 1 : (S.reps > MAX_REPS ? MAX_REPS : S.reps);
    v = getenv("VF_BENCH_TERRAIN_SSAA");
    S.ssaa = v ? atoi(v) : 4;
    S.ssaa = S.ssaa < 0 ? 0 : (S.ssaa > 8 ? 8 : S.ssaa); /* 0: no truth (profiling) */
    v = getenv("VF_BENCH_TERRAIN_VIEW"); /* low or default: only that view */
    S.views = !v || !*v ? 3 : (strcmp(v, "low") == 0 ? 1 : (strcmp(v, "default") == 0 ? 2 : 3));
    S.lod[0] = S.lod[1] = -1.0f;
    static const char *kenv[4] = {"VF_BENCH_TERRAIN_KNOBS_B", "VF_BENCH_TERRAIN_KNOBS_F",
                                  "VF_BENCH_TERRAIN_KNOBS_B0", "VF_BENCH_TERRAIN_KNOBS_F0"};
    for (int i = 0; i < 4; i++) {
        knobs *kn = &S.ov[i];
        kn->spacing = kn->lod = -1.0f;
        kn->tol = kn->vsub = -1;
        v = getenv(kenv[i]);
        if (v)
            sscanf(v, "%f,%d,%f,%d", &kn->spacing, &kn->tol, &kn->lod, &kn->vsub);
    }
    v = getenv("VF_BENCH_TERRAIN_LOD");
    if (v && sscanf(v, "%f,%f", &S.lod[0], &S.lod[1]) < 2)
        S.lod[1] = S.lod[0];
    int big = !getenv("VF_BENCH_TERRAIN_SKIP_BIG");
    v = getenv("VF_BENCH_BIG_SIDE");
    int bigside = v ? atoi(v) : 4096;
    bigside = bigside < 256 ? 256 : (bigside > 8192 ? 8192 : bigside);
    S.ref = arena_push(&a, (size_t)W * H * 3, 64);
    S.img = arena_push(&a, (size_t)W * H * 3, 64);
    if (plat_mkdir_p("out/bench", &e) != VF_OK) {
        fprintf(stderr, "bench_terrain: %s\n", e.msg);
        return 1;
    }
    S.md = fopen("out/bench/terrain.md", "w");
    S.csv = fopen("out/bench/terrain.csv", "w");
    if (!S.md || !S.csv || !S.ref || !S.img) {
        fprintf(stderr, "bench_terrain: cannot write out/bench/\n");
        return 1;
    }
    uint64_t t_all = plat_now_ns();
    fprintf(S.md, "# Terrain suite\n\n1280x720, 2 threads, medians of %d interleaved renders; "
                  "truth: `reference --ssaa %d`. Load average at start: %.2f.\n\n"
                  "| terrain | what | posts | post m | voxelize ms | surface map ms | "
                  "sweep grid ms | MB | load |\n|---|---|---|---|---|---|---|---|---|\n",
            S.reps, S.ssaa, test_load_avg());
    fprintf(S.csv, "terrain,view,width,height,balanced_ms,balanced_x_column,balanced_psnr,"
                   "balanced_ssim,fast_ms,fast_x_column,fast_psnr,fast_ssim,column_ms,"
                   "column_psnr,column_ssim,balanced_swept,fast_swept,reference_ms\n");
    static const char *dems[][2] = {
        {"jacksboro_l1", "dted/N36W085_jacksboro_l1.dt1"},
        {"fractal_l1", "dted/N40W105_fractal_l1.dt1"},
        {"luxembourg_l0", "dted/N49E005_luxembourg_voids_l0.dt0"},
        {"olinda_l0", "dted/S08W035_olinda_l0.dt0"},
        {"volcano_l0", "dted/S37E174_volcano_l0.dt0"},
        {"srtm_hgt", "hgt/N36W085.hgt"},
    };
    for (int i = 0; i < 6; i++) {
        if (!pick(dems[i][0]))
            continue;
        arena_mark mk = arena_get_mark(&a);
        raster r;
        if (load_raster(test_data_path(dems[i][1]), NULL, &a, &r, &e) != VF_OK) {
            fprintf(stderr, "bench_terrain: %s\n", e.msg);
            return 1;
        }
        if (run_terrain(&S, &a, dems[i][0], dems[i][1], &r, 0, 0))
            return 1;
        arena_rewind(&a, mk);
    }
    if (pick("dted2_1201x3601")) {
        arena_mark mk = arena_get_mark(&a);
        raster f, r;
        if (load_raster(test_data_path("dted/N40W105_fractal_l1.dt1"), NULL, &a, &f, &e) ||
            dted2_raster(&a, &f, &r) ||
            write_dted2_raw(&a, &r, "out/bench/dted2_fractal_1201x3601_s16le.raw")) {
            fprintf(stderr, "bench_terrain: dted2: %s\n", e.msg);
            return 1;
        }
        double lat = 40.5 * M_PI / 180; /* 3" x 1" */
        if (run_terrain(&S, &a, "dted2_1201x3601", "fractal fixture x3, 3\" x 1\"", &r,
                        3 * M_PER_ARCSEC * cos(lat), M_PER_ARCSEC))
            return 1;
        arena_rewind(&a, mk);
    }
    for (int k = 0; k < 2; k++) {
        const char *nm = k ? "3x2" : "1x1";
        if (!pick(nm))
            continue;
        arena_mark mk = arena_get_mark(&a);
        raster r;
        memset(&r, 0, sizeof r);
        r.width = k ? 3 : 1;
        r.height = k ? 2 : 1;
        r.channels = 1;
        r.type = VF_TYPE_S16;
        r.data = arena_push_array(&a, 6, sizeof(float), 64);
        static const float h6[6] = {0, 2, 5, 1, 4, 3};
        for (int i = 0; i < r.width * r.height; i++)
            r.data[i] = k ? h6[i] : 5;
        if (run_terrain(&S, &a, nm, k ? "3x2 posts, 0-5 m" : "one post, 5 m", &r, 10, 10))
            return 1;
        arena_rewind(&a, mk);
    }
    for (int k = 0; k < 2; k++) {
        int side = k ? bigside : 1024;
        char nm[32];
        snprintf(nm, sizeof nm, "fbm_%d", side);
        if (!pick(nm) || (k && !big))
            continue;
        arena_mark mk = arena_get_mark(&a);
        raster r;
        if (gen_raster(&a, S.p2, &r, side, side, 0) ||
            run_terrain(&S, &a, nm, "fBm 8 octaves, 0-255 m", &r, 1, 1))
            return 1;
        arena_rewind(&a, mk);
    }
    if (pick("steep") && big) {
        arena_mark mk = arena_get_mark(&a);
        raster r;
        char d[96];
        snprintf(d, sizeof d, "steep 16-bit sines, %d^2", bigside);
        if (gen_raster(&a, S.p2, &r, bigside, bigside, 1) ||
            run_terrain(&S, &a, "steep", d, &r, 1, 1))
            return 1;
        arena_rewind(&a, mk);
    }
    static const char *vname[2] = {
        "Low flight (300 post spacings over the ground, 13 degrees down, 90 degrees "
        "horizontal field of view)",
        "Default view (`vfly render`'s camera)"};
    for (int vi = 0; vi < 2; vi++) {
        fprintf(S.md, "\n## %s\n\n| terrain | balanced ms | x column | PSNR dB | SSIM | fast ms | "
                      "x column | PSNR dB | SSIM | column ms | column PSNR dB | path |\n"
                      "|---|---|---|---|---|---|---|---|---|---|---|---|\n", vname[vi]);
        for (int i = 0; i < nrows[vi]; i++)
            fputs(rows_md[vi][i], S.md);
    }
    for (int vi = 0; vi < 2; vi++) {
        fprintf(S.md, "\n## %s: level 0 (`sweep_lod` 0) against level per footprint\n\n"
                      "| terrain | balanced L0 ms | x column | PSNR dB | balanced ms | x column | "
                      "PSNR dB | fast L0 ms | x column | PSNR dB | fast ms | x column | PSNR dB |\n"
                      "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
                vi ? "Default view" : "Low flight");
        for (int i = 0; i < nlod[vi]; i++)
            fputs(rows_lod[vi][i], S.md);
    }
    fprintf(S.md, "\nLoad average at end: %.2f; the suite took %.0f s.\n", test_load_avg(),
            ms_since(t_all) / 1e3);
    fclose(S.md);
    fclose(S.csv);
    pool_destroy(S.p2);
    plat_mem_release(mem, bytes);
    return 0;
}
