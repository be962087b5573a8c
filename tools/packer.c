/* packer — pack building: levels, per-tile measure + encode, header last.
 *
 * Tiles are written as they are produced, each at its fixed offset, so
 * memory stays at one tile per thread (plus the levels of a raster source);
 * each block's index entries follow its tiles and the header is written at
 * the end, when the height range and the largest tile are known.
 * A reader that finds a bad header CRC (e.g. an interrupted build) refuses
 * the file. */
#include "packer.h"

#include <math.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "plat.h"
#include "pool.h"
#include "render.h"
#include "stream.h"
#include "stream_ready.h"
#include "tile_model.h"

/* Tiles are dealt in blocks of PACK_BLOCK consecutive ids: block b to rank
 * b % ranks, and a rank's blocks to its threads through the pool's job
 * counter. Every tile's record and index entry go to fixed offsets, and the
 * pack-wide values (height range, largest tile) are minima and maxima, so
 * the bytes do not depend on who computed what. */
#define PACK_BLOCK 8

typedef struct pk_worker {
    float *h;
    uint8_t *rgb, *rec, *idx;
    arena *scratch;
    arena own;
    double lo, hi;
    double cpu_s; /* this worker's thread CPU time in the jobs */
    size_t max_bytes, max_scratch;
    vf_status s;
    vf_err e;
} pk_worker;

typedef struct pk_job {
    pack_info *pi;
    packer_tile_fn src;
    void *src_user;
    packer_write_fn out;
    void *out_user;
    pack_entry *ent;
    pk_worker *w;
    uint32_t rank, ranks, blocks;
    _Atomic int failed;
    _Atomic uint32_t done;
    uint32_t local_tiles;
    int tty, last_pct;
} pk_job;

static void tile_of(const pack_info *pi, uint32_t id, unsigned *l, uint32_t *tx, uint32_t *ty)
{
    unsigned k = 0;
    while (k + 1 < pi->levels && id >= pi->first[k + 1])
        k++;
    uint32_t i = id - pi->first[k];
    *l = k;
    *tx = i % pi->tx[k];
    *ty = i / pi->tx[k];
}

/* Block k of this rank: tile ids [*a, *b). */
static void block_range(const pk_job *j, uint32_t k, uint32_t *a, uint32_t *b)
{
    uint64_t g = (uint64_t)j->rank + (uint64_t)k * j->ranks;
    uint64_t lo = g * PACK_BLOCK, hi = lo + PACK_BLOCK;
    *a = (uint32_t)lo;
    *b = (uint32_t)(hi < j->pi->tile_count ? hi : j->pi->tile_count);
}

static void range_job(void *ctx, uint32_t k, uint32_t worker)
{
    pk_job *j = ctx;
    pk_worker *w = &j->w[worker];
    double c0 = plat_thread_cpu_s();
    size_t n = (size_t)j->pi->side * j->pi->side;
    uint32_t a, b;
    block_range(j, k, &a, &b);
    for (uint32_t id = a; id < b; id++) {
        unsigned l;
        uint32_t tx, ty;
        tile_of(j->pi, id, &l, &tx, &ty);
        j->src(j->src_user, j->pi, l, tx, ty, w->h, w->rgb);
        for (size_t i = 0; i < n; i++)
            if (!isnan(w->h[i])) {
                w->lo = w->h[i] < w->lo ? w->h[i] : w->lo;
                w->hi = w->h[i] > w->hi ? w->h[i] : w->hi;
            }
    }
    w->cpu_s += plat_thread_cpu_s() - c0;
}

