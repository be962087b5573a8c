/* Suite: pack — plan arithmetic, encode/decode round trip, the reader's
 * validation (bad magic, CRC, truncation, index outside the data, tile CRC),
 * and a pack of the real volcano DEM read back post for post. */
#include <check.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "load.h"
#include "pack.h"
#include "packer.h"
#include "stream.h"
#include "stream_internal.h"
#include "stream_ready.h"
#include "testutil.h"

static unsigned char *mem;
#define MEM (256u << 20)

static void synth(void *user, const pack_info *pi, unsigned l, uint32_t tx, uint32_t ty, float *h,
                  uint8_t *rgb)
{
    (void)user;
    uint32_t S = pi->side;
    for (uint32_t r = 0; r < S; r++)
        for (uint32_t c = 0; c < S; c++) {
            int64_t i, js;
            int in = pack_rec_post(pi, l, tx, ty, r, c, &i, &js);
            size_t o = (size_t)r * S + c;
            if (!in) {
                h[o] = NAN;
                memset(rgb + 3 * o, 0, 3);
                continue;
            }
            double x = (double)i * (1 << l), y = (double)js * (1 << l);
            h[o] = (float)(100 + 40 * sin(x * 0.05) * cos(y * 0.07) + 0.1 * x);
            rgb[3 * o] = (uint8_t)(i * 7);
            rgb[3 * o + 1] = (uint8_t)(js * 3);
            rgb[3 * o + 2] = (uint8_t)l;
        }
}

static packer_mem build_synth(pack_info *pi, uint32_t w, uint32_t h, uint32_t tile)
{
    vf_err e;
    ck_assert_int_eq(pack_plan(pi, w, h, tile, 1, 10, 12, PACK_DEFAULT_SIGMA, &e), VF_OK);
    static arena a;
    arena_init(&a, mem, MEM, "t");
    packer_mem m = {arena_push(&a, pi->file_bytes, 64), pi->file_bytes};
    ck_assert_ptr_nonnull(m.buf);
    ck_assert_int_eq(packer_build(pi, synth, NULL, packer_mem_write, &m, &a, 0, &e), VF_OK);
    return m;
}

/* A stand-in for mpi_job_minmax in one process: the ranks' partial values
 * must lie inside the whole pack's, which it returns. */
typedef struct fake_combine {
    const pack_info *ref;
    int calls;
} fake_combine;

static vf_status fake_minmax(void *user, double *v, int nmin, int n, vf_err *e)
{
    (void)e;
    fake_combine *f = user;
    ck_assert_int_eq(n, 2);
    if (nmin == 1) { /* the height range */
        ck_assert(v[0] >= f->ref->hmin && v[1] <= f->ref->hmax);
        v[0] = f->ref->hmin;
        v[1] = f->ref->hmax;
    } else { /* the largest tile and scratch */
        ck_assert(v[0] <= (double)f->ref->max_volume_bytes &&
                  v[1] <= (double)f->ref->max_scratch_bytes);
        v[0] = (double)f->ref->max_volume_bytes;
        v[1] = (double)f->ref->max_scratch_bytes;
    }
    f->calls++;
    return VF_OK;
}


/* ---- version 3: ready-to-draw records ----------------------------------- */

/* A 160 x 96 pack with ready records (tiles of 32, edge tiles cut). */
static packer_mem build_ready(arena *a, pack_info *pi, pack_entry **ix)
{
    vf_err e;
    arena_init(a, mem, MEM, "t");
    ck_assert_int_eq(pack_plan(pi, 160, 96, 32, 1, 10, 12, PACK_DEFAULT_SIGMA, &e), VF_OK);
    packer_mem m = {arena_push(a, 32u << 20, 64), 32u << 20};
    ck_assert_ptr_nonnull(m.buf);
    packer_split sp = {.threads = 2, .ready = 1};
    vf_status st = packer_build_split(pi, synth, NULL, packer_mem_write, &m, a, 0, &sp, &e);
    ck_assert_msg(st == VF_OK, "%s", e.msg);
    m.size = pi->file_bytes;
    pack_info rd;
    ck_assert_int_eq(pack_read_header(m.buf, m.size, m.size, &rd, &e), VF_OK);
    ck_assert_uint_eq(rd.ready, PACK_READY);
    ck_assert_uint_eq(rd.ready_total, pi->ready_total);
    ck_assert_uint_eq(rd.ready_layout, stream_ready_layout());
    ck_assert(rd.ready_thr == 127.5);
    *pi = rd;
    *ix = arena_push_array(a, pi->tile_count, sizeof **ix, 64);
    st = pack_read_index(pi, m.buf + pi->index_offset, m.size - pi->index_offset, *ix, &e);
    ck_assert_msg(st == VF_OK, "%s", e.msg);
    return m;
}

