/* Suite: render_sweep — the terrain line sweep (render_opts.sweep):
 * every pixel written for seeded-random cameras (all pitches incl. exactly
 * -90, 0, +90, rolls incl. 90 and 180, the vanishing point on a pixel
 * centre) at odd, even and degenerate frame sizes; PSNR against the
 * `reference` volume path on a cropped real DEM; analytic flat-plane
 * horizons and a no-sky nadir view; byte-identical frames inline and on
 * pools of 1 and 3 workers; a camera 10^7 m from the origin; no allocation
 * per frame; the build's refusals (UNSUPPORTED / INVALID with their reasons)
 * and the renderer's fallbacks to the ray path (changed sun, threshold,
 * ssaa 2, a ctx without the sweep buffer). */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "camera.h"
#include "load.h"
#include "pool.h"
#include "render.h"
#include "render_surface.h"
#include "render_sweep.h"
#include "sweep_lod.h"
#include "scene.h"
#include "render_rig.h"
#include "testutil.h"
#include "volume.h"
#include "vtm.h"

#define MEM_BYTES ((size_t)384 << 20)
static arena A;

static void setup(void) { rig_arena(&A, MEM_BYTES); }

static double urand(uint64_t *st)
{
    return (double)(test_rand(st) >> 11) * (1.0 / 9007199254740992.0);
}

/* ---- rig ---------------------------------------------------------------- */

typedef struct rig {
    scene s;
    render_ctx *rc;
    pool *p;
    uint8_t *img;
    int w, h;
    surface_map *hf;
    render_sweep *sw;
} rig;

/* threads < 0: no pool (inline). The ctx covers pools up to 4 wide. */
static void rig_init(rig *r, int w, int h, int threads, int sweep)
{
    vf_err e;
    memset(r, 0, sizeof *r);
    ck_assert_int_eq(scene_init(&r->s, &A, 64, &e), VF_OK);
    if (threads >= 0)
        ck_assert_int_eq(pool_create(&A, threads, &r->p, &e), VF_OK);
    render_desc d = {.max_w = w, .max_h = h, .max_instances = 64, .workers = 4, .sweep = sweep};
    ck_assert_msg(render_ctx_create(&A, &d, &r->rc, &e) == VF_OK, "%s", e.msg);
    r->img = arena_push(&A, (size_t)w * h * 3, 64);
    ck_assert_ptr_nonnull(r->img);
    r->w = w;
    r->h = h;
}

static void rig_done(rig *r)
{
    if (r->p)
        pool_destroy(r->p);
    r->p = NULL;
}

/* Surface maps and the sweep grid of the scene as it is now. */
static void rig_build(rig *r)
{
    vf_err e;
    ck_assert_msg(surface_map_build(&A, &r->s, 127.5f, &r->hf, &e) == VF_OK, "%s", e.msg);
    size_t need = render_sweep_bytes(&r->s), used = A.used;
    ck_assert_uint_gt(need, 0);
    ck_assert_msg(render_sweep_build(&A, &r->s, r->hf, &r->sw, &e) == VF_OK, "%s", e.msg);
    ck_assert_ptr_nonnull(r->sw);
    ck_assert_uint_le(A.used - used, need);
    ck_assert_int_eq(render_sweep_matches(r->sw, &r->s, 127.5f), 1);
}

static void opts_sweep(const rig *r, render_opts *o, int sweep)
{
    render_opts_preset(o, VF_QUALITY_BALANCED);
    o->surface = r->hf;
    o->sweep = sweep ? r->sw : NULL;
    o->sweep_vsub = 1; /* one ray a row, as the point-sampled frames it is held to */
}

/* Renders w x h (<= the rig's max) into r->img with stride w * 3. */
static render_stats rig_render_o(rig *r, pool *p, const camera *c, const render_opts *o, int w,
                                 int h)
{
    vf_err e;
    render_stats st;
    memset(&st, 0, sizeof st);
    ck_assert_msg(render_frame(r->rc, p, &r->s, c, o, r->img, w, h, (size_t)w * 3, &st, &e) ==
                      VF_OK,
                  "%s", e.msg);
    return st;
}

static render_stats rig_sweep(rig *r, const camera *c, int w, int h)
{
    render_opts o;
    opts_sweep(r, &o, 1);
    render_stats st = rig_render_o(r, r->p, c, &o, w, h);
    ck_assert_int_eq(st.swept, 1);
    ck_assert_uint_eq(st.rays, (uint64_t)w * (uint64_t)h);
    return st;
}

static void add(rig *r, const volume *v, const double *tr)
{
    vf_err e;
    scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = v, .translate = tr};
    ck_assert_msg(scene_add(&r->s, &d, &e) == VF_OK, "%s", e.msg);
}

static void cam_angles(camera *c, const double eye[3], double yaw, double pitch, double roll,
                       double fov)
{
    vf_err e;
    ck_assert_msg(camera_from_angles(c, eye, yaw, pitch, roll, fov, &e) == VF_OK, "%s", e.msg);
}

/* ---- terrains ----------------------------------------------------------- */

/* Flat slab: solid (colour rgb) below k = level (hard fill): surface at
 * level voxels exactly. */
static void make_flat(volume *v, int nx, int ny, int nz, int level, const float sp[3],
                      unsigned cr, unsigned cg, unsigned cb)
{
    vf_err e;
    ck_assert_int_eq(volume_create_dense(&A, nx, ny, nz, v, &e), VF_OK);
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++)
            for (int k = 0; k < level; k++)
                v->vox[((size_t)j * nx + i) * nz + k] = vox_pack(cr, cg, cb, 255);
    memcpy(v->spacing, sp, sizeof v->spacing);
    volume_build_accel(v);
}

/* A bumpy terrain (heights in voxels of 2 m) split into tiles x tiles
 * instances of side^2 columns of 4 m; colours green-dominant (B < G), so a
 * pixel with B > G is sky. */
static void make_tiles(rig *r, int tiles, int side, volume *vols, double shift)
{
    for (int ty = 0; ty < tiles; ty++)
        for (int tx = 0; tx < tiles; tx++) {
            volume *v = &vols[ty * tiles + tx];
            rig_bump_tile(&A, v, tx, ty, side);
            double tr[3] = {v->origin[0] + shift, v->origin[1] + shift, 0};
            add(r, v, tr);
        }
}

/* ---- 1. coverage -------------------------------------------------------- */

static void fill(uint8_t *img, size_t n, uint8_t a, uint8_t b, uint8_t c)
{
    for (size_t i = 0; i < n; i += 3) {
        img[i] = a;
        img[i + 1] = b;
        img[i + 2] = c;
    }
}

/* Renders twice over two sentinel fills; every pixel must come out the
 * same (an unwritten pixel keeps its sentinel). Returns the unwritten
 * count and the first one in *fx, *fy. */