static void tile_job(void *ctx, uint32_t k, uint32_t worker)
{
    pk_job *j = ctx;
    pk_worker *w = &j->w[worker];
    const pack_info *pi = j->pi;
    if (atomic_load(&j->failed))
        return;
    double c0 = plat_thread_cpu_s();
    uint32_t a, b;
    block_range(j, k, &a, &b);
    for (uint32_t id = a; id < b && w->s == VF_OK; id++) {
        unsigned l;
        uint32_t tx, ty;
        tile_of(pi, id, &l, &tx, &ty);
        j->src(j->src_user, pi, l, tx, ty, w->h, w->rgb);
        pack_entry *en = &j->ent[id];
        pack_encode_tile(pi, w->h, w->rgb, w->rec, en);
        en->offset = pi->data_offset + (uint64_t)id * pi->record_bytes;
        if (!(en->flags & PACK_TILE_VOID)) {
            /* measure on the decoded (quantised) posts, as loaded */
            pack_decode_tile(pi, en, w->rec, pi->record_bytes, w->h, w->rgb, NULL);
            volume v;
            size_t bytes = 0, scr = 0;
            arena_mark mm = arena_get_mark(w->scratch);
            w->s = stream_model_tile(pi, l, tx, ty, w->h, w->rgb, w->scratch, NULL, &v, NULL,
                                     &bytes, &scr, &w->e);
            arena_rewind(w->scratch, mm);
            w->max_bytes = bytes > w->max_bytes ? bytes : w->max_bytes;
            w->max_scratch = scr > w->max_scratch ? scr : w->max_scratch;
        }
        if (w->s == VF_OK)
            w->s = j->out(j->out_user, en->offset, w->rec, pi->record_bytes, &w->e);
        uint32_t done = atomic_fetch_add(&j->done, 1) + 1;
        if (j->tty && worker == 0) {
            int pct = (int)(100.0 * done / j->local_tiles);
            if (pct != j->last_pct) {
                fprintf(stderr, "\rpack: %3d%% (%u/%u tiles)", pct, done, j->local_tiles);
                j->last_pct = pct;
            }
        }
    }
    if (w->s == VF_OK) { /* the block's index entries, one write */
        for (uint32_t id = a; id < b; id++)
            pack_write_entry(&j->ent[id], w->idx + (size_t)(id - a) * PACK_ENTRY_BYTES);
        w->s = j->out(j->out_user, pi->index_offset + (uint64_t)a * PACK_ENTRY_BYTES, w->idx,
                      (size_t)(b - a) * PACK_ENTRY_BYTES, &w->e);
    }
    if (w->s != VF_OK)
        atomic_store(&j->failed, 1);
    w->cpu_s += plat_thread_cpu_s() - c0;
}

/* ---- ready-to-draw records (after the tile records) --------------------- *
 *
 * Built in rounds. A round is READY_ROUND tiles per thread of the widest
 * rank, on every rank: rank r takes the round's tiles first + k * ranks + r
 * (interleaved, so neighbouring tiles, which cost alike, go to different
 * ranks). Each job regenerates its tile's record, builds the slot with the
 * worker's stream_builder (the loader's own steps) and keeps the ready
 * record in the job's buffer. Then the ranks exchange the round's record
 * lengths and CRCs (one all-reduce by maximum: each tile's is set by one
 * rank, zero elsewhere), every rank places the round's records in tile
 * order after the previous round's and writes its own records and index
 * entries at those offsets. So offsets (and the file) depend on neither
 * the thread nor the rank count. */
#define READY_ROUND 2

typedef struct rd_job {
    pk_job *j;
    stream_builder **b; /* per worker */
    uint8_t **buf;      /* per job of a round (this rank's share) */
    uint32_t *len, *crc;
    uint32_t first;     /* the round's first tile */
    size_t cap;
} rd_job;

/* Tile of this rank's job k in the round starting at first. */
static uint32_t ready_tile(const pk_job *j, uint32_t first, uint32_t k)
{
    return first + k * j->ranks + j->rank;
}

static void ready_job(void *ctx, uint32_t k, uint32_t worker)
{
    rd_job *r = ctx;
    pk_job *j = r->j;
    pk_worker *w = &j->w[worker];
    const pack_info *pi = j->pi;
    uint32_t id = ready_tile(j, r->first, k);
    r->len[k] = 0;
    if (atomic_load(&j->failed) || w->s != VF_OK)
        return;
    double c0 = plat_thread_cpu_s();
    unsigned l;
    uint32_t tx, ty;
    tile_of(pi, id, &l, &tx, &ty);
    j->src(j->src_user, pi, l, tx, ty, w->h, w->rgb);
    pack_entry en;
    pack_encode_tile(pi, w->h, w->rgb, w->rec, &en);
    en.offset = pi->data_offset + (uint64_t)id * pi->record_bytes;
    j->ent[id] = en; /* as its block's rank wrote it; this rank rewrites the entry */
    if (en.flags & PACK_TILE_VOID) {
        w->cpu_s += plat_thread_cpu_s() - c0;
        return;
    }
    const uint8_t *rec;
    uint32_t n;
    w->s = stream_builder_record(r->b[worker], l, tx, ty, &en, w->rec, &rec, &n, &w->e);
    if (w->s == VF_OK && n > r->cap)
        w->s = err_set(&w->e, VF_ERR_RANGE, "pack: ready record of %u bytes", n);
    if (w->s == VF_OK) {
        memcpy(r->buf[k], rec, n);
        r->len[k] = n;
        r->crc[k] = pack_crc32(rec, n);
    } else {
        atomic_store(&j->failed, 1);
    }
    w->cpu_s += plat_thread_cpu_s() - c0;
}

