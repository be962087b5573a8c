/* media_occ — a medium's empty-space grid: its occupied extent and a coarse
 * grid of bricks (MEDIA_OCC_B voxels a side) holding the largest density a
 * trilinear sample inside the brick can read, so the media march
 * (render_composite_media) starts and stops at the occupied extent and
 * jumps the bricks that read zero.
 *
 * Exactness: a trilinear sample at p (voxel units) reads the voxels
 * floor(p - 0.5) and floor(p - 0.5) + 1 on each axis. A brick's value is the
 * maximum over its voxels and two more on every side, so every sample up to
 * 1.5 voxels outside the brick is covered: a march that skips the samples
 * before the brick's exit (computed in float, errors far below a voxel)
 * skips only samples of density 0, and the image is the same as without
 * the grid. The extent is the box of nonzero voxels widened the same way.
 * The march uses the bricks only at spacings of a quarter brick or finer
 * (render_cast.c): coarser, a brick holds too few samples for its test to
 * pay. Built once per volume (or per sequence frame, by whoever loads it),
 * from an arena; never per frame. */
#ifndef VF_MEDIA_OCC_H
#define VF_MEDIA_OCC_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "volume.h"

#define MEDIA_OCC_LOG2 3
#define MEDIA_OCC_B (1 << MEDIA_OCC_LOG2)

typedef struct media_occ {
    int nx, ny, nz;     /* the volume's voxels */
    int bw, bh, bd;     /* bricks along x, y, z */
    float lo[3], hi[3]; /* occupied extent (voxel units); lo > hi when all empty */
    uint8_t *bmax;      /* bw x bh x bd, index (bj * bw + bi) * bd + bk */
    uint64_t empty;     /* bricks whose value is 0 (statistics) */
    uint8_t *zmax, *xmax; /* the build's scratch (nx x ny x bd, ny x bw x bd) */
} media_occ;

/* Arena bytes media_occ_create takes for an nx x ny x nz volume. */
size_t media_occ_bytes(int nx, int ny, int nz);

/* Carves the grid for volumes of nx x ny x nz voxels (contents undefined
 * until media_occ_build). */
vf_status media_occ_create(arena *a, int nx, int ny, int nz, media_occ *o, vf_err *e);

/* Fills o from v's densities (v's size must be o's). */
void media_occ_build(media_occ *o, const volume *v);

/* The value of brick (bi, bj, bk), the index clamped to the grid. */
static inline uint8_t media_occ_at(const media_occ *o, int bi, int bj, int bk)
{
    bi = bi < 0 ? 0 : (bi >= o->bw ? o->bw - 1 : bi);
    bj = bj < 0 ? 0 : (bj >= o->bh ? o->bh - 1 : bj);
    bk = bk < 0 ? 0 : (bk >= o->bd ? o->bd - 1 : bk);
    return o->bmax[((size_t)bj * (size_t)o->bw + (size_t)bi) * (size_t)o->bd + (size_t)bk];
}

#endif
