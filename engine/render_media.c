/* render_media — the media pass over a rendered frame (render_media.h).
 *
 * Invariants: the pass reads rc->f (the last render_frame's set-up) and
 * writes only pixels of its rows; a pixel's result depends only on the
 * scene, the camera, the options and its coordinates (rays are built with
 * render_cast.c's arithmetic). The media list is sorted by distance from
 * the eye to the box (stable), as render_frame sorts its instances, so
 * overlapping media composite in the volume path's order. */
#include "render_media.h"

#include <math.h>
#include <string.h>

#include "render_local.h"

struct render_media {
    int cap, tcap, workers;
    rinst *mi;      /* cap: this frame's media, camera-relative, by distance */
    int (*rect)[4]; /* cap: x0, y0, x1, y1 (inclusive) of each */
    int *tlist;     /* tcap: the frame's opaque instances (indices into rc->f.vis) */
    int *wlist;     /* workers x cap: a row's media */
    uint64_t *wsteps, *wpix; /* workers x 8 */
    void *grid;     /* gcap media_samples: the reduced-resolution pass */
    size_t gcap;
    void *vrow;     /* workers x vcap media_samples: a pixel row's vertical blends */
    size_t vcap;
    uint8_t *vcell; /* workers x vcap: a cell row's decisions (media_cells) */
    /* the running pass */
    const rframe *f;
    rframe mf; /* f with vis = mi: what render_composite_media reads */
    int nt, res, gw, gx0, gx1, gy0, x0, x1, y0;
    int gy1, nblocks; /* the last grid row (top level); run B's blocks */
    int y1;  /* the last pixel row */
};

/* Grid positions for n pixels at spacing R (0, R, 2R, ..., n - 1). */
static size_t grid_n(int n, int R)
{
    return (size_t)((n - 1 + R - 1) / R + 1);
}

size_t render_media_bytes(int max_media, int max_instances, int workers, int max_w, int max_h)
{
    if (max_media < 1 || max_instances < 0 || workers < 1 || max_media > (1 << 16) ||
        max_instances > (1 << 22) || workers > 1024 || max_w < 1 || max_h < 1 ||
        max_w > 65536 || max_h > 65536)
        return 0;
    size_t m = (size_t)max_media;
    return 9 * 64 + sizeof(render_media) +
           grid_n(max_w, 2) * grid_n(max_h, 2) * 6 * sizeof(float) +
           (size_t)workers * (grid_n(max_w, 2) + 1) * (6 * sizeof(float) + 1) + 64 +
           m * sizeof(rinst) + m * 4 * sizeof(int) +
           (size_t)(max_instances + 1) * sizeof(int) + (size_t)workers * m * sizeof(int) +
           2 * (size_t)workers * 8 * sizeof(uint64_t);
}

vf_status render_media_create(arena *a, int max_media, int max_instances, int workers,
                              int max_w, int max_h, render_media **out, vf_err *e)
{
    *out = NULL;
    if (!render_media_bytes(max_media, max_instances, workers, max_w, max_h))
        return err_set(e, VF_ERR_RANGE, "media: %d media, %d instances, %d workers", max_media,
                       max_instances, workers);
    arena_mark m = arena_get_mark(a);
    render_media *rm = arena_push_zero(a, sizeof *rm, 64);
    size_t cap = (size_t)max_media;
    if (rm) {
        rm->mi = arena_push_array(a, cap, sizeof(rinst), 64);
        rm->rect = arena_push_array(a, cap, 4 * sizeof(int), 64);
        rm->tlist = arena_push_array(a, (size_t)max_instances + 1, sizeof(int), 64);
        rm->wlist = arena_push_array(a, (size_t)workers * cap, sizeof(int), 64);
        rm->wsteps = arena_push_array(a, (size_t)workers * 8, sizeof(uint64_t), 64);
        rm->wpix = arena_push_array(a, (size_t)workers * 8, sizeof(uint64_t), 64);
        rm->gcap = grid_n(max_w, 2) * grid_n(max_h, 2);
        rm->grid = arena_push_array(a, rm->gcap, 6 * sizeof(float), 64);
        rm->vcap = grid_n(max_w, 2) + 1;
        rm->vrow = arena_push_array(a, (size_t)workers * rm->vcap, 6 * sizeof(float), 64);
        rm->vcell = arena_push_array(a, (size_t)workers * rm->vcap, 1, 64);
    }
    if (!rm || !rm->mi || !rm->rect || !rm->tlist || !rm->wlist || !rm->wsteps || !rm->wpix ||
        !rm->grid || !rm->vrow || !rm->vcell) {
        arena_rewind(a, m);
        return err_set(e, VF_ERR_NOMEM, "media: %s", a->error);
    }
    rm->cap = max_media;
    rm->tcap = max_instances + 1;
    rm->workers = workers;
    *out = rm;
    return VF_OK;
}

static inline uint8_t to_u8(float v)
{
    v = v < 0.0f ? 0.0f : (v > 1.0f ? 1.0f : v);
    return (uint8_t)(v * 255.0f + 0.5f);
}

/* The camera-relative set-up of media instance si (what render.c's
 * prep_inst computes for it; the pyramid is not used by media). */
