/* frame — the embedding API's flythrough calls: load a pack, set the camera,
 * render a frame within a budget (vfly.h).
 *
 * vf_engine_load_pack carves, once, from the engine arena: the pack index,
 * the renderer's context, a low-resolution frame for the budget's resolution
 * scale, a per-frame arena (the scene's instance table, rewound every
 * frame), and the streamer (loader scratch + the tile ring, which takes
 * what is left unless ring_bytes says otherwise). vf_engine_frame then
 * allocates nothing: plan (stream) -> the drawn tiles' surface maps
 * (surface path: struct copies into the per-frame arena; the loaders built the
 * maps into the slots) -> render -> bilinear upscale -> unpin -> inline
 * load chunks in the frame's slack (loaders = 0, run_slices) -> budget
 * update. vf_engine_frame_complete (offline movies) plans until every wanted
 * tile is resident, waiting for the loads between plans, and renders at
 * ladder step 0 (plan_complete). The upscale is upscale.c, the swept
 * frames' ladder budget.c (sweep_ladder), resident mode's setup and
 * calibration resident.c.
 *
 * Resident mode (vf_pack_desc.resident, default auto): when the pack's
 * finest level fits the ring next to the pinned top level and is at most
 * VF_RESIDENT_MAX_POSTS posts, load_pack also loads every level-0 tile
 * (blocking, like the top level), pins them for the engine's life,
 * assembles one static scene of them and builds their line-sweep grid
 * (resident_setup) once from the engine arena; every frame then
 * renders that scene with render_opts.sweep (no planning, no loads; the
 * budget's resolution scale still applies). Anything that refuses (ring
 * too small, a tile that fails to load, the sweep's VF_ERR_UNSUPPORTED,
 * its arena share) falls back to the streamed path, once, at load time
 * (vf_terrain_info.resident_why says why). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "budget.h"
#include "camera.h"
#include "engine_internal.h"
#include "pack.h"
#include "plat.h"
#include "render.h"
#include "render_sweep.h"
#include "resident.h"
#include "stream.h"
#include "upscale.h"
#include "media.h"
#include "render_media.h"

typedef struct fly_state {
    pack_info pi;
    pack_entry *index;
    vf_read_fn read;
    vf_prefetch_fn prefetch;
    void *user;
    stream *st;
    render_ctx *rc;
    arena frame;
    uint8_t *low; /* max_w * max_h * 3 */
    uint32_t *xmap; /* max_w: the upscale's source column (byte offset << 8 | weight) */
    uint16_t *hrows; /* per worker 2 x max_w x 3: horizontally upscaled source rows */
    int max_w, max_h;
    int loaders;
    int surface; /* 1: render through the tiles' surface maps */
    int tile_sweep;  /* 1: streamed tiles carry sweep grids; their frames are swept */
    uint32_t max_loads;
    camera cam;
    double vel[3];
    int have_cam;
    budget bud;
    vf_quality quality;
    double chunk_ms[STREAM_CHUNK_KINDS]; /* inline loads: smoothed cost of each chunk kind */
    int slice_waits; /* frames since the last one with a chunk, while loads wait */
    /* resident mode */
    int resident;          /* 1: frames render rscene through rsweep */
    scene rscene;          /* the pinned level-0 tiles' instances */
    surface_map *rhf;      /* their surface maps */
    render_sweep *rsweep;  /* their line-sweep grid */
    char why[160];         /* why resident mode was refused ("" when not tried or on) */
    double calib_ms;       /* load-time sweep time of a full max_w x max_h frame (worst view) */
    float sweep_costs[BUDGET_STEPS]; /* the sweep ladder's costs (bud.cost when resident) */
    /* media (media.c): the ladder's first MEDIA_STEPS steps coarsen the media
     * samples before any terrain knob (media_ladder) */
    const float *terrain_cost;       /* bud.cost without media */
    float media_costs[BUDGET_MAX_STEPS]; /* bud.cost while media are live */
    int media_on;                    /* the ladder in use is the media one */
    double media_ms_full, terrain_ms_full; /* smoothed, scaled to step 0 */
    double media_step_ms;  /* the guard's media pass ms per march step (smoothed) */
    double post_ms;        /* smoothed: the frame's own work after the media pass */
} fly_state;

/* Inline loads (loaders = 0) use the frame's slack: chunks run after the
 * frame while the frame + the next chunk's expected cost stays under
 * SLICE_FILL x budget. The first chunk of a frame runs when it is expected
 * to fit the budget, or after SLICE_WAIT frames with work pending and no
 * chunk (progress even when the render fills the budget; such a frame can
 * miss, and is counted). The controller steers by the frame's own time
 * plus that first chunk; misses count the whole time, chunks included. */
#define SLICE_FILL 0.80
#define SLICE_WAIT 8

static vf_status read_tramp(void *user, uint64_t off, void *buf, size_t len, vf_err *e)
{
    fly_state *f = user;
    vf_status s = f->read(f->user, off, buf, len);
    if (s != VF_OK)
        return err_set(e, s, "pack read of %zu bytes at %llu failed (%s)", len,
                       (unsigned long long)off, vf_status_str(s));
    return VF_OK;
}

static void prefetch_tramp(void *user, uint64_t off, size_t len)
{
    fly_state *f = user;
    f->prefetch(f->user, off, len);
}

void frame_shutdown(vf_engine *e)
{
    if (e && e->fly && e->fly->st) {
        stream_destroy(e->fly->st);
        e->fly->st = NULL;
    }
}

/* Ring slots for the pack: d->ring_bytes' worth, or what is left of the
 * arena (`left`, minus `reserve`) after the fixed parts, which themselves
 * grow with the slot count (renderer instances, plan lists): iterate. Then
 * not more than the view can use (at least `want`). */
