/* resident — resident mode of a loaded pack (vf_pack_desc.resident,
 * docs/streaming.md): the finest level pinned for the engine's life, one
 * static scene of its tiles and their line-sweep grid, every frame swept.
 *
 * frame.c decides at load whether the pack is a candidate (surface maps on,
 * the finest level at most VF_RESIDENT_MAX_POSTS posts, its tiles fit the
 * ring besides the pinned top level); resident_setup then pins and builds,
 * and resident_calibrate times a few worst-case views so the first frame
 * starts at the ladder step predicted to fit (resident_step). The state
 * lives in frame.c's fly_state; these functions take its fields. Setup
 * time only: nothing here runs per frame but resident_step (arithmetic). */
#ifndef VF_RESIDENT_H
#define VF_RESIDENT_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "budget.h"
#include "pack.h"
#include "pool.h"
#include "render.h"
#include "render_sweep.h"
#include "scene.h"
#include "stream.h"

/* Arena bytes set aside (before the ring is sized) for resident mode
 * besides the renderer's sweep buffer: the sweep grid per level-0 post
 * (render_sweep.c: heights, lit colours, the max-mip and the build's
 * scratch on a lattice of RENDER_SWEEP_SUB^2 points a post, ~14 bytes a
 * point: 56 a post at SUB 2; 128 leaves room), and per tile its scene
 * instance, map view and pin. A grid that still does not fit is
 * VF_ERR_NOMEM at the build: the streamed path then runs. */
#define RESIDENT_BYTES_PER_POST 128
#define RESIDENT_BYTES_PER_TILE 1024

/* Pins the finest level of st (its scene into *rscene, its surface maps
 * into *rhf) and builds its sweep grid (*rsweep) from a, with the posts a
 * column render_sweep_sub_for gives frames of max_w x max_h. Returns 1 when
 * resident mode is on (why set to ""); on any refusal 0: a is rewound,
 * nothing stays pinned, *rscene and *rsweep are cleared and why (160
 * bytes) says why; the streamed path then renders the frames. */
int resident_setup(stream *st, arena *a, int max_w, int max_h, scene *rscene, surface_map **rhf,
                   render_sweep **rsweep, char why[160]);

/* The load-time calibration: the slowest of a few max_w x max_h views of
 * the resident scene (see resident.c), in ms, rendered into low (max_w x
 * max_h x 3 bytes) through rc on p at quality q's preset. */
double resident_calibrate(const pack_info *pi, vf_quality q, render_ctx *rc, pool *p,
                          const scene *rscene, const surface_map *rhf, const render_sweep *rsweep,
                          uint8_t *low, int max_w, int max_h);

/* The finest ladder step of b predicted to render a w x h frame in
 * CALIB_TARGET x budget_ms from the calibration calib_ms (of a max_w x
 * max_h frame); 0 without one. */
int resident_step(double calib_ms, const budget *b, int w, int h, int max_w, int max_h,
                  double budget_ms);

#endif
