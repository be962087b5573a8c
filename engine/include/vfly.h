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

/* "fast", "balanced", "high", "reference" (static; "?" out of range). */
const char *vf_quality_name(vf_quality q);
/* Parses a preset name into *q; 0 on success, -1 for an unknown name. */
int vf_quality_parse(const char *name, vf_quality *q);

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

/* Optional: a hint that len bytes at offset of the pack will be read soon
 * (start reading them ahead, e.g. posix_fadvise POSIX_FADV_WILLNEED on the
 * file). Called from the engine's thread as a tile load is queued; must
 * not block. */
typedef void (*vf_prefetch_fn)(void *user, uint64_t offset, size_t len);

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
    uint32_t max_loads;   /* loads outstanding for the view's own tiles (the look-ahead's
                             claims count every load, so at most 2 x max_loads in all);
                             0 = 8 */
    double lod_px;        /* on-screen post size asking for a finer level; 0 = 2 */
    uint32_t flags;       /* VF_PACK_* below, or-ed; 0 = every default */
    vf_prefetch_fn prefetch; /* optional (user is its user): each load's bytes are hinted
                                when the load is queued, so the reads overlap the frames,
                                and gated loader threads copy them in the frame's slack */
} vf_pack_desc;

/* vf_pack_desc.flags. Each flag turns a default off; 0 is the default set:
 * surface maps on, resident mode when the pack fits, streamed frames swept
 * through the tiles' own grids, the loader gate on, loaders at normal
 * priority. */
typedef enum vf_pack_flag {
    /* Every tile through the volume path: no terrain surface maps (the
     * surface path's maps, built by the loaders into the ring slots), so
     * no resident mode and no tile sweep either. */
    VF_PACK_VOLUME_PATH = 1u << 0,
    /* Never resident mode (docs/streaming.md): by default a pack whose
     * finest level fits the ring and the size cap (VF_RESIDENT_MAX_POSTS)
     * has that level loaded and pinned by vf_engine_load_pack and every
     * frame rendered by the terrain line sweep; with this flag frames
     * always take the streamed path. */
    VF_PACK_NO_RESIDENT = 1u << 1,
    /* Streamed frames (not resident) with the surface maps on take the
     * per-ray surface-map path. By default the loaders also build each
     * tile's line-sweep grid into its slot and frames are swept through the
     * drawn tiles, whatever their levels (docs/streaming.md). */
    VF_PACK_NO_TILE_SWEEP = 1u << 2,
    /* Loader threads run through frames. By default, while vf_engine_frame
     * renders, loader threads finish the chunk of a load they are in (2 ms
     * at most, docs/streaming.md) and wait (reads go on), so a frame has the
     * cores; each frame's end lets every loader start 4 chunks (~2 ms) in
     * all, even when frames come back to back. */
    VF_PACK_NO_LOADER_GATE = 1u << 3,
    /* Loader threads at normal priority throughout: the default (the gate
     * keeps their chunks in the frames' slack); kept for hosts that set it.
     * VF_PACK_LOADERS_BACKGROUND wins when both are set. */
    VF_PACK_LOADERS_NORMAL = 1u << 4,
    /* Build every tile from its height record even when the pack has
     * ready-to-draw records (version 3, `vfly pack`): the loaders voxelize
     * and build the maps as for a pack without them (benchmarks). */
    VF_PACK_NO_READY = 1u << 5,
    /* Loader threads at background priority once vf_engine_load_pack has
     * returned (SCHED_IDLE on Linux, else nice 19; the loads it waits for
     * run at normal priority): they take only the time nothing else in the
     * system wants, so on a host whose cores are busy (other processes, a
     * spinning loop) tiles arrive seconds late and the frames draw coarser
     * stand-ins (docs/streaming.md). */
    VF_PACK_LOADERS_BACKGROUND = 1u << 6
} vf_pack_flag;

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

