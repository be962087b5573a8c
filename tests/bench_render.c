/* Benchmark: VTR frame times and errors along a fixed flight path, with two
 * baselines written for this benchmark over the same terrain:
 *   - naive: a fixed-step (0.5 voxel) trilinear ray marcher, no skipping;
 *   - column: a Comanche-style "voxel space" column renderer over the
 *     heightfield (front-to-back per screen column with a y-buffer; no
 *     pitch other than a horizon shift, no roll, nearest sampling): the
 *     2.5D speed ceiling.
 * Terrain: the fractal DTED fixture (N40W105, 1201^2 posts) cropped to the
 * 1024^2 bundled size, voxelized by vtm into 4x4 tiles. For each frame size
 * and preset at 1 and 2 threads: median and p99 ms/frame, PSNR against
 * `reference` at the same frame. Writes out/bench/render.md and .csv.
 *
 * 4096^2 terrain (issue 5's larger size; no fixture is that large, the
 * biggest in tests/data is 1201^2 posts): the same 1024^2 crop tiled 4x4
 * with mirrored copies (copies in odd columns reflected east-west, in odd
 * rows north-south), so neighbouring copies meet at equal posts and there is
 * no seam; same post spacing and dz as the 1024^2 terrain, voxelized by vtm
 * into 16x16 tiles (256^2 posts each, the 1024^2 terrain's tile size). The
 * flight path is the 1024^2 one scaled to the 4x larger extent (same height
 * above ground, angles and frame count). Rows: fast, balanced and high
 * against `reference`, the surface and sweep paths and the column
 * renderer, at 1 and 2 threads. VF_BENCH_SKIP_4K=1 skips it.
 *
 * CSV columns: renderer, width, height, threads, median_ms, p99_ms, psnr_db,
 * steps_per_ray, terrain (1024 or 4096, the terrain's side in posts).
 * VF_BENCH_QUICK=1 renders fewer frames (both terrains). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "camera.h"
#include "column_rig.h"
#include "load.h"
#include "plat.h"
#include "pool.h"
#include "render.h"
#include "render_surface.h"
#include "render_sweep.h"
#include "scene.h"
#include "testutil.h"
#include "vtm.h"

#define SIDE 1024
#define TILES 4
#define SIDE4 4096 /* the mirrored 4x4 tiling of the 1024^2 crop */
#define TILES4 16

typedef struct terrain {
    vtm_plan plan;
    vtm_result res;
    scene s;
    float *hgt;      /* side*side heights (m), row J from the south */
    uint32_t *col;   /* side*side top-voxel colours */
    double sx, sy;
    int side, tiles; /* posts per side, tiles per side */
} terrain;

static terrain T, T4; /* 1024^2, 4096^2 */

/* Medians kept for the target summary: [size][preset][threads - 1]. */
static double med_vtr[2][4][2], psnr_vtr[2][4], med_col[2][2], med_naive = -1;
static double med_coh[2][2], psnr_coh[2]; /* balanced + render_opts.surface */
static double med_swp[2][2], psnr_swp[2]; /* balanced + render_opts.sweep */
static double med_fsw[2][2], psnr_fsw[2]; /* fast + render_opts.sweep */

/* ---- naive fixed-step marcher ----------------------------------------- */

static float naive_density(const volume *v, double lx, double ly, double lz)
{
    double u = lx - 0.5, w = ly - 0.5, s = lz - 0.5;
    int i = (int)floor(u), j = (int)floor(w), k = (int)floor(s);
    double fx = u - i, fy = w - j, fz = s - k;
    float a[8];
    for (int n = 0; n < 8; n++) {
        int ii = i + (n & 1), jj = j + ((n >> 1) & 1), kk = k + ((n >> 2) & 1);
        ii = ii < 0 ? 0 : (ii >= v->nx ? v->nx - 1 : ii);
        jj = jj < 0 ? 0 : (jj >= v->ny ? v->ny - 1 : jj);
        uint32_t vx;
        if (kk < 0)
            vx = 0xFF000000u;
        else if (kk >= v->nz)
            vx = 0;
        else
            vx = volume_get(v, ii, jj, kk);
        a[n] = (float)(vx >> 24);
    }
    double x0 = a[0] + (a[1] - a[0]) * fx, x1 = a[2] + (a[3] - a[2]) * fx;
    double x2 = a[4] + (a[5] - a[4]) * fx, x3 = a[6] + (a[7] - a[6]) * fx;
    double y0 = x0 + (x1 - x0) * fy, y1 = x2 + (x3 - x2) * fy;
    return (float)(y0 + (y1 - y0) * fz);
}

typedef struct naive_ctx {
    const camera *c;
    int w, h;
    uint8_t *img;
    double step, far_m;
} naive_ctx;

static void naive_row(void *cv, uint32_t row, uint32_t worker)
{
    (void)worker;
    naive_ctx *n = cv;
    int tw = SIDE / TILES;
    for (int x = 0; x < n->w; x++) {
        double d[3];
        camera_ray_dir(n->c, n->w, n->h, x + 0.5, row + 0.5, d);
        uint8_t *o = n->img + ((size_t)row * n->w + x) * 3;
        o[0] = 180, o[1] = 200, o[2] = 230;
        for (double t = 1.0; t < n->far_m; t += n->step) {
            double p[3] = {n->c->eye[0] + d[0] * t, n->c->eye[1] + d[1] * t,
                           n->c->eye[2] + d[2] * t};
            int I = (int)floor(p[0] / T.sx), J = (int)floor(p[1] / T.sy);
            if (I < 0 || J < 0 || I >= SIDE || J >= SIDE)
                continue;
            const volume *v = &T.res.vols[(J / tw) * TILES + I / tw];
            double lx = (p[0] - v->origin[0]) / v->spacing[0];
            double ly = (p[1] - v->origin[1]) / v->spacing[1];
            double lz = (p[2] - v->origin[2]) / v->spacing[2];
            if (naive_density(v, lx, ly, lz) > 127.5f) {
                uint32_t c = T.col[(size_t)J * SIDE + I];
                o[0] = c & 255, o[1] = (c >> 8) & 255, o[2] = (c >> 16) & 255;
                break;
            }
        }
    }
}

