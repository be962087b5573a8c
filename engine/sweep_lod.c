/* sweep_lod — prefiltered levels of a sweep grid (see sweep_lod.h). */
#include "sweep_lod.h"

#include <math.h>
#include <string.h>

#include "maxpyr.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

/* Posts of the level above an n-post axis. */
static int half_up(int n) { return (n + 1) / 2; }

static size_t level_bytes(int nx, int ny)
{
    size_t bw = (size_t)nx + 2, bh = (size_t)ny + 2;
    return (2 + SWEEP_LOD_DIRS) * 64 +
           bw * bh * (sizeof(float) + (1 + SWEEP_LOD_DIRS) * sizeof(uint32_t)) +
           maxpyr_bytes(nx + 1, ny + 1, RENDER_SWEEP_LEVELS, sizeof(float));
}

/* Scratch of the directional weights: two levels' posts x SWEEP_LOD_DIRS
 * bytes (a post's mean weight in 1/WQ, at least SWEEP_LOD_DIR_EPS). */
#define WQ 250.0
static size_t weight_bytes(int nx, int ny)
{
    size_t n1 = (size_t)half_up(nx) * (size_t)half_up(ny);
    size_t n2 = (size_t)half_up(half_up(nx)) * (size_t)half_up(half_up(ny));
    return 2 * 64 + (n1 + n2) * SWEEP_LOD_DIRS;
}

size_t sweep_lod_bytes(int nx, int ny)
{
    if (nx < 1 || ny < 1 || nx > (1 << 28) || ny > (1 << 28))
        return 0;
    size_t b = 64 + (size_t)SWEEP_LOD_MAX * (1 + SWEEP_LOD_DIRS) * sizeof(render_sweep);
    size_t w = weight_bytes(nx, ny);
    for (int l = 1; l <= SWEEP_LOD_MAX && (nx > 1 || ny > 1); l++) {
        nx = half_up(nx);
        ny = half_up(ny);
        b += level_bytes(nx, ny);
    }
    return b + w;
}

typedef struct lod_job {
    const render_sweep *src;
    render_sweep *dst;
    const uint32_t *sdir[SWEEP_LOD_DIRS]; /* src's colour sets (level >= 1), or NULL */
    uint32_t *ddir[SWEEP_LOD_DIRS];       /* dst's */
    const uint8_t *sw_w;                  /* src's weights (src a level >= 1), or NULL */
    uint8_t *dw;                          /* dst's weights: post x SWEEP_LOD_DIRS */
    float hx, hy;                         /* 1 / (2 sx), 1 / (2 sy) of level 0 */
    float ce, se;                         /* cos, sin of SWEEP_LOD_DIR_EL */
} lod_job;

