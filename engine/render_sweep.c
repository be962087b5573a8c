/* render_sweep — the terrain line sweep (see render_sweep.h for the idea).
 *
 * Frame: V = the image of the world vertical. With the camera basis
 * (fwd F, right R, up U) and pixel direction F + a tx R + b ty U, the
 * vertical Z = F_z F + R_z R + U_z U is seen at a = R_z / (tx F_z),
 * b = U_z / (ty F_z); F_z < 0 makes it the nadir. (F_z = 0 is nudged to
 * -1e-12: V then lies 10^12 pixels away and the lines are parallel to the
 * precision that matters.) Per region (below, above, right, left of V,
 * split by the diagonals through it) the lines are parametrized by where
 * they cross the region's far edge v = vref, dx pixels apart; on a row
 * v (region coordinates) they are dx (v - vv) / (vref - vv) <= dx apart.
 *
 * Line job: the line's pixel-row crossings are rays in one vertical plane
 * (horizontal direction h from the eye, elevation slope z'/s per ground
 * metre s). In order of increasing slope (away from the nadir, towards the
 * zenith) they are resolved by one walk along the ground line through the
 * level-0 cells of the grid: the pending ray is the lowest one still above
 * the terrain; a cell whose corner maximum lies below the pending ray's
 * lowest point in the cell is passed, else the ray's first root of
 * bilinear(s) - ray(s) (a quadratic) in the cell is its hit, and the next
 * ray is tried in the same cell. Rays still pending when the walk leaves
 * the grid, or above the grid's highest point while rising, see sky.
 * Walking is in double, relative to the eye (x, y in cell units, z in
 * metres above the grid's base), so cameras 10^7 m from the origin lose
 * nothing.
 *
 * Row job: each pixel of the region's row finds the two lines around its
 * centre and blends their samples (8-bit fixed-point weights). */
#include "render_sweep.h"

#include "maxpyr.h"
#include "render_local.h"
#include "sweep_lod.h"

#include <limits.h>
#include <math.h>
#include <string.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

/* Lines are pool jobs in groups of SWEEP_GROUP. The sample buffer keeps
 * each line's samples together (index k hv + v), so a walk and its
 * refinement stream through a few KB; the row jobs take SWEEP_ROWS rows at
 * a time and transpose them into per-worker rows in line order. */
#define SWEEP_GROUP 16
#define SWEEP_ROWS 4
#ifndef SWEEP_PREFETCH
#define SWEEP_PREFETCH 8.0
#endif
/* Refinement (render_opts.sweep_tol): the first pass walks every
 * SWEEP_REFINE-th line (a power of two, at most SWEEP_GROUP). */
#ifndef SWEEP_REFINE
#define SWEEP_REFINE 4
#endif

static inline size_t sample_at(unsigned k, unsigned v, unsigned hv)
{
    return (size_t)k * hv + v;
}


/* a + (b - a) wb / 256 per 8-bit channel of 0x00BBGGRR, rounded. */
static inline uint32_t blend(uint32_t a, uint32_t b, uint32_t wb)
{
    uint32_t wa = 256 - wb;
    uint32_t rb = ((a & 0xFF00FFu) * wa + (b & 0xFF00FFu) * wb + 0x800080u) >> 8;
    uint32_t g = ((a & 0xFF00u) * wa + (b & 0xFF00u) * wb + 0x8000u) >> 8;
    return (rb & 0xFF00FFu) | (g & 0xFF00u);
}

static size_t region_cap(int wu, int hv)
{
    return ((size_t)2 * (size_t)hv + (size_t)wu + 8 + SWEEP_GROUP) * (size_t)hv;
}

/* Lines whose row ranges the buffer's tail keeps (regions with more lines
 * are swept without refinement). */
static size_t range_lines(int max_w, int max_h)
{
    return 3 * (size_t)(max_w > max_h ? max_w : max_h) + 64;
}

/* A worker's row scratch (render_sweep_line_row): SWEEP_ROWS rows of
 * samples in line order, lr_entries each, then SWEEP_ROWS rows of pixels
 * (the column regions' pixels before they are written), px_entries each. */
static size_t lr_entries(int max_w, int max_h)
{
    return (range_lines(max_w, max_h) + 2 * SWEEP_GROUP) / SWEEP_GROUP * SWEEP_GROUP;
}

static size_t px_entries(int max_w, int max_h)
{
    return (size_t)(max_w > max_h ? max_w : max_h) + 4;
}

size_t render_sweep_line_row(int max_w, int max_h)
{
    if (max_w < 1 || max_h < 1)
        return 0;
    return (lr_entries(max_w, max_h) + px_entries(max_w, max_h)) * SWEEP_ROWS;
}

/* The buffer: the samples, then per line its sampled rows (sweep_frame.rows)
 * and its live rows (line_live), range_lines pairs each. */
size_t render_sweep_buffer_bytes(int max_w, int max_h)
{
    if (max_w < 1 || max_h < 1)
        return 0;
    size_t a = region_cap(max_w, max_h), b = region_cap(max_h, max_w);
    return ((a > b ? a : b) + 4 * range_lines(max_w, max_h)) * sizeof(uint32_t);
}

/* Per line k < nrows: the first and last row whose sample is not the sky
 * at or below the horizon (sky_below; first > last: none). A pixel whose
 * two lines both hold sky_below at its row is that colour (their blend)
 * and is never re-cast (equal codes, both sky). */
static inline int32_t *line_live(const sweep_frame *sf)
{
    return sf->rows + 2 * (size_t)sf->nrows;
}

static inline uint32_t sky_below(const sweep_frame *sf)
{
    return (sf->hf_on ? sf->skyf : sf->sw->sky)[0] | 0xFF000000u;
}

/* ---- frame -------------------------------------------------------------- */

/* Region coordinates (u, v) -> pixel coordinates (x, y), continuous. */
static inline void region_to_px(const sweep_region *r, int w, int h, double u, double v, double *x,
                                double *y)
{
    switch (r->id) {
    case 0: *x = u, *y = v; break;
    case 1: *x = u, *y = (double)h - v; break;
    case 2: *x = v, *y = u; break;
    default: *x = (double)w - v, *y = u; break;
    }
}

/* The first region row whose centre is at or past V. */
static int first_row(const sweep_region *r)
{
    if (r->vv < 1.0)
        return 0;
    double f = ceil(r->vv - 0.5) - 1.0; /* one row early: the row jobs decide
                                           ownership in unmirrored pixel
                                           coordinates, which may round the
                                           other way */
    return f > (double)r->hv ? r->hv : (int)f;
}

/* Sets up region id; 0 when it holds no pixel. */
static int region_setup(sweep_frame *sf, const rframe *f, int id, size_t cap, double spacing)
{
    sweep_region *r = &sf->r;
    memset(r, 0, sizeof *r);
    r->id = id;
    int w = f->w, h = f->h;
    switch (id) {
    case 0: r->wu = w, r->hv = h, r->vu = sf->vx, r->vv = sf->vy; break;
    case 1: r->wu = w, r->hv = h, r->vu = sf->vx, r->vv = (double)h - sf->vy; break;
    case 2: r->wu = h, r->hv = w, r->vu = sf->vy, r->vv = sf->vx; break;
    default: r->wu = h, r->hv = w, r->vu = sf->vy, r->vv = (double)w - sf->vx; break;
    }
    r->vref = (double)r->hv;
    int v0 = first_row(r);
    double xmin = INFINITY, xmax = -INFINITY;
    for (int vi = v0; vi < r->hv; vi++) {
        double dv = (double)vi + 0.5 - r->vv;
        double ulo = r->vu - dv > 0.5 ? r->vu - dv : 0.5;
        double uhi = r->vu + dv < (double)r->wu - 0.5 ? r->vu + dv : (double)r->wu - 0.5;
        if (ulo > uhi)
            continue;
        double q = dv > 0.0 ? (r->vref - r->vv) / dv : 0.0;
        double xa = r->vu + (ulo - r->vu) * q, xb = r->vu + (uhi - r->vu) * q;
        xmin = xa < xmin ? xa : xmin;
        xmax = xb > xmax ? xb : xmax;
    }
    if (!(xmin <= xmax))
        return 0;
    size_t kmax = cap / (size_t)r->hv / SWEEP_GROUP * SWEEP_GROUP;
    double dx = spacing, range = xmax - xmin;
    if (range / dx + 4.0 > (double)kmax) /* cannot happen within region_cap; stay safe */
        dx = range / ((double)kmax - 4.0);
    r->dx = dx;
    r->k = (int)ceil(range / dx) + 4;
    r->x0 = xmin - 1.5 * dx;
    return 1;
}

/* First sigma in [0, len] with A s^2 + B s + C = 0, given C < 0. The
 * roots are q / A and C / q with q = -(B + sign(B) sqrt(disc)) / 2 (no
 * cancellation, A may be 0): with C < 0, A > 0 has one positive root and
 * A <= 0 has positive roots only when B > 0, C / q the smaller. */
static inline int first_root(double A, double B, double C, double len, double *out)
{
    double disc = B * B - 4.0 * A * C;
    if (disc < 0.0)
        return 0;
    double sq = sqrt(disc);
    double q = -0.5 * (B >= 0.0 ? B + sq : B - sq);
    double r;
    if (A > 0.0)
        r = q > 0.0 ? q / A : C / q;
    else if (B <= 0.0)
        return 0;
    else
        r = C / q;
    if (!(r >= 0.0) || r > len * (1.0 + 1e-9) + 1e-12)
        return 0;
    *out = r < len ? r : len;
    return 1;
}

/* Sky colour for a ray whose unit direction has height component z: the
 * table holds render_sky at k = sqrt(z) in steps of 1/SKY_LUT (colour
 * error < 0.1 of an 8-bit step). */
static inline uint32_t sky_rgb(const sweep_frame *sf, double z)
{
    float k = z > 0.0 ? sqrtf((float)z) : 0.0f;
    int i = (int)(k * (float)RENDER_SWEEP_SKY_LUT + 0.5f);
    i = i > RENDER_SWEEP_SKY_LUT ? RENDER_SWEEP_SKY_LUT : i;
    return sf->hf_on ? sf->skyf[i] : sf->sw->sky[i]; /* skyf: with the height fog */
}

/* Height fog (render_local.h, render_fog_tau) over hit colour c at
 * horizontal run sh (metres) and elevation slope: g from the table, the
 * transmittance from the fog table. */
