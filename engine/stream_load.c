/* stream_load — the request queue, the loader threads, the loader gate
 * and the loads themselves, cut into bounded chunks (a six-kind state
 * machine: READ, MEASURE, BAND, FINISH, MAP, GRID; stream.h).
 *
 * Invariants: the queue, `busy`, the gate and the error text are guarded
 * by s->mu, which is never held while loading. A load touches only its own
 * claimed slot and its loader's scratch and staging; it ends published
 * (tile_ring_publish: the release that makes the slot's bytes visible) or
 * abandoned with the tile marked failed, its scratch rewound either way.
 * Loader threads and the inline path (stream_slice, loaders = 0) run the
 * same job steps, so a slot's bytes do not depend on the loader count or
 * on how the load was sliced. The tile's maps are built by terrain_map.c
 * (no renderer code runs here). Allocates nothing after stream_create. */
#include "stream_internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plat.h"
#include "plat_thread.h"
#include "stream_ready.h"

/* ---- loaders ------------------------------------------------------------ */

static void set_error(stream *s, vf_status st, const char msg[160])
{
    pthread_mutex_lock(&s->mu);
    s->last_status = st;
    memcpy(s->last_error, msg, sizeof s->last_error);
    s->last_error[sizeof s->last_error - 1] = 0;
    pthread_mutex_unlock(&s->mu);
}

/* Before each chunk of a threaded load: while a frame renders (the gate is
 * closed) the loader waits here, so the frame has the cores to itself; but
 * every opening (a new epoch) lets each loader start STREAM_GATE_CHUNKS
 * chunks in all, open or closed, so a host that renders back to back (no
 * slack) still gets its tiles, that many chunks a frame (~2 ms). A host with
 * slack spends the allowance in the slack: the frame that closes the gate
 * then waits for nothing but the chunk in flight. */
static void gate_wait(stream *s, loader *ld)
{
    if (!s->gated)
        return;
    pthread_mutex_lock(&s->mu);
    for (;;) {
        if (ld->gate_seen != s->gate_epoch) {
            ld->gate_seen = s->gate_epoch;
            ld->epoch_chunks = 0;
        }
        if (!s->gate_closed || ld->epoch_chunks < STREAM_GATE_CHUNKS || s->stop)
            break;
        pthread_cond_wait(&s->gate_cv, &s->mu);
    }
    ld->epoch_chunks++;
    pthread_mutex_unlock(&s->mu);
}

/* Opens the gate (a new epoch: every waiting loader may start a chunk).
 * Called with s->mu held. */
static void gate_open_locked(stream *s)
{
    s->gate_closed = 0;
    s->gate_epoch++;
    pthread_cond_broadcast(&s->gate_cv);
}

void stream_frame_gate(stream *s, int closed)
{
    if (!s->gated)
        return;
    pthread_mutex_lock(&s->mu);
    if (closed)
        s->gate_closed = 1;
    else
        gate_open_locked(s);
    pthread_mutex_unlock(&s->mu);
}

/* ---- sliced loads ------------------------------------------------------- *
 *
 * A tile is prepared in chunks: READ (the positioned read, CRC + decode, the
 * window copy, the window's vtm plan cut into nbands row tiles of about
 * slice_rows rows), MEASURE x nbands (each band's z range), BAND x nbands
 * (vtm voxelizes one band; its voxels are staged in the slot, their column
 * tables in the loader's staging), FINISH (the slot volume around the staged
 * voxels, its pyramid, the scene instance), MAP (the surface map and the
 * sweep grid's layout; publish when the tile gets no grid) and GRID (the
 * grid's posts, slice_rows rows a chunk; publish after the last). A loader
 * thread does the positioned read before READ, outside the gate (fetched).
 * vtm's row tiles of one plan
 * hold the plan's voxels (test_vtm: tiled_equals_untiled), and every band is
 * voxelized from the window's lowest voxel, so the slot is byte-identical for
 * any band count, and its voxels are stream_model_tile's
 * (tests/test_stream.c: sliced_load_is_byte_identical). Loader threads and
 * stream_slice run the same jobs, one per loader. */

static void job_fail(stream *s, loader *ld, vf_status st, const vf_err *e)
{
    job *j = &ld->jb;
    atomic_store_explicit(&s->failed[j->rq.id], 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&s->errors, 1, memory_order_relaxed);
    char msg[160];
    snprintf(msg, sizeof msg, "tile %u/%u/%u: %.100s", j->rq.level, j->rq.tx, j->rq.ty,
             e->msg[0] ? e->msg : vf_status_str(st));
    set_error(s, st, msg);
    tile_ring_abandon(s->ring, &j->rq.ref);
    arena_rewind(&ld->scratch, j->mark);
    j->next = STREAM_CHUNK_NONE;
    if (s->nloaders == 0)
        s->last_chunks = j->chunks;
}