/* ---- offline: voxelize terrain, render still frames (engine/offline.c) ---
 *
 * What `vfly voxelize`, `vfly render` and `vfly bench` use, and any host
 * that turns a terrain into volumes or renders one frame of it without
 * streaming a pack: a voxelizer over the caller's rasters, scenes of the
 * resulting tiles (or of a scene file's volumes), a prepared view of a
 * scene (the terrain surface maps and line-sweep grid its path needs, the
 * renderer's context) and frames of it. Everything lives in the engine's
 * arena; vf_engine_mark / vf_engine_rewind release what a loop made
 * (voxelized tiles, dense planes). vf_engine_render allocates nothing. */

/* Bookmarks the arena; vf_engine_rewind(e, m) frees everything the
 * offline calls took since (the scenes, views and tiles made after m are
 * then gone). Not with a pack or media loaded (the rewind is ignored). */
size_t vf_engine_mark(const vf_engine *e);
void vf_engine_rewind(vf_engine *e, size_t mark);

/* A caller's grid of samples: width x height x channels floats, channels
 * interleaved, row 0 the north row, NaN a void; optionally georeferenced
 * (then the voxelizer takes the post spacing from it). */
typedef struct vf_raster {
    const float *data;
    int width, height, channels;
    int georef;     /* 1: the fields below hold the georeference */
    int geographic; /* 1: bounds in degrees and dx, dy in arc seconds; 0: map units */
    double west, south, east, north, dx, dy;
} vf_raster;

typedef enum vf_lod_filter {
    VF_LOD_BOX = 0,  /* mean of the 2^k x 2^k block of posts (default) */
    VF_LOD_GAUSS,    /* Gaussian (sigma 2^k / 2) over a 2^(k+1)+1 window */
    VF_LOD_DECIMATE  /* the block's south-west post */
} vf_lod_filter;

#define VF_VOXELIZE_MAX_LOD 12
#define VF_VOXELIZE_MAX_RADIUS 8
#define VF_VOXELIZE_MAX_TILES 32768 /* tiles_x, tiles_y */

/* Volume texture modeling (docs/modeling.md). Zero means the default. */
typedef struct vf_voxelize_desc {
    const vf_raster *elev;       /* 1 channel, metres; required */
    const vf_raster *color;      /* NULL, 1 (grey) or >= 3 channels (RGB first), 0..255 */
    int tiles_x, tiles_y;        /* tiles across and up; 0 = 1 */
    int lod;                     /* level k: resolution / 2^k; 0..VF_VOXELIZE_MAX_LOD */
    vf_lod_filter lod_filter;
    double splat_sigma;          /* Gaussian sigma in voxels; 0 = hard fill (no splat) */
    int splat_radius;            /* footprint half-width in voxels; 0 = ceil(2 sigma) */
    int thin;                    /* 1: sparse thin sheet instead of dense columns */
    double zscale;               /* metres per voxel vertically; 0 = the post spacing */
    double exaggeration;         /* heights are multiplied by this; 0 = 1 */
    double spacing_x, spacing_y; /* metres per post; 0 = from the georeference, else 1 */
} vf_voxelize_desc;

typedef struct vf_voxelizer vf_voxelizer;

/* The voxelized grid of a voxelizer. */
typedef struct vf_voxelize_info {
    int tiles_x, tiles_y;
    int width, height;  /* posts of the level grid */
    double spacing[3];  /* metres per voxel: x, y, z */
} vf_voxelize_info;

/* Checks d and plans the terrain (one scan of the heights); the rasters
 * must outlive the voxelizer. VF_ERR_INVALID / VF_ERR_RANGE with a reason. */
vf_status vf_engine_voxelizer(vf_engine *e, const vf_voxelize_desc *d, vf_voxelizer **out,
                              vf_voxelize_info *info);

struct vf_volume; /* a voxel tile in the arena (internal) */

