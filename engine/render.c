/* render — the front end: options, frame setup, frustum culling, dispatch.
 *
 * Per frame: check the request, turn the camera into float vectors, and for
 * every scene instance compute its box relative to the eye (in double, then
 * float), cull it against the frustum's six planes, and prepare its
 * camera-relative ray setup (the eye in voxel units, the world -> voxel
 * matrix). The visible instances are sorted by distance to the eye so the
 * back end can stop at the first instance farther than its hit. Then one
 * pool job per scanline (render_cast.c).
 *
 * Memory: render_ctx_create carves every array once; render_frame writes
 * into them and allocates nothing. */
#include "render_local.h"
#include "render_surface.h"
#include "render_sweep.h"

#include <math.h>
#include <string.h>

static const char *const quality_names[VF_QUALITY_COUNT] = {"fast", "balanced", "high",
                                                            "reference"};

/* What each quality sets beyond the common options (trilinear density,
 * central-difference normals); a zero is the option's off / default. */
typedef struct quality_preset {
    float step;          /* ray step, voxels */
    int refine;          /* false-position steps after a hit */
    float media_step;    /* media sample spacing, voxels */
    int media_res;       /* the fast path's media pass: a ray every N pixels */
    float sweep_spacing; /* the sweep: the most pixels between two lines */
    int sweep_tol;       /* the sweep: refinement tolerance */
    int sweep_recast;    /* the sweep: silhouette re-cast depth codes */
    float sweep_lod;     /* the sweep: level per footprint tolerance (0: level 0) */
    int sweep_vsub;      /* the sweep: rays a pixel row (vertical anti-aliasing; 0: one) */
} quality_preset;

static const quality_preset presets[VF_QUALITY_COUNT] = {
    /* fast: trilinear + central differences + 1 false-position step: 47 dB
     * on the bench for ~5% less than balanced; nearest costs 14% less at
     * 31 dB, the cell gradient 9% less at 27 dB (docs/rendering.md). The
     * sweep: lines 2.5 px apart, refined at tolerance 12: 3.2x fewer
     * instructions per 1280x720 bench frame than every 1 px line walked,
     * for -2.1 dB (2 px / 8: 2.7x, -1.4 dB; docs/rendering.md) */
    [VF_QUALITY_FAST] = {1.0f, 1, 2.0f, 4, 2.5f, 12, 0, 1.0f, 0},
    /* balanced: the sweep's lines 1.5 px apart, refined at tolerance 8. On
     * the 1280x720 bench (bench_render's trade table, one run): 9.5 ms and
     * 38.6 dB against 17.7 ms / 39.5 dB for every 1 px line walked and
     * 12.8 ms / 39.1 dB for 1 px refined; 1.7x the column renderer's time
     * where 1 px refined is 2.3x (docs/rendering.md) */
    /* media every 2 voxels: bench_media's clouds at 51.4 dB against
     * `reference` as at 1 voxel (the trilinear field is smooth along a ray),
     * for half the samples */
    /* the sweep's level per footprint (sweep_lod.h): balanced at 0.5, where
     * bench_terrain's fBm is as close to the anti-aliased truth as at level
     * 0 or closer (+0.1-0.2 dB at 2048^2) for 1.3x fewer cells; fast at 1:
     * 2.4x fewer cells for -0.4 to -1 dB (docs/rendering.md) */
    /* and 2 rays a pixel row where the row before spanned 4 cells or more
     * (sweep_vsub, vertical anti-aliasing): against the anti-aliased truth
     * on bench_terrain +0.5 dB on fBm 4096^2, +1.2-1.7 on the fractal DTED,
     * +2.6-2.7 on the DTED level 2 size, +0.8-4.3 on the other DEMs, for
     * 1.16-1.17x the instructions of a frame (docs/rendering.md, "Vertical
     * anti-aliasing") */
    [VF_QUALITY_BALANCED] = {0.5f, 2, 2.0f, 4, 1.5f, 8, 0, 0.5f, 2},
    /* high: the sweep walks every line and re-casts silhouettes (TERR1 /
     * TERR2 384x216: 43.5 / 32.0 dB against 37.8 / 30.4 without) */
    [VF_QUALITY_HIGH] = {0.25f, 4, 0.5f, 2, 0.0f, 0, 2, 0.0f, 0},
    [VF_QUALITY_REFERENCE] = {0.05f, 24, 0.1f, 0, 0.0f, 0, 2, 0.0f, 0},
};