static uint32_t ring_slots(const fly_state *f, const vf_pack_desc *d, stream_desc *sd,
                           size_t left, int workers, int sweep, size_t reserve, uint32_t want)
{
    size_t slot_bytes = stream_slot_bytes(&f->pi, sd->tile_sweep);
    left = left > reserve ? left - reserve : 0;
    uint32_t slots = 0;
    if (d->ring_bytes) {
        size_t n = d->ring_bytes / (slot_bytes + 256);
        slots = (uint32_t)(n > 4096 ? 4096 : n);
    } else {
        size_t guess = left / (slot_bytes + 256);
        for (int it = 0; it < 4; it++) {
            uint32_t g = (uint32_t)(guess > 4096 ? 4096 : guess < 1 ? 1 : guess);
            sd->slots = g;
            render_desc gd = {.max_w = f->max_w, .max_h = f->max_h, .max_instances = (int)g,
                              .workers = workers, .sweep = sweep};
            size_t fixed = stream_fixed_bytes(sd) + render_ctx_bytes(&gd) +
                           (size_t)f->max_w * f->max_h * 3 + (size_t)f->max_w * 4 + 64 +
                           (size_t)(g + 1) * sizeof(scene_inst) +
                           stream_frame_hf_bytes(g + 1) +
                           (sd->tile_sweep ? stream_frame_sweep_bytes(&f->pi, g + 1) : 0) +
                           (64u << 10);
            guess = left > fixed ? (left - fixed) / (slot_bytes + 256) : 0;
        }
        slots = (uint32_t)(guess > 4096 ? 4096 : guess);
    }
    if (!d->ring_bytes) {
        /* Not more than the view can use: every tile of a small pack, or a
         * bound on one view's tiles (each wanted tile spans about tile *
         * lod_px pixels; x levels for the fallback chain, x 2 for look-ahead
         * and the LRU's reuse), so the arena high-water mark reports what the
         * flight needs, not the whole block. Resident mode wants the finest
         * level besides the top. */
        const pack_info *pi = &f->pi;
        double lp = d->lod_px > 0 ? d->lod_px : 2;
        double span = pi->tile * lp / 2;
        uint32_t top = pi->tx[pi->levels - 1] * pi->ty[pi->levels - 1];
        double bound = top + 16 + 2.0 * pi->levels * (ceil(f->max_w / span) + 2) *
                                      (ceil(f->max_h / span) + 2);
        bound = bound < want ? want : bound;
        uint32_t cap = pi->tile_count + 4;
        if (bound < cap)
            cap = (uint32_t)bound;
        if (slots > cap)
            slots = cap;
    }
    return slots;
}

/* The finest step predicted to render a w x h frame in CALIB_TARGET x
 * budget_ms from the calibration (resident.c; 0 without one). */
static int calibrated_step(const fly_state *f, int w, int h, double budget_ms)
{
    return resident_step(f->calib_ms, &f->bud, w, h, f->max_w, f->max_h, budget_ms);
}

/* Loads a pack: validates its header and index, sizes the ring and the
 * render scratch from the pack and d, starts the streamer and decides
 * resident mode. One function of ~150 lines because every step's sizes
 * feed the next and a failure at any step rewinds the same arena mark. */