/* One voxel tile: voxel (i, j, k) covers x in [origin[0] + i sx, + sx), ... */
typedef struct vf_voxel_tile {
    int tx, ty;          /* tile index; ty = 0 is the southern row */
    int nx, ny, nz;
    double origin[3];    /* world position of voxel (0, 0, 0)'s minimum corner */
    double spacing[3];   /* metres per voxel */
    size_t stored;       /* voxels held (all of them when dense) */
    int dense;           /* 1: voxels holds every voxel, column (i, j) at
                            (j nx + i) nz, k upwards; 0: a thin sheet */
    const uint32_t *voxels; /* the stored voxels, RGBA8 (R low byte), density in alpha */
    const struct vf_volume *volume;
} vf_voxel_tile;

/* Arena bytes vf_voxelizer_scene will need for v (every tile's volume and
 * the largest tile's scratch), measured tile by tile (one scan of the
 * heights; nothing stays allocated): a host sizes its memory from this
 * before voxelizing steep or tall terrain, whose columns grow with the
 * height range. */
vf_status vf_voxelizer_bytes(vf_engine *e, const vf_voxelizer *v, size_t *bytes);

/* Voxelizes tile (tx, ty) into the arena (it stays until a rewind) on the
 * engine's pool. The result does not depend on the thread count. */
vf_status vf_voxelizer_tile(vf_engine *e, const vf_voxelizer *v, int tx, int ty,
                            vf_voxel_tile *out);

/* The tile as dense planes, from the arena: density nx * ny * nz bytes and
 * rgb 3 x as many, slice-major (x fastest, then y, then z: an SLC / TEX
 * file's order). A thin sheet's hidden voxels come out solid. */
vf_status vf_engine_tile_planes(vf_engine *e, const vf_voxel_tile *t, uint8_t **density,
                                uint8_t **rgb);

typedef struct vf_scene vf_scene;

/* Voxelizes every tile and places them as the terrain instances of a new
 * scene (default sun, no fog). On failure the arena is rewound. */
vf_status vf_voxelizer_scene(vf_engine *e, const vf_voxelizer *v, vf_scene **out);

/* Instance count of a scene, and tile i of a terrain scene (VF_ERR_RANGE
 * past the end). */
int vf_scene_count(const vf_scene *s);
vf_status vf_scene_tile(const vf_scene *s, int i, vf_voxel_tile *out);

/* Reads a named file of a scene: the bytes stay valid until close. msg
 * (256 bytes) says what failed; it is the error's whole message. */
typedef struct vf_file_io {
    vf_status (*open)(void *user, const char *path, const uint8_t **data, size_t *size,
                      char *msg);
    void (*close)(void *user, const uint8_t *data, size_t size);
    void *user;
} vf_file_io;

/* A scene file (`vfly-scene 1`, docs/formats.md) held in text[0, len):
 * its SLC / TEX volumes are read through io, named relative to path's
 * folder, and copied into the arena. Errors name path and the line. */
vf_status vf_engine_scene_file(vf_engine *e, const char *path, const char *text, size_t len,
                               const vf_file_io *io, vf_scene **out);

/* The terrain path of a frame. AUTO: the line sweep for the fast and
 * balanced presets without supersampling when the scene is terrain tiles
 * only, else the volume path. */
typedef enum vf_path {
    VF_PATH_AUTO = 0,
    VF_PATH_VOLUME,   /* ray casting the volumes */
    VF_PATH_SURFACE, /* rays against the terrain surface maps (surface_map) */
    VF_PATH_SWEEP     /* the terrain line sweep (docs/rendering.md) */
} vf_path;

typedef enum vf_interp {
    VF_INTERP_PRESET = 0, /* the quality preset's */
    VF_INTERP_NEAREST,
    VF_INTERP_TRILINEAR
} vf_interp;

/* vf_render_desc.flags: each marks a field as given (else the preset's or
 * the scene's) or turns a default off. */