static void prep_media(rinst *ri, const scene_inst *si, const double eye[3], const double fwd[3])
{
    memset(ri, 0, sizeof *ri);
    render_inst_voxels(ri, si);
    ri->ac = &si->accel;
    double o[3], dd = 0, zlo = 0, zhi = 0;
    scene_to_local(si, eye, o);
    for (int i = 0; i < 3; i++) {
        double lo = si->lo[i] - eye[i], hi = si->hi[i] - eye[i];
        ri->o[i] = (float)o[i];
        ri->box_lo[i] = (float)lo;
        ri->box_hi[i] = (float)hi;
        double q = lo > 0 ? lo : (hi < 0 ? hi : 0);
        dd += q * q;
        zlo += fwd[i] * (fwd[i] > 0 ? lo : hi);
        zhi += fwd[i] * (fwd[i] > 0 ? hi : lo);
    }
    ri->mindist = (float)sqrt(dd);
    ri->ext[0] = (float)si->vol->nx;
    ri->ext[1] = (float)si->vol->ny;
    ri->ext[2] = (float)si->vol->nz;
    ri->sigma = si->sigma;
    memcpy(ri->albedo, si->albedo, sizeof ri->albedo);
    ri->zbox_lo = (float)zlo;
    ri->zbox_hi = (float)zhi;
}

/* The pixel rectangle of si's box in a w x h frame of camera c; 0 when it
 * is outside the frame or the near..far depth range. The whole frame when
 * a corner is at or behind the near plane (the eye inside or beside it). */
static int screen_rect(const scene_inst *si, const camera *c, int w, int h, int r[4])
{
    double tx = tan(c->fov_y * 0.5) * (double)w / (double)h, ty = tan(c->fov_y * 0.5);
    double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
    double zmin = INFINITY, zmax = -INFINITY;
    int near = 0;
    for (int k = 0; k < 8; k++) {
        double p[3] = {(k & 1) ? si->hi[0] : si->lo[0], (k & 2) ? si->hi[1] : si->lo[1],
                       (k & 4) ? si->hi[2] : si->lo[2]};
        double q[3] = {p[0] - c->eye[0], p[1] - c->eye[1], p[2] - c->eye[2]};
        double z = q[0] * c->fwd[0] + q[1] * c->fwd[1] + q[2] * c->fwd[2];
        double xr = q[0] * c->right[0] + q[1] * c->right[1] + q[2] * c->right[2];
        double yu = q[0] * c->up[0] + q[1] * c->up[1] + q[2] * c->up[2];
        zmin = z < zmin ? z : zmin;
        zmax = z > zmax ? z : zmax;
        if (z <= c->near_m) {
            near = 1;
            continue;
        }
        double sx = (xr / z / tx + 1.0) * 0.5 * w, sy = (1.0 - yu / z / ty) * 0.5 * h;
        x0 = sx < x0 ? sx : x0;
        x1 = sx > x1 ? sx : x1;
        y0 = sy < y0 ? sy : y0;
        y1 = sy > y1 ? sy : y1;
    }
    if (zmax < c->near_m || zmin > c->far_m)
        return 0;
    if (near) {
        r[0] = 0, r[1] = 0, r[2] = w - 1, r[3] = h - 1;
        return 1;
    }
    /* one pixel of margin for the projection's rounding */
    double a = floor(x0) - 1, b = floor(x1) + 1, cy = floor(y0) - 1, d = floor(y1) + 1;
    if (b < 0 || a > w - 1 || d < 0 || cy > h - 1)
        return 0;
    r[0] = a < 0 ? 0 : (int)a;
    r[1] = cy < 0 ? 0 : (int)cy;
    r[2] = b > w - 1 ? w - 1 : (int)b;
    r[3] = d > h - 1 ? h - 1 : (int)d;
    return 1;
}

/* Farthest exit (world metres along unit d from the eye) of the ray from
 * the eye-relative box [lo, hi] within [t0, t1]; -1 when it misses. */
static inline float box_exit(const float lo[3], const float hi[3], const float d[3], float t0,
                             float t1)
{
    float a = t0, b = t1;
    for (int i = 0; i < 3; i++) {
        if (d[i] == 0.0f) {
            if (lo[i] > 0.0f || hi[i] < 0.0f)
                return -1.0f;
            continue;
        }
        float inv = 1.0f / d[i];
        float ta = lo[i] * inv, tb = hi[i] * inv;
        if (ta > tb) {
            float t = ta;
            ta = tb;
            tb = t;
        }
        /* widened a little: this only decides which rays are composited */
        ta -= 1e-4f * fabsf(ta) + 1e-3f;
        tb += 1e-4f * fabsf(tb) + 1e-3f;
        a = ta > a ? ta : a;
        b = tb < b ? tb : b;
    }
    return a <= b ? b : -1.0f;
}

/* One pixel's ray through the media: the emitted light and transmittance
 * up to the terrain, the terrain depth (t_end: the far plane when none
 * before the media's exit) and the farthest media exit (tout; -1 and T = 1
 * when the ray meets no media box). */
typedef struct media_sample {
    float acc[3], T, tend, tout;
} media_sample;

