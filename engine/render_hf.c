/* render_hf — ray vs the bilinear terrain surface over a max-mip (Tevs et
 * al., "Maximum mipmaps for fast, accurate, and scalable dynamic height
 * field rendering", 2008), for render_opts.coherent.
 *
 * Build: per column c, scan down from top[c] for the first voxel k whose
 * density exceeds the threshold; the density at the column centre is linear
 * between voxel centres k + 0.5 and k + 1.5, so the crossing is
 * z_s = k + 0.5 + (a_k - thr) / (a_k - a_{k+1}). A column with no such
 * voxel crosses just below k = 0 (the ground continues solid below, 255).
 * Level 0 of the max-mip holds, per dual cell, the largest of its four
 * (clamped) corner heights — a bilinear patch never exceeds its corners —
 * and level l the max of 2x2 cells of level l - 1.
 *
 * Cast: clip to the box x in [0, nx], y in [0, ny], z in [-1, top of the
 * pyramid]; walk the pyramid as render_cast.c walks scene_accel (descend on
 * a cell the ray dips below, skip and climb otherwise); in a level-0 cell
 * h(s) = z(s) - B(x(s), y(s)) is a quadratic in the ray parameter and its
 * first root in the cell is the hit. Everything is float, camera-relative
 * (o is the eye in voxel units, computed in double by the front end).
 *
 * Memory: the maps come from the arena given to render_hf_build; casting
 * reads them only (any number of threads). */
#include "render_hf.h"

#include "maxpyr.h"
#include "render_local.h"

#include <math.h>
#include <string.h>


static int is_mapped(const scene_inst *si)
{
    return si->kind == SCENE_TERRAIN;
}

static size_t inst_bytes(int nx, int ny)
{
    size_t b = (size_t)nx * (size_t)ny * sizeof(float) + 64;
    b += maxpyr_bytes(nx + 1, ny + 1, SCENE_ACCEL_LEVELS, sizeof(float));
    return b;
}

size_t render_hf_bytes(const scene *s)
{
    size_t b = 2 * 64 + sizeof(render_hf) + (size_t)s->count * sizeof(render_hf_inst);
    for (int k = 0; k < s->count; k++)
        if (is_mapped(&s->inst[k]))
            b += inst_bytes(s->inst[k].vol->nx, s->inst[k].vol->ny);
    return b;
}

/* z_s of every column and the max-mip above them. */
static void fill(render_hf_inst *h)
{
    const volume *v = h->si->vol;
    const float thr = h->thr;
    for (int j = 0; j < h->ny; j++)
        for (int i = 0; i < h->nx; i++) {
            size_t c = (size_t)j * (size_t)h->nx + (size_t)i;
            int k = (int)v->top[c] - 1;
            float above = 0.0f; /* density of voxel k + 1 */
            float a = 255.0f;
            for (; k >= 0; k--) {
                a = (float)vox_density(volume_get(v, i, j, k));
                if (a > thr)
                    break;
                above = a;
            }
            if (k < 0)
                a = 255.0f; /* solid below the volume */
            h->zs[c] = (float)k + 0.5f + (a - thr) / (a - above);
        }
    /* level 0: dual cell (u, w) has corners columns u-1, u and w-1, w */
    maxpyr_corners_f32(h->zs, h->nx, h->ny, h->mx[0]);
    maxpyr_build_f32(h->mx, h->w, h->h, h->levels);
}

size_t render_hf_inst_bytes(int nx, int ny)
{
    if (nx < 1 || ny < 1 || (size_t)nx > SIZE_MAX / 16 / (size_t)ny)
        return 0;
    return inst_bytes(nx, ny);
}

/* Allocates h's map for si (zs + the max-mip levels) from a and fills it;
 * NULL-free result or VF_ERR_NOMEM (the caller rewinds). */
