/* media_seq — media sequences streamed from a media pack (media_seq.h). */
#include "media_seq.h"

#include <math.h>
#include <pthread.h>
#include <string.h>

#include "cva.h"
#include "media_occ.h"
#include "vmp.h"

#define SEQ_DEFAULT_SLOTS 4
#define SEQ_MAX_SLOTS 64
#define SEQ_DEFAULT_RATE 30.0

enum { SLOT_FREE = 0, SLOT_LOADING, SLOT_READY };

typedef struct seq_slot {
    volume vol;
    media_occ occ; /* the frame's empty-space grid */
    int state, frame, pins;
    uint64_t used; /* stamp of the last pin or publish (LRU) */
} seq_slot;

struct media_seq {
    vf_media_seq_desc d;
    vmp_info info;
    vmp_frame *index;   /* frames */
    uint8_t *bad;       /* frames: 1 when a load of it failed (the loader skips it) */
    int nslots;
    seq_slot *slot;
    scene ss;           /* ss.inst[k]: slot k's pyramid */
    uint8_t *stage[2];  /* 0: the frame thread's, 1: the loader's */
    uint32_t lut[256];  /* code -> media voxel (as scene_volume_from_slc) */
    pthread_mutex_t mu;
    pthread_cond_t cv;
    pthread_t th;
    int have_thread, locks_made, stop;
    int want;           /* frame the clock asks for */
    int pinned;         /* slot pinned by the frame thread, -1 none */
    int shown;
    uint64_t stamp, loads, loads_inline;
};

int media_seq_frame_at(const media_seq *q, double t)
{
    double f = floor(t * q->d.rate + 1e-7);
    int n = (int)q->info.frames;
    if (!(f > 0))
        return 0;
    if (q->d.once)
        return f >= n - 1 ? n - 1 : (int)f;
    return (int)fmod(f, (double)n);
}

/* The j-th frame of the window starting at want. */
static int window_frame(const media_seq *q, int want, int j)
{
    int n = (int)q->info.frames;
    if (q->d.once)
        return want + j >= n ? n - 1 : want + j;
    return (want + j) % n;
}

static int in_window(const media_seq *q, int f)
{
    int n = (int)q->info.frames;
    if (q->d.once)
        return f >= q->want && (f - q->want < q->nslots || f == n - 1);
    int dist = ((f - q->want) % n + n) % n;
    return dist < q->nslots;
}

static int find_frame(const media_seq *q, int f)
{
    for (int k = 0; k < q->nslots; k++)
        if (q->slot[k].state != SLOT_FREE && q->slot[k].frame == f)
            return k;
    return -1;
}

/* A slot to load into: a free one, else the least recently used ready,
 * unpinned one outside the window (any outside-the-window rule dropped
 * when anywhere is 1). -1 when none. Under mu. */
static int pick_victim(const media_seq *q, int anywhere)
{
    int best = -1;
    for (int k = 0; k < q->nslots; k++) {
        const seq_slot *s = &q->slot[k];
        if (s->state == SLOT_FREE)
            return k;
        if (s->state != SLOT_READY || s->pins || (!anywhere && in_window(q, s->frame)))
            continue;
        if (best < 0 || s->used < q->slot[best].used)
            best = k;
    }
    return best;
}

/* Reads frame f into stage, checks it and builds slot k from it. Outside
 * the lock (slot k is LOADING, only this thread touches it). */
static vf_status load_frame(media_seq *q, int k, int f, uint8_t *stage, vf_err *e)
{
    const vmp_frame *fr = &q->index[f];
    vf_status s = q->d.read(q->d.user, fr->offset, stage, fr->bytes);
    if (s != VF_OK)
        return err_set(e, s, "media pack frame %d: read failed (%s)", f, vf_status_str(s));
    s = vmp_check_frame(fr, (uint32_t)f, stage, e);
    if (s != VF_OK)
        return s;
    cva_fill_volume(stage, q->lut, &q->slot[k].vol);
    media_occ_build(&q->slot[k].occ, &q->slot[k].vol);
    return scene_refresh(&q->ss, k, e);
}

/* Ends slot k's load under mu: READY, or FREE and the frame marked bad. */
static void publish(media_seq *q, int k, vf_status s)
{
    seq_slot *sl = &q->slot[k];
    if (s == VF_OK) {
        sl->state = SLOT_READY;
        sl->used = ++q->stamp;
        q->loads++;
    } else {
        q->bad[sl->frame] = 1;
        sl->state = SLOT_FREE;
        sl->frame = -1;
    }
    pthread_cond_broadcast(&q->cv);
}

