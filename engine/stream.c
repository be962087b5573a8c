/* stream — the streamer's owner API: create and destroy, the coarsest
 * level's priming, the frame's maps and sweep set, resident-mode level
 * pinning, stats (see stream.h for the rules).
 *
 * The streamer is four files: this one; stream_plan.c (the frame's plan:
 * frustum, LOD walk, needs, fallback order, claims); stream_load.c (the
 * queue, the loader threads, the gate, the chunked loads); tile_model.c
 * (window, crop, model one tile). Data flows one way: stream.c calls the
 * plan and the loads, the plan queues loads, the loads model tiles and
 * build their maps (terrain_map.c); nothing calls back up, and nothing
 * here includes the renderer.
 *
 * Invariants: everything is carved from the arena at stream_create (ring
 * slots, loader scratch and staging, plan lists), the ring after the
 * loaders' scratch and before their staging, so it sits at the same place
 * for any loader count. The owner thread calls everything but
 * stream_chunks_run; see stream_internal.h for who owns what. */
#include "stream_internal.h"
#include "stream_ready.h"

#include <math.h>
#include <string.h>

size_t stream_slot_bytes(const pack_info *pi, int tile_sweep)
{
    return HDR_BYTES + pi->max_volume_bytes + 4096 +
           surface_map_inst_bytes((int)pi->tile, (int)pi->tile) + 256 +
           (tile_sweep ? render_sweep_tile_bytes((int)pi->tile, (int)pi->tile) + 128 : 0);
}

size_t stream_fixed_bytes(const stream_desc *d)
{
    const pack_info *pi = d->pi;
    size_t n = (size_t)pi->side * pi->side;
    size_t per_loader = pi->record_bytes + n * 4 + n * 3 + stream_model_scratch_bytes(pi) + 4 * 64;
    int nl = d->loaders > 0 ? d->loaders : 1;
    /* the loader's staging: a tile's column tables */
    per_loader += (size_t)pi->tile * pi->tile * 14 + 4 * 64;
    size_t slots = d->slots ? d->slots : 65536;
    /* with loader threads, the owner's own loader too (stream_warm) */
    nl += d->loaders > 0;
    return 4096 + (size_t)pi->tile_count * 9 + 192 + PLAN_CAP * sizeof(need) + 64 +
           (size_t)nl * (per_loader + sizeof(loader) + 64) +
           slots * (2 * sizeof(tile_ref) + 3 * sizeof(uint64_t) + sizeof(request)) + 8 * 64;
}

