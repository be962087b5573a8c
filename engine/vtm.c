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

typedef struct row_stat {
    int lo_min, hi_max;
    long long edge_n;
    long long edge_hi_sum;
    long long inner_sum;
} row_stat;

/* Everything the jobs of one tile share. Read-only during a phase except the
 * rows/columns each job owns. */
typedef struct tile_ctx {
    const vtm_plan *pl;
    int col0, j0, nx, ny, A, gw, gh, R;
    int z0, nz;
    double *grid;    /* gw * gh, hv in voxel units; row gy = level row j0 - A + gy */
    int *wrows;      /* per worker: 3 * gw ints (vertical window passes) */
    int *wcols;      /* per worker: 3 * nx ints (lo, blo, bhi of one tile row) */
    double *wband;   /* per worker: 2 * (nz + 2) doubles (splat accumulators) */
    row_stat *stats; /* measure: one per tile row */
    volume *v;
    double pk[2 * VTM_MAX_RADIUS + 3]; /* P at integer knots m = -R-1 .. R+1 */
} tile_ctx;

static uint32_t width_of(pool *p)
{
    return p ? pool_width(p) : 1;
}

static size_t a64(size_t n)
{
    return (n + 63) & ~(size_t)63;
}

static size_t grid_bytes(int nx, int ny, int A)
{
    return a64((size_t)(nx + 2 * A) * (size_t)(ny + 2 * A) * sizeof(double));
}

static size_t worker_bytes(int nx, int A, int nz)
{
    return a64(3 * (size_t)(nx + 2 * A) * sizeof(int)) + a64(3 * (size_t)nx * sizeof(int)) +
           a64(2 * (size_t)(nz + 2) * sizeof(double));
}

