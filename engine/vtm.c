/* vtm — volume texture modeling: height raster + colour -> voxel tiles.
 *
 * Pipeline of one tile (all in arena memory, row bands on the pool):
 *   1. grid: the tile's level posts plus an apron of A = radius + 1 posts,
 *      as heights in voxel units (hv = height * exaggeration / dz), after the
 *      LOD filter and the void rule. Posts outside the terrain clamp to its
 *      edge, so every tile sees exactly what the untiled terrain sees.
 *   2. ranges: per column the band [blo, bhi) where density can be fractional
 *      (below blo it is 255, from bhi up 0) and the thin-sheet floor lo, from
 *      separable window minima/maxima of the grid.
 *   3. fill: columns written contiguously, bottom to top: solid, band, empty.
 * The dense hard fill (no splat) skips the grid: each job, a band of rows,
 * computes the three height rows it reads. Its measure skips the windows: all
 * bounds are monotone in the height, so the min and max height of the dilated
 * tile give the z range.
 *
 * Speed (docs/modeling.md): integer floor/ceil instead of libm, division by
 * a power of two as a multiply (the same rounding), SSE2 and run-time AVX2
 * paths for the ramp, the column stores and the height spans. Every path does
 * the same IEEE operations in the same order, so the bytes never depend on
 * the path, the compiler or the thread count.
 *
 * Density with splat: the partial-volume occupancy O(k) = clamp(hv - k, 0, 1)
 * of every column convolved with a separable discrete Gaussian g (sum 1,
 * radius R, in voxel units on all three axes), quantized round(255 D). The
 * vertical part P(t) = sum_w g(w) clamp(t + w, 0, 1) is piecewise linear with
 * integer knots, so it is tabulated at the knots and interpolated exactly.
 *
 * Determinism: every voxel is a pure function of the raster and the params,
 * computed in a fixed order by whichever worker owns its row; no job reads
 * another job's output of the same phase. Hence bit-identical results for any
 * thread count and any tiling.
 *
 * Memory: the plan holds no memory. A tile's volume is pushed first and stays;
 * the scratch (grid, per-worker rows) is pushed after it and rewound. */
#include "vtm_local.h"

#include "vmath.h"

#include <math.h>
#include <string.h>

/* metres per arc second on the mean-radius sphere (6371008.8 m): 2 pi r / 1296000 */
#define VTM_M_PER_ARCSEC (2.0 * M_PI * 6371008.8 / 1296000.0)

/* ------------------------------------------------------------------------ */
/* plan */

vf_status vtm_plan_init(vtm_plan *plan, const raster *elev, const raster *color,
                        const vtm_params *params, vf_err *e)
{
    static const vtm_params defaults;
    memset(plan, 0, sizeof *plan);
    const vtm_params *pp = params ? params : &defaults;
    plan->p = *pp;
    vtm_params *p = &plan->p;
    if (!elev || !elev->data || elev->width < 1 || elev->height < 1)
        return err_set(e, VF_ERR_INVALID, "vtm: no elevation raster");
    if (elev->channels != 1)
        return err_set(e, VF_ERR_INVALID, "vtm: elevation has %d channels, expected 1",
                       elev->channels);
    if (color && (!color->data || color->width < 1 || color->height < 1 || color->channels < 1))
        return err_set(e, VF_ERR_INVALID, "vtm: empty colour raster");
    plan->elev = elev;
    plan->color = color;
    if (p->lod < 0 || p->lod > VTM_MAX_LOD)
        return err_set(e, VF_ERR_INVALID, "vtm: lod %d outside 0..%d", p->lod, VTM_MAX_LOD);
    if ((unsigned)p->lod_filter > VTM_LOD_DECIMATE)
        return err_set(e, VF_ERR_INVALID, "vtm: unknown lod filter %d", (int)p->lod_filter);
    plan->f = 1 << p->lod;
    plan->w = (elev->width + plan->f - 1) / plan->f;
    plan->h = (elev->height + plan->f - 1) / plan->f;
    plan->tiles_x = p->tiles_x ? p->tiles_x : 1;
    plan->tiles_y = p->tiles_y ? p->tiles_y : 1;
    if (plan->tiles_x < 1 || plan->tiles_y < 1 || plan->tiles_x > plan->w ||
        plan->tiles_y > plan->h)
        return err_set(e, VF_ERR_INVALID, "vtm: %dx%d tiles do not fit a %dx%d grid (lod %d)",
                       plan->tiles_x, plan->tiles_y, plan->w, plan->h, p->lod);
    if ((plan->w + plan->tiles_x - 1) / plan->tiles_x > VOLUME_MAX_SIDE ||
        (plan->h + plan->tiles_y - 1) / plan->tiles_y > VOLUME_MAX_SIDE)
        return err_set(e, VF_ERR_RANGE, "vtm: tiles wider than %d posts; use more tiles",
                       VOLUME_MAX_SIDE);
    if (!isfinite(p->splat_sigma) || p->splat_sigma < 0 || p->splat_sigma > VTM_MAX_RADIUS)
        return err_set(e, VF_ERR_INVALID, "vtm: splat sigma %g outside 0..%d", p->splat_sigma,
                       VTM_MAX_RADIUS);
    if (p->splat_radius < 0 || p->splat_radius > VTM_MAX_RADIUS)
        return err_set(e, VF_ERR_INVALID, "vtm: splat radius %d outside 0..%d", p->splat_radius,
                       VTM_MAX_RADIUS);
    if (p->splat_sigma > 0) {
        int r = p->splat_radius ? p->splat_radius : (int)ceil(2.0 * p->splat_sigma);
        plan->radius = clampi(r, 1, VTM_MAX_RADIUS);
        double sum = 0;
        for (int w = -plan->radius; w <= plan->radius; w++) {
            double x = w / p->splat_sigma;
            plan->g[w + plan->radius] = exp(-0.5 * x * x);
            sum += plan->g[w + plan->radius];
        }
        for (int w = 0; w <= 2 * plan->radius; w++)
            plan->g[w] /= sum;
    } else {
        plan->radius = 0;
        plan->g[0] = 1.0;
    }

    /* horizontal spacing at LOD 0 */
    double sx = 1.0, sy = 1.0;
    if (p->spacing_x > 0 || p->spacing_y > 0) {
        sx = p->spacing_x > 0 ? p->spacing_x : p->spacing_y;
        sy = p->spacing_y > 0 ? p->spacing_y : p->spacing_x;
        if (!isfinite(sx) || !isfinite(sy))
            return err_set(e, VF_ERR_INVALID, "vtm: spacing must be finite");
    } else if (p->spacing_x < 0 || p->spacing_y < 0) {
        return err_set(e, VF_ERR_INVALID, "vtm: negative spacing");
    } else if (elev->g.valid) {
        if (!(elev->g.dx > 0) || !(elev->g.dy > 0) || !isfinite(elev->g.dx) ||
            !isfinite(elev->g.dy))
            return err_set(e, VF_ERR_INVALID, "vtm: georeference spacing %g x %g", elev->g.dx,
                           elev->g.dy);
        if (elev->g.geographic) {
            double lat = 0.5 * (elev->g.south + elev->g.north);
            if (!isfinite(lat) || fabs(lat) > 90)
                return err_set(e, VF_ERR_INVALID, "vtm: latitude %g", lat);
            double c = cos(lat * (M_PI / 180.0));
            sx = elev->g.dx * VTM_M_PER_ARCSEC * (c > 1e-6 ? c : 1e-6);
            sy = elev->g.dy * VTM_M_PER_ARCSEC;
        } else {
            sx = elev->g.dx;
            sy = elev->g.dy;
        }
    }
    if (p->spacing_x < 0 || p->spacing_y < 0)
        return err_set(e, VF_ERR_INVALID, "vtm: negative spacing");
    plan->sx = sx * plan->f;
    plan->sy = sy * plan->f;
    if (!isfinite(p->zscale) || p->zscale < 0)
        return err_set(e, VF_ERR_INVALID, "vtm: zscale %g must be > 0", p->zscale);
    plan->dz = p->zscale > 0 ? p->zscale : volume_terrain_dz(plan->sx, plan->sy);
    double exag = p->exaggeration;
    if (!isfinite(exag) || exag < 0)
        return err_set(e, VF_ERR_INVALID, "vtm: exaggeration %g must be > 0", exag);
    if (exag == 0)
        exag = 1.0;
    plan->exag = exag;
    plan->vscale = exag / plan->dz;
    if (!isfinite(plan->vscale) || !(plan->vscale > 0))
        return err_set(e, VF_ERR_RANGE, "vtm: zscale %g / exaggeration %g out of range", plan->dz,
                       exag);

    /* valid height range: the void rule's fallback and the colour ramp */
    size_t n = (size_t)elev->width * (size_t)elev->height;
    double lo = INFINITY, hi = -INFINITY;
    for (size_t i = 0; i < n; i++) {
        double v = elev->data[i];
        if (v == v) {
            lo = v < lo ? v : lo;
            hi = v > hi ? v : hi;
        }
    }
    if (lo > hi)
        lo = hi = 0;
    if (!isfinite(lo) || !isfinite(hi))
        return err_set(e, VF_ERR_RANGE, "vtm: infinite elevation");
    plan->hmin = lo;
    plan->hmax = hi;
    double far = fmax(fabs(lo), fabs(hi)) * plan->vscale;
    if (far > (double)(1 << 29))
        return err_set(e, VF_ERR_RANGE,
                       "vtm: zscale %g m is too small: a height of %g m is %.3g voxels", plan->dz,
                       fmax(fabs(lo), fabs(hi)), far);
    return VF_OK;
}

