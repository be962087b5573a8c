/* render_cast — the scanline back end: per-pixel rays through the visible
 * instances.
 *
 * Per ray and instance: clip to the volume box in voxel space, then walk the
 * instance's dual-grid max-height pyramid (scene_accel) from the coarsest
 * level: a cell the ray stays above is skipped whole, a cell it dips into
 * is split into its four children, and at level 0 only the part of the ray
 * below the cell's bound is sampled, every `step` voxels. A sample above the
 * density threshold is refined by bisection between it and the last point
 * known to be below (a sample, or the end of a skipped stretch, where
 * density is exactly 0). Colour is density-weighted trilinear (no dark
 * fringe from empty neighbours), shading is Lambert + ambient from the
 * density gradient, then distance fog towards the horizon colour. Media
 * instances are composited front to back in front of the opaque hit with
 * early termination.
 *
 * Everything is float in voxel units relative to the eye (the front end
 * subtracts the eye in double), so far-away cameras lose no precision.
 * Reads the frame state only; writes only its own row. */
#include "render_local.h"

#include <math.h>
#include <string.h>

#define SKY_ZENITH_R 0.24f
#define SKY_ZENITH_G 0.42f
#define SKY_ZENITH_B 0.78f
#define SKY_HORIZON_R 0.72f
#define SKY_HORIZON_G 0.80f
#define SKY_HORIZON_B 0.90f
#define AMBIENT 0.35f
#define DIFFUSE 0.75f

/* ---- voxel access ------------------------------------------------------ */

static inline uint32_t fetch(const volume *v, int terrain, int i, int j, int k)
{
    if (terrain) {
        i = i < 0 ? 0 : (i >= v->nx ? v->nx - 1 : i);
        j = j < 0 ? 0 : (j >= v->ny ? v->ny - 1 : j);
    } else if (i < 0 || j < 0 || k < 0 || i >= v->nx || j >= v->ny) {
        return 0;
    }
    if (k >= v->nz)
        return 0;
    size_t c = (size_t)j * (size_t)v->nx + (size_t)i;
    if (v->sparse) {
        int lo = v->col_lo[c], n = v->col_n[c];
        const uint32_t *col = v->vox + v->col_off[c];
        if (k >= lo + n)
            return 0;
        if (k >= lo && k >= 0)
            return col[k - lo];
        return n ? (col[0] | 0xFF000000u) : 0xFF000000u;
    }
    const uint32_t *col = v->vox + c * (size_t)v->nz;
    return k < 0 ? (col[0] | 0xFF000000u) : col[k];
}

/* The 8 voxels around p (cell-centred: voxel k's sample sits at k + 0.5)
 * and the fractional position inside that cell. */
typedef struct cell8 {
    uint32_t c[8]; /* index bit 0: +i, bit 1: +j, bit 2: +k */
    float fx, fy, fz;
} cell8;

static inline void gather(const volume *v, int terrain, float x, float y, float z, cell8 *g)
{
    float u = x - 0.5f, w = y - 0.5f, s = z - 0.5f;
    float fu = floorf(u), fw = floorf(w), fs = floorf(s);
    int i = (int)fu, j = (int)fw, k = (int)fs;
    g->fx = u - fu;
    g->fy = w - fw;
    g->fz = s - fs;
    if (!v->sparse && i >= 0 && j >= 0 && k >= 0 && i + 1 < v->nx && j + 1 < v->ny &&
        k + 1 < v->nz) {
        size_t si = (size_t)v->nz, sj = (size_t)v->nx * (size_t)v->nz;
        const uint32_t *p = v->vox + (size_t)j * sj + (size_t)i * si + (size_t)k;
        g->c[0] = p[0];
        g->c[1] = p[si];
        g->c[2] = p[sj];
        g->c[3] = p[sj + si];
        g->c[4] = p[1];
        g->c[5] = p[si + 1];
        g->c[6] = p[sj + 1];
        g->c[7] = p[sj + si + 1];
        return;
    }
    for (int n = 0; n < 8; n++)
        g->c[n] = fetch(v, terrain, i + (n & 1), j + ((n >> 1) & 1), k + ((n >> 2) & 1));
}

