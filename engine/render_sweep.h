/* render_sweep — the terrain line sweep of the VTR renderer
 * (render_opts.sweep): vertical ray coherence in image space.
 *
 * Every vertical plane through the eye projects to an image line through
 * the vanishing point V of the world vertical (the nadir or the zenith on
 * the image plane, possibly far outside the frame, Lee and Shin 1997). The
 * rays of one such line cross the same ground cells, and their hit
 * distances grow with their elevation, so one front-to-back walk along the
 * plane's ground line resolves all of them (the rays are ordered, each hit
 * is the first root of ray minus terrain in the cell where it occurs).
 * That is the voxel-space column renderer's y-buffer, done with true
 * perspective, pitch and roll and an exact hit on the bilinear surface.
 *
 * The frame is cut into up to four regions by the two diagonals through V;
 * in a region the lines run from V towards its far edge, at most `spacing`
 * pixels apart on every pixel row (column) of the region, and are sampled
 * where they cross the pixel rows. A pixel is then linearly interpolated
 * between the two lines on either side of it in its row: that resampling
 * (at most half a line spacing) is the only approximation beyond the
 * surface and shading maps below, and it is measured (docs/rendering.md).
 *
 * The grid the frame walks (render_sweep: per post the volume path's
 * iso-surface height and lit colour, a max-mip of the bilinear patches
 * between posts) is built once per scene or per streamed tile by
 * terrain_map.c (terrain_map.h, included here). A hit is the exact first
 * root on those patches; its colour the bilinear blend of the cell's four
 * lit colours, then fog.
 *
 * Knobs (render_opts): sweep_spacing widens the lines; sweep_tol walks
 * every 4th line first, then the lines halfway between, where a row whose
 * two neighbours agree within the tolerance takes their mean instead of a
 * walk (a skipped ray leaves the walk where it is: later rays hit no
 * nearer); sweep_recast walks a pixel's own ray where its two lines hit at
 * different depths (silhouettes) instead of blending them.
 *
 * The image is bit-identical for any thread count: lines and rows are pool
 * jobs that read the shared maps and write only their own samples/pixels.
 * Nothing is allocated per frame (the sample buffer is the render_ctx's,
 * render_desc.sweep). */
#ifndef VF_RENDER_SWEEP_H
#define VF_RENDER_SWEEP_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "pool.h"
#include "render_surface.h"
#include "scene.h"
#include "terrain_map.h"

/* Entries per worker of the row resample's rows in line order (4 rows: the
 * row jobs take 4 at a time; a render_ctx with render_desc.sweep holds
 * workers x this many uint32). */
size_t render_sweep_line_row(int max_w, int max_h);

/* Sample-buffer bytes a render_ctx needs for frames up to max_w x max_h
 * at line spacing 1 pixel (render_desc.sweep). */
size_t render_sweep_buffer_bytes(int max_w, int max_h);

#endif