static void *loader_main(void *arg)
{
    media_seq *q = arg;
    vf_err e;
    pthread_mutex_lock(&q->mu);
    while (!q->stop) {
        int k = -1, f = -1;
        for (int j = 0; j < q->nslots && k < 0; j++) {
            f = window_frame(q, q->want, j);
            if (q->bad[f] || find_frame(q, f) >= 0)
                continue;
            k = pick_victim(q, 0);
            if (k < 0)
                break;
        }
        if (k < 0) {
            pthread_cond_wait(&q->cv, &q->mu);
            continue;
        }
        q->slot[k].state = SLOT_LOADING;
        q->slot[k].frame = f;
        pthread_mutex_unlock(&q->mu);
        err_clear(&e);
        vf_status s = load_frame(q, k, f, q->stage[1], &e);
        pthread_mutex_lock(&q->mu);
        publish(q, k, s);
    }
    pthread_mutex_unlock(&q->mu);
    return NULL;
}

vf_status media_seq_open(arena *a, const vf_media_seq_desc *d, media_seq **out,
                         const volume **shape, vf_err *e)
{
    *out = NULL;
    if (!d || !d->read)
        return err_set(e, VF_ERR_INVALID, "media sequence: a read function is required");
    if (!isfinite(d->rate) || d->rate < 0 || d->rate > 1e6 || d->once < 0 || d->once > 1 ||
        d->slots < 0 || d->slots == 1 || d->slots > SEQ_MAX_SLOTS || d->loader < -1 ||
        d->loader > 0 || d->verify < 0 || d->verify > 1)
        return err_set(e, VF_ERR_INVALID,
                       "media sequence: rate 0..1e6, once 0|1, slots 0 or 2..%d, loader 0|-1, "
                       "verify 0|1",
                       SEQ_MAX_SLOTS);
    media_seq *q = arena_push_zero(a, sizeof *q, 64);
    if (!q)
        return err_set(e, VF_ERR_NOMEM, "media sequence: %s", a->error);
    q->d = *d;
    if (q->d.rate == 0)
        q->d.rate = SEQ_DEFAULT_RATE;
    q->nslots = d->slots ? d->slots : SEQ_DEFAULT_SLOTS;
    q->pinned = -1;
    q->shown = -1;
    uint8_t hdr[VMP_HEADER_BYTES];
    vf_status s = d->read(d->user, 0, hdr, sizeof hdr);
    if (s != VF_OK) {
        /* shorter than a header: say what it is when the magic is there */
        uint8_t m[8];
        if (d->read(d->user, 0, m, 8) == VF_OK && memcmp(m, VMP_MAGIC, 8) != 0)
            return err_set(e, VF_ERR_FORMAT, "not a media pack (bad magic; expected 'VFLYVMP')");
        return err_set(e, VF_ERR_IO, "media pack truncated: cannot read its %u-byte header",
                       VMP_HEADER_BYTES);
    }
    if ((s = vmp_parse_header(hdr, sizeof hdr, &q->info, e)) != VF_OK)
        return s;
    const vmp_info *in = &q->info;
    uint8_t last;
    if (d->read(d->user, in->file_bytes - 1, &last, 1) != VF_OK)
        return err_set(e, VF_ERR_IO,
                       "media pack truncated: the header says %llu bytes, its last byte "
                       "cannot be read",
                       (unsigned long long)in->file_bytes);
    size_t ib = vmp_index_bytes(in);
    uint8_t *raw = arena_push(a, ib, 8);
    q->index = arena_push_array(a, in->frames, sizeof *q->index, 8);
    q->bad = arena_push_zero(a, in->frames, 8);
    q->slot = arena_push_zero(a, (size_t)q->nslots * sizeof *q->slot, 64);
    q->stage[0] = arena_push(a, in->frame_bytes, 64);
    q->stage[1] = d->loader == 0 ? arena_push(a, in->frame_bytes, 64) : NULL;
    if (!raw || !q->index || !q->bad || !q->slot || !q->stage[0] ||
        (d->loader == 0 && !q->stage[1]))
        return err_set(e, VF_ERR_NOMEM, "media sequence: tables: %s", a->error);
    if ((s = d->read(d->user, VMP_HEADER_BYTES, raw, ib)) != VF_OK)
        return err_set(e, VF_ERR_IO, "media pack truncated in its index");
    if ((s = vmp_parse_index(in, raw, ib, q->index, e)) != VF_OK)
        return s;
    if (d->verify)
        for (uint32_t k = 0; k < in->frames; k++) {
            if (d->read(d->user, q->index[k].offset, q->stage[0], q->index[k].bytes) != VF_OK)
                return err_set(e, VF_ERR_IO, "media pack frame %u: read failed (truncated?)", k);
            if ((s = vmp_check_frame(&q->index[k], k, q->stage[0], e)) != VF_OK)
                return s;
        }
    /* the slots: a media volume each (scene_volume_from_slc's voxels) */
    for (int c = 0; c < 256; c++)
        q->lut[c] = vox_pack(200, 200, 200, (unsigned)c);
    if ((s = scene_init(&q->ss, a, q->nslots, e)) != VF_OK)
        return s;
    for (int k = 0; k < q->nslots; k++) {
        seq_slot *sl = &q->slot[k];
        sl->frame = -1;
        if ((s = volume_create_dense(a, in->nx, in->ny, in->nz, &sl->vol, e)) != VF_OK)
            return err_set(e, s, "media sequence: slot %d of %dx%dx%d: %s", k, in->nx, in->ny,
                           in->nz, e->msg);
        for (int i = 0; i < 3; i++)
            sl->vol.spacing[i] = (float)in->spacing[i];
        volume_build_accel(&sl->vol);
        if ((s = media_occ_create(a, in->nx, in->ny, in->nz, &sl->occ, e)) != VF_OK)
            return s;
        media_occ_build(&sl->occ, &sl->vol);
        scene_inst_desc sd = {.name = "media", .kind = SCENE_MEDIA, .vol = &sl->vol,
                              .surface_accel = -1};
        if ((s = scene_add(&q->ss, &sd, e)) != VF_OK)
            return s;
    }
    if (pthread_mutex_init(&q->mu, NULL) != 0)
        return err_set(e, VF_ERR_SYSTEM, "media sequence: mutex");
    if (pthread_cond_init(&q->cv, NULL) != 0) {
        pthread_mutex_destroy(&q->mu);
        return err_set(e, VF_ERR_SYSTEM, "media sequence: condition variable");
    }
    q->locks_made = 1;
    *shape = &q->slot[0].vol;
    *out = q;
    return VF_OK;
}

