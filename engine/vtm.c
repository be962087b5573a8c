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
#include "vtm.h"

#include <math.h>
#include <string.h>

/* SIMD: SSE2 (baseline on x86-64) and AVX2 (picked at run time) paths do the
 * same IEEE operations in the same order as the portable code, so every path
 * writes the same bits. VTM_NO_SIMD / VTM_NO_AVX2 force the others (tests). */
#if defined(__SSE2__) && !defined(VTM_NO_SIMD)
#define VTM_SSE2 1
#include <emmintrin.h>
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(VTM_NO_AVX2)
#define VTM_AVX2 1
#include <immintrin.h>
#define VTM_AVX2_FN __attribute__((target("avx2")))
#endif
#endif

/* metres per arc second on the mean-radius sphere (6371008.8 m): 2 pi r / 1296000 */
#define VTM_M_PER_ARCSEC (2.0 * M_PI * 6371008.8 / 1296000.0)

/* ------------------------------------------------------------------------ */
/* plan */

static int clampi(int v, int lo, int hi)
{
    return v < lo ? lo : v > hi ? hi : v;
}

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
    plan->dz = p->zscale > 0 ? p->zscale : (plan->sx < plan->sy ? plan->sx : plan->sy);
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

/* Exact floor and ceil for |x| < 2^31 (heights stay below 2^29 voxels, checked
 * in vtm_plan_init). The libm calls cost more than the rest of a column. */
static inline int ifloor(double x)
{
    int i = (int)x;
    return i > x ? i - 1 : i;
}
static inline int iceil(double x)
{
    int i = (int)x;
    return i < x ? i + 1 : i;
}

/* x / d with d fixed. A power of two divides exactly as a multiply by its
 * reciprocal (both round the same real number), so that case skips the
 * divider; any other d divides. Results are identical either way. */
typedef struct divisor {
    double d, inv;
    int pow2;
} divisor;

static divisor divisor_of(double d)
{
    int ex;
    divisor q = {d, 1.0 / d, 0};
    q.pow2 = isfinite(d) && d > 0 && frexp(d, &ex) == 0.5 && isfinite(q.inv) && q.inv != 0;
    return q;
}

static inline double div_by(double x, const divisor *q)
{
    return q->pow2 ? x * q->inv : x / q->d;
}

typedef struct row_stat {
    int lo_min, hi_max;
    long long edge_n;
    long long edge_hi_sum;
    long long inner_sum;
} row_stat;

/* Dense measure: raw level heights of one level row over the apron windows. */
typedef struct hstat {
    double mn1;    /* min over the tile dilated by R + 1 posts */
    double mn, mx; /* min, max over the tile dilated by R posts (+-inf outside) */
} hstat;

#define FILL_BAND 8   /* splat: tile rows per fill job (profile rows are reused) */
#define DENSE_BAND 16 /* dense hard fill: tile rows per fill job (hv rows are reused) */

/* doubles per ring row: gw and a padding the SIMD pairs may read, 64-byte rows */
static int ring_stride(int gw)
{
    return (gw + 8 + 7) & ~7;
}

/* Everything the jobs of one tile share. Read-only during a phase except the
 * rows/columns each job owns. */
typedef struct tile_ctx {
    const vtm_plan *pl;
    int col0, j0, nx, ny, A, gw, gh, R;
    int z0, nz;
    int pw;          /* splat: profile doubles per post, 2R + 2 */
    double *grid;    /* gw * gh, hv in voxel units; row gy = level row j0 - A + gy */
    int *wrows;      /* per worker: 3 * gw ints (vertical window passes) */
    int *wcols;      /* per worker: 3 * nx ints (lo, blo, bhi of one tile row) */
    double *wband;   /* per worker: 2 * (nz + pw + 2) doubles (splat accumulators) */
    double *wprof;   /* per worker: (2R + 1) grid rows * gw * pw doubles (profile ring) */
    int *wplo;       /* per worker: (2R + 1) * gw: global k of each profile's entry 0 */
    double *wring;   /* dense hard fill, per worker: 3 hv rows of ring_stride(gw) */
    row_stat *stats; /* thin measure: one per tile row */
    hstat *hst;      /* dense measure: one per level row of the dilated tile */
    int hJ0, hJR0, hJR1, hI[4]; /* dense measure: row and column ranges */
    volume *v;
    divisor dz, dx2, dy2, vscale, hrange, seg[4]; /* colour and grid divisors */
    double rt[4][8]; /* ramp segment s: stop, width, colour at the stop, colour change */
    double rq[8][4]; /* rt transposed: quantity q of segments 0..3 */
    int avx2;        /* the CPU runs the AVX2 paths */
    double pk[2 * VTM_MAX_RADIUS + 3];            /* P at integer knots m = -R-1 .. R+1 */
    double wt[(2 * VTM_MAX_RADIUS + 1) * (2 * VTM_MAX_RADIUS + 1)]; /* g(u) g(v) */
} tile_ctx;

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
static void grid_row(const tile_ctx *t, int gy, double *row)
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
    grid_row(t, (int)gy, t->grid + (size_t)gy * (size_t)t->gw);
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

#ifdef VTM_AVX2
/* The R = 0 window passes of row_ranges, 4 posts at a time: floor is exact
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

/* Column ranges of tile row j, global voxel indices: lo[i] (thin floor, not
 * yet edge-adjusted), blo[i], bhi[i]. Separable window min/max. */