/* Raw level height at (I, J) (J from the south), NaN when every contributing
 * post is void. I, J must be inside the level grid. */
static double level_raw(const vtm_plan *pl, int I, int J)
{
    const raster *r = pl->elev;
    int W = r->width, H = r->height, f = pl->f;
    if (f == 1 || pl->p.lod_filter == VTM_LOD_DECIMATE)
        return r->data[(size_t)(H - 1 - J * f) * (size_t)W + (size_t)(I * f)];
    double sum = 0, wsum = 0;
    if (pl->p.lod_filter == VTM_LOD_BOX) {
        int c1 = I * f + f < W ? I * f + f : W, r1 = J * f + f < H ? J * f + f : H;
        for (int rs = J * f; rs < r1; rs++) {
            const float *row = r->data + (size_t)(H - 1 - rs) * (size_t)W;
            for (int c = I * f; c < c1; c++)
                if (row[c] == row[c]) {
                    sum += row[c];
                    wsum += 1;
                }
        }
    } else { /* Gaussian, sigma f/2, over posts within f of the block centre */
        double cx = I * f + 0.5 * (f - 1), cy = J * f + 0.5 * (f - 1);
        double k = -0.5 / (0.25 * f * f);
        int c0 = (int)ceil(cx - f), c1 = (int)floor(cx + f);
        int r0 = (int)ceil(cy - f), r1 = (int)floor(cy + f);
        c0 = c0 < 0 ? 0 : c0;
        r0 = r0 < 0 ? 0 : r0;
        c1 = c1 > W - 1 ? W - 1 : c1;
        r1 = r1 > H - 1 ? H - 1 : r1;
        for (int rs = r0; rs <= r1; rs++) {
            const float *row = r->data + (size_t)(H - 1 - rs) * (size_t)W;
            double dy2 = (rs - cy) * (rs - cy);
            for (int c = c0; c <= c1; c++)
                if (row[c] == row[c]) {
                    double wt = exp(k * ((c - cx) * (c - cx) + dy2));
                    sum += wt * row[c];
                    wsum += wt;
                }
        }
    }
    return wsum > 0 ? sum / wsum : NAN;
}

double vtm_height_at(const vtm_plan *pl, int I, int J)
{
    I = clampi(I, 0, pl->w - 1);
    J = clampi(J, 0, pl->h - 1);
    double v = level_raw(pl, I, J);
    if (v == v)
        return v;
    /* void rule: the mean of the valid 8-neighbours, else the lowest valid height */
    double sum = 0;
    int n = 0;
    for (int dj = -1; dj <= 1; dj++)
        for (int di = -1; di <= 1; di++) {
            int i = I + di, j = J + dj;
            if ((di || dj) && i >= 0 && j >= 0 && i < pl->w && j < pl->h) {
                double u = level_raw(pl, i, j);
                if (u == u) {
                    sum += u;
                    n++;
                }
            }
        }
    return n ? sum / n : pl->hmin;
}

/* ------------------------------------------------------------------------ */
/* tile geometry and scratch */

static void tile_span(int n, int tiles, int t, int *start, int *len)
{
    int a = (int)((long long)n * t / tiles), b = (int)((long long)n * (t + 1) / tiles);
    *start = a;
    *len = b - a;
}


static uint32_t width_of(pool *p)
{
    return p ? pool_width(p) : 1;
}

static size_t a64(size_t n)
{
    return (n + 63) & ~(size_t)63;
}

static int prof_width(int R)
{
    return 2 * R + 2; /* even: whole pairs of doubles */
}

