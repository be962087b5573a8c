/* posts_closed — the sweep grid's posts from the heights in closed form
 * (posts_closed.h). One pool pass over bands of rows (the
 * heights, their Gaussian blur, each column's iso height, colour, shades
 * and post), a second for posts off the column centres (sub > 1); arena
 * scratch only. */
#include "posts_closed.h"

#include <math.h>
#include <string.h>

#include "shade.h"
#include "util.h"
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

/* floor for |x| far below 2^31, without a libm call */
static inline int ifloor_d(double x)
{
    int i = (int)x;
    return i - (x < (double)i);
}

#define CB 32 /* column rows per job of the pass */
#define QRES 256 /* qd's table: samples a voxel */
#define QT_N ((2 * VTM_MAX_RADIUS + 3) * QRES)

typedef struct closed_ctx {
    const vtm_plan *pl;
    render_sweep *sw;
    int w, h, R, A;     /* level grid, splat radius, hv apron */
    size_t hvs;         /* hv row stride (doubles) */
    double *hv;         /* per worker: CB + 2R + 2 hv rows, posts I in [-A, w + A) */
    uint32_t *wcol;     /* per worker: w + 1 colours of one row */
    float *hb;          /* per worker: CB + 2R + 2 rows of hv's horizontal blur */
    double *hmn, *hmx;  /* per worker: CB + 2R + 2 rows of hv's minimum and maximum over
                           the 2R + 1 posts around each column (rough >= 0, R > 0) */
    float *hsw;         /* per worker: CB + 2 rows of the blurred height hs */
    float *hs;          /* h x w: hs, voxel units (sub > 1 only) */
    uint32_t *col;      /* h x w: vtm's post colours (sub > 1 only) */
    float *iso;         /* h x w: each column's iso height (voxel units) (sub > 1 only) */
    uint8_t *rgh;       /* h x w: 1 where the column took the exact splat (sub > 1 only) */
    int *tlo_x, *thi_x, *tlo_y, *thi_y; /* per column / row: its tile's [lo, hi] */
    int *tix, *tiy;                    /* per column / row: its tile's index */
    const int *tile_z0;                /* per tile: its lowest voxel (NULL: unbounded) */
    double g[2 * VTM_MAX_RADIUS + 1];
    double pk[2 * VTM_MAX_RADIUS + 4]; /* P at knots m = -R-1 .. R+2 */
    double ps[2 * (2 * VTM_MAX_RADIUS + 3)]; /* pr's segments m = -R-1 .. R+1: P(m), slope */
    double w2[(2 * VTM_MAX_RADIUS + 1) * (2 * VTM_MAX_RADIUS + 1)]; /* g(u) g(v) at v (2R + 1) + u */
    float qt[QT_N + 1]; /* qd at t = -R - 1 + i / QRES, i in [0, qn] */
    float qp[2 * (QT_N + QRES + 1)]; /* qt[i], qt[i - QRES] (clamped) for i in [0, qn + QRES] */
    int qn;
    double rough;
    float thr;
    float sun[3];
    double isx, isy, idz; /* to_local's diagonal */
    double gz0m;          /* the grid's gz0, metres */
} closed_ctx;

/* vtm's vertical profile P(t) (the density of a flat column of height hv at
 * voxel k, t = hv - k), quantized as the voxels are. pk holds P at the
 * knots -R - 1 .. R + 2 (0 at the first two, 1 at the last two), so the
 * saturated ends need no branch. */
static inline float qd(const closed_ctx *c, double t)
{
    int R = c->R;
    if (R == 0)
        return t >= 0.5 ? 255.0f : 0.0f; /* hard fill: k < floor(hv + 0.5) */
    int m = ifloor_d(t);
    double f = t - m;
    m = m < -R - 1 ? -R - 1 : (m > R + 1 ? R + 1 : m);
    const double *q = c->pk + (m + R + 1);
    return (float)(int)(255.0 * (q[0] + f * (q[1] - q[0])) + 0.5);
}

/* The density vtm's splat gives voxel k of a column whose (2R + 1)^2
 * window is flat at hv, t = hv - k, with vtm's own arithmetic
 * (vtm_fill.c's splat_band: the neighbours' weights dropped below their
 * bands, their weighted profiles added, in the order v, u), so that the
 * table agrees with the voxels even where 255 D sits on a rounding edge
 * (hv - k = 0.5 exactly: a 5 m post at 10 m voxels). */
static float qd_vtm(const closed_ctx *c, double t)
{
    int R = c->R, nw = 2 * R + 1;
    if (R == 0)
        return qd(c, t);
    int m = ifloor_d(t);
    double fr = t - m;
    if (m >= R + 1)
        return 255.0f; /* below the band: every neighbour solid */
    double p = 0.0;
    if (m >= -R - 1) {
        double p0 = c->pk[m + R + 1], p1 = c->pk[m + R + 2];
        p = p0 + fr * (p1 - p0);
    }
    double drop = 0.0, extra = 0.0;
    for (int v = 0; v < nw; v++)
        for (int u = 0; u < nw; u++) {
            double wt = c->g[u] * c->g[v];
            drop += wt;
            extra = extra + wt * p;
        }
    double x = 255.0 * ((1.0 - drop) + extra);
    x = x > 0.0 ? x : 0.0;
    x = x < 255.0 ? x : 255.0;
    return (float)(int)(x + 0.5);
}

/* qd from a table at 1/QRES voxel (nearest sample: differs from qd only
 * within 1/(2 QRES) of one of its steps, by one level). */
static inline float qdt(const closed_ctx *c, double t)
{
    if (c->R == 0)
        return qd(c, t); /* one step 0 -> 255: no table */
    double u = (t + c->R + 1) * QRES + 0.5;
    if (u <= 0.0)
        return c->qt[0];
    if (u >= (double)c->qn)
        return c->qt[c->qn];
    return c->qt[(int)u];
}

/* P(t) unquantized (for sums), without branches: t clamped to the knots
 * -R - 1 .. R + 1, segment m's start and slope from ps (the two saturated
 * ends' segments are flat at exactly 0 and 1). */
