/*
 * vfly.h — the public embedding API of the vfly engine.
 *
 * vfly turns terrain (elevation + colour) into a volume and ray casts it in
 * real time. The engine takes one block of memory from the caller at
 * vf_engine_create and allocates nothing else: every later allocation comes
 * from that block (the arena), and nothing is allocated per frame.
 *
 * Threading: one vf_engine is used from one thread at a time (the host's
 * thread); internally it runs a fixed worker pool created at start. Several
 * engines may live in one process; there are no globals.
 *
 * Errors: every call that can fail returns a vf_status; vf_engine_error()
 * gives the message of the last failure on that engine.
 */
#ifndef VFLY_H
#define VFLY_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum vf_status {
    VF_OK = 0,
    VF_ERR_NOMEM,       /* the arena (or a fixed capacity) is exhausted */
    VF_ERR_INVALID,     /* an argument is out of its documented range */
    VF_ERR_FORMAT,      /* input data is malformed */
    VF_ERR_UNSUPPORTED, /* well-formed input using a feature vfly lacks */
    VF_ERR_IO,          /* the platform failed to read or write */
    VF_ERR_RANGE,       /* a value does not fit (size, coordinate, type) */
    VF_ERR_BUSY,        /* every slot is in use (e.g. all ring slots pinned) */
    VF_ERR_NOT_FOUND,   /* a looked-up item does not exist */
    VF_ERR_SYSTEM,      /* the OS refused (thread creation, ...) */
    VF_STATUS_COUNT
} vf_status;

/* A short, static, human-readable name for a status. Never NULL. */
const char *vf_status_str(vf_status s);

typedef enum vf_quality {
    VF_QUALITY_FAST = 0,
    VF_QUALITY_BALANCED,
    VF_QUALITY_HIGH,
    VF_QUALITY_REFERENCE,
    VF_QUALITY_COUNT
} vf_quality;

/* Engine configuration. Zero every field you do not set: zero means the
 * documented default. */
typedef struct vf_config {
    void *memory;       /* arena block, owned by the caller, outlives the engine;
                           must be 64-byte aligned or is aligned up internally */
    size_t memory_size; /* its size in bytes; required (>= 1 MiB) */
    int threads;        /* worker threads besides the caller; 0 = run every job
                           inline on the calling thread; -1 = one per core - 1 */
    vf_quality quality; /* default VF_QUALITY_FAST (0); see docs/tuning.md */
} vf_config;

typedef struct vf_engine vf_engine;

/* Creates an engine inside cfg->memory. The engine struct itself lives in the
 * arena, so nothing is allocated outside it. On failure *out is NULL and the
 * status says why. Not thread safe with respect to cfg. */
vf_status vf_engine_create(const vf_config *cfg, vf_engine **out);

/* Joins the workers. The memory block is the caller's to free afterwards. */
void vf_engine_destroy(vf_engine *e);

/* Message of the last failed call on this engine ("" when none). */
const char *vf_engine_error(const vf_engine *e);

/* Arena statistics: bytes in use now and the high-water mark. */
size_t vf_engine_arena_used(const vf_engine *e);
size_t vf_engine_arena_high(const vf_engine *e);

#ifdef __cplusplus
}
#endif
#endif
