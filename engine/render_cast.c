/* render_cast — the scanline back end: per-pixel rays through the visible
 * instances.
 *
 * A row is cut into packets of pixels; per packet and instance a
 * conservative walk of the packet's footprint through the instance's
 * pyramid gives the depth where any of its rays can first hit (packet_start),
 * refined per 8-pixel sub-packet. Per ray and instance: clip to the volume
 * box in voxel space, then walk the dual-grid max-height pyramid
 * (scene_accel, and its surface pyramid when built): a cell the ray stays
 * above is skipped, a cell it dips into is split, and at level 0 the part of
 * the ray below the cell's bound is sampled on a fixed lattice t = k * step
 * plus geometric points (box entry, level-0 cell entry below the bound, box
 * exit). Since no sample position depends on where the walk started, the
 * packet bounds change no pixel. The first sample above the threshold is
 * refined by false position from the lattice point before it. Colour is
 * density-weighted trilinear (no dark fringe from empty neighbours),
 * shading is Lambert + ambient from the density gradient (central
 * differences, one pass over the voxels), then distance fog towards the
 * horizon colour. Media instances are composited front to back in front of
 * the opaque hit with early termination.
 *
 * Everything is float in voxel units relative to the eye (the front end
 * subtracts the eye in double), so far-away cameras lose no precision.
 * Reads the frame state only; writes only its own row; per-job scratch
 * (the packet's rays, < 16 KB) is on the stack. */
#include "maxpyr.h"
#include "media_occ.h"
#include "render_local.h"
#include "render_surface.h"

#include <math.h>
#include <stddef.h>
#include <string.h>


/* ---- voxel access ------------------------------------------------------ */

/* fminf/fmaxf are libm calls on the x86-64 baseline; no NaNs reach these. */
static inline float minf(float a, float b) { return a < b ? a : b; }
static inline float maxf(float a, float b) { return a > b ? a : b; }

/* Density at voxel-space point (x, y, z) of the instance (shade.h). */
static inline __attribute__((always_inline)) float density(const rinst *ri, int interp, float x,
                                                             float y, float z)
{
    return shade_density(&ri->sv, interp, x, y, z);
}

/* ---- opaque traversal -------------------------------------------------- */

/* Clips o + t d to [0,ext] (voxel box); returns 0 if it misses [t0, t1]. */
static inline int clip_box(const float o[3], const float d[3], const float ext[3], float *t0,
                           float *t1)
{
    return render_clip_box(o, d, NULL, ext, t0, t1);
}

/* Refines a threshold crossing between lo (below) and hi (above, density
 * dhi); dlo is the density at lo when the caller sampled it, else NAN (it is
 * then evaluated: the result must not depend on what the traversal happened
 * to sample). Trilinear density along a ray is smooth inside a cell, so the
 * crossing is found by false position (Illinois variant: the stale end's
 * value is halved so both ends move) and the answer is the interpolated root
 * of the final bracket; nearest density is a step function: bisection,
 * answering the point above. refine = 0 returns hi. */
static float refine(const rinst *ri, const render_opts *o, const float oo[3], const float d[3],
                    float lo, float hi, float dlo, float dhi)
{
    if (o->refine == 0)
        return hi;
    const float thr = o->threshold;
    if (o->interp == RENDER_NEAREST) {
        for (int it = 0; it < o->refine; it++) {
            float mid = 0.5f * (lo + hi);
            float dn = density(ri, o->interp, oo[0] + d[0] * mid, oo[1] + d[1] * mid,
                               oo[2] + d[2] * mid);
            if (dn > thr)
                hi = mid;
            else
                lo = mid;
        }
        return hi;
    }
    if (dlo != dlo)
        dlo = density(ri, o->interp, oo[0] + d[0] * lo, oo[1] + d[1] * lo, oo[2] + d[2] * lo);
    float fa = dlo - thr, fb = dhi - thr; /* fa <= 0 < fb */
    if (fa > 0.0f)
        fa = 0.0f; /* lo is a skipped point: below the threshold by construction */
    int side = 0;
    for (int it = 0; it < o->refine; it++) {
        float m = (fa * hi - fb * lo) / (fa - fb);
        if (!(m > lo && m < hi))
            m = 0.5f * (lo + hi);
        float fm = density(ri, o->interp, oo[0] + d[0] * m, oo[1] + d[1] * m,
                           oo[2] + d[2] * m) - thr;
        if (fm > 0.0f) {
            hi = m;
            fb = fm;
            if (side < 0)
                fa *= 0.5f;
            side = -1;
        } else {
            lo = m;
            fa = fm;
            if (side > 0)
                fb *= 0.5f;
            side = 1;
        }
    }
    float r = (fa * hi - fb * lo) / (fa - fb);
    return r >= lo && r <= hi ? r : hi;
}