static vf_status alloc_fill(arena *a, const scene_inst *si, float thr, render_hf_inst *h)
{
    memset(h, 0, sizeof *h);
    h->nx = si->vol->nx;
    h->ny = si->vol->ny;
    h->thr = thr;
    h->zs = arena_push_array(a, (size_t)h->nx * (size_t)h->ny, sizeof(float), 64);
    if (!h->zs)
        return VF_ERR_NOMEM;
    h->levels = maxpyr_alloc_f32(a, h->nx + 1, h->ny + 1, SCENE_ACCEL_LEVELS, 0, 0, h->w, h->h,
                                 h->mx);
    if (!h->levels)
        return VF_ERR_NOMEM;
    h->si = si;
    fill(h);
    return VF_OK;
}

vf_status render_hf_build(arena *a, const scene *s, float thr, render_hf **out, vf_err *e)
{
    *out = NULL;
    if (!(thr > 0.0f && thr < 255.0f))
        return err_set(e, VF_ERR_INVALID, "render_hf: threshold %g (want 0 < t < 255)", thr);
    arena_mark mk = arena_get_mark(a);
    render_hf *hf = arena_push_zero(a, sizeof *hf, 64);
    render_hf_inst *in =
        hf && s->count ? arena_push_array(a, (size_t)s->count, sizeof *in, 64) : NULL;
    if (!hf || (s->count && !in))
        goto nomem;
    hf->s = s;
    hf->count = s->count;
    hf->inst = in;
    for (int k = 0; k < s->count; k++) {
        render_hf_inst *h = &in[k];
        memset(h, 0, sizeof *h);
        const scene_inst *si = &s->inst[k];
        if (is_mapped(si) && alloc_fill(a, si, thr, h) != VF_OK)
            goto nomem;
    }
    *out = hf;
    return VF_OK;
nomem:
    arena_rewind(a, mk);
    return err_set(e, VF_ERR_NOMEM, "render_hf: surface map: %s", a->error);
}

vf_status render_hf_build_inst(arena *a, const scene_inst *si, float thr, render_hf_inst *out,
                               vf_err *e)
{
    memset(out, 0, sizeof *out);
    if (!(thr > 0.0f && thr < 255.0f))
        return err_set(e, VF_ERR_INVALID, "render_hf: threshold %g (want 0 < t < 255)", thr);
    if (!si || !si->vol || !is_mapped(si))
        return err_set(e, VF_ERR_INVALID, "render_hf: not a terrain instance");
    arena_mark mk = arena_get_mark(a);
    if (alloc_fill(a, si, thr, out) != VF_OK) {
        arena_rewind(a, mk);
        memset(out, 0, sizeof *out);
        return err_set(e, VF_ERR_NOMEM, "render_hf: surface map: %s", a->error);
    }
    return VF_OK;
}

void render_hf_view(render_hf *hf, const scene *s, render_hf_inst *inst,
                    const render_hf_inst *const *maps)
{
    hf->s = s;
    hf->count = s->count;
    hf->inst = inst;
    for (int k = 0; k < s->count; k++) {
        if (maps[k] && maps[k]->si && maps[k]->nx == s->inst[k].vol->nx &&
            maps[k]->ny == s->inst[k].vol->ny) {
            inst[k] = *maps[k];
            inst[k].si = &s->inst[k];
        } else {
            memset(&inst[k], 0, sizeof inst[k]);
        }
    }
}

vf_status render_hf_refresh(render_hf *hf, int idx, vf_err *e)
{
    if (!hf || idx < 0 || idx >= hf->count)
        return err_set(e, VF_ERR_INVALID, "render_hf: no instance %d", idx);
    render_hf_inst *h = &hf->inst[idx];
    if (!h->si)
        return VF_OK;
    if (h->si->vol->nx != h->nx || h->si->vol->ny != h->ny)
        return err_set(e, VF_ERR_INVALID, "render_hf: instance %d changed size", idx);
    fill(h);
    return VF_OK;
}

const render_hf_inst *render_hf_find(const render_hf *hf, const scene_inst *si, float thr)
{
    if (!hf || !si || si < hf->s->inst || si >= hf->s->inst + hf->count)
        return NULL;
    const render_hf_inst *h = &hf->inst[si - hf->s->inst];
    return h->si == si && h->thr == thr && si->vol->nx == h->nx && si->vol->ny == h->ny ? h
                                                                                         : NULL;
}