static inline double pr(const closed_ctx *c, double t)
{
    double lo = (double)(-c->R - 1), hi = (double)(c->R + 1);
    t = t < lo ? lo : t;
    t = t > hi ? hi : t;
    int m = ifloor_d(t);
    const double *q = c->ps + 2 * (m + c->R + 1);
    return q[0] + (t - m) * q[1];
}

#if defined(__SSE2__)
/* pr of two values (its operations lane by lane: maxpd / minpd are its
 * two ternaries). */
static inline __m128d pr2(const closed_ctx *c, __m128d t)
{
    t = _mm_min_pd(_mm_max_pd(t, _mm_set1_pd((double)(-c->R - 1))), _mm_set1_pd((double)(c->R + 1)));
    __m128i ti = _mm_cvttpd_epi32(t);
    int lt = _mm_movemask_pd(_mm_cmplt_pd(t, _mm_cvtepi32_pd(ti)));
    int m0 = _mm_cvtsi128_si32(ti) - (lt & 1), m1 = _mm_cvtsi128_si32(_mm_srli_si128(ti, 4)) - (lt >> 1);
    const double *q0 = c->ps + 2 * (m0 + c->R + 1), *q1 = c->ps + 2 * (m1 + c->R + 1);
    __m128d md = _mm_set_pd((double)m1, (double)m0);
    return _mm_add_pd(_mm_set_pd(q1[0], q0[0]), _mm_mul_pd(_mm_sub_pd(t, md), _mm_set_pd(q1[1], q0[1])));
}
#endif

/* The exact splat's quantized density of voxel k of the column at rows[R]
 * [I] (rows: the 2R + 1 hv rows around it, each at post 0). */
static inline float dex(const closed_ctx *c, const double *const *rows, int I, int k)
{
    int R = c->R, nw = 2 * R + 1;
    double s = 0;
    for (int v = 0; v < nw; v++) {
        const double *row = rows[v] + I - R;
        for (int u = 0; u < nw; u++)
            s += c->g[u] * c->g[v] * pr(c, row[u] - k);
    }
    return (float)(int)(255.0 * s + 0.5);
}

/* The exact splat's P values around one rough column, per voxel k, kept
 * for the densities of its shading: the (2R + 3)^2 cells of the windows of
 * the column and its four neighbours, P[y n + x] = pr(rows[y][I - R - 1 +
 * x] - k) (rows: the 2R + 3 hv rows J - R - 1 .. J + R + 1, n = 2R + 3),
 * the centre window's first, the rest when a neighbour asks. pc_dex sums
 * them as dex does (same products, same order): the same densities. */
#define PC_N (2 * VTM_MAX_RADIUS + 3)
#define PC_K 8 /* cached k values; beyond them pc_dex falls back to dex */
typedef struct pr_cache {
    const double *const *rows;
    int I, nk;
    int k[PC_K], have[PC_K]; /* have: 1 the centre window, 2 all five */
    double P[PC_K][PC_N * PC_N];
} pr_cache;

static const double *pc_block(pr_cache *pc, const closed_ctx *c, int k, int full)
{
    int b = 0;
    while (b < pc->nk && pc->k[b] != k)
        b++;
    if (b == pc->nk) {
        if (b == PC_K)
            return NULL;
        pc->nk++;
        pc->k[b] = k;
        pc->have[b] = 0;
    }
    int R = c->R, n = 2 * R + 3, x0 = pc->I - R - 1;
    double *P = pc->P[b];
    if (pc->have[b] < 1) {
        for (int y = 1; y <= 2 * R + 1; y++) {
            const double *row = pc->rows[y] + x0;
            int x = 1;
#if defined(__SSE2__)
            for (; x + 1 <= 2 * R + 1; x += 2)
                _mm_storeu_pd(P + y * n + x,
                              pr2(c, _mm_sub_pd(_mm_loadu_pd(row + x), _mm_set1_pd((double)k))));
#endif
            for (; x <= 2 * R + 1; x++)
                P[y * n + x] = pr(c, row[x] - k);
        }
        pc->have[b] = 1;
    }
    if (full && pc->have[b] < 2) {
        for (int x = 1; x <= 2 * R + 1; x++) {
            P[x] = pr(c, pc->rows[0][x0 + x] - k);
            P[(n - 1) * n + x] = pr(c, pc->rows[n - 1][x0 + x] - k);
        }
        for (int y = 1; y <= 2 * R + 1; y++) {
            P[y * n] = pr(c, pc->rows[y][x0] - k);
            P[y * n + n - 1] = pr(c, pc->rows[y][x0 + n - 1] - k);
        }
        pc->have[b] = 2;
    }
    return P;
}

/* dex of the column dx, dy (each -1, 0 or 1, not both non-zero) from the
 * cache's column at voxel k. */
static float pc_dex(pr_cache *pc, const closed_ctx *c, int k, int dx, int dy)
{
    const double *P = pc_block(pc, c, k, dx || dy);
    if (!P)
        return dex(c, pc->rows + 1 + dy, pc->I + dx, k);
    int R = c->R, n = 2 * R + 3, nw = 2 * R + 1;
    double s = 0;
    for (int v = 0; v < nw; v++) {
        const double *row = P + (size_t)(1 + dy + v) * (size_t)n + 1 + dx, *wv = c->w2 + v * nw;
        for (int u = 0; u < nw; u++)
            s += wv[u] * row[u];
    }
    return (float)(int)(255.0 * s + 0.5);
}

/* dex_at of the column dx, dy at height z (its two sums side by side, each
 * in dex's order). */