typedef enum vf_render_flag {
    VF_RENDER_REFINE = 1u << 0,       /* refine holds the refinement steps */
    VF_RENDER_SWEEP_TOL = 1u << 1,    /* sweep_tol holds the sweep's tolerance */
    VF_RENDER_SWEEP_RECAST = 1u << 2, /* sweep_recast holds the silhouette re-cast */
    VF_RENDER_SUN = 1u << 3,          /* sun_az, sun_el replace the scene's sun */
    VF_RENDER_FOG = 1u << 4,          /* fog replaces the scene's fog */
    VF_RENDER_NO_SKIP = 1u << 5,      /* no empty-space skipping */
    VF_RENDER_CENTRAL_NORMALS = 1u << 6, /* central differences instead of cell gradients */
    VF_RENDER_FULL_RANGE = 1u << 7,   /* the camera's default far plane instead of one
                                         fitted to the scene's bounds */
    VF_RENDER_POSTS_VOXEL = 1u << 8   /* vf_engine_view_voxelizer: the sweep grid's posts
                                         from every tile's voxels instead of in closed
                                         form from the heights (docs/rendering.md) */
} vf_render_flag;

/* One frame of a scene. Zero means the default: the quality preset's
 * knobs, the scene's sun and fog, a view from the south looking north. */
typedef struct vf_render_desc {
    vf_scene *scene;     /* required */
    vf_path path;
    vf_quality quality;
    int width, height;   /* frame size (vf_engine_view: the largest it will render) */
    const double *eye, *look; /* world metres; both NULL = from the south of the scene's
                                 bounds, 12 % of its span above, looking north */
    const double *up;    /* NULL = 0, 0, 1 */
    double fov_deg;      /* vertical; 0 = 60 */
    int ssaa;            /* N x N samples per pixel, 1..8; 0 = the preset's */
    float step;          /* ray step, voxels; 0 = the preset's */
    vf_interp interp;
    int refine;          /* with VF_RENDER_REFINE: 0..64 */
    float sweep_spacing; /* line sweep: pixels between lines, 1..4; 0 = the preset's */
    int sweep_tol;       /* with VF_RENDER_SWEEP_TOL: 0..255 */
    int sweep_recast;    /* with VF_RENDER_SWEEP_RECAST: 0..255 */
    double sun_az, sun_el; /* with VF_RENDER_SUN: degrees */
    double fog;          /* with VF_RENDER_FOG: extinction per metre */
    uint32_t flags;      /* VF_RENDER_* */
} vf_render_desc;

typedef struct vf_view vf_view;

typedef struct vf_view_info {
    vf_path path;    /* the path prepared: AUTO and SWEEP resolved (VOLUME when the
                        scene is not terrain tiles only, or the sweep's buffer does
                        not fit; SURFACE when an asked sweep is unsupported) */
    double map_ms;   /* building the surface maps and sweep grid */
    char note[160];  /* why an asked sweep fell back to the surface path ("" else) */
} vf_view_info;

/* Prepares frames of d->scene up to d->width x d->height: applies d's sun
 * and fog to the scene, builds the surface maps and the line-sweep grid
 * d->path needs (the one pipeline `vfly render`, `vfly bench` and the
 * flythrough's resident mode share) and the renderer's context. */
vf_status vf_engine_view(vf_engine *e, const vf_render_desc *d, vf_view **out,
                         vf_view_info *info);

/* Voxelizes v and prepares a view of it in one call (d->scene is ignored;
 * *scene gets the scene). When d takes the line sweep (AUTO with fast or
 * balanced, or SWEEP, without supersampling) the sweep grid is built tile
 * by tile as each tile is voxelized, and only the voxels the sweep's side
 * faces shade from stay (those of the outermost two column rows or
 * columns): the same grid and images as vf_voxelizer_scene +
 * vf_engine_view, without every tile's volume resident at once. Such a
 * scene serves this view only (vf_engine_view and vf_scene_tile refuse it)
 * and the view renders the sweep only (other paths, --ssaa or another
 * threshold: VF_ERR_INVALID); info->map_ms then counts the voxelizing
 * too. Otherwise it is vf_voxelizer_scene + vf_engine_view. On failure the
 * arena is rewound. */
vf_status vf_engine_view_voxelizer(vf_engine *e, const vf_voxelizer *v, const vf_render_desc *d,
                                   vf_scene **scene, vf_view **out, vf_view_info *info);

