/* media — the embedding API's media volumes and instances (vfly.h,
 * "media") and their frame hook (media_frame, called by frame.c).
 *
 * The first media call carves, from the engine arena, a fixed table of
 * vf_config.max_media volumes (each copied to an RGBA volume with its
 * empty-space pyramid, built once as a scene instance: the "prototype") and
 * as many instance slots. vf_engine_load_pack adds the renderer's media
 * scratch (media_attach) once it knows the frame's instance capacity.
 * Adding an instance copies its volume's prototype and recomputes the
 * placement (the scene's transform: translate + R * scale * spacing);
 * moving shifts the translation and the world box; removing frees the slot
 * (its generation counts up, so stale ids are refused). None of them
 * allocates. The live instances are kept as a list of pointers in slot
 * order (what render_media_run takes).
 *
 * A media sequence (vf_engine_media_sequence, media_seq.c) is a volume
 * whose voxels change with the engine's clock: media_frame pins the
 * clock's frame of each sequence and points that sequence's instances at
 * its slot's voxels and pyramid for the pass (media_seq_bind), and unpins
 * after it. */
#include <math.h>
#include <string.h>

#include "engine_internal.h"
#include "fmt_slc.h"
#include "media.h"
#include "media_occ.h"
#include "media_seq.h"
#include "render_media.h"
#include "scene.h"
#include "scene_load.h"

#define MEDIA_DEFAULT_CAP 16
#define MEDIA_SLOT_BITS 16

typedef struct media_set {
    int cap;
    int nvol;
    volume *vols;        /* cap */
    uint8_t **dens;      /* cap: volume k's density, a byte a voxel (dense volumes; else NULL) */
    scene protos;        /* cap instances: volume k's prototype is protos.inst[k] */
    scene_inst *inst;    /* cap slots */
    uint16_t *gen;       /* cap: claims of each slot */
    uint8_t *used;       /* cap */
    const scene_inst **live; /* cap: the live instances in slot order */
    const uint8_t **live8;   /* cap: their volumes' dens */
    media_occ *occ;          /* cap: volume k's empty-space grid (grids; sequences: per slot) */
    const media_occ **occv;  /* cap: volume k's grid this frame (sequences: the pinned frame's) */
    const media_occ **liveo; /* cap: the live instances' grids (media_frame) */
    int nlive;
    render_media *rm;    /* media_attach's */
    media_seq **seq;     /* cap: volume k's sequence (media_seq.c), NULL for a grid */
    int *inst_vol;       /* cap: slot k's volume */
    int no_grids;        /* media_use_grids(e, 0) */
    render_media_est est;     /* the last media_estimate's */
    render_media_stats last;  /* the last media_frame's pass */
} media_set;

static vf_status media_init(vf_engine *e)
{
    if (e->media)
        return VF_OK;
    arena *a = &e->root;
    arena_mark m = arena_get_mark(a);
    int cap = e->cfg.max_media > 0 ? e->cfg.max_media : MEDIA_DEFAULT_CAP;
    if (cap > (1 << MEDIA_SLOT_BITS) - 1)
        return err_set(&e->err, VF_ERR_INVALID, "media: max_media %d (at most %d)", cap,
                       (1 << MEDIA_SLOT_BITS) - 1);
    media_set *ms = arena_push_zero(a, sizeof *ms, 64);
    vf_status s = ms ? VF_OK : VF_ERR_NOMEM;
    if (s == VF_OK) {
        ms->vols = arena_push_zero(a, (size_t)cap * sizeof(volume), 64);
        ms->inst = arena_push_zero(a, (size_t)cap * sizeof(scene_inst), 64);
        ms->gen = arena_push_zero(a, (size_t)cap * sizeof(uint16_t), 64);
        ms->used = arena_push_zero(a, (size_t)cap, 64);
        ms->live = arena_push_zero(a, (size_t)cap * sizeof(*ms->live), 64);
        ms->seq = arena_push_zero(a, (size_t)cap * sizeof(*ms->seq), 64);
        ms->inst_vol = arena_push_zero(a, (size_t)cap * sizeof(*ms->inst_vol), 64);
        ms->dens = arena_push_zero(a, (size_t)cap * sizeof(*ms->dens), 64);
        ms->live8 = arena_push_zero(a, (size_t)cap * sizeof(*ms->live8), 64);
        ms->occ = arena_push_zero(a, (size_t)cap * sizeof(*ms->occ), 64);
        ms->occv = arena_push_zero(a, (size_t)cap * sizeof(*ms->occv), 64);
        ms->liveo = arena_push_zero(a, (size_t)cap * sizeof(*ms->liveo), 64);
        if (!ms->vols || !ms->inst || !ms->gen || !ms->used || !ms->live || !ms->seq ||
            !ms->inst_vol || !ms->dens || !ms->live8 || !ms->occ || !ms->occv || !ms->liveo)
            s = VF_ERR_NOMEM;
    }
    if (s == VF_OK)
        s = scene_init(&ms->protos, a, cap, &e->err);
    if (s != VF_OK) {
        arena_rewind(a, m);
        return err_set(&e->err, VF_ERR_NOMEM, "media: table for %d: %s", cap, a->error);
    }
    ms->cap = cap;
    e->media = ms;
    return VF_OK;
}