static inline uint32_t hit_hfog(const sweep_frame *sf, uint32_t c, double sh, double slope)
{
    double x = (double)sf->hf_b * slope * sh, g;
    if (x >= 16.0)
        g = 1.0 / x;
    else if (x <= -16.0)
        return sf->hf_rgb;
    else
        g = sf->hf_g[(int)((x + 16.0) * (SWEEP_HFOG_LUT / 32.0) + 0.5)];
    double tau = (double)sf->hf_a * sh * sqrt(1.0 + slope * slope) * g * SWEEP_FOG_STEPS;
    int fi = tau < (double)SWEEP_FOG_LUT ? (int)tau : SWEEP_FOG_LUT;
    return blend(sf->hf_rgb, c, sf->fog_lut[fi]);
}

/* Colour of a hit at fractions (fx, fy) of cell (I, J): the bilinear blend
 * of the lit colours at the cell's four posts, separable and rounded at
 * each stage (per channel: t = (a (256 - wy) + b wy + 128) >> 8 down each
 * post column, then the same across with wx). The SSE2 and scalar forms
 * give the same bytes. */
static inline uint32_t hit_rgb(const uint32_t *lit, int bw, int I, int J, double fx, double fy)
{
    double u = fx * 256.0 + 0.5, v = fy * 256.0 + 0.5;
    u = u > 0.0 ? u : 0.0;
    u = u < 256.0 ? u : 256.0;
    v = v > 0.0 ? v : 0.0;
    v = v < 256.0 ? v : 256.0;
    uint32_t wx = (uint32_t)u, wy = (uint32_t)v;
    const uint32_t *r0 = lit + (size_t)J * (size_t)bw + (size_t)I, *r1 = r0 + bw;
#if defined(__SSE2__)
    const __m128i zero = _mm_setzero_si128(), half = _mm_set1_epi16(128);
    __m128i a = _mm_unpacklo_epi8(_mm_loadl_epi64((const __m128i *)(const void *)r0), zero);
    __m128i b = _mm_unpacklo_epi8(_mm_loadl_epi64((const __m128i *)(const void *)r1), zero);
    __m128i t = _mm_srli_epi16(
        _mm_add_epi16(_mm_add_epi16(_mm_mullo_epi16(a, _mm_set1_epi16((short)(256u - wy))),
                                    _mm_mullo_epi16(b, _mm_set1_epi16((short)wy))),
                      half),
        8); /* lanes 0-3: the I column, 4-7: the I + 1 column */
    __m128i wxv = _mm_unpacklo_epi64(_mm_set1_epi16((short)(256u - wx)),
                                     _mm_set1_epi16((short)wx));
    __m128i m = _mm_mullo_epi16(t, wxv);
    __m128i c = _mm_srli_epi16(_mm_add_epi16(_mm_add_epi16(m, _mm_unpackhi_epi64(m, m)), half), 8);
    return (uint32_t)_mm_cvtsi128_si32(_mm_packus_epi16(c, c));
#else
    return blend(blend(r0[0], r1[0], wy), blend(r0[1], r1[1], wy), wx);
#endif
}

/* Colour of the block's side or bottom face at grid point (cx, cy): the
 * volume path's shade inside the solid below that column (ambient only). */
static inline uint32_t side_rgb(const render_sweep *sw, double cx, double cy)
{
    double u = (cx - sw->c0) / sw->sub, v = (cy - sw->c0) / sw->sub;
    int i = u <= 0.0 ? 0 : (u >= (double)(sw->cols_x - 1) ? sw->cols_x - 1 : (int)u);
    int j = v <= 0.0 ? 0 : (v >= (double)(sw->cols_y - 1) ? sw->cols_y - 1 : (int)v);
    return sw->side[(size_t)j * (size_t)sw->cols_x + (size_t)i];
}

/* Colour of side face `face` at grid point (cx, cy), height z metres above
 * gz0: the volume path's shade there (render_shade_local on the instance of
 * that boundary column, at the face's own coordinate across it). The shade
 * inside the face changes abruptly (full Lambert while a voxel of the
 * trilinear cell has a density gradient, ambient below), which per-column
 * depth tables blurred: on TERR2 (384x216, eye outside the footprint) the
 * face pixels were 23.4 dB with them, 38.8 dB so. */
static uint32_t face_rgb(const render_sweep *sw, int face, double cx, double cy, double z)
{
    int ns = face == SWEEP_FACE_S || face == SWEEP_FACE_N;
    double u = ((ns ? cx : cy) - sw->c0) / sw->sub;
    int n = ns ? sw->cols_x : sw->cols_y;
    int c = u <= 0.0 ? 0 : (u >= (double)(n - 1) ? n - 1 : (int)u);
    const scene_inst *si = &sw->s->inst[sw->face_inst[face][c]];
    double wx = face == SWEEP_FACE_W ? sw->gx0
              : face == SWEEP_FACE_E ? sw->gx0 + (double)sw->cols_x * sw->sx * sw->sub
                                     : sw->gx0 + (cx - sw->c0) * sw->sx;
    double wy = face == SWEEP_FACE_S ? sw->gy0
              : face == SWEEP_FACE_N ? sw->gy0 + (double)sw->cols_y * sw->sy * sw->sub
                                     : sw->gy0 + (cy - sw->c0) * sw->sy;
    const float p[3] = {(float)((wx - si->translate[0]) / si->to_world[0]),
                        (float)((wy - si->translate[1]) / si->to_world[4]),
                        (float)((z + sw->gz0 - si->translate[2]) / si->to_world[8])};
    float c3[3];
    render_shade_local(si, sw->sun, p, c3);
    return shade_pack_rgb(c3);
}

typedef struct sweep_job {
    render_ctx *rc;
    double fw[3], rt[3], up[3];
} sweep_job;

/* The unnormalized direction through pixel point (x, y); d . fwd = 1. */
static inline void pixel_dir(const rframe *f, const sweep_job *jb, double x, double y,
                             double d[3])
{
    double a = (2.0 * x / f->w - 1.0) * f->tx, b = (1.0 - 2.0 * y / f->h) * f->ty;
    for (int i = 0; i < 3; i++)
        d[i] = jb->fw[i] + a * jb->rt[i] + b * jb->up[i];
}

/* Walk levels tried above level 0 (cells of 2^l x 2^l). */
static const int skip_levels[] = {6, 3};
#define NSKIP ((int)(sizeof skip_levels / sizeof skip_levels[0]))
#define SKIP_FINEST 3 /* the last of skip_levels: each contains the next */

/* Refinement: per-byte limits for smooth_mean: tol - 1 on the colour
 * channels and, with codes > 0, codes - 1 on the depth code (top byte;
 * 255, never exceeded, without). */
static inline uint32_t smooth_lim(uint32_t tol, uint32_t codes)
{
    return (tol - 1u) * 0x010101u | (codes ? (codes - 1u) << 24 : 0xFF000000u);
}

/* 1 when samples a and b differ by at most lim's byte on every byte, with
 * their rounded mean ((a + b + 1) >> 1 per byte, = blend(a, b, 128)) in *m. */
static inline int smooth_mean(uint32_t a, uint32_t b, uint32_t lim, uint32_t *m)
{
#if defined(__SSE2__)
    __m128i x = _mm_cvtsi32_si128((int)a), y = _mm_cvtsi32_si128((int)b);
    __m128i d = _mm_or_si128(_mm_subs_epu8(x, y), _mm_subs_epu8(y, x));
    __m128i over = _mm_subs_epu8(d, _mm_cvtsi32_si128((int)lim));
    if ((uint32_t)_mm_cvtsi128_si32(over))
        return 0;
    *m = (uint32_t)_mm_cvtsi128_si32(_mm_avg_epu8(x, y));
    return 1;
#else
    uint32_t r = 0;
    for (int c = 0; c < 32; c += 8) {
        uint32_t p = (a >> c) & 255u, q = (b >> c) & 255u;
        if ((p > q ? p - q : q - p) > ((lim >> c) & 255u))
            return 0;
        r |= ((p + q + 1u) >> 1) << c;
    }
    *m = r;
    return 1;
#endif
}

/* 16 x log2 of the view depth t (metres along the view axis, >= 1),
 * piecewise linear from the float's exponent and top mantissa bits:
 * 0..254 (1 m .. 60 km), in the top byte (the depth code a sample carries
 * with sweep_recast; 255 is sky). */
static inline uint32_t depth_code(double depth)
{
    float t = (float)depth;
    uint32_t b;
    memcpy(&b, &t, sizeof b);
    int c = (int)(b >> 19) - (127 << 4);
    c = c < 0 ? 0 : (c > 254 ? 254 : c);
    return (uint32_t)c << 24;
}
#define SKY_CODE 0xFF000000u

/* Rows v of the walk take the mean of two neighbour lines' samples (na, nb:
 * line sample arrays) where smooth_mean says so, for v in [lo, hi]. */
typedef struct refine_rows {
    int lo, hi;
    const uint32_t *na, *nb;
    int ulo, uhi; /* rows outside: both neighbours hold sky_below there */
} refine_rows;

/* Output of a walk: sample v goes to out[(v - vbase) * ostride]. */
#define OUT(v) out[(size_t)((v) - vbase) * ostride]

static void walk_line(const sweep_job *jb, double g, int v0, int v1, const refine_rows *rf,
                      uint32_t *out, int vbase, size_t ostride, uint32_t worker);