static vf_status ready_pass(pk_job *j, pool *p, int threads, const packer_split *sp, vf_err *e)
{
    pack_info *pi = j->pi;
    render_opts po;
    render_opts_preset(&po, VF_QUALITY_BALANCED); /* every preset's threshold */
    pi->ready_thr = po.threshold;
    stream_default_sun(pi->ready_sun);
    pi->ready_layout = stream_ready_layout();
    /* the round: READY_ROUND jobs per thread of the widest rank, per rank */
    double widest = threads;
    if (j->ranks > 1) {
        vf_status s = sp->combine(sp->user, &widest, 0, 1, e);
        if (s != VF_OK)
            return s;
    }
    uint32_t per = READY_ROUND * (uint32_t)widest; /* this rank's jobs a round */
    uint32_t round = per * j->ranks;                /* tiles a round */
    rd_job r = {.j = j};
    r.cap = stream_ready_cap(stream_slot_bytes(pi, 1));
    for (int t = 0; t < threads; t++)
        arena_rewind(j->w[t].scratch, 0);
    arena *a0 = j->w[0].scratch;
    r.b = arena_push_zero(a0, (size_t)threads * sizeof *r.b, 64);
    r.buf = arena_push_zero(a0, per * sizeof *r.buf, 64);
    r.len = arena_push_zero(a0, per * sizeof *r.len, 64);
    r.crc = arena_push_zero(a0, per * sizeof *r.crc, 64);
    double *all = arena_push_zero(a0, 2 * (size_t)round * sizeof *all, 64); /* len, crc */
    if (!r.b || !r.buf || !r.len || !r.crc || !all)
        return err_set(e, VF_ERR_NOMEM, "pack: ready records: %s", a0->error);
    for (int t = 0; t < threads; t++) {
        vf_status s = stream_builder_create(j->w[t].scratch, pi, (float)pi->ready_thr,
                                            pi->ready_sun, &r.b[t], e);
        if (s != VF_OK)
            return s;
    }
    for (uint32_t k = 0; k < per; k++) { /* the buffers, spread over the workers' arenas */
        arena *wa = j->w[k % (uint32_t)threads].scratch;
        r.buf[k] = arena_push(wa, r.cap, 64);
        if (!r.buf[k])
            return err_set(e, VF_ERR_NOMEM, "pack: ready records: %s", wa->error);
    }
    uint64_t off = pi->data_end;
    uint32_t largest = 0;
    int tty = j->tty;
    int last = -1;
    for (uint32_t first = 0; first < pi->tile_count; first += round) {
        uint32_t n = 0; /* this rank's jobs in the round */
        while (n < per && ready_tile(j, first, n) < pi->tile_count)
            n++;
        r.first = first;
        pool_run(p, ready_job, &r, n);
        for (int t = 0; t < threads; t++)
            if (j->w[t].s != VF_OK) {
                *e = j->w[t].e;
                return j->w[t].s;
            }
        memset(all, 0, 2 * (size_t)round * sizeof *all);
        for (uint32_t k = 0; k < n; k++) {
            uint32_t i = ready_tile(j, first, k) - first;
            all[i] = r.len[k];
            all[round + i] = r.crc[k];
        }
        if (j->ranks > 1) {
            vf_status s = sp->combine(sp->user, all, 0, 2 * (int)round, e);
            if (s != VF_OK)
                return s;
        }
        uint32_t m = pi->tile_count - first < round ? pi->tile_count - first : round;
        uint32_t k = 0; /* this rank's next job */
        for (uint32_t i = 0; i < m; i++) {
            uint32_t len = (uint32_t)all[i];
            int mine = i % j->ranks == j->rank;
            if (mine) {
                pack_entry *en = &j->ent[first + i];
                en->ready_offset = len ? off : 0;
                en->ready_bytes = len;
                en->ready_crc = len ? (uint32_t)all[round + i] : 0;
                if (len) {
                    vf_status s = j->out(j->out_user, off, r.buf[k], len, e);
                    if (s != VF_OK)
                        return s;
                }
                uint8_t ent[PACK_ENTRY_BYTES];
                pack_write_entry(en, ent);
                vf_status s = j->out(j->out_user,
                                     pi->index_offset + (uint64_t)(first + i) * PACK_ENTRY_BYTES,
                                     ent, sizeof ent, e);
                if (s != VF_OK)
                    return s;
                k++;
            }
            off += len;
            largest = len > largest ? len : largest;
        }
        int pct = (int)(100.0 * (first + m) / pi->tile_count);
        if (tty && pct != last) {
            fprintf(stderr, "\rpack: ready records %3d%%", pct);
            last = pct;
        }
    }
    if (tty)
        fputc('\n', stderr);
    pack_set_ready(pi, off - pi->data_end, largest);
    return VF_OK;
}