/* Post row q of dst (bordered row q + 1) from rows 2q, 2q + 1 of src. */
static void lod_row(void *ctx, uint32_t q, uint32_t worker)
{
    (void)worker;
    const lod_job *j = ctx;
    const render_sweep *s = j->src;
    render_sweep *d = j->dst;
    int r0 = 2 * (int)q, r1 = r0 + 1 < s->ny ? r0 + 1 : r0;
    const size_t ra = (size_t)(r0 + 1) * (size_t)s->bw + 1, rb = (size_t)(r1 + 1) * (size_t)s->bw + 1;
    const float *za = s->z + ra;
    const float *zb = s->z + rb;
    const uint32_t *la = s->lit + ra;
    const uint32_t *lb = s->lit + rb;
    const size_t ro = (size_t)(q + 1) * (size_t)d->bw + 1;
    float *zo = d->z + ro;
    uint32_t *lo = d->lit + ro;
    for (int p = 0; p < d->nx; p++) {
        int c0 = 2 * p, c1 = c0 + 1 < s->nx ? c0 + 1 : c0;
        zo[p] = ((za[c0] + za[c1]) + (zb[c0] + zb[c1])) * 0.25f;
        uint32_t a = la[c0], b = la[c1], c = lb[c0], e = lb[c1];
        uint32_t rb4 = ((a & 0xFF00FFu) + (b & 0xFF00FFu) + (c & 0xFF00FFu) + (e & 0xFF00FFu) +
                        0x20002u) >> 2;
        uint32_t g = ((a & 0xFF00u) + (b & 0xFF00u) + (c & 0xFF00u) + (e & 0xFF00u) + 0x200u) >> 2;
        lo[p] = (rb4 & 0xFF00FFu) | (g & 0xFF00u);
        /* the colour sets: the four children's colours, weighted */
        const size_t at[4] = {ra + (size_t)c0, ra + (size_t)c1, rb + (size_t)c0, rb + (size_t)c1};
        float w[4][SWEEP_LOD_DIRS]; /* child t's weight for each view */
        if (j->sw_w) { /* a level's mean weights */
            const size_t wi[4] = {(size_t)r0 * (size_t)s->nx + (size_t)c0,
                                  (size_t)r0 * (size_t)s->nx + (size_t)c1,
                                  (size_t)r1 * (size_t)s->nx + (size_t)c0,
                                  (size_t)r1 * (size_t)s->nx + (size_t)c1};
            for (int t = 0; t < 4; t++)
                for (int k = 0; k < SWEEP_LOD_DIRS; k++)
                    w[t][k] = (float)j->sw_w[wi[t] * SWEEP_LOD_DIRS + (size_t)k];
        } else { /* level-0 posts: their facing towards each viewer */
            for (int t = 0; t < 4; t++) {
                const float *z = s->z + at[t];
                float gx = (z[1] - z[-1]) * j->hx, gy = (z[s->bw] - z[-(ptrdiff_t)s->bw]) * j->hy;
                float il = 1.0f / sqrtf(gx * gx + gy * gy + 1.0f);
                float up = j->se * il, bx = j->ce * gx * il, by = j->ce * gy * il;
                /* viewers looking +x, +y, -x, -y: facing (up + bx), ... */
#if defined(__SSE2__) && SWEEP_LOD_DIRS == 4
                __m128 nd = _mm_add_ps(_mm_set1_ps(up), _mm_setr_ps(bx, by, -bx, -by));
                _mm_storeu_ps(w[t], _mm_add_ps(_mm_max_ps(nd, _mm_setzero_ps()),
                                               _mm_set1_ps((float)SWEEP_LOD_DIR_EPS)));
#else
                const float nd[SWEEP_LOD_DIRS] = {up + bx, up + by, up - bx, up - by};
                for (int k = 0; k < SWEEP_LOD_DIRS; k++)
                    w[t][k] = (nd[k] > 0.0f ? nd[k] : 0.0f) + (float)SWEEP_LOD_DIR_EPS;
#endif
            }
        }
        uint8_t *wo = j->dw + ((size_t)q * (size_t)d->nx + (size_t)p) * SWEEP_LOD_DIRS;
        const float wq = j->sw_w ? 0.25f : (float)(0.25 * WQ); /* the mean weight, in 1/WQ */
#if defined(__SSE2__) && SWEEP_LOD_DIRS == 4
        /* the four views side by side (the scalar form's operations in
         * its order: the same bytes) */
        const __m128i m8 = _mm_set1_epi32(255);
        __m128 vr = _mm_setzero_ps(), vg = vr, vb = vr, vw = vr;
        for (int t = 0; t < 4; t++) {
            __m128i x = j->sdir[0] ? _mm_setr_epi32((int)j->sdir[0][at[t]], (int)j->sdir[1][at[t]],
                                                    (int)j->sdir[2][at[t]], (int)j->sdir[3][at[t]])
                                   : _mm_set1_epi32((int)s->lit[at[t]]);
            __m128 wt = _mm_loadu_ps(w[t]);
            vr = _mm_add_ps(vr, _mm_mul_ps(wt, _mm_cvtepi32_ps(_mm_and_si128(x, m8))));
            vg = _mm_add_ps(vg, _mm_mul_ps(wt, _mm_cvtepi32_ps(_mm_and_si128(_mm_srli_epi32(x, 8), m8))));
            vb = _mm_add_ps(vb, _mm_mul_ps(wt, _mm_cvtepi32_ps(_mm_and_si128(_mm_srli_epi32(x, 16), m8))));
            vw = _mm_add_ps(vw, wt);
        }
        const __m128 half = _mm_set1_ps(0.5f);
        __m128 iw = _mm_div_ps(_mm_set1_ps(1.0f), vw);
        __m128i R = _mm_cvttps_epi32(_mm_add_ps(_mm_mul_ps(vr, iw), half));
        __m128i G = _mm_cvttps_epi32(_mm_add_ps(_mm_mul_ps(vg, iw), half));
        __m128i B = _mm_cvttps_epi32(_mm_add_ps(_mm_mul_ps(vb, iw), half));
        __m128i o = _mm_or_si128(R, _mm_or_si128(_mm_slli_epi32(G, 8), _mm_slli_epi32(B, 16)));
        __m128i qw = _mm_cvttps_epi32(
            _mm_min_ps(_mm_add_ps(_mm_mul_ps(vw, _mm_set1_ps(wq)), half), _mm_set1_ps(255.0f)));
        uint32_t ov[4], qv[4];
        _mm_storeu_si128((__m128i *)(void *)ov, o);
        _mm_storeu_si128((__m128i *)(void *)qv, qw);
        for (int k = 0; k < SWEEP_LOD_DIRS; k++) {
            j->ddir[k][ro + (size_t)p] = ov[k];
            wo[k] = (uint8_t)qv[k];
        }
#else
        float r[SWEEP_LOD_DIRS] = {0}, gg[SWEEP_LOD_DIRS] = {0}, bb[SWEEP_LOD_DIRS] = {0},
              ws[SWEEP_LOD_DIRS] = {0};
        for (int t = 0; t < 4; t++) {
            for (int k = 0; k < SWEEP_LOD_DIRS; k++) {
                uint32_t x = j->sdir[0] ? j->sdir[k][at[t]] : s->lit[at[t]];
                r[k] += w[t][k] * (float)(x & 255u);
                gg[k] += w[t][k] * (float)((x >> 8) & 255u);
                bb[k] += w[t][k] * (float)((x >> 16) & 255u);
                ws[k] += w[t][k];
            }
        }
        for (int k = 0; k < SWEEP_LOD_DIRS; k++) {
            float iw = 1.0f / ws[k];
            j->ddir[k][ro + (size_t)p] = (uint32_t)(r[k] * iw + 0.5f) |
                                         (uint32_t)(gg[k] * iw + 0.5f) << 8 |
                                         (uint32_t)(bb[k] * iw + 0.5f) << 16;
            float wm = ws[k] * wq + 0.5f;
            wo[k] = (uint8_t)(wm < 255.0f ? wm : 255.0f);
        }
#endif
    }
}