/* Every tile's ready record decodes into a slot of its tile's size that
 * holds a volume, an instance on it, a surface map and a sweep grid, all
 * inside the slot; and the records lie back to back after the tile data. */
START_TEST(ready_round_trip)
{
    arena a;
    pack_info pi;
    pack_entry *ix;
    packer_mem m = build_ready(&a, &pi, &ix);
    size_t sb = stream_slot_bytes(&pi, 1);
    uint8_t *slot = arena_push(&a, sb, 64);
    ck_assert_ptr_nonnull(slot);
    uint64_t at = pi.data_end;
    vf_err e;
    for (uint32_t id = 0; id < pi.tile_count; id++) {
        const pack_entry *en = &ix[id];
        ck_assert_uint_eq(en->ready_offset, at);
        at += en->ready_bytes;
        ck_assert_uint_le(en->ready_bytes, pi.ready_max);
        ck_assert_uint_eq(pack_crc32(m.buf + en->ready_offset, en->ready_bytes), en->ready_crc);
        unsigned l = 0;
        while (l + 1 < pi.levels && id >= pi.first[l + 1])
            l++;
        uint32_t tx = (id - pi.first[l]) % pi.tx[l], ty = (id - pi.first[l]) / pi.tx[l];
        int nx, ny;
        pack_tile_extent(&pi, l, tx, ty, &nx, &ny);
        memcpy(slot, m.buf + en->ready_offset, en->ready_bytes);
        vf_status st = stream_ready_decode(slot, sb, en->ready_bytes, nx, ny, 127.5f, &e);
        ck_assert_msg(st == VF_OK, "tile %u: %s", id, e.msg);
        const slot_hdr *hd = (const slot_hdr *)(const void *)slot;
        ck_assert_int_eq(hd->vol.nx, nx);
        ck_assert_int_eq(hd->vol.ny, ny);
        ck_assert_ptr_eq(hd->inst.vol, &hd->vol);
        ck_assert_ptr_eq(hd->hf.si, &hd->inst);
        ck_assert_ptr_nonnull(hd->sw);
        const uint8_t *lo = slot + HDR_BYTES, *hi = slot + en->ready_bytes;
        ck_assert((const uint8_t *)hd->vol.vox >= lo && (const uint8_t *)hd->vol.vox < hi);
        ck_assert((const uint8_t *)hd->sw->z >= lo && (const uint8_t *)hd->sw->z < hi);
        ck_assert((const uint8_t *)hd->hf.zs >= lo && (const uint8_t *)hd->hf.zs < hi);
        ck_assert_int_eq(hd->sw->cols_x, nx);
        ck_assert_float_eq(hd->hf.thr, 127.5f);
        /* the decoded volume's origin: the tile's SW corner on the level grid */
        double f = ldexp(1.0, (int)l);
        ck_assert_double_eq_tol(hd->vol.origin[0], tx * 32.0 * 10 * f, 1e-9);
        ck_assert_double_eq_tol(hd->vol.origin[1], ty * 32.0 * 12 * f, 1e-9);
    }
    ck_assert_uint_eq(at, pi.file_bytes);
}
END_TEST

static uint64_t rng_state = 88172645463325252ull;
static uint64_t rng(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return rng_state;
}

/* Hostile records: every pointer-sized word of the slot header, the sweep
 * grid's struct and the trailer set to nasty values, random bytes of the
 * column tables flipped, wrong lengths: each decode returns OK or
 * VF_ERR_FORMAT and never reads outside the record (ASan checks that in
 * the sanitizer build); the pointer and offset mutations are rejected. */