vf_status stream_create(arena *a, const stream_desc *d, stream **out, vf_err *e)
{
    *out = NULL;
    if (!d || !d->pi || !d->index || !d->read)
        return err_set(e, VF_ERR_INVALID, "stream: pack, index and read callback are required");
    if (d->loaders < 0 || d->loaders > 16)
        return err_set(e, VF_ERR_RANGE, "stream: %d loader threads (0..16)", d->loaders);
    const pack_info *pi = d->pi;
    if (d->tile_sweep && !(d->hf_threshold > 0))
        return err_set(e, VF_ERR_INVALID, "stream: sweep grids need the surface maps");
    size_t slot_bytes = stream_slot_bytes(pi, d->tile_sweep);
    uint32_t slots = d->slots;
    if (slots == 0) {
        size_t per = tile_ring_bytes(1, slot_bytes);
        size_t fit = per ? d->ring_bytes / (per + 128) : 0;
        slots = (uint32_t)(fit > 65536 ? 65536 : fit);
    }
    /* the coarsest level must fit, plus room to refine */
    uint32_t top = pi->tx[pi->levels - 1] * pi->ty[pi->levels - 1];
    if (slots < top + 4)
        return err_set(e, VF_ERR_NOMEM,
                       "stream: %u ring slots of %zu bytes; need at least %u (arena too small)",
                       slots, slot_bytes, top + 4);
    stream *s = arena_push_zero(a, sizeof *s, 64);
    if (!s)
        return err_set(e, VF_ERR_NOMEM, "stream: %s", a->error);
    s->pi = pi;
    s->index = d->index;
    s->read = d->read;
    s->user = d->read_user;
    s->prefetch = d->prefetch;
    s->nslots = slots;
    s->max_requests = d->max_requests ? d->max_requests : 8;
    s->lod_px = d->lod_px > 0 ? d->lod_px : 2;
    s->lookahead_s = d->lookahead_s == 0 ? 1.0 : d->lookahead_s;
    s->slice_rows = d->slice_rows ? d->slice_rows : 2048 / pi->side;
    s->slice_rows = !d->slice_rows && s->slice_rows < 8 ? 8 : s->slice_rows;
    s->slice_rows = s->slice_rows > pi->side ? pi->side : s->slice_rows;
    if (s->slice_rows * STREAM_MAX_BANDS < pi->side)
        s->slice_rows = (pi->side + STREAM_MAX_BANDS - 1) / STREAM_MAX_BANDS;
    if (d->hf_threshold != 0 && !(d->hf_threshold > 0 && d->hf_threshold < 255))
        return err_set(e, VF_ERR_INVALID, "stream: surface map threshold %g (0 < t < 255)",
                       (double)d->hf_threshold);
    s->hf_thr = d->hf_threshold;
    s->tile_sweep = d->tile_sweep != 0;
    {
        scene sun; /* the frames' scenes keep the default sun (scene_init) */
        memset(&sun, 0, sizeof sun);
        scene_set_sun(&sun, SCENE_DEFAULT_SUN_AZ, SCENE_DEFAULT_SUN_EL);
        memcpy(s->sun_dir, sun.sun_dir, sizeof s->sun_dir);
    }
    s->slot_bytes = slot_bytes;
    /* ready-to-draw records hold the slot this stream's loaders would build:
     * the same maps (threshold, sun, grids), struct layout and slot size */
    s->ready = !d->no_ready && pi->ready == PACK_READY && s->tile_sweep &&
               (double)s->hf_thr == pi->ready_thr && pi->ready_sun[0] == s->sun_dir[0] &&
               pi->ready_sun[1] == s->sun_dir[1] && pi->ready_sun[2] == s->sun_dir[2] &&
               pi->ready_layout == stream_ready_layout() && pi->ready_max <= slot_bytes;
    s->failed = arena_push_zero(a, pi->tile_count, 64);
    s->stamp = arena_push_zero(a, (size_t)pi->tile_count * sizeof(uint32_t), 64);
    s->wseen = arena_push_zero(a, (size_t)pi->tile_count * sizeof(uint32_t), 64);
    s->needs = arena_push_array(a, PLAN_CAP, sizeof(need), 64);
    s->drawn = arena_push_array(a, slots, sizeof(tile_ref), 64);
    s->slot_key = arena_push_array(a, slots, sizeof(uint64_t), 64);
    s->req_keys = arena_push_array(a, slots, sizeof(uint64_t), 64);
    s->evicted = arena_push_array(a, slots, sizeof(uint64_t), 64);
    s->q = arena_push_array(a, slots, sizeof(request), 64);
    s->top_pins = arena_push_array(a, top, sizeof(tile_ref), 64);
    s->qcap = slots;
    s->nloaders = d->loaders;
    s->background = d->loader_priority == 0;
    s->gated = d->loaders > 0 && d->loader_gate >= 0;
    int nl = d->loaders > 0 ? d->loaders : 1;
    s->loaders = arena_push_zero(a, (size_t)nl * sizeof(loader), 64);
    if (!s->failed || !s->stamp || !s->wseen || !s->needs || !s->drawn || !s->slot_key || !s->req_keys || !s->evicted ||
        !s->q || !s->loaders || !s->top_pins)
        return err_set(e, VF_ERR_NOMEM, "stream: %s", a->error);
    for (uint32_t i = 0; i < pi->tile_count; i++)
        atomic_init(&s->failed[i], 0);
    for (uint32_t i = 0; i < slots; i++)
        s->slot_key[i] = TILE_KEY_NONE;
    atomic_init(&s->loads, 0);
    atomic_init(&s->errors, 0);
    atomic_init(&s->chunks, 0);
    for (int i = 0; i < nl; i++) {
        vf_status st = stream_loader_init(s, a, &s->loaders[i], e);
        if (st != VF_OK)
            return st;
    }
    vf_status st = tile_ring_create(a, slots, slot_bytes, &s->ring, e);
    for (int i = 0; i < nl && st == VF_OK; i++)
        st = stream_staging_init(s, a, &s->loaders[i].jb, e);
    if (st == VF_OK && d->loaders > 0) { /* after the ring: it stays where it was */
        s->helper = arena_push_zero(a, sizeof(loader), 64);
        st = s->helper ? stream_loader_init(s, a, s->helper, e)
                       : err_set(e, VF_ERR_NOMEM, "stream: %s", a->error);
        if (st == VF_OK)
            st = stream_staging_init(s, a, &s->helper->jb, e);
    }
    if (st != VF_OK)
        return st;
    if (pthread_mutex_init(&s->mu, NULL) || pthread_cond_init(&s->cv, NULL) ||
        pthread_cond_init(&s->idle, NULL) || pthread_cond_init(&s->gate_cv, NULL))
        return err_set(e, VF_ERR_SYSTEM, "stream: cannot create the queue lock");
    for (int i = 0; i < d->loaders; i++) {
        if (pthread_create(&s->loaders[i].th, NULL, stream_loader_main, &s->loaders[i]) != 0) {
            stream_destroy(s);
            return err_set(e, VF_ERR_SYSTEM, "stream: cannot start loader thread %d", i);
        }
        s->loaders[i].started = 1;
    }
    *out = s;
    return VF_OK;
}

