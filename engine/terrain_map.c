/* terrain_map — builds the surface maps and the sweep grids (terrain_map.h).
 *
 * Surface map build: per column c, scan down from top[c] for the first
 * voxel k whose density exceeds the threshold; the density at the column
 * centre is linear between voxel centres k + 0.5 and k + 1.5, so the
 * crossing is z_s = k + 0.5 + (a_k - thr) / (a_k - a_{k+1}). A column with
 * no such voxel crosses just below k = 0 (the ground continues solid below,
 * 255). Level 0 of the max-mip holds, per dual cell, the largest of its
 * four (clamped) corner heights — a bilinear patch never exceeds its
 * corners — and level l the max of 2x2 cells of level l - 1.
 *
 * Sweep grid build: the grid's layout (post lattice, border, max-mip
 * levels, per column the instance that covers it), then the posts (the
 * iso height and lit colour of each, shade.h: nearly all the build's time,
 * pool jobs or, for a streamed tile, bounded steps of rows), then the
 * border copies, the max-mip and the sky table.
 *
 * Invariants: everything is carved from the arena the caller passes (a
 * scene's arena, or a streamed tile's ring slot); a failed build rewinds
 * it. The result depends only on the volumes, the threshold and the sun:
 * not on the pool, its width or the row steps. Nothing here knows a
 * render frame: the shading is shade.c's, the same as the volume path's.
 * The maps are read-only once built. */
#include "terrain_map.h"

#include <math.h>
#include <string.h>

#include "maxpyr.h"
#include "sweep_lod.h"
#include "shade.h"
#include "vmath.h"

/* ---- the surface map ---------------------------------------------------- */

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

size_t surface_map_bytes(const scene *s)
{
    size_t b = 2 * 64 + sizeof(surface_map) + (size_t)s->count * sizeof(surface_map_inst);
    for (int k = 0; k < s->count; k++)
        if (is_mapped(&s->inst[k]))
            b += inst_bytes(s->inst[k].vol->nx, s->inst[k].vol->ny);
    return b;
}

/* Column c's surface height z_s for threshold thr (voxel units): down from
 * its top, the first voxel k denser than thr (*kthr_out, -1 when none: the
 * column is solid below the volume) and the linear crossing between it and
 * the voxel above. */
static inline float column_zs(const volume *v, size_t c, float thr, int *kthr_out)
{
    int k = (int)v->top[c] - 1;
    float above = 0.0f; /* density of voxel k + 1 */
    float a = 255.0f;
    for (; k >= 0; k--) {
        /* volume_get without its column bounds (c is inside) */
        a = (float)vox_density(k >= v->nz ? 0 : volume_column_voxel(v, c, k));
        if (a > thr)
            break;
        above = a;
    }
    if (k < 0)
        a = 255.0f; /* solid below the volume */
    *kthr_out = k;
    return (float)k + 0.5f + (a - thr) / (a - above);
}

/* z_s of every column and the max-mip above them. */
static void fill(surface_map_inst *h)
{
    const volume *v = h->si->vol;
    for (int j = 0; j < h->ny; j++)
        for (int i = 0; i < h->nx; i++) {
            size_t c = (size_t)j * (size_t)h->nx + (size_t)i;
            int k;
            h->zs[c] = column_zs(v, c, h->thr, &k);
        }
    /* level 0: dual cell (u, w) has corners columns u-1, u and w-1, w */
    maxpyr_corners_f32(h->zs, h->nx, h->ny, h->mx[0]);
    maxpyr_build_f32(h->mx, h->w, h->h, h->levels);
}

size_t surface_map_inst_bytes(int nx, int ny)
{
    if (nx < 1 || ny < 1 || (size_t)nx > SIZE_MAX / 16 / (size_t)ny)
        return 0;
    return inst_bytes(nx, ny);
}

/* Allocates h's map for si (zs + the max-mip levels) from a and fills it;
 * NULL-free result or VF_ERR_NOMEM (the caller rewinds). */
static vf_status alloc_fill(arena *a, const scene_inst *si, float thr, surface_map_inst *h)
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

vf_status surface_map_build(arena *a, const scene *s, float thr, surface_map **out, vf_err *e)
{
    *out = NULL;
    if (!(thr > 0.0f && thr < 255.0f))
        return err_set(e, VF_ERR_INVALID, "surface_map: threshold %g (want 0 < t < 255)", thr);
    arena_mark mk = arena_get_mark(a);
    surface_map *hf = arena_push_zero(a, sizeof *hf, 64);
    surface_map_inst *in =
        hf && s->count ? arena_push_array(a, (size_t)s->count, sizeof *in, 64) : NULL;
    if (!hf || (s->count && !in))
        goto nomem;
    hf->s = s;
    hf->count = s->count;
    hf->inst = in;
    for (int k = 0; k < s->count; k++) {
        surface_map_inst *h = &in[k];
        memset(h, 0, sizeof *h);
        const scene_inst *si = &s->inst[k];
        if (is_mapped(si) && alloc_fill(a, si, thr, h) != VF_OK)
            goto nomem;
    }
    *out = hf;
    return VF_OK;
nomem:
    arena_rewind(a, mk);
    return err_set(e, VF_ERR_NOMEM, "surface_map: surface map: %s", a->error);
}