vf_status sweep_lod_build(arena *a, render_sweep *sw, struct pool *p, vf_err *e)
{
    arena_mark mk = arena_get_mark(a);
    sw->lod_n = 0;
    sw->lod = NULL;
    sw->lod_level = 0;
    sw->lod_base = sw;
    int n = 0;
    for (int nx = sw->nx, ny = sw->ny; n < SWEEP_LOD_MAX && (nx > 1 || ny > 1); n++) {
        nx = half_up(nx);
        ny = half_up(ny);
    }
    if (n == 0)
        return VF_OK;
    render_sweep *lv =
        arena_push_array(a, (size_t)n * (1 + SWEEP_LOD_DIRS), sizeof(render_sweep), 64);
    if (!lv)
        goto nomem;
    /* every level's arrays first, then the weights' scratch above them */
    const render_sweep *src = sw;
    for (int l = 0; l < n; l++) {
        render_sweep *d = &lv[l];
        memcpy(d, sw, sizeof *d); /* the shared tables, the sky */
        d->lod_n = 0;
        d->lod = NULL;
        d->lod_level = l + 1;
        d->lod_base = sw;
        d->nx = half_up(src->nx);
        d->ny = half_up(src->ny);
        d->bw = d->nx + 2;
        d->bh = d->ny + 2;
        d->sx = 2.0 * src->sx;
        d->sy = 2.0 * src->sy;
        d->c0 = 0.5 * src->c0 + 0.25;
        d->cx1 = 0.5 * src->cx1 + 0.25;
        d->cy1 = 0.5 * src->cy1 + 0.25;
        size_t np = (size_t)d->bw * (size_t)d->bh;
        d->z = arena_push_array(a, np, sizeof(float), 64);
        d->lit = d->z ? arena_push_array(a, np, sizeof(uint32_t), 64) : NULL;
        if (!d->lit)
            goto nomem;
        d->levels = maxpyr_alloc_f32(a, d->nx + 1, d->ny + 1, RENDER_SWEEP_LEVELS, 0, 0, d->w,
                                     d->h, d->mx);
        if (!d->levels)
            goto nomem;
        for (int k = 0; k < SWEEP_LOD_DIRS; k++) {
            render_sweep *dk = &lv[n + l * SWEEP_LOD_DIRS + k];
            *dk = *d; /* z, max-mip: level l's (filled below) */
            dk->lit = arena_push_array(a, np, sizeof(uint32_t), 64);
            if (!dk->lit)
                goto nomem;
        }
        src = d;
    }
    arena_mark ws = arena_get_mark(a);
    size_t n1 = (size_t)lv[0].nx * (size_t)lv[0].ny * SWEEP_LOD_DIRS;
    size_t n2 = n > 1 ? (size_t)lv[1].nx * (size_t)lv[1].ny * SWEEP_LOD_DIRS : 1;
    uint8_t *wbuf[2] = {arena_push_array(a, n1, 1, 64), NULL};
    wbuf[1] = wbuf[0] ? arena_push_array(a, n2, 1, 64) : NULL;
    if (!wbuf[1])
        goto nomem;
    lod_job j;
    memset(&j, 0, sizeof j);
    const double el = SWEEP_LOD_DIR_EL * (3.14159265358979323846 / 180.0);
    j.ce = (float)cos(el);
    j.se = (float)sin(el);
    j.hx = (float)(0.5 / sw->sx);
    j.hy = (float)(0.5 / sw->sy);
    src = sw;
    for (int l = 0; l < n; l++) {
        render_sweep *d = &lv[l];
        j.src = src;
        j.dst = d;
        for (int k = 0; k < SWEEP_LOD_DIRS; k++) {
            j.sdir[k] = l ? lv[n + (l - 1) * SWEEP_LOD_DIRS + k].lit : NULL;
            j.ddir[k] = lv[n + l * SWEEP_LOD_DIRS + k].lit;
        }
        j.sw_w = l ? wbuf[(l - 1) & 1] : NULL;
        j.dw = wbuf[l & 1]; /* level l's posts fit the buffer of its parity */
        pool_run(p, lod_row, &j, (uint32_t)d->ny);
        SWEEP_BORDER(d->z, d->bw, d->bh);
        SWEEP_BORDER(d->lit, d->bw, d->bh);
        for (int k = 0; k < SWEEP_LOD_DIRS; k++)
            SWEEP_BORDER(j.ddir[k], d->bw, d->bh);
        render_sweep_maxmip(d, p); /* its max-mip and zmax, as level 0's */
        for (int k = 0; k < SWEEP_LOD_DIRS; k++)
            lv[n + l * SWEEP_LOD_DIRS + k].zmax = d->zmax;
        src = d;
    }
    arena_rewind(a, ws);
    sw->lod = lv;
    sw->lod_n = n;
    return VF_OK;
nomem:
    arena_rewind(a, mk);
    sw->lod_n = 0;
    sw->lod = NULL;
    return err_set(e, VF_ERR_NOMEM, "sweep: levels: %s", a->error);
}