static size_t grid_bytes(int nx, int ny, int A)
{
    return a64((size_t)(nx + 2 * A) * (size_t)(ny + 2 * A) * sizeof(double));
}

/* Per-worker row scratch of the window passes (thin sheet and splat only). */
static size_t window_bytes(int nx, int A)
{
    return a64(3 * (size_t)(nx + 2 * A) * sizeof(int)) + a64(3 * (size_t)nx * sizeof(int));
}

/* Per-worker scratch of the fill: window rows, splat accumulators and the
 * profile ring (splat), nothing for a dense hard fill. */
static size_t fill_worker_bytes(int nx, int R, int nz, int thin)
{
    int A = R + 1, gw = nx + 2 * A, pw = prof_width(R);
    if (R == 0)
        return thin ? window_bytes(nx, A) : a64(3 * (size_t)ring_stride(gw) * sizeof(double));
    return window_bytes(nx, A) + a64(2 * (size_t)(nz + pw + 2) * sizeof(double)) +
           a64((size_t)(2 * R + 1) * (size_t)gw * (size_t)pw * sizeof(double)) +
           a64((size_t)(2 * R + 1) * (size_t)gw * sizeof(int));
}

static size_t fill_scratch_bytes(int nx, int ny, int R, int nz, int thin, uint32_t width)
{
    size_t grid = R == 0 && !thin ? 0 : grid_bytes(nx, ny, R + 1); /* dense hard fill: none */
    return grid + 64 + (size_t)width * fill_worker_bytes(nx, R, nz, thin);
}

static size_t measure_scratch_bytes(int nx, int ny, int R, int thin, uint32_t width)
{
    int A = R + 1;
    if (!thin)
        return a64((size_t)(ny + 2 * A) * sizeof(hstat)) + 64;
    return grid_bytes(nx, ny, A) + a64((size_t)ny * sizeof(row_stat)) + 64 +
           (size_t)width * window_bytes(nx, A);
}

size_t vtm_measure_bytes(const vtm_plan *plan, pool *workers)
{
    /* the largest tile: spans differ by at most one post */
    int nx = (plan->w + plan->tiles_x - 1) / plan->tiles_x;
    int ny = (plan->h + plan->tiles_y - 1) / plan->tiles_y;
    return measure_scratch_bytes(nx, ny, plan->radius, plan->p.thin != 0, width_of(workers));
}

static void run(pool *p, pool_job_fn fn, void *ctx, uint32_t count)
{
    if (p) {
        pool_run(p, fn, ctx, count);
        return;
    }
    for (uint32_t i = 0; i < count; i++)
        fn(ctx, i, 0);
}

/* Raw level height of post (I, J) inside the level grid, voids filled: what
 * vtm_height_at returns, read straight from the raster when no filter runs. */
static inline double level_height(const vtm_plan *pl, const float *src, int I, int J)
{
    if (src) {
        double h = src[(size_t)I * (size_t)pl->f];
        return h == h ? h : vtm_height_at(pl, I, J);
    }
    return vtm_height_at(pl, I, J);
}

/* Raster row of level row J when a level post is one raster post, else NULL. */
static const float *level_row(const vtm_plan *pl, int J)
{
    const raster *r = pl->elev;
    if (pl->f != 1 && pl->p.lod_filter != VTM_LOD_DECIMATE)
        return NULL;
    return r->data + (size_t)(r->height - 1 - J * pl->f) * (size_t)r->width;
}

#ifdef VTM_SSE2
/* 1 when src[0 .. 4) holds a void (NaN). */
static inline int any_void4(__m128 v)
{
    return _mm_movemask_ps(_mm_cmpunord_ps(v, v)) != 0;
}
#endif

/* hv of level posts I0 .. I0 + n - 1 of row J into row[0 .. n): h * exaggeration / dz. */
static void grid_span(const tile_ctx *t, const float *src, int I0, int J, int n, double *row)
{
    const vtm_plan *pl = t->pl;
    double exag = pl->exag;
    int k = 0;
#ifdef VTM_SSE2
    if (src && pl->f == 1) {
        __m128d ve = _mm_set1_pd(exag), vd = _mm_set1_pd(t->dz.d), vi = _mm_set1_pd(t->dz.inv);
        for (; k + 4 <= n; k += 4) {
            __m128 v = _mm_loadu_ps(src + I0 + k);
            if (any_void4(v))
                break; /* the void rule from here on, post by post */
            __m128d lo = _mm_mul_pd(_mm_cvtps_pd(v), ve);
            __m128d hi = _mm_mul_pd(_mm_cvtps_pd(_mm_movehl_ps(v, v)), ve);
            if (t->dz.pow2) {
                lo = _mm_mul_pd(lo, vi);
                hi = _mm_mul_pd(hi, vi);
            } else {
                lo = _mm_div_pd(lo, vd);
                hi = _mm_div_pd(hi, vd);
            }
            _mm_storeu_pd(row + k, lo);
            _mm_storeu_pd(row + k + 2, hi);
        }
    }
#endif
    /* divide (not * vscale) so hv is exactly h / zscale without exaggeration */
    for (; k < n; k++)
        row[k] = div_by(level_height(pl, src, I0 + k, J) * exag, &t->dz);
}

/* min (and, with mx, max) of the raw level heights of row J over I in [a, b]. */
static void span_range(const vtm_plan *pl, const float *src, int a, int b, int J, double *mn,
                       double *mx)
{
    int I = a;
#ifdef VTM_SSE2
    if (src && pl->f == 1 && b - a >= 4) {
        __m128 vmn = _mm_set1_ps(INFINITY), vmx = _mm_set1_ps(-INFINITY), bad = _mm_setzero_ps();
        for (; I + 3 <= b; I += 4) {
            __m128 v = _mm_loadu_ps(src + I);
            bad = _mm_or_ps(bad, _mm_cmpunord_ps(v, v));
            vmn = _mm_min_ps(vmn, v);
            vmx = _mm_max_ps(vmx, v);
        }
        if (_mm_movemask_ps(bad)) {
            I = a; /* voids: the slow path below for the whole span */
        } else {
            float l[4], h[4];
            _mm_storeu_ps(l, vmn);
            _mm_storeu_ps(h, vmx);
            for (int k = 0; k < 4; k++) {
                *mn = l[k] < *mn ? l[k] : *mn;
                if (mx)
                    *mx = h[k] > *mx ? h[k] : *mx;
            }
        }
    }
#endif
    for (; I <= b; I++) {
        double h = level_height(pl, src, I, J);
        *mn = h < *mn ? h : *mn;
        if (mx)
            *mx = h > *mx ? h : *mx;
    }
}