/* A pixel's ray up to its march: the direction d, the near distance *tn,
 * the media boxes it meets in wl (their count returned; 0: ms is clear,
 * tout -1), its farthest media exit (ms->tout) and the terrain depth before
 * it (ms->tend: the far plane when none); ms's light and transmittance
 * clear. */
static int media_ray_depth(const render_media *rm, int x, int row, int *wl, media_sample *ms,
                           float d[3], float *tn_out, uint64_t *tsteps)
{
    const rframe *f = rm->f;
    const rframe *mf = &rm->mf;
    ms->acc[0] = ms->acc[1] = ms->acc[2] = 0.0f;
    ms->T = 1.0f;
    ms->tout = -1.0f;
    /* the primary ray, as render_cast_row builds it (ssaa 1) */
    float px = (float)x + 0.5f, py = (float)row + 0.5f;
    float u = (2.0f * px / (float)f->w - 1.0f) * f->tx;
    float v = (1.0f - 2.0f * py / (float)f->h) * f->ty;
    for (int i = 0; i < 3; i++)
        d[i] = f->fwd[i] + u * f->right[i] + v * f->up[i];
    float il = 1.0f / sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    d[0] *= il;
    d[1] *= il;
    d[2] *= il;
    float cs = d[0] * f->fwd[0] + d[1] * f->fwd[1] + d[2] * f->fwd[2];
    float tn = f->near_m / cs, tf = f->far_m / cs;
    *tn_out = tn;
    ms->tend = tf;
    float tmax = -1.0f;
    int nw = 0;
    for (int q = 0; q < mf->nvis; q++) {
        const rinst *ri = &mf->vis[q];
        const int *r = rm->rect[q];
        if (x < r[0] || x > r[2] || row < r[1] || row > r[3])
            continue;
        float te = box_exit(ri->box_lo, ri->box_hi, d, tn, tf);
        if (te < 0.0f)
            continue;
        tmax = te > tmax ? te : tmax;
        wl[nw++] = q;
    }
    if (!(tmax > tn))
        return 0;
    ms->tout = tmax;
    float tend = tmax < tf ? tmax : tf;
    if (rm->nt > 0) {
        int hi;
        float hp[3];
        float th = render_cast_opaque(f, rm->tlist, rm->nt, d, tn, tend, &hi, hp, tsteps);
        if (th < INFINITY)
            ms->tend = th;
    }
    return nw;
}

static void media_ray2(const render_media *rm, int x, int row, int *wl, media_sample *ms,
                       uint64_t *tsteps, uint64_t *steps)
{
    float d[3], tn;
    int nw = media_ray_depth(rm, x, row, wl, ms, d, &tn, tsteps);
    if (nw > 0)
        ms->T = render_composite_media(&rm->mf, wl, nw, d, tn, ms->tend, ms->acc, steps);
}

/* media_ray2 with the terrain's steps counted with the media's. */
static inline void media_ray(const render_media *rm, int x, int row, int *wl, media_sample *ms,
                             uint64_t *steps)
{
    media_ray2(rm, x, row, wl, ms, steps, steps);
}

static inline void media_apply(uint8_t *o, const float acc[3], float T)
{
    if (T < 1.0f || acc[0] > 0.0f || acc[1] > 0.0f || acc[2] > 0.0f)
        for (int i = 0; i < 3; i++)
            o[i] = to_u8(acc[i] + T * ((float)o[i] * (1.0f / 255.0f)));
}

/* Pixels [x0, x1] of row by their own rays, composited over out (the
 * row's pixels); steps and pix count the march steps and the pixels that
 * met media. */
static inline void rays_span(const render_media *rm, int row, int x0, int x1, int *wl,
                             uint8_t *out, uint64_t *steps, uint64_t *pix)
{
    media_sample m;
    for (int x = x0; x <= x1; x++) {
        media_ray(rm, x, row, wl, &m, steps);
        if (m.tout < 0.0f)
            continue;
        (*pix)++;
        media_apply(out + 3 * x, m.acc, m.T);
    }
}

/* Grid sample positions along an axis of n pixels at spacing R: k * R,
 * the last one clamped to n - 1. */
static inline int grid_pos(int k, int R, int n)
{
    int p = k * R;
    return p < n - 1 ? p : n - 1;
}

/* Pass 1 (res > 1) runs coarse to fine: a grid sample's level is the
 * largest l <= MEDIA_LEVELS with its index a multiple of 2^l (the last
 * index of an axis, at the frame's edge, is of the top level), the lower
 * of its two axes'. The top level's samples are rays; a sample of level l
 * lies midway between two (or, level l on both axes, four) samples of
 * higher levels, and takes their blend where coarse_ok says they agree,
 * else its own ray. In smooth media (most of a cloud) most rays are saved;
 * where the terrain cuts the media, at a medium's edges and where its
 * light varies faster, every grid sample is a ray. */
#define MEDIA_LEVELS 2
static inline int axis_level(int g, int n)
{
    if (g == n - 1)
        return MEDIA_LEVELS;
    int l = 0;
    while (l < MEDIA_LEVELS && (g & (1 << l)) == 0)
        l++;
    return l;
}