vf_status vf_engine_load_pack(vf_engine *e, const vf_pack_desc *d)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!d || !d->read)
        return err_set(&e->err, VF_ERR_INVALID, "load pack: a read callback is required");
    if (e->fly)
        return err_set(&e->err, VF_ERR_INVALID, "load pack: this engine already has a pack");
    arena *a = &e->root;
    arena_mark m0 = arena_get_mark(a);
    fly_state *f = arena_push_zero(a, sizeof *f, 64);
    if (!f)
        return err_set(&e->err, VF_ERR_NOMEM, "load pack: %s", a->error);
    f->read = d->read;
    f->prefetch = d->prefetch;
    f->user = d->user;
    f->max_w = d->max_width > 0 ? d->max_width : 1920;
    f->max_h = d->max_height > 0 ? d->max_height : 1080;
    f->loaders = d->loaders;
    f->max_loads = d->max_loads ? d->max_loads : 8;
    f->quality = e->cfg.quality;
    f->surface = !(d->flags & VF_PACK_VOLUME_PATH);
    vf_err *er = &e->err;
    uint8_t hdr[PACK_HEADER_BYTES];
    vf_status s = read_tramp(f, 0, hdr, sizeof hdr, er);
    if (s == VF_OK)
        s = pack_read_header(hdr, sizeof hdr, 0, &f->pi, er);
    if (s != VF_OK)
        goto fail;
    f->index = arena_push_array(a, f->pi.tile_count, sizeof(pack_entry), 64);
    if (!f->index) {
        s = err_set(er, VF_ERR_NOMEM, "load pack: index: %s", a->error);
        goto fail;
    }
    {
        arena_mark mr = arena_get_mark(a);
        size_t raw_len = (size_t)f->pi.tile_count * PACK_ENTRY_BYTES;
        uint8_t *raw = arena_push(a, raw_len, 64);
        if (!raw) {
            s = err_set(er, VF_ERR_NOMEM, "load pack: index: %s", a->error);
            goto fail;
        }
        s = read_tramp(f, f->pi.index_offset, raw, raw_len, er);
        if (s == VF_OK)
            s = pack_read_index(&f->pi, raw, raw_len, f->index, er);
        arena_rewind(a, mr);
        if (s != VF_OK)
            goto fail;
    }
    stream_desc sd = {.pi = &f->pi,
                      .index = f->index,
                      .read = read_tramp,
                      .read_user = f,
                      .loaders = d->loaders,
                      .loader_priority = (d->flags & VF_PACK_LOADERS_BACKGROUND) == 0,
                      .loader_gate = d->flags & VF_PACK_NO_LOADER_GATE ? -1 : 0,
                      .max_requests = f->max_loads,
                      .lod_px = d->lod_px,
                      .no_ready = (d->flags & VF_PACK_NO_READY) != 0,
                      .prefetch = d->prefetch ? prefetch_tramp : NULL};
    if (f->surface) {
        render_opts po;
        render_opts_preset(&po, f->quality);
        sd.hf_threshold = po.threshold; /* the maps must match the frames' threshold */
    }
    /* Resident mode is a candidate when the surface maps are on and the
     * finest level is small enough; it needs the finest level's tiles in
     * the ring besides the pinned top level. */
    const pack_info *pi = &f->pi;
    uint32_t top = pi->tx[pi->levels - 1] * pi->ty[pi->levels - 1], n0 = 0;
    for (uint32_t i = 0; i < pi->tx[0] * pi->ty[0]; i++)
        n0 += !(f->index[pack_tile_id(pi, 0, i % pi->tx[0], i / pi->tx[0])].flags &
                PACK_TILE_VOID);
    uint64_t posts0 = (uint64_t)pi->width * pi->height;
    int cand = !(d->flags & VF_PACK_NO_RESIDENT) && f->surface && posts0 <= VF_RESIDENT_MAX_POSTS;
    if (!(d->flags & VF_PACK_NO_RESIDENT) && !cand)
        snprintf(f->why, sizeof f->why, "%s",
                 f->surface ? "the finest level is over VF_RESIDENT_MAX_POSTS posts"
                             : "surface maps are off");
    /* Streamed frames are swept through the tiles' own grids (built by the
     * loaders) when the maps are on and resident mode is not a candidate. */
    const int tile_grids = f->surface && !(d->flags & VF_PACK_NO_TILE_SWEEP);
    sd.tile_sweep = f->tile_sweep = tile_grids && !cand;
    uint32_t need = (pi->levels > 1 ? top : 0) + n0 + 4;
    size_t reserve = (size_t)posts0 * RESIDENT_BYTES_PER_POST +
                     (size_t)n0 * RESIDENT_BYTES_PER_TILE + (64u << 10);
    size_t media_res = media_attach_bytes(e, 4097, f->max_w, f->max_h); /* media.c's scratch, after the ring */
    size_t left0 = arena_free_bytes(a) > media_res ? arena_free_bytes(a) - media_res : 0;
    uint32_t slots = ring_slots(f, d, &sd, left0, (int)pool_width(e->pool),
                                cand || f->tile_sweep, cand ? reserve : 0, cand ? need : 0);
    if (cand && slots < need) {
        snprintf(f->why, sizeof f->why, "%u ring slots fit, the finest level needs %u", slots,
                 need);
        cand = 0;
        sd.tile_sweep = f->tile_sweep = tile_grids;
        slots = ring_slots(f, d, &sd, left0, (int)pool_width(e->pool), f->tile_sweep, 0, 0);
    }
    sd.slots = slots;
    render_desc rd = {.max_w = f->max_w,
                      .max_h = f->max_h,
                      .max_instances = (int)(slots ? slots : 1),
                      .workers = (int)pool_width(e->pool),
                      .sweep = cand || f->tile_sweep};
    arena_mark frame_mem = arena_get_mark(a);
    s = render_ctx_create(a, &rd, &f->rc, er);
    if (s == VF_OK)
        s = media_attach(e, a, rd.max_instances, f->max_w, f->max_h, er);
    if (s != VF_OK)
        goto fail;
    f->low = arena_push(a, (size_t)f->max_w * f->max_h * 3, 64);
    f->xmap = arena_push_array(a, (size_t)f->max_w, sizeof(uint32_t), 64);
    f->hrows = arena_push_array(a, (size_t)pool_width(e->pool) * 2 * (size_t)f->max_w * 3,
                                sizeof(uint16_t), 64);
    if (!f->low || !f->xmap || !f->hrows) {
        s = err_set(er, VF_ERR_NOMEM, "load pack: frame buffer: %s", a->error);
        goto fail;
    }
    size_t frame_bytes =
        (size_t)(slots + 1) * sizeof(scene_inst) + stream_frame_hf_bytes(slots + 1) +
        (f->tile_sweep ? stream_frame_sweep_bytes(&f->pi, slots + 1) : 0) + 4096;
    s = arena_sub(a, &f->frame, frame_bytes, "frame", er);
    /* what every frame writes (the render context with the sweep's sample
     * buffer, the low-resolution frame, the frame arena): committed now,
     * or the first frame pays the page faults (measured: 2.7-3x a normal
     * frame in the streamed flight) */
    if (s == VF_OK)
        arena_prefault(a, frame_mem, arena_get_mark(a));
    if (s == VF_OK)
        s = stream_create(a, &sd, &f->st, er);
    if (s == VF_OK)
        s = stream_prime(f->st, er);
    if (s != VF_OK) {
        if (f->st)
            stream_destroy(f->st);
        goto fail;
    }
    if (cand)
        f->resident = resident_setup(f->st, a, f->max_w, f->max_h, &f->rscene, &f->rhf, &f->rsweep,
                                     f->why);
    if (f->resident)
        f->calib_ms = resident_calibrate(&f->pi, f->quality, f->rc, e->pool, &f->rscene, f->rhf,
                                         f->rsweep, f->low, f->max_w, f->max_h);
    budget_init(&f->bud, 1000.0 / 60);
    if (f->resident || f->tile_sweep) { /* swept frames walk the sweep's own ladder */
        sweep_cost(f->sweep_costs);
        f->bud.cost = f->sweep_costs;
    }
    f->terrain_cost = f->bud.cost;
    /* the loads this call waited for are done: from here loaders yield to frames */
    stream_loaders_to_background(f->st);
    e->fly = f;
    return VF_OK;