/* Grid row gy (level row j0 - A + gy, clamped) into row[0 .. gw). */
void vtm_grid_row(const tile_ctx *t, int gy, double *row)
{
    const vtm_plan *pl = t->pl;
    int J = clampi(t->j0 - t->A + gy, 0, pl->h - 1);
    const float *src = level_row(pl, J);
    /* posts beyond the terrain's edge repeat the edge post */
    int ia = t->col0 - t->A;
    int g0 = ia < 0 ? -ia : 0, g1 = pl->w - ia < t->gw ? pl->w - ia : t->gw;
    grid_span(t, src, ia + g0, J, g1 - g0, row + g0);
    for (int gx = 0; gx < g0; gx++)
        row[gx] = row[g0];
    for (int gx = g1; gx < t->gw; gx++)
        row[gx] = row[g1 - 1];
}

static void grid_job(void *c, uint32_t gy, uint32_t worker)
{
    (void)worker;
    tile_ctx *t = c;
    vtm_grid_row(t, (int)gy, t->grid + (size_t)gy * (size_t)t->gw);
}

/* Integer band bounds of one grid post: below L density is 255 as far as
 * this post is concerned, from Hh up it contributes nothing. */
static inline int post_lo(double hv, int R)
{
    return R ? ifloor(hv) - R : ifloor(hv + 0.5);
}
static inline int post_hi(double hv, int R)
{
    return R ? iceil(hv) + R : ifloor(hv + 0.5);
}

/* The R > 0 window passes of vtm_row_ranges from grid column gx (then tile
 * column i) on: the scalar loops, also the SIMD version's tails. Vertical:
 * each grid column's post bounds over rows d = 1 .. 2R + 1 (and the wider
 * floor window with rows 0 and 2R + 2). */
static inline void splat_rows_from(const double *g0, int gx, int gw, int R, int *vminR,
                                   int *vminR1, int *vmaxR)
{
    for (; gx < gw; gx++) {
        const double *g = g0 + gx;
        int mn1 = post_lo(g[0], R), mn = 1 << 30, mx = -(1 << 30);
        for (int d = 1; d <= 2 * R + 1; d++) {
            double hv = g[(size_t)d * (size_t)gw];
            int l = post_lo(hv, R), h = post_hi(hv, R);
            mn = l < mn ? l : mn;
            mx = h > mx ? h : mx;
        }
        int l = post_lo(g[(size_t)(2 * R + 2) * (size_t)gw], R);
        mn1 = mn < mn1 ? mn : mn1;
        vminR[gx] = mn;
        vminR1[gx] = l < mn1 ? l : mn1;
        vmaxR[gx] = mx;
    }
}

/* Horizontal: the window of tile column i is grid columns i .. i + 2R + 2. */
static inline void splat_cols_from(int i, int nx, int R, const int *vminR, const int *vminR1,
                                   const int *vmaxR, int *lo, int *blo, int *bhi)
{
    for (; i < nx; i++) {
        int mn = 1 << 30, mx = -(1 << 30);
        for (int d = 1; d <= 2 * R + 1; d++) {
            mn = vminR[i + d] < mn ? vminR[i + d] : mn;
            mx = vmaxR[i + d] > mx ? vmaxR[i + d] : mx;
        }
        int mn1 = vminR1[i] < vminR1[i + 2 * R + 2] ? vminR1[i] : vminR1[i + 2 * R + 2];
        for (int d = 1; d <= 2 * R + 1; d++)
            mn1 = vminR1[i + d] < mn1 ? vminR1[i + d] : mn1;
        blo[i] = mn;
        bhi[i] = mx;
        /* hidden iff the voxel above (own column) and the 4 lateral neighbours
         * are surely 255: own blo - 1, neighbours' blo (within the wider window) */
        lo[i] = mn - 1 < mn1 ? mn - 1 : mn1;
    }
}

#ifdef VTM_AVX2
/* The R = 0 window passes of vtm_row_ranges, 4 posts at a time: floor is exact
 * and H = floor(hv + 0.5) fits an int32, so the bounds are the same. */
VTM_AVX2_FN static void row_ranges_hard_avx2(const tile_ctx *t, const double *g0, int *vminR,
                                             int *vminR1, int *lo, int *blo, int *bhi)
{
    int gw = t->gw, nx = t->nx, gx = 0, i = 0;
    const double *g1 = g0 + gw, *g2 = g1 + gw;
    __m256d half = _mm256_set1_pd(0.5);
    for (; gx + 4 <= gw; gx += 4) {
        __m128i a = _mm256_cvttpd_epi32(_mm256_floor_pd(_mm256_add_pd(_mm256_loadu_pd(g0 + gx), half)));
        __m128i b = _mm256_cvttpd_epi32(_mm256_floor_pd(_mm256_add_pd(_mm256_loadu_pd(g1 + gx), half)));
        __m128i c = _mm256_cvttpd_epi32(_mm256_floor_pd(_mm256_add_pd(_mm256_loadu_pd(g2 + gx), half)));
        _mm_storeu_si128((__m128i *)(void *)(vminR1 + gx), _mm_min_epi32(_mm_min_epi32(a, b), c));
        _mm_storeu_si128((__m128i *)(void *)(vminR + gx), b);
    }
    for (; gx < gw; gx++) {
        int a = ifloor(g0[gx] + 0.5), b = ifloor(g1[gx] + 0.5), c = ifloor(g2[gx] + 0.5);
        int m = a < b ? a : b;
        vminR1[gx] = m < c ? m : c;
        vminR[gx] = b;
    }
    __m128i one = _mm_set1_epi32(1);
    for (; i + 4 <= nx; i += 4) {
        __m128i m = _mm_min_epi32(_mm_loadu_si128((const __m128i *)(const void *)(vminR1 + i)),
                                  _mm_loadu_si128((const __m128i *)(const void *)(vminR1 + i + 1)));
        m = _mm_min_epi32(m, _mm_loadu_si128((const __m128i *)(const void *)(vminR1 + i + 2)));
        __m128i h = _mm_loadu_si128((const __m128i *)(const void *)(vminR + i + 1));
        _mm_storeu_si128((__m128i *)(void *)(blo + i), h);
        _mm_storeu_si128((__m128i *)(void *)(bhi + i), h);
        _mm_storeu_si128((__m128i *)(void *)(lo + i), _mm_min_epi32(_mm_sub_epi32(h, one), m));
    }
    for (; i < nx; i++) {
        int m = vminR1[i] < vminR1[i + 1] ? vminR1[i] : vminR1[i + 1];
        m = m < vminR1[i + 2] ? m : vminR1[i + 2];
        int h = vminR[i + 1];
        blo[i] = bhi[i] = h;
        lo[i] = h - 1 < m ? h - 1 : m;
    }
}
#endif