START_TEST(ready_rejects_hostile_records)
{
    arena a;
    pack_info pi;
    pack_entry *ix;
    packer_mem m = build_ready(&a, &pi, &ix);
    size_t sb = stream_slot_bytes(&pi, 1);
    const pack_entry *en = &ix[0];
    size_t n = en->ready_bytes;
    /* the slot exactly as long as the record: a read past it is out of bounds */
    uint8_t *slot = malloc(sb);
    uint8_t *rec = malloc(n);
    ck_assert_ptr_nonnull(slot);
    ck_assert_ptr_nonnull(rec);
    memcpy(rec, m.buf + en->ready_offset, n);
    vf_err e;
    memcpy(slot, rec, n);
    ck_assert_int_eq(stream_ready_decode(slot, sb, n, 32, 32, 127.5f, &e), VF_OK);
    uint32_t sw_off = (uint32_t)((const uint8_t *)((slot_hdr *)(void *)slot)->sw - slot);
    const uint64_t nasty[] = {0, 1, 2, 63, 64, 65, 4096, 4097, 0x7fffffffull, 0xffffffffull,
                              (uint64_t)n, (uint64_t)n + 1, (uint64_t)n - 1, 1ull << 40,
                              ~0ull, 0x8000000000000000ull};
    const size_t nn = sizeof nasty / sizeof nasty[0];
    uint32_t rejected = 0, tried = 0;
    /* the pointer fields: slot header words and the sweep struct's words */
    size_t spans[2][2] = {{0, sizeof(slot_hdr)}, {sw_off, sw_off + sizeof(render_sweep)}};
    for (int sp = 0; sp < 2; sp++)
        for (size_t w = spans[sp][0]; w + 8 <= spans[sp][1]; w += 8)
            for (size_t k = 0; k < nn; k++) {
                memcpy(slot, rec, n);
                uint64_t old;
                memcpy(&old, slot + w, 8);
                if (old == nasty[k])
                    continue;
                memcpy(slot + w, &nasty[k], 8);
                vf_status st = stream_ready_decode(slot, sb, n, 32, 32, 127.5f, &e);
                ck_assert(st == VF_OK || st == VF_ERR_FORMAT);
                tried++;
                rejected += st == VF_ERR_FORMAT;
            }
    ck_assert_uint_gt(tried, 1000);
    ck_assert_uint_gt(rejected, tried / 10); /* many words are values: any finite one passes */
    /* each pointer field of the volume, moved by one element or out of the record */
    const size_t vptr[] = {offsetof(slot_hdr, vol) + offsetof(volume, vox),
                           offsetof(slot_hdr, vol) + offsetof(volume, col_off),
                           offsetof(slot_hdr, vol) + offsetof(volume, col_n),
                           offsetof(slot_hdr, vol) + offsetof(volume, top),
                           offsetof(slot_hdr, hf) + offsetof(surface_map_inst, zs),
                           offsetof(slot_hdr, sw)};
    for (size_t k = 0; k < sizeof vptr / sizeof vptr[0]; k++) {
        memcpy(slot, rec, n);
        uint64_t v;
        memcpy(&v, slot + vptr[k], 8);
        v = (uint64_t)n - 8; /* an array that would run past the record */
        memcpy(slot + vptr[k], &v, 8);
        ck_assert_int_eq(stream_ready_decode(slot, sb, n, 32, 32, 127.5f, &e), VF_ERR_FORMAT);
        ck_assert_ptr_nonnull(strstr(e.msg, "ready record"));
    }
    /* the trailer's fields */
    for (size_t b = n - STREAM_READY_TRAILER; b < n; b++) {
        memcpy(slot, rec, n);
        slot[b] ^= 0x41;
        ck_assert_int_eq(stream_ready_decode(slot, sb, n, 32, 32, 127.5f, &e), VF_ERR_FORMAT);
    }
    /* random bytes anywhere (the column tables and pyramids among them) */
    for (int it = 0; it < 3000; it++) {
        memcpy(slot, rec, n);
        for (int q = 0; q < 4; q++)
            slot[rng() % (n - STREAM_READY_TRAILER)] = (uint8_t)rng();
        vf_status st = stream_ready_decode(slot, sb, n, 32, 32, 127.5f, &e);
        ck_assert(st == VF_OK || st == VF_ERR_FORMAT);
    }
    /* lengths and the caller's expectations */
    memcpy(slot, rec, n);
    ck_assert_int_eq(stream_ready_decode(slot, sb, n - 64, 32, 32, 127.5f, &e), VF_ERR_FORMAT);
    memcpy(slot, rec, n);
    ck_assert_int_eq(stream_ready_decode(slot, n - 64, n, 32, 32, 127.5f, &e), VF_ERR_FORMAT);
    memcpy(slot, rec, n);
    ck_assert_int_eq(stream_ready_decode(slot, sb, n, 31, 32, 127.5f, &e), VF_ERR_FORMAT);
    memcpy(slot, rec, n);
    ck_assert_int_eq(stream_ready_decode(slot, sb, n, 32, 32, 100.0f, &e), VF_ERR_FORMAT);
    free(rec);
    free(slot);
}
END_TEST

