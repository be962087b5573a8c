/* volume — a voxel tile: colour + density, and its acceleration structure.
 *
 * This is the contract between modeling (vtm: fills volumes) and rendering
 * (vtr: ray casts them). A voxel is RGBA8 packed in a uint32_t
 * (r | g << 8 | b << 16 | a << 24); alpha is density (0 empty, 255 solid).
 *
 * Placement: voxel (i, j, k) of a volume covers the world box
 *   origin + [i, i+1) * spacing[0]  x  origin + [j, j+1) * spacing[1]
 *   x origin + [k, k+1) * spacing[2]
 * (cell-centred samples: the value sits at the centre of that box). World
 * units are metres, X east, Y north, Z up. origin is double so tiles far from
 * the world origin stay exact; renderers subtract the eye position first.
 *
 * Layout: column-contiguous, because terrain is a stack of columns and both
 * the voxelizer and the ray caster walk columns: voxel (i, j, k) of a dense
 * volume is vox[((size_t)j * nx + i) * nz + k].
 *
 * Thin sheet (sparse): only voxels of each column in [col_lo, col_lo + col_n)
 * are stored, at vox[col_off[c] + (k - col_lo[c])], c = j * nx + i. Below
 * col_lo the column is solid with the colour of its lowest stored voxel
 * (renderers never see it: it is hidden by the sheet); above is empty.
 *
 * Acceleration: top[c] is 1 + the highest k with density > 0 in column c
 * (0 when the column is empty). maxmip[l] is a pyramid of top: level 0 is top
 * itself, level l has mip_w[l] x mip_h[l] = ceil(nx / 2^l) x ceil(ny / 2^l)
 * entries, each the max of the 2x2 block below it. A ray that stays above
 * maxmip[l] * spacing[2] over a block's footprint cannot hit anything in it.
 *
 * All memory comes from the arena passed to volume_create. */
#ifndef VF_VOLUME_H
#define VF_VOLUME_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"

#define VOLUME_MAX_LEVELS 16
#define VOLUME_MAX_SIDE 32768 /* nx, ny limit: the pyramid then has <= 16 levels */

/* The voxel height for terrain posts sx x sy metres apart: the finer
 * spacing, but at least 1/VOLUME_DZ_ASPECT of the coarser. Very anisotropic
 * posts (a geographic grid near a pole: 0.8 x 93 m at 89.5 degrees) would
 * otherwise get columns a hundred times more voxels tall than their
 * footprint needs. Posts closer to square than 8:1 (every latitude below
 * ~82 degrees for square arc-second cells) keep the finer spacing. */
#define VOLUME_DZ_ASPECT 8.0
static inline double volume_terrain_dz(double sx, double sy)
{
    double lo = sx < sy ? sx : sy, hi = sx < sy ? sy : sx;
    return lo > hi / VOLUME_DZ_ASPECT ? lo : hi / VOLUME_DZ_ASPECT;
}

typedef struct volume {
    int nx, ny, nz;
    double origin[3];
    float spacing[3];
    int sparse;
    uint32_t *vox;
    uint32_t *col_off; /* sparse only: nx*ny offsets into vox */
    uint16_t *col_lo;  /* sparse only */
    uint16_t *col_n;   /* sparse only */
    uint16_t *top;     /* nx*ny */
    int levels;
    uint16_t *maxmip[VOLUME_MAX_LEVELS];
    int mip_w[VOLUME_MAX_LEVELS], mip_h[VOLUME_MAX_LEVELS];
} volume;

static inline uint32_t vox_pack(unsigned r, unsigned g, unsigned b, unsigned a)
{
    return (uint32_t)r | ((uint32_t)g << 8) | ((uint32_t)b << 16) | ((uint32_t)a << 24);
}
static inline unsigned vox_density(uint32_t v)
{
    return v >> 24;
}

/* Bytes a dense nx*ny*nz volume with its pyramid takes in an arena (for
 * budgeting before allocating). 0 if the size overflows. */
size_t volume_dense_bytes(int nx, int ny, int nz);

/* A dense, zeroed volume (all empty) with an unbuilt pyramid. Refuses sizes
 * that do not fit the arena with VF_ERR_NOMEM, and nonsense with
 * VF_ERR_RANGE (any dimension < 1, nz > 65535, nx or ny > VOLUME_MAX_SIDE).
 * spacing is set to 1,1,1 and origin to 0. */
vf_status volume_create_dense(arena *a, int nx, int ny, int nz, volume *out, vf_err *e);

/* Fills top[] from the voxels and builds maxmip[] (levels until 1x1). */
void volume_build_accel(volume *v);

/* --- additions (vtm) ---------------------------------------------------- */

/* As volume_create_dense, but vox[] is not zeroed: the caller writes every
 * voxel (the voxelizer does, so it skips a pass over memory). */
vf_status volume_create_dense_uninit(arena *a, int nx, int ny, int nz, volume *out, vf_err *e);

/* A sparse (thin-sheet) volume with room for `stored` voxels; col_off,
 * col_lo, col_n zeroed, vox[] as the arena held it (arena_push_keep: voxels
 * staged at the arena's top before the call are vox[]'s, as the stream's
 * loaders stage them). The caller fills the columns
 * (col_off[c] ascending, col_lo[c] + col_n[c] <= nz) and then calls
 * volume_build_accel. Errors as volume_create_dense. */
vf_status volume_create_sparse(arena *a, int nx, int ny, int nz, size_t stored, volume *out,
                               vf_err *e);

/* Arena bytes of volume_create_sparse and of top[] + pyramid alone; 0 on
 * overflow or a side outside 1..VOLUME_MAX_SIDE. */
size_t volume_sparse_bytes(int nx, int ny, size_t stored);
size_t volume_accel_bytes(int nx, int ny);

/* Rebuilds maxmip[1..] from top[] (when top[] was filled by the caller). */
void volume_build_pyramid(volume *v);

/* Rows [y0, y1) of pyramid level l (1 <= l < levels) from level l - 1: the
 * piece volume_build_pyramid does per level. Disjoint row ranges of one level
 * may be built concurrently (after level l - 1 is complete). */
void volume_build_pyramid_rows(volume *v, int l, int y0, int y1);

/* Voxels held in vox[]: nx*ny*nz dense, the sum of col_n sparse. */
size_t volume_stored_voxels(const volume *v);

/* Voxel (i, j, k) with bounds handled: outside the volume is 0 (empty),
 * except below k = 0 of a column, which is solid (the ground continues). */
uint32_t volume_get(const volume *v, int i, int j, int k);

/* Voxel k (k < nz; k < 0 is the solid ground below) of column c (in range):
 * what volume_get returns there, for callers that checked or clamped the
 * column themselves. A sparse column's hidden solid part below col_lo has
 * the colour of its lowest stored voxel, opaque. */
static inline uint32_t volume_column_voxel(const volume *v, size_t c, int k)
{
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

#endif
