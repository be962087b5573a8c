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
};

/* frame.c: stops the loaders of a loaded pack (called by vf_engine_destroy). */
void frame_shutdown(vf_engine *e);

/* Worker threads for threads = -1: one per online core, minus the caller. */
int engine_default_threads(void);

#endif