vf_status vf_engine_media_volume(vf_engine *e, const vf_media_grid *g, int *volume_out)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!g || !g->density || !volume_out || g->nx < 1 || g->ny < 1 || g->nz < 1 ||
        g->nx > VOLUME_MAX_SIDE || g->ny > VOLUME_MAX_SIDE || g->nz > VOLUME_MAX_SIDE)
        return err_set(&e->err, VF_ERR_INVALID, "media volume: a density grid of 1..%d a side",
                       VOLUME_MAX_SIDE);
    for (int i = 0; i < 3; i++)
        if (!isfinite(g->spacing[i]) || g->spacing[i] < 0)
            return err_set(&e->err, VF_ERR_INVALID, "media volume: spacing must be >= 0");
    vf_status s = media_init(e);
    if (s != VF_OK)
        return s;
    media_set *ms = e->media;
    if (ms->nvol >= ms->cap)
        return err_set(&e->err, VF_ERR_NOMEM, "media volume: all %d volumes are used", ms->cap);
    arena *a = &e->root;
    arena_mark m = arena_get_mark(a);
    vol8 v8 = {.nx = g->nx, .ny = g->ny, .nz = g->nz, .channels = 1,
               .data = (uint8_t *)(uintptr_t)g->density};
    for (int i = 0; i < 3; i++)
        v8.spacing[i] = (float)g->spacing[i];
    volume *v = &ms->vols[ms->nvol];
    s = scene_volume_from_slc(a, &v8, NULL, v, &e->err);
    if (s == VF_OK && !v->sparse) {
        /* the march reads density only: a byte a voxel (a quarter of vox's cache lines) */
        size_t nv = (size_t)v->nx * (size_t)v->ny * (size_t)v->nz;
        uint8_t *d8 = arena_push_array(a, nv, 1, 64);
        if (!d8)
            s = err_set(&e->err, VF_ERR_NOMEM, "media volume: %s", a->error);
        for (size_t i = 0; d8 && i < nv; i++)
            d8[i] = (uint8_t)(v->vox[i] >> 24);
        ms->dens[ms->nvol] = d8;
    }
    if (s == VF_OK) {
        /* the empty-space grid the march skips with (media_occ.h) */
        s = media_occ_create(a, v->nx, v->ny, v->nz, &ms->occ[ms->nvol], &e->err);
        if (s == VF_OK) {
            media_occ_build(&ms->occ[ms->nvol], v);
            ms->occv[ms->nvol] = &ms->occ[ms->nvol];
        }
    }
    if (s == VF_OK) {
        scene_inst_desc d = {.name = "media", .kind = SCENE_MEDIA, .vol = v, .surface_accel = -1};
        s = scene_add(&ms->protos, &d, &e->err);
    }
    if (s != VF_OK) {
        arena_rewind(a, m);
        return s;
    }
    *volume_out = ms->nvol++;
    return VF_OK;
}