static inline float lerp(float a, float b, float t) { return a + (b - a) * t; }

static inline float tri_alpha(const cell8 *g)
{
    float a[8];
    for (int n = 0; n < 8; n++)
        a[n] = (float)(g->c[n] >> 24);
    float x0 = lerp(a[0], a[1], g->fx), x1 = lerp(a[2], a[3], g->fx);
    float x2 = lerp(a[4], a[5], g->fx), x3 = lerp(a[6], a[7], g->fx);
    return lerp(lerp(x0, x1, g->fy), lerp(x2, x3, g->fy), g->fz);
}

static inline float density(const rinst *ri, int interp, float x, float y, float z)
{
    if (interp == RENDER_NEAREST) {
        return (float)(fetch(ri->v, ri->terrain, (int)floorf(x), (int)floorf(y), (int)floorf(z)) >>
                       24);
    }
    cell8 g;
    gather(ri->v, ri->terrain, x, y, z, &g);
    return tri_alpha(&g);
}

/* ---- opaque traversal -------------------------------------------------- */

/* Clips o + t d to [0,ext] (voxel box); returns 0 if it misses [t0, t1]. */
static inline int clip_box(const float o[3], const float d[3], const float ext[3], float *t0,
                           float *t1)
{
    float a = *t0, b = *t1;
    for (int i = 0; i < 3; i++) {
        if (d[i] == 0.0f) {
            if (o[i] < 0.0f || o[i] > ext[i])
                return 0;
            continue;
        }
        float inv = 1.0f / d[i];
        float ta = (0.0f - o[i]) * inv, tb = (ext[i] - o[i]) * inv;
        if (ta > tb) {
            float tmp = ta;
            ta = tb;
            tb = tmp;
        }
        a = ta > a ? ta : a;
        b = tb < b ? tb : b;
    }
    *t0 = a;
    *t1 = b;
    return a <= b;
}

typedef struct march {
    float t_below; /* last t known to be below the threshold; < 0: none */
    float hit;
} march;

/* Bisection between a point below and one above the threshold. */
static float refine(const rinst *ri, const render_opts *o, const float oo[3], const float d[3],
                    float lo, float hi)
{
    for (int it = 0; it < o->refine; it++) {
        float mid = 0.5f * (lo + hi);
        float dn = density(ri, o->interp, oo[0] + d[0] * mid, oo[1] + d[1] * mid,
                           oo[2] + d[2] * mid);
        if (dn > o->threshold)
            hi = mid;
        else
            lo = mid;
    }
    return hi;
}

/* Samples [ta, tb] every st (world metres); returns 1 on a hit (m->hit). */
static int march_span(const rinst *ri, const render_opts *o, const float d[3], float ta, float tb,
                      float st, march *m, uint64_t *steps)
{
    const float *oo = ri->o;
    /* t from an integer count: no drift, and no stall when st < ulp(t). */
    float span = (tb - ta) / st;
    uint32_t kmax = span < 4.0e9f ? (uint32_t)span + 1u : 4000000000u;
    for (uint32_t k = 0;; k++) {
        float t = k >= kmax ? tb : ta + (float)k * st;
        if (t > tb)
            t = tb;
        float dn = density(ri, o->interp, oo[0] + d[0] * t, oo[1] + d[1] * t, oo[2] + d[2] * t);
        (*steps)++;
        if (dn > o->threshold) {
            m->hit = m->t_below >= 0.0f ? refine(ri, o, oo, d, m->t_below, t) : t;
            return 1;
        }
        m->t_below = t;
        if (t >= tb)
            return 0;
    }
}