static int unwritten(rig *r, const camera *c, int w, int h, uint8_t *keep, int *fx, int *fy)
{
    size_t n = (size_t)w * h * 3;
    fill(r->img, n, 255, 0, 255);
    rig_sweep(r, c, w, h);
    memcpy(keep, r->img, n);
    fill(r->img, n, 0, 255, 0);
    rig_sweep(r, c, w, h);
    int bad = 0;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            size_t at = ((size_t)y * w + x) * 3;
            if (memcmp(keep + at, r->img + at, 3) != 0) {
                if (!bad) {
                    *fx = x;
                    *fy = y;
                }
                bad++;
            }
        }
    return bad;
}

START_TEST(coverage_random_cameras)
{
    static const int sizes[][2] = {{97, 61}, {96, 64}, {1, 1}, {2, 3}, {3, 2},
                                   {1, 7}, {7, 1}, {321, 241}};
    const int nsizes = (int)(sizeof sizes / sizeof sizes[0]);
    rig r;
    rig_init(&r, 321, 241, 1, 1);
    volume vols[16];
    make_tiles(&r, 4, 32, vols, 0); /* 512 m x 512 m */
    rig_build(&r);
    r.s.fog = 0.001;
    uint8_t *keep = arena_push(&A, (size_t)321 * 241 * 3, 64);
    ck_assert_ptr_nonnull(keep);
    uint64_t seed = 0x5eedc0ffeeull;
    const int ncam = test_under_tsan() ? 16 : 60;
    static const double fixed_pitch[] = {-90, 0, 90, -90, 0, 90, -45, 45, -89.9, 89.9, -0.01, 0.01};
    static const double fixed_roll[] = {0, 0, 0, 90, 180, -90, 180, 90, 37, 180, 90, 0};
    const int nfixed = (int)(sizeof fixed_pitch / sizeof fixed_pitch[0]);
    int checked = 0;
    for (int ci = 0; ci < ncam; ci++) {
        double ex = -150 + 812 * urand(&seed), ey = -150 + 812 * urand(&seed);
        double gx = fmin(fmax(ex / 4, 0.5), 127.5), gy = fmin(fmax(ey / 4, 0.5), 127.5);
        double ez = 2 * rig_bump(gx, gy) + 1 + 300 * urand(&seed) * urand(&seed);
        double eye[3] = {ex, ey, ez};
        double yaw = 360 * urand(&seed), pitch, roll;
        if (ci < nfixed) {
            pitch = fixed_pitch[ci];
            roll = fixed_roll[ci];
            if (ci < 3)
                yaw = 0; /* V exactly at the frame centre (a pixel centre at odd sizes) */
        } else {
            pitch = -90 + 180 * urand(&seed);
            roll = (test_rand(&seed) & 3) == 0 ? 90.0 * (double)(test_rand(&seed) % 4)
                                               : -180 + 360 * urand(&seed);
        }
        double fov = 30 + 60 * urand(&seed);
        for (int si = 0; si < nsizes; si++) {
            int w = sizes[si][0], h = sizes[si][1];
            camera c;
            double p = pitch;
            if (ci >= nfixed && ci < nfixed + 8 && h > 1) {
                /* V on the centre of row y0 of the frame (its vertical
                 * position is cot(pitch) / ty in NDC; the engine rounds ty
                 * to float), at roll 0 and 180 (180 once left a pixel at V
                 * unowned by all four regions: the regions' mirrored
                 * coordinates rounded apart; ownership is now decided in
                 * pixel coordinates) */
                int y0 = (int)(test_rand(&seed) % (unsigned)h);
                double b = 1.0 - 2.0 * (y0 + 0.5) / h;
                double ty = (double)(float)tan(fov * M_PI / 360.0);
                if (fabs(b) > 1e-9) {
                    p = atan(1.0 / (b * ty)) * 180 / M_PI; /* below the horizon: p < 0 for b < 0 */
                    roll = (ci & 1) ? 180 : 0;
                }
            }
            cam_angles(&c, eye, yaw, p, roll, fov);
            int fx = -1, fy = -1;
            int bad = unwritten(&r, &c, w, h, keep, &fx, &fy);
            ck_assert_msg(bad == 0,
                          "camera %d (eye %.17g,%.17g,%.17g yaw %.17g pitch %.17g roll %.17g "
                          "fov %.17g) %dx%d: %d pixels unwritten, first %d,%d",
                          ci, eye[0], eye[1], eye[2], yaw, p, roll, fov, w, h, bad, fx, fy);
            checked++;
        }
    }
    ck_assert_int_eq(checked, ncam * nsizes);
    /* regressions: V on a pixel centre at roll 180 (the pixel was skipped
     * by all four regions before ownership moved to pixel coordinates) */
    static const struct {
        int w, h;
        double yaw, pitch, fov;
    } vc[] = {{1, 7, 170, -71.741531301858373, 60}, {5, 9, 200, -63.30175932866576, 59}};
    for (int i = 0; i < 2; i++) {
        camera c;
        double eye[3] = {256, 256, 200};
        cam_angles(&c, eye, vc[i].yaw, vc[i].pitch, 180, vc[i].fov);
        int fx = -1, fy = -1;
        int bad = unwritten(&r, &c, vc[i].w, vc[i].h, keep, &fx, &fy);
        ck_assert_msg(bad == 0, "V-on-centre regression %d: %d pixels unwritten, first %d,%d", i,
                      bad, fx, fy);
    }
    rig_done(&r);
}
END_TEST

/* ---- 2. accuracy against the reference ----------------------------------- */