static void media_relist(media_set *ms)
{
    ms->nlive = 0;
    for (int k = 0; k < ms->cap; k++)
        if (ms->used[k]) {
            ms->live8[ms->nlive] = ms->dens[ms->inst_vol[k]];
            ms->live[ms->nlive++] = &ms->inst[k];
        }
}

/* in = the prototype placed as d says (scene_add's transform). */
static vf_status media_place(const media_set *ms, const vf_media_desc *d, scene_inst *in,
                             vf_err *e)
{
    const scene_inst *pr = &ms->protos.inst[d->volume];
    const volume *v = pr->vol;
    double sc[3];
    int ok = 1;
    for (int i = 0; i < 3; i++) {
        sc[i] = (d->scale[i] == 0 ? 1.0 : d->scale[i]) * (double)v->spacing[i];
        ok &= isfinite(sc[i]) && sc[i] > 0 && isfinite(d->translate[i]) &&
              isfinite(d->rotate[i]) && isfinite(d->albedo[i]) && d->albedo[i] >= 0;
    }
    if (!ok || !isfinite(d->sigma) || d->sigma < 0)
        return err_set(e, VF_ERR_INVALID,
                       "media: translate, scale, rotate, albedo and sigma must be finite "
                       "(scale > 0, albedo and sigma >= 0)");
    *in = *pr;
    scene_inst_place(in, d->translate, d->rotate, sc, d->albedo, d->sigma);
    return VF_OK;
}

static int media_slot(const media_set *ms, vf_media_id id)
{
    int k = (int)(id & ((1u << MEDIA_SLOT_BITS) - 1)) - 1;
    if (!ms || k < 0 || k >= ms->cap || !ms->used[k] || ms->gen[k] != (id >> MEDIA_SLOT_BITS))
        return -1;
    return k;
}

vf_status vf_engine_media_add(vf_engine *e, const vf_media_desc *d, vf_media_id *id)
{
    if (!e)
        return VF_ERR_INVALID;
    media_set *ms = e->media;
    if (!d || !id)
        return err_set(&e->err, VF_ERR_INVALID, "media add: a desc and an id are required");
    if (!ms || !ms->rm)
        return err_set(&e->err, VF_ERR_INVALID,
                       "media add: register volumes (vf_engine_media_volume) before "
                       "vf_engine_load_pack");
    if (d->volume < 0 || d->volume >= ms->nvol)
        return err_set(&e->err, VF_ERR_INVALID, "media add: no volume %d (%d registered)",
                       d->volume, ms->nvol);
    int k = 0;
    while (k < ms->cap && ms->used[k])
        k++;
    if (k == ms->cap)
        return err_set(&e->err, VF_ERR_NOMEM, "media add: all %d instances are used", ms->cap);
    vf_status s = media_place(ms, d, &ms->inst[k], &e->err);
    if (s != VF_OK)
        return s;
    ms->used[k] = 1;
    ms->inst_vol[k] = d->volume;
    ms->gen[k]++;
    *id = (vf_media_id)ms->gen[k] << MEDIA_SLOT_BITS | (vf_media_id)(k + 1);
    media_relist(ms);
    return VF_OK;
}

vf_status vf_engine_media_move(vf_engine *e, vf_media_id id, const double translate[3])
{
    if (!e)
        return VF_ERR_INVALID;
    int k = media_slot(e->media, id);
    if (k < 0)
        return err_set(&e->err, VF_ERR_NOT_FOUND, "media move: no instance %#x", (unsigned)id);
    if (!translate || !isfinite(translate[0]) || !isfinite(translate[1]) ||
        !isfinite(translate[2]))
        return err_set(&e->err, VF_ERR_INVALID, "media move: translate must be finite");
    scene_inst *in = &e->media->inst[k];
    memcpy(in->translate, translate, sizeof in->translate);
    scene_inst_box(in);
    return VF_OK;
}

vf_status vf_engine_media_remove(vf_engine *e, vf_media_id id)
{
    if (!e)
        return VF_ERR_INVALID;
    int k = media_slot(e->media, id);
    if (k < 0)
        return err_set(&e->err, VF_ERR_NOT_FOUND, "media remove: no instance %#x", (unsigned)id);
    e->media->used[k] = 0;
    media_relist(e->media);
    return VF_OK;
}