/* Voxels a tile holds at most (its volume's bytes bound them). */
static size_t staging_voxels(const pack_info *pi)
{
    return (size_t)(pi->max_volume_bytes / sizeof(uint32_t)) + 1;
}

static vf_status job_read(stream *s, loader *ld, vf_err *e)
{
    const pack_info *pi = s->pi;
    job *j = &ld->jb;
    const pack_entry *en = &s->index[j->rq.id];
    vf_status st = j->fetched ? VF_OK : s->read(s->user, en->offset, ld->buf, en->bytes, e);
    if (st == VF_OK)
        st = pack_decode_tile(pi, en, ld->buf, en->bytes, ld->h, ld->rgb, e);
    if (st != VF_OK)
        return st;
    tile_window_of(pi, j->rq.level, j->rq.tx, j->rq.ty, &j->wd);
    size_t np = (size_t)j->wd.ww * (size_t)j->wd.wh;
    j->eh = arena_push_array(&ld->scratch, np, sizeof(float), 64);
    j->ec = arena_push_array(&ld->scratch, np * 3, sizeof(float), 64);
    if (!j->eh || !j->ec)
        return err_set(e, VF_ERR_NOMEM, "tile scratch: %s", ld->scratch.error);
    tile_window_fill(pi, &j->wd, ld->h, ld->rgb, j->eh, j->ec, &j->er, &j->cr);
    j->ci = (int)((int64_t)j->rq.tx * pi->tile - j->wd.wx0);
    j->cj = (int)((int64_t)j->rq.ty * pi->tile - j->wd.wy0);
    int rows = (int)s->slice_rows;
    j->nbands = (j->wd.wh + rows - 1) / rows;
    j->nbands = j->nbands > STREAM_MAX_BANDS ? STREAM_MAX_BANDS : j->nbands;
    vtm_params prm;
    stream_tile_params(pi, j->rq.level, &prm);
    prm.tiles_y = j->nbands; /* vtm's own row tiles of the window's plan */
    st = vtm_plan_init(&j->plan, &j->er, &j->cr, &prm, e);
    if (st != VF_OK)
        return st;
    j->band = 0;
    j->stored = 0;
    j->z0w = INT32_MAX;
    j->est = 0;
    arena_init(&j->out, (unsigned char *)j->rq.ref.data + HDR_BYTES, s->slot_bytes - HDR_BYTES,
               "slot");
    /* The bands stage the voxels at the slot's start: the sparse volume FINISH
     * carves there first puts its voxel array at that very place (volume.c:
     * voxels, then the column tables), so no copy. The slot holds the
     * largest tile's volume (max_volume_bytes), so cap voxels fit. */
    j->vox = (uint32_t *)(void *)j->out.base;
    j->cap = staging_voxels(pi);
    return VF_OK;
}

/* Measures band j->band (a vtm tile: its z range and stored voxels). */
static vf_status job_measure(loader *ld, vf_err *e)
{
    job *j = &ld->jb;
    vtm_tile *t = &j->bt[j->band];
    vf_status st = vtm_tile_measure(&j->plan, 0, j->band, &ld->scratch, NULL, t, e);
    if (st != VF_OK)
        return st;
    j->z0w = t->z0 < j->z0w ? t->z0 : j->z0w;
    j->est += t->stored;
    j->band++;
    if (j->band == j->nbands) { /* the slot bytes this tile will write, about */
        double kept = (double)j->wd.nx * j->wd.ny / ((double)j->wd.ww * j->wd.wh);
        size_t cols = (size_t)j->wd.nx * (size_t)j->wd.ny;
        size_t est = volume_sparse_bytes(j->wd.nx, j->wd.ny, (size_t)(j->est * kept)) +
                     surface_map_inst_bytes(j->wd.nx, j->wd.ny) + cols * 8 + 8192;
        j->touch = est < j->out.cap ? est : j->out.cap;
    }
    return VF_OK;
}

/* Voxelizes band j->band and stages the tile's columns in it. vtm stores
 * a column on the plan's edge from its tile's lowest voxel up, so every
 * band is voxelized from the window's lowest voxel (z0w), as the whole
 * window is: its z range and stored count grow by what that adds. */
