/* stream — the tile streaming scheduler and its loaders.
 *
 * Each frame the scheduler walks the pack's LOD quadtree from the coarsest
 * level down: a tile outside the view frustum is skipped, a tile coarser
 * than its distance asks for (post spacing > lod_px pixels on screen, plus
 * the budget's LOD bias) is refined into its four children, otherwise it is
 * needed. Needed tiles that are resident are drawn (pinned for the frame);
 * a subtree that cannot be drawn completely at the level it wants is drawn
 * by its nearest resident ancestor instead (the "coarser fallback", counted
 * in stream_stats.fallback). The coarsest level is loaded before the first
 * frame (stream_prime), so something always covers the view.
 *
 * Requests: first the fallback chain (the ancestors of missing needed
 * tiles that are not resident, coarsest level first, then nearest: a
 * stand-in must cover its whole subtree, so they decide how coarse the
 * frame falls back), then the needed tiles that are not resident, nearest
 * first; then the
 * tiles a look-ahead camera (eye + velocity * lookahead_s) will need, nearest
 * first. At most max_requests loads are outstanding (queued or loading;
 * claims stop there, so requests stay fresh when the camera outruns the
 * loaders), each claiming a ring slot (the ring evicts its least recently
 * used unpinned tile). A claimed slot goes to a
 * loader: one positioned read (the host's read callback), decode (CRC
 * checked), voxelize (vtm, thin sheet) and the renderer's pyramid, all into
 * the slot; then the slot is published. A failed load abandons the slot,
 * marks the tile failed (not retried) and is reported in the stats; the
 * view keeps the coarser level.
 *
 * Loads run in bounded chunks (the read + decode, each band's measure, each
 * band of about slice_rows window rows voxelized, the slot's volume +
 * pyramid, the surface map), resumed where they stopped, on one of two
 * kinds of worker. `loaders` threads (their own, not the render pool, so a
 * frame never waits for I/O) do the positioned read at once (with a
 * prefetch hint: in their first chunk) and then wait
 * at the loader gate before every chunk (stream_frame_gate), so a frame
 * that starts mid-load shares its cores with one chunk per loader at most.
 * Or 0: loads run on the owner thread (stream_slice); the frame loop runs
 * them in the frame's slack.
 * stream_service runs whole loads
 * (deterministic; tests).
 *
 * Memory: everything comes from the arena at stream_create: ring slots,
 * loader scratch, plan lists. Nothing is allocated per frame. The owner
 * thread calls begin/end/service; loaders only touch their slot and the
 * queue (a mutex + condition variable, never held while loading). */
#ifndef VF_STREAM_H
#define VF_STREAM_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "camera.h"
#include "pack.h"
#include "scene.h"
#include "terrain_map.h"
#include "tile_model.h"
#include "tile_ring.h"
#include "volume.h"
#include "vtm.h"

/* Reads len bytes at offset into buf; returns VF_OK or an error (message
 * in e). Called from loader threads: must be thread safe. A short read is
 * an error. */
typedef vf_status (*stream_read_fn)(void *user, uint64_t offset, void *buf, size_t len,
                                    vf_err *e);

/* A hint that len bytes at offset will be read soon (the host starts the
 * read ahead, e.g. posix_fadvise WILLNEED); must not block. Called on the
 * owner thread when a load is queued. */
typedef void (*stream_prefetch_fn)(void *user, uint64_t offset, size_t len);

