/* scene — instances, their placement and their empty-space pyramids (the
 * scene file parser is scene_parse.c, volumes from SLC/TEX scene_load.c).
 *
 * Invariants: 0 <= count <= cap; every instance's to_local is the inverse of
 * its to_world; lo/hi bound the instance's volume box in world metres; its
 * accel bounds (conservatively) every height at which the renderer's
 * sampling of that volume can see density > 0. */
#include "scene.h"

#include "maxpyr.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static const double PI = 3.14159265358979323846;

vf_status scene_init(scene *s, arena *a, int cap, vf_err *e)
{
    memset(s, 0, sizeof *s);
    if (cap < 1)
        return err_set(e, VF_ERR_INVALID, "scene: capacity %d (want >= 1)", cap);
    s->inst = arena_push_array(a, (size_t)cap, sizeof *s->inst, 64);
    if (!s->inst)
        return err_set(e, VF_ERR_NOMEM, "scene: %d instances: %s", cap, a->error);
    s->a = a;
    s->cap = cap;
    scene_set_sun(s, SCENE_DEFAULT_SUN_AZ, SCENE_DEFAULT_SUN_EL);
    return VF_OK;
}

void scene_set_sun(scene *s, double az_deg, double el_deg)
{
    s->sun_az = az_deg;
    s->sun_el = el_deg;
    double az = az_deg * PI / 180.0, el = el_deg * PI / 180.0;
    s->sun_dir[0] = sin(az) * cos(el);
    s->sun_dir[1] = cos(az) * cos(el);
    s->sun_dir[2] = sin(el);
}

/* Fills the dual-grid pyramid from the volume's top[] (edge columns
 * replicated: conservative for both edge modes the renderer uses). */
/* 1 + the highest k of column (i, j) with density >= 128 (0 if none),
 * searched from top[] down (the fuzz above a splatted surface is thin). */
static uint16_t surface_top(const volume *v, int i, int j)
{
    size_t c = (size_t)j * (size_t)v->nx + (size_t)i;
    if (!v->sparse) {
        const uint32_t *col = v->vox + c * (size_t)v->nz;
        for (int k = (int)v->top[c] - 1; k >= 0; k--)
            if (vox_density(col[k]) >= 128)
                return (uint16_t)(k + 1);
        return 0;
    }
    /* volume_get's column walked directly: 0 above the stored run, the run
     * itself, density 255 below it (so the first k under the run answers) */
    int lo = v->col_lo[c], n = v->col_n[c], k = (int)v->top[c] - 1;
    const uint32_t *col = v->vox + v->col_off[c];
    if (k > v->nz - 1)
        k = v->nz - 1;
    if (k > lo + n - 1)
        k = lo + n - 1;
    for (; k >= lo && k >= 0; k--)
        if (vox_density(col[k - lo]) >= 128)
            return (uint16_t)(k + 1);
    return k >= 0 ? (uint16_t)(k + 1) : 0;
}

/* accel.s from the volume: level 0 is the max of the 2x2 columns each dual
 * cell touches (edge columns replicated, as for m[]), computed row by row
 * with the column to the left carried along; levels above take 2x2 maxima. */
static void surface_fill(scene_accel *ac, const volume *v)
{
    int nx = v->nx, ny = v->ny;
    size_t w = (size_t)nx + 1;
    uint16_t *s0 = ac->s[0];
    /* each column's surface_top once, column (i, j) parked at s0 row j + 1;
     * output row y then reads rows y (in place: each entry before it is
     * overwritten) and y + 1 (overwritten by the next row only) */
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++)
            s0[(size_t)(j + 1) * w + (size_t)i] = surface_top(v, i, j);
    for (int y = 0; y <= ny; y++) {
        int j0 = y - 1 < 0 ? 0 : y - 1, j1 = y > ny - 1 ? ny - 1 : y;
        const uint16_t *ra = s0 + (size_t)(j0 + 1) * w, *rb = s0 + (size_t)(j1 + 1) * w;
        uint16_t prev = 0;
        for (int x = 0; x <= nx; x++) {
            uint16_t cur = prev; /* x = nx: column nx - 1 again, read before x - 1 wrote */
            if (x < nx) {
                uint16_t a = ra[x], b = rb[x];
                cur = a > b ? a : b;
            }
            if (x == 0)
                prev = cur;
            s0[(size_t)y * w + (size_t)x] = cur > prev ? cur : prev;
            prev = cur;
        }
    }
    maxpyr_build_u16(ac->s, ac->w, ac->h, ac->levels);
}