vf_status packer_build(pack_info *pi, packer_tile_fn src, void *src_user, packer_write_fn out,
                       void *out_user, arena *a, int progress, vf_err *e)
{
    packer_split one = {.threads = 1, .rank = 0, .ranks = 1};
    return packer_build_split(pi, src, src_user, out, out_user, a, progress, &one, e);
}

vf_status packer_build_split(pack_info *pi, packer_tile_fn src, void *src_user,
                             packer_write_fn out, void *out_user, arena *a, int progress,
                             const packer_split *sp, vf_err *e)
{
    arena_mark m = arena_get_mark(a);
    int threads = sp && sp->threads > 1 ? sp->threads : 1;
    uint32_t ranks = sp && sp->ranks > 1 ? (uint32_t)sp->ranks : 1;
    uint32_t rank = sp && sp->rank > 0 ? (uint32_t)sp->rank : 0;
    if (rank >= ranks)
        return err_set(e, VF_ERR_INVALID, "pack: rank %u of %u", rank, ranks);
    size_t n = (size_t)pi->side * pi->side;
    uint32_t blocks = (pi->tile_count + PACK_BLOCK - 1) / PACK_BLOCK;
    pk_job j = {.pi = pi, .src = src, .src_user = src_user, .out = out, .out_user = out_user,
                .rank = rank, .ranks = ranks, .last_pct = -1};
    j.blocks = blocks > rank ? (blocks - rank + ranks - 1) / ranks : 0;
    for (uint32_t k = 0; k < j.blocks; k++) {
        uint32_t b0, b1;
        block_range(&j, k, &b0, &b1);
        j.local_tiles += b1 - b0;
    }
    j.ent = arena_push_array(a, pi->tile_count, sizeof *j.ent, 64);
    j.w = arena_push_zero(a, (size_t)threads * sizeof *j.w, 64);
    if (!j.ent || !j.w) {
        arena_rewind(a, m);
        return err_set(e, VF_ERR_NOMEM, "pack: %s", a->error);
    }
    pool *p = NULL;
    vf_status s = threads > 1 ? pool_create(a, threads - 1, &p, e) : VF_OK;
    if (s != VF_OK) {
        arena_rewind(a, m);
        return s;
    }
    for (int t = 0; t < threads && s == VF_OK; t++) {
        pk_worker *w = &j.w[t];
        w->h = arena_push_array(a, n, sizeof(float), 64);
        w->rgb = arena_push_array(a, n, 3, 64);
        w->rec = arena_push(a, pi->record_bytes, 64);
        w->idx = arena_push(a, PACK_BLOCK * PACK_ENTRY_BYTES, 64);
        w->lo = INFINITY;
        w->hi = -INFINITY;
        if (!w->h || !w->rgb || !w->rec || !w->idx)
            s = err_set(e, VF_ERR_NOMEM, "pack: %s", a->error);
    }
    /* the measure's scratch: the rest of the arena, shared out; each part
     * starts 64-aligned at offset 0, so the measured scratch (which counts
     * alignment padding) is the same for any thread count */
    for (int t = 0; t < threads && s == VF_OK; t++) {
        size_t share = (arena_free_bytes(a) / (size_t)(threads - t)) & ~(size_t)63;
        s = arena_sub(a, &j.w[t].own, share > 128 ? share - 128 : 0, "pack worker", e);
        j.w[t].scratch = &j.w[t].own;
    }
    if (s != VF_OK) {
        if (p)
            pool_destroy(p);
        arena_rewind(a, m);
        return s;
    }
    /* pass 1: the height range, for the pack-wide quantisation lattice
     * (unless the source knows it: the same minimum and maximum) */
    double lohi[2] = {INFINITY, -INFINITY};
    if (sp && sp->range_known) {
        lohi[0] = sp->range[0];
        lohi[1] = sp->range[1];
    } else {
        pool_run(p, range_job, &j, j.blocks);
        for (int t = 0; t < threads; t++) {
            lohi[0] = j.w[t].lo < lohi[0] ? j.w[t].lo : lohi[0];
            lohi[1] = j.w[t].hi > lohi[1] ? j.w[t].hi : lohi[1];
        }
    }
    if (sp && sp->combine)
        s = sp->combine(sp->user, lohi, 1, 2, e);
    double lo = lohi[0], hi = lohi[1];
    if (s == VF_OK && lo > hi)
        lo = hi = 0;
    if (s == VF_OK && (!isfinite(lo) || !isfinite(hi) || fabs(lo) > 1e6 || fabs(hi) > 1e6))
        s = err_set(e, VF_ERR_RANGE, "pack: heights %g..%g m", lo, hi);
    if (s == VF_OK) {
        pack_set_range(pi, lo, hi);
        j.tty = progress && isatty(2) && rank == 0;
        pool_run(p, tile_job, &j, j.blocks);
        if (j.tty)
            fputc('\n', stderr);
        for (int t = 0; t < threads && s == VF_OK; t++)
            if (j.w[t].s != VF_OK) {
                *e = j.w[t].e;
                s = j.w[t].s;
            }
    }
    double mx[2] = {0, 0};
    for (int t = 0; t < threads; t++) {
        mx[0] = (double)j.w[t].max_bytes > mx[0] ? (double)j.w[t].max_bytes : mx[0];
        mx[1] = (double)j.w[t].max_scratch > mx[1] ? (double)j.w[t].max_scratch : mx[1];
    }
    if (s == VF_OK && sp && sp->combine)
        s = sp->combine(sp->user, mx, 0, 2, e);
    if (s == VF_OK) {
        size_t max_bytes = (size_t)mx[0];
        pi->max_volume_bytes = max_bytes ? max_bytes : 4096;
        pi->max_scratch_bytes = (size_t)mx[1];
    }
    /* the ready records, on every rank once all ranks wrote their tiles
     * (the combine above waits for them) */
    if (s == VF_OK && sp && sp->ready) {
        uint64_t r0 = plat_now_ns();
        s = ready_pass(&j, p, threads, sp, e);
        if (sp->ready_s)
            *sp->ready_s = (double)(plat_now_ns() - r0) * 1e-9;
        if (s != VF_OK)
            for (int t = 0; t < threads; t++)
                if (j.w[t].s != VF_OK) { /* a worker's own error says more */
                    *e = j.w[t].e;
                    s = j.w[t].s;
                    break;
                }
    }
    if (p)
        pool_destroy(p);
    if (sp && sp->thread_cpu_s)
        for (int t = 0; t < threads; t++)
            sp->thread_cpu_s[t] = j.w[t].cpu_s;
    if (s == VF_OK && rank == 0) { /* the header last: a pack without it is refused */
        uint8_t hdr[PACK_HEADER_BYTES];
        pack_write_header(pi, hdr);
        s = out(out_user, 0, hdr, sizeof hdr, e);
    }
    arena_rewind(a, m);
    return s;
}