/* ---- flight path ------------------------------------------------------- */

#define MAX_FRAMES 8
typedef struct view {
    double eye[3], yaw, pitch, roll;
} view;

/* View i of n along t's path: the same fractions of the terrain's extent for
 * every terrain, the same height above the ground and the same angles. */
static void path_view(const terrain *t, int i, int n, view *v)
{
    double f = (i + 0.5) / n;
    double ext = t->side * t->sx;
    v->eye[0] = ext * (0.15 + 0.6 * f);
    v->eye[1] = ext * (0.1 + 0.5 * f);
    int I = (int)(v->eye[0] / t->sx), J = (int)(v->eye[1] / t->sy);
    v->eye[2] = t->hgt[(size_t)J * t->side + I] + 120.0 + 200.0 * f;
    v->yaw = 20.0 + 40.0 * f;
    v->pitch = -8.0 - 6.0 * sin(f * 6.28);
    v->roll = 12.0 * sin(f * 9.0);
}

/* The camera of view i of n along t's path (60 degrees, 0.5 m .. far_m);
 * the view itself into *v (for the column renderer) unless NULL. */
static void path_camera(const terrain *t, int i, int n, double far_m, view *v, camera *c)
{
    view vw;
    vf_err e;
    path_view(t, i, n, &vw);
    camera_from_angles(c, vw.eye, vw.yaw, vw.pitch, vw.roll, 60, &e);
    camera_set_range(c, 0.5, far_m, &e);
    if (v)
        *v = vw;
}

/* The cameras (and views, unless NULL) of frames 0..frames-1 along t's
 * path, and each one's `reference` frame of scene s (w x h) at ref + frame
 * x 1280x720x3, on p; each render's time into times[frame] unless NULL. */
static void path_refs(render_ctx *rc, pool *p, const terrain *t, const scene *s, int frames,
                      double far_m, int w, int h, camera *cams, view *views, uint8_t *ref,
                      double *times)
{
    vf_err e;
    for (int f = 0; f < frames; f++) {
        path_camera(t, f, frames, far_m, views ? &views[f] : NULL, &cams[f]);
        render_opts o;
        render_opts_preset(&o, VF_QUALITY_REFERENCE);
        uint64_t t0 = plat_now_ns();
        render_frame(rc, p, s, &cams[f], &o, ref + (size_t)1280 * 720 * 3 * f, w, h,
                     (size_t)w * 3, NULL, &e);
        if (times)
            times[f] = (double)(plat_now_ns() - t0) / 1e6;
    }
}

/* Renders frames x reps views with o: median and p99 ms, PSNR against the
 * reference frames (first render of each view), steps per ray. */
static void measure(render_ctx *rc, pool *p, const scene *s, const camera *cams, int frames,
                    int reps, const render_opts *o, const uint8_t *ref, uint8_t *img, int w, int h,
                    double *times, double *med, double *p99, double *psnr, double *spr)
{
    size_t fb = (size_t)1280 * 720 * 3;
    int n = 0;
    double se = 0;
    uint64_t steps = 0, rays = 0;
    vf_err e;
    for (int f = 0; f < frames; f++)
        for (int r = 0; r < reps; r++) {
            render_stats st;
            uint64_t a0 = plat_now_ns();
            render_frame(rc, p, s, &cams[f], o, img, w, h, (size_t)w * 3, &st, &e);
            times[n++] = (double)(plat_now_ns() - a0) / 1e6;
            steps += st.steps;
            rays += st.rays;
            if (r == 0) {
                double ps = render_psnr(ref + fb * f, img, w, h, (size_t)w * 3);
                se += isinf(ps) ? 0 : pow(10.0, -ps / 10.0);
            }
        }
    qsort(times, (size_t)n, sizeof times[0], test_cmp_double);
    *med = times[n / 2];
    *p99 = times[(int)ceil(0.99 * n) - 1];
    *psnr = se == 0 ? INFINITY : -10.0 * log10(se / frames);
    *spr = (double)steps / (double)rays;
}

/* Heights (m) and top-voxel colours per post of t (tiles already voxelized),
 * for the column renderer, the naive marcher and the flight path. */
static int terrain_maps(terrain *t, arena *a)
{
    size_t n = (size_t)t->side * (size_t)t->side;
    t->sx = t->plan.sx;
    t->sy = t->plan.sy;
    t->hgt = arena_push_array(a, n, sizeof(float), 64);
    t->col = arena_push_array(a, n, sizeof(uint32_t), 64);
    if (!t->hgt || !t->col)
        return -1;
    int tw = t->side / t->tiles;
    for (int J = 0; J < t->side; J++)
        for (int I = 0; I < t->side; I++) {
            t->hgt[(size_t)J * t->side + I] = (float)(vtm_height_at(&t->plan, I, J) *
                                                      t->plan.vscale * t->plan.dz);
            const volume *v = &t->res.vols[(J / tw) * t->tiles + I / tw];
            int i = I % tw, j = J % tw;
            int k = v->top[(size_t)j * v->nx + i];
            t->col[(size_t)J * t->side + I] = volume_get(v, i, j, k > 0 ? k - 1 : 0);
        }
    return 0;
}

