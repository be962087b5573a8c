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
    int pin_threads;    /* 1 = bind worker w to the w-th CPU of the creating thread's
                           allowed set (w = 1..threads), leaving the first to the
                           thread that calls vf_engine_frame, which the host pins
                           itself (docs/embedding.md); 0 = default: the OS places
                           the workers. Best effort: a refused pin is not an error */
    int max_media;      /* media volumes and media instances (vf_engine_media_*), each;
                           0 = 16 */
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


/* ---- flythrough: streamed terrain packs, frames (engine/frame.c) -------- */

/* Reads len bytes at offset of the pack into buf. Called from the engine's
 * loader threads (or inside vf_engine_frame when loaders = 0): must be
 * thread safe. Returns VF_OK, or VF_ERR_IO for a failed or short read. */
typedef vf_status (*vf_read_fn)(void *user, uint64_t offset, void *buf, size_t len);

/* How to stream a .vfp pack (docs/streaming.md). Zero means the default. */
typedef struct vf_pack_desc {
    vf_read_fn read;      /* required */
    void *user;
    int loaders;          /* loader threads; 0 = loads prepared inside vf_engine_frame
                             after rendering, in bounded chunks in the frame's slack
                             (up to 0.8 x budget, at least one chunk a frame), at most
                             max_loads outstanding; deterministic when the budget
                             covers the queued work */
    int max_width, max_height; /* largest frame; 0 = 1920 x 1080 */
    size_t ring_bytes;    /* tile ring size; 0 = all the arena left after the
                             renderer and the streamer's fixed state */
    uint32_t max_loads;   /* ring slots claimed per frame; 0 = 8 */
    double lod_px;        /* on-screen post size asking for a finer level; 0 = 2 */
    int loader_priority;  /* 0 = loader threads run at background priority once
                             vf_engine_load_pack has returned (they take the gaps
                             the render workers leave; the loads it waits for run
                             at normal priority; see docs/streaming.md), 1 = normal
                             priority throughout */
    int loader_gate;      /* 0 = default: while vf_engine_frame renders, loader threads
                             finish the chunk of a load they are in (2 ms at most,
                             docs/streaming.md) and wait (reads go on), so a frame has
                             the cores; each frame's end lets every loader start 4
                             chunks (~2 ms) in all, even when frames come back to back;
                             -1 = off (loaders run through frames) */
    int coherent;         /* terrain surface-map fast path (render_hf, maps built by the
                             loaders into the ring slots): 0 = default (on), 1 = on,
                             -1 = off (every tile through the volume path) */
    int resident;         /* resident mode (docs/streaming.md): 0 = auto (default): a pack
                             whose finest level fits the ring and the size cap
                             (VF_RESIDENT_MAX_POSTS) has that level loaded and pinned by
                             vf_engine_load_pack and every frame rendered by the terrain
                             line sweep; -1 = never (always the streamed path) */
    int tile_sweep;       /* streamed frames (not resident) with the surface maps on:
                             0 = default: the loaders also build each tile's line-sweep
                             grid into its slot and frames are swept through the drawn
                             tiles, whatever their levels (docs/streaming.md); -1 = off
                             (the per-ray surface-map path) */
} vf_pack_desc;

/* Resident mode's size cap: posts of the pack's finest level (2048^2). */
#define VF_RESIDENT_MAX_POSTS ((uint64_t)1 << 22)

/* Opens a pack through d->read: validates its header and index, sizes the
 * ring from the arena, starts the loaders and loads the coarsest level
 * (the only blocking read). Once per engine. */
vf_status vf_engine_load_pack(vf_engine *e, const vf_pack_desc *d);

typedef struct vf_terrain_info {
    double width_m, height_m;  /* world extent from the south-west corner */
    double hmin, hmax;         /* metres */
    int levels;
    uint32_t tiles, tile_posts;
    uint32_t slots;            /* ring slots */
    size_t slot_bytes;
    int resident;              /* 1: resident mode (the finest level pinned, frames swept) */
    char resident_why[160];    /* why not, when resident mode was tried and refused ("" else) */
} vf_terrain_info;

vf_status vf_engine_terrain(const vf_engine *e, vf_terrain_info *out);

/* The camera for the next frames: eye (world metres), forward and up
 * (need not be orthogonal; up only fixes the roll), vertical field of view
 * in degrees, and the velocity in m/s (for look-ahead; may be NULL). */