static inline float pc_dex_at(pr_cache *pc, const closed_ctx *c, int dx, int dy, double z)
{
    double s = z - 0.5;
    int k = ifloor_d(s);
    float f = (float)(s - k);
    const double *P0 = pc_block(pc, c, k, dx || dy), *P1 = P0 ? pc_block(pc, c, k + 1, dx || dy)
                                                                : NULL;
    if (!P1)
        return (1.0f - f) * pc_dex(pc, c, k, dx, dy) + f * pc_dex(pc, c, k + 1, dx, dy);
    int R = c->R, n = 2 * R + 3, nw = 2 * R + 1;
    double s0 = 0, s1 = 0;
    for (int v = 0; v < nw; v++) {
        size_t o = (size_t)(1 + dy + v) * (size_t)n + 1 + (size_t)(dx + 1) - 1;
        const double *r0 = P0 + o, *r1 = P1 + o, *wv = c->w2 + v * nw;
        for (int u = 0; u < nw; u++) {
            s0 += wv[u] * r0[u];
            s1 += wv[u] * r1[u];
        }
    }
    float d0 = (float)(int)(255.0 * s0 + 0.5), d1 = (float)(int)(255.0 * s1 + 0.5);
    return (1.0f - f) * d0 + f * d1;
}

/* The volume path's top-down scan (terrain_map.c's iso_at) over a column's
 * non-increasing densities: the highest k denser than thr, interpolated
 * to the voxel above. dens(k) is the model's (pc NULL) or the exact one
 * (pc's column). */
static double iso_scan(const closed_ctx *c, double hm, pr_cache *pc)
{
    float thr = c->thr;
#define DENS(kk) (!pc ? qdt(c, hm - (kk)) : pc_dex(pc, c, (kk), 0, 0))
    int k = ifloor_d(hm - 0.5);
    float a = DENS(k), above;
    if (a <= thr) {
        do {
            above = a;
            k--;
            a = DENS(k);
        } while (a <= thr && k > -(1 << 29));
    } else {
        for (;;) {
            above = DENS(k + 1);
            if (above <= thr)
                break;
            k++;
            a = above;
        }
    }
#undef DENS
    return (double)((float)k + 0.5f) + (double)((a - thr) / (a - above));
}

/* iso_scan over the model's densities (pc NULL), inlined for the posts'
 * loop: the same scan, the same result. */
static inline double iso_model(const closed_ctx *c, double hm)
{
    float thr = c->thr;
    int k = ifloor_d(hm - 0.5);
    float a = qdt(c, hm - k), above;
    if (a <= thr) {
        do {
            above = a;
            k--;
            a = qdt(c, hm - k);
        } while (a <= thr && k > -(1 << 29));
    } else {
        for (;;) {
            above = qdt(c, hm - (k + 1));
            if (above <= thr)
                break;
            k++;
            a = above;
        }
    }
    return (double)((float)k + 0.5f) + (double)((a - thr) / (a - above));
}

static inline float hs_at(const closed_ctx *c, int I, int J)
{
    return c->hs[(size_t)J * (size_t)c->w + (size_t)I];
}