#ifdef VTM_AVX2
/* The R > 0 window passes of vtm_row_ranges, 4 posts (then 4 columns) at a
 * time: floor and ceil are exact and the bounds fit an int32, so post_lo and
 * post_hi, and their minima and maxima, are the scalar loop's. */
VTM_AVX2_FN static void row_ranges_splat_avx2(const tile_ctx *t, const double *g0, int *vminR,
                                              int *vminR1, int *vmaxR, int *lo, int *blo,
                                              int *bhi)
{
    int R = t->R, gw = t->gw, nx = t->nx, gx = 0, i = 0;
    __m128i vR = _mm_set1_epi32(R);
    for (; gx + 4 <= gw; gx += 4) {
        const double *g = g0 + gx;
        __m128i mn1 = _mm_sub_epi32(_mm256_cvttpd_epi32(_mm256_floor_pd(_mm256_loadu_pd(g))), vR);
        __m128i mn = _mm_set1_epi32(1 << 30), mx = _mm_set1_epi32(-(1 << 30));
        for (int d = 1; d <= 2 * R + 1; d++) {
            __m256d hv = _mm256_loadu_pd(g + (size_t)d * (size_t)gw);
            __m128i l = _mm_sub_epi32(_mm256_cvttpd_epi32(_mm256_floor_pd(hv)), vR);
            __m128i h = _mm_add_epi32(_mm256_cvttpd_epi32(_mm256_ceil_pd(hv)), vR);
            mn = _mm_min_epi32(mn, l);
            mx = _mm_max_epi32(mx, h);
        }
        __m256d hl = _mm256_loadu_pd(g + (size_t)(2 * R + 2) * (size_t)gw);
        __m128i l = _mm_sub_epi32(_mm256_cvttpd_epi32(_mm256_floor_pd(hl)), vR);
        mn1 = _mm_min_epi32(mn, mn1);
        _mm_storeu_si128((__m128i *)(void *)(vminR + gx), mn);
        _mm_storeu_si128((__m128i *)(void *)(vminR1 + gx), _mm_min_epi32(l, mn1));
        _mm_storeu_si128((__m128i *)(void *)(vmaxR + gx), mx);
    }
    splat_rows_from(g0, gx, gw, R, vminR, vminR1, vmaxR);
#define VTM_LD(p) _mm_loadu_si128((const __m128i *)(const void *)(p))
    __m128i one = _mm_set1_epi32(1);
    for (; i + 4 <= nx; i += 4) { /* reads grid columns up to i + 3 + 2R + 2 < gw */
        __m128i mn = _mm_set1_epi32(1 << 30), mx = _mm_set1_epi32(-(1 << 30));
        for (int d = 1; d <= 2 * R + 1; d++) {
            mn = _mm_min_epi32(mn, VTM_LD(vminR + i + d));
            mx = _mm_max_epi32(mx, VTM_LD(vmaxR + i + d));
        }
        __m128i mn1 = _mm_min_epi32(VTM_LD(vminR1 + i), VTM_LD(vminR1 + i + 2 * R + 2));
        for (int d = 1; d <= 2 * R + 1; d++)
            mn1 = _mm_min_epi32(mn1, VTM_LD(vminR1 + i + d));
        _mm_storeu_si128((__m128i *)(void *)(blo + i), mn);
        _mm_storeu_si128((__m128i *)(void *)(bhi + i), mx);
        _mm_storeu_si128((__m128i *)(void *)(lo + i), _mm_min_epi32(_mm_sub_epi32(mn, one), mn1));
    }
#undef VTM_LD
    splat_cols_from(i, nx, R, vminR, vminR1, vmaxR, lo, blo, bhi);
}
#endif

/* Column ranges of tile row j, global voxel indices: lo[i] (thin floor, not
 * yet edge-adjusted), blo[i], bhi[i]. Separable window min/max. */
void vtm_row_ranges(const tile_ctx *t, int j, uint32_t worker, int **lo_out, int **blo_out,
                       int **bhi_out)
{
    int R = t->R, gw = t->gw;
    int *vminR = t->wrows + (size_t)worker * 3 * (size_t)gw;
    int *vminR1 = vminR + gw, *vmaxR = vminR1 + gw;
    int *lo = t->wcols + (size_t)worker * 3 * (size_t)t->nx;
    int *blo = lo + t->nx, *bhi = blo + t->nx;
    const double *g0 = t->grid + (size_t)j * (size_t)gw; /* grid row of d = -(R + 1) */
#ifdef VTM_AVX2
    if (R == 0 && t->avx2) {
        row_ranges_hard_avx2(t, g0, vminR, vminR1, lo, blo, bhi);
    } else if (t->avx2) {
        row_ranges_splat_avx2(t, g0, vminR, vminR1, vmaxR, lo, blo, bhi);
    } else
#endif
        if (R == 0) {
        const double *g1 = g0 + gw, *g2 = g1 + gw;
        for (int gx = 0; gx < gw; gx++) {
            int a = ifloor(g0[gx] + 0.5), b = ifloor(g1[gx] + 0.5), c = ifloor(g2[gx] + 0.5);
            int m = a < b ? a : b;
            vminR1[gx] = m < c ? m : c;
            vminR[gx] = b;
        }
        for (int i = 0; i < t->nx; i++) {
            int m = vminR1[i] < vminR1[i + 1] ? vminR1[i] : vminR1[i + 1];
            m = m < vminR1[i + 2] ? m : vminR1[i + 2];
            int h = vminR[i + 1];
            blo[i] = bhi[i] = h;
            lo[i] = h - 1 < m ? h - 1 : m;
        }
    } else {
        splat_rows_from(g0, 0, gw, R, vminR, vminR1, vmaxR);
        splat_cols_from(0, t->nx, R, vminR, vminR1, vmaxR, lo, blo, bhi);
    }
    *lo_out = lo;
    *blo_out = blo;
    *bhi_out = bhi;
}

static int is_edge(const tile_ctx *t, int i, int j)
{
    int I = t->col0 + i, J = t->j0 + j;
    return I == 0 || J == 0 || I == t->pl->w - 1 || J == t->pl->h - 1;
}

