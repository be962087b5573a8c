/* media — the engine's media volumes and instances (vfly.h, "media"): the
 * table behind vf_engine_media_* and the frame hook frame.c calls.
 * Internal to the engine. */
#ifndef VF_MEDIA_H
#define VF_MEDIA_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "vfly.h"

struct render_ctx;

/* vf_engine_load_pack: carves the renderer's media scratch for frames of
 * up to max_instances instances (a no-op without registered volumes). */
vf_status media_attach(vf_engine *e, arena *a, int max_instances, int max_w, int max_h,
                       vf_err *er);

/* The bytes media_attach will take (0 without registered volumes). */
size_t media_attach_bytes(const vf_engine *e, int max_instances, int max_w, int max_h);

/* Copies the engine's height fog (vf_engine_set_fog) into s. */
struct scene;
void media_scene_fog(const vf_engine *e, struct scene *s);

/* Live media instances. */
int media_live(const vf_engine *e);

/* After render_frame on rc: composites the live instances over its image,
 * samples media_step voxels apart, rays every res pixels
 * (render_media_run); *drawn = instances with pixels, *steps the pass's
 * steps. */
vf_status media_frame(vf_engine *e, struct render_ctx *rc, float media_step, int res, int *drawn,
                      uint64_t *steps, vf_err *er);

/* After render_frame on rc: what media_frame's pass at media_step would
 * march (render_media_estimate over the live instances). */
struct render_media_est;
struct render_media_stats;
vf_status media_estimate(vf_engine *e, struct render_ctx *rc, float media_step,
                         struct render_media_est *est, vf_err *er);

/* The last media_estimate's estimate and the last media_frame's pass
 * statistics (zeros before any). */
void media_last(const vf_engine *e, struct render_media_est *est, struct render_media_stats *st);

/* Media sequences (media.c over media_seq.c): media_frame pins each
 * sequence's frame of the engine's time (vf_engine_set_time) and points
 * its instances at it (bind), and unpins after the pass (unbind). */
vf_status media_seq_bind(vf_engine *e, vf_err *er);
void media_seq_unbind(vf_engine *e);

/* Whether media_frame's march uses the media's empty-space grids
 * (media_occ.h; on by default: the same image, fewer samples). Off only to
 * measure them (bench_media). */
void media_use_grids(vf_engine *e, int on);

/* vf_engine_destroy: stops the sequences' loader threads. */
void media_shutdown(vf_engine *e);

#endif