vf_status vf_engine_set_camera(vf_engine *e, const double eye[3], const double fwd[3],
                               const double up[3], double fov_deg, const double vel[3]);

/* A caller-owned RGB8 frame: width x height pixels, rows stride bytes apart
 * (>= 3 * width), row 0 the top. */
typedef struct vf_framebuffer {
    uint8_t *rgb;
    int width, height;
    size_t stride;
} vf_framebuffer;

typedef struct vf_frame_stats {
    double ms;              /* this frame: plan + render + upscale (+ inline loads) */
    double render_ms;
    int missed;             /* 1 when ms > budget */
    int quality_step;       /* budget ladder step used (0 = full quality) */
    float res_scale;        /* resolution the frame was rendered at */
    uint32_t tiles_drawn, tiles_needed, tiles_fallback, tiles_missing;
    uint32_t tiles_requested, tiles_resident, tiles_loading;
    uint32_t fallback_depth; /* most levels a drawn stand-in is coarser than the tile it
                                covers (0 = every wanted tile drawn); a stand-in is the
                                nearest resident ancestor, not simply the coarsest level */
    uint64_t tiles_loaded, load_errors; /* totals */
    uint64_t rays;
    uint64_t frames, frames_missed;     /* totals */
    size_t arena_high;
    char last_error[160];   /* last tile load failure, "" when none */
    int swept;              /* 1: rendered by the terrain line sweep (resident mode),
                               0: by the per-pixel ray path */
    int media;              /* media instances drawn (with pixels in the frame) */
    double media_ms;        /* of render_ms: the media pass */
    float media_step;       /* media sample spacing used, voxels (the budget's media knob) */
} vf_frame_stats;

/* Renders one frame into fb within budget_ms (> 0; the controller trades
 * resolution, step and LOD for time). Never waits for a tile: missing
 * tiles are drawn at the coarser resident level. Allocates nothing. st may
 * be NULL. Call from the engine's thread. */
vf_status vf_engine_frame(vf_engine *e, const vf_framebuffer *fb, double budget_ms,
                          vf_frame_stats *st);

/* Renders one complete frame into fb for offline output (vfly movie): every
 * tile the view wants is loaded to its level before drawing (the call waits
 * for the loads; no look-ahead), at the quality preset's full settings (no
 * budget ladder, full resolution) and without a coarser fallback. The image
 * depends only on the pack, the camera, the size and the quality: not on
 * the thread count, the loaders or the frames before. VF_ERR_IO when a
 * wanted tile fails to load; VF_ERR_BUSY when the ring cannot hold the
 * view's tiles at once (give the engine more memory). Allocates nothing. */
vf_status vf_engine_frame_complete(vf_engine *e, const vf_framebuffer *fb, vf_frame_stats *st);

/* ---- media: clouds, smoke, fog volumes in the flight (engine/media.c) --- */

/* A density grid: nx * ny * nz bytes, x fastest, then y, then z (an SLC
 * file's order), density 0..255. */
typedef struct vf_media_grid {
    const uint8_t *density;
    int nx, ny, nz;
    double spacing[3]; /* metres per voxel; 0 = 1 */
} vf_media_grid;

/* Registers a grid as a media volume: copies it into the arena and builds
 * its bounds; *volume is its number (0, 1, ...) for vf_media_desc. Call
 * before vf_engine_load_pack (the tile ring takes the arena left after it);
 * at most vf_config.max_media volumes. Allocates from the arena: setup
 * only, not between frames. */
vf_status vf_engine_media_volume(vf_engine *e, const vf_media_grid *g, int *volume);

/* A placed media instance: volume-space point p (voxels) is at
 * world = translate + R * (scale * spacing * p), R = Rz Ry Rx. */
typedef struct vf_media_desc {
    int volume;          /* from vf_engine_media_volume */
    double translate[3]; /* world position of the volume's minimum corner, metres */
    double scale[3];     /* multiplies the spacing; 0 = 1 */
    double rotate[3];    /* degrees about X, then Y, then Z */
    float albedo[3];     /* all 0 = 1, 1, 1 */
    float sigma;         /* extinction per metre at density 255; 0 = 0.01 */
} vf_media_desc;

typedef uint32_t vf_media_id; /* never 0 for a live instance */

/* Analytic height fog, on every path and preset: extinction
 * density * exp(-(z - base) / scale) per metre at height z (metres), towards
 * colour rgb. The terrain and the sky are fogged (the sky fully at and below
 * the horizon, so it stays continuous where the terrain ends); media are
 * composited in front. */