/* MPI's all-reduce for ranks that are threads of this process: every rank
 * calls it the same number of times; the result is the element-wise min of
 * the first nmin values and max of the rest over the ranks. Rounds
 * alternate between two buffers, so a fast rank's next round cannot
 * overwrite a round a slow rank is still reading. */
#define WORLD_CAP 1024
typedef struct fake_world {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int ranks, arrived, calls;
    unsigned gen;
    double buf[2][WORLD_CAP];
} fake_world;

static vf_status world_minmax(void *user, double *v, int nmin, int n, vf_err *e)
{
    fake_world *w = user;
    if (n > WORLD_CAP)
        return err_set(e, VF_ERR_RANGE, "fake world: %d values", n);
    pthread_mutex_lock(&w->mu);
    unsigned g = w->gen;
    double *b = w->buf[g & 1];
    for (int i = 0; i < n; i++)
        if (w->arrived == 0)
            b[i] = v[i];
        else
            b[i] = i < nmin ? (v[i] < b[i] ? v[i] : b[i]) : (v[i] > b[i] ? v[i] : b[i]);
    if (++w->arrived == w->ranks) {
        w->arrived = 0;
        w->gen++;
        w->calls++;
        pthread_cond_broadcast(&w->cv);
    } else {
        while (w->gen == g)
            pthread_cond_wait(&w->cv, &w->mu);
    }
    memcpy(v, b, (size_t)n * sizeof *v);
    pthread_mutex_unlock(&w->mu);
    return VF_OK;
}

typedef struct rank_run {
    fake_world *world;
    pack_info pi;
    packer_mem *out;
    unsigned char *mem;
    size_t mem_bytes;
    int rank, threads;
    vf_status st;
    vf_err e;
} rank_run;

static void *rank_main(void *arg)
{
    rank_run *r = arg;
    arena a;
    arena_init(&a, r->mem, r->mem_bytes, "rank");
    packer_split sp = {.threads = r->threads, .rank = r->rank, .ranks = r->world->ranks,
                       .combine = world_minmax, .user = r->world, .ready = 1};
    r->st = packer_build_split(&r->pi, synth, NULL, packer_mem_write, r->out, &a, 0, &sp, &r->e);
    return NULL;
}

/* The ready records split over 3 ranks (threads standing in for MPI
 * processes, with 2, 1 and 2 threads: the round follows the widest) are the
 * same bytes as one process's: offsets in tile order whoever built a
 * record. */
START_TEST(ready_split_over_ranks_same_bytes)
{
    arena a;
    pack_info pi;
    pack_entry *ix;
    packer_mem one = build_ready(&a, &pi, &ix);
    uint64_t bytes = pi.file_bytes;
    uint8_t *keep = malloc(bytes);
    ck_assert_ptr_nonnull(keep);
    memcpy(keep, one.buf, bytes);
    vf_err e;
    pack_info plan;
    ck_assert_int_eq(pack_plan(&plan, 160, 96, 32, 1, 10, 12, PACK_DEFAULT_SIGMA, &e), VF_OK);
    size_t cap = 32u << 20, share = (MEM - cap) / 3 & ~(size_t)63;
    packer_mem out = {mem, cap};
    memset(mem, 0, cap);
    fake_world w = {.mu = PTHREAD_MUTEX_INITIALIZER, .cv = PTHREAD_COND_INITIALIZER, .ranks = 3};
    rank_run rr[3];
    pthread_t th[3];
    static const int threads[3] = {2, 1, 2};
    for (int r = 0; r < 3; r++) {
        rr[r] = (rank_run){.world = &w, .pi = plan, .out = &out, .mem = mem + cap + r * share,
                           .mem_bytes = share, .rank = r, .threads = threads[r]};
        ck_assert_int_eq(pthread_create(&th[r], NULL, rank_main, &rr[r]), 0);
    }
    for (int r = 0; r < 3; r++) {
        pthread_join(th[r], NULL);
        ck_assert_msg(rr[r].st == VF_OK, "rank %d: %s", r, rr[r].e.msg);
        ck_assert_uint_eq(rr[r].pi.file_bytes, bytes);
        ck_assert_uint_eq(rr[r].pi.ready_total, pi.ready_total);
    }
    ck_assert_int_gt(w.calls, 3); /* range, sizes, the widest rank, the rounds */
    ck_assert_msg(!memcmp(out.buf, keep, bytes), "3 ranks' ready pack differs");
    free(keep);
}
END_TEST