START_TEST(dem_psnr_vs_reference)
{
    const int SIDE = 256, W = 200, H = 150;
    vf_err e;
    raster crop;
    rig_dem_crop(&A, SIDE, &crop);
    vtm_params vp;
    memset(&vp, 0, sizeof vp);
    vp.tiles_x = vp.tiles_y = 2;
    vtm_plan plan;
    vtm_result res;
    rig r;
    rig_init(&r, W, H, 1, 1);
    ck_assert_msg(vtm_plan_init(&plan, &crop, NULL, &vp, &e) == VF_OK, "%s", e.msg);
    ck_assert_msg(vtm_voxelize(&plan, &A, r.p, &res, &e) == VF_OK, "%s", e.msg);
    for (int i = 0; i < res.count; i++) {
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &res.vols[i], .surface_accel = 1};
        ck_assert_msg(scene_add(&r.s, &d, &e) == VF_OK, "%s", e.msg);
    }
    rig_build(&r);
    double lo[3], hi[3];
    scene_bounds(&r.s, lo, hi);
    double ext = hi[0] - lo[0], eyt = hi[1] - lo[1];
    double far_m = sqrt(ext * ext + eyt * eyt) + 1000;
    /* eye fractions of the extent, height above the top, yaw, pitch, roll */
    static const double views[][6] = {
        {0.20, 0.10, 150, 30, -10, 0},   {0.50, 0.35, 250, 50, -14, 12},
        {0.30, 0.60, 200, 120, -8, -25}, {0.50, 0.50, 1500, 0, -60, 20},
        {0.50, 0.50, 2500, 10, -89, 0},  {0.45, 0.55, 2500, 45, -90, 0},
        {0.80, 0.20, 120, 300, -30, 90}, {0.10, 0.90, 300, 135, -20, 180},
    };
    const int nv = (int)(sizeof views / sizeof views[0]);
    size_t n = (size_t)W * H * 3;
    uint8_t *ref = arena_push(&A, n, 64);
    ck_assert_ptr_nonnull(ref);
    double worst = INFINITY, se = 0;
    for (int v = 0; v < nv; v++) {
        const double *vw = views[v];
        double eye[3] = {lo[0] + vw[0] * ext, lo[1] + vw[1] * eyt, hi[2] + vw[2]};
        camera c;
        cam_angles(&c, eye, vw[3], vw[4], vw[5], 60);
        ck_assert_int_eq(camera_set_range(&c, 0.5, far_m, &e), VF_OK);
        render_opts o;
        render_opts_preset(&o, VF_QUALITY_REFERENCE);
        render_stats st = rig_render_o(&r, r.p, &c, &o, W, H);
        ck_assert_int_eq(st.swept, 0);
        ck_assert_uint_lt(st.misses, (uint64_t)W * H); /* the view sees terrain */
        memcpy(ref, r.img, n);
        rig_sweep(&r, &c, W, H);
        double ps = render_psnr(ref, r.img, W, H, (size_t)W * 3);
        printf("dem view %d (yaw %g pitch %g roll %g): sweep %.2f dB vs reference\n", v, vw[3],
               vw[4], vw[5], ps);
        worst = ps < worst ? ps : worst;
        se += isinf(ps) ? 0 : pow(10.0, -ps / 10.0);
        /* measured at 200x150 with balanced's knobs (1.5 px lines, tol 8):
         * 34.0 .. 38.7 dB per view, 35.6 dB over all (lines 1 px apart, tol 8,
         * before: 36.8 .. 43.6, 38.7 dB); the bench's 640x480 / 1280x720
         * path: 38-40 dB */
        ck_assert_msg(ps >= 32.0, "view %d: %.2f dB", v, ps);
    }
    double mean = -10.0 * log10(se / nv);
    printf("dem sweep: worst %.2f dB, mean-MSE %.2f dB\n", worst, mean);
    ck_assert_msg(mean >= 34.0, "mean %.2f dB", mean); /* measured 35.6 */
    rig_done(&r);
}
END_TEST

/* ---- 3. analytic -------------------------------------------------------- */

/* Sky is blue-dominant (render_sky: B >= 199 > R); the red plane is lit
 * red (G = B = 0 before fog; the scene has none). */
static int is_sky_red(const uint8_t *px) { return px[2] > px[0]; }

/* Does the ray through image point (px, py) enter the slab
 * [x0, x1] x [y0, y1] x [0, zp] (through its top or, from outside the
 * footprint, a side)? 0: no, 1: yes, 2: it enters the prism below the
 * slab's base z = 0 (the volume path sees sky under the block there, the
 * sweep's columns continue down: not tested). The eye is above zp. */
static int plane_hit(const camera *c, int w, int h, double px, double py, double zp,
                     const double box[4])
{
    double d[3];
    camera_ray_dir(c, w, h, px, py, d);
    if (d[2] >= 0)
        return 0;
    double t0 = (zp - c->eye[2]) / d[2], t1 = INFINITY; /* below zp from t0 on */
    for (int ax = 0; ax < 2; ax++) {
        double lo = box[2 * ax], hi = box[2 * ax + 1], o = c->eye[ax];
        if (d[ax] == 0) {
            if (o <= lo || o >= hi)
                return 0;
            continue;
        }
        double ta = (lo - o) / d[ax], tb = (hi - o) / d[ax];
        if (ta > tb) {
            double t = ta;
            ta = tb;
            tb = t;
        }
        t0 = ta > t0 ? ta : t0;
        t1 = tb < t1 ? tb : t1;
    }
    if (!(t0 < t1))
        return 0;
    return c->eye[2] + t0 * d[2] >= 0 ? 1 : 2;
}

START_TEST(flat_plane_analytic)
{
    const int W = 161, H = 121;
    rig r;
    rig_init(&r, W, H, 1, 1);
    volume v[4];
    float sp[3] = {8, 8, 2};
    /* 2 x 2 tiles of 128^2 columns of 8 m: a 2048 m square plane at z = 10 m */
    for (int t = 0; t < 4; t++) {
        make_flat(&v[t], 128, 128, 12, 5, sp, 230, 0, 0);
        double tr[3] = {(t & 1) * 1024.0, (t >> 1) * 1024.0, 0};
        add(&r, &v[t], tr);
    }
    rig_build(&r);
    ck_assert_double_eq_tol(r.sw->zmax + r.sw->gz0, 10.0, 1e-4);
    const double box[4] = {0, 2048, 0, 2048}, zp = 10.0;
    /* eye, yaw, pitch, roll, fov */
    static const double views[][7] = {
        {1024, -10, 60, 0, 0, 0, 50},      {1024, 5, 60, 0, -10, 0, 50},
        {300, 200, 200, 45, -20, 30, 60},  {1500, 1800, 40, 200, -5, -70, 40},
        {1024, 1024, 500, 0, -90, 0, 60},  {1024, 1024, 900, 30, -90, 45, 60},
        {-300, -300, 120, 45, -3, 90, 60}, {2200, 1024, 80, 270, -15, 180, 45},
        {1024, 1024, 30, 10, 0, 0, 70},
        /* outside the footprint, steeply down: V in the frame, the plane in
         * part of it, the rest sky at or below the horizon (the rows and
         * pixels the sweep writes without a walk or a blend), all four
         * regions, and a roll that makes rows of the column regions */
        {-600, 1024, 900, 90, -75, 0, 60}, {-600, 1024, 900, 90, -75, 90, 60},
        {1024, -500, 1500, 0, -80, 30, 60}, {2600, 2600, 700, 225, -70, 0, 60},
    };
    const int nv = (int)(sizeof views / sizeof views[0]);
    for (int vi = 0; vi < nv; vi++) {
        const double *vw = views[vi];
        camera c;
        cam_angles(&c, vw, vw[3], vw[4], vw[5], vw[6]);
        render_stats st = rig_sweep(&r, &c, W, H);
        int tested = 0, terr = 0;
        for (int y = 0; y < H; y++)
            for (int x = 0; x < W; x++) {
                int want = plane_hit(&c, W, H, x + 0.5, y + 0.5, zp, box), sure = 1;
                for (int k = 0; k < 9 && sure; k++) {
                    double ox = (k % 3 - 1) * 1.5, oy = (k / 3 - 1) * 1.5;
                    sure = plane_hit(&c, W, H, x + 0.5 + ox, y + 0.5 + oy, zp, box) == want;
                }
                if (!sure || want == 2)
                    continue;
                const uint8_t *px = r.img + ((size_t)y * W + x) * 3;
                ck_assert_msg(is_sky_red(px) == !want,
                              "view %d pixel %d,%d: %s expected, got %u,%u,%u", vi, x, y,
                              want ? "plane" : "sky", px[0], px[1], px[2]);
                tested++;
                terr += want;
            }
        ck_assert_msg(tested > W * H / 2, "view %d: %d pixels tested", vi, tested);
        if (vi == 4 || vi == 5) { /* straight down, footprint inside the plane */
            ck_assert_int_eq(terr, W * H);
            ck_assert_uint_eq(st.misses, 0);
        }
    }
    /* Horizon rows, pitch 0 and -10, roll 0: the far edge (y = 2048) at
     * ground distance D, eye H above the plane, is at NDC height
     * tan(pitch - atan(H / D))... computed per column from the ray. Each
     * column's sky rows must be the rows above the analytic edge, +-1. */
    for (int vi = 0; vi < 2; vi++) {
        const double *vw = views[vi];
        camera c;
        cam_angles(&c, vw, vw[3], vw[4], vw[5], vw[6]);
        rig_sweep(&r, &c, W, H);
        for (int x = 0; x < W; x += 4) {
            /* analytic: the first row (from the top) whose centre ray hits the plane */
            double edge = -1;
            for (double yy = 0; yy <= H; yy += 1.0 / 64)
                if (plane_hit(&c, W, H, x + 0.5, yy, zp, box) == 1) {
                    edge = yy;
                    break;
                }
            ck_assert(edge > 0);
            int sky = 0;
            while (sky < H && is_sky_red(r.img + ((size_t)sky * W + x) * 3))
                sky++;
            /* rows 0..sky-1 are sky: the boundary at pixel edge `sky` */
            ck_assert_msg(fabs(sky - edge) <= 1.0,
                          "view %d column %d: sky rows %d, analytic edge at %.3f", vi, x, sky,
                          edge);
            for (int y = sky; y < H; y++)
                ck_assert_msg(!is_sky_red(r.img + ((size_t)y * W + x) * 3),
                              "view %d column %d: sky at row %d below the horizon %d", vi, x, y,
                              sky);
        }
    }
    rig_done(&r);
}
END_TEST