/* One opaque instance; returns 1 with *t_hit when the ray hits in [t0, t1]. */
static int cast_inst(const rinst *ri, const render_opts *o, const float dw[3], float t0, float t1,
                     float *t_hit, uint64_t *steps)
{
    float d[3];
    for (int i = 0; i < 3; i++)
        d[i] = ri->m[i * 3] * dw[0] + ri->m[i * 3 + 1] * dw[1] + ri->m[i * 3 + 2] * dw[2];
    float ext[3] = {ri->ext[0], ri->ext[1], ri->hmax < ri->ext[2] ? ri->hmax : ri->ext[2]};
    float ta = t0, tb = t1;
    const float *oo = ri->o;
    if (!clip_box(oo, d, ext, &ta, &tb))
        return 0;
    float dlen = sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    float st = o->step / dlen;
    march m = {-1.0f, 0.0f}; /* the box entry point may already be solid */
    if (!o->skip) {
        if (march_span(ri, o, d, ta, tb, st, &m, steps)) {
            *t_hit = m.hit;
            return 1;
        }
        return 0;
    }
    const scene_accel *ac = ri->ac;
    /* Dual grid: x' = x + 0.5. */
    float ox = oo[0] + 0.5f, oy = oo[1] + 0.5f, oz = oo[2];
    float idx = d[0] != 0.0f ? 1.0f / d[0] : INFINITY;
    float idy = d[1] != 0.0f ? 1.0f / d[1] : INFINITY;
    float idz = d[2] != 0.0f ? 1.0f / d[2] : 0.0f;
    int top = ac->levels - 1, l = top;
    /* Minimum progress per iteration (1e-4 voxel sideways, and at least a
     * few float ulps of t), so boundary rounding cannot stall. */
    float eps = 1e-4f / (fabsf(d[0]) + fabsf(d[1]) + 1e-20f);
    float t = ta;
    while (t < tb) {
        (*steps)++;
        float s = (float)(1 << l), is = 1.0f / s; /* powers of two: exact */
        float px = ox + d[0] * t, py = oy + d[1] * t;
        int cx = (int)floorf(px * is), cy = (int)floorf(py * is);
        int wl = ac->w[l], hl = ac->h[l];
        cx = cx < 0 ? 0 : (cx >= wl ? wl - 1 : cx);
        cy = cy < 0 ? 0 : (cy >= hl ? hl - 1 : cy);
        float x0 = (float)cx * s, y0 = (float)cy * s;
        float tx = d[0] > 0.0f ? (x0 + s - ox) * idx : (d[0] < 0.0f ? (x0 - ox) * idx : INFINITY);
        float ty = d[1] > 0.0f ? (y0 + s - oy) * idy : (d[1] < 0.0f ? (y0 - oy) * idy : INFINITY);
        int xexit = tx <= ty;
        float te = xexit ? tx : ty;
        float minstep = fmaxf(eps, fabsf(t) * 2.5e-7f);
        if (te < t + minstep)
            te = t + minstep;
        if (te > tb)
            te = tb;
        float H = (float)ac->m[l][(size_t)cy * (size_t)wl + (size_t)cx] + 0.5f;
        float z0 = oz + d[2] * t, z1 = oz + d[2] * te;
        float zmin = z0 < z1 ? z0 : z1;
        if (zmin >= H) {
            m.t_below = te; /* density is 0 all along a skipped stretch */
            /* Go up a level when leaving the parent cell. */
            if (l < top) {
                int c = xexit ? cx : cy;
                int dir = xexit ? (d[0] > 0.0f) : (d[1] > 0.0f);
                if ((dir && (c & 1)) || (!dir && !(c & 1)))
                    l++;
            }
            t = te;
            continue;
        }
        if (l > 0) {
            l--;
            continue;
        }
        float sa = t, sb = te;
        if (d[2] < 0.0f) {
            float tc = (H - oz) * idz;
            if (tc > sa) {
                sa = tc;
                m.t_below = tc;
            }
        } else if (d[2] > 0.0f) {
            float tc = (H - oz) * idz;
            if (tc < sb)
                sb = tc;
        }
        if (march_span(ri, o, d, sa, sb, st, &m, steps)) {
            *t_hit = m.hit;
            return 1;
        }
        if (sb < te)
            m.t_below = te;
        {
            int c = xexit ? cx : cy;
            int dir = xexit ? (d[0] > 0.0f) : (d[1] > 0.0f);
            if ((dir && (c & 1)) || (!dir && !(c & 1)))
                l++;
        }
        t = te;
    }
    return 0;
}