/* The levels of a raster source, by row bands on a pool: the colour on
 * the elevation's posts (band jobs over level-0 rows), then each level
 * from the one below (band jobs over its rows; output row j reads input
 * rows 2j and 2j + 1 only, so a band's rows are computed exactly as
 * pack_downsample computes them for the whole grid), and the minimum and
 * maximum valid height of every level (per worker, reduced after: exact,
 * so the range does not depend on the split). */
#define PREP_BAND 64 /* output rows per job */

typedef struct prep_job {
    packer_raster_src *src;
    const pack_info *pi;
    const raster *elev, *color;
    float *c0;       /* level-0 colour being filled */
    unsigned level;  /* the level being built (0: colour + level-0 range) */
    double *lo, *hi; /* per worker */
} prep_job;

static void prep_range(prep_job *j, uint32_t worker, const float *h, size_t n)
{
    double lo = j->lo[worker], hi = j->hi[worker];
    for (size_t i = 0; i < n; i++)
        if (!isnan(h[i])) {
            lo = h[i] < lo ? h[i] : lo;
            hi = h[i] > hi ? h[i] : hi;
        }
    j->lo[worker] = lo;
    j->hi[worker] = hi;
}

static void prep_band(void *ctx, uint32_t band, uint32_t worker)
{
    prep_job *j = ctx;
    const pack_info *pi = j->pi;
    unsigned l = j->level;
    uint32_t w = pi->lw[l], h = pi->lh[l];
    uint32_t r0 = band * PREP_BAND, r1 = r0 + PREP_BAND < h ? r0 + PREP_BAND : h;
    if (l == 0) {
        const raster *el = j->elev, *co = j->color;
        if (co) { /* colour on the elevation's posts (nearest), 3 channels, 0..255 */
            double k = co->type == VF_TYPE_U16 ? 1.0 / 257 : 1.0;
            for (uint32_t y = r0; y < r1; y++) {
                int cy = (int)(((double)y + 0.5) * co->height / el->height);
                for (uint32_t x = 0; x < w; x++) {
                    int cx = (int)(((double)x + 0.5) * co->width / el->width);
                    for (int ch = 0; ch < 3; ch++) {
                        int sc = co->channels >= 3 ? ch : 0;
                        j->c0[((size_t)y * w + x) * 3 + (size_t)ch] =
                            (float)(raster_at(co, cx, cy, sc) * k);
                    }
                }
            }
        }
    } else {
        uint32_t pw = pi->lw[l - 1], ph = pi->lh[l - 1];
        uint32_t in0 = 2 * r0, in1 = 2 * r1 < ph ? 2 * r1 : ph;
        float *lh = (float *)j->src->lev_h[l], *lc = (float *)j->src->lev_c[l];
        pack_downsample(j->src->lev_h[l - 1] + (size_t)in0 * pw, (int)pw, (int)(in1 - in0), 1,
                        lh + (size_t)r0 * w);
        if (lc)
            pack_downsample(j->src->lev_c[l - 1] + (size_t)in0 * pw * 3, (int)pw,
                            (int)(in1 - in0), 3, lc + (size_t)r0 * w * 3);
    }
    prep_range(j, worker, j->src->lev_h[l] + (size_t)r0 * w, (size_t)(r1 - r0) * w);
}