static void measure_job(void *c, uint32_t j, uint32_t worker)
{
    tile_ctx *t = c;
    int *lo, *blo, *bhi;
    vtm_row_ranges(t, (int)j, worker, &lo, &blo, &bhi);
    row_stat s = {1 << 30, -(1 << 30), 0, 0, 0};
    for (int i = 0; i < t->nx; i++) {
        s.lo_min = lo[i] < s.lo_min ? lo[i] : s.lo_min;
        s.hi_max = bhi[i] > s.hi_max ? bhi[i] : s.hi_max;
        if (is_edge(t, i, (int)j)) {
            s.edge_n++;
            s.edge_hi_sum += bhi[i];
        } else {
            s.inner_sum += bhi[i] - lo[i];
        }
    }
    t->stats[j] = s;
}

/* Dense measure, one level row: every window bound is a monotone function of
 * the height (hv, floor, ceil all are), so the tile's z range follows from
 * the min and max height over the dilated tile, with no per-column windows. */
static void hrange_job(void *c, uint32_t n, uint32_t worker)
{
    (void)worker;
    tile_ctx *t = c;
    const vtm_plan *pl = t->pl;
    int J = t->hJ0 + (int)n;
    const float *src = level_row(pl, J);
    double mn1 = INFINITY, mn = INFINITY, mx = -INFINITY;
    span_range(pl, src, t->hI[0], t->hI[1] - 1, J, &mn1, NULL);
    span_range(pl, src, t->hI[1], t->hI[2], J, &mn, &mx);
    span_range(pl, src, t->hI[2] + 1, t->hI[3], J, &mn1, NULL);
    mn1 = mn < mn1 ? mn : mn1;
    if (J < t->hJR0 || J > t->hJR1) {
        mn = INFINITY;
        mx = -INFINITY;
    }
    t->hst[n] = (hstat){mn1, mn, mx};
}

static void ctx_init(tile_ctx *t, const vtm_plan *pl, int tx, int ty)
{
    memset(t, 0, sizeof *t);
    t->pl = pl;
    tile_span(pl->w, pl->tiles_x, tx, &t->col0, &t->nx);
    tile_span(pl->h, pl->tiles_y, ty, &t->j0, &t->ny);
    t->R = pl->radius;
    t->A = pl->radius + 1;
    t->gw = t->nx + 2 * t->A;
    t->gh = t->ny + 2 * t->A;
    t->pw = prof_width(t->R);
    t->dz = divisor_of(pl->dz);
#ifdef VTM_AVX2
    t->avx2 = __builtin_cpu_supports("avx2");
#endif
}

vf_status vtm_tile_measure(const vtm_plan *pl, int tx, int ty, arena *scratch, pool *workers,
                           vtm_tile *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    if (tx < 0 || ty < 0 || tx >= pl->tiles_x || ty >= pl->tiles_y)
        return err_set(e, VF_ERR_INVALID, "vtm: tile %d,%d outside %dx%d", tx, ty, pl->tiles_x,
                       pl->tiles_y);
    tile_ctx t;
    ctx_init(&t, pl, tx, ty);
    uint32_t width = width_of(workers);
    int thin = pl->p.thin != 0;
    arena_mark m = arena_get_mark(scratch);
    long long z0 = 1 << 30, ztop = -(1 << 30), stored = 0, edge_n = 0, edge_hi = 0;
    if (thin) {
        t.grid = arena_push(scratch, (size_t)t.gw * (size_t)t.gh * sizeof(double), 64);
        t.wrows = arena_push_array(scratch, (size_t)width * 3 * (size_t)t.gw, sizeof(int), 64);
        t.wcols = arena_push_array(scratch, (size_t)width * 3 * (size_t)t.nx, sizeof(int), 64);
        t.stats = arena_push_array(scratch, (size_t)t.ny, sizeof(row_stat), 64);
    } else {
        t.hst = arena_push_array(scratch, (size_t)t.gh, sizeof(hstat), 64);
    }
    if (thin ? (!t.grid || !t.wrows || !t.wcols || !t.stats) : !t.hst) {
        vf_status s =
            err_set(e, VF_ERR_NOMEM, "vtm: measuring tile %d,%d: %s", tx, ty, scratch->error);
        arena_rewind(scratch, m);
        return s;
    }
    if (thin) {
        run(workers, grid_job, &t, (uint32_t)t.gh);
        run(workers, measure_job, &t, (uint32_t)t.ny);
        for (int j = 0; j < t.ny; j++) {
            z0 = t.stats[j].lo_min < z0 ? t.stats[j].lo_min : z0;
            ztop = t.stats[j].hi_max > ztop ? t.stats[j].hi_max : ztop;
            stored += t.stats[j].inner_sum;
            edge_n += t.stats[j].edge_n;
            edge_hi += t.stats[j].edge_hi_sum;
        }
    } else {
        /* the windows of the tile's columns cover the tile dilated by R (band)
         * and R + 1 (floor) posts, clamped to the terrain */
        int R = t.R, A = t.A;
        t.hJ0 = clampi(t.j0 - A, 0, pl->h - 1);
        t.hJR0 = clampi(t.j0 - R, 0, pl->h - 1);
        t.hJR1 = clampi(t.j0 + t.ny - 1 + R, 0, pl->h - 1);
        int rows = clampi(t.j0 + t.ny - 1 + A, 0, pl->h - 1) - t.hJ0 + 1;
        t.hI[0] = clampi(t.col0 - A, 0, pl->w - 1);
        t.hI[1] = clampi(t.col0 - R, 0, pl->w - 1);
        t.hI[2] = clampi(t.col0 + t.nx - 1 + R, 0, pl->w - 1);
        t.hI[3] = clampi(t.col0 + t.nx - 1 + A, 0, pl->w - 1);
        run(workers, hrange_job, &t, (uint32_t)rows);
        double mn1 = INFINITY, mn = INFINITY, mx = -INFINITY;
        for (int n = 0; n < rows; n++) {
            mn1 = t.hst[n].mn1 < mn1 ? t.hst[n].mn1 : mn1;
            mn = t.hst[n].mn < mn ? t.hst[n].mn : mn;
            mx = t.hst[n].mx > mx ? t.hst[n].mx : mx;
        }
        /* the same hv as the grid: h * exaggeration / zscale */
        int lR = post_lo(div_by(mn * pl->exag, &t.dz), R);
        int lR1 = post_lo(div_by(mn1 * pl->exag, &t.dz), R);
        z0 = lR - 1 < lR1 ? lR - 1 : lR1;
        ztop = post_hi(div_by(mx * pl->exag, &t.dz), R);
    }
    arena_rewind(scratch, m);
    stored += edge_hi - edge_n * z0;
    long long nz = ztop - z0;
    out->tx = tx;
    out->ty = ty;
    out->col0 = t.col0;
    out->j0 = t.j0;
    out->nx = t.nx;
    out->ny = t.ny;
    out->z0 = (int)z0;
    out->sparse = thin;
    out->origin[0] = t.col0 * pl->sx;
    out->origin[1] = t.j0 * pl->sy;
    out->origin[2] = (double)z0 * pl->dz;
    if (nz > 65535) {
        return err_set(e, VF_ERR_RANGE,
                       "vtm: tile %d,%d spans %lld voxels vertically (more than 65535): "
                       "zscale %g m is too small for heights %g..%g m",
                       tx, ty, nz, pl->dz, (double)z0 / pl->vscale, (double)ztop / pl->vscale);
    }
    out->nz = (int)nz;
    out->stored = thin ? (size_t)stored : (size_t)t.nx * (size_t)t.ny * (size_t)nz;
    out->volume_bytes = thin ? volume_sparse_bytes(t.nx, t.ny, out->stored)
                             : volume_dense_bytes(t.nx, t.ny, out->nz);
    if (out->volume_bytes == 0)
        return err_set(e, VF_ERR_RANGE, "vtm: tile %d,%d: %dx%dx%d voxels overflow", tx, ty, t.nx,
                       t.ny, out->nz);
    out->scratch_bytes = fill_scratch_bytes(t.nx, t.ny, t.R, out->nz, thin, width);
    out->bytes = out->volume_bytes + out->scratch_bytes;
    return VF_OK;
}