float render_cast_opaque(const rframe *f, const int *list, int n, const float d[3], float t0,
                         float t1, int *hit_inst, float hit_p[3], uint64_t *steps)
{
    float best = t1;
    int bi = -1;
    for (int k = 0; k < n; k++) {
        const rinst *ri = &f->vis[list[k]];
        if (ri->mindist >= best)
            break; /* sorted by mindist: nothing further can be nearer */
        if (ri->kind == SCENE_MEDIA)
            continue;
        float th;
        if (cast_inst(ri, &f->o, d, t0, best, &th, steps) && th < best) {
            best = th;
            bi = list[k];
        }
    }
    *hit_inst = bi;
    if (bi < 0)
        return INFINITY;
    const rinst *ri = &f->vis[bi];
    float dl[3];
    for (int i = 0; i < 3; i++) {
        dl[i] = ri->m[i * 3] * d[0] + ri->m[i * 3 + 1] * d[1] + ri->m[i * 3 + 2] * d[2];
        hit_p[i] = ri->o[i] + dl[i] * best;
    }
    return best;
}

/* ---- shading ----------------------------------------------------------- */

static void sky(const float d[3], float c[3])
{
    float z = d[2] > 0.0f ? d[2] : 0.0f;
    float k = sqrtf(z);
    c[0] = lerp(SKY_HORIZON_R, SKY_ZENITH_R, k);
    c[1] = lerp(SKY_HORIZON_G, SKY_ZENITH_G, k);
    c[2] = lerp(SKY_HORIZON_B, SKY_ZENITH_B, k);
}

/* Density-weighted trilinear colour and the local gradient at p. */
static void surface(const rframe *f, const rinst *ri, const float p[3], float col[3], float g[3])
{
    const volume *v = ri->v;
    cell8 c8;
    if (f->o.interp == RENDER_NEAREST) {
        uint32_t vx =
            fetch(v, ri->terrain, (int)floorf(p[0]), (int)floorf(p[1]), (int)floorf(p[2]));
        col[0] = (float)(vx & 255) / 255.0f;
        col[1] = (float)((vx >> 8) & 255) / 255.0f;
        col[2] = (float)((vx >> 16) & 255) / 255.0f;
    }
    gather(v, ri->terrain, p[0], p[1], p[2], &c8);
    float w[8], a[8];
    for (int n = 0; n < 8; n++) {
        float wx = (n & 1) ? c8.fx : 1.0f - c8.fx;
        float wy = (n & 2) ? c8.fy : 1.0f - c8.fy;
        float wz = (n & 4) ? c8.fz : 1.0f - c8.fz;
        a[n] = (float)(c8.c[n] >> 24);
        w[n] = wx * wy * wz;
    }
    if (f->o.interp != RENDER_NEAREST) {
        float sr = 0, sg = 0, sb = 0, sw = 0;
        for (int n = 0; n < 8; n++) {
            float wa = w[n] * a[n];
            sr += wa * (float)(c8.c[n] & 255);
            sg += wa * (float)((c8.c[n] >> 8) & 255);
            sb += wa * (float)((c8.c[n] >> 16) & 255);
            sw += wa;
        }
        float inv = sw > 0.0f ? 1.0f / (255.0f * sw) : 0.0f;
        col[0] = sr * inv;
        col[1] = sg * inv;
        col[2] = sb * inv;
    }
    if (f->o.normal == RENDER_NORMAL_CENTRAL) {
        const int in = RENDER_TRILINEAR;
        g[0] = density(ri, in, p[0] + 1, p[1], p[2]) - density(ri, in, p[0] - 1, p[1], p[2]);
        g[1] = density(ri, in, p[0], p[1] + 1, p[2]) - density(ri, in, p[0], p[1] - 1, p[2]);
        g[2] = density(ri, in, p[0], p[1], p[2] + 1) - density(ri, in, p[0], p[1], p[2] - 1);
    } else {
        /* d/dx of the trilinear form inside the cell. */
        float fx = c8.fx, fy = c8.fy, fz = c8.fz;
        g[0] = ((a[1] - a[0]) * (1 - fy) + (a[3] - a[2]) * fy) * (1 - fz) +
               ((a[5] - a[4]) * (1 - fy) + (a[7] - a[6]) * fy) * fz;
        g[1] = ((a[2] - a[0]) * (1 - fx) + (a[3] - a[1]) * fx) * (1 - fz) +
               ((a[6] - a[4]) * (1 - fx) + (a[7] - a[5]) * fx) * fz;
        g[2] = ((a[4] - a[0]) * (1 - fx) + (a[5] - a[1]) * fx) * (1 - fy) +
               ((a[6] - a[2]) * (1 - fx) + (a[7] - a[3]) * fx) * fy;
    }
}