/* Whether a grid sample may be blended from its n coarse neighbours: all
 * inside a media box; the terrain cuts none of their media, or their
 * depths agree within MEDIA_DEPTH_TOL; transmittance and light each agree
 * within MEDIA_COARSE_TOL. */
#define MEDIA_DEPTH_TOL 0.04f
#define MEDIA_COARSE_TOL 0.04f
static int coarse_ok(const media_sample *const *s, int n)
{
    float tlo = INFINITY, thi = 0.0f, ohi = 0.0f;
    float lo[4] = {INFINITY, INFINITY, INFINITY, INFINITY}, hi[4] = {0, 0, 0, 0};
    for (int i = 0; i < n; i++) {
        if (s[i]->tout < 0.0f)
            return 0;
        const float v[4] = {s[i]->T, s[i]->acc[0], s[i]->acc[1], s[i]->acc[2]};
        for (int c = 0; c < 4; c++) {
            lo[c] = v[c] < lo[c] ? v[c] : lo[c];
            hi[c] = v[c] > hi[c] ? v[c] : hi[c];
        }
        tlo = s[i]->tend < tlo ? s[i]->tend : tlo;
        thi = s[i]->tend > thi ? s[i]->tend : thi;
        ohi = s[i]->tout > ohi ? s[i]->tout : ohi;
    }
    for (int c = 0; c < 4; c++)
        if (hi[c] - lo[c] > MEDIA_COARSE_TOL)
            return 0;
    /* cut: some terrain depth before some media exit */
    return !(tlo < ohi) || thi <= tlo * (1.0f + MEDIA_DEPTH_TOL);
}

/* Grid sample *o as the blend of the n coarse samples s with weights w (or
 * its own ray at pixel x, y when they do not agree). */
static void fill_sample(const render_media *rm, const media_sample *const *s, const float *w,
                        int n, int x, int y, int *wl, media_sample *o, uint64_t *steps)
{
    if (!coarse_ok(s, n)) {
        media_ray(rm, x, y, wl, o, steps);
        return;
    }
    memset(o, 0, sizeof *o);
    for (int i = 0; i < n; i++) {
        for (int c = 0; c < 3; c++)
            o->acc[c] += w[i] * s[i]->acc[c];
        o->T += w[i] * s[i]->T;
        o->tend += w[i] * s[i]->tend;
        o->tout = s[i]->tout > o->tout ? s[i]->tout : o->tout;
    }
}

/* The weight of the far neighbour b of grid index g between a and b. */
static inline float mid_w(int a, int g, int b, int R, int n)
{
    int pa = grid_pos(a, R, n), pb = grid_pos(b, R, n);
    return (float)(grid_pos(g, R, n) - pa) / (float)(pb - pa);
}

/* Pass 1 on grid row gy (its level ly) at level L, phase 0: on a row of a
 * higher level, the samples of level L along it from their left and
 * right neighbours (at the top level: the row's top-level samples, rays,
 * first). Phase 1: on a row of level L, its samples of level L or higher
 * along x from the rows above and below, the others from the four
 * diagonal neighbours. */
static void grid_phase(const render_media *rm, int gy, int ly, int L, int phase, int *wl,
                       uint64_t *steps)
{
    const int R = rm->res, fw = rm->f->w, fh = rm->f->h, h = 1 << L;
    int gh = (int)grid_n(fh, R);
    media_sample *g = (media_sample *)rm->grid + (size_t)gy * (size_t)rm->gw;
    int y = grid_pos(gy, R, fh);
    if (phase == 0) {
        if (ly <= L)
            return;
        if (L == MEDIA_LEVELS - 1)
            for (int gx = rm->gx0; gx <= rm->gx1; gx++)
                if (axis_level(gx, rm->gw) == MEDIA_LEVELS)
                    media_ray(rm, grid_pos(gx, R, fw), y, wl, &g[gx], steps);
        for (int gx = rm->gx0; gx <= rm->gx1; gx++) {
            if (axis_level(gx, rm->gw) != L)
                continue;
            int a = gx - h, b = gx + h < rm->gw - 1 ? gx + h : rm->gw - 1;
            float bw = mid_w(a, gx, b, R, fw);
            const media_sample *s[2] = {&g[a], &g[b]};
            const float w[2] = {1.0f - bw, bw};
            fill_sample(rm, s, w, 2, grid_pos(gx, R, fw), y, wl, &g[gx], steps);
        }
        return;
    }
    if (ly != L)
        return;
    int a = gy - h, b = gy + h < gh - 1 ? gy + h : gh - 1;
    const media_sample *ga = (const media_sample *)rm->grid + (size_t)a * (size_t)rm->gw;
    const media_sample *gb = (const media_sample *)rm->grid + (size_t)b * (size_t)rm->gw;
    float by = mid_w(a, gy, b, R, fh);
    for (int gx = rm->gx0; gx <= rm->gx1; gx++) {
        int lx = axis_level(gx, rm->gw), x = grid_pos(gx, R, fw);
        if (lx < L)
            continue;
        if (lx > L) {
            const media_sample *s[2] = {&ga[gx], &gb[gx]};
            const float w[2] = {1.0f - by, by};
            fill_sample(rm, s, w, 2, x, y, wl, &g[gx], steps);
        } else {
            int c = gx - h, d = gx + h < rm->gw - 1 ? gx + h : rm->gw - 1;
            float bx = mid_w(c, gx, d, R, fw);
            const media_sample *s[4] = {&ga[c], &ga[d], &gb[c], &gb[d]};
            const float w[4] = {(1.0f - bx) * (1.0f - by), bx * (1.0f - by), (1.0f - bx) * by,
                                bx * by};
            fill_sample(rm, s, w, 4, x, y, wl, &g[gx], steps);
        }
    }
}

