/* engine_internal — the vf_engine struct, shared by the engine's modules.
 * Not part of the public API (engine/include/vfly.h). */
#ifndef VF_ENGINE_INTERNAL_H
#define VF_ENGINE_INTERNAL_H

#include "arena.h"
#include "err.h"
#include "pool.h"
#include "vfly.h"

#define ENGINE_MIN_MEMORY ((size_t)1 << 20)

struct vf_engine {
    arena root;   /* the caller's block; the engine struct is its first item */
    vf_config cfg;
    pool *pool;
    vf_err err;   /* last failure, read by vf_engine_error */
    struct fly_state *fly; /* streamed terrain + frame loop (frame.c); NULL until a pack */
    struct media_set *media; /* media volumes + instances (media.c); NULL until the first */
    vf_fog fog;              /* height fog (vf_engine_set_fog; density 0 = off) */
    double media_time;       /* media sequences' clock, s (vf_engine_set_time) */
};

/* frame.c: stops the loaders of a loaded pack (called by vf_engine_destroy). */
void frame_shutdown(vf_engine *e);

/* frame.c, for tests: the resident level's scene (NULL when not resident)
 * and the camera set last (cam may be NULL). */
struct scene;
struct camera;
const struct scene *frame_resident_scene(const vf_engine *e, struct camera *cam);

/* media.c, for tests: the live media instances (slot order); returns the count. */
struct scene_inst;
int media_instances(const vf_engine *e, const struct scene_inst *const **out);

/* Worker threads for threads = -1: one per online core, minus the caller. */
int engine_default_threads(void);

#endif