vf_status surface_map_build_inst(arena *a, const scene_inst *si, float thr, surface_map_inst *out,
                               vf_err *e)
{
    memset(out, 0, sizeof *out);
    if (!(thr > 0.0f && thr < 255.0f))
        return err_set(e, VF_ERR_INVALID, "surface_map: threshold %g (want 0 < t < 255)", thr);
    if (!si || !si->vol || !is_mapped(si))
        return err_set(e, VF_ERR_INVALID, "surface_map: not a terrain instance");
    arena_mark mk = arena_get_mark(a);
    if (alloc_fill(a, si, thr, out) != VF_OK) {
        arena_rewind(a, mk);
        memset(out, 0, sizeof *out);
        return err_set(e, VF_ERR_NOMEM, "surface_map: surface map: %s", a->error);
    }
    return VF_OK;
}

void surface_map_view(surface_map *hf, const scene *s, surface_map_inst *inst,
                    const surface_map_inst *const *maps)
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

vf_status surface_map_refresh(surface_map *hf, int idx, vf_err *e)
{
    if (!hf || idx < 0 || idx >= hf->count)
        return err_set(e, VF_ERR_INVALID, "surface_map: no instance %d", idx);
    surface_map_inst *h = &hf->inst[idx];
    if (!h->si)
        return VF_OK;
    if (h->si->vol->nx != h->nx || h->si->vol->ny != h->ny)
        return err_set(e, VF_ERR_INVALID, "surface_map: instance %d changed size", idx);
    fill(h);
    return VF_OK;
}

const surface_map_inst *surface_map_find(const surface_map *hf, const scene_inst *si, float thr)
{
    if (!hf || !si || si < hf->s->inst || si >= hf->s->inst + hf->count)
        return NULL;
    const surface_map_inst *h = &hf->inst[si - hf->s->inst];
    return h->si == si && h->thr == thr && si->vol->nx == h->nx && si->vol->ny == h->ny ? h
                                                                                         : NULL;
}

/* ---- the grid ----------------------------------------------------------- */

typedef render_sweep_geom grid_geom;

/* Column offset of translate t on the lattice gx0 + i sx, or -1. */
static long lattice_index(double t, double g0, double sp)
{
    double q = (t - g0) / sp;
    double r = floor(q + 0.5);
    if (fabs(q - r) > 1e-3 || r < 0 || r > (double)(1 << 20))
        return -1;
    return (long)r;
}

static vf_status grid_extent(const scene *s, grid_geom *g, vf_err *e)
{
    memset(g, 0, sizeof *g);
    int terr = 0;
    for (int k = 0; k < s->count; k++) {
        const scene_inst *si = &s->inst[k];
        if (si->kind != SCENE_TERRAIN)
            return err_set(e, VF_ERR_UNSUPPORTED,
                           "sweep: instance '%s' is not terrain (the ray path renders it)",
                           si->name);
        const double *m = si->to_world;
        double sc = fabs(m[0]) + fabs(m[4]) + fabs(m[8]);
        if (!(m[0] > 0 && m[4] > 0 && m[8] > 0) || fabs(m[1]) + fabs(m[2]) + fabs(m[3]) +
                                                           fabs(m[5]) + fabs(m[6]) +
                                                           fabs(m[7]) > 1e-12 * sc)
            return err_set(e, VF_ERR_UNSUPPORTED, "sweep: terrain instance '%s' is rotated",
                           si->name);
        if (!terr) {
            g->sx = m[0];
            g->sy = m[4];
            g->gx0 = si->translate[0];
            g->gy0 = si->translate[1];
            g->gz0 = si->translate[2];
        } else if (fabs(m[0] - g->sx) > 1e-9 * g->sx || fabs(m[4] - g->sy) > 1e-9 * g->sy) {
            return err_set(e, VF_ERR_UNSUPPORTED,
                           "sweep: terrain instance '%s' has another column spacing", si->name);
        }
        g->gx0 = si->translate[0] < g->gx0 ? si->translate[0] : g->gx0;
        g->gy0 = si->translate[1] < g->gy0 ? si->translate[1] : g->gy0;
        g->gz0 = si->translate[2] < g->gz0 ? si->translate[2] : g->gz0;
        terr++;
    }
    if (!terr)
        return err_set(e, VF_ERR_UNSUPPORTED, "sweep: the scene has no terrain");
    for (int k = 0; k < s->count; k++) {
        const scene_inst *si = &s->inst[k];
        long i0 = lattice_index(si->translate[0], g->gx0, g->sx);
        long j0 = lattice_index(si->translate[1], g->gy0, g->sy);
        if (i0 < 0 || j0 < 0)
            return err_set(e, VF_ERR_UNSUPPORTED,
                           "sweep: terrain instance '%s' is off the column lattice", si->name);
        long ex = i0 + si->vol->nx, ey = j0 + si->vol->ny;
        if (ex > 65536 || ey > 65536)
            return err_set(e, VF_ERR_UNSUPPORTED, "sweep: terrain grid over 65536 columns");
        g->nx = ex > g->nx ? (int)ex : g->nx;
        g->ny = ey > g->ny ? (int)ey : g->ny;
    }
    return VF_OK;
}

/* Bytes of a grid over ncx x ncy columns with sub posts a column; tile:
 * a streamed tile's grid (no bottom / side face tables). */
static size_t grid_bytes(int ncx, int ncy, int sub, int tile)
{
    int nx = sub * (ncx - 1) + 1, ny = sub * (ncy - 1) + 1;
    size_t bw = (size_t)nx + 2, bh = (size_t)ny + 2;
    size_t b = 9 * 64 + sizeof(render_sweep) + bw * bh * (sizeof(float) + sizeof(uint32_t)) +
               (size_t)ncx * (size_t)ncy * sizeof(int32_t) + /* cover (scratch) */
               (tile ? 0
                     : (size_t)ncx * (size_t)ncy * sizeof(uint32_t) + /* side */
                           2 * ((size_t)ncx + (size_t)ncy) * sizeof(int32_t) + 4 * 64);
    b += maxpyr_bytes(nx + 1, ny + 1, RENDER_SWEEP_LEVELS, sizeof(float));
    return b;
}