typedef struct stream_desc {
    const pack_info *pi;
    const pack_entry *index; /* pi->tile_count entries; must outlive the stream */
    stream_read_fn read;
    void *read_user;
    uint32_t slots;        /* ring slots; 0 = as many as fit in ring_bytes */
    size_t ring_bytes;     /* used when slots == 0 */
    int loaders;           /* loader threads, 0 = stream_service only */
    int loader_priority;   /* 0 = background (plat_thread_background) from
                              stream_loaders_to_background on, 1 = normal */
    int loader_gate;       /* loaders > 0: 0 = default: a loader thread pauses before
                              every chunk of a load (the read goes on) while
                              stream_frame_gate says a frame renders, after its
                              STREAM_GATE_CHUNKS chunks per opening; -1 = off */
    uint32_t max_requests; /* loads outstanding (queued or loading) at most; 0 = 8 */
    double lod_px;         /* on-screen post size that asks for a finer level; 0 = 2 */
    double lookahead_s;    /* seconds of velocity to look ahead; 0 = 1, < 0 = none */
    uint32_t slice_rows;   /* rows a chunk voxelizes (window rows) or shades (sweep-grid
                              post rows); 0 = 2048 / side, at least 8: chunks of about
                              0.5 ms for a 128-post tile (docs/streaming.md) */
    float hf_threshold;    /* > 0: the loader also builds each tile's terrain surface map
                              (surface_map) for this density threshold, into the slot;
                              0 = no maps (stream_frame_hf gives NULL) */
    int tile_sweep;        /* 1 (needs hf_threshold): the loader also builds each tile's
                              line-sweep grid (render_sweep_build_tile, the frames'
                              default sun) into the slot, for stream_frame_sweep */
    int no_ready;          /* 1: build every tile from its tile record, even when the
                              pack has ready-to-draw records that match (stream_ready) */
    stream_prefetch_fn prefetch; /* optional (read_user is its user): each queued load's
                              bytes are hinted when it is queued, and a gated loader
                              thread then does the read in its first chunk (in the
                              frame's slack) instead of at once */
} stream_desc;

/* Arena bytes of one ring slot for this pack: header, the largest tile's
 * volume + pyramid (pi->max_volume_bytes), its surface map
 * (surface_map_inst_bytes of a full tile) and with tile_sweep its sweep grid
 * (render_sweep_tile_bytes), built or not. */
size_t stream_slot_bytes(const pack_info *pi, int tile_sweep);

/* Arena bytes stream_create takes besides the ring (lists, loaders). */
size_t stream_fixed_bytes(const stream_desc *d);

typedef struct stream stream;

/* What the scheduler sees of the frame. */
typedef struct stream_view {
    camera cam;
    int w, h;        /* output size in pixels */
    double vel[3];   /* camera velocity, m/s (look-ahead) */
    double lod_bias; /* levels added to the wanted level (budget) */
} stream_view;

typedef struct stream_stats {
    uint32_t needed;    /* tiles the view wants */
    uint32_t drawn;     /* instances in the frame's scene */
    uint32_t fallback;  /* drawn tiles standing in for finer ones (nearest resident ancestor) */
    uint32_t fallback_depth; /* most levels a stand-in is coarser than the tile it covers */
    uint32_t finer;     /* wanted tiles not resident, drawn by the resident finer tiles
                           below them (up to 4 levels finer) instead of an ancestor */
    uint32_t ancestors; /* intermediate levels queued because a wanted tile was missing */
    uint32_t missing;   /* wanted tiles neither resident nor covered */
    uint32_t requested; /* slots claimed this frame */
    uint32_t evicted;   /* resident tiles evicted by this frame's claims */
    uint32_t resident, loading;
    uint64_t loads, load_errors; /* totals since creation */
    char last_error[160];        /* last load failure, "" when none */
    /* totals since creation, what the view asked of the loaders: */
    uint64_t wanted;        /* wanted tiles (at their levels, drawn frames' plans) found
                               not resident: a tile counts again only after a frame that
                               did not miss it (it was resident or not wanted) */
    uint64_t wanted_frames; /* the sum over frames of the wanted tiles not resident */
    uint64_t prefetched;    /* loads hinted to the host (stream_desc.prefetch) */
} stream_stats;

vf_status stream_create(arena *a, const stream_desc *d, stream **out, vf_err *e);

/* Stops and joins the loaders (pending requests are abandoned). */
void stream_destroy(stream *s);

/* Loads the coarsest level synchronously (before the first frame). */
vf_status stream_prime(stream *s, vf_err *e);

/* Plans the frame: pins the tiles to draw and fills sc (its instance table
 * comes from `frame`, which the caller rewinds each frame), issues requests.
 * Call stream_end_frame after rendering. Owner thread only. */
