/* stream_internal — the streamer's private state, shared by its four
 * files and nothing else: stream.c (the owner API), stream_plan.c (the
 * frame's plan), stream_load.c (the queue, the loaders and their chunk
 * jobs) and the tile model below them (tile_model.h).
 *
 * Ownership: the owner thread runs the scheduler (begin/end/service) and is
 * the only one to claim ring slots (tile_ring's rule). Loader threads pop
 * requests from a bounded FIFO under a mutex, then work without the lock:
 * read -> decode -> voxelize into the claimed slot -> publish (release
 * store inside tile_ring_publish makes the slot's bytes visible to any
 * thread that acquires it). Failures abandon the slot and set the tile's
 * `failed` flag (relaxed is enough: the scheduler only uses it to skip
 * re-requests, and a late view of it costs one harmless duplicate claim).
 *
 * Slot layout: a slot_hdr (volume + scene instance, both pointing into the
 * slot) followed by an arena holding the voxels and the renderer pyramid,
 * and (stream_desc.hf_threshold) the terrain surface map, so a drawn tile
 * costs the frame nothing but struct copies. */
#ifndef VF_STREAM_INTERNAL_H
#define VF_STREAM_INTERNAL_H

#include <pthread.h>
#include <stdatomic.h>

#include "stream.h"
#include "terrain_map.h"
#include "tile_model.h"

#define PLAN_CAP 4096 /* needed tiles tracked per frame */
#define STREAM_MAX_BANDS 64 /* bands per sliced load */

typedef struct slot_hdr {
    volume vol;
    scene_inst inst;
    surface_map_inst hf; /* hf.si == &inst when the tile has its surface map */
    render_sweep *sw;  /* the tile's own sweep grid (stream_desc.tile_sweep), or NULL */
    uint64_t key;
} slot_hdr;

#define HDR_BYTES ((sizeof(slot_hdr) + 63u) & ~(size_t)63u)

typedef struct need {
    double pri;
    uint64_t key;
    uint32_t id;
    uint32_t level, tx, ty;
    uint32_t missing; /* a wanted tile not resident: its ancestors get queued */
    uint32_t later;   /* a look-ahead need: queued behind the view's own */
} need;

typedef struct request {
    tile_ref ref;
    uint32_t id, level, tx, ty;
} request;

/* A load in progress, prepared one bounded chunk at a time and resumed
 * where it stopped: by stream_slice (inline, loaders = 0) or by a loader
 * thread, which waits at the loader gate between chunks. */
typedef struct job {
    request rq;
    stream_chunk next; /* STREAM_CHUNK_NONE: no load in progress */
    tile_window wd;
    int ci, cj;              /* the tile's SW post in the window */
    int band, nbands, rows;  /* tile rows per band */
    float *eh, *ec;          /* the window's posts, in the loader's scratch */
    raster er, cr;
    vtm_plan plan;           /* the window, as nbands vtm tiles (rows) */
    vtm_tile bt[STREAM_MAX_BANDS];
    int z0w;                 /* the window's lowest voxel (min over the bands) */
    size_t est, touch;       /* the bands' stored voxels; slot bytes to pre-touch */
    arena_mark mark;         /* the loader's scratch before the job */
    arena out;               /* the slot's arena */
    /* the tile's columns as the bands deliver them; z global (voxel index) */
    int32_t *lo, *top;       /* top INT32_MIN: empty column */
    uint16_t *n;
    uint32_t *off;
    uint32_t *vox;           /* in the slot itself, where FINISH's volume puts its voxels */
    size_t stored, cap;
    double dz;
    float spacing[3];
    uint32_t chunks;         /* chunks this load took so far */
    render_sweep_tile_build grid; /* the tile's sweep grid, built in GRID chunks */
    int fetched;             /* the record is in the loader's buffer (a loader thread
                                reads it before the first chunk, outside the gate) */
} job;

typedef struct loader {
    stream *s;
    pthread_t th;
    arena scratch;
    uint8_t *buf; /* record_bytes */
    float *h;
    uint8_t *rgb;
    int started;
    int lowered;        /* this thread has put itself at background priority */
    uint64_t gate_seen;    /* the gate's epoch at this loader's last chunk start */
    uint32_t epoch_chunks; /* chunks this loader started in that epoch */
    job jb; /* the load in progress */
} loader;