/* Pass 1, run A (job: a top-level grid row, gy0 + 2^MEDIA_LEVELS job, the
 * last one gy1): its rays, then its samples of each lower level along it
 * from their left and right neighbours, coarse to fine (all from the row
 * itself). */
static void media_grid_top(void *ctx, uint32_t job, uint32_t worker)
{
    render_media *rm = ctx;
    int gy = rm->gy0 + (int)job * (1 << MEDIA_LEVELS);
    gy = gy < rm->gy1 ? gy : rm->gy1;
    int *wl = rm->wlist + (size_t)worker * (size_t)rm->cap;
    uint64_t steps = 0;
    for (int L = MEDIA_LEVELS - 1; L >= 0; L--)
        grid_phase(rm, gy, MEDIA_LEVELS, L, 0, wl, &steps);
    rm->wsteps[(size_t)worker * 8] += steps;
}

/* Whether the four grid samples around a cell's pixels may be blended:
 * the terrain cuts no sample's media (every depth beyond every exit), or
 * the depths of the samples it cuts agree within MEDIA_DEPTH_TOL, or the
 * four results agree within MEDIA_BLEND_TOL (transmittance and each
 * channel of the light): the depth varies smoothly across the cell. Else
 * (a silhouette through the media) each pixel casts its own ray. */
#define MEDIA_BLEND_TOL 0.04f
static inline int blendable(const media_sample *const s[4])
{
    float cut_lo = INFINITY, cut_hi = 0.0f;
    float lo[4] = {INFINITY, INFINITY, INFINITY, INFINITY}, hi[4] = {0, 0, 0, 0};
    int cut = 0;
    for (int i = 0; i < 4; i++) {
        const float v[4] = {s[i]->T, s[i]->acc[0], s[i]->acc[1], s[i]->acc[2]};
        for (int c = 0; c < 4; c++) {
            lo[c] = v[c] < lo[c] ? v[c] : lo[c];
            hi[c] = v[c] > hi[c] ? v[c] : hi[c];
        }
        if (s[i]->tout < 0.0f)
            continue;
        for (int j = 0; j < 4; j++)
            if (s[j]->tout >= 0.0f && s[i]->tend < s[j]->tout) {
                cut = 1;
                break;
            }
        cut_lo = s[i]->tend < cut_lo ? s[i]->tend : cut_lo;
        cut_hi = s[i]->tend > cut_hi ? s[i]->tend : cut_hi;
    }
    if (!cut || cut_hi <= cut_lo * (1.0f + MEDIA_DEPTH_TOL))
        return 1;
    for (int c = 0; c < 4; c++)
        if (hi[c] - lo[c] > MEDIA_BLEND_TOL)
            return 0;
    return 1;
}

/* Pass 2 at res 1: a pixel row, every pixel's own ray. */
static void media_row(void *ctx, uint32_t job, uint32_t worker)
{
    render_media *rm = ctx;
    const rframe *f = rm->f;
    int row = rm->y0 + (int)job;
    int *wl = rm->wlist + (size_t)worker * (size_t)rm->cap;
    uint64_t steps = 0, pix = 0;
    uint8_t *out = f->rgb + (size_t)row * f->stride;
    rays_span(rm, row, rm->x0, rm->x1, wl, out, &steps, &pix);
    rm->wsteps[(size_t)worker * 8] += steps;
    rm->wpix[(size_t)worker * 8] += pix;
}

/* A grid cell's treatment in pass 2: nothing (no sample meets media, or
 * all four are clear: transmittance 1, no light), the bilinear blend of
 * its four samples, or each pixel's own ray. */
enum { CELL_SKIP = 0, CELL_BLEND, CELL_RAYS };

static inline uint8_t cell_kind(const media_sample *const s[4])
{
    if (s[0]->tout < 0.0f && s[1]->tout < 0.0f && s[2]->tout < 0.0f && s[3]->tout < 0.0f)
        return CELL_SKIP;
    int clear = 1;
    for (int i = 0; i < 4 && clear; i++)
        clear = s[i]->T == 1.0f && s[i]->acc[0] == 0.0f && s[i]->acc[1] == 0.0f &&
                s[i]->acc[2] == 0.0f;
    if (clear)
        return CELL_SKIP;
    return blendable(s) ? CELL_BLEND : CELL_RAYS;
}

/* Pass 2 at res R > 1 (job: a row of grid cells, its R pixel rows): per
 * cell its treatment (cell_kind, once for the R rows), then per pixel row
 * the two vertical blends of each grid column and, per cell, the bilinear
 * blend of its four samples or each pixel's own ray. */