static void line_one(const sweep_job *jb, uint32_t k, int hn, uint32_t worker)
{
    render_ctx *rc = jb->rc;
    const sweep_frame *sf = &rc->sf;
    const sweep_region *r = &sf->r;
    uint32_t *out = sf->buf + sample_at(k, 0, (unsigned)r->hv);
    int32_t *rows = (int)k < sf->nrows ? sf->rows + 2 * (size_t)k : NULL;
    int32_t *live = rows ? line_live(sf) + 2 * (size_t)k : NULL;
    if (rows)
        rows[0] = 1, rows[1] = 0, live[0] = 1, live[1] = 0; /* none, until known */
    double pu = r->x0 + (double)k * r->dx;
    double g = (pu - r->vu) / (r->vref - r->vv); /* u = vu + g (v - vv) */
    /* rows whose crossing lies in [-0.5 - dx, wu + 0.5 + dx] (pixels
     * interpolate between lines at most dx pixels on either side) */
    double dvlo = -1.0, dvhi = INFINITY;
    double lo = -0.5 - r->dx - r->vu, hi = (double)r->wu + 0.5 + r->dx - r->vu;
    if (g > 0.0) {
        dvlo = lo / g > dvlo ? lo / g : dvlo;
        dvhi = hi / g;
    } else if (g < 0.0) {
        dvlo = hi / g > dvlo ? hi / g : dvlo;
        dvhi = lo / g;
    } else if (lo > 0.0 || hi < 0.0) {
        return;
    }
    int v0 = first_row(r), v1 = r->hv - 1;
    double a0 = ceil(r->vv + dvlo - 0.5), a1 = floor(r->vv + dvhi - 0.5);
    if (a0 > (double)v0)
        v0 = a0 > (double)r->hv ? r->hv : (int)a0;
    if (a1 < (double)v1)
        v1 = a1 < -1.0 ? -1 : (int)a1;
    if (v0 > v1)
        return;
    if (rows)
        rows[0] = v0, rows[1] = v1;
    /* Refinement (pass hn > 0: the lines halfway between lines 2 hn apart,
     * walked in the passes before): rows sampled by both neighbours whose
     * samples agree within the tolerance take their mean instead of a
     * walk. Skipping a ray leaves the walk where it is: the next ray's hit
     * lies no nearer (rays are in order of elevation). */
    refine_rows rf = {1, 0, NULL, NULL, INT_MIN, INT_MAX};
    /* hn: neighbours k - hn and k + hn */
    if (hn > 0 && (int)k + hn < r->k && (int)k + hn < sf->nrows) {
        const int32_t *ra = sf->rows + 2 * (size_t)(k - (unsigned)hn), *rb = ra + 4 * hn;
        rf.lo = ra[0] > rb[0] ? ra[0] : rb[0];
        rf.hi = ra[1] < rb[1] ? ra[1] : rb[1];
        rf.lo = rf.lo > v0 ? rf.lo : v0;
        rf.hi = rf.hi < v1 ? rf.hi : v1;
        rf.na = sf->buf + sample_at(k - (unsigned)hn, 0, (unsigned)r->hv);
        rf.nb = sf->buf + sample_at(k + (unsigned)hn, 0, (unsigned)r->hv);
        /* the hull of the neighbours' live rows (empty: INT_MAX, INT_MIN) */
        const int32_t *la = line_live(sf) + 2 * (size_t)(k - (unsigned)hn), *lb = la + 4 * hn;
        rf.ulo = INT_MAX, rf.uhi = INT_MIN;
        for (int q = 0; q < 2; q++) {
            const int32_t *l = q ? lb : la;
            if (l[0] <= l[1]) {
                rf.ulo = l[0] < rf.ulo ? l[0] : rf.ulo;
                rf.uhi = l[1] > rf.uhi ? l[1] : rf.uhi;
            }
        }
    }
    walk_line(jb, g, v0, v1, &rf, out, 0, 1, worker);
    if (live) { /* the live rows: the first and last sample not sky_below */
        const uint32_t below = sky_below(sf);
        int a = v0, b = v1;
#if defined(__SSE2__)
        const __m128i bv = _mm_set1_epi32((int)below);
        while (a + 3 <= b &&
               _mm_movemask_epi8(_mm_cmpeq_epi32(
                   _mm_loadu_si128((const __m128i *)(const void *)(out + a)), bv)) == 0xFFFF)
            a += 4;
        while (b - 3 >= a &&
               _mm_movemask_epi8(_mm_cmpeq_epi32(
                   _mm_loadu_si128((const __m128i *)(const void *)(out + b - 3)), bv)) == 0xFFFF)
            b -= 4;
#endif
        while (a <= b && out[a] == below)
            a++;
        while (b >= a && out[b] == below)
            b--;
        live[0] = a;
        live[1] = b;
    }
}

/* Clips the ground line o + s d (s from *s0 on) to the box lo..hi: 1 with
 * [*s0, *s1] the part inside, 0 when it misses; *entry is the axis (0 = x,
 * 1 = y) of the box face the line enters through after the given *s0, or
 * -1 when it starts inside. */
static inline int clip_ground(const double o[2], const double d[2], const double lo[2],
                              const double hi[2], double *s0, double *s1, int *entry)
{
    double a = *s0, b = INFINITY;
    *entry = -1;
    for (int ax = 0; ax < 2 && a <= b; ax++) {
        if (d[ax] == 0.0) {
            if (o[ax] < lo[ax] || o[ax] > hi[ax])
                return 0;
            continue;
        }
        double ta = (lo[ax] - o[ax]) / d[ax], tb = (hi[ax] - o[ax]) / d[ax];
        if (ta > tb) {
            double t = ta;
            ta = tb;
            tb = t;
        }
        if (ta > a) {
            a = ta;
            *entry = ax;
        }
        b = tb < b ? tb : b;
    }
    *s0 = a;
    *s1 = b;
    return a <= b;
}

/* One line's walk state, shared by the walks of its grids (one grid, or a
 * set's tiles one after another). */
typedef struct line_walk {
    const sweep_frame *sf;
    int rlo, rhi;            /* refined rows (refine_rows) */
    const uint32_t *na, *nb;
    int ulo, uhi;            /* the hull of the neighbours' live rows (line_live) */
    uint32_t lim, codes, mean, below;
    uint32_t *out;
    int vbase;
    size_t ostride;
    double pA, pB, zA, zB;   /* dxy(v) = pA + v pB, dz(v) = zA + v zB */
    double hx, hy;           /* the plane's horizontal direction */
    double near_m, far_m, fogk;
    int vi, vend, step;      /* the pending ray, the end, the direction */
    double slope, dxy;       /* the pending ray's elevation slope, horizontal run */
    uint64_t cells, skies;
    int vj, vk, vsub;        /* vertical sub-rays: the pending one of the row's vk (1 or
                                vsub) */
    double voff[5];          /* sub-ray j's offset in its row, in increasing elevation, at
                                vsub rays a row; voff[4]: the centre (vk = 1) */
    uint32_t acc, code0;     /* the row's sub-samples so far: channel sums, first code */
    double s_row;            /* ground distance of the last hit of the row before */
} line_walk;

/* Rows after a row whose ground span (between its hit and the row before's)
 * is under this many cells of the grid walked take one ray: there a pixel
 * row covers a few bilinear patches at most, and the mean of its sub-rays
 * adds little. 4 kept bench_terrain's gains on rough terrain (fBm, the
 * DTED fixtures) at 1.16-1.17x a frame's instructions; 1 (sub-rays almost
 * everywhere) took 1.31x for +0.1-0.9 dB more there, +1-7 dB more on the
 * 121^2 DEMs' far views (docs/rendering.md). */
#ifndef SWEEP_VSUB_SPAN
#define SWEEP_VSUB_SPAN 4.0
#endif

/* Vertical sub-rays (render_opts.sweep_vsub): adds sample *c to the row's
 * sum; 0 while the row has sub-rays left (vj then is the next), else 1 with
 * the row's sample in *c: the rounded mean of its vk colours, the first
 * sub-ray's depth code (the 10-bit channel sums hold 4 x 255). */
static inline int sub_push(line_walk *lw, uint32_t *c)
{
    uint32_t x = *c;
    if (lw->vj == 0) {
        lw->acc = 0;
        lw->code0 = x & 0xFF000000u;
    }
    lw->acc += (x & 0xFFu) | (x & 0xFF00u) << 2 | (x & 0xFF0000u) << 4;
    if (++lw->vj < lw->vk)
        return 0;
    uint32_t k = (uint32_t)lw->vk, h = k / 2, a = lw->acc;
    *c = ((a & 0x3FFu) + h) / k | (((a >> 10) & 0x3FFu) + h) / k << 8 |
         (((a >> 20) & 0x3FFu) + h) / k << 16 | lw->code0;
    lw->vj = 0;
    return 1;
}

#define LW_OUT(v) lw->out[(size_t)((v) - lw->vbase) * lw->ostride]
#define LW_SETUP_RAY()                                                                         \
    do {                                                                                       \
        double vc_ = (double)lw->vi + lw->voff[lw->vk > 1 ? lw->vj : 4];                       \
        double dxy_ = lw->pA + vc_ * lw->pB;                                                   \
        double dz_ = lw->zA + vc_ * lw->zB, lim_ = 1e-9 * (fabs(dz_) + 1e-300);                \
        lw->dxy = dxy_ > lim_ ? dxy_ : lim_; /* straight up or down: a vanishing sideways run */ \
        lw->slope = dz_ / lw->dxy;                                                             \
    } while (0)

/* p[0 .. n - 1] = x, four at a time. */
static inline void fill_u32(uint32_t *p, uint32_t x, size_t n)
{
    size_t i = 0;
#if defined(__SSE2__)
    const __m128i xv = _mm_set1_epi32((int)x);
    for (; i + 4 <= n; i += 4)
        _mm_storeu_si128((__m128i *)(void *)(p + i), xv);
#endif
    for (; i < n; i++)
        p[i] = x;
}

/* The refined rows from lw->vi on, in the walk's direction, whose two
 * neighbour samples agree (smooth_mean) take their mean, until a row that
 * does not, the refined range's end or the walk's end; lw->vi is left at
 * the first row not taken. Four rows a step where the range allows (the
 * same per-byte tests and means as smooth_mean, so the same bytes). */
static inline void smooth_run(line_walk *lw)
{
    int vi = lw->vi;
    const int step = lw->step;
    if (vi < lw->rlo || vi > lw->rhi || vi == lw->vend)
        return;
    /* the last row the run may take */
    const int last = step > 0 ? (lw->rhi < lw->vend - 1 ? lw->rhi : lw->vend - 1)
                              : (lw->rlo > lw->vend + 1 ? lw->rlo : lw->vend + 1);
    uint32_t *out = lw->out - lw->vbase; /* refined walks write ostride 1 */
    for (;;) {
        /* rows outside both neighbours' live rows: both hold sky_below, which
         * is their mean (and within any tolerance) */
        if (vi < lw->ulo || vi > lw->uhi) {
            int stop = last;
            if (step > 0 && vi < lw->ulo)
                stop = lw->ulo - 1 < last ? lw->ulo - 1 : last;
            else if (step < 0 && vi > lw->uhi)
                stop = lw->uhi + 1 > last ? lw->uhi + 1 : last;
            fill_u32(out + (step > 0 ? vi : stop), lw->below,
                     (size_t)(step > 0 ? stop - vi : vi - stop) + 1);
            vi = stop + step;
            if (step > 0 ? vi > last : vi < last)
                break;
        }
        /* the live part: row by row tests, to its end or the run's */
        const int seg = step > 0 ? (lw->uhi < last ? lw->uhi : last)
                                 : (lw->ulo > last ? lw->ulo : last);
#if defined(__SSE2__)
        const __m128i lim = _mm_set1_epi32((int)lw->lim), zero = _mm_setzero_si128();
        for (;;) {
            int b = step > 0 ? vi : vi - 3; /* the four rows' lowest */
            if (step > 0 ? vi + 3 > seg : vi - 3 < seg)
                break;
            __m128i x = _mm_loadu_si128((const __m128i *)(const void *)(lw->na + b));
            __m128i y = _mm_loadu_si128((const __m128i *)(const void *)(lw->nb + b));
            __m128i d = _mm_or_si128(_mm_subs_epu8(x, y), _mm_subs_epu8(y, x));
            __m128i ok = _mm_cmpeq_epi32(_mm_subs_epu8(d, lim), zero);
            int m = _mm_movemask_ps(_mm_castsi128_ps(ok));
            __m128i mean = _mm_avg_epu8(x, y);
            if (m == 15) {
                _mm_storeu_si128((__m128i *)(void *)(out + b), mean);
                vi += 4 * step;
                continue;
            }
            uint32_t mv[4];
            _mm_storeu_si128((__m128i *)(void *)mv, mean);
            for (int j = step > 0 ? 0 : 3; (m >> j & 1) != 0; j += step) {
                out[b + j] = mv[j];
                vi += step;
            }
            lw->vi = vi;
            return;
        }
#endif
        while ((step > 0 ? vi <= seg : vi >= seg) &&
               smooth_mean(lw->na[vi], lw->nb[vi], lw->lim, &lw->mean)) {
            out[vi] = lw->mean;
            vi += step;
        }
        if (step > 0 ? vi <= seg : vi >= seg)
            break; /* a row that is not smooth */
        if (step > 0 ? vi > last : vi < last)
            break;
    }
    lw->vi = vi;
}