static void row_ranges(const tile_ctx *t, int j, uint32_t worker, int **lo_out, int **blo_out,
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
        for (int gx = 0; gx < gw; gx++) {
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
        for (int i = 0; i < t->nx; i++) {
            /* window of column i: grid columns i .. i + 2R + 2 */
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
    row_ranges(t, (int)j, worker, &lo, &blo, &bhi);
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

/* ------------------------------------------------------------------------ */
/* colour */

static unsigned q8(double v)
{
    v = v < 0 ? 0 : v > 255 ? 255 : v;
    return (unsigned)(v + 0.5);
}

static const double ramp_stops[][4] = {{0.00, 46, 94, 52},
                                       {0.30, 104, 140, 66},
                                       {0.55, 150, 126, 84},
                                       {0.80, 140, 134, 128},
                                       {1.00, 248, 248, 250}};

static uint32_t ramp(const tile_ctx *t, double h, double shade)
{
    const vtm_plan *pl = t->pl;
    double tt = pl->hmax > pl->hmin ? div_by(h - pl->hmin, &t->hrange) : 0.3;
    tt = tt < 0 ? 0 : tt > 1 ? 1 : tt;
    /* the stops ascend: the segment is the number of inner stops below tt */
    int s = (tt > ramp_stops[1][0]) + (tt > ramp_stops[2][0]) + (tt > ramp_stops[3][0]);
    const double *a = ramp_stops[s], *b = ramp_stops[s + 1];
    double u = div_by(tt - a[0], &t->seg[s]);
    unsigned rgb[3];
    /* stops within 46..250, u in [0, 1], shade in [0.55, 1]: already inside
     * q8's clamp, so only its rounding is applied */
    for (int ch = 0; ch < 3; ch++)
        rgb[ch] = (unsigned)((a[ch + 1] + u * (b[ch + 1] - a[ch + 1])) * shade + 0.5);
    return vox_pack(rgb[0], rgb[1], rgb[2], 0);
}

static void colour_init(tile_ctx *t)
{
    const vtm_plan *pl = t->pl;
    t->dx2 = divisor_of(2 * pl->sx);
    t->dy2 = divisor_of(2 * pl->sy);
    t->vscale = divisor_of(pl->vscale);
    t->hrange = divisor_of(pl->hmax - pl->hmin);
    for (int s = 0; s < 4; s++) {
        t->seg[s] = divisor_of(ramp_stops[s + 1][0] - ramp_stops[s][0]);
        t->rt[s][0] = ramp_stops[s][0];
        t->rt[s][1] = ramp_stops[s + 1][0] - ramp_stops[s][0];
        for (int ch = 0; ch < 3; ch++) {
            t->rt[s][2 + ch] = ramp_stops[s][ch + 1];
            t->rt[s][5 + ch] = ramp_stops[s + 1][ch + 1] - ramp_stops[s][ch + 1];
        }
        for (int q = 0; q < 8; q++)
            t->rq[q][s] = t->rt[s][q];
    }
}

#ifdef VTM_SSE2
static inline __m128d div_by2(__m128d x, const divisor *q)
{
    return q->pow2 ? _mm_mul_pd(x, _mm_set1_pd(q->inv)) : _mm_div_pd(x, _mm_set1_pd(q->d));
}

/* ramp() of grid posts p[0] and p[1] with their slopes, two at a time: the
 * same IEEE operations in the same order, so the same bits. */
static void ramp_pair(const tile_ctx *t, const double *p, const double *pn, const double *ps,
                      uint32_t *out)
{
    const vtm_plan *pl = t->pl;
    __m128d dz = _mm_set1_pd(pl->dz);
    __m128d dzdx =
        div_by2(_mm_mul_pd(_mm_sub_pd(_mm_loadu_pd(p + 1), _mm_loadu_pd(p - 1)), dz), &t->dx2);
    __m128d dzdy =
        div_by2(_mm_mul_pd(_mm_sub_pd(_mm_loadu_pd(pn), _mm_loadu_pd(ps)), dz), &t->dy2);
    __m128d q = _mm_add_pd(_mm_add_pd(_mm_set1_pd(1.0), _mm_mul_pd(dzdx, dzdx)),
                           _mm_mul_pd(dzdy, dzdy));
    __m128d shade = _mm_add_pd(_mm_set1_pd(0.55), _mm_div_pd(_mm_set1_pd(0.45), _mm_sqrt_pd(q)));
    __m128d tt = _mm_set1_pd(0.3);
    if (pl->hmax > pl->hmin) {
        __m128d h = div_by2(_mm_loadu_pd(p), &t->vscale);
        tt = div_by2(_mm_sub_pd(h, _mm_set1_pd(pl->hmin)), &t->hrange);
        tt = _mm_andnot_pd(_mm_cmplt_pd(tt, _mm_setzero_pd()), tt); /* < 0: +0 */
        __m128d gt = _mm_cmpgt_pd(tt, _mm_set1_pd(1.0));
        tt = _mm_or_pd(_mm_and_pd(gt, _mm_set1_pd(1.0)), _mm_andnot_pd(gt, tt));
    }
    int m1 = _mm_movemask_pd(_mm_cmpgt_pd(tt, _mm_set1_pd(ramp_stops[1][0])));
    int m2 = _mm_movemask_pd(_mm_cmpgt_pd(tt, _mm_set1_pd(ramp_stops[2][0])));
    int m3 = _mm_movemask_pd(_mm_cmpgt_pd(tt, _mm_set1_pd(ramp_stops[3][0])));
    const double *r0 = t->rt[(m1 & 1) + (m2 & 1) + (m3 & 1)];
    const double *r1 = t->rt[(m1 >> 1) + (m2 >> 1) + (m3 >> 1)];
    /* a power-of-two width divides exactly like div_by's multiply */
    __m128d u = _mm_div_pd(_mm_sub_pd(tt, _mm_set_pd(r1[0], r0[0])), _mm_set_pd(r1[1], r0[1]));
    __m128i c[3];
    for (int ch = 0; ch < 3; ch++) {
        __m128d a = _mm_set_pd(r1[2 + ch], r0[2 + ch]), d = _mm_set_pd(r1[5 + ch], r0[5 + ch]);
        __m128d v = _mm_mul_pd(_mm_add_pd(a, _mm_mul_pd(u, d)), shade);
        c[ch] = _mm_cvttpd_epi32(_mm_add_pd(v, _mm_set1_pd(0.5)));
    }
    __m128i rgb = _mm_or_si128(c[0], _mm_or_si128(_mm_slli_epi32(c[1], 8), _mm_slli_epi32(c[2], 16)));
    _mm_storel_epi64((__m128i *)(void *)out, rgb);
}
#endif

#ifdef VTM_AVX2
VTM_AVX2_FN static inline __m256d div_by4(__m256d x, const divisor *q)
{
    return q->pow2 ? _mm256_mul_pd(x, _mm256_set1_pd(q->inv))
                   : _mm256_div_pd(x, _mm256_set1_pd(q->d));
}

/* ramp_pair for four posts p[0 .. 3]. The segment's constants are picked
 * per lane by a 32-bit permute of the 4-entry tables (bits move, no math). */
VTM_AVX2_FN static inline void ramp_quad(const tile_ctx *t, const double *p, const double *pn,
                                         const double *ps, uint32_t *out)
{
    const vtm_plan *pl = t->pl;
    __m256d dz = _mm256_set1_pd(pl->dz), one = _mm256_set1_pd(1.0);
    __m256d dzdx = div_by4(
        _mm256_mul_pd(_mm256_sub_pd(_mm256_loadu_pd(p + 1), _mm256_loadu_pd(p - 1)), dz), &t->dx2);
    __m256d dzdy = div_by4(
        _mm256_mul_pd(_mm256_sub_pd(_mm256_loadu_pd(pn), _mm256_loadu_pd(ps)), dz),
        &t->dy2);
    __m256d q = _mm256_add_pd(_mm256_add_pd(one, _mm256_mul_pd(dzdx, dzdx)),
                              _mm256_mul_pd(dzdy, dzdy));
    __m256d shade = _mm256_add_pd(_mm256_set1_pd(0.55),
                                  _mm256_div_pd(_mm256_set1_pd(0.45), _mm256_sqrt_pd(q)));
    __m256d tt = _mm256_set1_pd(0.3);
    if (pl->hmax > pl->hmin) {
        __m256d h = div_by4(_mm256_loadu_pd(p), &t->vscale);
        tt = div_by4(_mm256_sub_pd(h, _mm256_set1_pd(pl->hmin)), &t->hrange);
        tt = _mm256_andnot_pd(_mm256_cmp_pd(tt, _mm256_setzero_pd(), _CMP_LT_OQ), tt);
        __m256d gt = _mm256_cmp_pd(tt, one, _CMP_GT_OQ);
        tt = _mm256_or_pd(_mm256_and_pd(gt, one), _mm256_andnot_pd(gt, tt));
    }
    /* segment s = number of inner stops below tt; masks are -1 per lane */
    __m256i s = _mm256_setzero_si256();
    for (int k = 1; k <= 3; k++)
        s = _mm256_sub_epi64(s, _mm256_castpd_si256(_mm256_cmp_pd(
                                    tt, _mm256_set1_pd(ramp_stops[k][0]), _CMP_GT_OQ)));
    __m256i s2 = _mm256_add_epi64(s, s); /* 32-bit words 2s, 2s + 1 of double s */
    __m256i idx = _mm256_or_si256(s2, _mm256_slli_epi64(_mm256_add_epi64(s2, _mm256_set1_epi64x(1)), 32));
    __m256d pick[8];
    for (int k = 0; k < 8; k++)
        pick[k] = _mm256_castps_pd(
            _mm256_permutevar8x32_ps(_mm256_castpd_ps(_mm256_loadu_pd(t->rq[k])), idx));
    __m256d u = _mm256_div_pd(_mm256_sub_pd(tt, pick[0]), pick[1]);
    __m128i c[3];
    for (int ch = 0; ch < 3; ch++) {
        __m256d v = _mm256_mul_pd(_mm256_add_pd(pick[2 + ch], _mm256_mul_pd(u, pick[5 + ch])), shade);
        c[ch] = _mm256_cvttpd_epi32(_mm256_add_pd(v, _mm256_set1_pd(0.5)));
    }
    __m128i rgb = _mm_or_si128(c[0], _mm_or_si128(_mm_slli_epi32(c[1], 8), _mm_slli_epi32(c[2], 16)));
    _mm_storeu_si128((__m128i *)(void *)out, rgb);
}
#endif

/* Colour raster pixel of source post column c (x) and row-from-south rs (y). */
static inline int color_x(const raster *col, const raster *el, int c)
{
    if (col->width == el->width)
        return c; /* (c + 0.5) * w / w is exact */
    return clampi((int)(((double)c + 0.5) * col->width / el->width), 0, col->width - 1);
}
static inline int color_y(const raster *col, const raster *el, int rs)
{
    int row = el->height - 1 - rs;
    if (col->height == el->height)
        return row;
    return clampi((int)(((double)row + 0.5) * col->height / el->height), 0, col->height - 1);
}

/* hv rows of tile row j: centre, north and south, each at tile column 0
 * (apron to the west). The centre row is readable to tile column nx + 1,
 * north and south to nx (the SIMD pairs read one lane past the tile). */
typedef struct rows3 {
    const double *c, *n, *s;
} rows3;

static rows3 grid_rows(const tile_ctx *t, int j)
{
    const double *c = t->grid + (size_t)(j + t->A) * (size_t)t->gw + (size_t)t->A;
    return (rows3){c, c + t->gw, c - t->gw};
}

/* Colours of columns i0 .. i0 + n - 1 of tile row j (alpha 0). */
static void row_colours(const tile_ctx *t, int i0, int j, int n, rows3 g, uint32_t *out)
{
    const vtm_plan *pl = t->pl;
    if (!pl->color) {
        /* height/slope ramp: brightness follows the exaggerated surface normal */
#ifdef VTM_SSE2
        /* pairs; an odd n computes one extra lane from posts the rows hold
         * past the tile (apron and padding), into out[n] (out has 8) */
        for (int l = 0; l < n; l += 2)
            ramp_pair(t, g.c + i0 + l, g.n + i0 + l, g.s + i0 + l, out + l);
        return;
#endif
        for (int l = i0; l < i0 + n; l++) {
            const double *p = g.c + l;
            double dzdx = div_by((p[1] - p[-1]) * pl->dz, &t->dx2);
            double dzdy = div_by((g.n[l] - g.s[l]) * pl->dz, &t->dy2);
            double shade = 0.55 + 0.45 / sqrt(1 + dzdx * dzdx + dzdy * dzdy);
            out[l - i0] = ramp(t, div_by(p[0], &t->vscale), shade);
        }
        return;
    }
    const raster *el = pl->elev, *col = pl->color;
    double scale = col->type == VF_TYPE_U16 ? 1.0 / 257.0 : 1.0;
    int f = pl->f, J = t->j0 + j, cc = col->channels >= 3;
    size_t cs = (size_t)col->channels;
    int r0 = J * f, r1 = r0 + 1;
    if (pl->p.lod_filter != VTM_LOD_DECIMATE)
        r1 = r0 + f < el->height ? r0 + f : el->height;
    for (int l = 0; l < n; l++) {
        int c0 = (t->col0 + i0 + l) * f, c1 = c0 + 1;
        if (pl->p.lod_filter != VTM_LOD_DECIMATE)
            c1 = c0 + f < el->width ? c0 + f : el->width;
        double rgb[3] = {0, 0, 0};
        for (int rs = r0; rs < r1; rs++) {
            const float *crow = col->data + (size_t)color_y(col, el, rs) * (size_t)col->width * cs;
            for (int c = c0; c < c1; c++) {
                const float *px = crow + (size_t)color_x(col, el, c) * cs;
                for (int ch = 0; ch < 3; ch++) {
                    double v = px[cc ? ch : 0];
                    rgb[ch] += v == v ? v * scale : 0.0;
                }
            }
        }
        double m = (double)(r1 - r0) * (c1 - c0);
        out[l] = vox_pack(q8(rgb[0] / m), q8(rgb[1] / m), q8(rgb[2] / m), 0);
    }
}

/* ------------------------------------------------------------------------ */
/* fill */

/* Writes val to dst[0 .. n) in 16-byte stores; may write up to 3 voxels past
 * n (the caller overwrites them or keeps them inside its own row). */
static inline void run4(uint32_t *dst, int n, uint32_t val)
{
    uint32_t pat[4] = {val, val, val, val};
    for (int k = 0; k < n; k += 4)
        memcpy(dst + k, pat, sizeof pat);
}

/* Hard fill of local k in [k0, k1): solid below b, empty from b; may write
 * up to 3 voxels past k1, like run4. */
static inline void column_hard4(uint32_t *col, int k0, int k1, int b, uint32_t solid)
{
#ifdef VTM_SSE2
    __m128i vs = _mm_set1_epi32((int)solid), vb = _mm_set1_epi32(b), four = _mm_set1_epi32(4);
    __m128i k = _mm_setr_epi32(k0, k0 + 1, k0 + 2, k0 + 3);
    for (int kk = k0; kk < k1; kk += 4) {
        _mm_storeu_si128((__m128i *)(void *)(col + kk), _mm_and_si128(_mm_cmplt_epi32(k, vb), vs));
        k = _mm_add_epi32(k, four);
    }
#else
    run4(col + k0, b - k0, solid);
    run4(col + b, k1 - b, 0);
#endif
}

static inline void run1(uint32_t *dst, int n, uint32_t val)
{
    for (int k = 0; k < n; k++)
        dst[k] = val;
}

/* Column storage of tile column cidx: voxels indexed by local k, [k0, k1). */
static inline uint32_t *column_of(const tile_ctx *t, size_t cidx, int *k0, int *k1)
{
    const volume *v = t->v;
    if (v->sparse) {
        *k0 = v->col_lo[cidx];
        *k1 = *k0 + v->col_n[cidx];
        return v->vox + v->col_off[cidx] - *k0;
    }
    *k0 = 0;
    *k1 = t->nz;
    return v->vox + cidx * (size_t)t->nz;
}

/* End of row j's storage: over-writes past a column must stay below it. */
static inline const uint32_t *row_end(const tile_ctx *t, int j)
{
    const volume *v = t->v;
    size_t last = (size_t)j * (size_t)t->nx + (size_t)t->nx - 1;
    if (v->sparse)
        return v->vox + v->col_off[last] + v->col_n[last];
    return v->vox + (last + 1) * (size_t)t->nz;
}

/* Profiles of grid row gy into its ring slot: per post the vertical splat
 * P(hv - k) at k = lo .. lo + pw - 1 (zero past hi), as the band sum uses it. */
static void profile_row(const tile_ctx *t, int gy, uint32_t worker)
{
    int R = t->R, pw = t->pw, gw = t->gw, slot = gy % (2 * R + 1);
    double *prof = t->wprof + ((size_t)worker * (size_t)(2 * R + 1) + (size_t)slot) *
                                  (size_t)gw * (size_t)pw;
    int *plo = t->wplo + ((size_t)worker * (size_t)(2 * R + 1) + (size_t)slot) * (size_t)gw;
    const double *grow = t->grid + (size_t)gy * (size_t)gw;
    for (int gx = 1; gx < gw - 1; gx++) {
        double hv = grow[gx];
        int fl = ifloor(hv);
        double fr = hv - fl;
        int cnt = iceil(hv) + R - (fl - R);
        double *p = prof + (size_t)gx * (size_t)pw;
        plo[gx] = fl - R;
        /* P(t) at t = fl - k + fr: knot m = fl - k = R - idx, table index m + R + 1 */
        for (int idx = 0; idx < cnt; idx++) {
            double p0 = t->pk[2 * R + 1 - idx], p1 = t->pk[2 * R + 2 - idx];
            p[idx] = p0 + fr * (p1 - p0);
        }
        for (int idx = cnt; idx < pw; idx++)
            p[idx] = 0;
    }
}

#if defined(__GNUC__) || defined(__clang__)
#define VTM_INLINE static inline __attribute__((always_inline))
#else
#define VTM_INLINE static inline
#endif

/* x[m], x[m + 1] += w * p[m], w * p[m + 1]; each rounds as x + (w * p). */
VTM_INLINE void axpy2(double *x, const double *p, double w, int m)
{
#ifdef VTM_SSE2
    _mm_storeu_pd(x + m, _mm_add_pd(_mm_loadu_pd(x + m), _mm_mul_pd(_mm_set1_pd(w),
                                                                       _mm_loadu_pd(p + m))));
#else
    double a = x[m] + w * p[m], b = x[m + 1] + w * p[m + 1];
    x[m] = a;
    x[m + 1] = b;
#endif
}

/* x[0 .. n) += w * p[0 .. n) for n = 2R + 2 >= 4 (unrolled when n is known). */
VTM_INLINE void axpy_pairs(double *x, const double *p, double w, int n)
{
    axpy2(x, p, w, 0);
    axpy2(x, p, w, 2);
    if (n > 4)
        axpy2(x, p, w, 4);
    if (n > 6)
        axpy2(x, p, w, 6);
    for (int m = 8; m < n; m += 2)
        axpy2(x, p, w, m);
}

/* The profile rows a tile row's splat reads: v = -R .. R at index v + R,
 * each pointing at grid column 1 (u = -R of tile column 0). */
typedef struct splat_rows {
    const double *p[2 * VTM_MAX_RADIUS + 1];
    const int *lo[2 * VTM_MAX_RADIUS + 1];
} splat_rows;

/* drop[k] and extra[k] of column i: the weighted profiles of its (2R+1)^2
 * neighbours, added in the order v, u (the order fixes the rounding).
 * Inlined with a constant R for the common radii. */
VTM_INLINE void splat_sum(const tile_ctx *t, const splat_rows *sr, int i, int blo, double *drop,
                          double *extra, int R)
{
    int pw = 2 * R + 2, nw = 2 * R + 1;
    for (int v = 0; v < nw; v++) {
        const double *prow = sr->p[v] + (size_t)i * (size_t)pw;
        const int *lrow = sr->lo[v] + i;
        const double *w = t->wt + (size_t)v * (size_t)nw;
        for (int u = 0; u < nw; u++) {
            int off = lrow[u] - blo;
            drop[off] += w[u];
            axpy_pairs(extra + off, prow + (size_t)u * (size_t)pw, w[u], pw); /* + 0 past the
                                                                   post's band: exact */
        }
    }
}

/* Splat densities of column (i, j), global k in [blo, bhi), written as voxels
 * into col (indexed by global k - z0). Returns 1 + the highest local k with
 * density > 0, or b0 when the band is empty throughout. */
static int splat_band(const tile_ctx *t, const splat_rows *sr, int i, int blo, int bhi,
                      uint32_t worker, uint32_t rgb, uint32_t *col)
{
    int R = t->R, n = bhi - blo, pw = t->pw;
    double *drop = t->wband + (size_t)worker * 2 * (size_t)(t->nz + pw + 2);
    double *extra = drop + t->nz + pw + 2;
    for (int k = 0; k < n + pw; k++)
        drop[k] = extra[k] = 0;
    switch (R) {
    case 1:
        splat_sum(t, sr, i, blo, drop, extra, 1);
        break;
    case 2:
        splat_sum(t, sr, i, blo, drop, extra, 2);
        break;
    case 3:
        splat_sum(t, sr, i, blo, drop, extra, 3);
        break;
    default:
        splat_sum(t, sr, i, blo, drop, extra, R);
        break;
    }
    int b0 = blo - t->z0, top = b0;
    double full = 1.0;
    for (int k = 0; k < n; k++) {
        full -= drop[k];
        unsigned q = q8(255.0 * (full + extra[k]));
        col[b0 + k] = q ? rgb | ((uint32_t)q << 24) : 0;
        top = q ? b0 + k + 1 : top;
    }
    return top;
}

/* Dense hard fill of tile row j, the common case: each column is solid below
 * H - z0 and empty above, written whole in 16-byte stores (two per step, so
 * up to 7 voxels past a column, kept inside the row). */
static void fill_row_dense_hard(const tile_ctx *t, int j, rows3 gr)
{
    int nx = t->nx, nz = t->nz, z0 = t->z0;
    const double *g = gr.c;
    uint32_t *col = t->v->vox + (size_t)j * (size_t)nx * (size_t)nz;
    uint16_t *top = t->v->top + (size_t)j * (size_t)nx;
    int nwide = nx - (7 + nz - 1) / nz; /* columns followed by >= 7 voxels of the row */
    uint32_t rgb[8];
    for (int i0 = 0; i0 < nx; i0 += 8) {
        int n = nx - i0 < 8 ? nx - i0 : 8;
        row_colours(t, i0, j, n, gr, rgb);
        for (int l = 0; l < n; l++, col += nz) {
            int i = i0 + l, b = ifloor(g[i] + 0.5) - z0;
            uint32_t solid = rgb[l] | 0xFF000000u;
            top[i] = (uint16_t)b;
#ifdef VTM_SSE2
            if (i < nwide) {
                __m128i vs = _mm_set1_epi32((int)solid), vb = _mm_set1_epi32(b);
                __m128i four = _mm_set1_epi32(4), k = _mm_setr_epi32(0, 1, 2, 3);
                for (int kk = 0; kk < nz; kk += 8) {
                    __m128i m0 = _mm_cmplt_epi32(k, vb);
                    k = _mm_add_epi32(k, four);
                    __m128i m1 = _mm_cmplt_epi32(k, vb);
                    k = _mm_add_epi32(k, four);
                    _mm_storeu_si128((__m128i *)(void *)(col + kk), _mm_and_si128(m0, vs));
                    _mm_storeu_si128((__m128i *)(void *)(col + kk + 4), _mm_and_si128(m1, vs));
                }
                continue;
            }
#endif
            if (i < nwide) {
                run4(col, b, solid);
                run4(col + b, nz - b, 0);
            } else {
                run1(col, b, solid);
                run1(col + b, nz - b, 0);
            }
        }
    }
}

#ifdef VTM_AVX2
/* Colours and local heights H - z0 of tile columns i0 .. i0 + 7 of row j
 * (fewer at the row's end). */
VTM_AVX2_FN static void dense_prep_avx2(const tile_ctx *t, int j, rows3 gr, int i0, int ramp,
                                        uint32_t *rgb, int *hb)
{
    const double *g = gr.c + i0;
    int n = t->nx - i0 < 8 ? t->nx - i0 : 8;
    if (n == 8) {
        if (ramp) {
            ramp_quad(t, g, gr.n + i0, gr.s + i0, rgb);
            ramp_quad(t, g + 4, gr.n + i0 + 4, gr.s + i0 + 4, rgb + 4);
        } else {
            row_colours(t, i0, j, n, gr, rgb);
        }
        /* ifloor(hv + 0.5): floor is exact, so is the conversion of an integer */
        __m256d half = _mm256_set1_pd(0.5);
        __m128i z0 = _mm_set1_epi32(t->z0);
        for (int q = 0; q < 8; q += 4) {
            __m256d h = _mm256_floor_pd(_mm256_add_pd(_mm256_loadu_pd(g + q), half));
            _mm_storeu_si128((__m128i *)(void *)(hb + q), _mm_sub_epi32(_mm256_cvttpd_epi32(h), z0));
        }
        return;
    }
    row_colours(t, i0, j, n, gr, rgb);
    for (int l = 0; l < n; l++)
        hb[l] = ifloor(g[l] + 0.5) - t->z0;
}

/* fill_row_dense_hard with four-post ramps and 32-byte stores (the ramp of
 * a colour raster and the last posts of a row go through row_colours). */
VTM_AVX2_FN static void fill_row_dense_hard_avx2(const tile_ctx *t, int j, rows3 gr)
{
    int nx = t->nx, nz = t->nz, ramp = !t->pl->color;
    uint32_t *col = t->v->vox + (size_t)j * (size_t)nx * (size_t)nz;
    uint16_t *top = t->v->top + (size_t)j * (size_t)nx;
    int nwide = nx - (7 + nz - 1) / nz; /* columns followed by >= 7 voxels of the row */
    int chunks = (nz + 7) / 8;
    __m256i kv[4]; /* local k of each lane of chunks 0 .. 3 */
    for (int c = 0; c < 4; c++)
        kv[c] = _mm256_setr_epi32(8 * c, 8 * c + 1, 8 * c + 2, 8 * c + 3, 8 * c + 4, 8 * c + 5,
                                  8 * c + 6, 8 * c + 7);
    /* software pipeline: the colours and heights of the next 8 columns are
     * computed before the current 8 are stored, so the ramp's divider latency
     * overlaps the stores instead of waiting behind them */
    uint32_t rgb[2][8];
    int hb[2][8];
    dense_prep_avx2(t, j, gr, 0, ramp, rgb[0], hb[0]);
    for (int i0 = 0, c = 0; i0 < nx; i0 += 8, c ^= 1) {
        int n = nx - i0 < 8 ? nx - i0 : 8;
        if (i0 + 8 < nx)
            dense_prep_avx2(t, j, gr, i0 + 8, ramp, rgb[c ^ 1], hb[c ^ 1]);
        for (int l = 0; l < n; l++, col += nz) {
            int i = i0 + l, b = hb[c][l];
            uint32_t solid = rgb[c][l] | 0xFF000000u;
            top[i] = (uint16_t)b;
            if (i < nwide) {
                __m256i vs = _mm256_set1_epi32((int)solid), vb = _mm256_set1_epi32(b);
#define VTM_CHUNK(c)                                                                               \
    _mm256_storeu_si256((__m256i *)(void *)(col + 8 * (c)),                                        \
                        _mm256_and_si256(_mm256_cmpgt_epi32(vb, kv[c]), vs))
                switch (chunks) { /* each voxel once; the last chunk may run past nz */
                case 4:
                    VTM_CHUNK(3);
                    /* fall through */
                case 3:
                    VTM_CHUNK(2);
                    /* fall through */
                case 2:
                    VTM_CHUNK(1);
                    /* fall through */
                case 1:
                    VTM_CHUNK(0);
                    break;
                default: {
                    __m256i k = kv[0];
                    for (int kk = 0; kk < nz; kk += 8) {
                        _mm256_storeu_si256((__m256i *)(void *)(col + kk),
                                            _mm256_and_si256(_mm256_cmpgt_epi32(vb, k), vs));
                        k = _mm256_add_epi32(k, kv[1]); /* kv[1] - kv[0] = 8 */
                        k = _mm256_sub_epi32(k, kv[0]);
                    }
                }
                }
#undef VTM_CHUNK
            } else {
                run1(col, b, solid);
                run1(col + b, nz - b, 0);
            }
        }
    }
}

/* Thin sheet, hard fill: column c holds local k in [col_lo, col_lo + col_n),
 * solid below H - z0; one or two 32-byte stores per column (up to 7 voxels
 * past it, kept inside the row), the colours as in the dense row. */
VTM_AVX2_FN static void fill_row_thin_hard_avx2(const tile_ctx *t, int j)
{
    const volume *v = t->v;
    int nx = t->nx, ramp = !t->pl->color;
    rows3 gr = grid_rows(t, j);
    const uint32_t *end = row_end(t, j);
    size_t cbase = (size_t)j * (size_t)nx;
    __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7), eight = _mm256_set1_epi32(8);
    uint32_t rgb[2][8];
    int hb[2][8];
    dense_prep_avx2(t, j, gr, 0, ramp, rgb[0], hb[0]);
    for (int i0 = 0, c = 0; i0 < nx; i0 += 8, c ^= 1) {
        int n = nx - i0 < 8 ? nx - i0 : 8;
        if (i0 + 8 < nx)
            dense_prep_avx2(t, j, gr, i0 + 8, ramp, rgb[c ^ 1], hb[c ^ 1]);
        for (int l = 0; l < n; l++) {
            size_t cidx = cbase + (size_t)(i0 + l);
            int b = hb[c][l], k0 = v->col_lo[cidx], k1 = k0 + v->col_n[cidx];
            uint32_t *col = v->vox + v->col_off[cidx] - k0, solid = rgb[c][l] | 0xFF000000u;
            v->top[cidx] = (uint16_t)b;
            if (col + k1 + 7 <= end) {
                __m256i vs = _mm256_set1_epi32((int)solid), vb = _mm256_set1_epi32(b);
                __m256i k = _mm256_add_epi32(_mm256_set1_epi32(k0), lane);
                for (int kk = k0; kk < k1; kk += 8) {
                    _mm256_storeu_si256((__m256i *)(void *)(col + kk),
                                        _mm256_and_si256(_mm256_cmpgt_epi32(vb, k), vs));
                    k = _mm256_add_epi32(k, eight);
                }
            } else {
                run1(col + k0, b - k0, solid);
                run1(col + b, k1 - b, 0);
            }
        }
    }
}
#endif

/* One tile row: columns bottom to top, solid, band, empty. */
static void fill_row(const tile_ctx *t, int j, uint32_t worker)
{
    volume *v = t->v;
    int z0 = t->z0, nx = t->nx, R = t->R;
    int *lo = NULL, *blo = NULL, *bhi = NULL;
    splat_rows sr;
    if (R) {
        row_ranges(t, j, worker, &lo, &blo, &bhi);
        int nw = 2 * R + 1, gw = t->gw, pw = t->pw;
        const double *ring = t->wprof + (size_t)worker * (size_t)nw * (size_t)gw * (size_t)pw;
        const int *lring = t->wplo + (size_t)worker * (size_t)nw * (size_t)gw;
        for (int r = 0; r < nw; r++) {
            int slot = (j + t->A - R + r) % nw; /* grid row j + A + (r - R) */
            sr.p[r] = ring + ((size_t)slot * (size_t)gw + 1) * (size_t)pw;
            sr.lo[r] = lring + (size_t)slot * (size_t)gw + 1;
        }
    }
    rows3 gr = grid_rows(t, j);
    const double *g = gr.c;
    const uint32_t *end = row_end(t, j);
    size_t cbase = (size_t)j * (size_t)nx;
    uint32_t rgb[8];
    for (int i0 = 0; i0 < nx; i0 += 8) {
        int n = nx - i0 < 8 ? nx - i0 : 8;
        row_colours(t, i0, j, n, gr, rgb);
        for (int l = 0; l < n; l++) {
            int i = i0 + l, k0, k1;
            size_t cidx = cbase + (size_t)i;
            uint32_t *col = column_of(t, cidx, &k0, &k1);
            uint32_t solid = rgb[l] | 0xFF000000u;
            /* local band [b0, b1); hard fill: empty, b0 = H - z0 */
            int b0 = R ? blo[i] - z0 : ifloor(g[i] + 0.5) - z0;
            int b1 = R ? bhi[i] - z0 : b0;
            int wide = col + k1 + 3 <= end; /* 3 voxels of slack before the row ends */
            if (wide && !R) {
                column_hard4(col, k0, k1, b0, solid);
                v->top[cidx] = (uint16_t)b0;
                continue;
            }
            if (wide)
                run4(col + k0, b0 - k0, solid);
            else
                run1(col + k0, b0 - k0, solid);
            int top = b0;
            if (b1 > b0)
                top = splat_band(t, &sr, i, blo[i], bhi[i], worker, rgb[l], col);
            if (wide)
                run4(col + b1, k1 - b1, 0);
            else
                run1(col + b1, k1 - b1, 0);
            v->top[cidx] = (uint16_t)top;
        }
    }
}

static void fill_job(void *c, uint32_t jj, uint32_t worker)
{
    tile_ctx *t = c;
    if (t->R == 0 && t->v->sparse) {
#ifdef VTM_AVX2
        if (t->avx2) {
            fill_row_thin_hard_avx2(t, (int)jj);
            return;
        }
#endif
        fill_row(t, (int)jj, worker);
        return;
    }
    if (t->R == 0) {
        /* dense hard fill: no grid; a band of rows keeps the three hv rows
         * it reads in a per-worker ring, each computed once per band */
        int ja = (int)jj * DENSE_BAND, jz = ja + DENSE_BAND < t->ny ? ja + DENSE_BAND : t->ny;
        size_t stride = (size_t)ring_stride(t->gw);
        double *ring = t->wring + (size_t)worker * 3 * stride;
        for (int j = ja; j < jz; j++) {
            /* tile row j reads grid rows j, j + 1, j + 2 (A = 1) */
            for (int gy = j == ja ? j : j + 2; gy <= j + 2; gy++) {
                double *row = ring + (size_t)(gy % 3) * stride;
                grid_row(t, gy, row);
                for (size_t x = (size_t)t->gw; x < stride; x++)
                    row[x] = row[t->gw - 1]; /* the pad the SIMD pairs may read */
            }
            rows3 gr = {ring + (size_t)((j + 1) % 3) * stride + 1,
                        ring + (size_t)((j + 2) % 3) * stride + 1,
                        ring + (size_t)(j % 3) * stride + 1};
#ifdef VTM_AVX2
            if (t->avx2) {
                fill_row_dense_hard_avx2(t, j, gr);
                continue;
            }
#endif
            fill_row_dense_hard(t, j, gr);
        }
        return;
    }
    /* a band of rows: each grid row's profiles are computed once per band */
    int ja = (int)jj * FILL_BAND, jz = ja + FILL_BAND < t->ny ? ja + FILL_BAND : t->ny;
    for (int j = ja; j < jz; j++) {
        /* tile row j reads grid rows j + A - R .. j + A + R = j + 1 .. j + 2R + 1 */
        for (int gy = j == ja ? j + 1 : j + 2 * t->R + 1; gy <= j + 2 * t->R + 1; gy++)
            profile_row(t, gy, worker);
        fill_row(t, j, worker);
    }
}

/* Thin sheet: per column the stored range [lo, bhi), edge columns from z0. */
static void sheet_job(void *c, uint32_t jj, uint32_t worker)
{
    tile_ctx *t = c;
    int j = (int)jj;
    int *lo, *blo, *bhi;
    row_ranges(t, j, worker, &lo, &blo, &bhi);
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

vf_status vtm_voxelize_tile(const vtm_plan *pl, const vtm_tile *tile, arena *a, pool *workers,
                            volume *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    tile_ctx t;
    ctx_init(&t, pl, tile->tx, tile->ty);
    if (t.col0 != tile->col0 || t.j0 != tile->j0 || t.nx != tile->nx || t.ny != tile->ny ||
        tile->nz < 1 || (tile->sparse != 0) != (pl->p.thin != 0))
        return err_set(e, VF_ERR_INVALID, "vtm: tile %d,%d was not measured with this plan",
                       tile->tx, tile->ty);
    t.z0 = tile->z0;
    t.nz = tile->nz;
    uint32_t width = width_of(workers);
    int thin = tile->sparse != 0;
    size_t scratch = fill_scratch_bytes(t.nx, t.ny, t.R, t.nz, thin, width);
    if (tile->volume_bytes + scratch > arena_free_bytes(a))
        return err_set(e, VF_ERR_NOMEM,
                       "vtm: tile %d,%d needs %zu bytes (%dx%dx%d voxels), arena %s has %zu free",
                       tile->tx, tile->ty, tile->volume_bytes + scratch, t.nx, t.ny, t.nz, a->name,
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
    colour_init(&t);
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
    int band = t.R ? FILL_BAND : dense_hard ? DENSE_BAND : 1;
    uint32_t jobs = (uint32_t)((t.ny + band - 1) / band);
    run(workers, fill_job, &t, jobs);
    build_pyramid(out, workers);
    arena_rewind(a, m1);
    out->origin[0] = tile->origin[0];
    out->origin[1] = tile->origin[1];
    out->origin[2] = tile->origin[2];
    out->spacing[0] = (float)pl->sx;
    out->spacing[1] = (float)pl->sy;
    out->spacing[2] = (float)pl->dz;
    return VF_OK;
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