struct stream {
    const pack_info *pi;
    const pack_entry *index;
    stream_read_fn read;
    void *user;
    tile_ring *ring;
    uint32_t nslots;
    uint32_t max_requests;
    double lod_px, lookahead_s;
    float hf_thr; /* 0: no surface maps */
    _Atomic unsigned char *failed; /* per tile */
    uint64_t *slot_key;            /* owner's shadow of each slot's key (evictions) */
    /* frame plan */
    need *needs;
    uint32_t nneeds;
    tile_ref *drawn;
    uint32_t ndrawn;
    uint32_t fallback, missing;
    uint32_t finer; /* wanted tiles drawn by finer resident ones (cover_finer) */
    uint32_t nwanted, nancestors, fallback_depth;
    uint32_t *stamp;   /* per tile: the frame that last queued it as an ancestor */
    uint32_t *wseen;   /* per tile: the last drawn frame that wanted it and missed it */
    uint32_t frame_no;
    uint64_t wanted, wanted_frames, prefetched; /* stream_stats' totals */
    stream_prefetch_fn prefetch;
    uint64_t *req_keys, *evicted;
    uint32_t nreq, nevicted;
    const stream_view *view;
    double planes[5][4]; /* frustum: n . (p - eye) >= 0 inside */
    /* queue */
    pthread_mutex_t mu;
    pthread_cond_t cv, idle, gate_cv;
    int gated;           /* loader threads pause between chunks while a frame renders */
    int gate_closed;     /* a frame is rendering (stream_frame_gate) */
    uint64_t gate_epoch; /* openings so far */
    request *q;
    uint32_t qhead, qlen, qcap;
    uint32_t qnow;  /* the queue's first qnow requests are views' own (not look-ahead):
                       a frame's need goes in after them, ahead of older look-ahead */
    uint32_t busy; /* requests popped, not finished */
    int stop;
    int background; /* loaders at the lowest thread priority, once lower_now */
    int lower_now;  /* stream_loaders_to_background was called (under mu) */
    int nloaders;
    loader *loaders; /* nloaders, or 1 for the inline loader */
    tile_ref *top_pins; /* the coarsest level, pinned for the stream's life */
    uint32_t ntop;
    tile_ref *lvl_pins; /* stream_pin_level's tiles (resident mode) */
    uint32_t nlvl;
    _Atomic uint64_t loads, errors;
    char last_error[160];
    vf_status last_status; /* last_error's status (a load that ran out of memory
                              is VF_ERR_NOMEM, not a read error) */
    uint32_t slice_rows;  /* inline loads: tile rows voxelized per band chunk */
    uint32_t last_chunks; /* chunks the last completed inline load took */
    _Atomic uint64_t chunks; /* chunks run by every load (stream_chunks_run) */
    int tile_sweep;      /* loaders build each tile's sweep grid (stream_desc.tile_sweep) */
    double sun_dir[3];    /* the sun those grids are lit by: the frames' scenes' default */
    size_t slot_bytes;    /* of each ring slot */
    int ready;            /* tiles with a ready-to-draw record load it (stream_ready.h) */
    loader *helper;       /* with loader threads: the owner thread's own loader, for
                             the loads stream_warm waits for (NULL without threads:
                             the inline loader is the owner's) */
};

/* stream_plan.c: appends a need (level, tx, ty) at priority pri (lower
 * first) to the plan's list; ignored once it holds PLAN_CAP. */
void stream_add_need(stream *s, double pri, unsigned level, uint32_t tx, uint32_t ty);

/* stream_load.c: claims a slot for a need and queues it; 0 when the ring is
 * full. Owner thread. */
int stream_request_tile(stream *s, const need *n);

/* stream_load.c: a look-ahead request still queued that the view now needs
 * moves ahead, behind the view requests queued before it. Owner thread. */
void stream_promote(stream *s, uint64_t key);

/* stream_load.c: a loader thread's body (arg: its loader). */
void *stream_loader_main(void *arg);

/* stream_load.c: a loader's record buffer, decoded posts and scratch arena
 * from a. */
vf_status stream_loader_init(stream *s, arena *a, loader *ld, vf_err *e);

/* stream_load.c: a loader's staging (one tile's column tables) from a. */
vf_status stream_staging_init(stream *s, arena *a, job *j, vf_err *e);

/* stream_load.c: runs queued loads on the calling (owner) thread, beside
 * the loader threads (on s->helper), until none is queued or loading, or
 * plat_now_ns() passes deadline_ns (checked between loads, or between
 * chunks inline: the load in progress then ends first on a loader thread's
 * context, and inline it is resumed by the next frames). Opens the loader
 * gate (no frame renders while the owner waits). Returns 1 when work was
 * left at the deadline. */
int stream_help(stream *s, uint64_t deadline_ns);

#endif