/* The samples of a ray sit on a fixed lattice t = k * st (k integer, t in
 * world metres from the eye), wherever the traversal enters: a sample's
 * position does not depend on which pyramid cells or boxes were skipped on
 * the way, so skipping (and any conservative start bound) changes nothing in
 * the image. The first lattice sample above the threshold is the hit; it is
 * refined between the lattice point before it (density below the threshold:
 * either sampled or inside a skipped stretch) and itself, never
 * before tmin (the near plane) and, when tz (a point of the same level-0
 * cell where the ray is above the cell's bound, so below the threshold; a
 * property of the cell, not of the traversal) is nearer, from tz. Samples [sa, sb];
 * returns 1 on a hit. */
static int march_span_z(const rinst *ri, const render_opts *o, const float d[3], float sa,
                        float sb, float st, float tmin, float tz, float *hit, uint64_t *steps)
{
    const float *oo = ri->o;
    float kf = sa / st;
    if (!(sb / st < 4.0e9f)) {
        /* beyond the integer lattice (absurd step/range): plain march from sa */
        for (float t = sa;; t += st) {
            if (t > sb)
                t = sb;
            (*steps)++;
            if (density(ri, o->interp, oo[0] + d[0] * t, oo[1] + d[1] * t, oo[2] + d[2] * t) >
                o->threshold) {
                *hit = t;
                return 1;
            }
            if (t >= sb || t + st == t)
                return 0;
        }
    }
    uint32_t k = kf > 0.0f ? (uint32_t)kf : 0u;
    if ((float)k * st < sa)
        k++;
    float pt = -INFINITY, pdn = 0.0f; /* the previous sample of this span */
    for (;; k++) {
        float t = (float)k * st;
        if (t > sb)
            return 0;
        float dn = density(ri, o->interp, oo[0] + d[0] * t, oo[1] + d[1] * t, oo[2] + d[2] * t);
        (*steps)++;
        if (dn > o->threshold) {
            float lo = k ? (float)(k - 1) * st : 0.0f;
            lo = lo < tmin ? tmin : lo;
            lo = lo < tz && tz < t ? tz : lo;
            *hit = lo < t ? refine(ri, o, oo, d, lo, t, lo == pt ? pdn : NAN, dn) : t;
            return 1;
        }
        pt = t;
        pdn = dn;
    }
}

static int march_span(const rinst *ri, const render_opts *o, const float d[3], float sa, float sb,
                      float st, float tmin, float *hit, uint64_t *steps)
{
    return march_span_z(ri, o, d, sa, sb, st, tmin, -INFINITY, hit, steps);
}

/* Height above a column's top (voxel units) from which density can no
 * longer exceed the threshold: trilinear density at z is at most
 * 255 (top + 0.5 - z) (the top voxel blends with the empty one above),
 * nearest density is 0 from z = top. Pyramid tests use top + this offset,
 * with a 0.01 voxel margin so a sample the bound skips stays below the
 * threshold by 2.5 density units whatever the rounding. */
static inline float bound_off(const render_opts *o)
{
    float off = o->interp == RENDER_NEAREST ? 0.0f : 0.5f - o->threshold / 255.0f;
    off += 0.01f;
    return off < 0.5f ? off : 0.5f;
}

/* The instance's surface pyramid (scene_accel.s) when it applies: built,
 * and a threshold it bounds (density >= 128 needed to exceed it). From a
 * column's s up (+0.5 for trilinear, whose corners reach half a voxel down)
 * every sample stays at or below 127. */
static inline uint16_t *const *surface_pyr(const render_opts *o, const scene_accel *ac)
{
    return o->threshold >= 127.5f && ac->s[0] ? ac->s : NULL;
}

/* The lattice point before t (never before tmin): the refinement's start
 * for a hit found at a non-lattice sample t. */