static vf_status job_band(loader *ld, vf_err *e)
{
    job *j = &ld->jb;
    int ww = j->wd.ww, nx = j->wd.nx;
    vtm_tile t = j->bt[j->band];
    int dz0 = t.z0 - j->z0w;
    if (dz0 > 0) {
        size_t edge = 0;
        for (int jj = t.j0; jj < t.j0 + t.ny; jj++)
            edge += jj == 0 || jj == j->plan.h - 1 ? (size_t)t.nx : (t.nx > 1 ? 2u : 1u);
        t.z0 = j->z0w;
        t.nz += dz0;
        t.stored += edge * (size_t)dz0;
        t.volume_bytes = volume_sparse_bytes(t.nx, t.ny, t.stored);
        t.bytes = t.volume_bytes + t.scratch_bytes;
        if (t.nz > 65535)
            return err_set(e, VF_ERR_RANGE, "tile band spans %d voxels", t.nz);
    }
    arena_mark bm = arena_get_mark(&ld->scratch);
    volume bv;
    vf_status st = vtm_voxelize_tile(&j->plan, &t, &ld->scratch, NULL, &bv, e);
    if (st != VF_OK)
        return st;
    /* kept rows: the band's [j0, j0 + ny) within the tile's [cj, cj + ny) */
    int r0 = t.j0 > j->cj ? t.j0 : j->cj;
    int r1 = t.j0 + t.ny < j->cj + j->wd.ny ? t.j0 + t.ny : j->cj + j->wd.ny;
    for (int jr = r0; jr < r1 && st == VF_OK; jr++) {
        size_t c = (size_t)(jr - t.j0) * (size_t)ww + (size_t)j->ci;
        size_t d = (size_t)(jr - j->cj) * (size_t)nx;
        for (int i = 0; i < nx; i++, c++, d++) {
            int n = bv.col_n[c];
            if (j->stored + (size_t)n > j->cap) {
                st = err_set(e, VF_ERR_NOMEM, "tile staging: %zu voxels do not fit %zu",
                             j->stored + (size_t)n, j->cap);
                break;
            }
            j->lo[d] = (int32_t)bv.col_lo[c] + t.z0;
            j->n[d] = (uint16_t)n;
            j->top[d] = bv.top[c] ? (int32_t)bv.top[c] + t.z0 : INT32_MIN;
            j->off[d] = (uint32_t)j->stored;
            memcpy(j->vox + j->stored, bv.vox + bv.col_off[c], (size_t)n * sizeof(uint32_t));
            j->stored += (size_t)n;
        }
    }
    j->dz = j->plan.dz;
    memcpy(j->spacing, bv.spacing, sizeof j->spacing);
    arena_rewind(&ld->scratch, bm);
    /* Touch this band's share of the slot's pages (each byte rewritten with
     * itself): a slot written for the first time page-faults, ~1 ms per MB
     * measured, which would otherwise land in the FINISH chunk at once. */
    size_t cap = j->touch, share = cap / (size_t)j->nbands + 1;
    size_t p0 = share * (size_t)j->band;
    arena_prefault(&j->out, p0, p0 + share < cap ? p0 + share : cap);
    j->band++;
    return st;
}

/* The slot's volume from the staging: what crop_sheet makes of the window. */
static vf_status job_finish(stream *s, loader *ld, vf_err *e)
{
    const pack_info *pi = s->pi;
    job *j = &ld->jb;
    int nx = j->wd.nx, ny = j->wd.ny;
    size_t cols = (size_t)nx * (size_t)ny;
    int64_t zlo = INT64_MAX, zhi = INT64_MIN;
    for (size_t d = 0; d < cols; d++) {
        zlo = j->lo[d] < zlo ? j->lo[d] : zlo;
        zhi = j->lo[d] + j->n[d] > zhi ? j->lo[d] + j->n[d] : zhi;
    }
    if (zhi <= zlo) { /* nothing stored (cannot happen for vtm's sheets): keep one voxel */
        zlo = 0;
        zhi = 1;
    }
    slot_hdr *hd = j->rq.ref.data;
    volume v;
    vf_status st = volume_create_sparse(&j->out, nx, ny, (int)(zhi - zlo), j->stored, &v, e);
    if (st != VF_OK)
        return st;
    if (v.vox != j->vox) /* another layout: the column tables follow the voxels */
        memmove(v.vox, j->vox, j->stored * sizeof(uint32_t));
    for (size_t d = 0; d < cols; d++) {
        v.col_off[d] = j->off[d];
        v.col_lo[d] = (uint16_t)(j->lo[d] - zlo);
        v.col_n[d] = j->n[d];
        v.top[d] = (uint16_t)(j->top[d] != INT32_MIN ? j->top[d] - zlo : 0);
    }
    volume_build_pyramid(&v);
    double f = ldexp(1.0, (int)j->rq.level);
    v.origin[0] = j->ci * (double)j->spacing[0];
    v.origin[1] = j->cj * (double)j->spacing[1];
    v.origin[2] = (double)zlo * j->dz;
    memcpy(v.spacing, j->spacing, sizeof v.spacing);
    v.origin[0] += (double)j->wd.wx0 * pi->spacing_x * f;
    v.origin[1] += (double)j->wd.wy0 * pi->spacing_y * f;
    hd->vol = v;
    scene tmp;
    st = scene_init(&tmp, &j->out, 1, e);
    if (st == VF_OK) {
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &hd->vol, .surface_accel = 1};
        st = scene_add(&tmp, &d, e);
    }
    if (st != VF_OK)
        return st;
    hd->inst = tmp.inst[0];
    hd->inst.vol = &hd->vol;
    /* the builder's copy in the arena is never read: cleared, so the slot
     * holds no pointer but the ones stream_ready relocates */
    memset(tmp.inst, 0, sizeof *tmp.inst);
    hd->key = j->rq.ref.key;
    memset(&hd->hf, 0, sizeof hd->hf);
    hd->sw = NULL;
    return VF_OK;
}