fail:
    arena_rewind(a, m0);
    return s;
}

const scene *frame_resident_scene(const vf_engine *e, camera *cam)
{
    if (!e || !e->fly || !e->fly->resident)
        return NULL;
    if (cam)
        *cam = e->fly->cam;
    return &e->fly->rscene;
}

vf_status vf_engine_terrain(const vf_engine *e, vf_terrain_info *o)
{
    if (!e || !o || !e->fly)
        return VF_ERR_INVALID;
    const pack_info *pi = &e->fly->pi;
    memset(o, 0, sizeof *o);
    o->width_m = pi->width * pi->spacing_x;
    o->height_m = pi->height * pi->spacing_y;
    o->hmin = pi->hmin;
    o->hmax = pi->hmax;
    o->levels = (int)pi->levels;
    o->tiles = pi->tile_count;
    o->tile_posts = pi->tile;
    o->slots = stream_slot_count(e->fly->st);
    o->slot_bytes = stream_slot_bytes(pi, e->fly->tile_sweep);
    o->resident = e->fly->resident;
    snprintf(o->resident_why, sizeof o->resident_why, "%s", e->fly->why);
    return VF_OK;
}

vf_status vf_engine_set_camera(vf_engine *e, const double eye[3], const double fwd[3],
                               const double up[3], double fov_deg, const double vel[3])
{
    if (!e)
        return VF_ERR_INVALID;
    if (!e->fly)
        return err_set(&e->err, VF_ERR_INVALID, "set camera: no pack loaded");
    double look[3] = {eye[0] + fwd[0], eye[1] + fwd[1], eye[2] + fwd[2]};
    camera c;
    vf_status s = camera_look_at(&c, eye, look, up, fov_deg, &e->err);
    if (s != VF_OK)
        return s;
    e->fly->cam = c;
    e->fly->have_cam = 1;
    for (int i = 0; i < 3; i++)
        e->fly->vel[i] = vel && isfinite(vel[i]) ? vel[i] : 0;
    return VF_OK;
}

static void upscale(fly_state *f, pool *p, int lw, int lh, const vf_framebuffer *fb)
{
    frame_upscale(f->low, lw, lh, fb, f->xmap, f->hrows, p);
}

/* The size a frame of w x h renders (and plans) at, at resolution scale
 * res (the ladder step's; frame_run, vf_engine_warm). */
static void plan_size(float res, int w, int h, int *rw, int *rh)
{
    *rw = (int)lround(w * (double)res);
    *rh = (int)lround(h * (double)res);
    *rw = *rw < 8 ? (w < 8 ? w : 8) : *rw;
    *rh = *rh < 8 ? (h < 8 ? h : 8) : *rh;
}

/* Returns the time of the first chunk: it runs when it is expected to fit
 * the budget, or after SLICE_WAIT frames without one (progress when the
 * render fills the budget; such a frame can miss, and is counted); the
 * rest only fill the slack up to SLICE_FILL x budget. */
static double run_slices(fly_state *f, uint64_t t0, double budget_ms)
{
    double fill = budget_ms * SLICE_FILL, forced = 0.0;
    for (int first = 1;; first = 0) {
        stream_chunk k = stream_next_chunk(f->st);
        if (k == STREAM_CHUNK_NONE)
            return forced;
        uint64_t c0 = plat_now_ns();
        double at = (double)(c0 - t0) / 1e6;
        if (first && at + f->chunk_ms[k] > budget_ms && f->slice_waits < SLICE_WAIT) {
            f->slice_waits++;
            return 0.0;
        }
        if (first)
            f->slice_waits = 0;
        if (!first && at + f->chunk_ms[k] > fill)
            return forced;
        stream_slice(f->st, 1, NULL);
        double c = (double)(plat_now_ns() - c0) / 1e6;
        /* smoothed, but a slower chunk raises the estimate at once */
        f->chunk_ms[k] = c > f->chunk_ms[k] ? c : f->chunk_ms[k] + 0.125 * (c - f->chunk_ms[k]);
        if (first)
            forced = c;
    }
}

/* Complete frames (vf_engine_frame_complete): plans the view until every
 * wanted tile is resident, waiting for the loads (stream_drain) between
 * plans; the last plan's scene is the frame's. VF_ERR_IO when a wanted tile
 * failed to load, VF_ERR_BUSY when a plan can claim nothing more and tiles
 * are still missing (the ring cannot hold the view). */
static vf_status plan_complete(vf_engine *e, fly_state *f, const stream_view *v, scene *sc,
                               stream_stats *ss)
{
    uint64_t errs0 = 0;
    for (int first = 1;; first = 0) {
        arena_rewind(&f->frame, 0);
        vf_status ps = stream_begin_frame(f->st, v, &f->frame, sc, ss, &e->err);
        if (ps != VF_OK)
            return ps;
        if (first)
            errs0 = ss->load_errors;
        if (ss->fallback == 0 && ss->missing == 0 && ss->finer == 0) /* every tile its own */
            return VF_OK;
        stream_end_frame(f->st);
        int stuck = ss->requested == 0 && ss->loading == 0;
        if (ss->load_errors > errs0 || (stuck && ss->load_errors > 0))
            return err_set(&e->err, VF_ERR_IO, "complete frame: a tile failed to load: %s",
                           ss->last_error);
        if (stuck)
            return err_set(&e->err, VF_ERR_BUSY,
                           "complete frame: the view's %u tiles do not fit the ring at once "
                           "(%u slots); give the engine more memory",
                           ss->needed, stream_slot_count(f->st));
        stream_drain(f->st);
    }
}

