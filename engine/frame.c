/* frame — the embedding API's flythrough calls: load a pack, set the camera,
 * render a frame within a budget (vfly.h).
 *
 * vf_engine_load_pack carves, once, from the engine arena: the pack index,
 * the renderer's context, a low-resolution frame for the budget's resolution
 * scale, a per-frame arena (the scene's instance table, rewound every
 * frame), and the streamer (loader scratch + the tile ring, which takes
 * what is left unless ring_bytes says otherwise). vf_engine_frame then
 * allocates nothing: plan (stream) -> the drawn tiles' surface maps
 * (coherent: struct copies into the per-frame arena; the loaders built the
 * maps into the slots) -> render -> nearest upscale -> unpin -> inline
 * load chunks in the frame's slack (loaders = 0, run_slices) -> budget
 * update. */
#include <math.h>
#include <string.h>

#include "budget.h"
#include "camera.h"
#include "engine_internal.h"
#include "pack.h"
#include "plat.h"
#include "render.h"
#include "stream.h"

typedef struct fly_state {
    pack_info pi;
    pack_entry *index;
    vf_read_fn read;
    void *user;
    stream *st;
    render_ctx *rc;
    arena frame;
    uint8_t *low; /* max_w * max_h * 3 */
    int max_w, max_h;
    int loaders;
    int coherent; /* 1: render through the tiles' surface maps */
    uint32_t max_loads;
    camera cam;
    double vel[3];
    int have_cam;
    budget bud;
    vf_quality quality;
    double chunk_ms[STREAM_CHUNK_KINDS]; /* inline loads: smoothed cost of each chunk kind */
} fly_state;

/* Inline loads (loaders = 0) use the frame's slack: chunks run after the
 * frame while the frame + the next chunk's expected cost stays under
 * SLICE_FILL x budget; at least one chunk runs per frame with work pending
 * (progress even when the render fills the budget; such a frame can miss,
 * and is counted). The controller sees the whole time, chunks included. */
#define SLICE_FILL 0.80

static vf_status read_tramp(void *user, uint64_t off, void *buf, size_t len, vf_err *e)
{
    fly_state *f = user;
    vf_status s = f->read(f->user, off, buf, len);
    if (s != VF_OK)
        return err_set(e, s, "pack read of %zu bytes at %llu failed (%s)", len,
                       (unsigned long long)off, vf_status_str(s));
    return VF_OK;
}

void frame_shutdown(vf_engine *e)
{
    if (e && e->fly && e->fly->st) {
        stream_destroy(e->fly->st);
        e->fly->st = NULL;
    }
}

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
    f->user = d->user;
    f->max_w = d->max_width > 0 ? d->max_width : 1920;
    f->max_h = d->max_height > 0 ? d->max_height : 1080;
    f->loaders = d->loaders;
    f->max_loads = d->max_loads ? d->max_loads : 8;
    f->quality = e->cfg.quality;
    f->coherent = d->coherent >= 0;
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
                      .loader_priority = d->loader_priority,
                      .max_requests = f->max_loads,
                      .lod_px = d->lod_px};
    if (f->coherent) {
        render_opts po;
        render_opts_preset(&po, f->quality);
        sd.hf_threshold = po.threshold; /* the maps must match the frames' threshold */
    }
    /* The ring takes what is left after the fixed parts, which themselves
     * grow with the slot count (renderer instances, plan lists): iterate. */
    size_t slot_bytes = stream_slot_bytes(&f->pi);
    size_t left = arena_free_bytes(a);
    uint32_t slots = 0;
    if (d->ring_bytes) {
        slots = (uint32_t)(d->ring_bytes / (slot_bytes + 256));
    } else {
        size_t guess = left / (slot_bytes + 256);
        for (int it = 0; it < 4; it++) {
            uint32_t g = (uint32_t)(guess > 4096 ? 4096 : guess < 1 ? 1 : guess);
            sd.slots = g;
            render_desc gd = {.max_w = f->max_w, .max_h = f->max_h, .max_instances = (int)g,
                              .workers = (int)pool_width(e->pool)};
            size_t fixed = stream_fixed_bytes(&sd) + render_ctx_bytes(&gd) +
                           (size_t)f->max_w * f->max_h * 3 + (size_t)(g + 1) * sizeof(scene_inst) +
                           stream_frame_hf_bytes(g + 1) + (64u << 10);
            guess = left > fixed ? (left - fixed) / (slot_bytes + 256) : 0;
        }
        slots = (uint32_t)(guess > 4096 ? 4096 : guess);
    }
    if (slots > 4096)
        slots = 4096;
    if (!d->ring_bytes) {
        /* Not more than the view can use: every tile of a small pack, or a
         * bound on one view's tiles (each wanted tile spans about tile *
         * lod_px pixels; x levels for the fallback chain, x 2 for look-ahead
         * and the LRU's reuse), so the arena high-water mark reports what the
         * flight needs, not the whole block. */
        double lp = d->lod_px > 0 ? d->lod_px : 2;
        double span = f->pi.tile * lp / 2;
        uint32_t top = f->pi.tx[f->pi.levels - 1] * f->pi.ty[f->pi.levels - 1];
        double bound = top + 16 + 2.0 * f->pi.levels * (ceil(f->max_w / span) + 2) *
                                      (ceil(f->max_h / span) + 2);
        uint32_t cap = f->pi.tile_count + 4;
        if (bound < cap)
            cap = (uint32_t)bound;
        if (slots > cap)
            slots = cap;
    }
    sd.slots = slots;
    render_desc rd = {.max_w = f->max_w,
                      .max_h = f->max_h,
                      .max_instances = (int)(slots ? slots : 1),
                      .workers = (int)pool_width(e->pool)};
    s = render_ctx_create(a, &rd, &f->rc, er);
    if (s != VF_OK)
        goto fail;
    f->low = arena_push(a, (size_t)f->max_w * f->max_h * 3, 64);
    if (!f->low) {
        s = err_set(er, VF_ERR_NOMEM, "load pack: frame buffer: %s", a->error);
        goto fail;
    }
    size_t frame_bytes =
        (size_t)(slots + 1) * sizeof(scene_inst) + stream_frame_hf_bytes(slots + 1) + 4096;
    s = arena_sub(a, &f->frame, frame_bytes, "frame", er);
    if (s == VF_OK)
        s = stream_create(a, &sd, &f->st, er);
    if (s == VF_OK)
        s = stream_prime(f->st, er);
    if (s != VF_OK) {
        if (f->st)
            stream_destroy(f->st);
        goto fail;
    }
    budget_init(&f->bud, 1000.0 / 60);
    e->fly = f;
    return VF_OK;