void stream_destroy(stream *s)
{
    if (!s)
        return;
    pthread_mutex_lock(&s->mu);
    s->stop = 1;
    pthread_cond_broadcast(&s->cv);
    pthread_cond_broadcast(&s->gate_cv);
    pthread_mutex_unlock(&s->mu);
    for (uint32_t i = 0; i < s->ntop; i++)
        tile_ring_release(s->ring, &s->top_pins[i]);
    s->ntop = 0;
    stream_unpin_level(s);
    for (int i = 0; i < s->nloaders; i++)
        if (s->loaders[i].started)
            pthread_join(s->loaders[i].th, NULL);
    s->nloaders = 0;
    job *j = &s->loaders[0].jb; /* an inline load in progress */
    if (j->next != STREAM_CHUNK_NONE) {
        tile_ring_abandon(s->ring, &j->rq.ref);
        j->next = STREAM_CHUNK_NONE;
    }
    /* abandon what nobody loaded, so the ring is consistent */
    while (s->qlen) {
        tile_ring_abandon(s->ring, &s->q[s->qhead].ref);
        s->qhead = (s->qhead + 1) % s->qcap;
        s->qlen--;
    }
    s->qnow = 0;
    pthread_cond_destroy(&s->cv);
    pthread_cond_destroy(&s->idle);
    pthread_cond_destroy(&s->gate_cv);
    pthread_mutex_destroy(&s->mu);
}

/* A fresh plan of every non-void tile of `level` (stream_prime,
 * stream_pin_level). */
static void need_level(stream *s, unsigned level)
{
    const pack_info *pi = s->pi;
    s->nneeds = 0;
    s->nreq = s->nevicted = 0;
    for (uint32_t ty = 0; ty < pi->ty[level]; ty++)
        for (uint32_t tx = 0; tx < pi->tx[level]; tx++)
            if (!(s->index[pack_tile_id(pi, level, tx, ty)].flags & PACK_TILE_VOID))
                stream_add_need(s, 0, level, tx, ty);
}

vf_status stream_prime(stream *s, vf_err *e)
{
    need_level(s, s->pi->levels - 1);
    for (uint32_t i = 0; i < s->nneeds; i++)
        stream_request_tile(s, &s->needs[i]);
    stream_drain(s);
    for (uint32_t i = 0; i < s->nneeds; i++) {
        tile_ref r;
        if (!tile_ring_acquire(s->ring, s->needs[i].key, &r)) {
            pthread_mutex_lock(&s->mu);
            vf_status st = err_set(e, s->last_status == VF_ERR_NOMEM ? VF_ERR_NOMEM : VF_ERR_IO,
                                   "cannot load the coarsest level: %s", s->last_error);
            pthread_mutex_unlock(&s->mu);
            return st;
        }
        /* pinned for good: every subtree's last fallback is never evicted */
        s->top_pins[s->ntop++] = r;
    }
    return VF_OK;
}

size_t stream_frame_hf_bytes(uint32_t n)
{
    return sizeof(surface_map) + (size_t)n * (sizeof(surface_map_inst) + sizeof(void *)) + 3 * 64;
}

vf_status stream_frame_hf(stream *s, arena *frame, const scene *sc, surface_map **out, vf_err *e)
{
    *out = NULL;
    if (s->hf_thr <= 0)
        return VF_OK;
    if ((uint32_t)sc->count != s->ndrawn)
        return err_set(e, VF_ERR_INVALID, "stream: surface maps: scene is not this frame's");
    uint32_t n = s->ndrawn;
    surface_map *hf = arena_push_zero(frame, sizeof *hf, 64);
    surface_map_inst *in = arena_push_array(frame, n ? n : 1, sizeof *in, 64);
    const surface_map_inst **maps = arena_push_array(frame, n ? n : 1, sizeof *maps, 64);
    if (!hf || !in || !maps)
        return err_set(e, VF_ERR_NOMEM, "stream: surface maps: %s", frame->error);
    for (uint32_t i = 0; i < n; i++) {
        const slot_hdr *hd = s->drawn[i].data;
        maps[i] = hd->hf.si ? &hd->hf : NULL;
    }
    surface_map_view(hf, sc, in, maps);
    *out = hf;
    return VF_OK;
}