static void accel_fill(scene_accel *ac, const volume *v)
{
    int nx = v->nx, ny = v->ny;
    if (ac->s[0])
        surface_fill(ac, v);
    size_t nc = (size_t)nx * (size_t)ny, c = 0;
    while (c < nc && !v->top[c])
        c++;
    if (c == nc) { /* no voxel yet (a streamed build's header): every level is 0 */
        for (int l = 0; l < ac->levels; l++)
            memset(ac->m[l], 0, (size_t)ac->w[l] * (size_t)ac->h[l] * sizeof(uint16_t));
        return;
    }
    maxpyr_corners_u16(v->top, nx, ny, ac->m[0]);
    maxpyr_build_u16(ac->m, ac->w, ac->h, ac->levels);
}

static vf_status accel_alloc(arena *a, scene_accel *ac, int nx, int ny, int surface, vf_err *e)
{
    int w = nx + 1, h = ny + 1;
    ac->levels = maxpyr_shape(w, h, SCENE_ACCEL_LEVELS, ac->w, ac->h);
    if (ac->w[ac->levels - 1] != 1 || ac->h[ac->levels - 1] != 1)
        return err_set(e, VF_ERR_RANGE, "scene: volume %dx%d too wide for the pyramid", nx, ny);
    if (!maxpyr_alloc_u16(a, w, h, SCENE_ACCEL_LEVELS, 0, 0, ac->w, ac->h, ac->m))
        return err_set(e, VF_ERR_NOMEM, "scene: pyramid: %s", a->error);
    if (surface && !maxpyr_alloc_u16(a, w, h, SCENE_ACCEL_LEVELS, 0, 0, ac->w, ac->h, ac->s))
        return err_set(e, VF_ERR_NOMEM, "scene: surface pyramid: %s", a->error);
    return VF_OK;
}

void scene_inst_box(scene_inst *in)
{
    const volume *v = in->vol;
    for (int i = 0; i < 3; i++) {
        in->lo[i] = INFINITY;
        in->hi[i] = -INFINITY;
    }
    for (int c = 0; c < 8; c++) {
        double p[3] = {(c & 1) ? v->nx : 0, (c & 2) ? v->ny : 0, (c & 4) ? v->nz : 0};
        for (int i = 0; i < 3; i++) {
            double w = in->translate[i] + in->to_world[i * 3] * p[0] +
                       in->to_world[i * 3 + 1] * p[1] + in->to_world[i * 3 + 2] * p[2];
            in->lo[i] = fmin(in->lo[i], w);
            in->hi[i] = fmax(in->hi[i], w);
        }
    }
}

void scene_inst_place(scene_inst *in, const double translate[3], const double rotate[3],
                      const double sc[3], const float albedo[3], float sigma)
{
    memcpy(in->translate, translate, sizeof in->translate);
    scene_frame(rotate, sc, in->to_world, in->to_local);
    scene_inst_box(in);
    int alb0 = albedo[0] == 0 && albedo[1] == 0 && albedo[2] == 0;
    for (int i = 0; i < 3; i++)
        in->albedo[i] = alb0 ? 1.0f : albedo[i];
    in->sigma = sigma == 0 ? SCENE_DEFAULT_SIGMA : sigma;
}

static void mat_mul(const double a[9], const double b[9], double out[9])
{
    double r[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            r[i * 3 + j] = a[i * 3] * b[j] + a[i * 3 + 1] * b[3 + j] + a[i * 3 + 2] * b[6 + j];
    memcpy(out, r, sizeof r);
}

void scene_frame(const double rotate_deg[3], const double sc[3], double to_world[9],
                 double to_local[9])
{
    double rx = rotate_deg[0] * PI / 180.0, ry = rotate_deg[1] * PI / 180.0,
           rz = rotate_deg[2] * PI / 180.0;
    double Rx[9] = {1, 0, 0, 0, cos(rx), -sin(rx), 0, sin(rx), cos(rx)};
    double Ry[9] = {cos(ry), 0, sin(ry), 0, 1, 0, -sin(ry), 0, cos(ry)};
    double Rz[9] = {cos(rz), -sin(rz), 0, sin(rz), cos(rz), 0, 0, 0, 1};
    double R[9];
    mat_mul(Ry, Rx, R);
    mat_mul(Rz, R, R);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            to_world[i * 3 + j] = R[i * 3 + j] * sc[j];
            to_local[j * 3 + i] = R[i * 3 + j] / sc[j]; /* (R S)^-1 = S^-1 R^T */
        }
}