START_TEST(nadir_no_sky)
{
    const int W = 96, H = 64;
    rig r;
    rig_init(&r, W, H, -1, 1);
    volume vols[16];
    make_tiles(&r, 4, 32, vols, 0);
    rig_build(&r);
    static const double views[][5] = {
        /* eye height, roll, fov, eye x, y */
        {300, 0, 40, 256, 256},  {300, 37, 40, 256, 256}, {150, 90, 60, 200, 300},
        {60, 180, 60, 256, 256}, {120, 10, 90, 250, 260},
    };
    for (int vi = 0; vi < 5; vi++) {
        const double *vw = views[vi];
        double eye[3] = {vw[3], vw[4], vw[0]};
        for (int yaw = 0; yaw < 360; yaw += 75) {
            camera c;
            cam_angles(&c, eye, yaw, -90, vw[1], vw[2]);
            render_stats st = rig_sweep(&r, &c, W, H);
            ck_assert_msg(st.misses == 0, "view %d yaw %d: %llu sky samples", vi, yaw,
                          (unsigned long long)st.misses);
            for (int q = 0; q < W * H; q++) {
                const uint8_t *px = r.img + (size_t)q * 3;
                ck_assert_msg(px[2] < px[1], "view %d yaw %d: pixel %d,%d looks like sky %u,%u,%u",
                              vi, yaw, q % W, q / W, px[0], px[1], px[2]);
            }
        }
    }
}
END_TEST

/* ---- 4. determinism ----------------------------------------------------- */

/* The streamed build (render_sweep_stream_*: one instance at a time, any
 * order, any pool) fills the grid render_sweep_build fills, bit for bit. */