/* The column renderer over t along the views: median and p99 ms. */
static void measure_column(pool *p, const terrain *t, const view *views, int frames, int reps,
                           int w, int h, uint8_t *img, double far_m, double *times, double *med,
                           double *p99)
{
    int n = 0;
    for (int f = 0; f < frames; f++)
        for (int r = 0; r < reps; r++) {
            colmap cm = {t->hgt, t->col, t->side, t->side, t->sx, t->sy};
            column_ctx cc = {.t = &cm, .yaw = views[f].yaw * M_PI / 180,
                             .pitch = views[f].pitch * M_PI / 180, .fov = M_PI / 3,
                             .w = w, .h = h, .img = img, .far_m = far_m, .step_m = 0.5 * t->sx};
            memcpy(cc.eye, views[f].eye, sizeof cc.eye);
            uint64_t a0 = plat_now_ns();
            pool_run(p, column_job, &cc, (uint32_t)w);
            times[n++] = (double)(plat_now_ns() - a0) / 1e6;
        }
    qsort(times, (size_t)n, sizeof times[0], test_cmp_double);
    *med = times[n / 2];
    *p99 = times[(int)ceil(0.99 * n) - 1];
}

/* The sweep's speed/accuracy trade at one size, 2 threads: each knob
 * setting's median and PSNR against reference, and its time as a multiple
 * of the column renderer's, measured before and after the grid (their
 * mean), so the ratios come from one stretch of the run. */
static void knob_trade(render_ctx *rc, pool *p2, const surface_map *hf, const render_sweep *sw, const camera *cams,
                       const view *views, int frames, const uint8_t *ref, uint8_t *img, int w,
                       int h, double far_m, double *times, FILE *md, FILE *csv)
{
    static const struct { float spacing; int tol, recast; } k[] = {
        {1.0f, 0, 0},  {1.0f, 8, 0},  {1.0f, 12, 0}, {1.0f, 16, 0}, {1.5f, 0, 0},
        {1.5f, 8, 0},  {1.5f, 12, 0}, {2.0f, 0, 0},  {2.0f, 8, 0},  {2.0f, 12, 0},
        {2.5f, 12, 0}, {3.0f, 12, 0}, {1.0f, 8, 2},  {1.5f, 8, 2},  {1.5f, 8, 4},
        {1.5f, 8, 8},  {1.5f, 8, 16}, {1.5f, 8, 64}, {2.0f, 12, 2},
    };
    const int nk = (int)(sizeof k / sizeof k[0]), reps = 3;
    double c0, c1, p99;
    measure_column(p2, &T, views, frames, reps, w, h, img, far_m, times, &c0, &p99);
    double med[sizeof k / sizeof k[0]], psnr[sizeof k / sizeof k[0]];
    for (int i = 0; i < nk; i++) {
        render_opts o;
        render_opts_preset(&o, VF_QUALITY_BALANCED);
        o.surface = hf;
        o.sweep = sw;
        o.sweep_spacing = k[i].spacing;
        o.sweep_tol = k[i].tol;
        o.sweep_recast = k[i].recast;
        double spr;
        measure(rc, p2, &T.s, cams, frames, reps, &o, ref, img, w, h, times, &med[i], &p99,
                &psnr[i], &spr);
    }
    measure_column(p2, &T, views, frames, reps, w, h, img, far_m, times, &c1, &p99);
    double col = 0.5 * (c0 + c1);
    fprintf(md, "\n## Line sweep speed/accuracy trade (%dx%d, 2 threads)\n\n"
                "Column renderer in the same stretch: %.2f ms before, %.2f ms after the grid.\n\n"
                "| spacing px | tol | recast | median ms | x column | PSNR vs reference dB |\n"
                "|---|---|---|---|---|---|\n", w, h, c0, c1);
    for (int i = 0; i < nk; i++) {
        printf("sweep spacing %.1f tol %2d recast %d %4dx%-4d 2 thr: median %7.2f ms  "
               "%.2fx column  PSNR %6.2f dB\n", k[i].spacing, k[i].tol, k[i].recast, w, h,
               med[i], med[i] / col, psnr[i]);
        fprintf(md, "| %.1f | %d | %d | %.2f | %.2f | %.2f |\n", k[i].spacing, k[i].tol,
                k[i].recast, med[i], med[i] / col, psnr[i]);
        fprintf(csv, "sweep_s%.1f_t%d_r%d,%d,%d,2,%.3f,,%.3f,,%d\n", k[i].spacing, k[i].tol,
                k[i].recast, w, h, med[i], psnr[i], SIDE);
    }
    fflush(stdout);
}

static double ms_since(uint64_t t0) { return (double)(plat_now_ns() - t0) / 1e6; }

/* The 4096^2 section (see the header comment): md gets its own heading and
 * table, csv rows carry terrain 4096. 0, or 1 on an error (printed). */