/* The index's ready fields and the header's are bounds-checked; a pack of
 * an older version is refused with the version in the message. */
START_TEST(ready_index_and_version_checked)
{
    arena a;
    pack_info pi;
    pack_entry *ix;
    packer_mem m = build_ready(&a, &pi, &ix);
    vf_err e;
    pack_info rd;
    uint8_t *en0 = m.buf + pi.index_offset;
    size_t ilen = m.size - pi.index_offset;
    const struct {
        size_t at;
        uint64_t v;
        int width;
    } bad[] = {
        {32, 0, 8},                       /* before the ready data */
        {32, 1ull << 50, 8},              /* past the end */
        {40, PACK_READY_MIN - 1, 4},      /* shorter than a trailer */
        {40, 0xffffffffu, 4},             /* longer than the largest */
        {28, 1, 4},                       /* reserved */
    };
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        uint8_t save[8];
        memcpy(save, en0 + bad[k].at, 8);
        for (int b = 0; b < bad[k].width; b++)
            en0[bad[k].at + b] = (uint8_t)(bad[k].v >> (8 * b));
        ck_assert_int_eq(pack_read_index(&pi, en0, ilen, ix, &e), VF_ERR_FORMAT);
        memcpy(en0 + bad[k].at, save, 8);
    }
    /* the last record's end past the file */
    {
        uint8_t *last = en0 + (size_t)(pi.tile_count - 1) * PACK_ENTRY_BYTES;
        uint8_t save[4];
        memcpy(save, last + 40, 4);
        uint32_t b = ix[pi.tile_count - 1].ready_bytes + 64;
        for (int k = 0; k < 4; k++)
            last[40 + k] = (uint8_t)(b >> (8 * k));
        ck_assert_int_eq(pack_read_index(&pi, en0, ilen, ix, &e), VF_ERR_FORMAT);
        memcpy(last + 40, save, 4);
    }
    ck_assert_int_eq(pack_read_index(&pi, en0, ilen, ix, &e), VF_OK);
    /* header: ready total that disagrees with the file, a bad threshold, version 2 */
    uint8_t h[PACK_HEADER_BYTES];
    const struct {
        size_t at;
        uint8_t v;
    } hb[] = {{232, 0x40}, {207, 0x80}, {192, 2}, {8, 2}};
    for (size_t k = 0; k < sizeof hb / sizeof hb[0]; k++) {
        memcpy(h, m.buf, sizeof h);
        h[hb[k].at] ^= hb[k].v;
        uint32_t c = pack_crc32(h, 252);
        for (int b = 0; b < 4; b++)
            h[252 + b] = (uint8_t)(c >> (8 * b));
        vf_status st = pack_read_header(h, sizeof h, m.size, &rd, &e);
        if (hb[k].at == 8) {
            ck_assert_int_eq(st, VF_ERR_UNSUPPORTED);
            ck_assert_msg(strstr(e.msg, "pack version 1; this vfly reads version 3"), "%s",
                          e.msg);
        } else {
            ck_assert_int_eq(st, VF_ERR_FORMAT);
        }
    }
    /* a version-2 header (the field set to 2): the message names both versions */
    memcpy(h, m.buf, sizeof h);
    h[8] = 2;
    uint32_t c = pack_crc32(h, 252);
    for (int b = 0; b < 4; b++)
        h[252 + b] = (uint8_t)(c >> (8 * b));
    ck_assert_int_eq(pack_read_header(h, sizeof h, m.size, &rd, &e), VF_ERR_UNSUPPORTED);
    ck_assert_msg(strstr(e.msg, "pack version 2; this vfly reads version 3 only"), "%s", e.msg);
}
END_TEST

/* The same bytes at 1, 2 and 3 threads, and when 3 "ranks" (the MPI split,
 * run one after another into one buffer) each write their share. */