static void job_publish(stream *s, loader *ld)
{
    job *j = &ld->jb;
    arena_rewind(&ld->scratch, j->mark);
    tile_ring_publish(s->ring, &j->rq.ref);
    atomic_fetch_add_explicit(&s->loads, 1, memory_order_relaxed);
    j->next = STREAM_CHUNK_NONE;
    if (s->nloaders == 0)
        s->last_chunks = j->chunks;
}

/* The MAP chunk: the tile's surface map after its voxels (the slot is
 * sized for it; a tile without one is drawn through the volume path), then
 * its sweep grid's layout, whose posts the GRID chunks fill (a tile without
 * a grid keeps the frame on the ray path). Returns 1 when the slot is
 * complete (no grid to build). */
static int job_map(stream *s, loader *ld)
{
    job *j = &ld->jb;
    slot_hdr *hd = j->rq.ref.data;
    if (s->hf_thr > 0) {
        vf_err he;
        if (surface_map_build_inst(&j->out, &hd->inst, s->hf_thr, &hd->hf, &he) != VF_OK)
            memset(&hd->hf, 0, sizeof hd->hf);
    }
    vf_err se; /* hd->sw is NULL since FINISH */
    if (s->tile_sweep && hd->hf.si &&
        render_sweep_tile_begin(&j->out, &hd->inst, &hd->hf, s->sun_dir, &j->grid, &se) == VF_OK)
        return 0;
    return 1;
}

/* 1 when tile id is loaded from its ready-to-draw record. */
static int job_is_ready(const stream *s, uint32_t id)
{
    return s->ready && s->index[id].ready_bytes != 0;
}

/* A ready-to-draw load: the record (read into the slot, unless a loader
 * thread already did), its CRC, then stream_ready_decode's validation and
 * pointer fix-up. The slot then equals the one the chunks would build. */
static vf_status job_ready(stream *s, loader *ld, vf_err *e)
{
    job *j = &ld->jb;
    const pack_entry *en = &s->index[j->rq.id];
    uint8_t *slot = j->rq.ref.data;
    if (en->ready_bytes > s->slot_bytes)
        return err_set(e, VF_ERR_FORMAT, "ready record of %u bytes, slots hold %zu",
                       en->ready_bytes, s->slot_bytes);
    vf_status st =
        j->fetched ? VF_OK : s->read(s->user, en->ready_offset, slot, en->ready_bytes, e);
    if (st != VF_OK)
        return st;
    if (pack_crc32(slot, en->ready_bytes) != en->ready_crc)
        return err_set(e, VF_ERR_FORMAT, "ready record at %llu: checksum mismatch",
                       (unsigned long long)en->ready_offset);
    int nx, ny;
    pack_tile_extent(s->pi, j->rq.level, j->rq.tx, j->rq.ty, &nx, &ny);
    st = stream_ready_decode(slot, s->slot_bytes, en->ready_bytes, nx, ny, s->hf_thr, e);
    if (st != VF_OK)
        return st;
    ((slot_hdr *)(void *)slot)->key = j->rq.ref.key;
    return VF_OK;
}

static void job_begin(loader *ld, int fetched)
{
    job *j = &ld->jb;
    j->next = STREAM_CHUNK_READ;
    j->chunks = 0;
    j->fetched = fetched;
    j->mark = arena_get_mark(&ld->scratch);
}

/* The queue's oldest request, taken off (s->mu held, qlen > 0). */
static request queue_pop_locked(stream *s)
{
    request rq = s->q[s->qhead];
    s->qhead = (s->qhead + 1) % s->qcap;
    s->qlen--;
    s->qnow -= s->qnow > 0;
    return rq;
}