void render_opts_preset(render_opts *o, vf_quality q)
{
    /* any other q: reference */
    const quality_preset *p = &presets[(unsigned)q < VF_QUALITY_COUNT ? q : VF_QUALITY_REFERENCE];
    *o = (render_opts){.skip = 1, .packets = 1, .ssaa = 1, .threshold = 127.5f,
                       .interp = RENDER_TRILINEAR, .normal = RENDER_NORMAL_CENTRAL,
                       .step = p->step, .refine = p->refine,
                       .media_step = p->media_step, .media_res = p->media_res,
                       .sweep_spacing = p->sweep_spacing, .sweep_tol = p->sweep_tol,
                       .sweep_recast = p->sweep_recast, .sweep_lod = p->sweep_lod,
                       .sweep_vsub = p->sweep_vsub};
}

const char *render_quality_name(vf_quality q)
{
    return (unsigned)q < VF_QUALITY_COUNT ? quality_names[q] : "?";
}

int render_quality_parse(const char *name, vf_quality *q)
{
    for (int i = 0; i < VF_QUALITY_COUNT; i++)
        if (name && strcmp(name, quality_names[i]) == 0) {
            *q = (vf_quality)i;
            return 0;
        }
    return -1;
}

vf_status render_opts_check(const render_opts *o, vf_err *e)
{
    if (!(o->step >= 0.001f && o->step <= 64.0f))
        return err_set(e, VF_ERR_INVALID, "render: step %g voxels (want 0.001..64)", o->step);
    if (!(o->media_step >= 0.001f && o->media_step <= 64.0f))
        return err_set(e, VF_ERR_INVALID, "render: media step %g voxels (want 0.001..64)",
                       o->media_step);
    if (o->interp != RENDER_NEAREST && o->interp != RENDER_TRILINEAR)
        return err_set(e, VF_ERR_INVALID, "render: bad interpolation %d", (int)o->interp);
    if (o->normal != RENDER_NORMAL_CELL && o->normal != RENDER_NORMAL_CENTRAL)
        return err_set(e, VF_ERR_INVALID, "render: bad normal mode %d", (int)o->normal);
    if (o->refine < 0 || o->refine > 64)
        return err_set(e, VF_ERR_INVALID, "render: refine %d (want 0..64)", o->refine);
    if (o->ssaa < 1 || o->ssaa > 8)
        return err_set(e, VF_ERR_INVALID, "render: ssaa %d (want 1..8)", o->ssaa);
    if (!(o->threshold > 0.0f && o->threshold < 255.0f))
        return err_set(e, VF_ERR_INVALID, "render: threshold %g (want 0 < t < 255)",
                       o->threshold);
    if (o->sweep_recast < 0 || o->sweep_recast > 255)
        return err_set(e, VF_ERR_INVALID, "render: sweep re-cast %d depth codes (want 0..255)",
                       o->sweep_recast);
    if (o->sweep_tol < 0 || o->sweep_tol > 255)
        return err_set(e, VF_ERR_INVALID, "render: sweep tolerance %d (want 0..255)",
                       o->sweep_tol);
    if (!(o->sweep_lod >= 0.0f && o->sweep_lod <= 64.0f))
        return err_set(e, VF_ERR_INVALID, "render: sweep level tolerance %g (want 0..64)",
                       o->sweep_lod);
    if (o->sweep_vsub < 0 || o->sweep_vsub > 4)
        return err_set(e, VF_ERR_INVALID, "render: sweep rays a row %d (want 0..4)",
                       o->sweep_vsub);
    if (!(o->sweep_spacing == 0.0f || (o->sweep_spacing >= 1.0f && o->sweep_spacing <= 4.0f)))
        return err_set(e, VF_ERR_INVALID, "render: sweep spacing %g pixels (want 1..4, or 0)",
                       o->sweep_spacing);
    return VF_OK;
}