static void media_cells(render_media *rm, int gy0, uint32_t worker)
{
    const rframe *f = rm->f;
    const int R = rm->res;
    int gy1 = gy0 + 1;
    int r0 = gy0 * R > rm->y0 ? gy0 * R : rm->y0, r1 = gy0 * R + R - 1;
    r1 = r1 < rm->y1 ? r1 : rm->y1;
    int *wl = rm->wlist + (size_t)worker * (size_t)rm->cap;
    uint64_t steps = 0, pix = 0;
    int ya = grid_pos(gy0, R, f->h), yb = grid_pos(gy1, R, f->h);
    if (yb <= ya)
        gy1 = gy0;
    const media_sample *G0 = (const media_sample *)rm->grid + (size_t)gy0 * (size_t)rm->gw;
    const media_sample *G1 = (const media_sample *)rm->grid + (size_t)gy1 * (size_t)rm->gw;
    media_sample *V = (media_sample *)rm->vrow + (size_t)worker * rm->vcap;
    uint8_t *K = rm->vcell + (size_t)worker * rm->vcap;
    /* cells gx = c0..c1: pixels [pos(gx), pos(gx + 1)), the last column its own */
    int c0 = rm->x0 / R, c1 = c0;
    while (c1 + 1 < rm->gw && grid_pos(c1 + 1, R, f->w) <= rm->x1)
        c1++;
    int any = 0;
    for (int gx = c0; gx <= c1; gx++) {
        int gxb = gx + 1 < rm->gw ? gx + 1 : gx;
        const media_sample *s[4] = {&G0[gx], &G0[gxb], &G1[gx], &G1[gxb]};
        K[gx] = cell_kind(s);
        any |= K[gx];
    }
    if (!any)
        return;
    for (int row = r0; row <= r1; row++) {
        uint8_t *out = f->rgb + (size_t)row * f->stride;
        float wy = yb > ya ? (float)(row - ya) / (float)(yb - ya) : 0.0f;
        for (int gx = c0; gx <= c1 + 1 && gx < rm->gw; gx++) {
            const media_sample *a = &G0[gx], *b = &G1[gx];
            media_sample *v = &V[gx];
            for (int i = 0; i < 3; i++)
                v->acc[i] = a->acc[i] + (b->acc[i] - a->acc[i]) * wy;
            v->T = a->T + (b->T - a->T) * wy;
        }
        for (int gx = c0; gx <= c1; gx++) {
            if (K[gx] == CELL_SKIP)
                continue;
            int gxb = gx + 1 < rm->gw ? gx + 1 : gx;
            int xa = grid_pos(gx, R, f->w), xb = grid_pos(gxb, R, f->w);
            int px0 = xa > rm->x0 ? xa : rm->x0;
            int px1 = gxb > gx ? xb - 1 : xa;
            px1 = px1 < rm->x1 ? px1 : rm->x1;
            if (K[gx] == CELL_BLEND) {
                const media_sample *va = &V[gx], *vb = &V[gxb];
                float inv = xb > xa ? 1.0f / (float)(xb - xa) : 0.0f;
                /* in 0..255: emitted + T x pixel, rounded, then clamped as an
                 * integer (branch-free; the same bytes as clamping the float
                 * first: the blend is bounded far inside int's range) */
                float a255[3], d255[3], dT = (vb->T - va->T) * inv;
                for (int i = 0; i < 3; i++) {
                    a255[i] = va->acc[i] * 255.0f;
                    d255[i] = (vb->acc[i] - va->acc[i]) * 255.0f * inv;
                }
                for (int x = px0; x <= px1; x++) {
                    float wx = (float)(x - xa), T = va->T + dT * wx;
                    uint8_t *o = out + 3 * x;
                    for (int i = 0; i < 3; i++) {
                        int q = (int)(a255[i] + d255[i] * wx + T * (float)o[i] + 0.5f);
                        q = q > 0 ? q : 0;
                        o[i] = (uint8_t)(q < 255 ? q : 255);
                    }
                }
                continue;
            }
            rays_span(rm, row, px0, px1, wl, out, &steps, &pix);
        }
    }
    rm->wsteps[(size_t)worker * 8] += steps;
    rm->wpix[(size_t)worker * 8] += pix;
}

/* Pass 1 and 2, run B (job: block k, the grid rows from top-level row
 * gA = gy0 + 2^MEDIA_LEVELS k to the next, gB, run A's): the rows between,
 * by level, coarse to fine (a row of level L from the rows 2^L above and
 * below, of higher levels, done by then, and along itself), then the
 * block's rows of grid cells (rows gA..gB; the last block also the cells
 * of row gB when pixel rows fall in them). Each job writes only its own
 * grid rows and pixel rows, and reads run A's rows and its own. */