vf_status packer_raster_prepare_mt(packer_raster_src *src, const pack_info *pi,
                                   const raster *elev, const raster *color, arena *a,
                                   int threads, double range[2], vf_err *e)
{
    memset(src, 0, sizeof *src);
    if (elev->channels != 1)
        return err_set(e, VF_ERR_INVALID, "pack: elevation has %d channels, need 1",
                       elev->channels);
    threads = threads > 1 ? threads : 1;
    size_t n0 = (size_t)elev->width * (size_t)elev->height;
    src->lev_h[0] = elev->data;
    float *c0 = NULL;
    if (color) {
        c0 = arena_push_array(a, n0 * 3, sizeof(float), 64);
        if (!c0)
            return err_set(e, VF_ERR_NOMEM, "pack: colour: %s", a->error);
        src->lev_c[0] = c0;
        src->color_ch = 3;
    }
    for (unsigned l = 1; l < pi->levels; l++) {
        size_t n = (size_t)pi->lw[l] * pi->lh[l];
        float *lh = arena_push_array(a, n, sizeof(float), 64);
        float *lc = color ? arena_push_array(a, n * 3, sizeof(float), 64) : NULL;
        if (!lh || (color && !lc))
            return err_set(e, VF_ERR_NOMEM, "pack: level %u: %s", l, a->error);
        src->lev_h[l] = lh;
        src->lev_c[l] = lc;
    }
    /* the pool and the per-worker ranges live above the levels, freed after */
    arena_mark m = arena_get_mark(a);
    prep_job j = {.src = src, .pi = pi, .elev = elev, .color = color, .c0 = c0};
    j.lo = arena_push_array(a, (size_t)threads, sizeof(double), 64);
    j.hi = arena_push_array(a, (size_t)threads, sizeof(double), 64);
    if (!j.lo || !j.hi)
        return err_set(e, VF_ERR_NOMEM, "pack: %s", a->error);
    for (int t = 0; t < threads; t++) {
        j.lo[t] = INFINITY;
        j.hi[t] = -INFINITY;
    }
    pool *p = NULL;
    if (threads > 1 && pool_create(a, threads - 1, &p, e) != VF_OK) {
        arena_rewind(a, m);
        return e->code;
    }
    for (unsigned l = 0; l < pi->levels; l++) {
        j.level = l;
        uint32_t bands = (pi->lh[l] + PREP_BAND - 1) / PREP_BAND;
        pool_run(p, prep_band, &j, bands);
    }
    if (p)
        pool_destroy(p);
    if (range) {
        range[0] = INFINITY;
        range[1] = -INFINITY;
        for (int t = 0; t < threads; t++) {
            range[0] = j.lo[t] < range[0] ? j.lo[t] : range[0];
            range[1] = j.hi[t] > range[1] ? j.hi[t] : range[1];
        }
    }
    arena_rewind(a, m);
    return VF_OK;
}