START_TEST(threads_and_ranks_same_bytes)
{
    vf_err e;
    pack_info ref;
    packer_mem one = build_synth(&ref, 300, 200, 32);
    uint8_t *keep = malloc(one.size);
    ck_assert_ptr_nonnull(keep);
    memcpy(keep, one.buf, one.size);
    for (int t = 2; t <= 3; t++) {
        pack_info pi;
        ck_assert_int_eq(pack_plan(&pi, 300, 200, 32, 1, 10, 12, PACK_DEFAULT_SIGMA, &e), VF_OK);
        arena a;
        arena_init(&a, mem, MEM, "t");
        packer_mem m = {arena_push_zero(&a, pi.file_bytes, 64), pi.file_bytes};
        packer_split sp = {.threads = t, .ranks = 1};
        ck_assert_int_eq(packer_build_split(&pi, synth, NULL, packer_mem_write, &m, &a, 0, &sp, &e),
                         VF_OK);
        ck_assert_msg(m.size == one.size && !memcmp(m.buf, keep, m.size), "%d threads differ", t);
    }
    pack_info pi;
    ck_assert_int_eq(pack_plan(&pi, 300, 200, 32, 1, 10, 12, PACK_DEFAULT_SIGMA, &e), VF_OK);
    arena a;
    arena_init(&a, mem, MEM, "t");
    packer_mem m = {arena_push_zero(&a, pi.file_bytes, 64), pi.file_bytes};
    for (int r = 0; r < 3; r++) {
        pack_info pr = pi;
        fake_combine fc = {&ref, 0};
        packer_split sp = {.threads = 2, .rank = r, .ranks = 3, .combine = fake_minmax,
                           .user = &fc};
        ck_assert_int_eq(packer_build_split(&pr, synth, NULL, packer_mem_write, &m, &a, 0, &sp, &e),
                         VF_OK);
        ck_assert_int_eq(fc.calls, 2);
    }
    ck_assert_msg(m.size == one.size && !memcmp(m.buf, keep, m.size), "3 ranks differ");
    free(keep);
}
END_TEST

START_TEST(plan_levels)
{
    pack_info pi;
    vf_err e;
    ck_assert_int_eq(pack_plan(&pi, 1000, 300, 64, 1, 30, 30, 1.0, &e), VF_OK);
    /* 1000x300 -> 500x150 -> 250x75 -> 125x38 -> 63x19 (fits one tile) */
    ck_assert_uint_eq(pi.levels, 5);
    ck_assert_uint_eq(pi.tx[0], 16);
    ck_assert_uint_eq(pi.ty[0], 5);
    ck_assert_uint_eq(pi.lw[4], 63);
    ck_assert_uint_eq(pi.lh[4], 19);
    ck_assert_uint_eq(pi.tile_count, 16 * 5 + 8 * 3 + 4 * 2 + 2 * 1 + 1);
    ck_assert_uint_eq(pi.first[1], 80);
    /* sigma 1: radius 2, apron 4 posts, records of 72 x 72 */
    ck_assert_uint_eq(pi.apron, 4);
    ck_assert_uint_eq(pi.side, 72);
    ck_assert_uint_eq(pi.record_bytes, 72 * 72 * 5);
    ck_assert_uint_eq(pi.file_bytes,
                      256 + (uint64_t)pi.tile_count * (PACK_ENTRY_BYTES + pi.record_bytes));
    int nx, ny;
    pack_tile_extent(&pi, 0, 15, 4, &nx, &ny);
    ck_assert_int_eq(nx, 1000 - 15 * 64);
    ck_assert_int_eq(ny, 300 - 4 * 64);
    ck_assert_int_eq(pack_plan(&pi, 100, 100, 48, 1, 1, 1, 1, &e), VF_ERR_RANGE);
    ck_assert_int_eq(pack_plan(&pi, 0, 100, 64, 1, 1, 1, 1, &e), VF_ERR_RANGE);
    ck_assert_int_eq(pack_plan(&pi, 10, 10, 64, 1, 0, 1, 1, &e), VF_ERR_RANGE);
    ck_assert_int_eq(pack_plan(&pi, 10, 10, 64, 1, 1, 1, -1, &e), VF_ERR_RANGE);
    ck_assert_int_eq(pack_plan(&pi, 10, 10, 64, 1, 1, 1, 9, &e), VF_ERR_RANGE);
    /* no splat: the thin sheet and the void rule still need 2 posts */
    ck_assert_int_eq(pack_plan(&pi, 10, 10, 64, 1, 1, 1, 0, &e), VF_OK);
    ck_assert_uint_eq(pi.apron, 2);
    ck_assert_uint_eq(pack_apron_for(2.0), 6);
}
END_TEST