static void media_block(void *ctx, uint32_t job, uint32_t worker)
{
    render_media *rm = ctx;
    const int top = 1 << MEDIA_LEVELS, R = rm->res;
    int gA = rm->gy0 + (int)job * top, gB = gA + top < rm->gy1 ? gA + top : rm->gy1;
    int gh = (int)grid_n(rm->f->h, R);
    int *wl = rm->wlist + (size_t)worker * (size_t)rm->cap;
    uint64_t steps = 0;
    for (int L = MEDIA_LEVELS - 1; L >= 0; L--)
        for (int gy = gA + 1; gy < gB; gy++) {
            if (axis_level(gy, gh) != L)
                continue;
            grid_phase(rm, gy, L, L, 1, wl, &steps);
            for (int l = L - 1; l >= 0; l--)
                grid_phase(rm, gy, L, l, 0, wl, &steps);
        }
    rm->wsteps[(size_t)worker * 8] += steps;
    int c0 = rm->y0 / R > gA ? rm->y0 / R : gA;
    int c1 = (int)job == rm->nblocks - 1 || gB - 1 > rm->y1 / R ? rm->y1 / R : gB - 1;
    for (int gy = c0; gy <= c1; gy++)
        media_cells(rm, gy, worker);
}

#define MEDIA_PROBE_X 24
#define MEDIA_PROBE_Y 14

/* The pass's set-up over rc's frame (shared by render_media_run and
 * render_media_estimate): checks the arguments, lists the media in view by
 * distance with their screen rectangles, the frame's opaque instances and
 * rm->f, mf, x0, x1, y0, y1. *nm_out: the media in view (0: nothing to do). */
static vf_status media_setup(render_media *rm, render_ctx *rc, const scene_inst *const *media,
                             const uint8_t *const *dens8, const struct media_occ *const *occ,
                             int n, float media_step, int *nm_out, vf_err *e)
{
    *nm_out = 0;
    if (!rm || !rc || !rc->valid)
        return err_set(e, VF_ERR_INVALID, "media: no rendered frame to composite over");
    if (n < 0 || n > rm->cap || rc->f.nvis > rm->tcap)
        return err_set(e, VF_ERR_INVALID, "media: %d media (room for %d), %d instances (%d)", n,
                       rm->cap, rc->f.nvis, rm->tcap);
    if (!(media_step >= 0.001f && media_step <= 64.0f))
        return err_set(e, VF_ERR_INVALID, "media: step %g voxels (want 0.001..64)",
                       (double)media_step);
    const rframe *f = &rc->f;
    const camera c = rc->cam;
    const double *eye = c.eye, *fwd = c.fwd;
    int nm = 0, y0 = f->h, y1 = -1, x0 = f->w, x1 = -1;
    for (int k = 0; k < n; k++) {
        const scene_inst *si = media[k];
        if (!si || si->kind != SCENE_MEDIA || !si->vol)
            continue;
        int r[4];
        if (!screen_rect(si, &c, f->w, f->h, r))
            continue;
        prep_media(&rm->mi[nm], si, eye, fwd);
        if (dens8 && rm->mi[nm].sv.dense)
            rm->mi[nm].dens8 = dens8[k];
        if (occ && occ[k] && occ[k]->nx == si->vol->nx && occ[k]->ny == si->vol->ny &&
            occ[k]->nz == si->vol->nz)
            rm->mi[nm].occ = occ[k];
        memcpy(rm->rect[nm], r, sizeof r);
        /* insertion by distance (stable), rectangles alongside */
        int j = nm++;
        while (j > 0 && rm->mi[j - 1].mindist > rm->mi[j].mindist) {
            rinst t = rm->mi[j - 1];
            rm->mi[j - 1] = rm->mi[j];
            rm->mi[j] = t;
            int tr[4];
            memcpy(tr, rm->rect[j - 1], sizeof tr);
            memcpy(rm->rect[j - 1], rm->rect[j], sizeof tr);
            memcpy(rm->rect[j], tr, sizeof tr);
            j--;
        }
        x0 = r[0] < x0 ? r[0] : x0;
        x1 = r[2] > x1 ? r[2] : x1;
        y0 = r[1] < y0 ? r[1] : y0;
        y1 = r[3] > y1 ? r[3] : y1;
    }
    *nm_out = nm;
    if (nm == 0)
        return VF_OK;
    rm->nt = 0;
    for (int k = 0; k < f->nvis; k++)
        if (f->vis[k].kind != SCENE_MEDIA)
            rm->tlist[rm->nt++] = k;
    rm->f = f;
    rm->mf = *f;
    rm->mf.vis = rm->mi;
    rm->mf.nvis = nm;
    rm->mf.o.media_step = media_step;
    rm->y0 = y0;
    rm->y1 = y1;
    rm->x0 = x0;
    rm->x1 = x1;
    return VF_OK;
}