/* Media on the budget ladder: while media are live, step 1 doubles the
 * media sample spacing and step 2 also their ray spacing
 * (render_opts.media_res; media levels 1, 2) at full terrain quality, and
 * step s > MEDIA_STEPS is the terrain ladder's step s - MEDIA_STEPS with
 * the media at level MEDIA_STEPS: the ladder is MEDIA_STEPS steps longer
 * (bud.max_step), so every terrain step stays in reach. When media become
 * live at a terrain step above 0 the step moves MEDIA_STEPS down (the
 * terrain keeps its step, the media start at their coarsest level and are
 * given quality back as the frames allow; at step 0 both ladders agree);
 * when the last one goes, the step is the terrain's.
 * The controller's cost
 * model (bud.cost, media_costs) splits a frame into its terrain part (the
 * terrain ladder's costs) and its media part, res^2 x (level 1: MEDIA_FIXED
 * + (1 - MEDIA_FIXED) / 2, the terrain depth under the media not shrinking
 * with the sample spacing; level 2: a quarter of that), each smoothed from the measured media pass and
 * scaled back to step 0. */
#define MEDIA_STEPS 2
#define MEDIA_GUARD_EMA 0.25
/* The flight's media samples are this many times the preset's
 * render_opts.media_step apart (balanced: 4 voxels instead of 2): measured
 * 51.39 dB against the reference for 51.41 at the preset's spacing
 * (bench_media), for half the samples. */
#define MEDIA_FLIGHT_STEP 2.0f
#define MEDIA_LADDER (BUDGET_STEPS + MEDIA_STEPS)
_Static_assert(MEDIA_LADDER <= BUDGET_MAX_STEPS, "the media ladder fits the budget");
#define MEDIA_FIXED 0.3
#define MEDIA_EMA 0.1

/* Ladder step `step`'s knobs: media live take the first MEDIA_STEPS
 * (*mlevel, their level), the terrain the rest (*tstep); swept frames take
 * the sweep's own ladder step (*ss; NULL otherwise) and its resolution. */
static budget_knobs step_knobs(const fly_state *f, int step, int mlive, int *mlevel, int *tstep,
                               const sweep_step **ss)
{
    *mlevel = mlive ? (step < MEDIA_STEPS ? step : MEDIA_STEPS) : 0;
    *tstep = step - *mlevel;
    budget_knobs k = budget_knobs_at(*tstep);
    *ss = NULL;
    if (f->resident || f->tile_sweep) {
        /* swept frames: the sweep's own ladder (wider lines first, at full
         * resolution, where no upscale is paid) */
        int si = *tstep < 0 ? 0 : (*tstep >= BUDGET_STEPS ? BUDGET_STEPS - 1 : *tstep);
        *ss = &sweep_ladder[si];
        k.res_scale = (*ss)->res_scale;
    }
    return k;
}

static double terrain_res(const fly_state *f, int ts)
{
    ts = ts < 0 ? 0 : (ts >= BUDGET_STEPS ? BUDGET_STEPS - 1 : ts);
    return f->resident || f->tile_sweep ? sweep_ladder[ts].res_scale
                                         : budget_knobs_at(ts).res_scale;
}

/* The media knobs of a level: the sample spacing's and the ray grid's
 * multipliers. Levels 0..MEDIA_STEPS are the ladder's (x1, x1; x2, x1;
 * x2, x2); the guard's alone: MEDIA_GUARD_FINE (x4, x1) and
 * MEDIA_GUARD_COARSE (x4, x4). */
#define MEDIA_GUARD_FINE 3
#define MEDIA_GUARD_COARSE 4
static void media_level(int level, float *step_mul, int *res_mul)
{
    *step_mul = level >= MEDIA_GUARD_FINE ? 4.0f : (level >= 1 ? 2.0f : 1.0f);
    *res_mul = level == MEDIA_GUARD_COARSE ? 4 : (level == 2 ? 2 : 1);
}

/* The controller's media cost of a level at terrain step ts, relative to
 * level 0 at step 0: res^2 x (MEDIA_FIXED + (1 - MEDIA_FIXED) / spacing) /
 * rays^2 (the terrain depth under the media not shrinking with the
 * spacing). */
static double media_part(const fly_state *f, int ts, int level)
{
    double r = terrain_res(f, ts);
    float sm;
    int rm;
    media_level(level, &sm, &rm);
    return r * r * (MEDIA_FIXED + (1.0 - MEDIA_FIXED) / sm) / ((double)rm * rm);
}

/* The guard's march model: the steps (terrain traversal + media samples)
 * of the pass at `level` from the probe est (render_media_estimate, cast
 * at the sample spacing of level `from`), R the level's ray grid spacing
 * in pixels:
 *   area x ray x (MEDIA_GRID_RAYS x hit / R^2 + MEDIA_CUT_RAYS x cut x (R / 4)^1.5)
 * the grid's rays, and the pixels that cast their own ray because the
 * terrain cuts the media at depths their grid samples do not share (a
 * ridge inside a cloud): a coarser grid puts more of them in such cells
 * (at the bundled flight's pose 92, the same spacing at R 2, 4, 8: 0.25,
 * 0.62, 2.41 M steps). ray: a probe's mean steps, its media samples scaled
 * with the spacing. The coefficients at R 4 are the upper values of
 * least-squares fits to the pass's steps over the bundled flight (0.08-0.28
 * and 0.45-0.65, which under-predict its heaviest passes by up to 2.2x). */