/* Starts the next queued load; 0 when the queue is empty. */
static int job_start(stream *s, loader *ld)
{
    pthread_mutex_lock(&s->mu);
    if (s->qlen == 0) {
        pthread_mutex_unlock(&s->mu);
        return 0;
    }
    ld->jb.rq = queue_pop_locked(s);
    pthread_mutex_unlock(&s->mu);
    job_begin(ld, 0);
    return 1;
}

/* Runs the job's next chunk; returns 1 when the load ended (ready or failed). */
static int job_step(stream *s, loader *ld)
{
    job *j = &ld->jb;
    vf_err e;
    err_clear(&e);
    vf_status st = VF_OK;
    j->chunks++;
    atomic_fetch_add_explicit(&s->chunks, 1, memory_order_relaxed);
    switch (j->next) {
    case STREAM_CHUNK_READ:
        if (job_is_ready(s, j->rq.id)) {
            if (!j->fetched && s->prefetch && s->gated) {
                /* a gated read (read ahead by the host): the copy and the
                 * slot's first-touch faults are a chunk of their own, the
                 * check and fix-up the next, so a frame that starts mid-load
                 * shares a core with one of them only */
                const pack_entry *en = &s->index[j->rq.id];
                st = en->ready_bytes > s->slot_bytes
                         ? err_set(&e, VF_ERR_FORMAT, "ready record of %u bytes, slots hold %zu",
                                   en->ready_bytes, s->slot_bytes)
                         : s->read(s->user, en->ready_offset, j->rq.ref.data, en->ready_bytes,
                                   &e);
                j->fetched = st == VF_OK;
                break;
            }
            st = job_ready(s, ld, &e);
            if (st == VF_OK) {
                job_publish(s, ld);
                return 1;
            }
            break;
        }
        st = job_read(s, ld, &e);
        j->next = STREAM_CHUNK_MEASURE;
        break;
    case STREAM_CHUNK_MEASURE:
        st = job_measure(ld, &e);
        if (j->band == j->nbands) {
            j->next = STREAM_CHUNK_BAND;
            j->band = 0;
        }
        break;
    case STREAM_CHUNK_BAND:
        st = job_band(ld, &e);
        if (j->band == j->nbands)
            j->next = STREAM_CHUNK_FINISH;
        break;
    case STREAM_CHUNK_FINISH:
        st = job_finish(s, ld, &e);
        j->next = STREAM_CHUNK_MAP;
        break;
    case STREAM_CHUNK_MAP:
        if (job_map(s, ld)) {
            job_publish(s, ld);
            return 1;
        }
        j->next = STREAM_CHUNK_GRID;
        break;
    case STREAM_CHUNK_GRID:
        if (render_sweep_tile_rows(&j->grid, (int)s->slice_rows) > 0)
            break;
        ((slot_hdr *)j->rq.ref.data)->sw = render_sweep_tile_end(&j->grid);
        job_publish(s, ld);
        return 1;
    default:
        return 0;
    }
    if (st != VF_OK) {
        job_fail(s, ld, st, &e);
        return 1;
    }
    return 0;
}

stream_chunk stream_next_chunk(stream *s)
{
    if (s->nloaders > 0)
        return STREAM_CHUNK_NONE;
    const job *j = &s->loaders[0].jb;
    if (j->next != STREAM_CHUNK_NONE)
        return j->next;
    pthread_mutex_lock(&s->mu);
    uint32_t q = s->qlen;
    pthread_mutex_unlock(&s->mu);
    return q ? STREAM_CHUNK_READ : STREAM_CHUNK_NONE;
}

uint32_t stream_slice(stream *s, uint32_t chunks, uint32_t *loads_done)
{
    uint32_t done = 0, ended = 0;
    if (s->nloaders == 0) {
        loader *ld = &s->loaders[0];
        while (done < chunks) {
            if (ld->jb.next == STREAM_CHUNK_NONE && !job_start(s, ld))
                break;
            ended += (uint32_t)job_step(s, ld);
            done++;
        }
    }
    if (loads_done)
        *loads_done = ended;
    return done;
}

uint32_t stream_last_load_chunks(const stream *s) { return s->last_chunks; }

int stream_uses_ready(const stream *s) { return s->ready; }

uint64_t stream_chunks_run(const stream *s)
{
    return atomic_load_explicit(&s->chunks, memory_order_relaxed);
}