/* shade_lit's lighting of a density gradient g (voxel axes) and colour rgb. */
static uint32_t shade_grad(const closed_ctx *c, float g0, float g1, float g2, const float rgb[3])
{
    float n[3] = {-(float)(c->isx * g0), -(float)(c->isy * g1), -(float)(c->idz * g2)};
    float nl = sqrtf(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    float lam = 0.0f;
    if (nl > 1e-12f) {
        float nd = (n[0] * c->sun[0] + n[1] * c->sun[1] + n[2] * c->sun[2]) / nl;
        lam = nd > 0.0f ? nd : 0.0f;
    }
    float k = AMBIENT + DIFFUSE * lam, o[3];
    for (int i = 0; i < 3; i++)
        o[i] = rgb[i] * k;
    return shade_pack_rgb(o);
}

/* The lit colour of a point at height z over model column height hm, its
 * neighbours' heights hw, he, hso, hn one column away (or their blends),
 * of colour rgb (0..1): shade_lit's arithmetic over the model's
 * densities (central differences of the trilinear blend): the density at
 * height k + 0.5 + f over a column of model height h is the volume path's
 * blend of the quantized voxel centres k and k + 1, (1 - f) qd(h - k) +
 * f qd(h - k - 1) (its phase and quantization matter: ~0.4 dB on rough
 * terrain against a smooth profile). */
static void lit_grad(const closed_ctx *c, double z, double hm, double hw, double he, double hso,
                     double hn, float g[3])
{
    double top = z + 1.5 + c->R; /* every density below this depth is 255 */
    if (hm - 1.0 >= top && hw >= top && he >= top && hso >= top && hn >= top) {
        g[0] = g[1] = g[2] = 0.0f; /* inside uniform solid */
    } else {
        double s = z - 0.5;
        int k = ifloor_d(s);
        float f = (float)(s - k);
        /* the 12 density reads as 6 pairs (qp: qd at t and t - 1 side by
         * side), the index arithmetic in one loop */
        const double o = c->R + 1 - k, q = QRES, qn = c->qn + QRES;
        const double t[6] = {he, hw, hn, hso, hm - 1, hm + 1};
        int ix[6];
        for (int i = 0; i < 6; i++) {
            double u = (t[i] + o) * q + 0.5;
            u = u > 0.0 ? u : 0.0;
            u = u < qn ? u : qn;
            ix[i] = 2 * (int)u;
        }
        float d[12];
        for (int i = 0; i < 6; i++) {
            d[2 * i] = c->qp[ix[i]];
            d[2 * i + 1] = c->qp[ix[i] + 1];
        }
        for (int i = 0; c->R == 0 && i < 6; i++) { /* hard fill: exact steps */
            d[2 * i] = qd(c, t[i] - k);
            d[2 * i + 1] = qd(c, t[i] - k - 1);
        }
        float f1 = 1.0f - f;
        g[0] = (f1 * d[0] + f * d[1]) - (f1 * d[2] + f * d[3]);
        g[1] = (f1 * d[4] + f * d[5]) - (f1 * d[6] + f * d[7]);
        g[2] = (f1 * d[8] + f * d[9]) - (f1 * d[10] + f * d[11]);
    }
}

static uint32_t lit_of(const closed_ctx *c, double z, double hm, double hw, double he, double hso,
                       double hn, const float rgb[3])
{
    float g[3];
    lit_grad(c, z, hm, hw, he, hso, hn, g);
    return shade_grad(c, g[0], g[1], g[2], rgb);
}

/* lit_of of up to LB columns at once (col_row's posts, R > 0): the
 * gradients side by side, then shade_grad one by one. */
#define LB 4
typedef struct lit_batch {
    int n;
    double z[LB], hm[LB], hw[LB], he[LB], hso[LB], hn[LB];
    float rgb[LB][3];
    size_t at[LB];
} lit_batch;

static void lit_batch_run(const closed_ctx *c, lit_batch *b, uint32_t *lit)
{
    float g[3][LB];
#if defined(__SSE2__)
    if (b->n == LB && c->R > 0) {
        /* lit_grad's arithmetic lane by lane (the same operations: maxpd /
         * minpd are its two ternaries, the products and sums in its order) */
        float D[12][LB], fl[LB];
        uint32_t solid[LB];
        const __m128d vq = _mm_set1_pd((double)QRES), vh = _mm_set1_pd(0.5), v0 = _mm_setzero_pd();
        const __m128d vqn = _mm_set1_pd((double)(c->qn + QRES));
        for (int l = 0; l < LB; l++) {
            double z = b->z[l], hm = b->hm[l], hw = b->hw[l], he = b->he[l], hso = b->hso[l],
                   hn = b->hn[l];
            double top = z + 1.5 + c->R;
            solid[l] = hm - 1.0 >= top && hw >= top && he >= top && hso >= top && hn >= top
                           ? 0xFFFFFFFFu
                           : 0u;
            double s = z - 0.5;
            int k = ifloor_d(s);
            fl[l] = (float)(s - k);
            const __m128d vo = _mm_set1_pd((double)(c->R + 1 - k));
            const __m128d t[3] = {_mm_set_pd(hw, he), _mm_set_pd(hso, hn),
                                  _mm_set_pd(hm + 1, hm - 1)};
            for (int i = 0; i < 3; i++) {
                __m128d u = _mm_add_pd(_mm_mul_pd(_mm_add_pd(t[i], vo), vq), vh);
                u = _mm_min_pd(_mm_max_pd(u, v0), vqn);
                __m128i iu = _mm_cvttpd_epi32(u);
                int i0 = 2 * _mm_cvtsi128_si32(iu), i1 = 2 * _mm_cvtsi128_si32(_mm_srli_si128(iu, 4));
                D[4 * i][l] = c->qp[i0];
                D[4 * i + 1][l] = c->qp[i0 + 1];
                D[4 * i + 2][l] = c->qp[i1];
                D[4 * i + 3][l] = c->qp[i1 + 1];
            }
        }
        const __m128 f = _mm_loadu_ps(fl), f1 = _mm_sub_ps(_mm_set1_ps(1.0f), f);
        const __m128 keep = _mm_castsi128_ps(_mm_loadu_si128((const __m128i *)(const void *)solid));
        for (int a = 0; a < 3; a++) {
            __m128 p = _mm_add_ps(_mm_mul_ps(f1, _mm_loadu_ps(D[4 * a])),
                                  _mm_mul_ps(f, _mm_loadu_ps(D[4 * a + 1])));
            __m128 m = _mm_add_ps(_mm_mul_ps(f1, _mm_loadu_ps(D[4 * a + 2])),
                                  _mm_mul_ps(f, _mm_loadu_ps(D[4 * a + 3])));
            _mm_storeu_ps(g[a], _mm_andnot_ps(keep, _mm_sub_ps(p, m)));
        }
    } else
#endif
    {
        for (int l = 0; l < b->n; l++) {
            float gl[3];
            lit_grad(c, b->z[l], b->hm[l], b->hw[l], b->he[l], b->hso[l], b->hn[l], gl);
            for (int a = 0; a < 3; a++)
                g[a][l] = gl[a];
        }
    }
    for (int l = 0; l < b->n; l++)
        lit[b->at[l]] = shade_grad(c, g[0][l], g[1][l], g[2][l], b->rgb[l]);
    b->n = 0;
}

/* lit_of over the exact splat's densities (rough windows) of pc's column
 * I, J, the neighbours clamped to the tile [ilo, ihi] x [jlo, jhi]. */
static uint32_t lit_exact(const closed_ctx *c, pr_cache *pc, int I, int J, int ilo, int ihi,
                          int jlo, int jhi, double z, const float rgb[3])
{
    int de = I < ihi ? 1 : 0, dw = I > ilo ? -1 : 0, ds = J > jlo ? -1 : 0, dn = J < jhi ? 1 : 0;
    float g0 = pc_dex_at(pc, c, de, 0, z) - pc_dex_at(pc, c, dw, 0, z);
    float g1 = pc_dex_at(pc, c, 0, dn, z) - pc_dex_at(pc, c, 0, ds, z);
    float g2 = pc_dex_at(pc, c, 0, 0, z + 1) - pc_dex_at(pc, c, 0, 0, z - 1);
    return shade_grad(c, g0, g1, g2, rgb);
}

static inline void rgb_of(uint32_t x, float o[3])
{
    o[0] = (float)(x & 255) / 255.0f;
    o[1] = (float)((x >> 8) & 255) / 255.0f;
    o[2] = (float)((x >> 16) & 255) / 255.0f;
}

/* The one pass: column rows [CB jb, CB jb + CB) in the worker's buffers:
 * their hv rows and R + 1 more on each side (each computed once), their
 * horizontal blurs, the vertical blurs hs of the band and one row on each
 * side; then per column its colour, iso height, bottom-face shade and,
 * with one post a column (sub 1), its post (else the iso offsets,
 * colours and hs rows go to pass 2). */
static void col_row(closed_ctx *c, int J, const double *const *rows, const double *mn,
                    const double *mx, const float *hsr, const float *hss, const float *hsn,
                    uint32_t worker);
static void col_band(void *ctx, uint32_t jb, uint32_t worker)
{
    closed_ctx *c = ctx;
    int R = c->R, w = c->w, J0 = (int)jb * CB, J1 = J0 + CB < c->h ? J0 + CB : c->h;
    int nr = J1 - J0 + 2 * R + 2, rmax = CB + 2 * R + 2;
    double *buf = c->hv + (size_t)worker * (size_t)rmax * c->hvs;
    float *hb = c->hb + (size_t)worker * (size_t)rmax * (size_t)w;
    float *hsb = c->hsw + (size_t)worker * (size_t)(CB + 2) * (size_t)w;
    double *mnb = c->hmn ? c->hmn + (size_t)worker * (size_t)rmax * (size_t)w : NULL;
    double *mxb = c->hmx ? c->hmx + (size_t)worker * (size_t)rmax * (size_t)w : NULL;
    double gg[2 * VTM_MAX_RADIUS + 1] = {0};
    for (int u = 0; u <= 2 * R; u++)
        gg[u] = c->g[u];
    for (int v = 0; v < nr; v++) { /* hv row J0 - R - 1 + v and its blur */
        double *row = buf + (size_t)v * c->hvs;
        vtm_hv_row(c->pl, J0 - R - 1 + v, -c->A, w + 2 * c->A, row);
        row[w + 2 * c->A] = row[w + 2 * c->A - 1]; /* padding the colours read */
        row[w + 2 * c->A + 1] = row[w + 2 * c->A - 1];
        const double *restrict r = row + c->A - R;
        float *restrict o = hb + (size_t)v * (size_t)w;
        int I = 0;
#if defined(__SSE2__)
        for (; I + 1 < w; I += 2) { /* two columns a step, each in the loop's order */
            __m128d sum = _mm_setzero_pd();
            for (int u = 0; u <= 2 * R; u++)
                sum = _mm_add_pd(sum, _mm_mul_pd(_mm_set1_pd(gg[u]), _mm_loadu_pd(r + I + u)));
            _mm_storel_pi((__m64 *)(void *)(o + I), _mm_cvtpd_ps(sum));
        }
#endif
        for (; I < w; I++) {
            double sum = 0;
            for (int u = 0; u <= 2 * R; u++)
                sum += gg[u] * r[I + u];
            o[I] = (float)sum;
        }
        if (mnb) { /* the window test's row extremes (NaN skipped, as the test does) */
            double *restrict mn = mnb + (size_t)v * (size_t)w, *restrict mx = mxb + (size_t)v * (size_t)w;
            I = 0;
#if defined(__SSE2__)
            for (; I + 1 < w; I += 2) { /* the ternaries as masks */
                __m128d lo = _mm_set1_pd(INFINITY), hi = _mm_set1_pd(-INFINITY);
                for (int u = 0; u <= 2 * R; u++) {
                    __m128d x = _mm_loadu_pd(r + I + u);
                    __m128d ml = _mm_cmplt_pd(x, lo), mh = _mm_cmpgt_pd(x, hi);
                    lo = _mm_or_pd(_mm_and_pd(ml, x), _mm_andnot_pd(ml, lo));
                    hi = _mm_or_pd(_mm_and_pd(mh, x), _mm_andnot_pd(mh, hi));
                }
                _mm_storeu_pd(mn + I, lo);
                _mm_storeu_pd(mx + I, hi);
            }
#endif
            for (; I < w; I++) {
                double lo = INFINITY, hi = -INFINITY;
                for (int u = 0; u <= 2 * R; u++) {
                    lo = r[I + u] < lo ? r[I + u] : lo;
                    hi = r[I + u] > hi ? r[I + u] : hi;
                }
                mn[I] = lo;
                mx[I] = hi;
            }
        }
    }
    for (int y = 0; y < J1 - J0 + 2; y++) { /* hs row J0 - 1 + y: hb rows y .. y + 2R */
        float *restrict o = hsb + (size_t)y * (size_t)w;
        const float *restrict h0 = hb + (size_t)y * (size_t)w;
        int I = 0;
#if defined(__SSE2__)
        for (; I + 1 < w; I += 2) {
            __m128d sum = _mm_setzero_pd();
            for (int v = 0; v <= 2 * R; v++) {
                const float *q = h0 + (size_t)v * (size_t)w + (size_t)I;
                __m128d x = _mm_cvtps_pd(_mm_castsi128_ps(_mm_loadl_epi64((const __m128i *)(const void *)q)));
                sum = _mm_add_pd(sum, _mm_mul_pd(_mm_set1_pd(gg[v]), x));
            }
            _mm_storel_pi((__m64 *)(void *)(o + I), _mm_cvtpd_ps(sum));
        }
#endif
        for (; I < w; I++) {
            double sum = 0;
            for (int v = 0; v <= 2 * R; v++)
                sum += gg[v] * (double)h0[(size_t)v * (size_t)w + (size_t)I];
            o[I] = (float)sum;
        }
    }
    if (c->hs) /* pass 2 reads the band's hs */
        memcpy(c->hs + (size_t)J0 * (size_t)w, hsb + w, (size_t)(J1 - J0) * (size_t)w * sizeof(float));
    const double *rows[2 * VTM_MAX_RADIUS + 3];
    for (int J = J0; J < J1; J++) {
        for (int v = 0; v < 2 * R + 3; v++)
            rows[v] = buf + (size_t)(J - J0 + v) * c->hvs + (size_t)c->A;
        int jlo = c->tlo_y[J], jhi = c->thi_y[J], y = J - J0 + 1;
        /* neighbour rows clamped to the tile, as its volume clamps them */
        size_t mo = (size_t)(J - J0) * (size_t)w; /* hv row J - R - 1's extremes */
        col_row(c, J, rows, mnb ? mnb + mo : NULL, mxb ? mxb + mo : NULL, hsb + (size_t)y * (size_t)w,
                hsb + (size_t)(J > jlo ? y - 1 : y) * (size_t)w,
                hsb + (size_t)(J < jhi ? y + 1 : y) * (size_t)w, worker);
    }
}

/* Column row J of col_band: rows[v] = hv row J - R - 1 + v at post 0;
 * hsr, hss, hsn: hs of rows J and (clamped to the tile) J - 1, J + 1. */
static void col_row(closed_ctx *c, int J, const double *const *rows, const double *mn,
                    const double *mx, const float *hsr, const float *hss, const float *hsn,
                    uint32_t worker)
{
    render_sweep *sw = c->sw;
    int w = c->w, R = c->R;
    const double *rc = rows[R + 1];
    uint32_t *col = c->wcol + (size_t)worker * ((size_t)w + 2);
    /* vtm_post_colours writes n + 1 entries */
    vtm_post_colours(c->pl, J, 0, w, rc, rows[R + 2], rows[R], col);
    int S = sw->sub;
    lit_batch lb;
    lb.n = 0;
    for (int I = 0; I < w; I++) {
        double hm = hsr[I];
        double z = iso_model(c, hm), zi = z;
        int exact = 0;
        pr_cache pc;
        if (c->rough >= 0 && R > 0) {
            /* the window's height range decides the exact splat */
            double lo = INFINITY, hi = -INFINITY;
            for (int v = 1; v <= 2 * R + 1; v++) {
                double a = mn[(size_t)v * (size_t)w + (size_t)I], b = mx[(size_t)v * (size_t)w + (size_t)I];
                lo = a < lo ? a : lo;
                hi = b > hi ? b : hi;
            }
            exact = hi - lo > c->rough;
            if (exact) {
                pc.rows = rows;
                pc.I = I;
                pc.nk = 0;
                zi = iso_scan(c, z, &pc);
            }
        }
        int ilo = c->tlo_x[I], ihi = c->thi_x[I];
        double hw = hsr[I > ilo ? I - 1 : ilo], he = hsr[I < ihi ? I + 1 : ihi];
        float rgb[3];
        rgb_of(col[I], rgb);
        size_t cc = (size_t)J * (size_t)w + (size_t)I;
        if (sw->side) {
            /* the volume path's shade 8 voxels below the surface, no lower
             * than the tile's lowest voxel centre (terrain_map.c's side_row) */
            double zb = zi - 8.0;
            if (c->tile_z0) {
                double lo = c->tile_z0[c->tiy[J] * c->pl->tiles_x + c->tix[I]] + 0.5;
                zb = zb > lo ? zb : lo;
            }
            double top = zb + 1.5 + R; /* every density below this depth is 255 */
            if (hm - 1.0 >= top && hw >= top && he >= top && hss[I] >= top && hsn[I] >= top) {
                float o[3] = {rgb[0] * AMBIENT, rgb[1] * AMBIENT, rgb[2] * AMBIENT};
                sw->side[cc] = shade_pack_rgb(o); /* inside uniform solid: ambient */
            } else {
                sw->side[cc] = lit_of(c, zb, hm, hw, he, hss[I], hsn[I], rgb);
            }
        }
        if (S == 1) {
            size_t at = (size_t)(J + 1) * (size_t)sw->bw + (size_t)I + 1;
            sw->z[at] = (float)(zi * c->pl->dz - c->gz0m);
            /* the gradient at the model's own iso (the exact one may sit
             * where the model's profile is flat) */
            if (exact) {
                sw->lit[at] = lit_exact(c, &pc, I, J, ilo, ihi, c->tlo_y[J], c->thi_y[J], zi, rgb);
            } else { /* lit_of, batched */
                int l = lb.n++;
                lb.z[l] = z;
                lb.hm[l] = hm;
                lb.hw[l] = hw;
                lb.he[l] = he;
                lb.hso[l] = hss[I];
                lb.hn[l] = hsn[I];
                memcpy(lb.rgb[l], rgb, sizeof rgb);
                lb.at[l] = at;
                if (lb.n == LB)
                    lit_batch_run(c, &lb, sw->lit);
            }
        } else {
            c->iso[cc] = (float)(zi - z); /* the exact splat's offset from the model */
            c->rgh[cc] = (uint8_t)exact;
            c->col[cc] = col[I];
        }
    }
    lit_batch_run(c, &lb, sw->lit); /* the row's last few */
}

/* The volume path's density at voxel k of a point between columns: the
 * bilinear blend (weights wx over columns I0, I1, wy over the rows whose
 * windows are r0, r1) of the exact splat's columns; bz at height z. */
static float bl_dens(const closed_ctx *c, const double *const *r0, const double *const *r1,
                     int I0, int I1, const float wx[2], const float wy[2], int k)
{
    float a = 0.0f, b = 0.0f;
    if (wy[0] != 0.0f)
        a = (wx[0] != 0.0f ? wx[0] * dex(c, r0, I0, k) : 0.0f) +
            (wx[1] != 0.0f ? wx[1] * dex(c, r0, I1, k) : 0.0f);
    if (wy[1] != 0.0f)
        b = (wx[0] != 0.0f ? wx[0] * dex(c, r1, I0, k) : 0.0f) +
            (wx[1] != 0.0f ? wx[1] * dex(c, r1, I1, k) : 0.0f);
    return wy[0] * a + wy[1] * b;
}

static float bz(const closed_ctx *c, const double *const *r0, const double *const *r1, int I0,
                int I1, const float wx[2], const float wy[2], double z)
{
    double s = z - 0.5;
    int k = ifloor_d(s);
    float f = (float)(s - k);
    return (1.0f - f) * bl_dens(c, r0, r1, I0, I1, wx, wy, k) +
           f * bl_dens(c, r0, r1, I0, I1, wx, wy, k + 1);
}

/* Pass 2 (sub > 1): post row q. A post belongs to the column (and tile) on
 * its +x / +y side (post_row's rule); the four columns around it, clamped
 * to that tile as its volume is, blend bilinearly (heights, the exact
 * offsets, colours). */
static void post_row_closed(void *ctx, uint32_t q, uint32_t worker)
{
    closed_ctx *c = ctx;
    double *buf = c->hv + (size_t)worker * (CB + 2 * (size_t)c->R + 2) * c->hvs;
    int have = 0; /* buf holds this row's hv rows */
    render_sweep *sw = c->sw;
    int S = sw->sub, w = c->w, h = c->h;
    int cj = clampi((2 * (int)q + S) / (2 * S), 0, h - 1);
    int jlo = c->tlo_y[cj], jhi = c->thi_y[cj];
    int j0 = (int)q / S;
    float fy = (float)((int)q - j0 * S) / (float)S;
    int ja = clampi(j0, jlo, jhi), jb = clampi(j0 + 1, jlo, jhi);
    int js = clampi(j0 - 1, jlo, jhi), jn = clampi(j0 + 2, jlo, jhi);
    for (int pp = 0; pp < sw->nx; pp++) {
        int ci = clampi((2 * pp + S) / (2 * S), 0, w - 1);
        int ilo = c->tlo_x[ci], ihi = c->thi_x[ci];
        int i0 = pp / S;
        float fx = (float)(pp - i0 * S) / (float)S;
        int ia = clampi(i0, ilo, ihi), ib = clampi(i0 + 1, ilo, ihi);
        int iw = clampi(i0 - 1, ilo, ihi), ie = clampi(i0 + 2, ilo, ihi);
        float wx[2] = {1.0f - fx, fx}, wy[2] = {1.0f - fy, fy};
#define BL(I0_, I1_, J0_, J1_)                                                                     \
    (wy[0] * (wx[0] * hs_at(c, I0_, J0_) + wx[1] * hs_at(c, I1_, J0_)) +                         \
     wy[1] * (wx[0] * hs_at(c, I0_, J1_) + wx[1] * hs_at(c, I1_, J1_)))
        double hm = BL(ia, ib, ja, jb), hw = BL(iw, ia, ja, jb), he = BL(ib, ie, ja, jb);
        double hso = BL(ia, ib, js, ja), hn = BL(ia, ib, jb, jn);
#undef BL
        double off = 0;
        const int ci4[4] = {ia, ib, ia, ib}, cj4[4] = {ja, ja, jb, jb};
        float rgb[3] = {0, 0, 0};
        for (int n = 0; n < 4; n++) {
            float wn = wx[n & 1] * wy[n >> 1];
            if (wn == 0.0f)
                continue;
            size_t cc = (size_t)cj4[n] * (size_t)w + (size_t)ci4[n];
            off += wn * (double)c->iso[cc];
            float t[3];
            rgb_of(c->col[cc], t);
            for (int i = 0; i < 3; i++)
                rgb[i] += wn * t[i];
        }
        double zm = iso_scan(c, hm, NULL);
        size_t at = (size_t)(q + 1) * (size_t)sw->bw + (size_t)pp + 1;
        int rough = 0;
        for (int n = 0; n < 4; n++)
            rough |= c->rgh[(size_t)cj4[n] * (size_t)w + (size_t)ci4[n]];
        if (!rough) {
            sw->z[at] = (float)((zm + off) * c->pl->dz - c->gz0m);
            sw->lit[at] = lit_of(c, zm, hm, hw, he, hso, hn, rgb);
            continue;
        }
        /* a rough corner: the volume path's own iso and gradient over the
         * exact splat's blended columns (hv rows j0 - 1 - R .. j0 + 2 + R) */
        if (!have) {
            for (int v = 0; v < 2 * c->R + 4; v++)
                vtm_hv_row(c->pl, j0 - 1 - c->R + v, -c->A, w + 2 * c->A,
                           buf + (size_t)v * c->hvs);
            have = 1;
        }
        const double *win[4][2 * VTM_MAX_RADIUS + 1]; /* rows js, ja, jb, jn's windows */
        const int jr[4] = {js, ja, jb, jn};
        for (int r = 0; r < 4; r++)
            for (int v = 0; v <= 2 * c->R; v++)
                win[r][v] = buf + (size_t)(jr[r] - (j0 - 1) + v) * c->hvs + (size_t)c->A;
        float thr = c->thr;
        int k = ifloor_d(zm + off - 0.5);
        float a = bl_dens(c, win[1], win[2], ia, ib, wx, wy, k), above;
        if (a <= thr) {
            do {
                above = a;
                k--;
                a = bl_dens(c, win[1], win[2], ia, ib, wx, wy, k);
            } while (a <= thr);
        } else {
            for (;;) {
                above = bl_dens(c, win[1], win[2], ia, ib, wx, wy, k + 1);
                if (above <= thr)
                    break;
                k++;
                a = above;
            }
        }
        double z = (double)((float)k + 0.5f) + (double)((a - thr) / (a - above));
        float g0 = bz(c, win[1], win[2], ib, ie, wx, wy, z) - bz(c, win[1], win[2], iw, ia, wx, wy, z);
        float g1 = bz(c, win[2], win[3], ia, ib, wx, wy, z) - bz(c, win[0], win[1], ia, ib, wx, wy, z);
        float g2 = bz(c, win[1], win[2], ia, ib, wx, wy, z + 1) -
                   bz(c, win[1], win[2], ia, ib, wx, wy, z - 1);
        sw->z[at] = (float)(z * c->pl->dz - c->gz0m);
        sw->lit[at] = shade_grad(c, g0, g1, g2, rgb);
    }
}

static void tile_ranges(int n, int tiles, int *lo, int *hi, int *idx)
{
    for (int t = 0; t < tiles; t++) { /* vtm's tile spans */
        int a = (int)((long long)n * t / tiles), b = (int)((long long)n * (t + 1) / tiles);
        for (int i = a; i < b; i++) {
            lo[i] = a;
            hi[i] = b - 1;
            idx[i] = t;
        }
    }
}

typedef struct pass_ctx {
    closed_ctx *c;
    void (*side)(void *);
    void *side_ctx;
} pass_ctx;

/* The pass's jobs: the side job first (when there is one), then the bands. */
static void pass_job(void *ctx, uint32_t j, uint32_t worker)
{
    pass_ctx *pc = ctx;
    if (pc->side && j == 0)
        pc->side(pc->side_ctx);
    else
        col_band(pc->c, j - (pc->side != NULL), worker);
}

vf_status posts_closed_fill(render_sweep_stream *b, const vtm_plan *pl, const int *tile_z0,
                            double rough, pool *p, vf_err *e)
{
    return posts_closed_fill_with(b, pl, tile_z0, rough, p, NULL, NULL, e);
}

vf_status posts_closed_fill_with(render_sweep_stream *b, const vtm_plan *pl, const int *tile_z0,
                                 double rough, pool *p, void (*side)(void *), void *side_ctx,
                                 vf_err *e)
{
    render_sweep *sw = b ? b->sw : NULL;
    if (!sw || !pl)
        return err_set(e, VF_ERR_INVALID, "sweep: no streamed build to fill");
    int w = pl->w, h = pl->h, S = sw->sub;
    double csx = sw->sx * S, csy = sw->sy * S;
    /* (the instances' spacings are the plan's as floats) */
    if (sw->cols_x != w || sw->cols_y != h || fabs(sw->gx0) > 1e-6 * csx ||
        fabs(sw->gy0) > 1e-6 * csy || fabs(csx - pl->sx) > 1e-6 * pl->sx ||
        fabs(csy - pl->sy) > 1e-6 * pl->sy)
        return err_set(e, VF_ERR_UNSUPPORTED,
                       "sweep: the grid (%dx%d columns, %g x %g m) is not the terrain's level "
                       "grid (%dx%d, %g x %g m)",
                       sw->cols_x, sw->cols_y, csx, csy, w, h, pl->sx, pl->sy);
    arena *a = b->a;
    arena_mark mk = arena_get_mark(a);
    closed_ctx c;
    memset(&c, 0, sizeof c);
    c.pl = pl;
    c.sw = sw;
    c.w = w;
    c.h = h;
    c.R = pl->radius;
    c.A = c.R + 2;
    c.hvs = (size_t)w + 2 * (size_t)c.A + 2;
    c.rough = rough;
    c.thr = sw->thr;
    for (int i = 0; i < 3; i++)
        c.sun[i] = sw->sun[i];
    c.isx = 1.0 / pl->sx;
    c.isy = 1.0 / pl->sy;
    c.idz = 1.0 / pl->dz;
    c.gz0m = sw->gz0;
    for (int i = 0; i <= 2 * c.R; i++)
        c.g[i] = pl->g[i];
    for (int v = 0; v <= 2 * c.R; v++)
        for (int u = 0; u <= 2 * c.R; u++)
            c.w2[v * (2 * c.R + 1) + u] = c.g[u] * c.g[v]; /* as dex multiplies */
    for (int m = -c.R - 1; m <= c.R + 1; m++) { /* vtm's knots: P(m) = sum_{w >= 1-m} g(w) */
        double s = 0;
        for (int v = -c.R; v <= c.R; v++)
            s += (m + v >= 1) ? pl->g[v + c.R] : 0;
        c.pk[m + c.R + 1] = s;
    }
    c.pk[2 * c.R + 3] = 1.0;
    for (int i = 0; i <= 2 * c.R + 1; i++) { /* pr's segments; t >= R + 1 is 1 */
        c.ps[2 * i] = c.pk[i];
        c.ps[2 * i + 1] = c.pk[i + 1] - c.pk[i];
    }
    c.ps[2 * (2 * c.R + 2)] = 1.0;
    c.ps[2 * (2 * c.R + 2) + 1] = 0.0;
    c.qn = (2 * c.R + 3) * QRES;
    for (int i = 0; i <= c.qn; i++)
        c.qt[i] = qd_vtm(&c, (double)i / QRES - c.R - 1);
    for (int i = 0; i <= c.qn + QRES; i++) {
        c.qp[2 * i] = c.qt[i < c.qn ? i : c.qn];
        c.qp[2 * i + 1] = c.qt[i - QRES > 0 ? (i - QRES < c.qn ? i - QRES : c.qn) : 0];
    }
    size_t cols = (size_t)w * (size_t)h, sub_cols = sw->sub > 1 ? cols : 1;
    uint32_t width = p ? pool_width(p) : 1;
    size_t rmax = CB + 2 * (size_t)c.R + 2;
    c.hv = arena_push_array(a, (size_t)width * rmax * c.hvs, sizeof(double), 64);
    c.wcol = c.hv ? arena_push_array(a, (size_t)width * ((size_t)w + 2), sizeof(uint32_t), 64)
                  : NULL;
    c.hb = c.wcol ? arena_push_array(a, (size_t)width * rmax * (size_t)w, sizeof(float), 64) : NULL;
    c.hsw = c.hb ? arena_push_array(a, (size_t)width * (CB + 2) * (size_t)w, sizeof(float), 64)
                 : NULL;
    if (c.hsw && rough >= 0 && c.R > 0) {
        c.hmn = arena_push_array(a, 2 * (size_t)width * rmax * (size_t)w, sizeof(double), 64);
        c.hmx = c.hmn ? c.hmn + (size_t)width * rmax * (size_t)w : NULL;
        if (!c.hmn)
            c.hsw = NULL;
    }
    c.hs = c.hsw ? arena_push_array(a, sub_cols, sizeof(float), 64) : NULL;
    if (sw->sub == 1)
        c.hs = NULL; /* (its one-entry push stays until the rewind) */
    else if (!c.hs)
        c.hsw = NULL;
    c.iso = c.hsw ? arena_push_array(a, sub_cols, sizeof(float), 64) : NULL;
    c.col = c.iso ? arena_push_array(a, sub_cols, sizeof(uint32_t), 64) : NULL;
    c.rgh = c.col ? arena_push_array(a, sub_cols, 1, 64) : NULL;
    c.tlo_x = c.rgh ? arena_push_array(a, 3 * ((size_t)w + (size_t)h), sizeof(int), 64) : NULL;
    if (!c.tlo_x) {
        arena_rewind(a, mk);
        return err_set(e, VF_ERR_NOMEM, "sweep: closed-form posts: %s", a->error);
    }
    c.thi_x = c.tlo_x + w;
    c.tlo_y = c.thi_x + w;
    c.thi_y = c.tlo_y + h;
    c.tix = c.thi_y + h;
    c.tiy = c.tix + w;
    c.tile_z0 = tile_z0;
    tile_ranges(w, pl->tiles_x, c.tlo_x, c.thi_x, c.tix);
    tile_ranges(h, pl->tiles_y, c.tlo_y, c.thi_y, c.tiy);
    pass_ctx pc = {&c, side, side_ctx};
    pool_run(p, pass_job, &pc, (uint32_t)((h + CB - 1) / CB) + (side != NULL));
    if (sw->sub > 1)
        pool_run(p, post_row_closed, &c, (uint32_t)sw->ny);
    arena_rewind(a, mk);
    b->filled = b->s->count;
    return VF_OK;
}