/* Sky samples of the n rows from vi on (in the walk's direction): the
 * same numbers as LW_SETUP_RAY and sky_rgb, two rows a step (SSE2 lanes
 * are IEEE double and float like the scalar code, so the bytes agree). */
static void sky_run(line_walk *lw, int vi, int n)
{
    const sweep_frame *sf = lw->sf;
    const int step = lw->step;
    int j = 0;
#if defined(__SSE2__)
    const uint32_t *sky = sf->hf_on ? sf->skyf : sf->sw->sky;
    const uint32_t below = sky[0] | SKY_CODE;
#endif
#if defined(__SSE2__)
    const __m128d pA = _mm_set1_pd(lw->pA), pB = _mm_set1_pd(lw->pB), zA = _mm_set1_pd(lw->zA),
                  zB = _mm_set1_pd(lw->zB), half = _mm_set1_pd(0.5), one = _mm_set1_pd(1.0),
                  tiny = _mm_set1_pd(1e-300), eps = _mm_set1_pd(1e-9),
                  sign = _mm_set1_pd(-0.0);
    const __m128 lut = _mm_set1_ps((float)RENDER_SWEEP_SKY_LUT), halff = _mm_set1_ps(0.5f),
                 zerof = _mm_setzero_ps();
    for (; j + 1 < n; j += 2) {
        int v = vi + j * step;
        __m128d vc = _mm_add_pd(_mm_set_pd((double)(v + step), (double)v), half);
        __m128d dxy = _mm_add_pd(pA, _mm_mul_pd(vc, pB));
        __m128d dz = _mm_add_pd(zA, _mm_mul_pd(vc, zB));
        if (_mm_movemask_pd(_mm_cmple_pd(dz, _mm_setzero_pd())) == 3) {
            LW_OUT(v) = below; /* at or below the horizon: sky[0] (z <= 0 below) */
            LW_OUT(v + step) = below;
            continue;
        }
        __m128d lim = _mm_mul_pd(eps, _mm_add_pd(_mm_andnot_pd(sign, dz), tiny));
        dxy = _mm_max_pd(dxy, lim); /* dxy > lim ? dxy : lim */
        __m128d sl = _mm_div_pd(dz, dxy);
        __m128d z = _mm_div_pd(sl, _mm_sqrt_pd(_mm_add_pd(one, _mm_mul_pd(sl, sl))));
        __m128 k = _mm_sqrt_ps(_mm_max_ps(_mm_cvtpd_ps(z), zerof)); /* z > 0 ? sqrtf(z) : 0 */
        __m128i ii = _mm_cvttps_epi32(_mm_add_ps(_mm_mul_ps(k, lut), halff));
        int i0 = _mm_cvtsi128_si32(ii), i1 = _mm_cvtsi128_si32(_mm_srli_si128(ii, 4));
        i0 = i0 > RENDER_SWEEP_SKY_LUT ? RENDER_SWEEP_SKY_LUT : i0;
        i1 = i1 > RENDER_SWEEP_SKY_LUT ? RENDER_SWEEP_SKY_LUT : i1;
        LW_OUT(v) = sky[i0] | SKY_CODE;
        LW_OUT(v + step) = sky[i1] | SKY_CODE;
    }
#endif
    for (; j < n; j++) {
        lw->vi = vi + j * step;
        LW_SETUP_RAY();
        LW_OUT(lw->vi) = sky_rgb(sf, lw->slope / sqrt(1.0 + lw->slope * lw->slope)) | SKY_CODE;
    }
}

/* Walks the pending rays of lw through grid sw from ground distance s_from
 * (metres from the eye along the line) to where the line leaves the grid,
 * all rays are resolved, or the pending ray rises above the grid's highest
 * point. (ex, ey): the eye in sw's grid units, ez its height above sw's
 * gz0. faces: a line entering the grid from outside sees its side faces.
 * Returns the ground distance where the line leaves the grid (s_from when
 * it misses it). Long (~165 lines) because it is the sweep's inner loop:
 * kept in one always-inlined body so the walk's state stays in registers
 * across the level skips, the face tests and the ray hand-over. */
static inline __attribute__((always_inline)) double
walk_grid(line_walk *lw, const render_sweep *sw, double ex, double ey, double ez, double s_from,
          double s_to, int faces)
{
    const sweep_frame *sf = lw->sf;
    const double gdx = lw->hx / sw->sx, gdy = lw->hy / sw->sy; /* cells per ground metre */
    /* clip the ground line to the grid's cells: x, y in [c0, cx1] x [c0, cy1] */
    const double lo[2] = {sw->c0, sw->c0}, hi[2] = {sw->cx1, sw->cy1};
    const double oc[2] = {ex, ey}, dc[2] = {gdx, gdy};
    double s0 = s_from, s1;
    int entry;
    if (!clip_ground(oc, dc, lo, hi, &s0, &s1, &entry))
        return s_from;
    s1 = s1 < s_to ? s1 : s_to; /* a level's part of the line (INFINITY: all of it) */
    if (s0 > s1)
        return s_from;
    /* the side face the ground line enters through (s0 > s_from) */
    int face = !faces || entry < 0 ? -1
             : entry ? (gdy > 0.0 ? SWEEP_FACE_S : SWEEP_FACE_N)
                     : (gdx > 0.0 ? SWEEP_FACE_W : SWEEP_FACE_E);
    const double near_m = lw->near_m, far_m = lw->far_m, fogk = lw->fogk;
    const double zmax = (double)sw->zmax;
    const int nx = sw->nx, ny = sw->ny, bw = sw->bw;
    double s = s0;
    int I = clampi((int)floor(ex + gdx * s), 0, nx), J = clampi((int)floor(ey + gdy * s), 0, ny);
    const int si = gdx > 0.0 ? 1 : -1, sj = gdy > 0.0 ? 1 : -1;
    const int ax = gdx > 0.0, ay = gdy > 0.0;
    const double tdx = gdx != 0.0 ? 1.0 / fabs(gdx) : INFINITY;
    const double tdy = gdy != 0.0 ? 1.0 / fabs(gdy) : INFINITY;
    const double igx = gdx != 0.0 ? 1.0 / gdx : 0.0, igy = gdy != 0.0 ? 1.0 / gdy : 0.0;
    double tmx = gdx != 0.0 ? ((double)(I + ax) - ex) * igx : INFINITY;
    double tmy = gdy != 0.0 ? ((double)(J + ay) - ey) * igy : INFINITY;
    const float *m0 = sw->mx[0];
    /* ground metres ahead for the prefetch: about SWEEP_PREFETCH cells */
    const double pf_ds = SWEEP_PREFETCH / (fabs(gdx) + fabs(gdy) + 1e-300);
    int checked[NSKIP];
    for (int q = 0; q < NSKIP; q++)
        checked[q] = -1;
    int fine_i = -1, fine_j = -1; /* the finest skip block last tried */
    for (;;) {
        /* coarse skips: a block the pending ray stays above is passed
         * whole (each block is tried once, when the walk enters it) */
        int skipped = 0;
        if ((I >> SKIP_FINEST) != fine_i || (J >> SKIP_FINEST) != fine_j) {
            fine_i = I >> SKIP_FINEST;
            fine_j = J >> SKIP_FINEST;
        } else {
            skipped = -1;
        }
        for (int q = 0; q < NSKIP && !skipped; q++) {
            int L = skip_levels[q];
            if (L >= sw->levels)
                continue;
            int bi = I >> L, bj = J >> L, id = bj * sw->w[L] + bi;
            if (id == checked[q])
                continue;
            checked[q] = id;
            double sbx = gdx != 0.0 ? ((double)((bi + ax) << L) - ex) * igx : INFINITY;
            double sby = gdy != 0.0 ? ((double)((bj + ay) << L) - ey) * igy : INFINITY;
            double se = sbx < sby ? sbx : sby;
            se = se < s1 ? se : s1;
            double zl = ez + lw->slope * (lw->slope >= 0.0 ? s : se);
            if ((double)sw->mx[L][id] >= zl)
                continue;
            lw->cells++;
            if (se >= s1)
                return s1;
            s = se;
            if (sbx < sby) {
                I = ax ? (bi + 1) << L : (bi << L) - 1;
                J = clampi((int)floor(ey + gdy * s), bj << L, ((bj + 1) << L) - 1);
            } else {
                J = ay ? (bj + 1) << L : (bj << L) - 1;
                I = clampi((int)floor(ex + gdx * s), bi << L, ((bi + 1) << L) - 1);
            }
            if (I < 0 || I > nx || J < 0 || J > ny)
                return s1;
            tmx = gdx != 0.0 ? ((double)(I + ax) - ex) * igx : INFINITY;
            tmy = gdy != 0.0 ? ((double)(J + ay) - ey) * igy : INFINITY;
            skipped = 1;
        }
        if (skipped > 0)
            continue;
        double so = tmx < tmy ? tmx : tmy;
        so = so < s1 ? so : s1;
        so = so > s ? so : s;
        float cmax = m0[(size_t)J * (size_t)(nx + 1) + (size_t)I];
        lw->cells++;
        { /* the cell SWEEP_PREFETCH cells on along the line: its corner max,
             heights and colours on their way into the cache (a miss there is
             most of a cell's cost on big grids) */
            double sa = so + pf_ds;
            int Ia = (int)(ex + gdx * sa), Ja = (int)(ey + gdy * sa);
            if ((unsigned)Ia < (unsigned)nx && (unsigned)Ja < (unsigned)ny) {
                size_t at = (size_t)Ja * (size_t)bw + (size_t)Ia;
                __builtin_prefetch(m0 + (size_t)Ja * (size_t)(nx + 1) + (size_t)Ia);
                __builtin_prefetch(sw->z + at);
                __builtin_prefetch(sw->z + at + bw);
                __builtin_prefetch(sw->lit + at);
                __builtin_prefetch(sw->lit + at + bw);
            }
        }
        int open = 0; /* the cell's patch along the line, set up on first use */
        double b0 = 0.0, B0 = 0.0, A = 0.0;
        while (lw->vi != lw->vend) {
            const double slope = lw->slope;
            if (slope > 0.0 && ez + slope * s > zmax)
                return s1; /* rising above everything here: this and all later rays */
            double zl = ez + slope * (slope >= 0.0 ? s : so);
            if ((double)cmax < zl)
                break;
            if (!open) {
                /* bilinear(s + sigma) = b0 + B0 sigma + A sigma^2 in this cell */
                const float *z0 = sw->z + (size_t)J * (size_t)bw + (size_t)I, *z1 = z0 + bw;
                double z00 = z0[0], z10 = z0[1], z01 = z1[0], z11 = z1[1];
                double fx0 = ex + gdx * s - (double)I, fy0 = ey + gdy * s - (double)J;
                double kx = z10 - z00, ky = z01 - z00, kk = z11 - z10 - z01 + z00;
                b0 = z00 + kx * fx0 + ky * fy0 + kk * fx0 * fy0;
                B0 = kx * gdx + ky * gdy + kk * (fx0 * gdy + fy0 * gdx);
                A = kk * gdx * gdy;
                open = 1;
            }
            double C = b0 - (ez + slope * s), B = B0 - slope, sig;
            int side = 0; /* 1: a side face, 2: the bottom face */
            if (C >= 0.0) {
                sig = 0.0;
                side = s == s0 && face >= 0; /* entering the block from the side */
            } else if (!first_root(A, B, C, so - s, &sig)) {
                break;
            }
            const double dxy = lw->dxy;
            double sh = s + sig, sn = near_m * dxy;
            sh = sh > sn ? sh : sn;
            if (side && ez + slope * s0 < 0.0) {
                /* below the block's base: it passes under, or rises into
                 * the bottom face */
                side = 2;
                sh = slope > 0.0 ? s0 - (ez + slope * s0) / slope : INFINITY;
                if (!(sh < s1))
                    sh = INFINITY;
            }
            uint32_t c;
            if (sh > far_m * dxy) {
                c = sky_rgb(sf, slope / sqrt(1.0 + slope * slope)) | SKY_CODE;
                lw->skies++;
            } else {
                if (side) { /* the faces are level 0's: its grid units */
                    const render_sweep *g0 = sw->lod_level ? sw->lod_base : sw;
                    double k = (double)(1 << sw->lod_level);
                    double bx = (ex + gdx * sh - sw->c0) * k + g0->c0;
                    double by = (ey + gdy * sh - sw->c0) * k + g0->c0;
                    c = side == 1 ? face_rgb(g0, face, bx, by, ez + slope * sh)
                                  : side_rgb(g0, bx, by);
                } else
                    c = hit_rgb(sw->lit, bw, I, J, ex + gdx * sh - (double)I,
                                ey + gdy * sh - (double)J);
                if (fogk > 0.0) { /* towards the horizon colour with distance */
                    double x = fogk * sh * sqrt(1.0 + slope * slope);
                    int fi = x < (double)SWEEP_FOG_LUT ? (int)x : SWEEP_FOG_LUT;
                    c = blend(sf->horizon, c, sf->fog_lut[fi]);
                }
                if (sf->hf_on)
                    c = hit_hfog(sf, c, sh, slope);
                c = lw->codes ? c | depth_code(sh / dxy) : c;
            }
            if (lw->vk > 1 && !sub_push(lw, &c)) {
                LW_SETUP_RAY(); /* the row's next sub-ray, from this cell */
                continue;
            }
            if (lw->vsub > 1) { /* the next row's rays, from this row's span */
                double span = (sh - lw->s_row) * (fabs(gdx) + fabs(gdy));
                lw->vk = span >= SWEEP_VSUB_SPAN ? lw->vsub : 1;
                lw->s_row = sh;
            }
            LW_OUT(lw->vi) = c;
            lw->vi += lw->step;
            smooth_run(lw);
            if (lw->vi == lw->vend)
                return s1;
            LW_SETUP_RAY(); /* (blocks are re-tried when the walk enters the next one) */
        }
        if (so >= s1)
            return s1;
        s = so;
        if (tmx < tmy) {
            I += si;
            tmx += tdx;
            if (I < 0 || I > nx)
                return s1;
        } else {
            J += sj;
            tmy += tdy;
            if (J < 0 || J > ny)
                return s1;
        }
    }
}