vf_status media_attach(vf_engine *e, arena *a, int max_instances, int max_w, int max_h,
                       vf_err *er)
{
    media_set *ms = e->media;
    if (!ms || ms->rm)
        return VF_OK;
    return render_media_create(a, ms->cap, max_instances, (int)pool_width(e->pool), max_w, max_h,
                               &ms->rm, er);
}

size_t media_attach_bytes(const vf_engine *e, int max_instances, int max_w, int max_h)
{
    const media_set *ms = e->media;
    return ms && !ms->rm ? render_media_bytes(ms->cap, max_instances, (int)pool_width(e->pool),
                                              max_w, max_h)
                         : 0;
}

int media_instances(const vf_engine *e, const scene_inst *const **out)
{
    *out = e->media ? e->media->live : NULL;
    return e->media ? e->media->nlive : 0;
}

int media_live(const vf_engine *e)
{
    return e->media ? e->media->nlive : 0;
}

/* Binds this frame's sequence voxels and lists the live instances'
 * occupancy grids beside ms->live: what the pass and its probe read.
 * media_seq_unbind ends it. */
static vf_status live_bind(vf_engine *e, vf_err *er)
{
    media_set *ms = e->media;
    vf_status s = media_seq_bind(e, er);
    if (s != VF_OK)
        return s;
    int n = 0;
    for (int k = 0; k < ms->cap; k++)
        if (ms->used[k])
            ms->liveo[n++] = ms->occv[ms->inst_vol[k]];
    return VF_OK;
}

vf_status media_frame(vf_engine *e, struct render_ctx *rc, float media_step, int res, int *drawn,
                      uint64_t *steps, vf_err *er)
{
    *drawn = 0;
    *steps = 0;
    media_set *ms = e->media;
    if (!ms || !ms->rm || ms->nlive == 0)
        return VF_OK;
    vf_status s = live_bind(e, er);
    if (s != VF_OK)
        return s;
    render_media_stats st;
    s = render_media_run(ms->rm, rc, e->pool, ms->live, ms->live8, ms->no_grids ? NULL : ms->liveo, ms->nlive,
                         media_step, res, &st, er);
    media_seq_unbind(e);
    *drawn = st.drawn;
    *steps = st.steps;
    ms->last = st;
    return s;
}

vf_status media_estimate(vf_engine *e, struct render_ctx *rc, float media_step,
                         render_media_est *est, vf_err *er)
{
    memset(est, 0, sizeof *est);
    media_set *ms = e->media;
    if (!ms || !ms->rm || ms->nlive == 0)
        return VF_OK;
    vf_status s = live_bind(e, er);
    if (s != VF_OK)
        return s;
    s = render_media_estimate(ms->rm, rc, ms->live, ms->live8, ms->no_grids ? NULL : ms->liveo,
                              ms->nlive, media_step, est, er);
    media_seq_unbind(e);
    ms->est = *est;
    return s;
}

void media_last(const vf_engine *e, render_media_est *est, render_media_stats *st)
{
    static const render_media_est e0;
    static const render_media_stats s0;
    *est = e->media ? e->media->est : e0;
    *st = e->media ? e->media->last : s0;
}

void media_use_grids(vf_engine *e, int on)
{
    if (e->media)
        e->media->no_grids = !on;
}

vf_status vf_engine_set_fog(vf_engine *e, const vf_fog *fog)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!fog || fog->density == 0) {
        memset(&e->fog, 0, sizeof e->fog);
        return VF_OK;
    }
    int ok = isfinite(fog->density) && fog->density > 0 && isfinite(fog->scale) &&
             fog->scale > 0 && isfinite(fog->base);
    for (int i = 0; i < 3; i++)
        ok &= isfinite(fog->rgb[i]) && fog->rgb[i] >= 0 && fog->rgb[i] <= 1;
    if (!ok)
        return err_set(&e->err, VF_ERR_INVALID,
                       "fog: density >= 0, scale > 0, base finite, colour in 0..1");
    e->fog = *fog;
    return VF_OK;
}