static void fill_desc(const render_desc *in, render_desc *d)
{
    *d = *in;
    if (d->max_w <= 0)
        d->max_w = 4096;
    if (d->max_h <= 0)
        d->max_h = 4096;
    if (d->max_instances <= 0)
        d->max_instances = 4096;
    if (d->workers <= 0)
        d->workers = 1;
}

size_t render_ctx_bytes(const render_desc *in)
{
    render_desc d;
    fill_desc(in, &d);
    size_t n = (size_t)d.max_instances;
    size_t b = 5 * 64 + sizeof(render_ctx) + n * sizeof(rinst) + n * sizeof(render_vorder) +
               (size_t)d.workers * n * sizeof(int) + 2 * (size_t)d.max_h * sizeof(uint64_t);
    if (d.sweep)
        b += 3 * 64 + render_sweep_buffer_bytes(d.max_w, d.max_h) +
             (size_t)d.workers * 8 * sizeof(uint64_t) +
             (size_t)d.workers * render_sweep_line_row(d.max_w, d.max_h) * sizeof(uint32_t);
    return b;
}

vf_status render_ctx_create(arena *a, const render_desc *in, render_ctx **out, vf_err *e)
{
    *out = NULL;
    render_desc d;
    fill_desc(in, &d);
    if (d.max_w > 65536 || d.max_h > 65536 || d.max_instances > (1 << 20) || d.workers > 1024)
        return err_set(e, VF_ERR_RANGE, "render: limits %dx%d, %d instances, %d workers too big",
                       d.max_w, d.max_h, d.max_instances, d.workers);
    arena_mark m = arena_get_mark(a);
    render_ctx *rc = arena_push_zero(a, sizeof *rc, 64);
    if (rc) {
        rc->d = d;
        rc->vis = arena_push_array(a, (size_t)d.max_instances, sizeof *rc->vis, 64);
        rc->rowlist = rc->vis ? arena_push_array(a, (size_t)d.workers * (size_t)d.max_instances,
                                                 sizeof(int), 64)
                              : NULL;
        rc->row_steps =
            rc->rowlist ? arena_push_array(a, (size_t)d.max_h, sizeof(uint64_t), 64) : NULL;
        rc->row_miss =
            rc->row_steps ? arena_push_array(a, (size_t)d.max_h, sizeof(uint64_t), 64) : NULL;
        rc->vorder = rc->row_miss ? arena_push_array(a, (size_t)d.max_instances,
                                                     sizeof *rc->vorder, 64)
                                  : NULL;
    }
    int ok = rc && rc->vorder;
    if (ok && d.sweep) {
        size_t sb = render_sweep_buffer_bytes(d.max_w, d.max_h);
        rc->swbuf = arena_push(a, sb, 64);
        rc->swcap = sb / sizeof(uint32_t);
        rc->wsteps = rc->swbuf ? arena_push_array(a, (size_t)d.workers * 8, sizeof(uint64_t), 64)
                               : NULL;
        rc->swline_n = render_sweep_line_row(d.max_w, d.max_h);
        rc->swline = rc->wsteps ? arena_push_array(a, (size_t)d.workers * rc->swline_n,
                                                   sizeof(uint32_t), 64)
                                : NULL;
        ok = rc->swline != NULL;
    }
    if (!ok) {
        arena_rewind(a, m);
        return err_set(e, VF_ERR_NOMEM, "render context: %s", a->error);
    }
    *out = rc;
    return VF_OK;
}

static int finite3(const double v[3])
{
    return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]);
}