vf_status stream_begin_frame(stream *s, const stream_view *v, arena *frame, scene *sc,
                             stream_stats *st, vf_err *e);

/* Bytes stream_frame_hf takes from the frame arena for n drawn tiles. */
size_t stream_frame_hf_bytes(uint32_t n);

/* The surface maps of the frame's drawn tiles, for render_opts.surface:
 * after stream_begin_frame filled sc (unchanged since), assembles a
 * surface_map over sc from `frame` (surface_map_view; the maps stay in the
 * slots, built by the loaders). *out = NULL when the stream builds no maps.
 * Allocates only stream_frame_hf_bytes(sc->count) from frame. */
vf_status stream_frame_hf(stream *s, arena *frame, const scene *sc, surface_map **out, vf_err *e);

/* Bytes stream_frame_sweep takes from the frame arena for n drawn tiles. */
size_t stream_frame_sweep_bytes(const pack_info *pi, uint32_t n);

/* The frame's drawn tiles as a render_sweep_set (render_opts.sweep_set),
 * from `frame`: their grids and a lookup over the level-0 tile cells, after
 * stream_begin_frame filled sc. *out = NULL (VF_OK) when the stream builds
 * no grids or a drawn tile has none (the frame then takes the ray path).
 * Allocates only stream_frame_sweep_bytes from frame. */
vf_status stream_frame_sweep(stream *s, arena *frame, const scene *sc,
                             struct render_sweep_set **out, vf_err *e);

/* Unpins the frame's tiles. */
void stream_end_frame(stream *s);

/* The host's frame is rendering (closed = 1) or done (0): with loader_gate
 * on, loader threads hold their next chunk while closed (see stream_desc).
 * Call from the frame's thread; a no-op without loader threads. */
void stream_frame_gate(stream *s, int closed);

/* Resident mode (the whole finest level pinned; docs/streaming.md): loads
 * every non-void tile of `level` now, blocking like stream_prime (the
 * loader threads do the reads, or the calling thread with loaders = 0),
 * and pins them for the stream's life (or stream_unpin_level). sc gets a
 * scene of their instances (scene_init from a, default sun, no fog) and
 * *hf (from a) their surface maps (surface_map_view; NULL when the stream
 * builds no maps). VF_ERR_BUSY when the ring cannot hold them besides the
 * pinned top, VF_ERR_IO when a tile fails to load; on any error nothing
 * stays pinned. Owner thread, before the first frame; once per stream. */
vf_status stream_pin_level(stream *s, arena *a, unsigned level, scene *sc, surface_map **hf,
                           vf_err *e);

/* Releases the tiles stream_pin_level pinned (they stay resident until
 * evicted). */
void stream_unpin_level(stream *s);

/* The stream's totals without planning a frame (resident mode): fills
 * st's resident, loading, loads, load_errors and last_error; zeroes the
 * rest. */
void stream_counts(stream *s, stream_stats *st);

/* Runs up to max queued loads on the calling thread (a load in progress
 * first); returns how many ended (ready or failed). With loader threads,
 * returns 0 (they do the work). */
uint32_t stream_service(stream *s, uint32_t max);

/* The chunks of an inline load, in order. */
typedef enum stream_chunk {
    STREAM_CHUNK_NONE = 0, /* nothing to do */
    STREAM_CHUNK_READ,     /* positioned read, CRC, decode, window copy, plan */
    STREAM_CHUNK_MEASURE,  /* one band's z range (vtm_tile_measure) */
    STREAM_CHUNK_BAND,     /* vtm voxelizes one band of about slice_rows window rows */
    STREAM_CHUNK_FINISH,   /* the slot's volume, pyramid and scene instance */
    STREAM_CHUNK_MAP,      /* the surface map (and the sweep grid's layout); publish when
                              the tile has no grid */
    STREAM_CHUNK_GRID,     /* the sweep grid's posts, slice_rows post rows; publish after
                              the last */
    STREAM_CHUNK_KINDS
} stream_chunk;