void media_scene_fog(const vf_engine *e, scene *s)
{
    s->hfog.density = e->fog.density;
    s->hfog.scale = e->fog.scale;
    s->hfog.base = e->fog.base;
    memcpy(s->hfog.rgb, e->fog.rgb, sizeof s->hfog.rgb);
}

/* ---- media sequences (media_seq.c) ------------------------------------- */

vf_status vf_engine_media_sequence(vf_engine *e, const vf_media_seq_desc *d, int *volume_out)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!volume_out)
        return err_set(&e->err, VF_ERR_INVALID, "media sequence: a volume out is required");
    if (e->media && e->media->rm)
        return err_set(&e->err, VF_ERR_INVALID,
                       "media sequence: register sequences before vf_engine_load_pack");
    vf_status s = media_init(e);
    if (s != VF_OK)
        return s;
    media_set *ms = e->media;
    if (ms->nvol >= ms->cap)
        return err_set(&e->err, VF_ERR_NOMEM, "media sequence: all %d volumes are used",
                       ms->cap);
    arena *a = &e->root;
    arena_mark m = arena_get_mark(a);
    media_seq *q = NULL;
    const volume *shape = NULL;
    s = media_seq_open(a, d, &q, &shape, &e->err);
    if (s == VF_OK) {
        scene_inst_desc sd = {.name = "media", .kind = SCENE_MEDIA, .vol = shape,
                              .surface_accel = -1};
        s = scene_add(&ms->protos, &sd, &e->err);
        if (s == VF_OK)
            s = media_seq_start(q, &e->err); /* after the prototype read slot 0 */
        if (s != VF_OK)
            media_seq_close(q);
    }
    if (s != VF_OK) {
        arena_rewind(a, m);
        return s;
    }
    ms->seq[ms->nvol] = q;
    *volume_out = ms->nvol++;
    return VF_OK;
}

vf_status vf_engine_set_time(vf_engine *e, double t_s)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!isfinite(t_s) || t_s < 0)
        return err_set(&e->err, VF_ERR_INVALID, "set time: seconds must be finite and >= 0");
    e->media_time = t_s;
    return VF_OK;
}

vf_status vf_engine_media_seq_stats(const vf_engine *e, int vol, vf_media_seq_stats *out)
{
    if (!e || !out)
        return VF_ERR_INVALID;
    const media_set *ms = e->media;
    if (!ms || vol < 0 || vol >= ms->nvol || !ms->seq[vol])
        return VF_ERR_NOT_FOUND;
    media_seq_stats(ms->seq[vol], out);
    return VF_OK;
}

/* Pins each sequence with a live instance at the engine's time and points
 * those instances at its frame's voxels and pyramid. */
vf_status media_seq_bind(vf_engine *e, vf_err *er)
{
    media_set *ms = e->media;
    for (int v = 0; v < ms->nvol; v++) {
        if (!ms->seq[v])
            continue;
        const volume *vol = NULL;
        const scene_accel *acc = NULL;
        const media_occ *oc = NULL;
        for (int k = 0; k < ms->cap; k++) {
            if (!ms->used[k] || ms->inst_vol[k] != v)
                continue;
            if (!vol) {
                vf_status s = media_seq_acquire(ms->seq[v], e->media_time, &vol, &acc, &oc, er);
                if (s != VF_OK) {
                    media_seq_unbind(e);
                    return s;
                }
            }
            ms->inst[k].vol = vol;
            ms->inst[k].accel = *acc;
            ms->occv[v] = oc;
        }
    }
    return VF_OK;
}

void media_seq_unbind(vf_engine *e)
{
    media_set *ms = e->media;
    for (int v = 0; ms && v < ms->nvol; v++)
        if (ms->seq[v]) {
            media_seq_release(ms->seq[v]);
            ms->occv[v] = NULL;
        }
}

void media_shutdown(vf_engine *e)
{
    media_set *ms = e->media;
    for (int v = 0; ms && v < ms->nvol; v++)
        if (ms->seq[v])
            media_seq_close(ms->seq[v]);
}