static vf_status check_camera(const camera *c, vf_err *e)
{
    if (!c || !finite3(c->eye) || !finite3(c->fwd) || !finite3(c->right) || !finite3(c->up))
        return err_set(e, VF_ERR_INVALID, "render: camera has non-finite values");
    double lf = sqrt(c->fwd[0] * c->fwd[0] + c->fwd[1] * c->fwd[1] + c->fwd[2] * c->fwd[2]);
    double lu = sqrt(c->up[0] * c->up[0] + c->up[1] * c->up[1] + c->up[2] * c->up[2]);
    double lr = sqrt(c->right[0] * c->right[0] + c->right[1] * c->right[1] +
                     c->right[2] * c->right[2]);
    if (fabs(lf - 1) > 1e-6 || fabs(lu - 1) > 1e-6 || fabs(lr - 1) > 1e-6)
        return err_set(e, VF_ERR_INVALID, "render: camera basis is not unit length");
    if (!isfinite(c->fov_y) || c->fov_y <= 0 || c->fov_y >= 3.14159265358979)
        return err_set(e, VF_ERR_INVALID, "render: camera field of view out of (0, 180) degrees");
    if (!isfinite(c->near_m) || !isfinite(c->far_m) || c->near_m <= 0 || c->far_m <= c->near_m)
        return err_set(e, VF_ERR_INVALID, "render: camera near/far out of range");
    return VF_OK;
}

/* Inward plane through the eye containing a and b (double). */
static void dplane(const double a[3], const double b[3], const double in[3], double n[3])
{
    cross3(a, b, n);
    if (n[0] * in[0] + n[1] * in[1] + n[2] * in[2] < 0)
        for (int i = 0; i < 3; i++)
            n[i] = -n[i];
}

/* max over the box corners of n . corner (box relative to the eye). */
static double box_max_dot(const double n[3], const double lo[3], const double hi[3])
{
    double s = 0;
    for (int i = 0; i < 3; i++)
        s += n[i] * (n[i] > 0 ? hi[i] : lo[i]);
    return s;
}

/* Distance from the eye to the box lo..hi (relative to the eye; 0 inside). */
static float box_mindist(const double lo[3], const double hi[3])
{
    double dd = 0;
    for (int i = 0; i < 3; i++) {
        double q = lo[i] > 0 ? lo[i] : (hi[i] < 0 ? hi[i] : 0);
        dd += q * q;
    }
    return (float)sqrt(dd);
}

static void prep_inst(rinst *ri, const scene_inst *si, const camera *c, const double lo[3],
                      const double hi[3])
{
    memset(ri, 0, sizeof *ri);
    render_inst_voxels(ri, si);
    ri->ac = &si->accel;
    double o[3];
    scene_to_local(si, c->eye, o); /* (eye - translate) in double, then the matrix */
    for (int i = 0; i < 3; i++) {
        ri->o[i] = (float)o[i];
        ri->box_lo[i] = (float)lo[i];
        ri->box_hi[i] = (float)hi[i];
    }
    ri->mindist = box_mindist(lo, hi);
    ri->ext[0] = (float)si->vol->nx;
    ri->ext[1] = (float)si->vol->ny;
    ri->ext[2] = (float)si->vol->nz;
    const scene_accel *ac = &si->accel;
    ri->hmax = (float)ac->m[ac->levels - 1][0] + 0.5f;
    ri->sigma = si->sigma;
    memcpy(ri->albedo, si->albedo, sizeof ri->albedo);
    double mf[3] = {-c->fwd[0], -c->fwd[1], -c->fwd[2]};
    ri->zbox_lo = (float)-box_max_dot(mf, lo, hi);
    ri->zbox_hi = (float)box_max_dot(c->fwd, lo, hi);
}