size_t render_sweep_bytes(const scene *s) { return render_sweep_bytes_sub(s, RENDER_SWEEP_SUB); }

size_t render_sweep_bytes_sub(const scene *s, int sub)
{
    grid_geom g;
    vf_err e;
    if (!s || sub < 1 || sub > RENDER_SWEEP_MAX_SUB || grid_extent(s, &g, &e) != VF_OK)
        return 0;
    size_t lod = sweep_lod_bytes(sub * (g.nx - 1) + 1, sub * (g.ny - 1) + 1); /* the levels */
    return lod ? grid_bytes(g.nx, g.ny, sub, 0) + lod : 0;
}

int render_sweep_sub_for(const scene *s, int max_w, int max_h)
{
    grid_geom g;
    vf_err e;
    if (!s || grid_extent(s, &g, &e) != VF_OK || max_w < 1 || max_h < 1)
        return RENDER_SWEEP_SUB;
    double cols = (double)g.nx * (double)g.ny, px = (double)max_w * (double)max_h;
    return cols > px ? 1 : RENDER_SWEEP_SUB;
}

size_t render_sweep_tile_bytes(int nx, int ny)
{
    if (nx < 1 || ny < 1 || nx > 65536 || ny > 65536)
        return 0;
    return grid_bytes(nx, ny, RENDER_SWEEP_TILE_SUB, 1);
}

typedef struct post_build {
    render_sweep *sw;
    const scene *s;
    const grid_geom *g;
    const int32_t *cover;  /* instance of each column; NULL: `one` (a tile's grid, or
                              one instance's posts of a streamed build) */
    const scene_inst *one;
    int p0, p1, q0;        /* posts [p0, p1) of post row q0 + the job's index */
    const int32_t *kthr;   /* with `one`: its columns' kthr (iso_at), or NULL */
} post_build;

typedef struct side_build {
    render_sweep *sw;
    const scene *s;
    const surface_map *hf;
    const grid_geom *g;
    const int32_t *cover;
    const surface_map_inst *one_hi; /* a streamed build: this instance's map only, */
    int k, i0, i1, j0;              /* instance k, columns [i0, i1) of row j0 + the index */
} side_build;

/* Pool job: column row j's bottom-face shade (sw->side): the volume path's
 * shade deep inside each column's solid, 8 voxels below its surface. */
static void side_row(void *ctx, uint32_t j, uint32_t worker)
{
    (void)worker;
    const side_build *b = ctx;
    j += (uint32_t)b->j0;
    for (int i = b->i0; i < b->i1; i++) {
        size_t at = (size_t)j * (size_t)b->g->nx + (size_t)i;
        int k = b->one_hi ? b->k : b->cover[at];
        const scene_inst *si = &b->s->inst[k];
        const surface_map_inst *hi = b->one_hi ? b->one_hi : &b->hf->inst[k];
        int li = i - (int)lattice_index(si->translate[0], b->g->gx0, b->g->sx);
        int lj = (int)j - (int)lattice_index(si->translate[1], b->g->gy0, b->g->sy);
        float zs = hi->zs[(size_t)lj * (size_t)hi->nx + (size_t)li] - 8.0f;
        const float pt[3] = {(float)li + 0.5f, (float)lj + 0.5f, zs > 0.5f ? zs : 0.5f};
        float c[3];
        render_shade_local(si, b->sw->sun, pt, c);
        b->sw->side[at] = shade_pack_rgb(c);
    }
}

/* Pool job: post row q — the iso-surface height of the volume path over
 * each post (exact: trilinear density is linear in z at fixed x, y) and the
 * volume path's lit colour there. Posts sit RENDER_SWEEP_SUB per column
 * spacing, through the column centres; a post on a column boundary belongs
 * to the column (and tile) on its +x / +y side. */
/* render_iso_local over a prepared voxel access (the same arithmetic, so
 * the same value), optionally told kthr: per column of the volume the
 * highest voxel denser than thr (-1: none). Above the largest kthr of the
 * four columns the blend reads, every density it blends is <= thr and so
 * is the blend (a lerp never exceeds its ends, in floats too): the scan
 * from the top would pass those voxels without stopping, so it starts
 * just above them instead, with the same density of the voxel above. */
static float iso_at(const shade_vox *ri, const int32_t *kthr, float thr, float x, float y)
{
    const volume *v = ri->v;
    int i0 = render_ifloor(x - 0.5f), j0 = render_ifloor(y - 0.5f), kt = 0, ks = -1;
    for (int q = 0; q < 4; q++) {
        int i = i0 + (q & 1), j = j0 + (q >> 1);
        i = i < 0 ? 0 : (i >= v->nx ? v->nx - 1 : i);
        j = j < 0 ? 0 : (j >= v->ny ? v->ny - 1 : j);
        size_t c = (size_t)j * (size_t)v->nx + (size_t)i;
        int t = (int)v->top[c];
        kt = t > kt ? t : kt;
        if (kthr)
            ks = kthr[c] > ks ? kthr[c] : ks;
    }
    float above = 0.0f;
    int k = kt;
    if (kthr && ks + 1 < kt) {
        k = ks + 1;
        above = shade_density(ri, SHADE_TRILINEAR, x, y, (float)k + 0.5f);
        k--;
    }
    for (; k >= 0; k--) {
        float a = shade_density(ri, SHADE_TRILINEAR, x, y, (float)k + 0.5f);
        if (a > thr)
            return (float)k + 0.5f + (a - thr) / (a - above);
        above = a;
    }
    return -0.5f + (255.0f - thr) / (255.0f - above); /* solid below the volume */
}