void *stream_loader_main(void *arg)
{
    loader *ld = arg;
    stream *s = ld->s;
    pthread_mutex_lock(&s->mu);
    for (;;) {
        while (!s->stop && s->qlen == 0 && !(s->lower_now && !ld->lowered))
            pthread_cond_wait(&s->cv, &s->mu);
        if (s->stop)
            break;
        if (s->lower_now && !ld->lowered) {
            /* best effort: the frame's workers come first from now on */
            ld->lowered = 1;
            pthread_mutex_unlock(&s->mu);
            plat_thread_background();
            pthread_mutex_lock(&s->mu);
            continue;
        }
        job *j = &ld->jb;
        j->rq = queue_pop_locked(s);
        s->busy++;
        if (ld->gate_seen != s->gate_epoch) { /* idle since an earlier opening: a load */
            ld->gate_seen = s->gate_epoch;    /* begun in a frame waits for its end */
            ld->epoch_chunks = STREAM_GATE_CHUNKS;
        }
        pthread_mutex_unlock(&s->mu);
        /* The positioned read overlaps frames (it keeps the disk busy, not a
         * core); every chunk after it waits for the frame's slack, so a frame
         * that starts mid-load shares its cores with one chunk at most.
         * With a prefetch hint the host's read ahead overlaps the frames
         * instead, and the read (a copy from the host's cache and the
         * slot's first-touch faults: CPU) is the first chunk's, gated. */
        const pack_entry *en = &s->index[j->rq.id];
        vf_err e;
        err_clear(&e);
        int early = !(s->prefetch && s->gated);
        vf_status st = !early ? VF_OK
                     : job_is_ready(s, j->rq.id)
                           ? (en->ready_bytes > s->slot_bytes
                                  ? err_set(&e, VF_ERR_FORMAT, "ready record of %u bytes",
                                            en->ready_bytes)
                                  : s->read(s->user, en->ready_offset, j->rq.ref.data,
                                            en->ready_bytes, &e))
                           : s->read(s->user, en->offset, ld->buf, en->bytes, &e);
        job_begin(ld, early);
        if (st != VF_OK)
            job_fail(s, ld, st, &e);
        else
            do
                gate_wait(s, ld);
            while (!job_step(s, ld));
        pthread_mutex_lock(&s->mu);
        s->busy--;
        if (s->qlen == 0 && s->busy == 0)
            pthread_cond_broadcast(&s->idle);
    }
    pthread_mutex_unlock(&s->mu);
    return NULL;
}

vf_status stream_loader_init(stream *s, arena *a, loader *ld, vf_err *e)
{
    const pack_info *pi = s->pi;
    size_t n = (size_t)pi->side * pi->side;
    ld->s = s;
    ld->buf = arena_push(a, pi->record_bytes, 64);
    ld->h = arena_push_array(a, n, sizeof(float), 64);
    ld->rgb = arena_push_array(a, n, 3, 64);
    if (!ld->buf || !ld->h || !ld->rgb)
        return err_set(e, VF_ERR_NOMEM, "stream loader: %s", a->error);
    return arena_sub(a, &ld->scratch, stream_model_scratch_bytes(pi), "loader", e);
}

/* A loader's staging: one tile's column tables (the voxels go straight
 * into the slot, job_read). Carved after the ring, so the ring sits at the
 * same place for any loader count (tests compare slots of a threaded and an
 * inline stream byte for byte). */
vf_status stream_staging_init(stream *s, arena *a, job *j, vf_err *e)
{
    const pack_info *pi = s->pi;
    size_t cols = (size_t)pi->tile * pi->tile;
    j->lo = arena_push_array(a, cols, sizeof(int32_t), 64);
    j->top = arena_push_array(a, cols, sizeof(int32_t), 64);
    j->n = arena_push_array(a, cols, sizeof(uint16_t), 64);
    j->off = arena_push_array(a, cols, sizeof(uint32_t), 64);
    if (!j->lo || !j->top || !j->n || !j->off)
        return err_set(e, VF_ERR_NOMEM, "stream loader staging: %s", a->error);
    return VF_OK;
}