vf_status render_frame(render_ctx *rc, pool *p, const scene *s, const camera *c,
                       const render_opts *o, uint8_t *rgb, int w, int h, size_t stride,
                       render_stats *st, vf_err *e)
{
    vf_status r = check_camera(c, e);
    if (r != VF_OK)
        return r;
    if ((r = render_opts_check(o, e)) != VF_OK)
        return r;
    if (!rgb || w < 1 || h < 1 || w > rc->d.max_w || h > rc->d.max_h || stride < (size_t)w * 3)
        return err_set(e, VF_ERR_INVALID, "render: frame %dx%d (stride %zu) outside %dx%d", w, h,
                       stride, rc->d.max_w, rc->d.max_h);
    if (!s || s->count > rc->d.max_instances)
        return err_set(e, VF_ERR_INVALID, "render: scene has %d instances, context holds %d",
                       s ? s->count : 0, rc->d.max_instances);
    if (p && pool_width(p) > (uint32_t)rc->d.workers)
        return err_set(e, VF_ERR_INVALID, "render: pool has %u workers, context was made for %d",
                       pool_width(p), rc->d.workers);
    rframe *f = &rc->f;
    f->w = w;
    f->h = h;
    f->stride = stride;
    f->rgb = rgb;
    f->o = *o;
    double ty = tan(c->fov_y * 0.5), tx = ty * (double)w / (double)h;
    f->tx = (float)tx;
    f->ty = (float)ty;
    for (int i = 0; i < 3; i++) {
        f->fwd[i] = (float)c->fwd[i];
        f->right[i] = (float)c->right[i];
        f->up[i] = (float)c->up[i];
        f->sun[i] = (float)s->sun_dir[i];
    }
    f->near_m = (float)c->near_m;
    f->far_m = (float)c->far_m;
    f->fog = (float)s->fog;
    f->hf_a = 0.0f;
    if (s->hfog.density > 0 && s->hfog.scale > 0) {
        double a = s->hfog.density * exp(-(c->eye[2] - s->hfog.base) / s->hfog.scale);
        f->hf_a = (float)(a < 1e30 ? a : 1e30);
        f->hf_b = (float)(1.0 / s->hfog.scale);
        int z = s->hfog.rgb[0] == 0 && s->hfog.rgb[1] == 0 && s->hfog.rgb[2] == 0;
        f->hf_rgb[0] = z ? SKY_HORIZON_R : s->hfog.rgb[0];
        f->hf_rgb[1] = z ? SKY_HORIZON_G : s->hfog.rgb[1];
        f->hf_rgb[2] = z ? SKY_HORIZON_B : s->hfog.rgb[2];
    }
    /* Frustum side planes (inward normals) through the eye. */
    double corner[4][3], pl[4][3];
    for (int k = 0; k < 4; k++) {
        double sx = (k & 1) ? tx : -tx, sy = (k & 2) ? ty : -ty;
        for (int i = 0; i < 3; i++)
            corner[k][i] = c->fwd[i] + sx * c->right[i] + sy * c->up[i];
    }
    dplane(corner[0], corner[2], c->fwd, pl[0]); /* left */
    dplane(corner[1], corner[3], c->fwd, pl[1]); /* right */
    dplane(corner[0], corner[1], c->fwd, pl[2]); /* bottom */
    dplane(corner[2], corner[3], c->fwd, pl[3]); /* top */
    f->vis = rc->vis;
    /* The visible instances by distance (stable: ties keep scene order),
     * sorted as (distance, index) pairs, then set up in that order: a
     * tiled terrain's thousand tiles would otherwise move kilobytes of
     * rinst per inversion. */
    render_vorder *vo = rc->vorder;
    int nv = 0;
    for (int k = 0; k < s->count; k++) {
        const scene_inst *si = &s->inst[k];
        double lo[3], hi[3];
        for (int i = 0; i < 3; i++) {
            lo[i] = si->lo[i] - c->eye[i];
            hi[i] = si->hi[i] - c->eye[i];
        }
        int out = 0;
        for (int q = 0; q < 4 && !out; q++)
            out = box_max_dot(pl[q], lo, hi) < 0;
        double mf[3] = {-c->fwd[0], -c->fwd[1], -c->fwd[2]};
        out = out || box_max_dot(c->fwd, lo, hi) < c->near_m ||
              box_max_dot(mf, lo, hi) < -c->far_m;
        if (out)
            continue;
        render_vorder e1 = {box_mindist(lo, hi), k};
        int j = nv++;
        while (j > 0 && vo[j - 1].dist > e1.dist) {
            vo[j] = vo[j - 1];
            j--;
        }
        vo[j] = e1;
    }
    for (int j = 0; j < nv; j++) {
        const scene_inst *si = &s->inst[vo[j].k];
        double lo[3], hi[3];
        for (int i = 0; i < 3; i++) {
            lo[i] = si->lo[i] - c->eye[i];
            hi[i] = si->hi[i] - c->eye[i];
        }
        prep_inst(&rc->vis[j], si, c, lo, hi);
        rc->vis[j].hf = surface_map_find(o->surface, si, o->threshold);
    }
    f->nvis = nv;
    rc->valid = 1;
    rc->cam = *c;
    const render_sweep_set *set = o->sweep_set && o->sweep_set->count > 0 ? o->sweep_set : NULL;
    if ((set || (o->sweep && render_sweep_matches(o->sweep, s, o->threshold))) &&
        o->ssaa == 1 && rc->swbuf) {
        uint64_t steps = 0, miss = 0;
        render_sweep_run(rc, p, o->sweep, set, c,
                         o->sweep_spacing > 0.0f ? o->sweep_spacing : 1.0, o->sweep_tol,
                         o->sweep_recast, o->sweep_lod, o->sweep_vsub, &steps, &miss);
        if (st) {
            st->steps = steps;
            st->misses = miss;
            st->rays = (uint64_t)w * (uint64_t)h;
            st->visible = nv;
            st->swept = 1;
        }
        return VF_OK;
    }
    pool_run(p, render_cast_row, rc, (uint32_t)h);
    if (st) {
        uint64_t steps = 0, miss = 0;
        for (int y = 0; y < h; y++) {
            steps += rc->row_steps[y];
            miss += rc->row_miss[y];
        }
        st->steps = steps;
        st->misses = miss;
        st->rays = (uint64_t)w * (uint64_t)h * (uint64_t)o->ssaa * (uint64_t)o->ssaa;
        st->visible = nv;
        st->swept = 0;
    }
    return VF_OK;
}