static void shade_hit(const rframe *f, const rinst *ri, const float p[3], const float d[3],
                      float t, float c[3])
{
    float col[3] = {0, 0, 0}, g[3] = {0, 0, 0};
    surface(f, ri, p, col, g);
    /* Outward normal in world: -(to_local^T grad). */
    float n[3];
    for (int i = 0; i < 3; i++)
        n[i] = -(ri->m[i] * g[0] + ri->m[3 + i] * g[1] + ri->m[6 + i] * g[2]);
    float nl = sqrtf(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    float lam;
    if (nl > 1e-12f) {
        float nd = (n[0] * f->sun[0] + n[1] * f->sun[1] + n[2] * f->sun[2]) / nl;
        lam = nd > 0.0f ? nd : 0.0f;
    } else {
        lam = 0.0f; /* inside uniform solid (camera in the ground): ambient only */
    }
    float k = AMBIENT + DIFFUSE * lam;
    for (int i = 0; i < 3; i++)
        c[i] = col[i] * k;
    if (f->fog > 0.0f) {
        float fo = expf(-f->fog * t);
        float hz[3];
        float dh[3] = {d[0], d[1], 0.0f};
        sky(dh, hz);
        for (int i = 0; i < 3; i++)
            c[i] = c[i] * fo + hz[i] * (1.0f - fo);
    }
}

/* Front-to-back emission/absorption through the media instances in list,
 * up to t_end; returns transmittance, adds emitted light into acc. */
static float composite_media(const rframe *f, const int *list, int n, const float dw[3], float t0,
                             float t_end, float acc[3], uint64_t *steps)
{
    float T = 1.0f;
    for (int k = 0; k < n && T > 1.0f / 256.0f; k++) {
        const rinst *ri = &f->vis[list[k]];
        if (ri->kind != SCENE_MEDIA || ri->mindist >= t_end)
            continue;
        float d[3];
        for (int i = 0; i < 3; i++)
            d[i] = ri->m[i * 3] * dw[0] + ri->m[i * 3 + 1] * dw[1] + ri->m[i * 3 + 2] * dw[2];
        float ta = t0, tb = t_end;
        if (!clip_box(ri->o, d, ri->ext, &ta, &tb))
            continue;
        float dlen = sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        float dt = f->o.media_step / dlen;
        float light = AMBIENT + DIFFUSE * (f->sun[2] > 0.0f ? f->sun[2] : 0.0f);
        for (float t = ta + 0.5f * dt; t < tb && T > 1.0f / 256.0f; t += dt) {
            float dn = density(ri, RENDER_TRILINEAR, ri->o[0] + d[0] * t, ri->o[1] + d[1] * t,
                               ri->o[2] + d[2] * t);
            (*steps)++;
            if (dn <= 0.0f)
                continue;
            float seg = (t + dt > tb ? tb - t + 0.5f * dt : dt);
            float alpha = 1.0f - expf(-ri->sigma * (dn / 255.0f) * seg);
            for (int i = 0; i < 3; i++)
                acc[i] += T * alpha * ri->albedo[i] * light;
            T *= 1.0f - alpha;
        }
    }
    return T;
}

/* Colour of one primary sample with unit world direction d. */
static void trace(const rframe *f, const int *list, int n, const float d[3], float c[3],
                  uint64_t *steps, uint64_t *miss)
{
    float cosf_ = d[0] * f->fwd[0] + d[1] * f->fwd[1] + d[2] * f->fwd[2];
    float t0 = f->near_m / cosf_, t1 = f->far_m / cosf_;
    int hi;
    float p[3];
    float t = render_cast_opaque(f, list, n, d, t0, t1, &hi, p, steps);
    if (hi >= 0) {
        shade_hit(f, &f->vis[hi], p, d, t, c);
    } else {
        sky(d, c);
        t = t1;
        (*miss)++;
    }
    float acc[3] = {0, 0, 0};
    float T = composite_media(f, list, n, d, t0, t, acc, steps);
    if (T < 1.0f)
        for (int i = 0; i < 3; i++)
            c[i] = acc[i] + T * c[i];
}

static inline uint8_t to_u8(float v)
{
    v = v < 0.0f ? 0.0f : (v > 1.0f ? 1.0f : v);
    return (uint8_t)(v * 255.0f + 0.5f);
}

/* Inward-facing plane through the eye containing directions a and b. */
static void plane(const float a[3], const float b[3], const float inside[3], float n[3])
{
    n[0] = a[1] * b[2] - a[2] * b[1];
    n[1] = a[2] * b[0] - a[0] * b[2];
    n[2] = a[0] * b[1] - a[1] * b[0];
    if (n[0] * inside[0] + n[1] * inside[1] + n[2] * inside[2] < 0.0f)
        for (int i = 0; i < 3; i++)
            n[i] = -n[i];
}

static int box_outside(const float n[3], const rinst *ri)
{
    float s = 0.0f;
    for (int i = 0; i < 3; i++)
        s += n[i] * (n[i] > 0.0f ? ri->box_hi[i] : ri->box_lo[i]);
    return s < 0.0f;
}

/* The instances whose box meets this row's band of the frustum. */
static int row_list(const rframe *f, int row, int *list)
{
    float sy0 = (1.0f - 2.0f * (float)row / (float)f->h) * f->ty;
    float sy1 = (1.0f - 2.0f * (float)(row + 1) / (float)f->h) * f->ty;
    float syc = 0.5f * (sy0 + sy1);
    float a[3], b[3], mid[3], nt[3], nb[3];
    for (int i = 0; i < 3; i++) {
        a[i] = f->fwd[i] + sy0 * f->up[i];
        b[i] = f->fwd[i] + sy1 * f->up[i];
        mid[i] = f->fwd[i] + syc * f->up[i];
    }
    plane(f->right, a, mid, nt);
    plane(f->right, b, mid, nb);
    int n = 0;
    for (int k = 0; k < f->nvis; k++) {
        const rinst *ri = &f->vis[k];
        if (ri->mindist > 0.0f && (box_outside(nt, ri) || box_outside(nb, ri)))
            continue;
        list[n++] = k;
    }
    return n;
}

void render_cast_row(void *ctx, uint32_t row, uint32_t worker)
{
    render_ctx *rc = ctx;
    const rframe *f = &rc->f;
    int *list = rc->rowlist + (size_t)worker * (size_t)rc->d.max_instances;
    int n = row_list(f, (int)row, list);
    uint64_t steps = 0, miss = 0;
    int ss = f->o.ssaa;
    float inv_ss = 1.0f / (float)ss;
    uint8_t *out = f->rgb + (size_t)row * f->stride;
    for (int x = 0; x < f->w; x++) {
        float sum[3] = {0, 0, 0};
        for (int sy = 0; sy < ss; sy++)
            for (int sx = 0; sx < ss; sx++) {
                float px = (float)x + ((float)sx + 0.5f) * inv_ss;
                float py = (float)row + ((float)sy + 0.5f) * inv_ss;
                float u = (2.0f * px / (float)f->w - 1.0f) * f->tx;
                float v = (1.0f - 2.0f * py / (float)f->h) * f->ty;
                float d[3];
                for (int i = 0; i < 3; i++)
                    d[i] = f->fwd[i] + u * f->right[i] + v * f->up[i];
                float il = 1.0f / sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
                d[0] *= il;
                d[1] *= il;
                d[2] *= il;
                float c[3];
                trace(f, list, n, d, c, &steps, &miss);
                sum[0] += c[0];
                sum[1] += c[1];
                sum[2] += c[2];
            }
        float k = inv_ss * inv_ss;
        out[3 * x] = to_u8(sum[0] * k);
        out[3 * x + 1] = to_u8(sum[1] * k);
        out[3 * x + 2] = to_u8(sum[2] * k);
    }
    rc->row_steps[row] = steps;
    rc->row_miss[row] = miss;
}