#define MEDIA_GRID_RAYS 0.3
#define MEDIA_CUT_RAYS 1.0
static double media_march(const render_media_est *est, int from, int level, int base_res)
{
    float sf, sl;
    int rf, rl;
    media_level(from, &sf, &rf);
    media_level(level, &sl, &rl);
    double ray = est->terrain_steps + est->media_steps * sf / sl;
    double R = (double)base_res * rl, q = R / 4.0;
    return est->area * ray *
           (MEDIA_GRID_RAYS * est->hit / (R * R) + MEDIA_CUT_RAYS * est->cut * q * sqrt(q));
}

/* The media guard (per frame, beside the controller): when the frame so far
 * (at_ms) + the media pass expected at `level` (media_step_ms x the march
 * model's steps, media_march) + the work after it (post_ms) would pass
 * MEDIA_GUARD x budget, this frame's media take the first coarser level
 * that fits, of the ladder's, then MEDIA_GUARD_FINE and MEDIA_GUARD_COARSE
 * (which of those two is cheaper depends on the view: the fine grid where
 * the terrain cuts the media, the coarse one elsewhere), or, when none
 * fits, the one predicted cheapest. A medium that suddenly fills the view
 * (the camera flying into a plume) or a ridge that cuts a cloud is paid
 * for by the media, not by a missed frame, before the controller's
 * smoothed time can react. Never on complete frames; a guard level is
 * reported in vf_frame_stats.media_step. */
#define MEDIA_GUARD 0.9
/* the probe is skipped when the pass at this many steps a pixel of the
 * frame would fit (the bundled flight's heaviest pass: 4.6) */
#define MEDIA_MAX_SPP 8.0
/* a pass of fewer steps moves media_step_ms less, in proportion (there
 * the pass's fixed set-up dominates); the first pass sets it */
#define MEDIA_FIT_STEPS 10000
static int media_guard(const fly_state *f, int level, const render_media_est *est, int base_res,
                       double at_ms, double budget_ms)
{
    if (!(f->media_step_ms > 0) || !(est->area > 0))
        return level;
    const int from = level;
    const double room = MEDIA_GUARD * budget_ms - at_ms - f->post_ms;
    double best_ms = f->media_step_ms * media_march(est, from, level, base_res);
    if (best_ms <= room)
        return level;
    int best = level;
    for (int l = level + 1; l <= MEDIA_GUARD_COARSE; l++) {
        double ms = f->media_step_ms * media_march(est, from, l, base_res);
        if (ms <= room)
            return l;
        if (ms < best_ms) {
            best_ms = ms;
            best = l;
        }
    }
    return best;
}

static void media_costs_update(fly_state *f, int ts, int level, double own_ms, double media_ms)
{
    budget tb = f->bud;
    tb.cost = f->terrain_cost;
    tb.max_step = BUDGET_STEPS - 1;
    if (own_ms > 0 && media_ms >= 0 && media_ms <= own_ms) {
        double mf = media_ms / media_part(f, ts, level);
        double tf = (own_ms - media_ms) / budget_step_cost(&tb, ts);
        if (f->terrain_ms_full > 0) {
            f->media_ms_full += MEDIA_EMA * (mf - f->media_ms_full);
            f->terrain_ms_full += MEDIA_EMA * (tf - f->terrain_ms_full);
        } else {
            f->media_ms_full = mf;
            f->terrain_ms_full = tf;
        }
    }
    double M = f->media_ms_full, T = f->terrain_ms_full;
    for (int s = 0; s < MEDIA_LADDER; s++) {
        int lv = s < MEDIA_STEPS ? s : MEDIA_STEPS, t = s - lv;
        double c = T + M > 0 ? (T * budget_step_cost(&tb, t) + M * media_part(f, t, lv)) / (T + M)
                             : budget_step_cost(&tb, t);
        f->media_costs[s] = (float)c;
    }
}