vf_status packer_raster_prepare(packer_raster_src *src, const pack_info *pi, const raster *elev,
                                const raster *color, arena *a, vf_err *e)
{
    return packer_raster_prepare_mt(src, pi, elev, color, a, 1, NULL, e);
}

void packer_raster_tile(void *user, const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                        float *h, uint8_t *rgb)
{
    const packer_raster_src *src = user;
    pack_extract_tile(pi, level, tx, ty, src->lev_h[level], src->lev_c[level], src->color_ch, h,
                      rgb);
}

vf_status packer_mem_write(void *user, uint64_t offset, const void *buf, size_t len, vf_err *e)
{
    packer_mem *m = user;
    if (offset > m->size || len > m->size - offset)
        return err_set(e, VF_ERR_RANGE, "pack: write past the end of the buffer");
    memcpy(m->buf + offset, buf, len);
    return VF_OK;
}

vf_status packer_mem_read(void *user, uint64_t offset, void *buf, size_t len, vf_err *e)
{
    packer_mem *m = user;
    if (offset > m->size || len > m->size - offset)
        return err_set(e, VF_ERR_IO, "pack: read past the end (%llu+%zu of %llu)",
                       (unsigned long long)offset, len, (unsigned long long)m->size);
    memcpy(buf, m->buf + offset, len);
    return VF_OK;
}

vf_status packer_mem_reader(void *user, uint64_t offset, void *buf, size_t len)
{
    vf_err e;
    return packer_mem_read(user, offset, buf, len, &e);
}

void packer_spacing(const raster *r, double *sx, double *sy)
{
    *sx = *sy = 1.0;
    if (!r->g.valid || !(r->g.dx > 0) || !(r->g.dy > 0))
        return;
    if (!r->g.geographic) {
        *sx = r->g.dx;
        *sy = r->g.dy;
        return;
    }
    const double R = 6371008.8, arcsec = 3.14159265358979323846 / (180.0 * 3600.0);
    double lat = 0.5 * (r->g.south + r->g.north) * 3.14159265358979323846 / 180.0;
    *sx = r->g.dx * arcsec * R * cos(lat);
    *sy = r->g.dy * arcsec * R;
}

vf_status packer_build_mem(const raster *elev, const raster *color, uint32_t tile, arena *a,
                           packer_mem *out, vf_err *e)
{
    pack_info pi;
    double sx, sy;
    packer_spacing(elev, &sx, &sy);
    vf_status s = pack_plan(&pi, (uint32_t)elev->width, (uint32_t)elev->height, tile,
                            color != NULL, sx, sy, PACK_DEFAULT_SIGMA, e);
    if (s != VF_OK)
        return s;
    pi.g = elev->g;
    out->size = pi.file_bytes;
    out->buf = arena_push(a, pi.file_bytes, 64);
    if (!out->buf)
        return err_set(e, VF_ERR_NOMEM, "pack: %s", a->error);
    arena_mark m = arena_get_mark(a);
    packer_raster_src src;
    packer_split one = {.threads = 1, .ranks = 1, .range_known = 1};
    s = packer_raster_prepare_mt(&src, &pi, elev, color, a, 1, one.range, e);
    if (s == VF_OK)
        s = packer_build_split(&pi, packer_raster_tile, &src, packer_mem_write, out, a, 0, &one,
                               e);
    arena_rewind(a, m);
    return s;
}