fail:
    arena_rewind(a, m0);
    return s;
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
    o->slot_bytes = stream_slot_bytes(pi);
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

/* Nearest upscale of a lw x lh image into the frame buffer. */
static void upscale(const uint8_t *lo, int lw, int lh, const vf_framebuffer *fb)
{
    for (int y = 0; y < fb->height; y++) {
        int sy = (int)(((int64_t)y * lh) / fb->height);
        const uint8_t *src = lo + (size_t)sy * (size_t)lw * 3;
        uint8_t *dst = fb->rgb + (size_t)y * fb->stride;
        for (int x = 0; x < fb->width; x++) {
            int sx = (int)(((int64_t)x * lw) / fb->width);
            memcpy(dst + 3 * x, src + 3 * sx, 3);
        }
    }
}

static void run_slices(fly_state *f, uint64_t t0, double budget_ms)
{
    double fill = budget_ms * SLICE_FILL;
    for (int first = 1;; first = 0) {
        stream_chunk k = stream_next_chunk(f->st);
        if (k == STREAM_CHUNK_NONE)
            return;
        uint64_t c0 = plat_now_ns();
        if (!first && (double)(c0 - t0) / 1e6 + f->chunk_ms[k] > fill)
            return;
        stream_slice(f->st, 1, NULL);
        double c = (double)(plat_now_ns() - c0) / 1e6;
        /* smoothed, but a slower chunk raises the estimate at once */
        f->chunk_ms[k] = c > f->chunk_ms[k] ? c : f->chunk_ms[k] + 0.125 * (c - f->chunk_ms[k]);
    }
}

vf_status vf_engine_frame(vf_engine *e, const vf_framebuffer *fb, double budget_ms,
                          vf_frame_stats *st)
{
    if (!e)
        return VF_ERR_INVALID;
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
    uint64_t t0 = plat_now_ns();
    int step = f->bud.step;
    budget_knobs k = budget_knobs_at(step);
    int rw = (int)lround(fb->width * (double)k.res_scale);
    int rh = (int)lround(fb->height * (double)k.res_scale);
    rw = rw < 8 ? (fb->width < 8 ? fb->width : 8) : rw;
    rh = rh < 8 ? (fb->height < 8 ? fb->height : 8) : rh;
    stream_view v = {.cam = f->cam, .w = rw, .h = rh, .lod_bias = k.lod_bias};
    memcpy(v.vel, f->vel, sizeof v.vel);
    arena_rewind(&f->frame, 0);
    scene sc;
    stream_stats ss;
    vf_status s = stream_begin_frame(f->st, &v, &f->frame, &sc, &ss, &e->err);
    if (s != VF_OK)
        return s;
    render_opts o;
    render_opts_preset(&o, f->quality);
    o.step *= k.step_scale;
    if (f->coherent) {
        render_hf *hf = NULL;
        s = stream_frame_hf(f->st, &f->frame, &sc, &hf, &e->err);
        if (s != VF_OK) {
            stream_end_frame(f->st);
            return s;
        }
        o.coherent = hf;
    }
    render_stats rs = {0};
    uint64_t tr = plat_now_ns();
    int direct = rw == fb->width && rh == fb->height;
    s = render_frame(f->rc, e->pool, &sc, &f->cam, &o, direct ? fb->rgb : f->low, rw, rh,
                     direct ? fb->stride : (size_t)rw * 3, &rs, &e->err);
    uint64_t tr1 = plat_now_ns();
    if (s == VF_OK && !direct)
        upscale(f->low, rw, rh, fb);
    stream_end_frame(f->st);
    if (s != VF_OK)
        return s;
    if (f->loaders == 0)
        run_slices(f, t0, budget_ms);
    double ms = (double)(plat_now_ns() - t0) / 1e6;
    budget_update(&f->bud, ms);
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
    }
    return VF_OK;
}