START_TEST(stream_build_equals_whole_build)
{
    rig r;
    rig_init(&r, 64, 48, -1, 1);
    volume vols[9];
    make_tiles(&r, 3, 24, vols, 0);
    rig_build(&r);
    vf_err e;
    pool *p2;
    ck_assert_int_eq(pool_create(&A, 1, &p2, &e), VF_OK);
    /* runs 0, 1: the rig's grid (RENDER_SWEEP_SUB posts a column); 2, 3: one post a column */
    for (int run = 0; run < 4; run++) {
        arena_mark mk = arena_get_mark(&A);
        const int sub = run < 2 ? RENDER_SWEEP_SUB : 1;
        const render_sweep *w = r.sw;
        if (sub != RENDER_SWEEP_SUB) {
            render_sweep *w1;
            ck_assert_msg(render_sweep_build_sub(&A, &r.s, r.hf, run & 1 ? p2 : NULL, sub, &w1,
                                                 &e) == VF_OK,
                          "%s", e.msg);
            ck_assert_int_eq(w1->sub, 1);
            ck_assert_int_eq(w1->nx, w1->cols_x);
            w = w1;
        }
        render_sweep_stream b;
        ck_assert_msg(render_sweep_stream_begin(&A, &r.s, 127.5f, sub, &b, &e) == VF_OK, "%s",
                      e.msg);
        render_sweep *g = NULL;
        ck_assert_int_eq(render_sweep_stream_end(&b, NULL, &g, &e), VF_ERR_INVALID);
        ck_assert_ptr_null(g); /* nothing filled yet */
        for (int n = 0; n < 9; n++) {
            int k = run & 1 ? 8 - n : n; /* both orders */
            ck_assert_msg(render_sweep_stream_inst(&b, k, run & 1 ? p2 : NULL, &e) == VF_OK, "%s",
                          e.msg);
        }
        ck_assert_msg(render_sweep_stream_end(&b, run & 1 ? p2 : NULL, &g, &e) == VF_OK, "%s",
                      e.msg);
        ck_assert_ptr_nonnull(g);
        ck_assert_int_eq(g->bw, w->bw);
        ck_assert_int_eq(g->bh, w->bh);
        size_t np = (size_t)w->bw * (size_t)w->bh;
        ck_assert(!memcmp(g->z, w->z, np * sizeof *w->z));
        ck_assert(!memcmp(g->lit, w->lit, np * sizeof *w->lit));
        ck_assert(!memcmp(g->side, w->side,
                          (size_t)w->cols_x * (size_t)w->cols_y * sizeof *w->side));
        for (int f = 0; f < 4; f++)
            ck_assert(!memcmp(g->face_inst[f], w->face_inst[f],
                              (size_t)(f < 2 ? w->cols_x : w->cols_y) * sizeof(int32_t)));
        ck_assert_int_eq(g->levels, w->levels);
        for (int l = 0; l < w->levels; l++)
            ck_assert(!memcmp(g->mx[l], w->mx[l], (size_t)w->w[l] * w->h[l] * sizeof(float)));
        ck_assert(g->zmax == w->zmax);
        ck_assert_int_eq(g->lod_n, w->lod_n); /* the prefiltered levels too */
        for (int l = 0; l < w->lod_n; l++) {
            const render_sweep *gl = &g->lod[l], *wl = &w->lod[l];
            size_t nl = (size_t)wl->bw * (size_t)wl->bh;
            ck_assert_int_eq(gl->bw, wl->bw);
            ck_assert_int_eq(gl->bh, wl->bh);
            ck_assert(!memcmp(gl->z, wl->z, nl * sizeof *wl->z));
            ck_assert(!memcmp(gl->lit, wl->lit, nl * sizeof *wl->lit));
            for (int k = 0; k < SWEEP_LOD_DIRS; k++) /* and each view azimuth's colours */
                ck_assert(!memcmp(sweep_lod_grid(g, l + 1, k)->lit,
                                  sweep_lod_grid(w, l + 1, k)->lit, nl * sizeof *wl->lit));
        }
        ck_assert_int_eq(render_sweep_matches(g, &r.s, 127.5f), 1);
        arena_rewind(&A, mk);
    }
    /* refusals: a bad threshold, an instance out of range */
    render_sweep_stream b;
    ck_assert_int_eq(render_sweep_stream_begin(&A, &r.s, 0.0f, 2, &b, &e), VF_ERR_INVALID);
    ck_assert_int_eq(render_sweep_stream_begin(&A, &r.s, 127.5f, 0, &b, &e), VF_ERR_INVALID);
    ck_assert_int_eq(render_sweep_stream_begin(&A, &r.s, 127.5f, RENDER_SWEEP_MAX_SUB + 1, &b, &e),
                     VF_ERR_INVALID);
    render_sweep *bad;
    ck_assert_int_eq(render_sweep_build_sub(&A, &r.s, r.hf, NULL, 0, &bad, &e), VF_ERR_INVALID);
    ck_assert_ptr_null(bad);
    ck_assert_uint_eq(render_sweep_bytes_sub(&r.s, 0), 0);
    ck_assert_uint_lt(render_sweep_bytes_sub(&r.s, 1), render_sweep_bytes_sub(&r.s, 2));
    /* posts a column from the frame: 3 x 24 = 72 columns a side (5184) */
    ck_assert_int_eq(render_sweep_sub_for(&r.s, 72, 72), RENDER_SWEEP_SUB);
    ck_assert_int_eq(render_sweep_sub_for(&r.s, 72, 71), 1);
    ck_assert_int_eq(render_sweep_sub_for(&r.s, 0, 0), RENDER_SWEEP_SUB);
    arena_mark mk = arena_get_mark(&A);
    /* tiles that leave a hole (the last of the 3 x 3 missing): the first
     * column of it, row-major, named */
    scene s8 = r.s;
    s8.count = 8;
    ck_assert_int_eq(render_sweep_stream_begin(&A, &s8, 127.5f, 1, &b, &e), VF_ERR_UNSUPPORTED);
    ck_assert_msg(strstr(e.msg, "hole at column (48, 48)") != NULL, "%s", e.msg);
    ck_assert_uint_eq(arena_get_mark(&A), mk);
    ck_assert_int_eq(render_sweep_stream_begin(&A, &r.s, 127.5f, 2, &b, &e), VF_OK);
    ck_assert_int_eq(render_sweep_stream_inst(&b, 9, NULL, &e), VF_ERR_INVALID);
    ck_assert_int_eq(render_sweep_stream_inst(&b, -1, NULL, &e), VF_ERR_INVALID);
    arena_rewind(&A, mk);
    pool_destroy(p2);
    rig_done(&r);
}
END_TEST

START_TEST(thread_count_determinism)
{
    const int W = 143, H = 97;
    rig r;
    rig_init(&r, W, H, -1, 1);
    volume vols[16];
    make_tiles(&r, 4, 32, vols, 0);
    rig_build(&r);
    r.s.fog = 0.002;
    vf_err e;
    pool *p1, *p3;
    ck_assert_int_eq(pool_create(&A, 1, &p1, &e), VF_OK);
    ck_assert_int_eq(pool_create(&A, 3, &p3, &e), VF_OK);
    ck_assert_uint_eq(pool_width(p3), 4);
    size_t n = (size_t)W * H * 3;
    uint8_t *ref = arena_push(&A, n, 64);
    static const double views[][6] = {
        {30, -40, 60, 40, -12, 0},  {256, 256, 200, 10, -60, 33}, {600, 100, 45, 290, -4, 180},
        {256, 256, 300, 0, -90, 0}, {100, 400, 80, 135, 0, 90},   {400, 50, 35, 350, -25, -20},
    };
    for (int vi = 0; vi < 6; vi++) {
        camera c;
        cam_angles(&c, views[vi], views[vi][3], views[vi][4], views[vi][5], 55);
        render_opts o;
        opts_sweep(&r, &o, 1);
        render_stats s0 = rig_render_o(&r, NULL, &c, &o, W, H);
        ck_assert_int_eq(s0.swept, 1);
        memcpy(ref, r.img, n);
        pool *ps[2] = {p1, p3};
        for (int k = 0; k < 2; k++) {
            memset(r.img, 0x5a, n);
            render_stats s1 = rig_render_o(&r, ps[k], &c, &o, W, H);
            ck_assert_int_eq(s1.swept, 1);
            ck_assert_msg(memcmp(ref, r.img, n) == 0, "view %d differs on a pool of %u", vi,
                          pool_width(ps[k]));
            ck_assert_uint_eq(s1.steps, s0.steps);
            ck_assert_uint_eq(s1.misses, s0.misses);
        }
    }
    /* a ctx made for fewer workers than the pool refuses the frame; one
     * made for exactly the pool's width renders the same image */
    render_desc d = {.max_w = W, .max_h = H, .max_instances = 64, .workers = 2, .sweep = 1};
    render_ctx *small;
    ck_assert_int_eq(render_ctx_create(&A, &d, &small, &e), VF_OK);
    camera c;
    cam_angles(&c, views[0], 40, -12, 0, 55);
    render_opts o;
    opts_sweep(&r, &o, 1);
    rig_render_o(&r, NULL, &c, &o, W, H);
    memcpy(ref, r.img, n);
    ck_assert_int_eq(render_frame(small, p3, &r.s, &c, &o, r.img, W, H, (size_t)W * 3, NULL, &e),
                     VF_ERR_INVALID);
    memset(r.img, 0, n);
    ck_assert_int_eq(render_frame(small, p1, &r.s, &c, &o, r.img, W, H, (size_t)W * 3, NULL, &e),
                     VF_OK);
    ck_assert_msg(memcmp(ref, r.img, n) == 0, "view 0 differs on a ctx made for 2 workers");
    pool_destroy(p1);
    pool_destroy(p3);
}
END_TEST