/* Runs at most `chunks` chunks of inline loads (loaders = 0), resuming the
 * load in progress, then starting queued ones; returns the chunks run and
 * (loads_done, may be NULL) how many loads ended. 0 with loader threads.
 * Owner thread only; allocates nothing. */
uint32_t stream_slice(stream *s, uint32_t chunks, uint32_t *loads_done);

/* The chunk stream_slice would run next (NONE: no inline work pending). */
stream_chunk stream_next_chunk(stream *s);

/* Chunks the last completed inline load took (tests). */
uint32_t stream_last_load_chunks(const stream *s);

/* 1 when this stream loads tiles from the pack's ready-to-draw records
 * (stream_ready.h; the pack has them, for this stream's threshold, sun,
 * grids and struct layout, and stream_desc.no_ready is 0). */
int stream_uses_ready(const stream *s);

/* Chunks a loader thread may start per opening of the loader gate, even
 * while it is closed again (stream_frame_gate). */
#define STREAM_GATE_CHUNKS 4

/* Chunks run by every load since stream_create, threaded or inline (any
 * thread; tests, stats). */
uint64_t stream_chunks_run(const stream *s);

/* What stream_warm did. */
typedef struct stream_warm_stats {
    uint32_t wanted;   /* tiles the view draws at their wanted levels (its needs) */
    uint32_t resident; /* of those, resident when the call began */
    uint32_t ready;    /* of those, resident when it returned */
    uint32_t failed;   /* of those, failed to load (now or before; not retried) */
    uint32_t skipped;  /* of those, not requested: the ring had no slot left */
    uint32_t ancestors; /* the view's fallback chain: its tiles' ancestors below the
                           pinned top that were not resident, loaded first */
    uint64_t loads;    /* loads that ended while the call waited (any tile) */
    int timed_out;     /* 1: the deadline passed with loads queued or in progress */
} stream_warm_stats;

/* Warm start: loads the tiles view v's plan draws at their wanted levels
 * (its needs; no look-ahead), nearest first, after their fallback chain
 * (the ancestors below the pinned top, coarsest first), and waits for
 * them, the calling thread loading beside the loader threads (on its own
 * context, at its own priority: loader threads may be at background
 * priority; inline, it runs the chunks). Resident needs are pinned while it
 * runs, so its claims evict only other tiles; claims stop when the ring has
 * no slot left (skipped). Returns when no load is queued or in progress,
 * or when plat_now_ns() passes deadline_ns (between loads; what is still
 * queued stays queued for the frames). Not max_requests-bound. Owner
 * thread, between frames; allocates nothing. */
vf_status stream_warm(stream *s, const stream_view *v, uint64_t deadline_ns,
                      stream_warm_stats *w, vf_err *e);

/* Waits until no request is queued or loading (tests, shutdown). */
void stream_drain(stream *s);

/* Loader threads start at normal priority, so the loads a caller waits for
 * (stream_prime, stream_pin_level: vf_engine_load_pack) are not left to
 * threads that get only the CPU time nothing else wants. From this call
 * on, with loader_priority 0, each loader lowers itself before its next
 * load. One-way: an unprivileged thread cannot raise itself back. */
void stream_loaders_to_background(stream *s);

/* The last frame's decisions, in order (tests): drawn tiles, requests,
 * evicted keys. Each returns the full count and copies up to cap keys. */
uint32_t stream_last_drawn(const stream *s, uint64_t *keys, uint32_t cap);
uint32_t stream_last_requests(const stream *s, uint64_t *keys, uint32_t cap);
uint32_t stream_last_evicted(const stream *s, uint64_t *keys, uint32_t cap);

tile_ring *stream_ring(stream *s);
uint32_t stream_slot_count(const stream *s);

/* Modelling one tile (stream_model_tile, stream_tile_params,
 * stream_model_scratch_bytes): tile_model.h. */

/* The level a tile at distance d (metres) wants for this view. */
int stream_want_level(const pack_info *pi, const stream_view *v, double d, double lod_px);

#endif