/* Pool job (a streamed build's instance): kthr of column row j (iso_at). */
typedef struct kthr_build {
    const volume *v;
    float thr;
    int32_t *kthr;
    float *zs; /* the same column's z_s, as surface_map's fill */
} kthr_build;
static void kthr_row(void *ctx, uint32_t j, uint32_t worker)
{
    (void)worker;
    const kthr_build *b = ctx;
    const volume *v = b->v;
    for (int i = 0; i < v->nx; i++) {
        size_t c = (size_t)j * (size_t)v->nx + (size_t)i;
        int k;
        b->zs[c] = column_zs(v, c, b->thr, &k); /* fill's scan, the same values */
        b->kthr[c] = k;
    }
}

/* Pool job: post row q — the iso-surface height of the volume path over
 * each post (exact: trilinear density is linear in z at fixed x, y) and the
 * volume path's lit colour there (render_iso_local and render_shade_local,
 * their arithmetic over a voxel access prepared once per instance).
 * Posts sit RENDER_SWEEP_SUB per column spacing, through the column
 * centres; a post on a column boundary belongs to the column (and tile) on
 * its +x / +y side. */
static void post_row(void *ctx, uint32_t q, uint32_t worker)
{
    (void)worker;
    const post_build *pb = ctx;
    render_sweep *sw = pb->sw;
    const grid_geom *g = pb->g;
    const int S = sw->sub;
    q += (uint32_t)pb->q0;
    int cj = clampi((2 * (int)q + S) / (2 * S), 0, g->ny - 1);
    double wy = g->gy0 + (0.5 + (double)q / S) * g->sy;
    const scene_inst *cur = NULL;
    shade_vox sv;
    float m[9];
    int ok = 0;
    for (int pp = pb->p0; pp < pb->p1; pp++) {
        int ci = clampi((2 * pp + S) / (2 * S), 0, g->nx - 1);
        const scene_inst *si =
            pb->cover ? &pb->s->inst[pb->cover[(size_t)cj * (size_t)g->nx + (size_t)ci]] : pb->one;
        if (si != cur) {
            cur = si;
            const volume *v = si->vol;
            ok = v && v->nx >= 1 && v->ny >= 1 && v->nz >= 1;
            memset(&sv, 0, sizeof sv);
            if (ok)
                shade_vox_of(&sv, si);
            for (int i = 0; i < 9; i++)
                m[i] = (float)si->to_local[i];
        }
        double wx = g->gx0 + (0.5 + (double)pp / S) * g->sx;
        float lx = (float)((wx - si->translate[0]) / si->to_world[0]);
        float ly = (float)((wy - si->translate[1]) / si->to_world[4]);
        float lz = ok ? iso_at(&sv, pb->one ? pb->kthr : NULL, sw->thr, lx, ly) : 0.0f;
        size_t at = (size_t)(q + 1) * (size_t)sw->bw + (size_t)pp + 1;
        sw->z[at] = (float)(si->translate[2] - g->gz0 + (double)lz * si->to_world[8]);
        const float pt[3] = {lx, ly, lz};
        float c[3] = {0.0f, 0.0f, 0.0f};
        if (ok)
            shade_lit(&sv, m, SHADE_TRILINEAR, SHADE_NORMAL_CENTRAL, sw->sun, pt, c);
        sw->lit[at] = shade_pack_rgb(c);
    }
}

static vf_status build(arena *a, const scene *s, const surface_map *hf, pool *p, int tile,
                       int sub, render_sweep **out, vf_err *e);

vf_status render_sweep_build(arena *a, const scene *s, const surface_map *hf, render_sweep **out,
                             vf_err *e)
{
    return build(a, s, hf, NULL, 0, RENDER_SWEEP_SUB, out, e);
}

vf_status render_sweep_build_pool(arena *a, const scene *s, const surface_map *hf, pool *p,
                                  render_sweep **out, vf_err *e)
{
    return build(a, s, hf, p, 0, RENDER_SWEEP_SUB, out, e);
}

vf_status render_sweep_build_sub(arena *a, const scene *s, const surface_map *hf, pool *p, int sub,
                                 render_sweep **out, vf_err *e)
{
    if (sub < 1 || sub > RENDER_SWEEP_MAX_SUB) {
        *out = NULL;
        return err_set(e, VF_ERR_INVALID, "sweep: %d posts a column (1..%d)", sub,
                       RENDER_SWEEP_MAX_SUB);
    }
    return build(a, s, hf, p, 0, sub, out, e);
}

vf_status render_sweep_build_tile(arena *a, const scene_inst *si, const surface_map_inst *hi,
                                  const double sun_dir[3], render_sweep **out, vf_err *e)
{
    *out = NULL;
    render_sweep_tile_build b;
    vf_status st = render_sweep_tile_begin(a, si, hi, sun_dir, &b, e);
    if (st != VF_OK)
        return st;
    render_sweep_tile_rows(&b, b.sw->ny);
    *out = render_sweep_tile_end(&b);
    return VF_OK;
}

static vf_status layout_thr(arena *a, const scene *s, const surface_map *hf, float thr_in,
                            int tile, int sub, grid_geom *gp, render_sweep **out,
                            int32_t **cover_out, arena_mark *scratch_out, vf_err *e);