static int finite_pos3(const double v[3])
{
    return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]) && v[0] > 0 && v[1] > 0 && v[2] > 0;
}

vf_status scene_add(scene *s, const scene_inst_desc *d, vf_err *e)
{
    if (!d || !d->vol || !d->vol->top || d->vol->nx < 1 || d->vol->ny < 1 || d->vol->nz < 1)
        return err_set(e, VF_ERR_INVALID, "scene: instance without a built volume");
    if (s->count >= s->cap)
        return err_set(e, VF_ERR_NOMEM, "scene: all %d instance slots are used", s->cap);
    if ((unsigned)d->kind > SCENE_MEDIA)
        return err_set(e, VF_ERR_INVALID, "scene: bad instance kind %d", (int)d->kind);
    const volume *v = d->vol;
    double sc[3];
    for (int i = 0; i < 3; i++)
        sc[i] = (d->scale[i] == 0 ? 1.0 : d->scale[i]) * (double)v->spacing[i];
    const double *tr = d->translate ? d->translate : v->origin;
    if (!finite_pos3(sc) || !isfinite(tr[0]) || !isfinite(tr[1]) || !isfinite(tr[2]) ||
        !isfinite(d->rotate[0]) || !isfinite(d->rotate[1]) || !isfinite(d->rotate[2]) ||
        !isfinite(d->sigma) || d->sigma < 0)
        return err_set(e, VF_ERR_INVALID,
                       "scene: instance '%s': scale, spacing, translate, rotate and sigma must "
                       "be finite (scale and spacing > 0, sigma >= 0)",
                       d->name ? d->name : "");
    scene_inst *in = &s->inst[s->count];
    memset(in, 0, sizeof *in);
    arena_mark mark = arena_get_mark(s->a);
    int surf = d->surface_accel > 0 || (d->surface_accel == 0 && !v->sparse);
    vf_status st = accel_alloc(s->a, &in->accel, v->nx, v->ny, surf, e);
    if (st != VF_OK) {
        arena_rewind(s->a, mark);
        return st;
    }
    if (d->name)
        snprintf(in->name, sizeof in->name, "%s", d->name);
    in->kind = d->kind;
    in->vol = v;
    scene_inst_place(in, tr, d->rotate, sc, d->albedo, d->sigma);
    accel_fill(&in->accel, v);
    s->count++;
    return VF_OK;
}

vf_status scene_refresh(scene *s, int idx, vf_err *e)
{
    if (idx < 0 || idx >= s->count)
        return err_set(e, VF_ERR_NOT_FOUND, "scene: no instance %d", idx);
    scene_inst *in = &s->inst[idx];
    if (in->accel.w[0] != in->vol->nx + 1 || in->accel.h[0] != in->vol->ny + 1)
        return err_set(e, VF_ERR_INVALID, "scene: instance %d changed size", idx);
    accel_fill(&in->accel, in->vol);
    return VF_OK;
}

int scene_bounds(const scene *s, double lo[3], double hi[3])
{
    if (s->count == 0)
        return 0;
    for (int i = 0; i < 3; i++) {
        lo[i] = s->inst[0].lo[i];
        hi[i] = s->inst[0].hi[i];
    }
    for (int k = 1; k < s->count; k++)
        for (int i = 0; i < 3; i++) {
            lo[i] = fmin(lo[i], s->inst[k].lo[i]);
            hi[i] = fmax(hi[i], s->inst[k].hi[i]);
        }
    return 1;
}

void scene_to_local(const scene_inst *in, const double world[3], double out[3])
{
    double r[3] = {world[0] - in->translate[0], world[1] - in->translate[1],
                   world[2] - in->translate[2]};
    for (int i = 0; i < 3; i++)
        out[i] = in->to_local[i * 3] * r[0] + in->to_local[i * 3 + 1] * r[1] +
                 in->to_local[i * 3 + 2] * r[2];
}