/* Claims a slot for a need and queues it; 0 when the ring is full. */
int stream_request_tile(stream *s, const need *n)
{
    if (atomic_load_explicit(&s->failed[n->id], memory_order_relaxed))
        return 1;
    tile_ref ref;
    ring_claim c = tile_ring_claim(s->ring, n->key, &ref);
    if (c == RING_PRESENT)
        return 1;
    if (c == RING_FULL)
        return 0;
    uint64_t old = s->slot_key[ref.slot];
    if (old != TILE_KEY_NONE && old != n->key)
        s->evicted[s->nevicted++] = old;
    s->slot_key[ref.slot] = n->key;
    s->req_keys[s->nreq++] = n->key;
    request rq = {.ref = ref, .id = n->id, .level = n->level, .tx = n->tx, .ty = n->ty};
    pthread_mutex_lock(&s->mu);
    if (n->later) {
        s->q[(s->qhead + s->qlen) % s->qcap] = rq;
    } else { /* after the queued views' own, ahead of the look-ahead's */
        for (uint32_t k = s->qlen; k > s->qnow; k--)
            s->q[(s->qhead + k) % s->qcap] = s->q[(s->qhead + k - 1) % s->qcap];
        s->q[(s->qhead + s->qnow) % s->qcap] = rq;
        s->qnow++;
    }
    s->qlen++;
    pthread_cond_signal(&s->cv);
    pthread_mutex_unlock(&s->mu);
    if (s->prefetch) { /* the host starts the read now; the loader finds it cached */
        const pack_entry *en = &s->index[n->id];
        if (job_is_ready(s, n->id))
            s->prefetch(s->user, en->ready_offset, en->ready_bytes);
        else
            s->prefetch(s->user, en->offset, en->bytes);
        s->prefetched++;
    }
    return 1;
}

void stream_promote(stream *s, uint64_t key)
{
    pthread_mutex_lock(&s->mu);
    for (uint32_t k = s->qnow; k < s->qlen; k++) {
        request rq = s->q[(s->qhead + k) % s->qcap];
        if (rq.ref.key != key)
            continue;
        for (; k > s->qnow; k--)
            s->q[(s->qhead + k) % s->qcap] = s->q[(s->qhead + k - 1) % s->qcap];
        s->q[(s->qhead + s->qnow) % s->qcap] = rq;
        s->qnow++;
        break;
    }
    pthread_mutex_unlock(&s->mu);
}

uint32_t stream_service(stream *s, uint32_t max)
{
    if (s->nloaders > 0)
        return 0;
    uint32_t done = 0;
    while (done < max) {
        uint32_t ended;
        if (stream_slice(s, 1, &ended) == 0)
            break;
        done += ended;
    }
    return done;
}

void stream_loaders_to_background(stream *s)
{
    pthread_mutex_lock(&s->mu);
    if (s->background && !s->lower_now) {
        s->lower_now = 1;
        pthread_cond_broadcast(&s->cv); /* idle loaders lower themselves now */
    }
    pthread_mutex_unlock(&s->mu);
}

int stream_help(stream *s, uint64_t deadline_ns)
{
    if (s->nloaders == 0) { /* the inline loader is this thread's: chunk by chunk */
        while (stream_next_chunk(s) != STREAM_CHUNK_NONE) {
            if (plat_now_ns() >= deadline_ns)
                return 1;
            stream_slice(s, 1, NULL);
        }
        return 0;
    }
    loader *ld = s->helper;
    for (;;) {
        pthread_mutex_lock(&s->mu);
        if (s->gate_closed) /* no frame renders while the owner waits */
            gate_open_locked(s);
        if (s->qlen == 0 && s->busy == 0) {
            pthread_mutex_unlock(&s->mu);
            return 0;
        }
        if (plat_now_ns() >= deadline_ns) {
            pthread_mutex_unlock(&s->mu);
            return 1;
        }
        if (s->qlen == 0) { /* the loader threads have the rest in hand */
            pthread_mutex_unlock(&s->mu);
            plat_sleep_until(plat_now_ns() + 200000u);
            continue;
        }
        /* a load on this thread, at its priority: the read, then every
         * chunk (no gate: the owner is not rendering) */
        ld->jb.rq = queue_pop_locked(s);
        s->busy++;
        pthread_mutex_unlock(&s->mu);
        job_begin(ld, 0);
        while (!job_step(s, ld))
            ;
        pthread_mutex_lock(&s->mu);
        s->busy--;
        if (s->qlen == 0 && s->busy == 0)
            pthread_cond_broadcast(&s->idle);
        pthread_mutex_unlock(&s->mu);
    }
}

void stream_drain(stream *s)
{
    if (s->nloaders == 0) {
        while (stream_service(s, UINT32_MAX))
            ;
        return;
    }
    pthread_mutex_lock(&s->mu);
    if (s->gate_closed) /* no frame renders while the caller waits: open it */
        gate_open_locked(s);
    while (s->qlen || s->busy)
        pthread_cond_wait(&s->idle, &s->mu);
    pthread_mutex_unlock(&s->mu);
}

/* ---- ready-to-draw records for the packer ------------------------------- *
 *
 * A builder is a loader without a stream around it: the same job steps
 * (READ .. GRID) run on one tile into the builder's slot buffer, then
 * stream_ready_encode makes the slot a record. A stream that loads the
 * record gets the slot these steps would have built (tests/test_stream.c:
 * ready_slot_is_byte_identical). */