/* The set's tiles along the line, nearest first: each walked from where the
 * line enters it (cells of the lookup without a tile are passed). */
static void walk_set(line_walk *lw, const render_sweep_set *st, const double eye[3])
{
    const double gx = (eye[0] - st->x0) / st->cw, gy = (eye[1] - st->y0) / st->ch;
    const double ux = lw->hx / st->cw, uy = lw->hy / st->ch; /* cells per ground metre */
    const double o[2] = {gx, gy}, d[2] = {ux, uy}, lo[2] = {0.0, 0.0},
                 hi[2] = {(double)st->cx, (double)st->cy};
    double s = 0.0, t1;
    int entry;
    if (!clip_ground(o, d, lo, hi, &s, &t1, &entry))
        return;
    while (s < t1 && lw->vi != lw->vend) {
        if (lw->slope > 0.0 && eye[2] + lw->slope * s > st->zmax)
            return; /* above every tile from here on */
        /* the cell the line is in just after s (on a boundary: the next one) */
        double px = gx + ux * s, py = gy + uy * s;
        int ci = ux > 0.0 ? (int)floor(px) : (int)ceil(px) - 1;
        int cj = uy > 0.0 ? (int)floor(py) : (int)ceil(py) - 1;
        ci = clampi(ci, 0, st->cx - 1);
        cj = clampi(cj, 0, st->cy - 1);
        double ex_ = ux > 0.0 ? ((double)(ci + 1) - gx) / ux
                   : ux < 0.0 ? ((double)ci - gx) / ux : INFINITY;
        double ey_ = uy > 0.0 ? ((double)(cj + 1) - gy) / uy
                   : uy < 0.0 ? ((double)cj - gy) / uy : INFINITY;
        double cell_exit = ex_ < ey_ ? ex_ : ey_;
        int t = st->cell[(size_t)cj * (size_t)st->cx + (size_t)ci];
        if (t >= 0) {
            const render_sweep *sw = st->grid[t];
            double se = walk_grid(lw, sw, (eye[0] - sw->gx0) / sw->sx + sw->c0,
                                  (eye[1] - sw->gy0) / sw->sy + sw->c0, eye[2] - sw->gz0, s,
                                  INFINITY, 0);
            cell_exit = se > cell_exit ? se : cell_exit;
        }
        s = cell_exit > s ? cell_exit : nextafter(s, INFINITY);
    }
}

/* The walk of the line u = vu + g (v - vv) (region coordinates) for its
 * rows v0..v1, refined over rf's rows: sample v (colour, depth code in the
 * top byte) goes to out[(v - vbase) * ostride]. */
static void walk_line(const sweep_job *jb, double g, int v0, int v1, const refine_rows *rf,
                      uint32_t *out, int vbase, size_t ostride, uint32_t worker)
{
    render_ctx *rc = jb->rc;
    const rframe *f = &rc->f;
    const sweep_frame *sf = &rc->sf;
    const sweep_region *r = &sf->r;
    line_walk lwv, *lw = &lwv;
    lw->sf = sf;
    lw->rlo = rf->lo;
    lw->rhi = rf->hi;
    lw->na = rf->na;
    lw->nb = rf->nb;
    lw->ulo = rf->ulo;
    lw->uhi = rf->uhi;
    lw->below = sky_below(sf);
    lw->codes = sf->recast;
    lw->lim = smooth_lim(sf->tol, lw->codes);
    lw->mean = 0;
    lw->out = out;
    lw->vbase = vbase;
    lw->ostride = ostride;
    /* Directions along the line are affine in the row: d(v) = dA + v dB
     * (v the row centre), with d . fwd = 1. */
    double xa, ya, xb, yb, dA[3], dB[3], d1[3];
    region_to_px(r, f->w, f->h, r->vu + g * (0.5 - r->vv), 0.5, &xa, &ya);
    region_to_px(r, f->w, f->h, r->vu + g * (1.5 - r->vv), 1.5, &xb, &yb);
    pixel_dir(f, jb, xa, ya, dA);
    pixel_dir(f, jb, xb, yb, d1);
    for (int i = 0; i < 3; i++) {
        dB[i] = d1[i] - dA[i];
        dA[i] -= 0.5 * dB[i];
    }
    /* the plane's horizontal direction, from the crossing farthest from V */
    double vf = (double)v1 + 0.5;
    double hx = dA[0] + vf * dB[0], hy = dA[1] + vf * dB[1], hl = sqrt(hx * hx + hy * hy);
    if (hl < 1e-300) {
        hx = 1.0;
        hy = 0.0;
    } else {
        hx /= hl;
        hy /= hl;
    }
    lw->hx = hx;
    lw->hy = hy;
    /* horizontal run per unit d: dxy(v) = pA + v pB (exactly affine on the plane) */
    lw->pA = dA[0] * hx + dA[1] * hy;
    lw->pB = dB[0] * hx + dB[1] * hy;
    lw->zA = dA[2];
    lw->zB = dB[2];
    lw->near_m = f->near_m;
    lw->far_m = f->far_m;
    lw->fogk = (double)f->fog * SWEEP_FOG_STEPS; /* LUT steps per metre */
    lw->step = sf->nadir ? 1 : -1;
    lw->vi = sf->nadir ? v0 : v1;
    lw->vend = sf->nadir ? v1 + 1 : v0 - 1;
    lw->cells = lw->skies = 0;
    lw->slope = 0.0;
    lw->dxy = 1.0;
    lw->vsub = lw->vk = sf->vsub > 1 ? sf->vsub : 1; /* the first row: no span known */
    lw->vj = 0;
    lw->acc = lw->code0 = 0;
    lw->s_row = 0.0;
    for (int j = 0; j < lw->vk; j++) /* rows are walked in increasing elevation */
        lw->voff[j] = sf->nadir ? (j + 0.5) / lw->vk : 1.0 - (j + 0.5) / lw->vk;
    lw->voff[4] = 0.5;
    smooth_run(lw);
    if (lw->vi != lw->vend) {
        LW_SETUP_RAY();
        if (sf->set)
            walk_set(lw, sf->set, sf->eye);
        else if (!sf->lod_n)
            walk_grid(lw, sf->sw, sf->ex, sf->ey, sf->ez, 0.0, INFINITY, 1);
        else /* level l over [lod_s[l], lod_s[l + 1]), the pending ray carried across;
                the levels' colours of the line's azimuth (sweep_lod.h) */
            for (int l = 0, dir = sweep_lod_dir(lw->hx, lw->hy);
                 l <= sf->lod_n && lw->vi != lw->vend; l++)
                walk_grid(lw, sweep_lod_grid(sf->sw, l, dir), sf->lod_ex[l], sf->lod_ey[l],
                          sf->ez, sf->lod_s[l], sf->lod_s[l + 1], 1);
    }
    if (lw->vj != 0 && lw->vi != lw->vend) { /* a row whose sub-rays began: the rest see sky */
        uint32_t c;
        do {
            LW_SETUP_RAY();
            c = sky_rgb(sf, lw->slope / sqrt(1.0 + lw->slope * lw->slope)) | SKY_CODE;
            lw->skies++;
        } while (!sub_push(lw, &c));
        LW_OUT(lw->vi) = c;
        lw->vi += lw->step;
    }
    lw->vk = 1; /* whole rows of sky: their centre (the sky is smooth) */
    /* the rows left: refined rows' means, sky elsewhere */
    while (lw->vi != lw->vend) {
        int vi = lw->vi, step = lw->step;
        if (vi >= lw->rlo && vi <= lw->rhi) {
            smooth_run(lw);
            if (lw->vi == vi) { /* not smooth: its own sky */
                LW_SETUP_RAY();
                LW_OUT(vi) = sky_rgb(sf, lw->slope / sqrt(1.0 + lw->slope * lw->slope)) | SKY_CODE;
                lw->skies++;
                lw->vi += step;
            }
            continue;
        }
        /* a run of rows outside the refined ones: sky, two at a time */
        int end = lw->vend;
        if (step > 0 && vi < lw->rlo && lw->rlo <= lw->rhi)
            end = lw->rlo < end ? lw->rlo : end;
        else if (step < 0 && vi > lw->rhi && lw->rlo <= lw->rhi)
            end = lw->rhi > end ? lw->rhi : end;
        int n = step > 0 ? end - vi : vi - end;
        sky_run(lw, vi, n);
        lw->skies += (uint64_t)n;
        lw->vi = end;
    }
    rc->wsteps[(size_t)worker * 8] += lw->cells;
    rc->wsteps[(size_t)worker * 8 + 1] += lw->skies;
}
#undef LW_SETUP_RAY
#undef LW_OUT
#undef OUT