static int bench_4k(arena *a, pool *p1, pool *p2, const raster *crop, FILE *md, FILE *csv,
                    int frames, int reps, int nsizes, uint8_t *ref, uint8_t *img)
{
    vf_err e;
    size_t used0 = a->used;
    double load0 = test_load_avg();
    uint64_t sec0 = plat_now_ns();
    /* post (c, r) of the big raster (row 0 north) is crop post (m(c), m(r)):
     * m(u) = u mod 1024, reflected (1023 - it) in odd copies. */
    raster big = *crop;
    big.width = big.height = SIDE4;
    big.voids = 0;
    big.g.valid = 0; /* spacing given below: the 1024^2 terrain's */
    big.data = arena_push_array(a, (size_t)SIDE4 * SIDE4, sizeof(float), 64);
    if (!big.data) {
        fprintf(stderr, "bench_render: 4096: no memory for the raster\n");
        return 1;
    }
    for (int r = 0; r < SIDE4; r++) {
        int sr = (r / SIDE) & 1 ? SIDE - 1 - r % SIDE : r % SIDE;
        const float *src = crop->data + (size_t)sr * SIDE;
        float *dst = big.data + (size_t)r * SIDE4;
        for (int c = 0; c < SIDE4; c++)
            dst[c] = src[(c / SIDE) & 1 ? SIDE - 1 - c % SIDE : c % SIDE];
    }
    terrain *t = &T4;
    t->side = SIDE4;
    t->tiles = TILES4;
    vtm_params vp;
    memset(&vp, 0, sizeof vp);
    vp.tiles_x = vp.tiles_y = TILES4;
    vp.spacing_x = T.plan.sx;
    vp.spacing_y = T.plan.sy;
    vp.zscale = T.plan.dz;
    uint64_t t0 = plat_now_ns();
    if (vtm_plan_init(&t->plan, &big, NULL, &vp, &e) ||
        vtm_voxelize(&t->plan, a, p2, &t->res, &e) || scene_init(&t->s, a, t->res.count, &e)) {
        fprintf(stderr, "bench_render: 4096: %s\n", e.msg);
        return 1;
    }
    double vox_ms = ms_since(t0);
    for (int i = 0; i < t->res.count; i++) {
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &t->res.vols[i], .surface_accel = 1};
        if (scene_add(&t->s, &d, &e)) {
            fprintf(stderr, "bench_render: 4096: %s\n", e.msg);
            return 1;
        }
    }
    if (terrain_maps(t, a)) {
        fprintf(stderr, "bench_render: 4096: no memory for the height map\n");
        return 1;
    }
    double lo[3], hi[3];
    scene_bounds(&t->s, lo, hi);
    double far_m = sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1])) +
                   1000;
    render_desc rd = {.max_w = 1280, .max_h = 720, .max_instances = t->res.count, .workers = 2,
                      .sweep = 1};
    render_ctx *rc;
    if (render_ctx_create(a, &rd, &rc, &e)) {
        fprintf(stderr, "bench_render: 4096: %s\n", e.msg);
        return 1;
    }
    surface_map *hf;
    t0 = plat_now_ns();
    if (surface_map_build(a, &t->s, 127.5f, &hf, &e)) {
        fprintf(stderr, "bench_render: 4096: %s\n", e.msg);
        return 1;
    }
    double hf_ms = ms_since(t0);
    render_sweep *sw = NULL;
    char refused[sizeof e.msg + 1] = "";
    t0 = plat_now_ns();
    if (render_sweep_build_pool(a, &t->s, hf, p2, &sw, &e)) {
        /* reported, not fatal: the other rows still run */
        fprintf(stderr, "bench_render: 4096: sweep refused: %s\n", e.msg);
        snprintf(refused, sizeof refused, "%s", e.msg);
        sw = NULL;
    }
    double sw_ms = ms_since(t0);
    printf("terrain %dx%d posts (mirrored 4x4 tiling of the %d^2 crop), %d tiles, voxelized "
           "in %.0f ms (%zu bytes); far %.0f m\n", SIDE4, SIDE4, SIDE, t->res.count, vox_ms,
           t->res.bytes, far_m);
    printf("4096: surface map (surface_map) built in %.1f ms, %zu bytes\n", hf_ms,
           surface_map_bytes(&t->s));
    if (sw)
        printf("4096: sweep grid (render_sweep) built in %.1f ms, %zu bytes\n", sw_ms,
               render_sweep_bytes(&t->s));
    fflush(stdout);
    fprintf(md, "\n## 4096x4096 terrain\n\nNo fixture is that large (the largest is 1201^2 "
                "posts), so this terrain is the %dx%d crop above tiled 4x4 with mirrored copies "
                "(odd columns of copies reflected east-west, odd rows north-south: neighbouring "
                "copies meet at equal posts, no seam), same post spacing and dz, %d vtm tiles "
                "of %dx%d posts, voxelized in %.0f ms (%.0f MB of tiles). Surface map "
                "(surface_map) built in %.0f ms (%.1f MB)", SIDE, SIDE, t->res.count,
            SIDE4 / TILES4, SIDE4 / TILES4, vox_ms, t->res.bytes / 1e6, hf_ms,
            surface_map_bytes(&t->s) / 1e6);
    if (sw)
        fprintf(md, ", sweep grid (render_sweep, on 2 threads) in %.0f ms (%.1f MB)", sw_ms,
                render_sweep_bytes(&t->s) / 1e6);
    fprintf(md, ". Flight path: the one above scaled to the 4x extent (same height above "
                "ground and angles), %d frames, %d renders each. Load average at the start of "
                "this section: %.2f.\n\n", frames, reps, load0);
    if (refused[0])
        fprintf(md, "The engine refused the sweep grid (no --sweep rows): %s\n\n", refused);
    fprintf(md, "| renderer | size | threads | median ms | p99 ms | fps | PSNR vs reference dB | "
                "steps/ray |\n|---|---|---|---|---|---|---|---|\n");
    static const int sizes[2][2] = {{640, 480}, {1280, 720}};
    static const vf_quality qs[] = {VF_QUALITY_FAST, VF_QUALITY_BALANCED, VF_QUALITY_HIGH};
    double times[MAX_FRAMES * 4];
    for (int si = 0; si < nsizes; si++) {
        int w = sizes[si][0], h = sizes[si][1];
        camera cams[MAX_FRAMES];
        view views[MAX_FRAMES];
        path_refs(rc, p2, t, &t->s, frames, far_m, w, h, cams, views, ref, times);
        qsort(times, (size_t)frames, sizeof times[0], test_cmp_double);
        printf("4096 reference %4dx%-4d 2 thr: median %8.2f ms (the reference frames, one "
               "render each)\n", w, h, times[frames / 2]);
        fprintf(md, "| vtr reference (the reference frames, 1 render each) | %dx%d | 2 | %.2f | "
                    "%.2f | %.2f | - | - |\n", w, h, times[frames / 2], times[frames - 1],
                1000.0 / times[frames / 2]);
        for (int pk = 0; pk < 5; pk++) /* fast, balanced, high, surface, sweep */
            for (int th = 1; th <= 2; th++) {
                if (pk == 4 && !sw)
                    continue;
                render_opts o;
                render_opts_preset(&o, pk < 3 ? qs[pk] : VF_QUALITY_BALANCED);
                o.surface = pk >= 3 ? hf : NULL;
                o.sweep = pk == 4 ? sw : NULL;
                double med, p99, psnr, spr;
                measure(rc, th == 1 ? p1 : p2, &t->s, cams, frames, reps, &o, ref, img, w, h,
                        times, &med, &p99, &psnr, &spr);
                char nm[48], cn[48]; /* md name, CSV name (as the 1024^2 rows') */
                const char *q = pk < 3 ? render_quality_name(qs[pk]) : "balanced";
                const char *x = pk == 4 ? "sweep" : "surface";
                snprintf(nm, sizeof nm, pk < 3 ? "vtr %s" : "vtr %s --%s", q, x);
                snprintf(cn, sizeof cn, pk < 3 ? "vtr_%s" : "vtr_%s_%s", q, x);
                printf("4096 %-22s %4dx%-4d %d thr: median %8.2f ms  p99 %8.2f  PSNR %6.2f dB  "
                       "%.1f steps/ray\n", nm, w, h, th, med, p99, psnr, spr);
                fprintf(md, "| %s | %dx%d | %d | %.2f | %.2f | %.1f | %.2f | %.1f |\n", nm, w, h,
                        th, med, p99, 1000.0 / med, psnr, spr);
                fprintf(csv, "%s,%d,%d,%d,%.3f,%.3f,%.3f,%.2f,%d\n", cn, w, h, th, med, p99, psnr,
                        spr, SIDE4);
                fflush(stdout);
            }
        for (int th = 1; th <= 2; th++) {
            double med, p99;
            measure_column(th == 1 ? p1 : p2, t, views, frames, reps, w, h, img, far_m, times,
                           &med, &p99);
            printf("4096 %-22s %4dx%-4d %d thr: median %8.2f ms  p99 %8.2f\n", "column", w, h, th,
                   med, p99);
            fprintf(md, "| column (Comanche) | %dx%d | %d | %.2f | %.2f | %.1f | - | - |\n", w, h,
                    th, med, p99, 1000.0 / med);
            fprintf(csv, "column,%d,%d,%d,%.3f,%.3f,,,%d\n", w, h, th, med, p99, SIDE4);
        }
    }
    double sec_s = ms_since(sec0) / 1e3;
    fprintf(md, "\nArena bytes taken by this section: %.2f GB (raster, tiles, maps, render "
                "state); the section took %.0f s. Load average at the end of this section: "
                "%.2f.\n", (a->used - used0) / 1e9, sec_s, test_load_avg());
    printf("4096: arena bytes for this section %.2f GB, %.0f s\n", (a->used - used0) / 1e9,
           sec_s);
    return 0;
}