size_t stream_frame_sweep_bytes(const pack_info *pi, uint32_t n)
{
    return sizeof(render_sweep_set) + (size_t)n * sizeof(void *) +
           (size_t)pi->tx[0] * (size_t)pi->ty[0] * sizeof(int32_t) + 3 * 64;
}

vf_status stream_frame_sweep(stream *s, arena *frame, const scene *sc, render_sweep_set **out,
                             vf_err *e)
{
    *out = NULL;
    if (!s->tile_sweep)
        return VF_OK;
    if ((uint32_t)sc->count != s->ndrawn)
        return err_set(e, VF_ERR_INVALID, "stream: sweep set: scene is not this frame's");
    uint32_t n = s->ndrawn;
    for (uint32_t i = 0; i < n; i++)
        if (!((const slot_hdr *)s->drawn[i].data)->sw)
            return VF_OK; /* a tile without its grid: the ray path draws the frame */
    if (n == 0)
        return VF_OK;
    const pack_info *pi = s->pi;
    int cx = (int)pi->tx[0], cy = (int)pi->ty[0];
    arena_mark m = arena_get_mark(frame);
    render_sweep_set *set = arena_push_zero(frame, sizeof *set, 64);
    const render_sweep **grid = arena_push_array(frame, n, sizeof *grid, 64);
    int32_t *cell = arena_push_array(frame, (size_t)cx * (size_t)cy, sizeof(int32_t), 64);
    if (!set || !grid || !cell) {
        arena_rewind(frame, m);
        return err_set(e, VF_ERR_NOMEM, "stream: sweep set: %s", frame->error);
    }
    for (size_t c = 0; c < (size_t)cx * (size_t)cy; c++)
        cell[c] = -1;
    double zmax = -INFINITY;
    for (uint32_t i = 0; i < n; i++) {
        const slot_hdr *hd = s->drawn[i].data;
        unsigned lv = tile_key_level(hd->key);
        uint32_t tx = tile_key_x(hd->key), ty = tile_key_y(hd->key);
        grid[i] = hd->sw;
        double zt = hd->sw->gz0 + (double)hd->sw->zmax;
        zmax = zt > zmax ? zt : zmax;
        uint64_t i0 = (uint64_t)tx << lv, j0 = (uint64_t)ty << lv;
        uint64_t i1 = ((uint64_t)tx + 1) << lv, j1 = ((uint64_t)ty + 1) << lv;
        i1 = i1 < (uint64_t)cx ? i1 : (uint64_t)cx;
        j1 = j1 < (uint64_t)cy ? j1 : (uint64_t)cy;
        for (uint64_t jj = j0; jj < j1; jj++)
            for (uint64_t ii = i0; ii < i1; ii++)
                cell[jj * (uint64_t)cx + ii] = (int32_t)i;
    }
    set->grid = grid;
    set->count = (int)n;
    set->x0 = 0.0; /* tiles sit from the world origin (level-0 tile (0, 0)'s SW corner) */
    set->y0 = 0.0;
    set->cw = (double)pi->tile * pi->spacing_x;
    set->ch = (double)pi->tile * pi->spacing_y;
    set->cx = cx;
    set->cy = cy;
    set->cell = cell;
    set->zmax = zmax;
    *out = set;
    return VF_OK;
}