size_t vtm_measure_bytes(const vtm_plan *plan, pool *workers)
{
    /* the largest tile: spans differ by at most one post */
    int nx = (plan->w + plan->tiles_x - 1) / plan->tiles_x;
    int ny = (plan->h + plan->tiles_y - 1) / plan->tiles_y;
    int A = plan->radius + 1;
    return grid_bytes(nx, ny, A) + a64((size_t)ny * sizeof(row_stat)) + 64 +
           (size_t)width_of(workers) * worker_bytes(nx, A, 0);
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

static void grid_job(void *c, uint32_t gy, uint32_t worker)
{
    (void)worker;
    tile_ctx *t = c;
    const vtm_plan *pl = t->pl;
    int J = clampi(t->j0 - t->A + (int)gy, 0, pl->h - 1);
    double *row = t->grid + (size_t)gy * (size_t)t->gw;
    for (int gx = 0; gx < t->gw; gx++) {
        int I = clampi(t->col0 - t->A + gx, 0, pl->w - 1);
        /* neighbours clamped at the terrain's edge repeat the edge post */
        if (gx > 0 && I == clampi(t->col0 - t->A + gx - 1, 0, pl->w - 1)) {
            row[gx] = row[gx - 1];
            continue;
        }
        /* divide (not * vscale) so hv is exactly h / zscale without exaggeration */
        row[gx] = vtm_height_at(pl, I, J) * pl->exag / pl->dz;
    }
}

/* Integer band bounds of one grid post: below L density is 255 as far as
 * this post is concerned, from Hh up it contributes nothing. */
static inline int post_lo(double hv, int R)
{
    return R ? (int)floor(hv) - R : (int)floor(hv + 0.5);
}
static inline int post_hi(double hv, int R)
{
    return R ? (int)ceil(hv) + R : (int)floor(hv + 0.5);
}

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
    int gyc = j + t->A; /* grid row of tile row j */
    for (int gx = 0; gx < gw; gx++) {
        int mn = 1 << 30, mn1 = 1 << 30, mx = -(1 << 30);
        for (int d = -(R + 1); d <= R + 1; d++) {
            double hv = t->grid[(size_t)(gyc + d) * (size_t)gw + (size_t)gx];
            int l = post_lo(hv, R), h = post_hi(hv, R);
            mn1 = l < mn1 ? l : mn1;
            if (d >= -R && d <= R) {
                mn = l < mn ? l : mn;
                mx = h > mx ? h : mx;
            }
        }
        vminR[gx] = mn;
        vminR1[gx] = mn1;
        vmaxR[gx] = mx;
    }
    for (int i = 0; i < t->nx; i++) {
        int gxc = i + t->A;
        int mn = 1 << 30, mn1 = 1 << 30, mx = -(1 << 30);
        for (int d = -(R + 1); d <= R + 1; d++) {
            int g = gxc + d;
            mn1 = vminR1[g] < mn1 ? vminR1[g] : mn1;
            if (d >= -R && d <= R) {
                mn = vminR[g] < mn ? vminR[g] : mn;
                mx = vmaxR[g] > mx ? vmaxR[g] : mx;
            }
        }
        blo[i] = mn;
        bhi[i] = mx;
        /* hidden iff the voxel above (own column) and the 4 lateral neighbours
         * are surely 255: own blo - 1, neighbours' blo (within the wider window) */
        lo[i] = mn - 1 < mn1 ? mn - 1 : mn1;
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
    arena_mark m = arena_get_mark(scratch);
    t.grid = arena_push(scratch, (size_t)t.gw * (size_t)t.gh * sizeof(double), 64);
    t.wrows = arena_push_array(scratch, (size_t)width * 3 * (size_t)t.gw, sizeof(int), 64);
    t.wcols = arena_push_array(scratch, (size_t)width * 3 * (size_t)t.nx, sizeof(int), 64);
    t.stats = arena_push_array(scratch, (size_t)t.ny, sizeof(row_stat), 64);
    if (!t.grid || !t.wrows || !t.wcols || !t.stats) {
        vf_status s =
            err_set(e, VF_ERR_NOMEM, "vtm: measuring tile %d,%d: %s", tx, ty, scratch->error);
        arena_rewind(scratch, m);
        return s;
    }
    run(workers, grid_job, &t, (uint32_t)t.gh);
    run(workers, measure_job, &t, (uint32_t)t.ny);
    long long z0 = 1 << 30, ztop = -(1 << 30), stored = 0, edge_n = 0, edge_hi = 0;
    for (int j = 0; j < t.ny; j++) {
        z0 = t.stats[j].lo_min < z0 ? t.stats[j].lo_min : z0;
        ztop = t.stats[j].hi_max > ztop ? t.stats[j].hi_max : ztop;
        stored += t.stats[j].inner_sum;
        edge_n += t.stats[j].edge_n;
        edge_hi += t.stats[j].edge_hi_sum;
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
    out->sparse = pl->p.thin != 0;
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
    out->stored = pl->p.thin ? (size_t)stored : (size_t)t.nx * (size_t)t.ny * (size_t)nz;
    out->volume_bytes = pl->p.thin ? volume_sparse_bytes(t.nx, t.ny, out->stored)
                                   : volume_dense_bytes(t.nx, t.ny, out->nz);
    if (out->volume_bytes == 0)
        return err_set(e, VF_ERR_RANGE, "vtm: tile %d,%d: %dx%dx%d voxels overflow", tx, ty, t.nx,
                       t.ny, out->nz);
    out->scratch_bytes =
        grid_bytes(t.nx, t.ny, t.A) + 64 + (size_t)width * worker_bytes(t.nx, t.A, out->nz);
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

static uint32_t ramp(const vtm_plan *pl, double h, double shade)
{
    static const double stops[][4] = {{0.00, 46, 94, 52},
                                      {0.30, 104, 140, 66},
                                      {0.55, 150, 126, 84},
                                      {0.80, 140, 134, 128},
                                      {1.00, 248, 248, 250}};
    double t = pl->hmax > pl->hmin ? (h - pl->hmin) / (pl->hmax - pl->hmin) : 0.3;
    t = t < 0 ? 0 : t > 1 ? 1 : t;
    int s = 0;
    while (s < 3 && t > stops[s + 1][0])
        s++;
    double u = (t - stops[s][0]) / (stops[s + 1][0] - stops[s][0]);
    double rgb[3];
    for (int ch = 0; ch < 3; ch++)
        rgb[ch] = (stops[s][ch + 1] + u * (stops[s + 1][ch + 1] - stops[s][ch + 1])) * shade;
    return vox_pack(q8(rgb[0]), q8(rgb[1]), q8(rgb[2]), 0);
}

/* Colour raster value of source post (c, rs), rs from the south; channel ch. */
static double color_at(const raster *col, const raster *el, int c, int rs, int ch, double scale)
{
    int row = el->height - 1 - rs;
    int x = (int)(((double)c + 0.5) * col->width / el->width);
    int y = (int)(((double)row + 0.5) * col->height / el->height);
    x = clampi(x, 0, col->width - 1);
    y = clampi(y, 0, col->height - 1);
    int cc = col->channels >= 3 ? ch : 0;
    double v = raster_at(col, x, y, cc);
    return v == v ? v * scale : 0.0;
}

static uint32_t column_color(const tile_ctx *t, int i, int j)
{
    const vtm_plan *pl = t->pl;
    int I = t->col0 + i, J = t->j0 + j;
    if (!pl->color) {
        /* height/slope ramp: brightness follows the exaggerated surface normal */
        const double *g = t->grid;
        size_t gw = (size_t)t->gw, gx = (size_t)(i + t->A), gy = (size_t)(j + t->A);
        double dzdx = (g[gy * gw + gx + 1] - g[gy * gw + gx - 1]) * pl->dz / (2 * pl->sx);
        double dzdy = (g[(gy + 1) * gw + gx] - g[(gy - 1) * gw + gx]) * pl->dz / (2 * pl->sy);
        double shade = 0.55 + 0.45 / sqrt(1 + dzdx * dzdx + dzdy * dzdy);
        return ramp(pl, g[gy * gw + gx] / pl->vscale, shade);
    }
    const raster *el = pl->elev, *col = pl->color;
    double scale = col->type == VF_TYPE_U16 ? 1.0 / 257.0 : 1.0;
    int f = pl->f;
    int c0 = I * f, r0 = J * f, c1 = c0 + 1, r1 = r0 + 1;
    if (pl->p.lod_filter != VTM_LOD_DECIMATE) {
        c1 = c0 + f < el->width ? c0 + f : el->width;
        r1 = r0 + f < el->height ? r0 + f : el->height;
    }
    double rgb[3] = {0, 0, 0};
    for (int rs = r0; rs < r1; rs++)
        for (int c = c0; c < c1; c++)
            for (int ch = 0; ch < 3; ch++)
                rgb[ch] += color_at(col, el, c, rs, ch, scale);
    double n = (double)(r1 - r0) * (c1 - c0);
    return vox_pack(q8(rgb[0] / n), q8(rgb[1] / n), q8(rgb[2] / n), 0);
}

/* ------------------------------------------------------------------------ */
/* fill */

/* Splat densities of column (i, j), global k in [blo, bhi), written as voxels
 * into col (indexed by global k - z0). Returns 1 + the highest local k with
 * density > 0, or b0 when the band is empty throughout. */
static int splat_band(const tile_ctx *t, int i, int j, int blo, int bhi, uint32_t worker,
                      uint32_t rgb, uint32_t *col)
{
    int R = t->R, n = bhi - blo;
    double *drop = t->wband + (size_t)worker * 2 * (size_t)(t->nz + 2);
    double *extra = drop + t->nz + 2;
    for (int k = 0; k < n; k++)
        drop[k] = extra[k] = 0;
    const double *g = t->pl->g;
    for (int v = -R; v <= R; v++) {
        const double *grow = t->grid + (size_t)(j + t->A + v) * (size_t)t->gw + (size_t)(i + t->A);
        for (int u = -R; u <= R; u++) {
            double w = g[u + R] * g[v + R];
            double hv = grow[u];
            int fl = (int)floor(hv);
            double fr = hv - fl;
            int lo = fl - R, hi = (int)ceil(hv) + R;
            drop[lo - blo] += w;
            /* P(t) at t = fl - k + fr: knot m = fl - k, table index m + R + 1 */
            for (int k = lo; k < hi; k++) {
                int m = fl - k;
                double p0 = t->pk[m + R + 1], p1 = t->pk[m + R + 2];
                extra[k - blo] += w * (p0 + fr * (p1 - p0));
            }
        }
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

static void fill_job(void *c, uint32_t jj, uint32_t worker)
{
    tile_ctx *t = c;
    int j = (int)jj;
    volume *v = t->v;
    int *lo, *blo, *bhi;
    row_ranges(t, j, worker, &lo, &blo, &bhi);
    int nz = t->nz, z0 = t->z0;
    for (int i = 0; i < t->nx; i++) {
        size_t cidx = (size_t)j * (size_t)t->nx + (size_t)i;
        uint32_t rgb = column_color(t, i, j);
        uint32_t solid = rgb | 0xFF000000u;
        int b0 = blo[i] - z0, b1 = bhi[i] - z0; /* local band [b0, b1) */
        int k0 = 0, k1 = nz;
        uint32_t *col;
        if (v->sparse) {
            k0 = v->col_lo[cidx];
            k1 = k0 + v->col_n[cidx];
            col = v->vox + v->col_off[cidx] - k0; /* indexed by local k */
        } else {
            col = v->vox + cidx * (size_t)nz;
        }
        for (int k = k0; k < b0; k++)
            col[k] = solid;
        int top = b0;
        if (b1 > b0)
            top = splat_band(t, i, j, blo[i], bhi[i], worker, rgb, col);
        for (int k = b1; k < k1; k++)
            col[k] = 0;
        v->top[cidx] = (uint16_t)top;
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
    size_t scratch =
        grid_bytes(t.nx, t.ny, t.A) + 64 + (size_t)width * worker_bytes(t.nx, t.A, t.nz);
    if (tile->volume_bytes + scratch > arena_free_bytes(a))
        return err_set(e, VF_ERR_NOMEM,
                       "vtm: tile %d,%d needs %zu bytes (%dx%dx%d voxels), arena %s has %zu free",
                       tile->tx, tile->ty, tile->volume_bytes + scratch, t.nx, t.ny, t.nz, a->name,
                       arena_free_bytes(a));
    arena_mark m0 = arena_get_mark(a);
    vf_status s = tile->sparse ? volume_create_sparse(a, t.nx, t.ny, t.nz, tile->stored, out, e)
                               : volume_create_dense_uninit(a, t.nx, t.ny, t.nz, out, e);
    if (s != VF_OK)
        return s;
    arena_mark m1 = arena_get_mark(a);
    t.v = out;
    t.grid = arena_push(a, (size_t)t.gw * (size_t)t.gh * sizeof(double), 64);
    t.wrows = arena_push_array(a, (size_t)width * 3 * (size_t)t.gw, sizeof(int), 64);
    t.wcols = arena_push_array(a, (size_t)width * 3 * (size_t)t.nx, sizeof(int), 64);
    t.wband = arena_push_array(a, (size_t)width * 2 * (size_t)(t.nz + 2), sizeof(double), 64);
    if (!t.grid || !t.wrows || !t.wcols || !t.wband) {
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
    run(workers, grid_job, &t, (uint32_t)t.gh);
    if (tile->sparse) {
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
    run(workers, fill_job, &t, (uint32_t)t.ny);
    volume_build_pyramid(out);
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