/* Thin sheet: per column the stored range [lo, bhi), edge columns from z0. */
static void sheet_job(void *c, uint32_t jj, uint32_t worker)
{
    tile_ctx *t = c;
    int j = (int)jj;
    int *lo, *blo, *bhi;
    vtm_row_ranges(t, j, worker, &lo, &blo, &bhi);
    for (int i = 0; i < t->nx; i++) {
        size_t cidx = (size_t)j * (size_t)t->nx + (size_t)i;
        int l = is_edge(t, i, j) ? t->z0 : lo[i];
        t->v->col_lo[cidx] = (uint16_t)(l - t->z0);
        t->v->col_n[cidx] = (uint16_t)(bhi[i] - l);
    }
}

/* The max pyramid. Job n builds level-1 rows [32n, 32n + 32) and from them
 * levels 2 .. 6 rows [32n / 2^(l-1), ...): every level's band needs only the
 * band below it (even sizes; an odd last row pairs with itself inside its
 * band), so one pool run covers six levels; the rest are tiny. */
#define PYRAMID_BAND_LEVELS 6
#define PYRAMID_BAND (1 << (PYRAMID_BAND_LEVELS - 1))

static void pyramid_job(void *c, uint32_t n, uint32_t worker)
{
    (void)worker;
    volume *v = c;
    for (int l = 1; l <= PYRAMID_BAND_LEVELS && l < v->levels; l++) {
        int band = PYRAMID_BAND >> (l - 1), y0 = (int)n * band, y1 = y0 + band;
        if (y0 >= v->mip_h[l])
            break;
        volume_build_pyramid_rows(v, l, y0, y1 < v->mip_h[l] ? y1 : v->mip_h[l]);
    }
}

static void build_pyramid(volume *v, pool *workers)
{
    int l = 1;
    if (workers && v->levels > PYRAMID_BAND_LEVELS && v->mip_h[1] >= 2 * PYRAMID_BAND) {
        run(workers, pyramid_job, v, (uint32_t)((v->mip_h[1] + PYRAMID_BAND - 1) / PYRAMID_BAND));
        l = PYRAMID_BAND_LEVELS + 1;
    }
    for (; l < v->levels; l++)
        volume_build_pyramid_rows(v, l, 0, v->mip_h[l]);
}

/* vtm_voxelize_tile (fill 1) or vtm_layout_tile (fill 0: the same
 * allocations and column layout, no voxel values). */