START_TEST(crc32_known_value)
{
    /* the standard check value of CRC-32/IEEE */
    ck_assert_uint_eq(pack_crc32((const uint8_t *)"123456789", 9), 0xCBF43926u);
}
END_TEST

START_TEST(round_trip)
{
    pack_info pi, rd;
    packer_mem m = build_synth(&pi, 300, 200, 64);
    vf_err e;
    ck_assert_int_eq(pack_read_header(m.buf, m.size, m.size, &rd, &e), VF_OK);
    ck_assert_uint_eq(rd.levels, pi.levels);
    ck_assert_double_eq(rd.spacing_y, 12);
    ck_assert(rd.max_volume_bytes > 0);
    ck_assert(rd.hmin < rd.hmax);
    pack_entry *ix = malloc(rd.tile_count * sizeof *ix);
    ck_assert_int_eq(pack_read_index(&rd, m.buf + rd.index_offset, m.size - rd.index_offset, ix,
                                     &e),
                     VF_OK);
    enum { N = 72 * 72 };
    ck_assert_uint_eq(rd.side * rd.side, N);
    static float h[N], want[N];
    static uint8_t rgb[N * 3], wrgb[N * 3];
    /* every record decodes to its source within half the pack's quantum,
     * and a post decodes to the same float in every record holding it */
    for (unsigned l = 0; l < rd.levels; l++)
        for (uint32_t ty = 0; ty < rd.ty[l]; ty++)
            for (uint32_t tx = 0; tx < rd.tx[l]; tx++) {
                const pack_entry *en = &ix[pack_tile_id(&rd, l, tx, ty)];
                ck_assert_int_eq(pack_decode_tile(&rd, en, m.buf + en->offset, en->bytes, h, rgb,
                                                  &e),
                                 VF_OK);
                synth(NULL, &rd, l, tx, ty, want, wrgb);
                double step = rd.qstep;
                for (int i = 0; i < N; i++) {
                    if (isnan(want[i])) {
                        ck_assert(isnan(h[i]));
                        continue;
                    }
                    ck_assert_double_le_tol(fabs(h[i] - want[i]), step * 0.5 + 1e-3, 1e-9);
                    /* on the lattice: exactly the float of hmin + q * qstep */
                    double q = floor(((double)h[i] - rd.hmin) / step + 0.5);
                    ck_assert(h[i] == (float)(rd.hmin + q * step));
                }
                ck_assert_int_eq(memcmp(rgb, wrgb, sizeof rgb), 0);
            }
    free(ix);
}
END_TEST

START_TEST(reader_rejects_damage)
{
    pack_info pi, rd;
    packer_mem m = build_synth(&pi, 100, 100, 32);
    vf_err e;
    uint8_t *copy = malloc(m.size);
    memcpy(copy, m.buf, m.size);
    ck_assert_int_eq(pack_read_header(copy, 100, 0, &rd, &e), VF_ERR_FORMAT);
    ck_assert_int_eq(pack_read_header(copy, m.size, m.size - 1, &rd, &e), VF_ERR_FORMAT);
    ck_assert(strstr(e.msg, "truncated") != NULL);
    copy[20] ^= 1; /* height changes: the CRC catches it */
    ck_assert_int_eq(pack_read_header(copy, m.size, 0, &rd, &e), VF_ERR_FORMAT);
    ck_assert_str_eq(e.msg, "pack header checksum mismatch");
    copy[20] ^= 1;
    copy[0] = 'X';
    ck_assert_int_eq(pack_read_header(copy, m.size, 0, &rd, &e), VF_ERR_FORMAT);
    copy[0] = 'V';
    ck_assert_int_eq(pack_read_header(copy, m.size, 0, &rd, &e), VF_OK);
    /* an index entry pointing past the end */
    pack_entry *ix = malloc(rd.tile_count * sizeof *ix);
    uint8_t *en0 = copy + rd.index_offset;
    en0[7] = 0x7f;
    ck_assert_int_eq(pack_read_index(&rd, en0, m.size - rd.index_offset, ix, &e), VF_ERR_FORMAT);
    ck_assert(strstr(e.msg, "outside the data") != NULL);
    en0[7] = 0;
    ck_assert_int_eq(pack_read_index(&rd, en0, 31, ix, &e), VF_ERR_FORMAT);
    ck_assert_int_eq(pack_read_index(&rd, en0, m.size - rd.index_offset, ix, &e), VF_OK);
    /* a flipped bit in a tile: the tile CRC catches it; a short buffer is IO */
    static float h[40 * 40];
    static uint8_t rgb[40 * 40 * 3];
    copy[ix[3].offset + 17] ^= 0x10;
    ck_assert_int_eq(pack_decode_tile(&rd, &ix[3], copy + ix[3].offset, ix[3].bytes, h, rgb, &e),
                     VF_ERR_FORMAT);
    ck_assert_int_eq(pack_decode_tile(&rd, &ix[4], copy + ix[4].offset, ix[4].bytes - 1, h, rgb,
                                      &e),
                     VF_ERR_IO);
    /* every truncation of the header is refused, none crashes */
    for (size_t n = 0; n < PACK_HEADER_BYTES; n++)
        ck_assert_int_ne(pack_read_header(m.buf, n, 0, &rd, &e), VF_OK);
    free(ix);
    free(copy);
}
END_TEST