/* First s in [0, S] with C + B s + A s^2 <= 0, given C > 0; -1 if none. */
static inline float first_root(float A, float B, float C, float S)
{
    float r = -1.0f;
    if (fabsf(A) * S < 1e-6f * (fabsf(B) + 1e-20f)) {
        if (B < 0.0f)
            r = -C / B;
    } else {
        float disc = B * B - 4.0f * A * C;
        if (disc < 0.0f)
            return -1.0f;
        float q = -0.5f * (B + (B >= 0.0f ? sqrtf(disc) : -sqrtf(disc)));
        float r1 = q / A, r2 = q != 0.0f ? C / q : -1.0f;
        float lo = r1 < r2 ? r1 : r2, hi = r1 < r2 ? r2 : r1;
        r = lo >= 0.0f ? lo : hi;
    }
    return r >= 0.0f && r <= S ? r : -1.0f;
}

int render_hf_cast(const render_hf_inst *h, const float o[3], const float d[3], float t0,
                   float t1, int l0, float *t_hit, uint64_t *steps)
{
    const int top = h->levels - 1;
    const float lo[3] = {0.0f, 0.0f, -1.0f};
    const float hi[3] = {(float)h->nx, (float)h->ny, h->mx[top][0] + 1e-3f};
    float ta = t0, tb = t1;
    if (!render_clip_box(o, d, lo, hi, &ta, &tb))
        return 0;
    const float dx = d[0], dy = d[1], dz = d[2];
    const float ox = o[0] + 0.5f, oy = o[1] + 0.5f, oz = o[2];
    const float idx = dx != 0.0f ? 1.0f / dx : INFINITY;
    const float idy = dy != 0.0f ? 1.0f / dy : INFINITY;
    const int ax = dx > 0.0f, ay = dy > 0.0f;
    const float eps = 1e-4f / (fabsf(dx) + fabsf(dy) + 1e-20f);
    const int nx = h->nx, ny = h->ny;
    const maxpyr_ray r = {ox, oy, oz, dx, dy, dz, idx, idy, eps, ax, ay, top};
    int l = l0 < top ? (l0 < 0 ? 0 : l0) : top;
    float t = ta;
    while (t < tb) {
        (*steps)++;
        maxpyr_cell ps = maxpyr_cell_at(&r, l, h->w[l], h->h[l], t, tb);
        int cx = ps.cx, cy = ps.cy;
        float te = ps.te;
        float H = h->mx[l][(size_t)cy * (size_t)h->w[l] + (size_t)cx] + 1e-3f;
        if (maxpyr_skip(&r, &ps, H, &l, &t))
            continue;
        float px = ox + dx * t, py = oy + dy * t, z0 = oz + dz * t;
        /* the bilinear patch of dual cell (cx, cy) over s in [0, te - t] */
        int i0 = clampi(cx - 1, 0, nx - 1), i1 = clampi(cx, 0, nx - 1);
        int j0 = clampi(cy - 1, 0, ny - 1), j1 = clampi(cy, 0, ny - 1);
        const float *r0 = h->zs + (size_t)j0 * (size_t)nx, *r1 = h->zs + (size_t)j1 * (size_t)nx;
        float z00 = r0[i0], z10 = r0[i1], z01 = r1[i0], z11 = r1[i1];
        float bx = z10 - z00, by = z01 - z00, bxy = z00 - z10 - z01 + z11;
        float fx = px - (float)cx, fy = py - (float)cy;
        float C = z0 - (z00 + bx * fx + by * fy + bxy * fx * fy);
        if (C <= 0.0f) {
            *t_hit = t;
            return 1;
        }
        float B = dz - (bx * dx + by * dy + bxy * (fx * dy + fy * dx));
        float A = -bxy * dx * dy;
        float s = first_root(A, B, C, te - t);
        if (s >= 0.0f) {
            *t_hit = t + s;
            return 1;
        }
        maxpyr_leave(&ps, &l, &t);
    }
    return 0;
}