/* ---- 5. far camera ------------------------------------------------------ */

START_TEST(far_camera)
{
    const int W = 120, H = 90;
    const double F = 1e7 + 0.375; /* a float eye would be off by up to 0.5 m there */
    size_t n = (size_t)W * H * 3;
    uint8_t *near_img = malloc(n * 5);
    ck_assert_ptr_nonnull(near_img);
    static const double views[][6] = {
        {30.3, -40.7, 60, 40, -12, 0}, {256.6, 255.1, 200, 10, -60, 33},
        {600.2, 100.9, 45, 290, -4, 180}, {256.45, 256.55, 300, 0, -90, 0},
        {100.7, 300.35, 48, 120, -20, 0},
    };
    for (int pass = 0; pass < 2; pass++) {
        setup();
        rig r;
        rig_init(&r, W, H, 1, 1);
        volume vols[16];
        make_tiles(&r, 4, 32, vols, pass ? F : 0);
        rig_build(&r);
        r.s.fog = 0.001;
        for (int vi = 0; vi < 5; vi++) {
            double eye[3] = {views[vi][0] + (pass ? F : 0), views[vi][1] + (pass ? F : 0),
                             views[vi][2]};
            camera c;
            cam_angles(&c, eye, views[vi][3], views[vi][4], views[vi][5], 55);
            rig_sweep(&r, &c, W, H);
            if (!pass) {
                memcpy(near_img + n * vi, r.img, n);
            } else {
                double ps = render_psnr(near_img + n * vi, r.img, W, H, (size_t)W * 3);
                printf("far camera view %d: %.2f dB vs the origin's\n", vi, ps);
                /* identical today; 55 dB leaves room for a few knife-edge
                 * pixels (a float eye measured 45-52 dB here) */
                ck_assert_msg(ps >= 55.0, "view %d: %.2f dB at 10^7 m", vi, ps);
            }
        }
        rig_done(&r);
    }
    free(near_img);
}
END_TEST

/* ---- 6. no allocation per frame ---------------------------------------- */

/* Frame i: the eye climbs and turns, every third frame inline, the size
 * shrinking by up to 1 x 2 pixels (the stride stays the full width's). */
static int moving_frame(void *user, int i, camera *c, pool **p, int *w, int *h)
{
    (void)user;
    double eye[3] = {30 + 15 * i, -40 + 10 * i, 60 + 5 * i};
    vf_err e;
    *p = i % 3 ? *p : NULL;
    *w -= i % 2;
    *h -= i % 3;
    return camera_from_angles(c, eye, 15 * i, -90 + 7.5 * i, 30 * i, 55, &e) != VF_OK;
}

START_TEST(no_allocation_per_frame)
{
    const int W = 80, H = 60;
    rig r;
    rig_init(&r, W, H, 2, 1);
    volume vols[16];
    make_tiles(&r, 4, 32, vols, 0);
    rig_build(&r);
    r.s.fog = 0.001;
    render_opts o;
    opts_sweep(&r, &o, 1);
    rig_target t = {.s = &r.s, .rc = r.rc, .p = r.p, .img = r.img, .w = W, .h = H};
    rig_alloc_run run = rig_run_no_alloc(&t, &A, &o, 24, moving_frame, NULL);
    ck_assert_int_eq(run.bad, 0);
    ck_assert_int_eq(run.swept, 24);
    rig_done(&r);
}
END_TEST

/* ---- 7. errors and fallbacks -------------------------------------------- */

/* surface_map + render_sweep_build on r's scene; returns the status, e holds
 * the message. */
static vf_status try_build(rig *r, render_sweep **sw, vf_err *e)
{
    ck_assert_msg(surface_map_build(&A, &r->s, 127.5f, &r->hf, e) == VF_OK, "%s", e->msg);
    size_t used = A.used;
    vf_status st = render_sweep_build(&A, &r->s, r->hf, sw, e);
    if (st != VF_OK) {
        ck_assert_ptr_null(*sw);
        ck_assert_uint_eq(A.used, used); /* the arena is rewound */
    }
    return st;
}

static void expect_refused(rig *r, vf_status want, const char *reason)
{
    vf_err e;
    render_sweep *sw = (render_sweep *)&e; /* must be reset to NULL */
    memset(&e, 0, sizeof e);
    vf_status st = try_build(r, &sw, &e);
    ck_assert_msg(st == want, "status %d (want %d): %s", st, want, e.msg);
    ck_assert_msg(strstr(e.msg, reason) != NULL, "message '%s' does not say '%s'", e.msg, reason);
}