START_TEST(volcano_fixture_pack)
{
    static arena a;
    arena_init(&a, mem, MEM, "t");
    raster elev, color;
    vf_err e;
    ck_assert_int_eq(load_raster(test_data_path("raw/volcano_elev_61x87_s16le.raw"), NULL, &a,
                                 &elev, &e),
                     VF_OK);
    ck_assert_int_eq(load_raster(test_data_path("raw/volcano_color_61x87_rgb_planar.raw"), NULL,
                                 &a, &color, &e),
                     VF_OK);
    packer_mem m;
    ck_assert_int_eq(packer_build_mem(&elev, &color, 32, &a, &m, &e), VF_OK);
    pack_info pi;
    ck_assert_int_eq(pack_read_header(m.buf, m.size, m.size, &pi, &e), VF_OK);
    /* volcano: 61 x 87 posts, heights 94..195 m (MANIFEST), 10 m grid */
    ck_assert_uint_eq(pi.width, 61);
    ck_assert_uint_eq(pi.height, 87);
    ck_assert_double_eq_tol(pi.hmin, 94, 0.01);
    ck_assert_double_eq_tol(pi.hmax, 195, 0.01);
    ck_assert_double_eq_tol(pi.spacing_x, 10, 1e-9);
    ck_assert_uint_eq(pi.levels, 3); /* 61x87 -> 31x44 -> 16x22 */
    pack_entry ix[64];
    ck_assert_uint_le(pi.tile_count, 64);
    ck_assert_int_eq(pack_read_index(&pi, m.buf + pi.index_offset, m.size - pi.index_offset, ix,
                                     &e),
                     VF_OK);
    /* the north-west post is raster (0, 0): tile (0, ty_top), tile row T - (87 - 64 ... ) */
    static float h[40 * 40];
    static uint8_t rgb[40 * 40 * 3];
    ck_assert_uint_eq(pi.side, 40); /* 32 + 2 * 4 */
    uint32_t ty = 86 / 32; /* the row from the south of raster row 0 is 86 */
    const pack_entry *en = &ix[pack_tile_id(&pi, 0, 0, ty)];
    ck_assert_int_eq(pack_decode_tile(&pi, en, m.buf + en->offset, en->bytes, h, rgb, &e), VF_OK);
    uint32_t S = pi.side, r = S - 1 - (86 - (ty * 32 - pi.apron)), c = pi.apron;
    ck_assert_double_le_tol(fabs(h[r * S + c] - raster_at(&elev, 0, 0, 0)), pi.qstep, 1e-9);
    ck_assert_uint_eq(rgb[(r * S + c) * 3], (unsigned)raster_at(&color, 0, 0, 0));
    /* west of the terrain is void apron */
    ck_assert(isnan(h[r * S + c - 1]));
}
END_TEST

int main(void)
{
    mem = malloc(MEM);
    Suite *s = suite_create("pack");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, plan_levels);
    tcase_add_test(tc, threads_and_ranks_same_bytes);
    tcase_add_test(tc, crc32_known_value);
    tcase_add_test(tc, round_trip);
    tcase_add_test(tc, reader_rejects_damage);
    tcase_add_test(tc, volcano_fixture_pack);
    tcase_add_test(tc, ready_round_trip);
    tcase_add_test(tc, ready_split_over_ranks_same_bytes);
    tcase_add_test(tc, ready_rejects_hostile_records);
    tcase_add_test(tc, ready_index_and_version_checked);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    free(mem);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