typedef struct vf_fog {
    double density; /* per metre at height base; 0 = off */
    double scale;   /* metres over which the density falls by e; > 0 */
    double base;    /* metres */
    float rgb[3];   /* 0..1; all 0 = the sky's horizon colour */
} vf_fog;

/* Sets (or with NULL or density 0 clears) the height fog of the next
 * frames. VF_ERR_INVALID for a negative or non-finite value. */
vf_status vf_engine_set_fog(vf_engine *e, const vf_fog *fog);

/* Adds, moves and removes media instances between frames (at most
 * vf_config.max_media at once). They allocate nothing: the table is fixed.
 * A frame composites every live instance over the terrain (front to back,
 * up to the terrain's depth; vf_frame_stats.media counts those drawn).
 * VF_ERR_NOMEM when the table is full, VF_ERR_NOT_FOUND for a stale or
 * unknown id, VF_ERR_INVALID for a bad desc or before vf_engine_load_pack. */
vf_status vf_engine_media_add(vf_engine *e, const vf_media_desc *d, vf_media_id *id);
vf_status vf_engine_media_move(vf_engine *e, vf_media_id id, const double translate[3]);
vf_status vf_engine_media_remove(vf_engine *e, vf_media_id id);


/* ---- media sequences: time-varying media from a media pack (.vmp) ------
 * (engine/media_seq.c; docs/embedding.md, docs/formats.md "Media pack")
 * A sequence is a media volume whose density changes with time: the
 * frames of a simulation voxelized once by `vfly media-pack`. Its frames
 * stream through a small ring of frame slots carved at registration: a
 * loader thread reads the next frames ahead of the clock with positioned
 * reads (d->read), and a frame whose slot is not ready when it is due is
 * read inside vf_engine_frame, so the frame drawn is always the one the
 * clock asks for. Nothing is allocated after registration. */

typedef struct vf_media_seq_desc {
    vf_read_fn read;  /* required: the pack's bytes (called from the loader thread
                         and from vf_engine_frame: must be thread safe) */
    void *user;
    double rate;      /* sequence frames per second of the clock (vf_engine_set_time);
                         0 = 30 */
    int once;         /* 0 = loop: frame floor(t * rate) mod frames; 1 = play once:
                         the last frame stays after the end */
    int slots;        /* frame slots in the ring, 2..64; 0 = 4 */
    int loader;       /* 0 = a loader thread reads ahead; -1 = none: each frame is
                         read inside vf_engine_frame when it is first shown */
    int verify;       /* 1 = read every frame at registration and check its CRC (a
                         corrupt pack fails here); 0 = each frame's CRC is checked
                         when it is loaded (a corrupt frame fails that frame) */
} vf_media_seq_desc;

/* Registers a media pack as a media volume (*volume, for vf_media_desc like
 * vf_engine_media_volume's): validates its header and index (VF_ERR_FORMAT
 * with the reason; VF_ERR_IO when it is shorter than its header says),
 * carves the ring of frame slots and starts the loader. Setup only: before
 * vf_engine_load_pack. Instances of it show the frame of the clock. */
vf_status vf_engine_media_sequence(vf_engine *e, const vf_media_seq_desc *d, int *volume);

/* The clock of the next frames, seconds (>= 0, finite): sequence frames
 * follow it (frame floor(t * rate + 1e-7)). Default 0 (each sequence's
 * frame 0). The host advances it by its frame clock (vfly fly: frame n at
 * n / fps). Allocates nothing. */
vf_status vf_engine_set_time(vf_engine *e, double t_s);

typedef struct vf_media_seq_stats {
    uint32_t frames;       /* in the pack */
    int nx, ny, nz;        /* voxels of a frame */
    int slots;             /* frame slots */
    int shown;             /* frame drawn by the last vf_engine_frame (-1: none yet) */
    uint64_t loads;        /* frames read and built so far (both kinds) */
    uint64_t loads_inline; /* of those, read inside vf_engine_frame (the loader was
                              not ahead; every load with loader = -1) */
} vf_media_seq_stats;

/* Statistics of the sequence registered as media volume `volume`. */
vf_status vf_engine_media_seq_stats(const vf_engine *e, int vol, vf_media_seq_stats *out);

#ifdef __cplusplus
}
#endif
#endif