vf_status media_seq_start(media_seq *q, vf_err *e)
{
    if (q->d.loader != 0 || q->have_thread)
        return VF_OK;
    if (pthread_create(&q->th, NULL, loader_main, q) != 0)
        return err_set(e, VF_ERR_SYSTEM, "media sequence: cannot start the loader thread");
    q->have_thread = 1;
    return VF_OK;
}

vf_status media_seq_acquire(media_seq *q, double t, const volume **vol, const scene_accel **acc,
                            const media_occ **occ, vf_err *e)
{
    int f = media_seq_frame_at(q, t);
    pthread_mutex_lock(&q->mu);
    if (q->want != f) {
        q->want = f;
        pthread_cond_broadcast(&q->cv); /* the loader: a new window */
    }
    vf_status s = VF_OK;
    for (;;) {
        int k = find_frame(q, f);
        if (k >= 0 && q->slot[k].state == SLOT_READY) {
            q->slot[k].pins++;
            q->slot[k].used = ++q->stamp;
            q->pinned = k;
            break;
        }
        if (k < 0)
            k = pick_victim(q, 1);
        if (k >= 0 && q->slot[k].state == SLOT_LOADING) {
            pthread_cond_wait(&q->cv, &q->mu); /* the loader is building f */
            continue;
        }
        if (k < 0) {
            pthread_cond_wait(&q->cv, &q->mu); /* every slot loading: one ends soon */
            continue;
        }
        q->slot[k].state = SLOT_LOADING;
        q->slot[k].frame = f;
        pthread_mutex_unlock(&q->mu);
        s = load_frame(q, k, f, q->stage[0], e);
        pthread_mutex_lock(&q->mu);
        publish(q, k, s);
        if (s != VF_OK)
            break;
        q->loads_inline++;
    }
    if (s == VF_OK) {
        q->shown = f;
        *vol = &q->slot[q->pinned].vol;
        *acc = &q->ss.inst[q->pinned].accel;
        if (occ)
            *occ = &q->slot[q->pinned].occ;
    }
    pthread_mutex_unlock(&q->mu);
    return s;
}

void media_seq_release(media_seq *q)
{
    pthread_mutex_lock(&q->mu);
    if (q->pinned >= 0) {
        q->slot[q->pinned].pins--;
        q->pinned = -1;
        pthread_cond_broadcast(&q->cv);
    }
    pthread_mutex_unlock(&q->mu);
}

void media_seq_stats(media_seq *q, vf_media_seq_stats *o)
{
    memset(o, 0, sizeof *o);
    o->frames = q->info.frames;
    o->nx = q->info.nx;
    o->ny = q->info.ny;
    o->nz = q->info.nz;
    o->slots = q->nslots;
    pthread_mutex_lock(&q->mu);
    o->shown = q->shown;
    o->loads = q->loads;
    o->loads_inline = q->loads_inline;
    pthread_mutex_unlock(&q->mu);
}

void media_seq_close(media_seq *q)
{
    if (!q || !q->locks_made)
        return;
    if (q->have_thread) {
        pthread_mutex_lock(&q->mu);
        q->stop = 1;
        pthread_cond_broadcast(&q->cv);
        pthread_mutex_unlock(&q->mu);
        pthread_join(q->th, NULL);
        q->have_thread = 0;
    }
    pthread_cond_destroy(&q->cv);
    pthread_mutex_destroy(&q->mu);
    q->locks_made = 0;
}