vf_status render_media_run(render_media *rm, render_ctx *rc, pool *p,
                           const scene_inst *const *media, const uint8_t *const *dens8,
                           const struct media_occ *const *occ, int n, float media_step, int res,
                           render_media_stats *st, vf_err *e)
{
    if (st)
        memset(st, 0, sizeof *st);
    int nm;
    vf_status s = media_setup(rm, rc, media, dens8, occ, n, media_step, &nm, e);
    if (s != VF_OK)
        return s;
    if (p && pool_width(p) > (uint32_t)rm->workers)
        return err_set(e, VF_ERR_INVALID, "media: pool has %u workers, scratch for %d",
                       pool_width(p), rm->workers);
    if (res < 1 || res > 16)
        return err_set(e, VF_ERR_INVALID, "media: resolution divisor %d (want 1..16)", res);
    const rframe *f = &rc->f;
    if (res > 1 && grid_n(f->w, res) * grid_n(f->h, res) > rm->gcap)
        res = 1; /* frame larger than create's: full resolution */
    int y0 = rm->y0, y1 = rm->y1, x0 = rm->x0, x1 = rm->x1;
    if (st)
        st->drawn = nm;
    if (nm == 0)
        return VF_OK;
    rm->res = res;
    for (int w = 0; w < rm->workers; w++)
        rm->wsteps[(size_t)w * 8] = rm->wpix[(size_t)w * 8] = 0;
    if (res == 1) {
        /* pixel rows, every pixel's own ray */
        uint32_t rows = (uint32_t)(y1 - y0 + 1);
        pool_run(p, media_row, rm, rows);
    } else {
        rm->gw = (int)grid_n(f->w, res);
        int gh = (int)grid_n(f->h, res);
        /* the grid samples the cells of pixels x0..x1, y0..y1 read (a cell's
         * right and lower samples included), from and to top-level samples,
         * so every other one has its neighbours */
        rm->gx0 = x0 / res;
        rm->gx1 = x1 / res + 1 < rm->gw - 1 ? x1 / res + 1 : rm->gw - 1;
        rm->gy0 = y0 / res;
        rm->gy1 = y1 / res + 1 < gh - 1 ? y1 / res + 1 : gh - 1;
        const int top = 1 << MEDIA_LEVELS;
        rm->gx0 &= ~(top - 1);
        rm->gy0 &= ~(top - 1);
        while (axis_level(rm->gx1, rm->gw) < MEDIA_LEVELS)
            rm->gx1++;
        while (axis_level(rm->gy1, gh) < MEDIA_LEVELS)
            rm->gy1++;
        /* two pool runs: the top-level rows (run A), then the blocks between
         * them with their pixel rows (run B) */
        rm->nblocks = rm->gy1 > rm->gy0 ? (rm->gy1 - rm->gy0 + top - 1) / top : 1;
        uint32_t tops = (uint32_t)(rm->gy1 > rm->gy0 ? rm->nblocks + 1 : 1);
        if (p) {
            pool_run(p, media_grid_top, rm, tops);
            pool_run(p, media_block, rm, (uint32_t)rm->nblocks);
        } else {
            for (uint32_t r = 0; r < tops; r++)
                media_grid_top(rm, r, 0);
            for (int b = 0; b < rm->nblocks; b++)
                media_block(rm, (uint32_t)b, 0);
        }
    }
    if (st)
        for (int w = 0; w < rm->workers; w++) {
            st->steps += rm->wsteps[(size_t)w * 8];
            st->pixels += rm->wpix[(size_t)w * 8];
        }
    return VF_OK;
}

vf_status render_media_estimate(render_media *rm, render_ctx *rc, const scene_inst *const *media,
                                const uint8_t *const *dens8,
                                const struct media_occ *const *occ, int n, float media_step,
                                render_media_est *est, vf_err *e)
{
    memset(est, 0, sizeof *est);
    int nm;
    vf_status s = media_setup(rm, rc, media, dens8, occ, n, media_step, &nm, e);
    if (s != VF_OK || nm == 0)
        return s;
    const int rw = rm->x1 - rm->x0 + 1, rh = rm->y1 - rm->y0 + 1;
    est->area = (double)rw * (double)rh;
    /* a probe lattice of at most MEDIA_PROBE_X x MEDIA_PROBE_Y rays, the
     * cells' centres, over the union of the rectangles */
    const int px = rw < MEDIA_PROBE_X ? rw : MEDIA_PROBE_X;
    const int py = rh < MEDIA_PROBE_Y ? rh : MEDIA_PROBE_Y;
    int *wl = rm->wlist; /* worker 0's: the caller */
    const rframe *f = rm->f;
    uint64_t tsum = 0, msum = 0, isum = 0;
    int hit = 0, cut = 0;
    for (int j = 0; j < py; j++) {
        int y = rm->y0 + (int)(((double)j + 0.5) * rh / py);
        for (int i = 0; i < px; i++) {
            int x = rm->x0 + (int)(((double)i + 0.5) * rw / px);
            media_sample m;
            uint64_t ts = 0, ms = 0;
            media_ray2(rm, x, y, wl, &m, &ts, &ms);
            if (m.tout < 0.0f)
                continue;
            hit++;
            cut += m.tend < m.tout;
            /* the terrain instances its cast tried: those nearer than its end
             * (render_cast_opaque walks them by distance) */
            float tl = m.tend < m.tout ? m.tend : m.tout;
            int lo = 0, hi = rm->nt;
            while (lo < hi) {
                int mid = (lo + hi) / 2;
                if (f->vis[rm->tlist[mid]].mindist < tl)
                    lo = mid + 1;
                else
                    hi = mid;
            }
            isum += (uint64_t)lo;
            tsum += ts;
            msum += ms;
        }
    }
    est->rays = px * py;
    est->hit = (double)hit / est->rays;
    est->cut = (double)cut / est->rays;
    est->terrain_steps = hit ? (double)tsum / hit : 0.0;
    est->media_steps = hit ? (double)msum / hit : 0.0;
    est->instances = hit ? (double)isum / hit : 0.0;
    est->opaque = rm->nt;
    return VF_OK;
}