static vf_status frame_run(vf_engine *e, const vf_framebuffer *fb, double budget_ms,
                           vf_frame_stats *st, int complete)
{
    fly_state *f = e->fly;
    if (!f || !f->have_cam)
        return err_set(&e->err, VF_ERR_INVALID, "frame: load a pack and set a camera first");
    if (!fb || !fb->rgb || fb->width < 1 || fb->height < 1 || fb->width > f->max_w ||
        fb->height > f->max_h || fb->stride < (size_t)fb->width * 3)
        return err_set(&e->err, VF_ERR_INVALID, "frame: buffer %dx%d (max %dx%d)",
                       fb ? fb->width : 0, fb ? fb->height : 0, f->max_w, f->max_h);
    if (!(budget_ms > 0) || !isfinite(budget_ms))
        return err_set(&e->err, VF_ERR_INVALID, "frame: budget %g ms", budget_ms);
    if (f->bud.budget_ms != budget_ms) {
        int step = f->bud.step;
        f->bud.budget_ms = budget_ms;
        f->bud.step = step;
    }
    const int mlive = media_live(e) > 0;
    if (mlive && !(f->terrain_ms_full > 0))
        media_costs_update(f, 0, 0, 0, 0);
    if (mlive != f->media_on) { /* the other ladder, at the same terrain step */
        int st0 = f->bud.step;
        int on = st0 > 0 ? st0 + MEDIA_STEPS : 0;
        f->bud.step = mlive ? on : st0 - (st0 < MEDIA_STEPS ? st0 : MEDIA_STEPS);
        f->bud.max_step = mlive ? MEDIA_LADDER - 1 : BUDGET_STEPS - 1;
        f->bud.step = f->bud.step > f->bud.max_step ? f->bud.max_step : f->bud.step;
        f->bud.last_restored = -1;
        f->media_on = mlive;
    }
    f->bud.cost = mlive ? f->media_costs : f->terrain_cost;
    if (f->resident && f->bud.frames == 0 && !complete) /* bud.cost: the ladder in use */
        f->bud.step = calibrated_step(f, fb->width, fb->height, budget_ms);
    uint64_t t0 = plat_now_ns();
    int step = complete ? 0 : f->bud.step;
    int mlevel, tstep; /* the media's level, the terrain ladder's step */
    const sweep_step *sst;
    budget_knobs k = step_knobs(f, step, mlive, &mlevel, &tstep, &sst);
    render_opts o;
    render_opts_preset(&o, f->quality);
    o.step *= k.step_scale;
    if (sst) {
        float sp = (o.sweep_spacing > 0.0f ? o.sweep_spacing : 1.0f) * sst->spacing;
        o.sweep_spacing = sp < 4.0f ? sp : 4.0f;
        o.sweep_tol = o.sweep_tol > sst->tol ? o.sweep_tol : sst->tol;
    }
    int rw, rh;
    plan_size(k.res_scale, fb->width, fb->height, &rw, &rh);
    const scene *drawn = &f->rscene;
    scene sc;
    stream_stats ss;
    if (f->resident) {
        /* the static scene of the pinned finest level, swept */
        o.surface = f->rhf;
        o.sweep = f->rsweep;
    } else {
        stream_view v = {.cam = f->cam, .w = rw, .h = rh, .lod_bias = k.lod_bias};
        memcpy(v.vel, f->vel, sizeof v.vel);
        vf_status ps;
        if (complete) {
            memset(v.vel, 0, sizeof v.vel); /* no look-ahead: the loads this frame waits for */
            ps = plan_complete(e, f, &v, &sc, &ss);
        } else {
            arena_rewind(&f->frame, 0);
            ps = stream_begin_frame(f->st, &v, &f->frame, &sc, &ss, &e->err);
        }
        if (ps != VF_OK)
            return ps;
        if (f->surface) {
            surface_map *hf = NULL;
            ps = stream_frame_hf(f->st, &f->frame, &sc, &hf, &e->err);
            if (ps != VF_OK) {
                stream_end_frame(f->st);
                return ps;
            }
            o.surface = hf;
        }
        if (f->tile_sweep) {
            render_sweep_set *set = NULL;
            ps = stream_frame_sweep(f->st, &f->frame, &sc, &set, &e->err);
            if (ps != VF_OK) {
                stream_end_frame(f->st);
                return ps;
            }
            o.sweep_set = set; /* NULL (a tile without its grid): the ray path */
        }
        drawn = &sc;
    }
    media_scene_fog(e, f->resident ? &f->rscene : &sc); /* the height fog */
    render_stats rs = {0};
    uint64_t tr = plat_now_ns();
    int direct = rw == fb->width && rh == fb->height;
    vf_status s = render_frame(f->rc, e->pool, drawn, &f->cam, &o, direct ? fb->rgb : f->low, rw,
                               rh, direct ? fb->stride : (size_t)rw * 3, &rs, &e->err);
    /* media over the terrain, at the frame's resolution, before the upscale */
    int media_drawn = 0;
    uint64_t tm = plat_now_ns();
    const int base_res = o.media_res > 1 ? o.media_res : 1;
    double at_ms = (double)(tm - t0) / 1e6;
    render_media_est est = {0};
    /* the probe (the guard's input) unless even MEDIA_MAX_SPP steps a pixel
     * of the frame would fit */
    if (mlive && !complete && s == VF_OK &&
        !(f->media_step_ms > 0 && at_ms + f->post_ms + f->media_step_ms * MEDIA_MAX_SPP * rw * rh <
                                      MEDIA_GUARD * budget_ms)) {
        float sm;
        int rmul;
        media_level(mlevel, &sm, &rmul);
        s = media_estimate(e, f->rc, o.media_step * MEDIA_FLIGHT_STEP * sm, &est, &e->err);
    }
    const int glevel = mlive && !complete && s == VF_OK
                           ? media_guard(f, mlevel, &est, base_res, at_ms, budget_ms)
                           : mlevel;
    float step_mul;
    int res_mul;
    media_level(glevel, &step_mul, &res_mul);
    float media_step = o.media_step * MEDIA_FLIGHT_STEP * step_mul;
    int media_res = base_res * res_mul;
    uint64_t media_steps = 0;
    if (s == VF_OK && mlive)
        s = media_frame(e, f->rc, media_step, media_res, &media_drawn, &media_steps, &e->err);
    uint64_t tr1 = plat_now_ns();
    if (s == VF_OK && !direct)
        upscale(f, e->pool, rw, rh, fb);
    if (f->resident) {
        stream_counts(f->st, &ss);
        ss.needed = ss.drawn = (uint32_t)f->rscene.count;
    } else {
        stream_end_frame(f->st);
    }
    if (s != VF_OK)
        return s;
    /* The controller steers by the frame's own work and its first chunk:
     * the other chunks only fill the slack it leaves, so they must not push
     * quality down. Misses count the whole time. */
    double own = (double)(plat_now_ns() - t0) / 1e6;
    if (f->loaders == 0 && !complete)
        own += run_slices(f, t0, budget_ms);
    double ms = (double)(plat_now_ns() - t0) / 1e6;
    double media_ms = (double)(tr1 - tm) / 1e6;
    if (mlive && !complete) {
        media_costs_update(f, tstep, glevel, own, media_ms);
        double post = own - (double)(tr1 - t0) / 1e6; /* upscale, unpin, the first chunk */
        post = post > 0 ? post : 0;
        f->post_ms = f->post_ms > 0 ? f->post_ms + MEDIA_GUARD_EMA * (post - f->post_ms) : post;
        if (media_steps > 0) { /* weighed by the pass's steps, up to MEDIA_FIT_STEPS */
            double c = media_ms / (double)media_steps;
            double w = (double)media_steps / MEDIA_FIT_STEPS;
            w = MEDIA_GUARD_EMA * (w < 1.0 ? w : 1.0);
            f->media_step_ms = f->media_step_ms > 0 ? f->media_step_ms + w * (c - f->media_step_ms)
                                                    : c;
        }
    }
    if (!complete)
        budget_update_split(&f->bud, own, ms);
    if (st) {
        memset(st, 0, sizeof *st);
        st->ms = ms;
        st->render_ms = (double)(tr1 - tr) / 1e6;
        st->missed = ms > budget_ms;
        st->quality_step = step;
        st->res_scale = (float)rw / (float)fb->width;
        st->tiles_drawn = ss.drawn;
        st->tiles_needed = ss.needed;
        st->tiles_fallback = ss.fallback;
        st->fallback_depth = ss.fallback_depth;
        st->tiles_missing = ss.missing;
        st->tiles_requested = ss.requested;
        st->tiles_resident = ss.resident;
        st->tiles_loading = ss.loading;
        st->tiles_loaded = ss.loads;
        st->load_errors = ss.load_errors;
        st->rays = rs.rays;
        st->frames = f->bud.frames;
        st->frames_missed = f->bud.missed;
        st->arena_high = e->root.high;
        memcpy(st->last_error, ss.last_error, sizeof st->last_error);
        st->swept = rs.swept;
        st->media = media_drawn;
        st->media_ms = mlive ? media_ms : 0;
        st->media_step = mlive ? media_step : 0;
    }
    return VF_OK;
}

