/* vtm_fill — the column fill of volume texture modeling (see vtm.c for the
 * pipeline): colours from the height ramp and the colour raster, then each
 * tile row's columns bottom to top, solid, band, empty; the band is the hard
 * step (no splat) or the splatted occupancy from the profile ring. Every
 * SIMD path does the same IEEE operations in the same order as the portable
 * code. Runs as pool jobs over bands of rows; each job writes only its rows
 * and its worker's scratch. */
#include "vtm_local.h"

#include "vmath.h"

#include <string.h>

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

void vtm_colour_init(tile_ctx *t)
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

/* q8 without branches (the band's clamps flip within a column): maxsd and
 * minsd with the constant first return it exactly when the ternaries do. */
static inline unsigned q8_band(double v)
{
#ifdef VTM_SSE2
    __m128d x = _mm_max_sd(_mm_setzero_pd(), _mm_set_sd(v));
    x = _mm_min_sd(_mm_set_sd(255.0), x);
    return (unsigned)_mm_cvttsd_si32(_mm_add_sd(x, _mm_set_sd(0.5)));
#else
    return q8(v);
#endif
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
    int b0 = blo - t->z0, top = b0, k = 0;
    double full = 1.0;
#ifdef VTM_SSE2
    /* the occupancy's running difference is a serial chain: a tight loop of
     * its own (drop[k] becomes full + extra[k]), then the quantization four
     * voxels at a time, off the chain (same operations per voxel) */
    for (int kk = 0; kk < n; kk++) {
        full -= drop[kk];
        drop[kk] = full + extra[kk];
    }
    __m128d c255 = _mm_set1_pd(255.0), half = _mm_set1_pd(0.5), zero = _mm_setzero_pd();
    __m128i vrgb = _mm_set1_epi32((int)rgb), izero = _mm_setzero_si128();
    for (; k + 4 <= n; k += 4) {
        __m128d x0 = _mm_mul_pd(c255, _mm_loadu_pd(drop + k));
        __m128d x1 = _mm_mul_pd(c255, _mm_loadu_pd(drop + k + 2));
        x0 = _mm_add_pd(_mm_min_pd(c255, _mm_max_pd(zero, x0)), half);
        x1 = _mm_add_pd(_mm_min_pd(c255, _mm_max_pd(zero, x1)), half);
        __m128i q = _mm_unpacklo_epi64(_mm_cvttpd_epi32(x0), _mm_cvttpd_epi32(x1));
        __m128i z = _mm_cmpeq_epi32(q, izero);
        __m128i vox = _mm_andnot_si128(z, _mm_or_si128(_mm_slli_epi32(q, 24), vrgb));
        _mm_storeu_si128((__m128i *)(void *)(col + b0 + k), vox);
        int nz = ~_mm_movemask_ps(_mm_castsi128_ps(z)) & 15; /* lanes with q > 0 */
        int hi = nz & 8 ? 4 : nz & 4 ? 3 : nz & 2 ? 2 : 1;
        top = nz ? b0 + k + hi : top;
    }
    for (; k < n; k++) {
        unsigned q = q8_band(255.0 * drop[k]);
        col[b0 + k] = q ? rgb | ((uint32_t)q << 24) : 0;
        top = q ? b0 + k + 1 : top;
    }
#else
    for (; k < n; k++) {
        full -= drop[k];
        unsigned q = q8_band(255.0 * (full + extra[k]));
        col[b0 + k] = q ? rgb | ((uint32_t)q << 24) : 0;
        top = q ? b0 + k + 1 : top;
    }
#endif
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

/* The hard fills' software pipeline: the colours and heights of columns
 * i0 + 8 .. i0 + 15 into slot c ^ 1 (while slot c is stored); returns the
 * columns at i0 (at most 8). */
VTM_AVX2_FN static inline int dense_next_avx2(const tile_ctx *t, int j, rows3 gr, int i0,
                                              int ramp, uint32_t rgb[2][8], int hb[2][8], int c)
{
    int nx = t->nx;
    if (i0 + 8 < nx)
        dense_prep_avx2(t, j, gr, i0 + 8, ramp, rgb[c ^ 1], hb[c ^ 1]);
    return nx - i0 < 8 ? nx - i0 : 8;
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
        int n = dense_next_avx2(t, j, gr, i0, ramp, rgb, hb, c);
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
        int n = dense_next_avx2(t, j, gr, i0, ramp, rgb, hb, c);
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
        vtm_row_ranges(t, j, worker, &lo, &blo, &bhi);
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

void vtm_fill_job(void *c, uint32_t jj, uint32_t worker)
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
                vtm_grid_row(t, gy, row);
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


void vtm_post_colours(const vtm_plan *pl, int J, int I0, int n, const double *c, const double *nr,
                      const double *sr, uint32_t *out)
{
    tile_ctx t;
    memset(&t, 0, sizeof t);
    t.pl = pl;
    t.col0 = I0;
    t.j0 = J;
    vtm_colour_init(&t);
    row_colours(&t, 0, 0, n, (rows3){c, nr, sr}, out);
}
