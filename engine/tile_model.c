/* tile_model — window, crop and model one tile (tile_model.h).
 *
 * Invariants: a tile's model depends only on the pack header and the
 * record (not on the caller, its threads or its arenas), so the pack
 * writer's measurement (out NULL) and the loaders' slots agree; the crop
 * copies voxel values unchanged, so the tile holds the window's voxels
 * for its own columns; z origins come from the global voxel index (the
 * window's k = 0 plus its z0), as the sliced loads place them. Memory:
 * scratch is rewound before returning; the volume and its instance are
 * carved from `out` (or only measured). Any thread; no shared state. */
#include "tile_model.h"

#include <math.h>
#include <string.h>

size_t stream_model_scratch_bytes(const pack_info *pi)
{
    return (size_t)pi->max_scratch_bytes + 4096;
}

/* Crops the columns [ci, ci + nx) x [cj, cj + ny) of a thin-sheet volume
 * (the voxelized window, whose k = 0 is global voxel z0 of height dz) into a
 * new thin-sheet volume in `out`, with its own z range (the lowest stored
 * voxel of the kept columns). Values are copied unchanged, so the crop holds
 * exactly the window's voxels there. */
static vf_status crop_sheet(const volume *w, int z0, double dz, int ci, int cj, int nx, int ny,
                            int values, arena *out, volume *v, vf_err *e)
{
    int zlo = 1 << 30, zhi = -(1 << 30);
    size_t stored = 0;
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
            size_t c = (size_t)(cj + j) * (size_t)w->nx + (size_t)(ci + i);
            int lo = w->col_lo[c], n = w->col_n[c];
            zlo = lo < zlo ? lo : zlo;
            zhi = lo + n > zhi ? lo + n : zhi;
            stored += (size_t)n;
        }
    if (zhi <= zlo) { /* nothing stored (cannot happen for vtm's sheets): keep one voxel */
        zlo = 0;
        zhi = 1;
    }
    vf_status s = volume_create_sparse(out, nx, ny, zhi - zlo, stored, v, e);
    if (s != VF_OK)
        return s;
    size_t off = 0;
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
            size_t c = (size_t)(cj + j) * (size_t)w->nx + (size_t)(ci + i);
            size_t d = (size_t)j * (size_t)nx + (size_t)i;
            int n = w->col_n[c];
            v->col_off[d] = (uint32_t)off;
            v->col_lo[d] = (uint16_t)(w->col_lo[c] - zlo);
            v->col_n[d] = (uint16_t)n;
            if (values) { /* else (a layout) vox stays unwritten, top zero */
                memcpy(v->vox + off, w->vox + w->col_off[c], (size_t)n * sizeof(uint32_t));
                v->top[d] = (uint16_t)(w->top[c] ? w->top[c] - zlo : 0);
            }
            off += (size_t)n;
        }
    if (values)
        volume_build_pyramid(v);
    v->origin[0] = w->origin[0] + ci * (double)w->spacing[0];
    v->origin[1] = w->origin[1] + cj * (double)w->spacing[1];
    /* from the global voxel index (w's k = 0 is z0), as the sliced loads do */
    v->origin[2] = (double)(z0 + zlo) * dz;
    memcpy(v->spacing, w->spacing, sizeof v->spacing);
    return VF_OK;
}

void tile_window_of(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                    tile_window *w)
{
    int64_t T = pi->tile, A = pi->apron, S = pi->side;
    pack_tile_extent(pi, level, tx, ty, &w->nx, &w->ny);
    w->x0 = tx * T - A;
    w->y0 = ty * T - A;
    w->wx0 = w->x0 < 0 ? 0 : w->x0;
    w->wy0 = w->y0 < 0 ? 0 : w->y0;
    int64_t wx1 = w->x0 + S < (int64_t)pi->lw[level] ? w->x0 + S : (int64_t)pi->lw[level];
    int64_t wy1 = w->y0 + S < (int64_t)pi->lh[level] ? w->y0 + S : (int64_t)pi->lh[level];
    w->ww = (int)(wx1 - w->wx0);
    w->wh = (int)(wy1 - w->wy0);
}

/* Copies the window's posts out of the record (h, rgb: side^2, row 0 north)
 * into eh (ww x wh heights) and ec (RGB as floats), row 0 north, and
 * describes them as rasters. */
void tile_window_fill(const pack_info *pi, const tile_window *w, const float *h,
                      const uint8_t *rgb, float *eh, float *ec, raster *er, raster *cr)
{
    int64_t S = pi->side, wy1 = w->wy0 + w->wh;
    int ww = w->ww, wh = w->wh;
    /* window row r (0 = north) is row-from-south wy1 - 1 - r = record row S-1-(js - y0) */
    for (int r = 0; r < wh; r++) {
        int64_t js = wy1 - 1 - r;
        size_t src = (size_t)(S - 1 - (js - w->y0)) * (size_t)S + (size_t)(w->wx0 - w->x0);
        for (int c = 0; c < ww; c++) {
            size_t o = (size_t)r * (size_t)ww + (size_t)c;
            eh[o] = h[src + (size_t)c];
            for (int k = 0; k < 3; k++)
                ec[o * 3 + (size_t)k] = rgb[(src + (size_t)c) * 3 + (size_t)k];
        }
    }
    *er = (raster){.width = ww, .height = wh, .channels = 1, .type = VF_TYPE_F32, .data = eh};
    *cr = (raster){.width = ww, .height = wh, .channels = 3, .type = VF_TYPE_U8, .data = ec};
    size_t np = (size_t)ww * (size_t)wh;
    for (size_t i = 0; i < np; i++)
        er->voids += isnan(eh[i]) ? 1 : 0;
}