int main(void)
{
    int quick = getenv("VF_BENCH_QUICK") != NULL;
    int frames = quick ? 2 : 6, reps = quick ? 1 : 2;
    size_t bytes = (size_t)12 << 30;
    unsigned char *mem = plat_mem_reserve(bytes);
    if (!mem) {
        fprintf(stderr, "bench_render: cannot reserve memory\n");
        return 1;
    }
    arena a;
    arena_init(&a, mem, bytes, "bench");
    vf_err e;
    pool *p1, *p2;
    if (pool_create(&a, 0, &p1, &e) || pool_create(&a, 1, &p2, &e)) {
        fprintf(stderr, "bench_render: %s\n", e.msg);
        return 1;
    }
    raster full, crop;
    const char *path = test_data_path("dted/N40W105_fractal_l1.dt1");
    if (load_raster(path, NULL, &a, &full, &e) != VF_OK) {
        fprintf(stderr, "bench_render: %s\n", e.msg);
        return 1;
    }
    crop = full;
    crop.width = crop.height = SIDE;
    crop.data = arena_push_array(&a, (size_t)SIDE * SIDE, sizeof(float), 64);
    for (int r = 0; r < SIDE; r++)
        memcpy(crop.data + (size_t)r * SIDE, full.data + (size_t)(full.height - SIDE + r) * full.width,
               SIDE * sizeof(float));
    crop.voids = 0;
    vtm_params vp;
    memset(&vp, 0, sizeof vp);
    vp.tiles_x = vp.tiles_y = TILES;
    uint64_t t0 = plat_now_ns();
    if (vtm_plan_init(&T.plan, &crop, NULL, &vp, &e) || vtm_voxelize(&T.plan, &a, p2, &T.res, &e) ||
        scene_init(&T.s, &a, T.res.count, &e)) {
        fprintf(stderr, "bench_render: %s\n", e.msg);
        return 1;
    }
    double vox_ms = (double)(plat_now_ns() - t0) / 1e6;
    for (int i = 0; i < T.res.count; i++) {
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &T.res.vols[i], .surface_accel = 1};
        if (scene_add(&T.s, &d, &e)) {
            fprintf(stderr, "bench_render: %s\n", e.msg);
            return 1;
        }
    }
    T.side = SIDE;
    T.tiles = TILES;
    if (terrain_maps(&T, &a)) {
        fprintf(stderr, "bench_render: no memory for the height map\n");
        return 1;
    }
    double lo[3], hi[3];
    scene_bounds(&T.s, lo, hi);
    double far_m = sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1])) + 1000;

    FILE *md = fopen("out/bench/render.md", "w");
    FILE *csv = fopen("out/bench/render.csv", "w");
    if (!md || !csv) {
        fprintf(stderr, "bench_render: cannot write out/bench/\n");
        return 1;
    }
    printf("terrain %dx%d posts (%.1f x %.1f m), %d tiles, voxelized in %.0f ms; %d frames x %d\n",
           SIDE, SIDE, T.sx, T.sy, T.res.count, vox_ms, frames, reps);
    fprintf(md, "# VTR benchmark\n\nTerrain: fractal DTED fixture cropped to %dx%d posts "
                "(%.1f m x %.1f m, dz %.1f m), %d vtm tiles. Flight path: %d frames (yaw, pitch "
                "and roll vary), %d renders each. %d cores.\n\n",
            SIDE, SIDE, T.sx, T.sy, T.plan.dz, T.res.count, frames, reps, plat_cpu_count());
    fprintf(md, "Load average at start: %.2f (other jobs share the cores; wall-clock times "
                "are pessimistic when it exceeds the core count).\n\n", test_load_avg());
    fprintf(md, "| renderer | size | threads | median ms | p99 ms | fps | PSNR vs reference dB | "
                "steps/ray |\n|---|---|---|---|---|---|---|---|\n");
    fprintf(csv, "renderer,width,height,threads,median_ms,p99_ms,psnr_db,steps_per_ray,terrain\n");
    static const int sizes[2][2] = {{640, 480}, {1280, 720}};
    int nsizes = quick ? 1 : 2;
    render_desc rd = {.max_w = 1280, .max_h = 720, .max_instances = T.res.count, .workers = 2,
                      .sweep = 1};
    render_ctx *rc;
    if (render_ctx_create(&a, &rd, &rc, &e)) {
        fprintf(stderr, "bench_render: %s\n", e.msg);
        return 1;
    }
    surface_map *hf;
    uint64_t h0 = plat_now_ns();
    if (surface_map_build(&a, &T.s, 127.5f, &hf, &e)) {
        fprintf(stderr, "bench_render: %s\n", e.msg);
        return 1;
    }
    printf("surface map (surface_map) built in %.1f ms, %zu bytes\n",
           (double)(plat_now_ns() - h0) / 1e6, surface_map_bytes(&T.s));
    render_sweep *sw;
    h0 = plat_now_ns();
    if (render_sweep_build_pool(&a, &T.s, hf, p2, &sw, &e)) {
        fprintf(stderr, "bench_render: %s\n", e.msg);
        return 1;
    }
    printf("sweep grid (render_sweep) built in %.1f ms, %zu bytes\n",
           (double)(plat_now_ns() - h0) / 1e6, render_sweep_bytes(&T.s));
    size_t fb = (size_t)1280 * 720 * 3;
    uint8_t *ref = arena_push(&a, fb * MAX_FRAMES, 64), *img = arena_push(&a, fb, 64);
    if (getenv("VF_BENCH_SWEEP_ONLY")) { /* profiling aid: sweep frames only, 1280x720 */
        int n = atoi(getenv("VF_BENCH_SWEEP_ONLY"));
        render_opts o;
        render_opts_preset(&o, VF_QUALITY_BALANCED);
        o.surface = hf;
        o.sweep = sw;
        uint64_t a0 = plat_now_ns();
        double c0 = plat_thread_cpu_s();
        for (int r = 0; r < n; r++) {
            camera cam;
            path_camera(&T, r % frames, frames, far_m, NULL, &cam);
            render_stats st;
            render_frame(rc, getenv("VF_BENCH_P2") ? p2 : p1, &T.s, &cam, &o, img, 1280, 720,
                         1280 * 3, &st, &e);
            if (r < frames)
                printf("frame %d: cells %.2f M, sky samples %.2f M\n", r, st.steps / 1e6,
                       st.misses / 1e6);
        }
        printf("sweep only: %.2f ms/frame wall, %.2f ms cpu (1 thread)\n",
               (double)(plat_now_ns() - a0) / 1e6 / n, (plat_thread_cpu_s() - c0) * 1e3 / n);
        return 0;
    }
    double times[MAX_FRAMES * 4];
    if (getenv("VF_BENCH_KNOBS_ONLY")) { /* only the sweep's trade table, 1280x720 */
        camera cams[MAX_FRAMES];
        view views[MAX_FRAMES];
        path_refs(rc, p2, &T, &T.s, frames, far_m, 1280, 720, cams, views, ref, NULL);
        knob_trade(rc, p2, hf, sw, cams, views, frames, ref, img, 1280, 720, far_m, times, md, csv);
        fclose(md);
        fclose(csv);
        return 0;
    }
    for (int si = 0; si < nsizes; si++) {
        int w = sizes[si][0], h = sizes[si][1];
        camera cams[MAX_FRAMES];
        view views[MAX_FRAMES];
        path_refs(rc, p2, &T, &T.s, frames, far_m, w, h, cams, views, ref, NULL);
        for (int q = 0; q <= VF_QUALITY_REFERENCE; q++)
            for (int th = 1; th <= 2; th++) {
                render_opts o;
                render_opts_preset(&o, (vf_quality)q);
                double med, p99, psnr, spr;
                measure(rc, th == 1 ? p1 : p2, &T.s, cams, frames,
                        q == VF_QUALITY_REFERENCE ? 1 : reps, &o, ref, img, w, h, times, &med,
                        &p99, &psnr, &spr);
                printf("%-10s %4dx%-4d %d thr: median %8.2f ms  p99 %8.2f  PSNR %6.2f dB  "
                       "%.1f steps/ray\n",
                       render_quality_name((vf_quality)q), w, h, th, med, p99, psnr,
                       spr);
                med_vtr[si][q][th - 1] = med;
                psnr_vtr[si][q] = psnr;
                fprintf(md, "| vtr %s | %dx%d | %d | %.2f | %.2f | %.1f | %.2f | %.1f |\n",
                        render_quality_name((vf_quality)q), w, h, th, med, p99, 1000.0 / med,
                        psnr, spr);
                fprintf(csv, "vtr_%s,%d,%d,%d,%.3f,%.3f,%.3f,%.2f,%d\n",
                        render_quality_name((vf_quality)q), w, h, th, med, p99, psnr,
                        spr, SIDE);
                fflush(stdout);
            }
        /* the terrain fast paths (surface_map, render_sweep) with balanced's
         * knobs, and the sweep with fast's (2 px lines, refined) */
        for (int pk = 0; pk < 3; pk++)
            for (int th = 1; th <= 2; th++) {
                render_opts o;
                render_opts_preset(&o, pk == 2 ? VF_QUALITY_FAST : VF_QUALITY_BALANCED);
                o.surface = hf;
                o.sweep = pk ? sw : NULL;
                double psnr, med, p99, spr;
                measure(rc, th == 1 ? p1 : p2, &T.s, cams, frames, reps, &o, ref, img, w, h, times,
                        &med, &p99, &psnr, &spr);
                const char *nm = pk ? "sweep" : "surface", *pre = pk == 2 ? "fast" : "balanced";
                (pk == 2 ? med_fsw : pk ? med_swp : med_coh)[si][th - 1] = med;
                (pk == 2 ? psnr_fsw : pk ? psnr_swp : psnr_coh)[si] = psnr;
                printf("%-8s %-8s %4dx%-4d %d thr: median %8.2f ms  p99 %8.2f  PSNR %6.2f dB  "
                       "%.1f steps/ray\n", pre, nm, w, h, th, med, p99, psnr, spr);
                fprintf(md, "| vtr %s --%s | %dx%d | %d | %.2f | %.2f | %.1f | %.2f | "
                            "%.1f |\n", pre, nm, w, h, th, med, p99, 1000.0 / med, psnr, spr);
                fprintf(csv, "vtr_%s_%s,%d,%d,%d,%.3f,%.3f,%.3f,%.2f,%d\n", pre, nm, w, h, th,
                        med, p99, psnr, spr, SIDE);
                fflush(stdout);
            }
        /* baselines, same path */
        for (int th = 1; th <= 2; th++) {
            double med, p99;
            measure_column(th == 1 ? p1 : p2, &T, views, frames, reps, w, h, img, far_m, times,
                           &med, &p99);
            med_col[si][th - 1] = med;
            printf("%-10s %4dx%-4d %d thr: median %8.2f ms  p99 %8.2f\n", "column", w, h, th, med,
                   p99);
            fprintf(md, "| column (Comanche) | %dx%d | %d | %.2f | %.2f | %.1f | - | - |\n", w, h,
                    th, med, p99, 1000.0 / med);
            fprintf(csv, "column,%d,%d,%d,%.3f,%.3f,,,%d\n", w, h, th, med, p99, SIDE);
        }
        if (si == 0) { /* the naive marcher is slow: one size, 2 frames, 2 threads */
            int n = 0;
            for (int f = 0; f < (quick ? 1 : 2) && f < frames; f++) {
                naive_ctx nc = {.c = &cams[f], .w = w, .h = h, .img = img,
                                .step = 0.5 * fmin(T.sx, T.plan.dz), .far_m = far_m};
                uint64_t a0 = plat_now_ns();
                pool_run(p2, naive_row, &nc, (uint32_t)h);
                times[n++] = (double)(plat_now_ns() - a0) / 1e6;
            }
            qsort(times, (size_t)n, sizeof times[0], test_cmp_double);
            med_naive = times[n / 2];
            printf("%-10s %4dx%-4d 2 thr: median %8.2f ms\n", "naive", w, h, times[n / 2]);
            fprintf(md, "| naive fixed-step marcher | %dx%d | 2 | %.2f | %.2f | %.2f | - | - |\n",
                    w, h, times[n / 2], times[n - 1], 1000.0 / times[n / 2]);
            fprintf(csv, "naive,%d,%d,2,%.3f,%.3f,,,%d\n", w, h, times[n / 2], times[n - 1], SIDE);
        }
        if (si == nsizes - 1)
            knob_trade(rc, p2, hf, sw, cams, views, frames, ref, img, w, h, far_m, times, md, csv);
    }
    /* The same terrain with vfly render's default Gaussian splat (sigma 1
     * voxel): density ramps over a few voxels above the iso surface, so the
     * density > 0 pyramid is loose there; the surface pyramid is not. */
    {
        vtm_params sp = vp;
        sp.splat_sigma = 1.0;
        vtm_plan splan;
        vtm_result sres;
        scene s_off, s_on;
        if (vtm_plan_init(&splan, &crop, NULL, &sp, &e) ||
            vtm_voxelize(&splan, &a, p2, &sres, &e) || scene_init(&s_off, &a, sres.count, &e) ||
            scene_init(&s_on, &a, sres.count, &e)) {
            fprintf(stderr, "bench_render: splat: %s\n", e.msg);
            return 1;
        }
        for (int i = 0; i < sres.count; i++) {
            scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &sres.vols[i], .surface_accel = -1};
            if (scene_add(&s_off, &d, &e)) {
                fprintf(stderr, "bench_render: %s\n", e.msg);
                return 1;
            }
            d.surface_accel = 1;
            if (scene_add(&s_on, &d, &e)) {
                fprintf(stderr, "bench_render: %s\n", e.msg);
                return 1;
            }
        }
        surface_map *shf; /* the fast path's surface map of the splatted tiles */
        if (surface_map_build(&a, &s_on, 127.5f, &shf, &e)) {
            fprintf(stderr, "bench_render: %s\n", e.msg);
            return 1;
        }
        int w = sizes[nsizes - 1][0], h = sizes[nsizes - 1][1];
        camera cams[MAX_FRAMES];
        path_refs(rc, p2, &T, &s_on, frames, far_m, w, h, cams, NULL, ref, NULL);
        fprintf(md, "\n## Splatted terrain (sigma 1 voxel, as `vfly render`), %dx%d, 2 threads\n\n"
                    "| preset | surface pyramid | median ms | p99 ms | PSNR vs reference dB | "
                    "steps/ray |\n|---|---|---|---|---|---|\n", w, h);
        for (int q = VF_QUALITY_FAST; q <= VF_QUALITY_BALANCED; q++)
            for (int on = 0; on <= 2; on++) { /* 2: surface pyramid + the surface path */
                render_opts o;
                render_opts_preset(&o, (vf_quality)q);
                o.surface = on == 2 ? shf : NULL;
                double med, p99, psnr, spr;
                measure(rc, p2, on ? &s_on : &s_off, cams, frames, reps, &o, ref, img, w, h,
                        times, &med, &p99, &psnr, &spr);
                printf("splat %-8s %s %4dx%-4d 2 thr: median %8.2f ms  p99 %8.2f  PSNR %6.2f dB  "
                       "%.1f steps/ray\n",
                       render_quality_name((vf_quality)q),
                       on == 2 ? "coh " : (on ? "surf" : "----"), w, h, med, p99, psnr,
                       spr);
                fprintf(md, "| %s | %s | %.2f | %.2f | %.2f | %.1f |\n",
                        render_quality_name((vf_quality)q),
                        on == 2 ? "yes, --path surface" : (on ? "yes" : "no"), med, p99, psnr,
                        spr);
                fprintf(csv, "vtr_%s_splat%s,%d,%d,2,%.3f,%.3f,%.3f,%.2f,%d\n",
                        render_quality_name((vf_quality)q),
                        on == 2 ? "_surface_path" : (on ? "_surface" : ""), w, h, med, p99,
                        psnr, spr, SIDE);
                fflush(stdout);
            }
    }

    /* The targets, 2 threads, against this run's own baselines. */
    int big = nsizes - 1;
    const char *sz = big ? "1280x720" : "640x480";
    double bal = med_vtr[big][VF_QUALITY_BALANCED][1], fst = med_vtr[big][VF_QUALITY_FAST][1];
    double fst0 = med_vtr[0][VF_QUALITY_FAST][1];
    fprintf(md, "\n## Targets (%s, 2 threads)\n\n| target | measured | met |\n|---|---|---|\n", sz);
    fprintf(md, "| balanced, volume path (`--path volume`) >= 60 frames/s | %.1f frames/s | %s |\n",
            1000.0 / bal, 1000.0 / bal >= 60 ? "yes" : "no");
    fprintf(md, "| balanced, volume path PSNR >= 35 dB | %.2f dB | %s |\n",
            psnr_vtr[big][VF_QUALITY_BALANCED],
            psnr_vtr[big][VF_QUALITY_BALANCED] >= 35 ? "yes" : "no");
    fprintf(md, "| fast, volume path >= 120 frames/s | %.1f frames/s | %s |\n", 1000.0 / fst,
            1000.0 / fst >= 120 ? "yes" : "no");
    if (med_naive > 0)
        fprintf(md, "| fast, volume path >= 20x naive marcher (640x480) | %.1fx | %s |\n",
                med_naive / fst0, med_naive / fst0 >= 20 ? "yes" : "no");
    fprintf(md, "| balanced, volume path within 2x of the column renderer | %.1fx its time | %s |\n",
            bal / med_col[big][1], bal <= 2 * med_col[big][1] ? "yes" : "no");
    double coh = med_coh[big][1];
    fprintf(md, "| balanced --path surface >= 60 frames/s | %.1f frames/s | %s |\n", 1000.0 / coh,
            1000.0 / coh >= 60 ? "yes" : "no");
    fprintf(md, "| balanced --path surface PSNR >= 35 dB | %.2f dB | %s |\n", psnr_coh[big],
            psnr_coh[big] >= 35 ? "yes" : "no");
    fprintf(md, "| balanced --path surface within 2x of the column renderer | %.1fx its time | %s |\n",
            coh / med_col[big][1], coh <= 2 * med_col[big][1] ? "yes" : "no");
    double swp = med_swp[big][1];
    fprintf(md, "| balanced --sweep (`vfly render`'s and `vfly fly`'s path for terrain) >= 60 frames/s | "
                "%.1f frames/s | %s |\n", 1000.0 / swp, 1000.0 / swp >= 60 ? "yes" : "no");
    fprintf(md, "| balanced --sweep PSNR >= 35 dB | %.2f dB | %s |\n", psnr_swp[big],
            psnr_swp[big] >= 35 ? "yes" : "no");
    fprintf(md, "| balanced --sweep within 2x of the column renderer | %.1fx its time | %s |\n",
            swp / med_col[big][1], swp <= 2 * med_col[big][1] ? "yes" : "no");
    double fsw = med_fsw[big][1];
    fprintf(md, "| fast --sweep (`vfly render`'s path for fast on terrain) >= 120 frames/s | "
                "%.1f frames/s (%.2f dB) | %s |\n", 1000.0 / fsw, psnr_fsw[big],
            1000.0 / fsw >= 120 ? "yes" : "no");
    fprintf(md, "| fast --sweep within 2x of the column renderer | %.1fx its time | %s |\n",
            fsw / med_col[big][1], fsw <= 2 * med_col[big][1] ? "yes" : "no");
    const char *skip = getenv("VF_BENCH_SKIP_4K");
    if (skip && *skip && strcmp(skip, "0")) {
        printf("4096^2 terrain skipped (VF_BENCH_SKIP_4K)\n");
        fprintf(md, "\n4096x4096 terrain skipped (VF_BENCH_SKIP_4K).\n");
    } else if (bench_4k(&a, p1, p2, &crop, md, csv, frames, reps, nsizes, ref, img)) {
        return 1;
    }
    fprintf(md, "\nLoad average at end: %.2f.\n", test_load_avg());
    fclose(md);
    fclose(csv);
    pool_destroy(p1);
    pool_destroy(p2);
    plat_mem_release(mem, bytes);
    return 0;
}