double render_pick(render_ctx *rc, double px, double py)
{
    if (!rc->valid)
        return INFINITY;
    const rframe *f = &rc->f;
    float u = (float)((2.0 * px / f->w - 1.0) * f->tx);
    float v = (float)((1.0 - 2.0 * py / f->h) * f->ty);
    float d[3];
    for (int i = 0; i < 3; i++)
        d[i] = f->fwd[i] + u * f->right[i] + v * f->up[i];
    float il = 1.0f / sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (int i = 0; i < 3; i++)
        d[i] *= il;
    int *list = rc->rowlist;
    for (int k = 0; k < f->nvis; k++)
        list[k] = k;
    float cs = d[0] * f->fwd[0] + d[1] * f->fwd[1] + d[2] * f->fwd[2];
    int hi;
    float p[3];
    uint64_t steps = 0;
    return render_cast_opaque(f, list, f->nvis, d, f->near_m / cs, f->far_m / cs, &hi, p, &steps);
}

double render_psnr(const uint8_t *a, const uint8_t *b, int w, int h, size_t stride)
{
    double se = 0;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < 3 * w; x++) {
            double d = (double)a[(size_t)y * stride + (size_t)x] -
                       (double)b[(size_t)y * stride + (size_t)x];
            se += d * d;
        }
    if (se == 0)
        return INFINITY;
    double mse = se / (3.0 * (double)w * (double)h);
    return 10.0 * log10(255.0 * 255.0 / mse);
}