START_TEST(build_refusals)
{
    float sp[3] = {4, 4, 2};
    volume t0, t1, obj, med;
    make_flat(&t0, 16, 16, 8, 3, sp, 200, 150, 100);
    make_flat(&t1, 16, 16, 8, 3, sp, 200, 150, 100);
    make_flat(&obj, 4, 4, 4, 4, sp, 10, 10, 10);
    make_flat(&med, 4, 4, 4, 2, sp, 200, 200, 200);
    vf_err e;
    { /* beside a terrain tile, an instance that is not terrain: named in the refusal */
        const struct {
            const char *name;
            scene_kind kind;
            const volume *vol;
        } others[] = {{"house", SCENE_OBJECT, &obj}, {"cloud", SCENE_MEDIA, &med}};
        for (int i = 0; i < (int)(sizeof others / sizeof others[0]); i++) {
            rig r;
            rig_init(&r, 8, 8, -1, 1);
            add(&r, &t0, NULL);
            scene_inst_desc d = {.name = others[i].name, .kind = others[i].kind,
                                 .vol = others[i].vol};
            ck_assert_int_eq(scene_add(&r.s, &d, &e), VF_OK);
            expect_refused(&r, VF_ERR_UNSUPPORTED, "not terrain");
            expect_refused(&r, VF_ERR_UNSUPPORTED, others[i].name);
        }
    }
    { /* a rotated terrain instance, and one at a quarter turn */
        for (int q = 0; q < 2; q++) {
            rig r;
            rig_init(&r, 8, 8, -1, 1);
            scene_inst_desc d = {.name = "tilted", .kind = SCENE_TERRAIN, .vol = &t0,
                                 .rotate = {0, 0, q ? 90 : 30}};
            ck_assert_int_eq(scene_add(&r.s, &d, &e), VF_OK);
            expect_refused(&r, VF_ERR_UNSUPPORTED, "rotated");
        }
    }
    { /* tiles leaving a hole: 3 of 2 x 2 */
        rig r;
        rig_init(&r, 8, 8, -1, 1);
        volume tv[3];
        for (int t = 0; t < 3; t++) {
            make_flat(&tv[t], 16, 16, 8, 3, sp, 200, 150, 100);
            double tr[3] = {(t & 1) * 64.0, (t >> 1) * 64.0, 0};
            add(&r, &tv[t], tr);
        }
        expect_refused(&r, VF_ERR_UNSUPPORTED, "hole");
    }
    { /* t0 at the origin and a second tile east of it (t0 is 64 m wide) */
        volume wide;
        float sp2[3] = {8, 8, 2};
        make_flat(&wide, 16, 16, 8, 3, sp2, 200, 150, 100);
        const struct {
            const volume *second;
            double x;
            const char *reason;
        } pairs[] = {
            {&t1, 68, "hole"},      /* tiles apart: a gap of one column */
            {&wide, 64, "spacing"}, /* mixed column spacing: 8 m columns */
            {&t1, 66, "lattice"},   /* off the column lattice: half a column over */
        };
        for (int i = 0; i < (int)(sizeof pairs / sizeof pairs[0]); i++) {
            rig r;
            rig_init(&r, 8, 8, -1, 1);
            double a[3] = {0, 0, 0}, b[3] = {pairs[i].x, 0, 0};
            add(&r, &t0, a);
            add(&r, pairs[i].second, b);
            expect_refused(&r, VF_ERR_UNSUPPORTED, pairs[i].reason);
        }
    }
    { /* mixed column spacing again: a second tile scaled */
        rig r;
        rig_init(&r, 8, 8, -1, 1);
        double a[3] = {0, 0, 0}, b[3] = {64, 0, 0};
        add(&r, &t0, a);
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &t1, .translate = b,
                             .scale = {1.5, 1, 1}};
        ck_assert_int_eq(scene_add(&r.s, &d, &e), VF_OK);
        expect_refused(&r, VF_ERR_UNSUPPORTED, "spacing");
    }
    { /* no terrain at all */
        rig r;
        rig_init(&r, 8, 8, -1, 1);
        render_sweep *sw = NULL;
        vf_status st = try_build(&r, &sw, &e);
        ck_assert_int_eq(st, VF_ERR_UNSUPPORTED);
        ck_assert_ptr_nonnull(strstr(e.msg, "no terrain"));
    }
    { /* surface maps missing or of another scene; then a good build */
        rig r, other;
        rig_init(&r, 8, 8, -1, 1);
        rig_init(&other, 8, 8, -1, 1);
        add(&r, &t0, NULL);
        add(&other, &t1, NULL);
        surface_map *ohf;
        ck_assert_int_eq(surface_map_build(&A, &other.s, 127.5f, &ohf, &e), VF_OK);
        render_sweep *sw = (render_sweep *)&e;
        ck_assert_int_eq(render_sweep_build(&A, &r.s, NULL, &sw, &e), VF_ERR_INVALID);
        ck_assert_ptr_null(sw);
        ck_assert_ptr_nonnull(strstr(e.msg, "surface maps"));
        sw = (render_sweep *)&e;
        ck_assert_int_eq(render_sweep_build(&A, &r.s, ohf, &sw, &e), VF_ERR_INVALID);
        ck_assert_ptr_null(sw);
        ck_assert_int_eq(render_sweep_build(&A, NULL, ohf, &sw, &e), VF_ERR_INVALID);
        /* a map built before an instance was added is stale */
        surface_map *stale;
        ck_assert_int_eq(surface_map_build(&A, &r.s, 127.5f, &stale, &e), VF_OK);
        double b[3] = {64, 0, 0};
        add(&r, &t1, b);
        ck_assert_int_eq(render_sweep_build(&A, &r.s, stale, &sw, &e), VF_ERR_INVALID);
        ck_assert_int_eq(try_build(&r, &sw, &e), VF_OK);
        ck_assert_ptr_nonnull(sw);
        ck_assert_int_eq(render_sweep_matches(sw, &r.s, 127.5f), 1);
        ck_assert_int_eq(render_sweep_matches(sw, &other.s, 127.5f), 0);
        ck_assert_int_eq(render_sweep_matches(sw, &r.s, 100.0f), 0);
        ck_assert_int_eq(render_sweep_matches(NULL, &r.s, 127.5f), 0);
    }
    { /* out of memory: NOMEM, arena rewound */
        rig r;
        rig_init(&r, 8, 8, -1, 1);
        add(&r, &t0, NULL);
        surface_map *hf;
        ck_assert_int_eq(surface_map_build(&A, &r.s, 127.5f, &hf, &e), VF_OK);
        static unsigned char small[4096];
        arena tiny;
        arena_init(&tiny, small, sizeof small, "tiny");
        render_sweep *sw = (render_sweep *)&e;
        ck_assert_int_eq(render_sweep_build(&tiny, &r.s, hf, &sw, &e), VF_ERR_NOMEM);
        ck_assert_ptr_null(sw);
        ck_assert_uint_eq(tiny.used, 0);
    }
}
END_TEST

