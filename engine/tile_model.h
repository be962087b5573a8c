/* tile_model — one streamed tile's volume from its pack record: the
 * record's window (the tile and the apron that exists inside the level
 * grid), voxelized by vtm as one thin-sheet tile, and the tile's own
 * columns cropped out of it. The loaders (stream_load.c, in bounded
 * chunks) and the pack writer (tools/packer.c, which measures every tile
 * to record max_volume_bytes) model tiles with the same parameters, so a
 * ring slot sized from the pack header always holds its tile.
 *
 * The apron is wide enough that no voxel of the tile's own columns depends
 * on posts outside the window, so a modelled tile holds exactly the voxels
 * the untiled level has there (tests/test_stream.c). */
#ifndef VF_TILE_MODEL_H
#define VF_TILE_MODEL_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "pack.h"
#include "raster.h"
#include "scene.h"
#include "volume.h"
#include "vtm.h"

/* A record's window: its posts inside the level grid (the tile and the
 * apron that exists), columns from the west, rows from the south. */
typedef struct tile_window {
    int64_t x0, y0;   /* the record's SW post */
    int64_t wx0, wy0; /* the window's SW post */
    int ww, wh;       /* window posts */
    int nx, ny;       /* the tile's own posts */
} tile_window;

/* The window of tile (level, tx, ty) of pack pi. */
void tile_window_of(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                    tile_window *w);

/* Copies the window's posts out of the record (h, rgb: side^2, row 0 north)
 * into eh (ww x wh heights) and ec (RGB as floats), row 0 north, and
 * describes them as rasters (er, cr point at eh, ec). */
void tile_window_fill(const pack_info *pi, const tile_window *w, const float *h,
                      const uint8_t *rgb, float *eh, float *ec, raster *er, raster *cr);

/* Decode + voxelize one tile's record (side*side posts, as pack_decode_tile
 * returns them) into `out` (a slot-sized arena), using `scratch`
 * temporarily: the record's window is voxelized and the tile's own columns
 * are cropped out, so its voxels equal the untiled level's. With out
 * NULL it only measures: *bytes gets the arena bytes the tile needs and
 * *scratch_need the scratch it used. The pack writer uses this to record
 * max_volume_bytes. vol/inst receive the volume and its scene instance. */
vf_status stream_model_tile(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                            const float *h, const uint8_t *rgb, arena *scratch, arena *out,
                            volume *vol, scene_inst *inst, size_t *bytes, size_t *scratch_need,
                            vf_err *e);

/* Metres per voxel vertically at `level`: the pack's (level 0) dz * 2^level,
 * as the level's post spacing is spacing * 2^level (isotropic levels). */
double stream_level_dz(const pack_info *pi, unsigned level);

/* The vtm parameters a streamed tile of `level` is modelled with (thin
 * sheet, the pack's splat sigma, the level's spacing and vertical size
 * stream_level_dz; one tile). The
 * untiled level voxelized with these gives the same voxels (tests). */
void stream_tile_params(const pack_info *pi, unsigned level, vtm_params *prm);

/* Scratch bytes stream_model_tile needs for this pack's tiles. */
size_t stream_model_scratch_bytes(const pack_info *pi);

#endif