static void line_job(void *ctx, uint32_t grp, uint32_t worker)
{
    const sweep_job *jb = ctx;
    /* pass 0: every line; -n: every n-th line; n > 0: the lines between
     * every 2n-th, refined (n, then n / 2, ... down to 1, within the group:
     * a line's neighbours are the group's own lines or the next group's
     * first, walked in the pass before). A group's refinement runs on one
     * worker while its samples are in that core's cache. */
    int k0 = (int)grp * SWEEP_GROUP, k1 = k0 + SWEEP_GROUP, kn = jb->rc->sf.r.k;
    int pass = jb->rc->sf.pass;
    k1 = k1 < kn ? k1 : kn;
    if (pass <= 0) {
        int inc = pass < 0 ? -pass : 1;
        for (int k = k0; k < k1; k += inc)
            line_one(jb, (uint32_t)k, 0, worker);
        return;
    }
    for (int h = pass; h >= 1; h /= 2)
        for (int k = k0 + h; k < k1; k += 2 * h)
            line_one(jb, (uint32_t)k, h, worker);
}

/* One line pass (sweep_frame.pass) of the region on p (NULL: inline). */
static void run_lines(sweep_job *jb, pool *p, int pass)
{
    sweep_frame *sf = &jb->rc->sf;
    uint32_t groups = (uint32_t)((sf->r.k + SWEEP_GROUP - 1) / SWEEP_GROUP);
    sf->pass = pass;
    pool_run(p, line_job, jb, groups);
}

/* Samples of lines k0 and k0 + 1 on the row: from lr (the row in line
 * order) or from the buffer (row: line 0's sample, lines gstride apart). */
static inline void line_pair(const uint32_t *lr, const uint32_t *row, size_t gstride,
                             unsigned k0, uint32_t *a, uint32_t *b)
{
    if (lr) {
        *a = lr[k0];
        *b = lr[k0 + 1];
        return;
    }
    *a = row[(size_t)k0 * gstride];
    *b = row[(size_t)(k0 + 1) * gstride];
}

/* A row job's inputs beyond the row: its samples in line order (lr, from
 * row_block; NULL: read the buffer), the lines [klo, khi] outside which
 * every line holds sky_below on the block's rows (a pixel whose two lines
 * both lie outside is that colour: no sample is read), and where the
 * pixels go: the image row (regions 0, 1: scr NULL) or scr[u] as 0x00BBGGRR
 * (regions 2, 3: row_block writes the columns); *ua > *ub: no pixel. */
typedef struct row_io {
    const uint32_t *lr;
    int klo, khi;
    uint32_t *scr;
    int ua, ub;
} row_io;

/* Pool job: one region row (vi) resolved into its pixels from the lines'
 * samples, then its re-cast pixels walked. Long (~200 lines) because its
 * phases (ownership, the resample four pixels at a time, the tail, the
 * re-cast) share the row's mapping and output locals. */