static inline float lattice_before(float t, float st, float tmin)
{
    float kf = t / st;
    float lo = kf < 4.0e9f ? (float)(uint32_t)kf * st : t - st;
    lo = lo >= t ? lo - st : lo;
    return lo < tmin ? tmin : lo;
}

/* One opaque instance; returns 1 with *t_hit when the ray hits in [t0, t1].
 * tmin is the ray's near-plane distance (refinement never goes before it). */
static int cast_inst(const rinst *ri, const render_opts *o, const float dw[3], float t0, float t1,
                     float tmin, int l0, float *t_hit, uint64_t *steps)
{
    float d[3];
    for (int i = 0; i < 3; i++)
        d[i] = ri->m[i * 3] * dw[0] + ri->m[i * 3 + 1] * dw[1] + ri->m[i * 3 + 2] * dw[2];
    float ext[3] = {ri->ext[0], ri->ext[1], ri->hmax < ri->ext[2] ? ri->hmax : ri->ext[2]};
    float ta = -INFINITY, tb = t1;
    const float *oo = ri->o;
    if (!clip_box(oo, d, ext, &ta, &tb) || tb < t0)
        return 0;
    float dlen = sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    float st = o->step / dlen;
    if (ta >= t0) {
        /* Entering the box (a property of the ray, not of the traversal):
         * sample the entry too, so a sliver shorter than a step is not lost.
         * When a start bound lies past it, it was empty anyway. */
        (*steps)++;
        float dn = density(ri, o->interp, oo[0] + d[0] * ta, oo[1] + d[1] * ta, oo[2] + d[2] * ta);
        if (dn > o->threshold) {
            float lo = lattice_before(ta, st, tmin);
            *t_hit = lo < ta ? refine(ri, o, oo, d, lo, ta, NAN, dn) : ta;
            return 1;
        }
    } else {
        ta = t0;
    }
    if (!o->skip)
        return march_span(ri, o, d, ta, tb, st, tmin, t_hit, steps);
    const scene_accel *ac = ri->ac;
    /* Dual grid: x' = x + 0.5. */
    const float dx = d[0], dy = d[1], dz = d[2];
    const float ox = oo[0] + 0.5f, oy = oo[1] + 0.5f, oz = oo[2];
    const float idx = dx != 0.0f ? 1.0f / dx : INFINITY;
    const float idy = dy != 0.0f ? 1.0f / dy : INFINITY;
    const float idz = dz != 0.0f ? 1.0f / dz : 0.0f;
    const int ax = dx > 0.0f, ay = dy > 0.0f; /* exit through the far (+) edge */
    int top = ac->levels - 1, l = l0 < top ? l0 : top;
    /* Minimum progress per iteration (1e-4 voxel sideways, and at least a
     * few float ulps of t), so boundary rounding cannot stall. */
    const float eps = 1e-4f / (fabsf(dx) + fabsf(dy) + 1e-20f);
    const float hoff = bound_off(o);
    uint16_t *const *sp = surface_pyr(o, ac);
    const float soff = o->interp == RENDER_NEAREST ? 0.01f : 0.51f;
    const maxpyr_ray r = {ox, oy, oz, dx, dy, dz, idx, idy, eps, ax, ay, top};
    float t = ta;
    while (t < tb) {
        (*steps)++;
        int wl = ac->w[l];
        maxpyr_cell ps = maxpyr_cell_at(&r, l, wl, ac->h[l], t, tb);
        int cx = ps.cx, cy = ps.cy;
        float te = ps.te;
        size_t at = (size_t)cy * (size_t)wl + (size_t)cx;
        float H = (float)ac->m[l][at] + hoff;
        if (sp) {
            float hs = (float)sp[l][at] + soff;
            H = hs < H ? hs : H;
        }
        /* skip (and climb when leaving the parent too) or descend */
        if (maxpyr_skip(&r, &ps, H, &l, &t))
            continue;
        float sa = t, sb = te, tz = -INFINITY;
        if (dz < 0.0f) {
            float tc = (H - oz) * idz;
            sa = tc > sa ? tc : sa;
            /* the cell's entry (dual grid lines): above H from there to tc */
            float ex = dx != 0.0f ? ((float)(cx + 1 - ax) - ox) * idx : -INFINITY;
            float ey = dy != 0.0f ? ((float)(cy + 1 - ay) - oy) * idy : -INFINITY;
            float en = ex > ey ? ex : ey;
            tz = tc > en ? tc : -INFINITY;
        } else if (dz > 0.0f) {
            float tc = (H - oz) * idz;
            sb = tc < sb ? tc : sb;
        }
        if (sa == t && t > ta) {
            /* The ray is already below the bound where it enters this cell
             * (a dual grid line: geometric, not traversal-dependent): sample
             * the entry, which catches thin ridges between lattice points. */
            (*steps)++;
            float dn = density(ri, o->interp, oo[0] + dx * t, oo[1] + dy * t, oo[2] + dz * t);
            if (dn > o->threshold) {
                float lo = lattice_before(t, st, tmin);
                *t_hit = lo < t ? refine(ri, o, oo, d, lo, t, NAN, dn) : t;
                return 1;
            }
        }
        if (march_span_z(ri, o, d, sa, sb, st, tmin, tz, t_hit, steps))
            return 1;
        if (sb >= tb && sb > sa) {
            /* Leaving the box below the bound: sample the exit too (a corner
             * sliver may hold no lattice point). */
            (*steps)++;
            float dn = density(ri, o->interp, oo[0] + dx * sb, oo[1] + dy * sb, oo[2] + dz * sb);
            if (dn > o->threshold) {
                float lo = lattice_before(sb, st, tmin);
                lo = lo < tz ? tz : lo;
                *t_hit = lo < sb ? refine(ri, o, oo, d, lo, sb, NAN, dn) : sb;
                return 1;
            }
        }
        maxpyr_leave(&ps, &l, &t);
    }
    return 0;
}