struct stream_builder {
    stream s;
    loader ld;
    pack_entry en;
    uint8_t *slot;
    size_t cap;
};

size_t stream_builder_bytes(const pack_info *pi)
{
    size_t n = (size_t)pi->side * pi->side;
    return sizeof(stream_builder) + 64 + pi->record_bytes + n * 4 + n * 3 +
           stream_model_scratch_bytes(pi) + 4 * 64 + (size_t)pi->tile * pi->tile * 14 + 4 * 64 +
           stream_ready_cap(stream_slot_bytes(pi, 1)) + 64;
}

vf_status stream_builder_create(arena *a, const pack_info *pi, float thr, const double sun[3],
                                stream_builder **out, vf_err *e)
{
    *out = NULL;
    if (!(thr > 0 && thr < 255))
        return err_set(e, VF_ERR_INVALID, "ready records: threshold %g", (double)thr);
    stream_builder *b = arena_push_zero(a, sizeof *b, 64);
    if (!b)
        return err_set(e, VF_ERR_NOMEM, "ready records: %s", a->error);
    stream *s = &b->s;
    s->pi = pi;
    s->index = &b->en;
    s->hf_thr = thr;
    s->tile_sweep = 1;
    s->nloaders = 1; /* not the inline loader: no stream statistics */
    memcpy(s->sun_dir, sun, sizeof s->sun_dir);
    s->slot_bytes = stream_slot_bytes(pi, 1);
    /* stream_create's default slicing (the slot does not depend on it) */
    s->slice_rows = 2048 / pi->side < 8 ? 8 : 2048 / pi->side;
    s->slice_rows = s->slice_rows > pi->side ? pi->side : s->slice_rows;
    if (s->slice_rows * STREAM_MAX_BANDS < pi->side)
        s->slice_rows = (pi->side + STREAM_MAX_BANDS - 1) / STREAM_MAX_BANDS;
    atomic_init(&s->chunks, 0);
    vf_status st = stream_loader_init(s, a, &b->ld, e);
    if (st == VF_OK)
        st = stream_staging_init(s, a, &b->ld.jb, e);
    if (st != VF_OK)
        return st;
    b->cap = stream_ready_cap(s->slot_bytes);
    b->slot = arena_push(a, b->cap, 64);
    if (!b->slot)
        return err_set(e, VF_ERR_NOMEM, "ready records: slot: %s", a->error);
    *out = b;
    return VF_OK;
}

vf_status stream_builder_record(stream_builder *b, unsigned level, uint32_t tx, uint32_t ty,
                                const pack_entry *en, const uint8_t *rec, const uint8_t **rec_out,
                                uint32_t *bytes, vf_err *e)
{
    stream *s = &b->s;
    loader *ld = &b->ld;
    job *j = &ld->jb;
    *rec_out = NULL;
    *bytes = 0;
    b->en = *en;
    b->en.ready_bytes = 0; /* build from the tile record */
    memset(b->slot, 0, b->cap);
    memset(&j->rq, 0, sizeof j->rq);
    j->rq.ref.data = b->slot;
    j->rq.level = level;
    j->rq.tx = tx;
    j->rq.ty = ty;
    memcpy(ld->buf, rec, en->bytes); /* as a loader thread fetches it */
    job_begin(ld, 1);
    vf_status st = en->bytes == s->pi->record_bytes
                       ? job_read(s, ld, e)
                       : err_set(e, VF_ERR_INVALID, "ready records: a %u-byte tile record",
                                 en->bytes);
    while (st == VF_OK && j->band < j->nbands)
        st = job_measure(ld, e);
    j->band = 0;
    while (st == VF_OK && j->band < j->nbands)
        st = job_band(ld, e);
    if (st == VF_OK)
        st = job_finish(s, ld, e);
    if (st == VF_OK && !job_map(s, ld)) {
        while (render_sweep_tile_rows(&j->grid, (int)s->slice_rows) > 0)
            ;
        ((slot_hdr *)(void *)b->slot)->sw = render_sweep_tile_end(&j->grid);
    }
    if (st == VF_OK) {
        size_t n = stream_ready_encode(b->slot, HDR_BYTES + j->out.used, b->cap, j->stored);
        if (n == 0)
            st = err_set(e, VF_ERR_RANGE, "ready record of tile %u/%u/%u does not fit", level, tx,
                         ty);
        *bytes = (uint32_t)n;
        *rec_out = b->slot;
    }
    arena_rewind(&ld->scratch, j->mark);
    j->next = STREAM_CHUNK_NONE;
    return st;
}