static vf_status voxelize_tile(const vtm_plan *pl, const vtm_tile *tile, arena *a, pool *workers,
                               int fill, const int *rect, volume *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    tile_ctx t;
    ctx_init(&t, pl, tile->tx, tile->ty);
    if (t.col0 != tile->col0 || t.j0 != tile->j0 || t.nx != tile->nx || t.ny != tile->ny ||
        tile->nz < 1 || (tile->sparse != 0) != (pl->p.thin != 0))
        return err_set(e, VF_ERR_INVALID, "vtm: tile %d,%d was not measured with this plan",
                       tile->tx, tile->ty);
    size_t vbytes = tile->volume_bytes;
    if (rect) { /* vtm_voxelize_rect: a dense sub-rectangle on the tile's z range */
        if (tile->sparse || rect[0] < 0 || rect[1] < 0 || rect[2] < 1 || rect[3] < 1 ||
            rect[0] + rect[2] > t.nx || rect[1] + rect[3] > t.ny)
            return err_set(e, VF_ERR_INVALID, "vtm: tile %d,%d: no dense rectangle %d,%d %dx%d",
                           tile->tx, tile->ty, rect[0], rect[1], rect[2], rect[3]);
        t.col0 += rect[0];
        t.j0 += rect[1];
        t.nx = rect[2];
        t.ny = rect[3];
        t.gw = t.nx + 2 * t.A;
        t.gh = t.ny + 2 * t.A;
        vbytes = volume_dense_bytes(t.nx, t.ny, tile->nz);
    }
    t.z0 = tile->z0;
    t.nz = tile->nz;
    uint32_t width = width_of(workers);
    int thin = tile->sparse != 0;
    size_t scratch = fill_scratch_bytes(t.nx, t.ny, t.R, t.nz, thin, width);
    if (vbytes + scratch > arena_free_bytes(a))
        return err_set(e, VF_ERR_NOMEM,
                       "vtm: tile %d,%d needs %zu bytes (%dx%dx%d voxels), arena %s has %zu free",
                       tile->tx, tile->ty, vbytes + scratch, t.nx, t.ny, t.nz, a->name,
                       arena_free_bytes(a));
    arena_mark m0 = arena_get_mark(a);
    vf_status s = thin ? volume_create_sparse(a, t.nx, t.ny, t.nz, tile->stored, out, e)
                       : volume_create_dense_uninit(a, t.nx, t.ny, t.nz, out, e);
    if (s != VF_OK)
        return s;
    arena_mark m1 = arena_get_mark(a);
    t.v = out;
    int nw = 2 * t.R + 1, ok = 1, dense_hard = t.R == 0 && !thin;
    if (dense_hard) {
        t.wring = arena_push_array(a, (size_t)width * 3 * (size_t)ring_stride(t.gw),
                                   sizeof(double), 64);
        ok = t.wring != NULL;
    } else {
        t.grid = arena_push(a, (size_t)t.gw * (size_t)t.gh * sizeof(double), 64);
        ok = t.grid != NULL;
    }
    if (t.R || thin) {
        t.wrows = arena_push_array(a, (size_t)width * 3 * (size_t)t.gw, sizeof(int), 64);
        t.wcols = arena_push_array(a, (size_t)width * 3 * (size_t)t.nx, sizeof(int), 64);
        ok = ok && t.wrows && t.wcols;
    }
    if (t.R) {
        t.wband = arena_push_array(a, (size_t)width * 2 * (size_t)(t.nz + t.pw + 2),
                                   sizeof(double), 64);
        t.wprof = arena_push_array(a, (size_t)width * (size_t)nw * (size_t)t.gw,
                                   (size_t)t.pw * sizeof(double), 64);
        t.wplo = arena_push_array(a, (size_t)width * (size_t)nw * (size_t)t.gw, sizeof(int), 64);
        ok = ok && t.wband && t.wprof && t.wplo;
    }
    if (!ok) {
        s = err_set(e, VF_ERR_NOMEM, "vtm: tile %d,%d scratch: %s", tile->tx, tile->ty, a->error);
        arena_rewind(a, m0);
        memset(out, 0, sizeof *out);
        return s;
    }
    /* P at the integer knots: P(m) = sum of g(w) over w >= 1 - m */
    for (int m = -t.R - 1; m <= t.R + 1; m++) {
        double p = 0;
        for (int w = -t.R; w <= t.R; w++)
            p += (m + w >= 1) ? pl->g[w + t.R] : 0;
        t.pk[m + t.R + 1] = p;
    }
    for (int v = 0; v < nw; v++)
        for (int u = 0; u < nw; u++)
            t.wt[v * nw + u] = pl->g[u] * pl->g[v];
    vtm_colour_init(&t);
    if (!dense_hard)
        run(workers, grid_job, &t, (uint32_t)t.gh);
    if (thin) {
        run(workers, sheet_job, &t, (uint32_t)t.ny);
        size_t off = 0, cols = (size_t)t.nx * (size_t)t.ny;
        for (size_t c = 0; c < cols; c++) {
            out->col_off[c] = (uint32_t)off;
            off += out->col_n[c];
        }
        if (off != tile->stored) {
            s = err_set(e, VF_ERR_INVALID, "vtm: tile %d,%d: %zu voxels, measured %zu", tile->tx,
                        tile->ty, off, tile->stored);
            arena_rewind(a, m0);
            memset(out, 0, sizeof *out);
            return s;
        }
    }
    if (fill) {
        int band = t.R ? FILL_BAND : dense_hard ? DENSE_BAND : 1;
        uint32_t jobs = (uint32_t)((t.ny + band - 1) / band);
        run(workers, vtm_fill_job, &t, jobs);
        build_pyramid(out, workers);
    }
    arena_rewind(a, m1);
    out->origin[0] = rect ? t.col0 * pl->sx : tile->origin[0];
    out->origin[1] = rect ? t.j0 * pl->sy : tile->origin[1];
    out->origin[2] = tile->origin[2];
    out->spacing[0] = (float)pl->sx;
    out->spacing[1] = (float)pl->sy;
    out->spacing[2] = (float)pl->dz;
    return VF_OK;
}

vf_status vtm_voxelize_tile(const vtm_plan *pl, const vtm_tile *tile, arena *a, pool *workers,
                            volume *out, vf_err *e)
{
    return voxelize_tile(pl, tile, a, workers, 1, NULL, out, e);
}

vf_status vtm_voxelize_rect(const vtm_plan *pl, const vtm_tile *tile, int i0, int j0, int nx,
                            int ny, arena *a, pool *workers, volume *out, vf_err *e)
{
    const int rect[4] = {i0, j0, nx, ny};
    return voxelize_tile(pl, tile, a, workers, 1, rect, out, e);
}

void vtm_hv_row(const vtm_plan *pl, int J, int I0, int n, double *row)
{
    tile_ctx t;
    memset(&t, 0, sizeof t);
    t.pl = pl;
    t.dz = divisor_of(pl->dz);
    J = clampi(J, 0, pl->h - 1);
    const float *src = level_row(pl, J);
    /* posts beyond the terrain's edge repeat the edge post (vtm_grid_row's rule) */
    int g0 = I0 < 0 ? -I0 : 0, g1 = pl->w - I0 < n ? pl->w - I0 : n;
    if (g1 <= g0) { /* the whole span beyond one edge */
        double h;
        grid_span(&t, src, I0 < 0 ? 0 : pl->w - 1, J, 1, &h);
        for (int k = 0; k < n; k++)
            row[k] = h;
        return;
    }
    grid_span(&t, src, I0 + g0, J, g1 - g0, row + g0);
    for (int k = 0; k < g0; k++)
        row[k] = row[g0];
    for (int k = g1; k < n; k++)
        row[k] = row[g1 - 1];
}

vf_status vtm_layout_tile(const vtm_plan *pl, const vtm_tile *tile, arena *a, pool *workers,
                          volume *out, vf_err *e)
{
    return voxelize_tile(pl, tile, a, workers, 0, NULL, out, e);
}

vf_status vtm_voxelize(const vtm_plan *pl, arena *a, pool *workers, vtm_result *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    arena_mark m = arena_get_mark(a);
    int count = pl->tiles_x * pl->tiles_y;
    vtm_tile *tiles = arena_push_array(a, (size_t)count, sizeof *tiles, 64);
    volume *vols = arena_push_array(a, (size_t)count, sizeof *vols, 64);
    if (!tiles || !vols) {
        vf_status s = err_set(e, VF_ERR_NOMEM, "vtm: %d tiles: %s", count, a->error);
        arena_rewind(a, m);
        return s;
    }
    for (int ty = 0; ty < pl->tiles_y; ty++)
        for (int tx = 0; tx < pl->tiles_x; tx++) {
            int n = ty * pl->tiles_x + tx;
            vf_status s = vtm_tile_measure(pl, tx, ty, a, workers, &tiles[n], e);
            if (s == VF_OK)
                s = vtm_voxelize_tile(pl, &tiles[n], a, workers, &vols[n], e);
            if (s != VF_OK) {
                arena_rewind(a, m);
                return s;
            }
        }
    out->count = count;
    out->tiles = tiles;
    out->vols = vols;
    out->bytes = arena_get_mark(a) - m;
    return VF_OK;
}