static void row_job(const sweep_job *jb, uint32_t vi, row_io *io, uint32_t worker)
{
    render_ctx *rc = jb->rc;
    const rframe *f = &rc->f;
    const sweep_frame *sf = &rc->sf;
    const sweep_region *r = &sf->r;
    io->ua = 1, io->ub = 0;
    /* Ownership is decided in pixel coordinates, with the same numbers in
     * every region: pixel centre (x, y), dx = x - Vx, dy = y - Vy; below V
     * (region 0): dy >= 0 and |dx| <= dy; above (1): dy < 0 and |dx| <= -dy;
     * right (2) / left (3): |dy| < |dx|. Exclusive and complete. */
    double dvp; /* the pixel-coordinate distance from V along v */
    switch (r->id) {
    case 0: dvp = (double)vi + 0.5 - sf->vy; break;
    case 1: dvp = sf->vy - ((double)(f->h - 1 - (int)vi) + 0.5); break;
    case 2: dvp = (double)vi + 0.5 - sf->vx; break;
    default: dvp = sf->vx - ((double)(f->w - 1 - (int)vi) + 0.5); break;
    }
    const double vup = r->id < 2 ? sf->vx : sf->vy; /* V along u (u is not mirrored) */
    if (r->id == 0 ? dvp < 0.0 : dvp <= 0.0)
        return;
    int strict = r->id >= 2;
    double a = ceil(vup - dvp - 0.5) - 1.0, b = floor(vup + dvp - 0.5) + 1.0;
    int u0 = a < 0.0 ? 0 : (a > (double)r->wu ? r->wu : (int)a);
    int u1 = b > (double)(r->wu - 1) ? r->wu - 1 : (b < -1.0 ? -1 : (int)b);
    while (u0 <= u1 && (strict ? fabs((double)u0 + 0.5 - vup) >= dvp
                               : fabs((double)u0 + 0.5 - vup) > dvp))
        u0++;
    while (u0 <= u1 && (strict ? fabs((double)u1 + 0.5 - vup) >= dvp
                               : fabs((double)u1 + 0.5 - vup) > dvp))
        u1--;
    if (u0 > u1)
        return;
    io->ua = u0, io->ub = u1;
    double dv = (double)vi + 0.5 - r->vv; /* the same in region coordinates */
    if (dv < 1e-9)
        dv = 0.0; /* the pixel at V: every line passes through it */
    /* line index at pixel u in 1/256 steps: kf = c0 + u c1 */
    double c0, c1;
    if (dv > 0.0) {
        double q = (r->vref - r->vv) / dv;
        c0 = (r->vu + (0.5 - r->vu) * q - r->x0) / r->dx * 256.0 + 0.5;
        c1 = q / r->dx * 256.0;
    } else {
        c0 = (r->vu - r->x0) / r->dx * 256.0 + 0.5;
        c1 = 0.0;
    }
    const uint32_t *lr = io->lr;
    const uint32_t *row = sf->buf + vi;
    const size_t gstride = (size_t)r->hv;
    const unsigned kmax = (unsigned)r->k - 2;
    /* pixels whose lines k0, k0 + 1 both lie outside [klo, khi] */
    const int kl1 = io->klo - 1, kh = io->khi;
    const uint32_t below = sky_below(sf) & 0xFFFFFFu;
    uint32_t *scr = io->scr;
    uint8_t *o = NULL;
    if (!scr)
        o = f->rgb + (size_t)(r->id == 0 ? (int)vi : f->h - 1 - (int)vi) * f->stride +
            (size_t)u0 * 3;
    uint8_t *const o_first = o;
    int ui = u0;
    if (io->klo > io->khi) { /* no line is live on the row: every pixel is sky_below */
        if (scr) {
            fill_u32(scr + u0, below, (size_t)(u1 - u0) + 1);
            return;
        }
        const uint32_t bw3[3] = {below | below << 24, below >> 8 | below << 16,
                                 below >> 16 | below << 8};
        for (; ui + 3 <= u1; ui += 4, o += 12)
            memcpy(o, bw3, 12);
        for (; ui <= u1; ui++, o += 3)
            memcpy(o, bw3, 3);
        return;
    }
#if defined(__SSE2__)
    /* four pixels at a time: 16-bit lane blends; rows (regions 0, 1) store
     * 12 bytes as three words */
    const __m128i zero = _mm_setzero_si128(), c256 = _mm_set1_epi16(256),
                  half = _mm_set1_epi16(128);
    const __m128d step2 = _mm_set1_pd(2.0 * c1), lane = _mm_set_pd(c1, 0.0);
    const __m128i kmaxv = _mm_set1_epi32((int)kmax), wmask = _mm_set1_epi32(255);
    const __m128i kl1v = _mm_set1_epi32(kl1), khv = _mm_set1_epi32(kh);
    const __m128i belowv = _mm_set1_epi32((int)below);
    const uint32_t bw3[3] = {below | below << 24, below >> 8 | below << 16, below >> 16 | below << 8};
    for (; ui + 3 <= u1; ui += 4) {
        __m128d ka = _mm_add_pd(_mm_set1_pd(c0 + (double)ui * c1), lane);
        __m128i kv = _mm_unpacklo_epi64(_mm_cvttpd_epi32(ka),
                                        _mm_cvttpd_epi32(_mm_add_pd(ka, step2)));
        /* k0 = min(kf >> 8, kmax), and line k0 + 1 */
        __m128i k0v = _mm_srli_epi32(kv, 8);
        __m128i gt = _mm_cmpgt_epi32(k0v, kmaxv);
        k0v = _mm_or_si128(_mm_and_si128(gt, kmaxv), _mm_andnot_si128(gt, k0v));
        __m128i out4 = _mm_or_si128(_mm_cmplt_epi32(k0v, kl1v), _mm_cmpgt_epi32(k0v, khv));
        if (_mm_movemask_ps(_mm_castsi128_ps(out4)) == 15) { /* four sky_below pixels */
            if (scr)
                _mm_storeu_si128((__m128i *)(void *)(scr + ui), belowv);
            else {
                memcpy(o, bw3, 12);
                o += 12;
            }
            continue;
        }
        __m128i A, B;
        if (lr) { /* lines k0 and k0 + 1 side by side: one 8-byte load a pixel */
            uint32_t kk[4];
            _mm_storeu_si128((__m128i *)kk, k0v);
            __m128 l01 = _mm_castsi128_ps(_mm_unpacklo_epi64(
                _mm_loadl_epi64((const __m128i *)(const void *)(lr + kk[0])),
                _mm_loadl_epi64((const __m128i *)(const void *)(lr + kk[1]))));
            __m128 l23 = _mm_castsi128_ps(_mm_unpacklo_epi64(
                _mm_loadl_epi64((const __m128i *)(const void *)(lr + kk[2])),
                _mm_loadl_epi64((const __m128i *)(const void *)(lr + kk[3]))));
            A = _mm_castps_si128(_mm_shuffle_ps(l01, l23, _MM_SHUFFLE(2, 0, 2, 0)));
            B = _mm_castps_si128(_mm_shuffle_ps(l01, l23, _MM_SHUFFLE(3, 1, 3, 1)));
        } else { /* lines gstride apart in the buffer */
            uint32_t kk[4];
            _mm_storeu_si128((__m128i *)kk, k0v);
            const uint32_t *p0 = row + (size_t)kk[0] * gstride, *p1 = row + (size_t)kk[1] * gstride,
                           *p2 = row + (size_t)kk[2] * gstride, *p3 = row + (size_t)kk[3] * gstride;
            A = _mm_set_epi32((int)p3[0], (int)p2[0], (int)p1[0], (int)p0[0]);
            B = _mm_set_epi32((int)p3[gstride], (int)p2[gstride], (int)p1[gstride],
                              (int)p0[gstride]);
        }
        /* weights kf & 255 as w0 w0 w1 w1 w2 w2 w3 w3 */
        __m128i w4 = _mm_and_si128(kv, wmask);
        __m128i W = _mm_unpacklo_epi16(_mm_packs_epi32(w4, w4), _mm_packs_epi32(w4, w4));
        __m128i Wlo = _mm_unpacklo_epi16(W, W), Whi = _mm_unpackhi_epi16(W, W);
        __m128i lo = _mm_add_epi16(
            _mm_add_epi16(_mm_mullo_epi16(_mm_unpacklo_epi8(A, zero), _mm_sub_epi16(c256, Wlo)),
                          _mm_mullo_epi16(_mm_unpacklo_epi8(B, zero), Wlo)),
            half);
        __m128i hi = _mm_add_epi16(
            _mm_add_epi16(_mm_mullo_epi16(_mm_unpackhi_epi8(A, zero), _mm_sub_epi16(c256, Whi)),
                          _mm_mullo_epi16(_mm_unpackhi_epi8(B, zero), Whi)),
            half);
        __m128i pv = _mm_packus_epi16(_mm_srli_epi16(lo, 8), _mm_srli_epi16(hi, 8));
        /* the lanes whose lines were not transposed: sky_below */
        pv = _mm_or_si128(_mm_and_si128(out4, belowv), _mm_andnot_si128(out4, pv));
        if (scr) {
            _mm_storeu_si128((__m128i *)(void *)(scr + ui), pv);
            continue;
        }
        if (ui + 4 <= u1) {
            /* p0 | p1 << 24 and p2 | p3 << 24 in the two 64-bit lanes, stored
             * 8 bytes each at o and o + 6: the 2 bytes past the 12 land on
             * pixel ui + 4 of this row, which is written after */
            __m128i y = _mm_or_si128(
                _mm_and_si128(pv, _mm_set_epi32(0, 0xFFFFFF, 0, 0xFFFFFF)),
                _mm_and_si128(_mm_srli_epi64(pv, 8), _mm_set_epi32(0xFFFF, (int)0xFF000000u, 0xFFFF,
                                                                   (int)0xFF000000u)));
            _mm_storel_epi64((__m128i *)(void *)o, y);
            _mm_storel_epi64((__m128i *)(void *)(o + 6), _mm_unpackhi_epi64(y, y));
            o += 12;
            continue;
        }
        uint32_t px[4];
        _mm_storeu_si128((__m128i *)px, pv);
        uint32_t w3[3] = {(px[0] & 0xFFFFFFu) | (px[1] << 24),
                          ((px[1] >> 8) & 0xFFFFu) | (px[2] << 16),
                          ((px[2] >> 16) & 0xFFu) | (px[3] << 8)};
        memcpy(o, w3, 12);
        o += 12;
    }
#endif
    for (; ui <= u1; ui++) {
        /* kf >= 1 line by construction (x0 sits 1.5 lines below the lowest) */
        unsigned kf = (unsigned)(c0 + (double)ui * c1);
        unsigned k0 = kf >> 8, wb = kf & 255u;
        k0 = k0 > kmax ? kmax : k0;
        uint32_t c;
        if ((int)k0 < kl1 || (int)k0 > kh) {
            c = below;
        } else {
            uint32_t sa, sb;
            line_pair(lr, row, gstride, k0, &sa, &sb);
            c = blend(sa, sb, wb);
        }
        if (scr) {
            scr[ui] = c;
            continue;
        }
        o[0] = (uint8_t)(c & 255);
        o[1] = (uint8_t)((c >> 8) & 255);
        o[2] = (uint8_t)((c >> 16) & 255);
        o += 3;
    }
    /* Re-cast (sf->recast > 0): a pixel between two lines whose hits lie at
     * depths recast or more codes apart (a silhouette), or sky next to
     * terrain, is not their blend: its own ray (the line through V and its
     * centre, this row only) is walked. */
    const uint32_t codes = sf->recast;
    if (!codes || dv <= 0.0)
        return;
    const refine_rows none = {1, 0, NULL, NULL, INT_MIN, INT_MAX};
    for (ui = u0; ui <= u1; ui++) {
        unsigned kf = (unsigned)(c0 + (double)ui * c1);
        unsigned k0 = kf >> 8;
        k0 = k0 > kmax ? kmax : k0;
        if ((int)k0 < kl1 || (int)k0 > kh)
            continue; /* sky_below on both lines */
        uint32_t ca, cb;
        line_pair(lr, row, gstride, k0, &ca, &cb);
        ca >>= 24;
        cb >>= 24;
        uint32_t dc = ca > cb ? ca - cb : cb - ca;
        if (dc < codes && (ca == 255u) == (cb == 255u))
            continue;
        uint32_t c;
        walk_line(jb, ((double)ui + 0.5 - r->vu) / dv, (int)vi, (int)vi, &none, &c, (int)vi, 0,
                  worker);
        if (scr) {
            scr[ui] = c & 0xFFFFFFu;
            continue;
        }
        o = o_first + (size_t)(ui - u0) * 3;
        o[0] = (uint8_t)(c & 255);
        o[1] = (uint8_t)((c >> 8) & 255);
        o[2] = (uint8_t)((c >> 16) & 255);
    }
}

/* Pool job: rows SWEEP_ROWS blk .. of the region. Their samples of the
 * lines [klo - 1, khi + 1] (those that are not sky_below on every row of
 * the block, and their neighbours) are first transposed into the worker's
 * rows in line order (4 lines x 4 rows a step), then each row is resolved
 * (row_job); a column region's rows (image columns) go to the worker's
 * pixel rows first and are written across, four pixels an image row. */