/* cast_inst, or the instance's surface map when render_opts.surface has one. */
static int cast_any(const rinst *ri, const render_opts *o, const float dw[3], float t0, float t1,
                    float tmin, int l0, float *t_hit, uint64_t *steps)
{
    if (ri->hf) {
        float d[3];
        for (int i = 0; i < 3; i++)
            d[i] = ri->m[i * 3] * dw[0] + ri->m[i * 3 + 1] * dw[1] + ri->m[i * 3 + 2] * dw[2];
        return render_surface_cast(ri->hf, ri->o, d, t0, t1, l0, t_hit, steps);
    }
    return cast_inst(ri, o, dw, t0, t1, tmin, l0, t_hit, steps);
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
        if (cast_any(ri, &f->o, d, t0, best, t0, SCENE_ACCEL_LEVELS, &th, steps) && th < best) {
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

static inline void sky(const float d[3], float c[3]) { render_sky(d, c); }

static void shade_hit(const rframe *f, const rinst *ri, const float p[3], const float d[3],
                      float t, float c[3])
{
    shade_lit(&ri->sv, ri->m, (int)f->o.interp, (int)f->o.normal, f->sun, p, c);
    if (f->fog > 0.0f) {
        float fo = expf(-f->fog * t);
        float hz[3];
        float dh[3] = {d[0], d[1], 0.0f};
        sky(dh, hz);
        for (int i = 0; i < 3; i++)
            c[i] = c[i] * fo + hz[i] * (1.0f - fo);
    }
}

/* density() at trilinear for a medium with a byte of density per voxel
 * (ri->dens8, vox's layout): the same value from a quarter of the bytes. */
static inline float density8(const rinst *ri, float x, float y, float z)
{
    float u = x - 0.5f, w = y - 0.5f, s = z - 0.5f;
    int i = render_ifloor(u), j = render_ifloor(w), k = render_ifloor(s);
    if ((unsigned)i < (unsigned)(ri->sv.nx - 1) && (unsigned)j < (unsigned)(ri->sv.ny - 1) &&
        (unsigned)k < (unsigned)(ri->sv.nz - 1)) {
        float fx = u - (float)i, fy = w - (float)j, fz = s - (float)k;
        size_t si = (size_t)ri->sv.nz, sj = ri->sv.sj;
        const uint8_t *p = ri->dens8 + (size_t)j * sj + (size_t)i * si + (size_t)k;
        float x0 = shade_lerp((float)p[0], (float)p[si], fx), x1 = shade_lerp((float)p[sj], (float)p[sj + si], fx);
        float x2 = shade_lerp((float)p[1], (float)p[si + 1], fx);
        float x3 = shade_lerp((float)p[sj + 1], (float)p[sj + si + 1], fx);
        return shade_lerp(shade_lerp(x0, x1, fy), shade_lerp(x2, x3, fy), fz);
    }
    return density(ri, RENDER_TRILINEAR, x, y, z);
}

/* Front-to-back emission/absorption through the media instances in list,
 * up to t_end; returns transmittance, adds emitted light into acc. */
float render_composite_media(const rframe *f, const int *list, int n, const float dw[3],
                             float t0, float t_end, float acc[3], uint64_t *steps)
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
        /* the pyramid's level 0 (dual cells of the max column tops): a sample
         * at or above its cell's top + 0.5 has zero trilinear density, so it is
         * skipped without the 8 fetches (the result is the same) */
        const uint16_t *m0 = ri->ac && ri->ac->levels > 0 ? ri->ac->m[0] : NULL;
        const int aw = m0 ? ri->ac->w[0] : 0, ah = m0 ? ri->ac->h[0] : 0;
        /* the empty-space grid (media_occ.h): the march runs over the occupied
         * extent only and, at spacings of a quarter brick or finer (a brick's
         * test then saves at least four samples' work), jumps the bricks that
         * read zero; on the same sample lattice (t advanced by the same
         * additions), so the same result */
        const media_occ *oc = ri->occ;
        const int bricks = oc && f->o.media_step <= 0.25f * (float)MEDIA_OCC_B;
        float t = ta + 0.5f * dt, tstop = tb, tknown = -INFINITY, inv[3] = {0, 0, 0};
        if (oc) {
            float oa = ta, ob = tb;
            if (!render_clip_box(ri->o, d, oc->lo, oc->hi, &oa, &ob))
                continue;
            tstop = ob;
            while (t < oa)
                t += dt;
            for (int i = 0; bricks && i < 3; i++)
                inv[i] = d[i] != 0.0f ? 1.0f / d[i] : 0.0f;
        }
        for (; t < tstop && T > 1.0f / 256.0f; t += dt) {
            float px = ri->o[0] + d[0] * t, py = ri->o[1] + d[1] * t, pz = ri->o[2] + d[2] * t;
            if (bricks && !(t < tknown)) {
                /* a new brick: where the ray leaves it */
                const float p[3] = {px, py, pz};
                int b[3];
                float te = INFINITY;
                for (int i = 0; i < 3; i++) {
                    b[i] = render_ifloor(p[i] * (1.0f / (float)MEDIA_OCC_B));
                    if (d[i] == 0.0f)
                        continue;
                    float edge = (float)((b[i] + (d[i] > 0.0f)) * MEDIA_OCC_B);
                    float ti = (edge - ri->o[i]) * inv[i];
                    te = ti < te ? ti : te;
                }
                if (media_occ_at(oc, b[0], b[1], b[2]) == 0) {
                    while (t + dt < te) /* the samples before the exit: density 0 */
                        t += dt;
                    continue;
                }
                tknown = te;
            }
            (*steps)++;
            if (m0) {
                int cx = render_ifloor(px + 0.5f), cy = render_ifloor(py + 0.5f);
                cx = cx < 0 ? 0 : (cx >= aw ? aw - 1 : cx);
                cy = cy < 0 ? 0 : (cy >= ah ? ah - 1 : cy);
                if (pz >= (float)m0[(size_t)cy * (size_t)aw + (size_t)cx] + 0.5f)
                    continue;
            }
            float dn = ri->dens8 ? density8(ri, px, py, pz) : density(ri, RENDER_TRILINEAR, px, py, pz);
            if (dn <= 0.0f)
                continue;
            float seg = (t + dt > tb ? tb - t + 0.5f * dt : dt);
            /* 1 - e^-x: its series to x^4 below 1/4 (error < 1e-5 of x), no expf */
            float x = ri->sigma * (dn / 255.0f) * seg;
            float alpha = x < 0.25f ? x * (1.0f - 0.5f * x * (1.0f - (1.0f / 3.0f) * x *
                                                                     (1.0f - 0.25f * x)))
                                    : 1.0f - expf(-x);
            for (int i = 0; i < 3; i++)
                acc[i] += T * alpha * ri->albedo[i] * light;
            T *= 1.0f - alpha;
        }
    }
    return T;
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

/* ---- packets --------------------------------------------------------- */

/* A packet is a run of up to PACKET_W pixels of one scanline (all their
 * ssaa samples). Their directions (unnormalised, dir . fwd = 1, so a point
 * at view depth z is eye + z * dir) are convex combinations of the packet's
 * corner directions, and every coordinate of eye + z * dir is multilinear in
 * (z, u, v): over a depth slab [z0, z1] the packet lies inside the box of its
 * corner points, and its lowest point is one of them. packet_start walks the
 * slab through an instance's pyramid: a slab whose lowest corner is above
 * the bound (bound_off) of every cell its footprint touches holds no hit for
 * any ray of the packet, so each ray may start at the depth
 * where the first non-empty slab begins. Because samples sit on the fixed
 * lattice (march_span), starting there leaves every pixel bit-identical to
 * starting at the near plane: the bound only saves traversal. */
#define PACKET_W 32
#define PACKET_SUB 8
#define PACKET_MAX 512 /* samples per packet: 14 KB of job stack; fewer pixels at ssaa > 4 */

static float packet_start(const rinst *ri, const render_opts *o, const float cw[4][3], int nc,
                          float zlo, float zhi, float hoff, int L0, uint64_t *steps)
{
    uint16_t *const *sp = surface_pyr(o, ri->ac);
    const float soff = o->interp == RENDER_NEAREST ? 0.01f : 0.51f;
    float D[4][3];
    float cen[3] = {0, 0, 0};
    for (int c = 0; c < nc; c++)
        for (int i = 0; i < 3; i++) {
            D[c][i] = ri->m[i * 3] * cw[c][0] + ri->m[i * 3 + 1] * cw[c][1] +
                      ri->m[i * 3 + 2] * cw[c][2];
            cen[i] += D[c][i] / (float)nc;
        }
    float len = sqrtf(cen[0] * cen[0] + cen[1] * cen[1] + cen[2] * cen[2]);
    if (!(len > 0.0f))
        return zlo;
    const scene_accel *ac = ri->ac;
    const float ox = ri->o[0] + 0.5f, oy = ri->o[1] + 0.5f, oz = ri->o[2];
    const float X1 = ri->ext[0] + 0.5f, Y1 = ri->ext[1] + 0.5f, zt = ri->hmax;
    const int top = ac->levels - 1;
    int L = top < L0 ? top : L0;
    float z = zlo;
    while (z < zhi) {
        (*steps)++;
        float z1 = z + (float)(1 << L) / len;
        z1 = z1 > zhi ? zhi : z1;
        if (!(z1 > z))
            return z; /* slab below float resolution at this depth: no bound */
        float xmin = INFINITY, xmax = -INFINITY, ymin = INFINITY, ymax = -INFINITY;
        float zmin = INFINITY;
        for (int c = 0; c < nc; c++) {
            float xa = ox + D[c][0] * z, xb = ox + D[c][0] * z1;
            float ya = oy + D[c][1] * z, yb = oy + D[c][1] * z1;
            float za = oz + D[c][2] * z, zb = oz + D[c][2] * z1;
            xmin = minf(xmin, minf(xa, xb));
            xmax = maxf(xmax, maxf(xa, xb));
            ymin = minf(ymin, minf(ya, yb));
            ymax = maxf(ymax, maxf(ya, yb));
            zmin = minf(zmin, minf(za, zb));
        }
        /* Rounding margin: the rays compute their points differently. */
        float mx = 1e-3f + 1e-6f * (fabsf(xmin) + fabsf(xmax));
        float my = 1e-3f + 1e-6f * (fabsf(ymin) + fabsf(ymax));
        xmin -= mx, xmax += mx, ymin -= my, ymax += my;
        zmin -= 1e-3f + 1e-6f * fabsf(zmin);
        int empty = xmax < 0.5f || xmin > X1 || ymax < 0.5f || ymin > Y1 || zmin >= zt;
        if (!empty) {
            xmin = xmin < 0.5f ? 0.5f : xmin;
            ymin = ymin < 0.5f ? 0.5f : ymin;
            xmax = xmax > X1 ? X1 : xmax;
            ymax = ymax > Y1 ? Y1 : ymax;
            float span = maxf(xmax - xmin, ymax - ymin);
            int l = 0;
            while (l < top && (float)(1 << l) < span)
                l++;
            int wl = ac->w[l], hl = ac->h[l];
            int cx0 = render_ifloor(xmin) >> l, cx1 = render_ifloor(xmax) >> l;
            int cy0 = render_ifloor(ymin) >> l, cy1 = render_ifloor(ymax) >> l;
            cx1 = cx1 >= wl ? wl - 1 : cx1;
            cy1 = cy1 >= hl ? hl - 1 : cy1;
            cx0 = cx0 > cx1 ? cx1 : cx0;
            cy0 = cy0 > cy1 ? cy1 : cy0;
            unsigned H = 0, HS = 0;
            const uint16_t *m = ac->m[l], *sm = sp ? sp[l] : NULL;
            for (int cy = cy0; cy <= cy1; cy++)
                for (int cx = cx0; cx <= cx1; cx++) {
                    size_t at = (size_t)cy * (size_t)wl + (size_t)cx;
                    unsigned hv = m[at];
                    H = hv > H ? hv : H;
                    if (sm)
                        HS = sm[at] > HS ? sm[at] : HS;
                }
            float hb = (float)H + hoff;
            if (sm) {
                float hs = (float)HS + soff;
                hb = hs < hb ? hs : hb;
            }
            empty = zmin >= hb;
        }
        if (empty) {
            z = z1;
            L += L < top;
            continue;
        }
        if (L == 0)
            return z;
        L--;
    }
    return INFINITY;
}

/* Corner directions (depth-parameterised) of the samples of pixels
 * [x0, x1) of a row: 2 for one sample row (ssaa 1), else 4. */
static int packet_corners(const rframe *f, int row, int x0, int x1, float cw[4][3])
{
    int ss = f->o.ssaa;
    float inv_ss = 1.0f / (float)ss;
    int nc = ss > 1 ? 4 : 2;
    for (int c = 0; c < nc; c++) {
        float px = (c & 1) ? (float)(x1 - 1) + ((float)ss - 0.5f) * inv_ss
                           : (float)x0 + 0.5f * inv_ss;
        float py = (c & 2) ? (float)row + ((float)ss - 0.5f) * inv_ss
                           : (float)row + 0.5f * inv_ss;
        float u = (2.0f * px / (float)f->w - 1.0f) * f->tx;
        float v = (1.0f - 2.0f * py / (float)f->h) * f->ty;
        for (int i = 0; i < 3; i++)
            cw[c][i] = f->fwd[i] + u * f->right[i] + v * f->up[i];
    }
    return nc;
}

void render_cast_row(void *ctx, uint32_t row, uint32_t worker)
{
    render_ctx *rc = ctx;
    const rframe *f = &rc->f;
    int *list = rc->rowlist + (size_t)worker * (size_t)rc->d.max_instances;
    int n = row_list(f, (int)row, list);
    int media = 0;
    for (int k = 0; k < n; k++)
        media |= f->vis[list[k]].kind == SCENE_MEDIA;
    uint64_t steps = 0, miss = 0;
    int ss = f->o.ssaa;
    float inv_ss = 1.0f / (float)ss;
    uint8_t *out = f->rgb + (size_t)row * f->stride;
    float pd[PACKET_MAX][3], ptn[PACKET_MAX], pbest[PACKET_MAX], pcos[PACKET_MAX];
    const float hoff = bound_off(&f->o);
    int phit[PACKET_MAX];
    int pw = PACKET_MAX / (ss * ss);
    pw = pw < PACKET_W ? pw : PACKET_W;
    for (int x0 = 0; x0 < f->w; x0 += pw) {
        int x1 = x0 + pw < f->w ? x0 + pw : f->w;
        int np = 0;
        for (int x = x0; x < x1; x++)
            for (int sy = 0; sy < ss; sy++)
                for (int sx = 0; sx < ss; sx++) {
                    float px = (float)x + ((float)sx + 0.5f) * inv_ss;
                    float py = (float)row + ((float)sy + 0.5f) * inv_ss;
                    float u = (2.0f * px / (float)f->w - 1.0f) * f->tx;
                    float v = (1.0f - 2.0f * py / (float)f->h) * f->ty;
                    float *d = pd[np];
                    for (int i = 0; i < 3; i++)
                        d[i] = f->fwd[i] + u * f->right[i] + v * f->up[i];
                    float il = 1.0f / sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
                    d[0] *= il;
                    d[1] *= il;
                    d[2] *= il;
                    float cs = d[0] * f->fwd[0] + d[1] * f->fwd[1] + d[2] * f->fwd[2];
                    pcos[np] = cs;
                    ptn[np] = f->near_m / cs;
                    pbest[np] = f->far_m / cs;
                    phit[np] = -1;
                    np++;
                }
        float cw[4][3];
        int nc = packet_corners(f, (int)row, x0, x1, cw);
        int pk = f->o.skip && f->o.packets;
        int per = ss * ss;
        for (int k = 0; k < n; k++) {
            const rinst *ri = &f->vis[list[k]];
            if (ri->kind == SCENE_MEDIA)
                continue;
            float worst = 0.0f;
            for (int r = 0; r < np; r++)
                worst = pbest[r] > worst ? pbest[r] : worst;
            if (ri->mindist >= worst)
                break; /* sorted by mindist: no ray can find a nearer hit */
            float zlo = ri->zbox_lo > f->near_m ? ri->zbox_lo : f->near_m;
            float zhi = ri->zbox_hi < f->far_m ? ri->zbox_hi : f->far_m;
            float zs = pk ? packet_start(ri, &f->o, cw, nc, zlo, zhi, hoff, 2, &steps) : 0.0f;
            if (zs == INFINITY)
                continue;
            /* then sub-packets of PACKET_SUB pixels, each from the bound of
             * the whole packet, tighten it where the footprint is wide */
            for (int xs = x0; xs < x1; xs += PACKET_SUB) {
                int xe = xs + PACKET_SUB < x1 ? xs + PACKET_SUB : x1;
                float zsub = zs;
                if (pk && x1 - x0 > PACKET_SUB) {
                    float cws[4][3];
                    packet_corners(f, (int)row, xs, xe, cws);
                    zsub = packet_start(ri, &f->o, cws, nc, zs, zhi, hoff, 0, &steps);
                    if (zsub == INFINITY)
                        continue;
                }
                for (int r = (xs - x0) * per; r < (xe - x0) * per; r++) {
                    if (ri->mindist >= pbest[r])
                        continue;
                    /* a ray starting at the packet bound is near the surface:
                     * its walk starts at level 0 and climbs while it skips */
                    float ts = zsub / pcos[r] * (1.0f - 1e-5f);
                    int l0 = pk && ts > ptn[r] ? 0 : SCENE_ACCEL_LEVELS;
                    float t0 = ts > ptn[r] ? ts : ptn[r];
                    float th;
                    if (t0 < pbest[r] &&
                        cast_any(ri, &f->o, pd[r], t0, pbest[r], ptn[r], l0, &th, &steps) &&
                        th < pbest[r]) {
                        pbest[r] = th;
                        phit[r] = list[k];
                    }
                }
            }
        }
        int r = 0;
        for (int x = x0; x < x1; x++) {
            float sum[3] = {0, 0, 0};
            for (int q = 0; q < ss * ss; q++, r++) {
                float c[3];
                const float *d = pd[r];
                float t = pbest[r];
                if (phit[r] >= 0) {
                    const rinst *ri = &f->vis[phit[r]];
                    float p[3];
                    for (int i = 0; i < 3; i++)
                        p[i] = ri->o[i] + (ri->m[i * 3] * d[0] + ri->m[i * 3 + 1] * d[1] +
                                           ri->m[i * 3 + 2] * d[2]) * t;
                    shade_hit(f, ri, p, d, t, c);
                } else {
                    sky(d, c);
                    miss++;
                }
                if (f->hf_a > 0.0f) { /* height fog, then the media in front */
                    float tau = phit[r] >= 0 ? render_fog_tau(f->hf_a, f->hf_b, t, d[2] * t)
                                             : render_fog_sky_tau(f->hf_a, f->hf_b, d[2]);
                    float T = expf(-tau);
                    for (int i = 0; i < 3; i++)
                        c[i] = c[i] * T + f->hf_rgb[i] * (1.0f - T);
                }
                if (media) {
                    float acc[3] = {0, 0, 0};
                    float T = render_composite_media(f, list, n, d, ptn[r], t, acc, &steps);
                    if (T < 1.0f)
                        for (int i = 0; i < 3; i++)
                            c[i] = acc[i] + T * c[i];
                }
                sum[0] += c[0];
                sum[1] += c[1];
                sum[2] += c[2];
            }
            float kk = inv_ss * inv_ss;
            out[3 * x] = to_u8(sum[0] * kk);
            out[3 * x + 1] = to_u8(sum[1] * kk);
            out[3 * x + 2] = to_u8(sum[2] * kk);
        }
    }
    rc->row_steps[row] = steps;
    rc->row_miss[row] = miss;
}