/* The window: the record's posts that lie inside the level grid (the tile
 * and the apron that exists). vtm voxelizes it as one tile; its posts
 * outside the window would be clamped, but the apron is wide enough that
 * no voxel of the tile's own columns depends on them, so the crop equals
 * the untiled level's voxels there (tests/test_stream.c checks it). */
vf_status stream_model_tile(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                            const float *h, const uint8_t *rgb, arena *scratch, arena *out,
                            volume *vol, scene_inst *inst, size_t *bytes, size_t *scratch_need,
                            vf_err *e)
{
    tile_window wd;
    tile_window_of(pi, level, tx, ty, &wd);
    int nx = wd.nx, ny = wd.ny, ww = wd.ww, wh = wd.wh;
    int64_t wx0 = wd.wx0, wy0 = wd.wy0, T = pi->tile;
    arena_mark sm = arena_get_mark(scratch);
    size_t np = (size_t)ww * (size_t)wh;
    float *eh = arena_push_array(scratch, np, sizeof(float), 64);
    float *ec = arena_push_array(scratch, np * 3, sizeof(float), 64);
    if (!eh || !ec) {
        arena_rewind(scratch, sm);
        return err_set(e, VF_ERR_NOMEM, "tile scratch: %s", scratch->error);
    }
    raster er, cr;
    tile_window_fill(pi, &wd, h, rgb, eh, ec, &er, &cr);
    double f = ldexp(1.0, (int)level);
    vtm_params prm;
    stream_tile_params(pi, level, &prm);
    vtm_plan plan;
    vtm_tile t;
    vf_status s = vtm_plan_init(&plan, &er, &cr, &prm, e);
    if (s == VF_OK)
        s = vtm_tile_measure(&plan, 0, 0, scratch, NULL, &t, e);
    if (s != VF_OK) {
        arena_rewind(scratch, sm);
        return s;
    }
    /* measuring (out NULL): the arena bytes depend on the column layout
     * only, so the voxel values, the pyramids and the surface map are not
     * computed (top stays 0: the scene's accel is all zero) */
    int values = out != NULL;
    volume wv;
    s = values ? vtm_voxelize_tile(&plan, &t, scratch, NULL, &wv, e)
               : vtm_layout_tile(&plan, &t, scratch, NULL, &wv, e);
    if (s != VF_OK) {
        arena_rewind(scratch, sm);
        return s;
    }
    if (scratch_need) {
        size_t mb = vtm_measure_bytes(&plan, NULL);
        *scratch_need = (scratch->used - sm) + (t.scratch_bytes > mb ? t.scratch_bytes : mb) + 256;
    }
    arena *dst = out ? out : scratch;
    size_t base = dst->used;
    size_t high0 = dst->high;
    dst->high = dst->used; /* measure this tile's own peak */
    volume v;
    s = crop_sheet(&wv, t.z0, plan.dz, (int)(tx * T - wx0), (int)(ty * T - wy0), nx, ny, values,
                   dst, &v, e);
    if (s == VF_OK) {
        v.origin[0] += (double)wx0 * pi->spacing_x * f;
        v.origin[1] += (double)wy0 * pi->spacing_y * f;
        *vol = v;
        scene tmp;
        s = scene_init(&tmp, dst, 1, e);
        if (s == VF_OK) {
            /* Splatted sheets: the surface pyramid skips the low-density fuzz
             * above the surface (3-4x fewer steps; images identical). */
            scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = vol, .surface_accel = 1};
            s = scene_add(&tmp, &d, e);
        }
        if (s == VF_OK && inst)
            *inst = tmp.inst[0];
    }
    if (bytes)
        *bytes = dst->high - base;
    if (dst->high < high0)
        dst->high = high0;
    if (!out)
        arena_rewind(scratch, sm);
    return s;
}

double stream_level_dz(const pack_info *pi, unsigned level)
{
    return ldexp(pi->dz, (int)level);
}

void stream_tile_params(const pack_info *pi, unsigned level, vtm_params *prm)
{
    double f = ldexp(1.0, (int)level);
    memset(prm, 0, sizeof *prm);
    prm->tiles_x = prm->tiles_y = 1;
    prm->thin = 1;
    /* isotropic levels: level l's voxels are 2^l level-0 voxels in every
     * axis, so a column spans as many voxels at every level as the slope in
     * posts asks for, and a tile's bytes are bounded by its posts (a coarse
     * tile of steep terrain is no taller in voxels than a fine one) */
    prm->zscale = stream_level_dz(pi, level);
    prm->splat_sigma = pi->splat_sigma;
    prm->spacing_x = pi->spacing_x * f;
    prm->spacing_y = pi->spacing_y * f;
}