vf_status stream_pin_level(stream *s, arena *a, unsigned level, scene *sc, surface_map **hf,
                           vf_err *e)
{
    const pack_info *pi = s->pi;
    *hf = NULL;
    if (level >= pi->levels || s->lvl_pins)
        return err_set(e, VF_ERR_INVALID, "stream: pin level %u (levels %u, once)", level,
                       pi->levels);
    uint32_t n = 0;
    for (uint32_t ty = 0; ty < pi->ty[level]; ty++)
        for (uint32_t tx = 0; tx < pi->tx[level]; tx++)
            n += !(s->index[pack_tile_id(pi, level, tx, ty)].flags & PACK_TILE_VOID);
    arena_mark m0 = arena_get_mark(a);
    tile_ref *pins = arena_push_array(a, n ? n : 1, sizeof *pins, 64);
    if (!pins)
        return err_set(e, VF_ERR_NOMEM, "stream: pin level: %s", a->error);
    need_level(s, level);
    /* pin what is already resident first, so the claims below cannot evict it */
    uint32_t np = 0;
    vf_status st = VF_OK;
    for (uint32_t i = 0; i < s->nneeds; i++)
        if (tile_ring_acquire(s->ring, s->needs[i].key, &pins[np]))
            np++;
    for (uint32_t i = 0; i < s->nneeds && st == VF_OK; i++)
        if (tile_ring_state(s->ring, s->needs[i].key) == TILE_FREE &&
            !stream_request_tile(s, &s->needs[i]))
            st = err_set(e, VF_ERR_BUSY, "stream: %u ring slots cannot hold level %u's %u tiles",
                         s->nslots, level, n);
    stream_drain(s);
    for (uint32_t i = 0; i < np; i++)
        tile_ring_release(s->ring, &pins[i]);
    np = 0;
    for (uint32_t i = 0; i < s->nneeds && st == VF_OK; i++) {
        if (tile_ring_acquire(s->ring, s->needs[i].key, &pins[np])) {
            np++;
            continue;
        }
        pthread_mutex_lock(&s->mu);
        st = err_set(e, VF_ERR_IO, "stream: level %u tile %u/%u not loaded: %s", level,
                     s->needs[i].tx, s->needs[i].ty, s->last_error);
        pthread_mutex_unlock(&s->mu);
    }
    s->lvl_pins = pins;
    s->nlvl = np;
    if (st == VF_OK)
        st = scene_init(sc, a, (int)(np ? np : 1), e);
    for (uint32_t i = 0; i < np && st == VF_OK; i++) {
        const slot_hdr *hd = pins[i].data;
        sc->inst[sc->count++] = hd->inst;
    }
    if (st == VF_OK && s->hf_thr > 0) {
        surface_map *h = arena_push_zero(a, sizeof *h, 64);
        surface_map_inst *in = arena_push_array(a, np ? np : 1, sizeof *in, 64);
        const surface_map_inst **maps = arena_push_array(a, np ? np : 1, sizeof *maps, 64);
        if (!h || !in || !maps) {
            st = err_set(e, VF_ERR_NOMEM, "stream: pin level: %s", a->error);
        } else {
            for (uint32_t i = 0; i < np; i++) {
                const slot_hdr *hd = pins[i].data;
                maps[i] = hd->hf.si ? &hd->hf : NULL;
            }
            surface_map_view(h, sc, in, maps);
            *hf = h;
        }
    }
    if (st != VF_OK) {
        stream_unpin_level(s);
        *hf = NULL;
        arena_rewind(a, m0);
    }
    s->nneeds = 0;
    return st;
}

void stream_unpin_level(stream *s)
{
    for (uint32_t i = 0; i < s->nlvl; i++)
        tile_ring_release(s->ring, &s->lvl_pins[i]);
    s->nlvl = 0;
    s->lvl_pins = NULL;
}

void stream_counts(stream *s, stream_stats *st)
{
    memset(st, 0, sizeof *st);
    uint32_t pinned;
    tile_ring_counts(s->ring, &st->resident, &st->loading, &pinned);
    st->loads = atomic_load_explicit(&s->loads, memory_order_relaxed);
    st->load_errors = atomic_load_explicit(&s->errors, memory_order_relaxed);
    st->wanted = s->wanted;
    st->wanted_frames = s->wanted_frames;
    st->prefetched = s->prefetched;
    pthread_mutex_lock(&s->mu);
    memcpy(st->last_error, s->last_error, sizeof st->last_error);
    pthread_mutex_unlock(&s->mu);
}

static uint32_t copy_keys(const uint64_t *src, uint32_t n, uint64_t *keys, uint32_t cap)
{
    for (uint32_t i = 0; i < n && i < cap; i++)
        keys[i] = src[i];
    return n;
}

uint32_t stream_last_drawn(const stream *s, uint64_t *keys, uint32_t cap)
{
    for (uint32_t i = 0; i < s->ndrawn && i < cap; i++)
        keys[i] = s->drawn[i].key;
    return s->ndrawn;
}
uint32_t stream_last_requests(const stream *s, uint64_t *keys, uint32_t cap)
{
    return copy_keys(s->req_keys, s->nreq, keys, cap);
}
uint32_t stream_last_evicted(const stream *s, uint64_t *keys, uint32_t cap)
{
    return copy_keys(s->evicted, s->nevicted, keys, cap);
}
tile_ring *stream_ring(stream *s) { return s->ring; }
uint32_t stream_slot_count(const stream *s) { return s->nslots; }