/* The grid's layout in a (everything but the posts and the max-mip), its
 * column geometry *gp, and the instance of each column (*cover_out, in
 * scratch after *scratch_out: the caller rewinds it after the posts). */
static vf_status layout(arena *a, const scene *s, const surface_map *hf, int tile, int sub,
                        grid_geom *gp, render_sweep **out, int32_t **cover_out,
                        arena_mark *scratch_out, vf_err *e)
{
    return layout_thr(a, s, hf, -1.0f, tile, sub, gp, out, cover_out, scratch_out, e);
}

/* Instances up to which a streamed build's layout works on their
 * rectangles rather than on every column (rect_cover). */
#define RECT_COVER_MAX 1024

/* The sorted distinct values of v[0 .. n) in place (insertion sort: n is
 * small); returns their count. */
static int sort_unique(int *v, int n)
{
    for (int i = 1; i < n; i++) {
        int x = v[i], j = i;
        while (j > 0 && v[j - 1] > x) {
            v[j] = v[j - 1];
            j--;
        }
        v[j] = x;
    }
    int m = 0;
    for (int i = 0; i < n; i++)
        if (m == 0 || v[i] != v[m - 1])
            v[m++] = v[i];
    return m;
}

static int find_edge(const int *v, int n, int x) /* index of x in v[0 .. n) (present) */
{
    int lo = 0, hi = n - 1;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (v[mid] < x)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

/* What the layout's per-column cover gives a streamed build, from the
 * instances' rectangles: the first hole (row-major) as the same error, and
 * the side faces' instances (the last instance over a column, as the
 * cover's fill order); scratch from a (left for the caller's rewind). The
 * columns split into cells between the rectangles' edges; each cell is
 * covered alike. */
static vf_status rect_cover(arena *a, const scene *s, const grid_geom *g, render_sweep *sw,
                            vf_err *e)
{
    int n = s->count, ne = 2 * n + 2;
    int *xs = arena_push_array(a, (size_t)ne, sizeof(int), 64);
    int *ys = xs ? arena_push_array(a, (size_t)ne, sizeof(int), 64) : NULL;
    int *r = ys ? arena_push_array(a, 4 * (size_t)n, sizeof(int), 64) : NULL;
    if (!r)
        return err_set(e, VF_ERR_NOMEM, "sweep: grid: %s", a->error);
    for (int k = 0; k < n; k++) {
        const scene_inst *si = &s->inst[k];
        r[4 * k] = (int)lattice_index(si->translate[0], g->gx0, g->sx);
        r[4 * k + 1] = (int)lattice_index(si->translate[1], g->gy0, g->sy);
        r[4 * k + 2] = r[4 * k] + si->vol->nx;
        r[4 * k + 3] = r[4 * k + 1] + si->vol->ny;
        xs[2 * k] = r[4 * k];
        xs[2 * k + 1] = r[4 * k + 2];
        ys[2 * k] = r[4 * k + 1];
        ys[2 * k + 1] = r[4 * k + 3];
    }
    xs[2 * n] = ys[2 * n] = 0;
    xs[2 * n + 1] = g->nx;
    ys[2 * n + 1] = g->ny;
    int nxe = sort_unique(xs, ne), nye = sort_unique(ys, ne);
    int cx = nxe - 1, cy = nye - 1; /* cells */
    int32_t *cell = arena_push_array(a, (size_t)cx * (size_t)cy, sizeof(int32_t), 64);
    if (!cell)
        return err_set(e, VF_ERR_NOMEM, "sweep: grid: %s", a->error);
    for (size_t c = 0; c < (size_t)cx * (size_t)cy; c++)
        cell[c] = -1;
    for (int k = 0; k < n; k++) {
        int a0 = find_edge(xs, nxe, r[4 * k]), a1 = find_edge(xs, nxe, r[4 * k + 2]);
        int b0 = find_edge(ys, nye, r[4 * k + 1]), b1 = find_edge(ys, nye, r[4 * k + 3]);
        for (int b = b0; b < b1; b++)
            for (int q = a0; q < a1; q++)
                cell[(size_t)b * (size_t)cx + (size_t)q] = k;
    }
    for (int b = 0; b < cy; b++)
        for (int q = 0; q < cx; q++)
            if (cell[(size_t)b * (size_t)cx + (size_t)q] < 0)
                return err_set(e, VF_ERR_UNSUPPORTED,
                               "sweep: the terrain tiles leave a hole at column (%d, %d)", xs[q],
                               ys[b]);
    for (int fc = 0; fc < 4; fc++) {
        int ns = fc == SWEEP_FACE_S || fc == SWEEP_FACE_N;
        int len = ns ? g->nx : g->ny, q = 0, b = 0;
        const int *edges = ns ? xs : ys;
        for (int c = 0; c < len; c++) {
            int *idx = ns ? &q : &b;
            while (edges[*idx + 1] <= c)
                (*idx)++;
            if (ns)
                b = fc == SWEEP_FACE_S ? 0 : cy - 1;
            else
                q = fc == SWEEP_FACE_W ? 0 : cx - 1;
            sw->face_inst[fc][c] = cell[(size_t)b * (size_t)cx + (size_t)q];
        }
    }
    return VF_OK;
}

/* layout, or with hf NULL (a streamed build, render_sweep_stream_begin:
 * the maps come one instance at a time) for threshold thr_in. */
static vf_status layout_thr(arena *a, const scene *s, const surface_map *hf, float thr_in,
                            int tile, int sub, grid_geom *gp, render_sweep **out,
                            int32_t **cover_out, arena_mark *scratch_out, vf_err *e)
{
    *out = NULL;
    if (!s || (hf ? hf->s != s || hf->count != s->count : !(thr_in > 0.0f && thr_in < 255.0f)))
        return err_set(e, VF_ERR_INVALID, "sweep: surface maps missing or for another scene");
    vf_status st = grid_extent(s, gp, e);
    if (st != VF_OK)
        return st;
    grid_geom g = *gp;
    arena_mark mk = arena_get_mark(a);
    render_sweep *sw = arena_push_zero(a, sizeof *sw, 64);
    const int S = tile ? RENDER_SWEEP_TILE_SUB : sub;
    int np_x = S * (g.nx - 1) + 1, np_y = S * (g.ny - 1) + 1; /* posts */
    int bw = np_x + 2, bh = np_y + 2;
    float *z = sw ? arena_push_array(a, (size_t)bw * (size_t)bh, sizeof(float), 64) : NULL;
    uint32_t *lit = z ? arena_push_array(a, (size_t)bw * (size_t)bh, sizeof(uint32_t), 64) : NULL;
    uint32_t *side = lit && !tile ? arena_push_array(a, (size_t)g.nx * (size_t)g.ny,
                                                     sizeof(uint32_t), 64)
                                  : NULL;
    for (int fc = 0; fc < 4 && side; fc++) {
        int n = fc == SWEEP_FACE_S || fc == SWEEP_FACE_N ? g.nx : g.ny;
        sw->face_inst[fc] = arena_push_array(a, (size_t)n, sizeof(int32_t), 64);
        if (!sw->face_inst[fc])
            side = NULL;
    }
    if (!lit || (!tile && !side))
        goto nomem;
    sw->sub = S;
    sw->side = side;
    sw->cols_x = g.nx;
    sw->cols_y = g.ny;
    sw->s = s;
    sw->count = s->count;
    sw->gx0 = g.gx0;
    sw->gy0 = g.gy0;
    sw->gz0 = g.gz0;
    sw->sx = g.sx / S;
    sw->sy = g.sy / S;
    sw->nx = np_x;
    sw->ny = np_y;
    /* grid units: post p at p + 1 (after the border), the tiles' outer box
     * edges half a column (S / 2 posts) beyond the first and last posts */
    sw->c0 = 1.0 - 0.5 * S;
    sw->cx1 = (double)np_x + 0.5 * S;
    sw->cy1 = (double)np_y + 0.5 * S;
    sw->bw = bw;
    sw->bh = bh;
    sw->z = z;
    sw->lit = lit;
    for (int i = 0; i < 3; i++)
        sw->sun[i] = (float)s->sun_dir[i];
    sw->levels = maxpyr_alloc_f32(a, np_x + 1, np_y + 1, RENDER_SWEEP_LEVELS, 0, 0, sw->w, sw->h,
                                  sw->mx);
    if (!sw->levels)
        goto nomem;
    *scratch_out = arena_get_mark(a);
    if (!hf && !tile && s->count <= RECT_COVER_MAX) {
        /* a streamed build: the posts come by instance, so the columns'
         * instances are only checked for holes and read on the boundary:
         * from the instances' rectangles (the same answers) */
        float thr = thr_in;
        st = rect_cover(a, s, &g, sw, e);
        if (st == VF_ERR_NOMEM)
            goto nomem;
        if (st != VF_OK) {
            arena_rewind(a, mk);
            return st;
        }
        sw->thr = thr;
        *cover_out = NULL;
        *out = sw;
        return VF_OK;
    }
    int32_t *cover = arena_push_array(a, (size_t)g.nx * (size_t)g.ny, sizeof(int32_t), 64);
    if (!cover)
        goto nomem;
    for (size_t c = 0; c < (size_t)g.nx * (size_t)g.ny; c++)
        cover[c] = -1;
    float thr = thr_in;
    for (int k = 0; k < s->count; k++) {
        const scene_inst *si = &s->inst[k];
        const surface_map_inst *hi = hf ? &hf->inst[k] : NULL;
        if (hi && (hi->si != si || !hi->zs || hi->nx != si->vol->nx || hi->ny != si->vol->ny)) {
            arena_rewind(a, mk);
            return err_set(e, VF_ERR_INVALID, "sweep: no surface map for instance '%s'",
                           si->name);
        }
        if (thr < 0.0f && hi)
            thr = hi->thr;
        int i0 = (int)lattice_index(si->translate[0], g.gx0, g.sx);
        int j0 = (int)lattice_index(si->translate[1], g.gy0, g.sy);
        for (int lj = 0; lj < si->vol->ny; lj++)
            for (int li = 0; li < si->vol->nx; li++)
                cover[(size_t)(j0 + lj) * (size_t)g.nx + (size_t)(i0 + li)] = k;
    }
    for (int j = 0; j < g.ny; j++)
        for (int i = 0; i < g.nx; i++)
            if (cover[(size_t)j * (size_t)g.nx + (size_t)i] < 0) {
                arena_rewind(a, mk);
                return err_set(e, VF_ERR_UNSUPPORTED,
                               "sweep: the terrain tiles leave a hole at column (%d, %d)", i, j);
            }
    sw->thr = thr;
    /* side faces: the instance of each boundary column */
    for (int fc = 0; fc < 4 && side; fc++) {
        int n = fc == SWEEP_FACE_S || fc == SWEEP_FACE_N ? g.nx : g.ny;
        for (int c = 0; c < n; c++) {
            int ci = fc == SWEEP_FACE_S || fc == SWEEP_FACE_N ? c : (fc == SWEEP_FACE_W ? 0 : g.nx - 1);
            int cj = fc == SWEEP_FACE_W || fc == SWEEP_FACE_E ? c : (fc == SWEEP_FACE_S ? 0 : g.ny - 1);
            sw->face_inst[fc][c] = cover[(size_t)cj * (size_t)g.nx + (size_t)ci];
        }
    }
    *cover_out = cover;
    *out = sw;
    return VF_OK;
nomem:
    arena_rewind(a, mk);
    return err_set(e, VF_ERR_NOMEM, "sweep: grid: %s", a->error);
}

typedef struct mip_job {
    render_sweep *sw;
    int l;
} mip_job;

#define MIP_ROWS 32 /* max-mip rows a job */

/* Rows [MIP_ROWS job, ...) of level l of the max-mip: level 0 the maximum
 * of each bilinear patch's four posts, level l > 0 of level l - 1's 2 x 2. */
static void mip_rows(void *ctx, uint32_t job, uint32_t worker)
{
    (void)worker;
    const mip_job *mj = ctx;
    render_sweep *sw = mj->sw;
    int l = mj->l, y0 = (int)job * MIP_ROWS, y1 = y0 + MIP_ROWS < sw->h[l] ? y0 + MIP_ROWS : sw->h[l];
    if (l > 0) {
        maxpyr_reduce_f32(sw->mx[l - 1], sw->w[l - 1], sw->h[l - 1], sw->mx[l], y0, y1);
        return;
    }
    int np_x = sw->nx, bw = sw->bw;
    float *m0 = sw->mx[0];
    for (int J = y0; J < y1; J++) {
        const float *r0 = sw->z + (size_t)J * (size_t)bw, *r1 = r0 + bw;
        for (int I = 0; I <= np_x; I++) {
            float m = r0[I];
            m = r0[I + 1] > m ? r0[I + 1] : m;
            m = r1[I] > m ? r1[I] : m;
            m = r1[I + 1] > m ? r1[I + 1] : m;
            m0[(size_t)J * (size_t)(np_x + 1) + (size_t)I] = m;
        }
    }
}

void render_sweep_maxmip(render_sweep *sw, pool *p)
{
    for (int l = 0; l < sw->levels; l++) {
        mip_job j = {sw, l};
        uint32_t jobs = (uint32_t)((sw->h[l] + MIP_ROWS - 1) / MIP_ROWS);
        pool_run(jobs > 1 ? p : NULL, mip_rows, &j, jobs); /* one job: no hand-off */
    }
    sw->zmax = sw->mx[sw->levels - 1][0];
}

/* After the posts: the border copies, the max-mip and the sky table. */
static void finish(render_sweep *sw, pool *p)
{
    SWEEP_BORDER(sw->z, sw->bw, sw->bh);
    SWEEP_BORDER(sw->lit, sw->bw, sw->bh);
    render_sweep_maxmip(sw, p);
    for (int i = 0; i <= RENDER_SWEEP_SKY_LUT; i++) {
        float k = (float)i / (float)RENDER_SWEEP_SKY_LUT;
        const float d[3] = {0.0f, 0.0f, k * k};
        float c[3];
        render_sky(d, c);
        sw->sky[i] = shade_pack_rgb(c);
    }
}

static vf_status build(arena *a, const scene *s, const surface_map *hf, pool *p, int tile,
                       int sub, render_sweep **out, vf_err *e)
{
    *out = NULL;
    grid_geom g;
    render_sweep *sw;
    int32_t *cover;
    arena_mark scratch, mk0 = arena_get_mark(a);
    vf_status st = layout(a, s, hf, tile, sub, &g, &sw, &cover, &scratch, e);
    if (st != VF_OK)
        return st;
    side_build sb = {sw, s, hf, &g, cover, NULL, 0, 0, g.nx, 0};
    if (sw->side) /* a tile's grid has no bottom or side faces */
        pool_run(p, side_row, &sb, (uint32_t)g.ny);
    post_build pb = {sw, s, &g, cover, NULL, 0, sw->nx, 0, NULL};
    pool_run(p, post_row, &pb, (uint32_t)sw->ny);
    arena_rewind(a, scratch);
    finish(sw, p);
    if (!tile && (st = sweep_lod_build(a, sw, p, e)) != VF_OK) { /* the prefiltered levels */
        arena_rewind(a, mk0);
        return st;
    }
    *out = sw;
    return VF_OK;
}

vf_status render_sweep_tile_begin(arena *a, const scene_inst *si, const surface_map_inst *hi,
                                  const double sun_dir[3], render_sweep_tile_build *b,
                                  vf_err *e)
{
    memset(b, 0, sizeof *b);
    if (!si || !hi || hi->si != si)
        return err_set(e, VF_ERR_INVALID, "sweep tile: no surface map for the instance");
    /* a one-instance scene and map set on the stack, for the layout only */
    scene ts;
    memset(&ts, 0, sizeof ts);
    ts.inst = (scene_inst *)si;
    ts.count = ts.cap = 1;
    memcpy(ts.sun_dir, sun_dir, sizeof ts.sun_dir);
    surface_map th = {.s = &ts, .count = 1, .inst = (surface_map_inst *)hi};
    render_sweep *sw;
    int32_t *cover;
    arena_mark scratch;
    vf_status st = layout(a, &ts, &th, 1, RENDER_SWEEP_TILE_SUB, &b->g, &sw, &cover, &scratch, e);
    if (st != VF_OK)
        return st;
    arena_rewind(a, scratch); /* one instance covers every column */
    sw->s = NULL; /* the stack scene is gone: tiles are drawn through sets */
    sw->count = 0;
    b->sw = sw;
    b->si = si;
    return VF_OK;
}

int render_sweep_tile_rows(render_sweep_tile_build *b, int rows)
{
    if (!b->sw)
        return 0;
    post_build pb = {b->sw, NULL, &b->g, NULL, b->si, 0, b->sw->nx, 0, NULL};
    for (; rows > 0 && b->row < b->sw->ny; rows--, b->row++)
        post_row(&pb, (uint32_t)b->row, 0);
    return b->sw->ny - b->row;
}

render_sweep *render_sweep_tile_end(render_sweep_tile_build *b)
{
    render_sweep *sw = b->sw;
    if (!sw || b->row < sw->ny)
        return NULL;
    finish(sw, NULL);
    b->sw = NULL;
    return sw;
}

vf_status render_sweep_stream_begin(arena *a, const scene *s, float thr, int sub,
                                    render_sweep_stream *b, vf_err *e)
{
    memset(b, 0, sizeof *b);
    if (sub < 1 || sub > RENDER_SWEEP_MAX_SUB)
        return err_set(e, VF_ERR_INVALID, "sweep: %d posts a column (1..%d)", sub,
                       RENDER_SWEEP_MAX_SUB);
    render_sweep *sw;
    int32_t *cover;
    arena_mark scratch;
    vf_status st = layout_thr(a, s, NULL, thr, 0, sub, &b->g, &sw, &cover, &scratch, e);
    if (st != VF_OK)
        return st;
    arena_rewind(a, scratch); /* the face instances are set; the posts go by instance */
    b->sw = sw;
    b->s = s;
    b->a = a;
    return VF_OK;
}

/* First post index in [0, n) whose column (post p: column
 * clamp((2p + S) / 2S, 0, cols - 1), as post_row) is at least c. */
static int first_post(int n, int S, int cols, int c)
{
    int p = 0;
    while (p < n && clampi((2 * p + S) / (2 * S), 0, cols - 1) < c)
        p++;
    return p;
}

vf_status render_sweep_stream_inst(render_sweep_stream *b, int k, pool *p, vf_err *e)
{
    if (!b->sw || k < 0 || k >= b->s->count)
        return err_set(e, VF_ERR_INVALID, "sweep: no streamed build or no instance %d", k);
    const scene_inst *si = &b->s->inst[k];
    render_sweep *sw = b->sw;
    const grid_geom *g = &b->g;
    const volume *v = si->vol;
    if (!v || !v->top)
        return err_set(e, VF_ERR_INVALID, "sweep: no voxels for instance '%s'", si->name);
    /* scratch above the grid's arena (rewound after the posts): per column
     * kthr (iso_at) and, from it, the surface map's column heights z_s
     * (surface_map's fill: its scan stops at kthr) for the bottom faces */
    arena *a = b->a;
    arena_mark mk = arena_get_mark(a);
    size_t nc = (size_t)v->nx * (size_t)v->ny;
    int32_t *kthr = arena_push_array(a, nc, sizeof(int32_t), 64);
    float *zs = kthr ? arena_push_array(a, nc, sizeof(float), 64) : NULL;
    if (!zs) {
        arena_rewind(a, mk);
        return err_set(e, VF_ERR_NOMEM, "sweep: instance '%s': %s", si->name, a->error);
    }
    kthr_build kb = {v, sw->thr, kthr, zs};
    pool_run(p, kthr_row, &kb, (uint32_t)v->ny);
    surface_map_inst hi = {.si = si, .nx = v->nx, .ny = v->ny, .thr = sw->thr, .zs = zs};
    int i0 = (int)lattice_index(si->translate[0], g->gx0, g->sx);
    int j0 = (int)lattice_index(si->translate[1], g->gy0, g->sy);
    int i1 = i0 + v->nx, j1 = j0 + v->ny;
    side_build sb = {sw, b->s, NULL, g, NULL, &hi, k, i0, i1, j0};
    pool_run(p, side_row, &sb, (uint32_t)(j1 - j0));
    const int S = sw->sub;
    int p0 = first_post(sw->nx, S, g->nx, i0), p1 = first_post(sw->nx, S, g->nx, i1);
    int q0 = first_post(sw->ny, S, g->ny, j0), q1 = first_post(sw->ny, S, g->ny, j1);
    post_build pb = {sw, NULL, g, NULL, si, p0, p1, q0, kthr};
    pool_run(p, post_row, &pb, (uint32_t)(q1 - q0));
    arena_rewind(a, mk);
    b->filled++;
    return VF_OK;
}

vf_status render_sweep_stream_end(render_sweep_stream *b, pool *p, render_sweep **out, vf_err *e)
{
    *out = NULL;
    render_sweep *sw = b->sw;
    if (!sw || b->filled != b->s->count)
        return err_set(e, VF_ERR_INVALID, "sweep: %d of %d instances filled", b->filled,
                       b->s ? b->s->count : 0);
    finish(sw, p);
    vf_status st = sweep_lod_build(b->a, sw, p, e); /* the prefiltered levels, as build() */
    if (st != VF_OK)
        return st;
    b->sw = NULL;
    *out = sw;
    return VF_OK;
}

int render_sweep_matches(const render_sweep *sw, const scene *s, float thr)
{
    if (!sw || sw->s != s || sw->count != s->count || sw->thr != thr)
        return 0;
    for (int i = 0; i < 3; i++)
        if (sw->sun[i] != (float)s->sun_dir[i])
            return 0;
    return 1;
}