START_TEST(fallbacks_to_ray_path)
{
    const int W = 90, H = 66;
    rig r;
    rig_init(&r, W, H, 1, 1);
    volume vols[16];
    make_tiles(&r, 4, 32, vols, 0);
    rig_build(&r);
    size_t n = (size_t)W * H * 3;
    uint8_t *ray = arena_push(&A, n, 64), *swp = arena_push(&A, n, 64);
    camera c;
    double eye[3] = {60, 40, 90}; /* over the terrain: the sweep does not model its sides */
    cam_angles(&c, eye, 40, -15, 10, 55);
    render_opts o, onone;
    opts_sweep(&r, &o, 1);
    o.sweep_spacing = 1.0f; /* the geometry, not balanced's 1.5 px lines on a 90 px frame */
    opts_sweep(&r, &onone, 0);
    render_stats st = rig_render_o(&r, r.p, &c, &onone, W, H);
    ck_assert_int_eq(st.swept, 0);
    memcpy(ray, r.img, n);
    st = rig_render_o(&r, r.p, &c, &o, W, H);
    ck_assert_int_eq(st.swept, 1);
    memcpy(swp, r.img, n);
    ck_assert_msg(memcmp(ray, swp, n) != 0, "the sweep frame equals the ray path's");
    double ps = render_psnr(ray, swp, W, H, (size_t)W * 3);
    printf("bumpy tiles: sweep %.2f dB vs the surface path\n", ps);
    ck_assert_msg(ps >= 35.0, "sweep vs the surface path: %.2f dB", ps); /* measured 38.5 */
    /* from outside the footprint: the block's side faces (ambient shade of
     * the solid) and the sky under its base, as the ray path draws them.
     * Measured 29.5 dB (21.4 before the sweep drew side faces, 27.0 with one
     * shade per face column instead of its depth table). */
    {
        double out_eye[3] = {30, -40, 90};
        camera co;
        cam_angles(&co, out_eye, 40, -15, 10, 55);
        rig_render_o(&r, r.p, &co, &onone, W, H);
        memcpy(ray, r.img, n);
        st = rig_render_o(&r, r.p, &co, &o, W, H);
        ck_assert_int_eq(st.swept, 1);
        double po = render_psnr(ray, r.img, W, H, (size_t)W * 3);
        printf("bumpy tiles, eye outside the footprint: sweep %.2f dB vs the ray path\n", po);
        ck_assert_msg(po >= 28.0, "outside view: %.2f dB", po);
    }

    /* another sun: no longer matching; the ray path renders, as without the sweep */
    scene_set_sun(&r.s, 120, 30);
    ck_assert_int_eq(render_sweep_matches(r.sw, &r.s, 127.5f), 0);
    st = rig_render_o(&r, r.p, &c, &onone, W, H);
    memcpy(ray, r.img, n);
    memset(r.img, 0, n);
    st = rig_render_o(&r, r.p, &c, &o, W, H);
    ck_assert_int_eq(st.swept, 0);
    ck_assert_uint_eq(st.rays, (uint64_t)W * H);
    ck_assert_uint_lt(st.misses, (uint64_t)W * H);
    ck_assert_msg(memcmp(ray, r.img, n) == 0, "fallback frame differs from the ray path's");
    /* the default sun again: the sweep runs again, same frame as before */
    scene_set_sun(&r.s, SCENE_DEFAULT_SUN_AZ, SCENE_DEFAULT_SUN_EL);
    ck_assert_int_eq(render_sweep_matches(r.sw, &r.s, 127.5f), 1);
    st = rig_render_o(&r, r.p, &c, &o, W, H);
    ck_assert_int_eq(st.swept, 1);
    ck_assert(memcmp(swp, r.img, n) == 0);

    /* another threshold */
    render_opts ot = o, otn = onone;
    ot.threshold = otn.threshold = 100.0f;
    st = rig_render_o(&r, r.p, &c, &otn, W, H);
    memcpy(ray, r.img, n);
    st = rig_render_o(&r, r.p, &c, &ot, W, H);
    ck_assert_int_eq(st.swept, 0);
    ck_assert(memcmp(ray, r.img, n) == 0);

    /* ssaa 2 */
    render_opts os = o, osn = onone;
    os.ssaa = osn.ssaa = 2;
    st = rig_render_o(&r, r.p, &c, &osn, W, H);
    memcpy(ray, r.img, n);
    memset(r.img, 0, n);
    st = rig_render_o(&r, r.p, &c, &os, W, H);
    ck_assert_int_eq(st.swept, 0);
    ck_assert_uint_eq(st.rays, (uint64_t)W * H * 4);
    ck_assert(memcmp(ray, r.img, n) == 0);

    /* a ctx without the sweep buffer */
    vf_err e;
    render_desc d = {.max_w = W, .max_h = H, .max_instances = 64, .workers = 4};
    render_ctx *plain;
    ck_assert_int_eq(render_ctx_create(&A, &d, &plain, &e), VF_OK);
    d.sweep = 1;
    ck_assert_uint_gt(render_ctx_bytes(&d), render_ctx_bytes(&(render_desc){.max_w = W,
                                                                           .max_h = H,
                                                                           .max_instances = 64,
                                                                           .workers = 4}));
    ck_assert_uint_ge(render_sweep_buffer_bytes(W, H), (size_t)W * H * 4);
    ck_assert_uint_eq(render_sweep_buffer_bytes(0, H), 0);
    st = rig_render_o(&r, r.p, &c, &onone, W, H);
    memcpy(ray, r.img, n);
    memset(r.img, 0, n);
    ck_assert_int_eq(render_frame(plain, r.p, &r.s, &c, &o, r.img, W, H, (size_t)W * 3, &st, &e),
                     VF_OK);
    ck_assert_int_eq(st.swept, 0);
    ck_assert(memcmp(ray, r.img, n) == 0);
    rig_done(&r);
}
END_TEST

/* ---- vfly render --path ------------------------------------------------ */

int cmd_render(int argc, char **argv);

/* Runs vfly render with argv, its stdout into buf; returns the exit code. */
static int run_render(int argc, char **argv, char *buf, size_t cap)
{
    int rc = test_run_captured(cmd_render, argc, argv, 0, buf, cap);
    ck_assert_int_ge(rc, 0);
    return rc;
}

START_TEST(render_command_paths)
{
    char img[512], out[8192];
    const char *b = getenv("VF_BUILD");
    snprintf(img, sizeof img, "%s/test_render_sweep.ppm", b && *b ? b : "build");
    static const struct {
        const char *quality, *path, *want;
    } cases[] = {
        {"fast", "auto", "path: sweep"},      /* auto: the sweep for fast and */
        {"balanced", "auto", "path: sweep"},  /* balanced on terrain, */
        {"high", "auto", "path: volume"},     /* the volume path above them */
        {"balanced", "sweep", "path: sweep"},
        {"balanced", "surface", "path: surface"},
        {"balanced", "coherent", "path: surface"}, /* the old spelling, still accepted */
        {"fast", "volume", "path: volume"},
    };
    for (int i = 0; i < 7; i++) {
        char *argv[] = {"render", "assets/jacksboro_elev_403x344_s16le.raw", "--color",
                        "assets/jacksboro_color_403x344_rgb_planar.raw", "--size", "64x36",
                        "--quality", (char *)cases[i].quality, "--path", (char *)cases[i].path,
                        "--threads", "1", "--out", img, NULL};
        ck_assert_int_eq(run_render(14, argv, out, sizeof out), 0);
        ck_assert_msg(strstr(out, cases[i].want) != NULL, "%s %s: want '%s' in:\n%s",
                      cases[i].quality, cases[i].path, cases[i].want, out);
        ck_assert_ptr_nonnull(strstr(out, "ms: "));
        ck_assert_ptr_nonnull(strstr(out, "rays: 2304"));
    }
    /* bad input: one clean error, non-zero, no frame written */
    unlink(img);
    char *bad[] = {"render", "assets/jacksboro_elev_403x344_s16le.raw", "--size", "64x36",
                   "--path", "fastest", "--out", img, NULL};
    ck_assert_int_ne(run_render(8, bad, out, sizeof out), 0);
    ck_assert_int_ne(access(img, F_OK), 0);
    char *bad2[] = {"render", "assets/jacksboro_elev_403x344_s16le.raw", "--size", "64x36",
                    "--out", img, "--path", NULL};
    ck_assert_int_ne(run_render(7, bad2, out, sizeof out), 0);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("render_sweep");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 240);
    tcase_add_checked_fixture(tc, setup, NULL);
    tcase_add_test(tc, coverage_random_cameras);
    tcase_add_test(tc, dem_psnr_vs_reference);
    tcase_add_test(tc, flat_plane_analytic);
    tcase_add_test(tc, nadir_no_sky);
    tcase_add_test(tc, stream_build_equals_whole_build);
    tcase_add_test(tc, thread_count_determinism);
    tcase_add_test(tc, far_camera);
    tcase_add_test(tc, no_allocation_per_frame);
    tcase_add_test(tc, build_refusals);
    tcase_add_test(tc, fallbacks_to_ray_path);
    tcase_add_test(tc, render_command_paths);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? 1 : 0;
}