/* The frame proper in frame_run; loader threads hold their next chunk while
 * it renders (stream_frame_gate; a no-op with the gate off or no loaders),
 * and the gate opens on every return, so a failed frame never parks them. */
vf_status vf_engine_frame(vf_engine *e, const vf_framebuffer *fb, double budget_ms,
                          vf_frame_stats *st)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!e->fly || !e->fly->st)
        return frame_run(e, fb, budget_ms, st, 0);
    stream_frame_gate(e->fly->st, 1);
    vf_status s = frame_run(e, fb, budget_ms, st, 0);
    stream_frame_gate(e->fly->st, 0);
    return s;
}

vf_status vf_engine_frame_complete(vf_engine *e, const vf_framebuffer *fb, vf_frame_stats *st)
{
    if (!e)
        return VF_ERR_INVALID;
    /* the loader gate stays open: the loads this frame waits for run at once */
    return frame_run(e, fb, 1e9, st, 1);
}

/* Warm start: the plan the next frame makes (the camera set, the ladder's
 * current step: its resolution scale and LOD bias, as frame_run takes
 * them), its tiles loaded now (stream_warm: the calling thread loads
 * beside the loader threads, at its own priority). */
vf_status vf_engine_warm(vf_engine *e, int width, int height, double timeout_ms,
                         vf_warm_stats *out)
{
    vf_warm_stats w0 = {0};
    vf_warm_stats *w = out ? out : &w0;
    memset(w, 0, sizeof *w);
    if (!e)
        return VF_ERR_INVALID;
    fly_state *f = e->fly;
    if (!f)
        return err_set(&e->err, VF_ERR_INVALID, "warm start: no pack loaded");
    if (!f->have_cam)
        return err_set(&e->err, VF_ERR_INVALID, "warm start: no camera (vf_engine_set_camera)");
    if (width < 1 || height < 1 || width > f->max_w || height > f->max_h)
        return err_set(&e->err, VF_ERR_INVALID, "warm start: frame %dx%d (1x1 .. %dx%d)", width,
                       height, f->max_w, f->max_h);
    if (!(timeout_ms > 0) || !isfinite(timeout_ms))
        return err_set(&e->err, VF_ERR_INVALID, "warm start: timeout %g ms (> 0)", timeout_ms);
    uint64_t t0 = plat_now_ns();
    if (f->resident) { /* every tile is loaded and pinned since vf_engine_load_pack */
        w->wanted = w->ready = (uint32_t)f->rscene.count;
        return VF_OK;
    }
    int mlevel, tstep;
    const sweep_step *ss;
    budget_knobs k = step_knobs(f, f->bud.step, f->media_on, &mlevel, &tstep, &ss);
    stream_view v = {.cam = f->cam, .lod_bias = k.lod_bias};
    plan_size(k.res_scale, width, height, &v.w, &v.h);
    uint64_t span = timeout_ms >= 1e12 ? UINT64_MAX / 2 : (uint64_t)(timeout_ms * 1e6);
    stream_warm_stats ws;
    vf_status s = stream_warm(f->st, &v, t0 + span, &ws, &e->err);
    if (s != VF_OK)
        return s;
    w->wanted = ws.wanted;
    w->resident = ws.resident;
    w->ready = ws.ready;
    w->failed = ws.failed;
    w->skipped = ws.skipped;
    w->ancestors = ws.ancestors;
    w->loaded = (uint32_t)ws.loads;
    w->timed_out = ws.timed_out;
    w->ms = (double)(plat_now_ns() - t0) / 1e6;
    return VF_OK;
}

vf_status vf_engine_stream_counters(const vf_engine *e, vf_stream_counters *out)
{
    if (!e || !out)
        return VF_ERR_INVALID;
    memset(out, 0, sizeof *out);
    if (!e->fly || !e->fly->st)
        return VF_OK;
    stream_stats ss;
    stream_counts(e->fly->st, &ss);
    out->loaded = ss.loads;
    out->wanted = ss.wanted;
    out->wanted_frames = ss.wanted_frames;
    out->prefetched = ss.prefetched;
    return VF_OK;
}