typedef struct vf_render_stats {
    vf_path path;       /* the path the frame took */
    int instances, visible;
    uint64_t rays, steps, misses; /* primary samples, traversal steps, sky samples */
    double eye[3], look[3];       /* the camera used */
} vf_render_stats;

/* Renders one frame of the view's scene with d's knobs and camera into fb
 * (at most the view's size). d->path picks among what the view prepared
 * (AUTO: the view's own path; VOLUME is always there). d's sun and fog are
 * the view's (vf_engine_view applied them). Allocates nothing; the image
 * does not depend on the thread count. st may be NULL. */
vf_status vf_engine_render(vf_engine *e, vf_view *v, const vf_render_desc *d,
                           const vf_framebuffer *fb, vf_render_stats *st);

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

/* ---- warm start: a view's tiles loaded before its first frame ----------
 * (engine/frame.c, engine/stream_plan.c; docs/embedding.md) */

typedef struct vf_warm_stats {
    uint32_t wanted;   /* tiles the next frame's plan draws at their wanted levels */
    uint32_t resident; /* of those, resident when the call began */
    uint32_t ready;    /* of those, resident when it returned (ready + failed +
                          skipped = wanted when it did not time out) */
    uint32_t failed;   /* of those, failed to load (vf_engine_error has no message:
                          vf_frame_stats.last_error has the load's) */
    uint32_t skipped;  /* of those, not requested: the ring had no slot left */
    uint32_t ancestors; /* coarser tiles of the view's fallback chain (the wanted
                           tiles' ancestors) that were not resident: loaded first, so
                           a tile that goes missing later falls back one level there */
    uint32_t loaded;   /* tiles loaded while the call waited (what it returns) */
    int timed_out;     /* 1: timeout_ms passed with loads still queued or running
                          (they stay queued: the frames' loaders finish them) */
    double ms;         /* the call's time */
} vf_warm_stats;

/* Warm start (a flight's first view, a host that teleports the camera):
 * loads the tiles the next vf_engine_frame's plan draws for the camera of
 * vf_engine_set_camera and a width x height frame (the tiles at their
 * wanted levels, after their coarser ancestors; not the look-ahead's),
 * nearest first, and waits for
 * them: the calling thread loads beside the loader threads, at its own
 * priority (they may be at background priority), or runs the loads
 * itself with loaders = 0. It returns when they are loaded, when the ring
 * has no slot left for the rest (skipped), or after timeout_ms (> 0; the
 * load in progress on the calling thread ends first). Then the first frame
 * draws them with no coarser stand-in when they fit the ring. Resident
 * mode: nothing to load (wanted = ready = the pinned tiles). Between
 * frames, from the engine's thread; allocates nothing. VF_ERR_INVALID
 * without a pack or a camera, for a size outside 1x1 .. max_width x
 * max_height or a timeout that is not > 0. st may be NULL. */
vf_status vf_engine_warm(vf_engine *e, int width, int height, double timeout_ms,
                         vf_warm_stats *st);

/* ---- streaming counters: what the flight asked of the loaders ----------
 * (engine/stream_plan.c; docs/streaming.md) */

typedef struct vf_stream_counters {
    uint64_t loaded;        /* tiles loaded (vf_frame_stats.tiles_loaded) */
    uint64_t wanted;        /* tiles the frames' plans wanted at their levels that were
                               not resident as they came into the view (were not wanted
                               by the frame before): the loads the view demanded */
    uint64_t wanted_frames; /* sum over frames of the wanted tiles drawn neither by
                               themselves nor by finer resident ones (a stand-in drew
                               them, or nothing) */
    uint64_t prefetched;    /* loads hinted through vf_pack_desc.prefetch */
} vf_stream_counters;

/* Totals since vf_engine_load_pack (loaded counts its own loads too; in
 * resident mode nothing is wanted after load); all 0 without a pack.
 * Allocates nothing. */
vf_status vf_engine_stream_counters(const vf_engine *e, vf_stream_counters *out);

#ifdef __cplusplus
}
#endif
#endif
