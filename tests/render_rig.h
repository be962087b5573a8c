/* render_rig — terrain fixtures shared by the render suites (test_render,
 * test_render_hf, test_render_sweep): a smooth bumpy heightfield cut into
 * dense hard-filled tiles. Header-only (static inline), so each suite takes
 * what it uses. */
#ifndef VF_TEST_RENDER_RIG_H
#define VF_TEST_RENDER_RIG_H

#include <check.h>
#include <math.h>
#include <stdint.h>

#include "arena.h"
#include "volume.h"

static inline uint8_t rig_clamp_u8(double v)
{
    return v <= 0 ? 0 : (v >= 255 ? 255 : (uint8_t)lrint(v));
}

/* Height (voxels) of the bumpy terrain at column-centre (x, y), in columns. */
static inline double rig_bump(double x, double y)
{
    return 12 + 6 * sin(x * 0.09) * cos(y * 0.07) + 3 * sin((x + y) * 0.21);
}

/* Tile (tx, ty) of the bumpy terrain: side x side x 32 voxels from a, 4 m
 * columns, 2 m voxels, each voxel the fraction of it below the surface,
 * origin at the tile's place, pyramid built. */
static inline void rig_bump_tile(arena *a, volume *v, int tx, int ty, int side)
{
    const int nz = 32;
    vf_err e;
    ck_assert_int_eq(volume_create_dense(a, side, side, nz, v, &e), VF_OK);
    for (int j = 0; j < side; j++)
        for (int i = 0; i < side; i++) {
            double gx = tx * side + i + 0.5, gy = ty * side + j + 0.5;
            double hgt = rig_bump(gx, gy);
            for (int k = 0; k < nz; k++) {
                double f = hgt - k; /* fraction of voxel k below the surface */
                f = f < 0 ? 0 : (f > 1 ? 1 : f);
                v->vox[((size_t)j * side + i) * nz + k] =
                    vox_pack(90 + (unsigned)(gx) % 60, 140, 70, rig_clamp_u8(f * 255));
            }
        }
    v->origin[0] = tx * side * 4.0;
    v->origin[1] = ty * side * 4.0;
    v->origin[2] = 0;
    v->spacing[0] = v->spacing[1] = 4;
    v->spacing[2] = 2;
    volume_build_accel(v);
}

#endif