static void row_block(void *ctx, uint32_t blk, uint32_t worker)
{
    const sweep_job *jb = ctx;
    render_ctx *rc = jb->rc;
    const rframe *f = &rc->f;
    const sweep_frame *sf = &rc->sf;
    const sweep_region *r = &sf->r;
    const uint32_t v0 = blk * SWEEP_ROWS;
    const uint32_t n = (uint32_t)r->hv - v0 < SWEEP_ROWS ? (uint32_t)r->hv - v0 : SWEEP_ROWS;
    const size_t ln = lr_entries(rc->d.max_w, rc->d.max_h); /* entries a row */
    uint32_t *const base = rc->swline + (size_t)worker * rc->swline_n;
    const size_t pn = px_entries(rc->d.max_w, rc->d.max_h);
    uint32_t *const pix = base + SWEEP_ROWS * ln;
    /* the lines live on the block's rows */
    int klo = 0, khi = r->k - 1;
    if (r->k <= sf->nrows) {
        const int32_t *live = line_live(sf);
        const int32_t va = (int32_t)v0, vb = (int32_t)(v0 + n - 1);
        klo = r->k, khi = -1;
        int k = 0;
#if defined(__SSE2__)
        /* four lines a step: live[2k] <= vb and live[2k + 1] >= va */
        const __m128i vbv = _mm_set1_epi32(vb), vav = _mm_set1_epi32(va);
        for (; k + 4 <= r->k; k += 4) {
            __m128 p = _mm_loadu_ps((const float *)(const void *)(live + 2 * k));
            __m128 q = _mm_loadu_ps((const float *)(const void *)(live + 2 * k + 4));
            __m128i lo = _mm_castps_si128(_mm_shuffle_ps(p, q, _MM_SHUFFLE(2, 0, 2, 0)));
            __m128i hi = _mm_castps_si128(_mm_shuffle_ps(p, q, _MM_SHUFFLE(3, 1, 3, 1)));
            int m = _mm_movemask_ps(_mm_castsi128_ps(_mm_andnot_si128(
                _mm_or_si128(_mm_cmpgt_epi32(lo, vbv), _mm_cmplt_epi32(hi, vav)),
                _mm_set1_epi32(-1))));
            if (m) {
                int first = m & 1 ? 0 : m & 2 ? 1 : m & 4 ? 2 : 3;
                int last = m & 8 ? 3 : m & 4 ? 2 : m & 2 ? 1 : 0;
                klo = klo < r->k ? klo : k + first;
                khi = k + last;
            }
        }
#endif
        for (; k < r->k; k++)
            if (live[2 * k] <= vb && live[2 * k + 1] >= va) {
                klo = k < klo ? k : klo;
                khi = k;
            }
    }
    uint32_t *lr = NULL;
    if ((size_t)r->k + SWEEP_GROUP <= ln) {
        lr = base;
        const size_t hv = (size_t)r->hv;
        size_t k = klo > 1 ? (size_t)(klo - 1) : 0;
        const size_t kn = khi + 2 < r->k ? (size_t)(khi + 2) : (size_t)r->k;
        const uint32_t *b = sf->buf + v0;
#if defined(__SSE2__)
        _Static_assert(SWEEP_ROWS == 4, "the transpose below is 4 x 4");
        if (n == SWEEP_ROWS)
            for (; k + 4 <= kn; k += 4) {
                __m128 a0 = _mm_loadu_ps((const float *)(const void *)(b + k * hv));
                __m128 a1 = _mm_loadu_ps((const float *)(const void *)(b + (k + 1) * hv));
                __m128 a2 = _mm_loadu_ps((const float *)(const void *)(b + (k + 2) * hv));
                __m128 a3 = _mm_loadu_ps((const float *)(const void *)(b + (k + 3) * hv));
                _MM_TRANSPOSE4_PS(a0, a1, a2, a3);
                _mm_storeu_ps((float *)(void *)(lr + k), a0);
                _mm_storeu_ps((float *)(void *)(lr + ln + k), a1);
                _mm_storeu_ps((float *)(void *)(lr + 2 * ln + k), a2);
                _mm_storeu_ps((float *)(void *)(lr + 3 * ln + k), a3);
            }
#endif
        for (; k < kn; k++)
            for (uint32_t j = 0; j < n; j++)
                lr[j * ln + k] = b[k * hv + j];
    }
    const int cols = r->id >= 2;
    row_io io[SWEEP_ROWS];
    for (uint32_t j = 0; j < n; j++) {
        io[j].lr = lr ? lr + j * ln : NULL;
        io[j].klo = klo;
        io[j].khi = khi;
        io[j].scr = cols ? pix + j * pn : NULL;
        row_job(jb, v0 + j, &io[j], worker);
    }
    if (!cols)
        return;
    /* image columns x_j = v0 + j (region 2) or w - 1 - v0 - j (region 3),
     * pixel u of row j at image row u: four pixels side by side where all
     * four rows have one */
    int ca = r->wu, cb = -1; /* the rows' common pixels */
    if (n == SWEEP_ROWS) {
        ca = io[0].ua, cb = io[0].ub;
        for (uint32_t j = 1; j < n; j++) {
            ca = io[j].ua > ca ? io[j].ua : ca;
            cb = io[j].ub < cb ? io[j].ub : cb;
        }
    }
    for (uint32_t j = 0; j < n; j++) {
        const uint32_t *pj = pix + j * pn;
        int x = r->id == 2 ? (int)(v0 + j) : f->w - 1 - (int)(v0 + j);
        uint8_t *o = f->rgb + (size_t)x * 3;
        for (int u = io[j].ua; u <= io[j].ub; u++) {
            if (u == ca && ca <= cb) { /* the common run: written below */
                u = cb;
                continue;
            }
            uint8_t *q = o + (size_t)u * f->stride;
            q[0] = (uint8_t)(pj[u] & 255);
            q[1] = (uint8_t)((pj[u] >> 8) & 255);
            q[2] = (uint8_t)((pj[u] >> 16) & 255);
        }
    }
    if (ca > cb)
        return;
    const uint32_t *p0 = pix, *p1 = pix + pn, *p2 = pix + 2 * pn, *p3 = pix + 3 * pn;
    if (r->id == 3) { /* x descends with j: the leftmost pixel is row 3's */
        const uint32_t *t = p0;
        p0 = p3, p3 = t;
        t = p1, p1 = p2, p2 = t;
    }
    int x0 = r->id == 2 ? (int)v0 : f->w - 1 - (int)(v0 + 3);
    uint8_t *o = f->rgb + (size_t)ca * f->stride + (size_t)x0 * 3;
    for (int u = ca; u <= cb; u++, o += f->stride) {
        uint32_t a = p0[u], b = p1[u], c = p2[u], d = p3[u];
        uint32_t w3[3] = {(a & 0xFFFFFFu) | (b << 24), ((b >> 8) & 0xFFFFu) | (c << 16),
                          ((c >> 16) & 0xFFu) | (d << 8)};
        memcpy(o, w3, 12);
    }
}

void render_sweep_run(render_ctx *rc, pool *p, const render_sweep *sw,
                      const render_sweep_set *set, const camera *c, double spacing, int tol,
                      int recast, double lod, int vsub, uint64_t *steps, uint64_t *miss)
{
    rframe *f = &rc->f;
    sweep_frame *sf = &rc->sf;
    sweep_job jb;
    jb.rc = rc;
    for (int i = 0; i < 3; i++) {
        jb.fw[i] = c->fwd[i];
        jb.rt[i] = c->right[i];
        jb.up[i] = c->up[i];
    }
    if (set)
        sw = set->grid[0];
    sf->sw = sw;
    sf->set = set;
    for (int i = 0; i < 3; i++)
        sf->eye[i] = c->eye[i];
    size_t nr = range_lines(rc->d.max_w, rc->d.max_h), cap = rc->swcap - 4 * nr; /* the rows and live pairs after the samples */
    sf->buf = rc->swbuf;
    sf->rows = (int32_t *)(rc->swbuf + cap);
    sf->nrows = (int32_t)nr;
    sf->tol = tol > 0 ? (uint32_t)tol : 0u;
    sf->recast = recast > 0 ? (uint32_t)recast : 0u;
    sf->vsub = vsub > 1 ? (vsub < 4 ? vsub : 4) : 1;
    sf->wsteps = rc->wsteps;
    double zf = c->fwd[2];
    if (fabs(zf) < 1e-12)
        zf = zf > 0.0 ? 1e-12 : -1e-12;
    double av = c->right[2] / ((double)f->tx * zf), bv = c->up[2] / ((double)f->ty * zf);
    sf->vx = (av + 1.0) * 0.5 * f->w;
    sf->vy = (1.0 - bv) * 0.5 * f->h;
    sf->nadir = zf < 0.0;
    sf->ex = (c->eye[0] - sw->gx0) / sw->sx + sw->c0;
    sf->ey = (c->eye[1] - sw->gy0) / sw->sy + sw->c0;
    sf->ez = c->eye[2] - sw->gz0;
    /* Level per footprint: a pixel subtends ~2 tx / w radians (at the
     * centre) and lines are up to `spacing` pixels apart, so the footprint
     * at ground distance s is s 2 tx spacing / w; level l (posts 2^l
     * level-0 spacings apart) from where 2^l spacings <= lod footprints. */
    _Static_assert(SWEEP_LOD_MAX + 2 <= (int)(sizeof sf->lod_s / sizeof sf->lod_s[0]),
                   "sweep_frame's level tables");
    sf->lod_n = !set && lod > 0.0 ? sw->lod_n : 0;
    sf->lod_s[0] = 0.0;
    sf->lod_ex[0] = sf->ex;
    sf->lod_ey[0] = sf->ey;
    if (sf->lod_n) {
        double ax = (double)f->tx / f->w, ay = (double)f->ty / f->h;
        double ang = 2.0 * (ax > ay ? ax : ay) * spacing; /* radians a line spacing */
        double p0 = sw->sx > sw->sy ? sw->sx : sw->sy;
        for (int l = 1; l <= sf->lod_n; l++) {
            const render_sweep *g = &sw->lod[l - 1];
            sf->lod_s[l] = ldexp(p0, l) / (lod * ang);
            sf->lod_ex[l] = ldexp(sf->ex - sw->c0, -l) + g->c0;
            sf->lod_ey[l] = ldexp(sf->ey - sw->c0, -l) + g->c0;
        }
    }
    sf->lod_s[sf->lod_n + 1] = INFINITY;
    for (int w = 0; w < rc->d.workers; w++)
        rc->wsteps[(size_t)w * 8] = rc->wsteps[(size_t)w * 8 + 1] = 0;
    sf->hf_on = f->hf_a > 0.0f;
    if (f->fog > 0.0f || sf->hf_on) { /* transmittance exp(-x) in 1/256, x in 1/SWEEP_FOG_STEPS */
        const float hz[3] = {SKY_HORIZON_R, SKY_HORIZON_G, SKY_HORIZON_B};
        sf->horizon = shade_pack_rgb(hz);
        for (int i = 0; i <= SWEEP_FOG_LUT; i++)
            sf->fog_lut[i] =
                (uint16_t)(expf(-((float)i + 0.5f) / (float)SWEEP_FOG_STEPS) * 256.0f + 0.5f);
        sf->fog_lut[SWEEP_FOG_LUT] = 0;
    }
    if (sf->hf_on) { /* height fog: its g table and the sky table with it */
        sf->hf_rgb = shade_pack_rgb(f->hf_rgb);
        sf->hf_a = f->hf_a;
        sf->hf_b = f->hf_b;
        for (int i = 0; i <= SWEEP_HFOG_LUT; i++) {
            float x = (float)i * (32.0f / SWEEP_HFOG_LUT) - 16.0f;
            sf->hf_g[i] = fabsf(x) < 1e-4f ? 1.0f - 0.5f * x : -expm1f(-x) / x;
        }
        const render_sweep *ssw = sf->sw;
        for (int i = 0; i <= SWEEP_SKY_FOG_LUT; i++) {
            float k = (float)i / SWEEP_SKY_FOG_LUT;
            float T = expf(-render_fog_sky_tau(f->hf_a, f->hf_b, k * k));
            sf->skyf[i] = blend(sf->hf_rgb, ssw->sky[i], (uint32_t)(T * 256.0f + 0.5f));
        }
    }
    for (int id = 0; id < 4; id++) {
        if (!region_setup(sf, f, id, cap, spacing))
            continue;
        /* refining: every SWEEP_REFINE-th line, then the lines halfway
         * between, down to every line; else every line at once */
        if (sf->tol > 0 && sf->r.k <= sf->nrows) {
            run_lines(&jb, p, -SWEEP_REFINE);
            if (SWEEP_REFINE > 1)
                run_lines(&jb, p, SWEEP_REFINE / 2);
        } else {
            run_lines(&jb, p, 0);
        }
        uint32_t blocks = (uint32_t)((sf->r.hv + SWEEP_ROWS - 1) / SWEEP_ROWS);
        pool_run(p, row_block, &jb, blocks);
    }
    for (int w = 0; w < rc->d.workers; w++) {
        *steps += rc->wsteps[(size_t)w * 8];
        *miss += rc->wsteps[(size_t)w * 8 + 1];
    }
}
