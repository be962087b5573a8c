/* stream — LOD selection, requests, loaders (see stream.h for the rules).
 *
 * Ownership: the owner thread runs the scheduler (begin/end/service) and is
 * the only one to claim ring slots (tile_ring's rule). Loader threads pop
 * requests from a bounded FIFO under a mutex, then work without the lock:
 * read -> decode -> voxelize into the claimed slot -> publish (release
 * store inside tile_ring_publish makes the slot's bytes visible to any
 * thread that acquires it). Failures abandon the slot and set the tile's
 * `failed` flag (relaxed is enough: the scheduler only uses it to skip
 * re-requests, and a late view of it costs one harmless duplicate claim).
 *
 * Slot layout: a slot_hdr (volume + scene instance, both pointing into the
 * slot) followed by an arena holding the voxels and the renderer pyramid,
 * and (stream_desc.hf_threshold) the terrain surface map, so a drawn tile
 * costs the frame nothing but struct copies. */
#include "stream.h"

#include "render_sweep.h"

#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>

#include "plat_thread.h"
#include "vtm.h"

#define PLAN_CAP 4096 /* needed tiles tracked per frame */
#define STREAM_MAX_BANDS 64 /* bands per sliced load */

typedef struct slot_hdr {
    volume vol;
    scene_inst inst;
    render_hf_inst hf; /* hf.si == &inst when the tile has its surface map */
    render_sweep *sw;  /* the tile's own sweep grid (stream_desc.sweep_tiles), or NULL */
    uint64_t key;
} slot_hdr;

#define HDR_BYTES ((sizeof(slot_hdr) + 63u) & ~(size_t)63u)

typedef struct need {
    double pri;
    uint64_t key;
    uint32_t id;
    uint32_t level, tx, ty;
    uint32_t missing; /* a wanted tile not resident: its ancestors get queued */
} need;

typedef struct request {
    tile_ref ref;
    uint32_t id, level, tx, ty;
} request;

/* A record's window: its posts inside the level grid (the tile and the
 * apron that exists), columns from the west, rows from the south. */
typedef struct window {
    int64_t x0, y0;   /* the record's SW post */
    int64_t wx0, wy0; /* the window's SW post */
    int ww, wh;       /* window posts */
    int nx, ny;       /* the tile's own posts */
} window;

/* A load in progress, prepared one bounded chunk at a time and resumed
 * where it stopped: by stream_slice (inline, loaders = 0) or by a loader
 * thread, which waits at the loader gate between chunks. */
typedef struct job {
    request rq;
    stream_chunk next; /* STREAM_CHUNK_NONE: no load in progress */
    window wd;
    int ci, cj;              /* the tile's SW post in the window */
    int band, nbands, rows;  /* tile rows per band */
    float *eh, *ec;          /* the window's posts, in the loader's scratch */
    raster er, cr;
    vtm_plan plan;           /* the window, as nbands vtm tiles (rows) */
    vtm_tile bt[STREAM_MAX_BANDS];
    int z0w;                 /* the window's lowest voxel (min over the bands) */
    size_t est, touch;       /* the bands' stored voxels; slot bytes to pre-touch */
    arena_mark mark;         /* the loader's scratch before the job */
    arena out;               /* the slot's arena */
    /* the tile's columns as the bands deliver them; z global (voxel index) */
    int32_t *lo, *top;       /* top INT32_MIN: empty column */
    uint16_t *n;
    uint32_t *off;
    uint32_t *vox;           /* in the slot itself, where FINISH's volume puts its voxels */
    size_t stored, cap;
    double dz;
    float spacing[3];
    uint32_t chunks;         /* chunks this load took so far */
    render_sweep_tile_build grid; /* the tile's sweep grid, built in GRID chunks */
    int fetched;             /* the record is in the loader's buffer (a loader thread
                                reads it before the first chunk, outside the gate) */
} job;

typedef struct loader {
    stream *s;
    pthread_t th;
    arena scratch;
    uint8_t *buf; /* record_bytes */
    float *h;
    uint8_t *rgb;
    int started;
    int lowered;        /* this thread has put itself at background priority */
    uint64_t gate_seen;    /* the gate's epoch at this loader's last chunk start */
    uint32_t epoch_chunks; /* chunks this loader started in that epoch */
    job jb; /* the load in progress */
} loader;

struct stream {
    const pack_info *pi;
    const pack_entry *index;
    stream_read_fn read;
    void *user;
    tile_ring *ring;
    uint32_t nslots;
    uint32_t max_requests;
    double lod_px, lookahead_s;
    float hf_thr; /* 0: no surface maps */
    _Atomic unsigned char *failed; /* per tile */
    uint64_t *slot_key;            /* owner's shadow of each slot's key (evictions) */
    /* frame plan */
    need *needs;
    uint32_t nneeds;
    tile_ref *drawn;
    uint32_t ndrawn;
    uint32_t fallback, missing;
    uint32_t nwanted, nancestors, fallback_depth;
    uint32_t *stamp;   /* per tile: the frame that last queued it as an ancestor */
    uint32_t frame_no;
    uint64_t *req_keys, *evicted;
    uint32_t nreq, nevicted;
    const stream_view *view;
    double planes[5][4]; /* frustum: n . (p - eye) >= 0 inside */
    /* queue */
    pthread_mutex_t mu;
    pthread_cond_t cv, idle, gate_cv;
    int gated;           /* loader threads pause between chunks while a frame renders */
    int gate_closed;     /* a frame is rendering (stream_frame_gate) */
    uint64_t gate_epoch; /* openings so far */
    request *q;
    uint32_t qhead, qlen, qcap;
    uint32_t busy; /* requests popped, not finished */
    int stop;
    int background; /* loaders at the lowest thread priority, once lower_now */
    int lower_now;  /* stream_loaders_to_background was called (under mu) */
    int nloaders;
    loader *loaders; /* nloaders, or 1 for the inline loader */
    tile_ref *top_pins; /* the coarsest level, pinned for the stream's life */
    uint32_t ntop;
    tile_ref *lvl_pins; /* stream_pin_level's tiles (resident mode) */
    uint32_t nlvl;
    _Atomic uint64_t loads, errors;
    char last_error[160];
    vf_status last_status; /* last_error's status (a load that ran out of memory
                              is VF_ERR_NOMEM, not a read error) */
    uint32_t slice_rows;  /* inline loads: tile rows voxelized per band chunk */
    uint32_t last_chunks; /* chunks the last completed inline load took */
    _Atomic uint64_t chunks; /* chunks run by every load (stream_chunks_run) */
    int sweep_tiles;      /* loaders build each tile's sweep grid (stream_desc.sweep_tiles) */
    double sun_dir[3];    /* the sun those grids are lit by: the frames' scenes' default */
};

/* ---- tile modeling ------------------------------------------------------ */

size_t stream_model_scratch_bytes(const pack_info *pi)
{
    return (size_t)pi->max_scratch_bytes + 4096;
}

size_t stream_slot_bytes(const pack_info *pi, int sweep_tiles)
{
    return HDR_BYTES + pi->max_volume_bytes + 4096 +
           render_hf_inst_bytes((int)pi->tile, (int)pi->tile) + 256 +
           (sweep_tiles ? render_sweep_tile_bytes((int)pi->tile, (int)pi->tile) + 128 : 0);
}

/* Crops the columns [ci, ci + nx) x [cj, cj + ny) of a thin-sheet volume
 * (the voxelized window, whose k = 0 is global voxel z0 of height dz) into a
 * new thin-sheet volume in `out`, with its own z range (the lowest stored
 * voxel of the kept columns). Values are copied unchanged, so the crop holds
 * exactly the window's voxels there. */
static vf_status crop_sheet(const volume *w, int z0, double dz, int ci, int cj, int nx, int ny,
                            arena *out, volume *v, vf_err *e)
{
    int zlo = 1 << 30, zhi = -(1 << 30);
    size_t stored = 0;
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
            size_t c = (size_t)(cj + j) * (size_t)w->nx + (size_t)(ci + i);
            int lo = w->col_lo[c], n = w->col_n[c];
            zlo = lo < zlo ? lo : zlo;
            zhi = lo + n > zhi ? lo + n : zhi;
            stored += (size_t)n;
        }
    if (zhi <= zlo) { /* nothing stored (cannot happen for vtm's sheets): keep one voxel */
        zlo = 0;
        zhi = 1;
    }
    vf_status s = volume_create_sparse(out, nx, ny, zhi - zlo, stored, v, e);
    if (s != VF_OK)
        return s;
    size_t off = 0;
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
            size_t c = (size_t)(cj + j) * (size_t)w->nx + (size_t)(ci + i);
            size_t d = (size_t)j * (size_t)nx + (size_t)i;
            int n = w->col_n[c];
            v->col_off[d] = (uint32_t)off;
            v->col_lo[d] = (uint16_t)(w->col_lo[c] - zlo);
            v->col_n[d] = (uint16_t)n;
            memcpy(v->vox + off, w->vox + w->col_off[c], (size_t)n * sizeof(uint32_t));
            off += (size_t)n;
            v->top[d] = (uint16_t)(w->top[c] ? w->top[c] - zlo : 0);
        }
    volume_build_pyramid(v);
    v->origin[0] = w->origin[0] + ci * (double)w->spacing[0];
    v->origin[1] = w->origin[1] + cj * (double)w->spacing[1];
    /* from the global voxel index (w's k = 0 is z0), as the sliced loads do */
    v->origin[2] = (double)(z0 + zlo) * dz;
    memcpy(v->spacing, w->spacing, sizeof v->spacing);
    return VF_OK;
}


static void window_of(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty, window *w)
{
    int64_t T = pi->tile, A = pi->apron, S = pi->side;
    pack_tile_extent(pi, level, tx, ty, &w->nx, &w->ny);
    w->x0 = tx * T - A;
    w->y0 = ty * T - A;
    w->wx0 = w->x0 < 0 ? 0 : w->x0;
    w->wy0 = w->y0 < 0 ? 0 : w->y0;
    int64_t wx1 = w->x0 + S < (int64_t)pi->lw[level] ? w->x0 + S : (int64_t)pi->lw[level];
    int64_t wy1 = w->y0 + S < (int64_t)pi->lh[level] ? w->y0 + S : (int64_t)pi->lh[level];
    w->ww = (int)(wx1 - w->wx0);
    w->wh = (int)(wy1 - w->wy0);
}

/* Copies the window's posts out of the record (h, rgb: side^2, row 0 north)
 * into eh (ww x wh heights) and ec (RGB as floats), row 0 north, and
 * describes them as rasters. */
static void window_fill(const pack_info *pi, const window *w, const float *h, const uint8_t *rgb,
                        float *eh, float *ec, raster *er, raster *cr)
{
    int64_t S = pi->side, wy1 = w->wy0 + w->wh;
    int ww = w->ww, wh = w->wh;
    /* window row r (0 = north) is row-from-south wy1 - 1 - r = record row S-1-(js - y0) */
    for (int r = 0; r < wh; r++) {
        int64_t js = wy1 - 1 - r;
        size_t src = (size_t)(S - 1 - (js - w->y0)) * (size_t)S + (size_t)(w->wx0 - w->x0);
        for (int c = 0; c < ww; c++) {
            size_t o = (size_t)r * (size_t)ww + (size_t)c;
            eh[o] = h[src + (size_t)c];
            for (int k = 0; k < 3; k++)
                ec[o * 3 + (size_t)k] = rgb[(src + (size_t)c) * 3 + (size_t)k];
        }
    }
    *er = (raster){.width = ww, .height = wh, .channels = 1, .type = VF_TYPE_F32, .data = eh};
    *cr = (raster){.width = ww, .height = wh, .channels = 3, .type = VF_TYPE_U8, .data = ec};
    size_t np = (size_t)ww * (size_t)wh;
    for (size_t i = 0; i < np; i++)
        er->voids += isnan(eh[i]) ? 1 : 0;
}

/* The window: the record's posts that lie inside the level grid (the tile
 * and the apron that exists). vtm voxelizes it as one tile; its posts
 * outside the window would be clamped, but the apron is wide enough that
 * no voxel of the tile's own columns depends on them, so the crop equals
 * the untiled level's voxels there (tests/test_stream.c checks it). */
vf_status stream_model_tile(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                            const float *h, const uint8_t *rgb, arena *scratch, arena *out,
                            volume *vol, scene_inst *inst, size_t *bytes, size_t *scratch_need,
                            vf_err *e)
{
    window wd;
    window_of(pi, level, tx, ty, &wd);
    int nx = wd.nx, ny = wd.ny, ww = wd.ww, wh = wd.wh;
    int64_t wx0 = wd.wx0, wy0 = wd.wy0, T = pi->tile;
    arena_mark sm = arena_get_mark(scratch);
    size_t np = (size_t)ww * (size_t)wh;
    float *eh = arena_push_array(scratch, np, sizeof(float), 64);
    float *ec = arena_push_array(scratch, np * 3, sizeof(float), 64);
    if (!eh || !ec) {
        arena_rewind(scratch, sm);
        return err_set(e, VF_ERR_NOMEM, "tile scratch: %s", scratch->error);
    }
    raster er, cr;
    window_fill(pi, &wd, h, rgb, eh, ec, &er, &cr);
    double f = ldexp(1.0, (int)level);
    vtm_params prm;
    stream_tile_params(pi, level, &prm);
    vtm_plan plan;
    vtm_tile t;
    vf_status s = vtm_plan_init(&plan, &er, &cr, &prm, e);
    if (s == VF_OK)
        s = vtm_tile_measure(&plan, 0, 0, scratch, NULL, &t, e);
    if (s != VF_OK) {
        arena_rewind(scratch, sm);
        return s;
    }
    volume wv;
    s = vtm_voxelize_tile(&plan, &t, scratch, NULL, &wv, e);
    if (s != VF_OK) {
        arena_rewind(scratch, sm);
        return s;
    }
    if (scratch_need) {
        size_t mb = vtm_measure_bytes(&plan, NULL);
        *scratch_need = (scratch->used - sm) + (t.scratch_bytes > mb ? t.scratch_bytes : mb) + 256;
    }
    arena *dst = out ? out : scratch;
    size_t base = dst->used;
    size_t high0 = dst->high;
    dst->high = dst->used; /* measure this tile's own peak */
    volume v;
    s = crop_sheet(&wv, t.z0, plan.dz, (int)(tx * T - wx0), (int)(ty * T - wy0), nx, ny, dst,
                   &v, e);
    if (s == VF_OK) {
        v.origin[0] += (double)wx0 * pi->spacing_x * f;
        v.origin[1] += (double)wy0 * pi->spacing_y * f;
        *vol = v;
        scene tmp;
        s = scene_init(&tmp, dst, 1, e);
        if (s == VF_OK) {
            /* Splatted sheets: the surface pyramid skips the low-density fuzz
             * above the surface (3-4x fewer steps; images identical). */
            scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = vol, .surface_accel = 1};
            s = scene_add(&tmp, &d, e);
        }
        if (s == VF_OK && inst)
            *inst = tmp.inst[0];
    }
    if (bytes)
        *bytes = dst->high - base;
    if (dst->high < high0)
        dst->high = high0;
    if (!out)
        arena_rewind(scratch, sm);
    return s;
}

void stream_tile_params(const pack_info *pi, unsigned level, vtm_params *prm)
{
    double f = ldexp(1.0, (int)level);
    memset(prm, 0, sizeof *prm);
    prm->tiles_x = prm->tiles_y = 1;
    prm->thin = 1;
    prm->zscale = pi->dz;
    prm->splat_sigma = pi->splat_sigma;
    prm->spacing_x = pi->spacing_x * f;
    prm->spacing_y = pi->spacing_y * f;
}

/* ---- view geometry ------------------------------------------------------ */

static void cross3(const double a[3], const double b[3], double o[3])
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

static void build_frustum(stream *s, const stream_view *v)
{
    const camera *c = &v->cam;
    double ty = tan(c->fov_y / 2), tx = ty * v->w / v->h;
    double d[4][3];
    static const int sg[4][2] = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
    for (int k = 0; k < 4; k++)
        for (int i = 0; i < 3; i++)
            d[k][i] = c->fwd[i] + sg[k][0] * tx * c->right[i] + sg[k][1] * ty * c->up[i];
    for (int k = 0; k < 4; k++) {
        double n[3];
        cross3(d[k], d[(k + 1) % 4], n);
        double dot = n[0] * c->fwd[0] + n[1] * c->fwd[1] + n[2] * c->fwd[2];
        double sgn = dot < 0 ? -1 : 1;
        for (int i = 0; i < 3; i++)
            s->planes[k][i] = n[i] * sgn;
        s->planes[k][3] = 0;
    }
    for (int i = 0; i < 3; i++)
        s->planes[4][i] = c->fwd[i];
    s->planes[4][3] = 0;
}

/* 1 when the box is entirely outside one plane. */
static int box_culled(const stream *s, const double eye[3], const double lo[3],
                      const double hi[3])
{
    for (int k = 0; k < 5; k++) {
        const double *n = s->planes[k];
        double p[3]; /* the corner furthest along n */
        for (int i = 0; i < 3; i++)
            p[i] = (n[i] >= 0 ? hi[i] : lo[i]) - eye[i];
        if (n[0] * p[0] + n[1] * p[1] + n[2] * p[2] < 0)
            return 1;
    }
    return 0;
}

static double box_dist(const double eye[3], const double lo[3], const double hi[3])
{
    double d2 = 0;
    for (int i = 0; i < 3; i++) {
        double d = eye[i] < lo[i] ? lo[i] - eye[i] : eye[i] > hi[i] ? eye[i] - hi[i] : 0;
        d2 += d * d;
    }
    return sqrt(d2);
}

int stream_want_level(const pack_info *pi, const stream_view *v, double d, double lod_px)
{
    double s0 = pi->spacing_x < pi->spacing_y ? pi->spacing_x : pi->spacing_y;
    double px = 2 * tan(v->cam.fov_y / 2) / v->h; /* radians per pixel */
    double foot = (d > s0 ? d : s0) * px * (lod_px > 0 ? lod_px : 2);
    double l = floor(log2(foot / s0)) + v->lod_bias;
    int L = (int)pi->levels - 1;
    return l < 0 ? 0 : l > L ? L : (int)l;
}

static void tile_box(const stream *s, unsigned level, uint32_t tx, uint32_t ty, double lo[3],
                     double hi[3])
{
    const pack_info *pi = s->pi;
    double f = ldexp(1.0, (int)level);
    int nx, ny;
    pack_tile_extent(pi, level, tx, ty, &nx, &ny);
    const pack_entry *en = &s->index[pack_tile_id(pi, level, tx, ty)];
    lo[0] = (double)tx * pi->tile * pi->spacing_x * f;
    lo[1] = (double)ty * pi->tile * pi->spacing_y * f;
    hi[0] = lo[0] + nx * pi->spacing_x * f;
    hi[1] = lo[1] + ny * pi->spacing_y * f;
    /* the splat reaches radius voxels past the heights (apron = radius + 2) */
    double m = ((double)pi->apron - 1) * pi->dz;
    lo[2] = (double)en->hmin - m;
    hi[2] = (double)en->hmax + m;
}

/* ---- the plan ----------------------------------------------------------- */

static void add_need(stream *s, double pri, unsigned level, uint32_t tx, uint32_t ty)
{
    if (s->nneeds == PLAN_CAP)
        return;
    need *n = &s->needs[s->nneeds++];
    n->pri = pri;
    n->key = tile_key(level, tx, ty);
    n->id = pack_tile_id(s->pi, level, tx, ty);
    n->level = level;
    n->tx = tx;
    n->ty = ty;
    n->missing = 0;
}

static int emit(stream *s, uint64_t key)
{
    if (s->ndrawn == s->nslots)
        return 0;
    tile_ref r;
    if (!tile_ring_acquire(s->ring, key, &r))
        return 0;
    s->drawn[s->ndrawn++] = r;
    return 1;
}

static void unemit_to(stream *s, uint32_t mark)
{
    while (s->ndrawn > mark)
        tile_ring_release(s->ring, &s->drawn[--s->ndrawn]);
}

/* The fallback chain of a wanted tile: its ancestors below the pinned top.
 * Resident ones are touched (so the LRU keeps them while their subtree is
 * in view: they are what a missing tile falls back to); for a missing tile
 * the ones not resident are queued, each once per frame (stamp). A stand-in
 * must cover its whole subtree, so one absent ancestor makes its complete
 * siblings fall back with it: the chain is queued before every wanted tile,
 * coarsest level first, then nearest first (priority d - level * 1e12). */
#define PRI_LEVEL 1e12
static void walk_ancestors(stream *s, const need *n)
{
    const pack_info *pi = s->pi;
    for (unsigned lv = n->level + 1; lv + 1 < pi->levels; lv++) {
        uint32_t ax = n->tx >> (lv - n->level), ay = n->ty >> (lv - n->level);
        uint32_t id = pack_tile_id(pi, lv, ax, ay);
        if (s->stamp[id] == s->frame_no)
            return; /* handled this frame, and so are its ancestors */
        uint64_t key = tile_key(lv, ax, ay);
        tile_ref r;
        if (tile_ring_acquire(s->ring, key, &r)) {
            tile_ring_release(s->ring, &r); /* touch */
            s->stamp[id] = s->frame_no;
            continue;
        }
        if (!n->missing)
            continue;
        s->stamp[id] = s->frame_no;
        add_need(s, n->pri - lv * PRI_LEVEL, lv, ax, ay);
        s->nancestors++;
    }
}

/* Returns 1 when the node's visible area is covered by drawn tiles.
 * draw = 0: only collect needs (look-ahead). *minlev gets the finest level
 * of a wanted tile that is missing below the node (for fallback_depth). */
static int visit(stream *s, const double eye[3], unsigned level, uint32_t tx, uint32_t ty,
                 double pri_base, int draw, unsigned *minlev)
{
    const pack_info *pi = s->pi;
    uint32_t id = pack_tile_id(pi, level, tx, ty);
    if (s->index[id].flags & PACK_TILE_VOID)
        return 1;
    double lo[3], hi[3];
    tile_box(s, level, tx, ty, lo, hi);
    if (box_culled(s, eye, lo, hi))
        return 1;
    double d = box_dist(eye, lo, hi);
    int want = stream_want_level(pi, s->view, d, s->lod_px);
    uint64_t key = tile_key(level, tx, ty);
    if ((int)level <= want || level == 0) {
        add_need(s, pri_base + d, level, tx, ty);
        if (!draw)
            return 1;
        s->nwanted++;
        if (emit(s, key))
            return 1;
        s->missing++;
        *minlev = level < *minlev ? level : *minlev;
        if (s->nneeds && s->needs[s->nneeds - 1].key == key)
            s->needs[s->nneeds - 1].missing = 1;
        return 0;
    }
    uint32_t mark = s->ndrawn;
    int all = 1;
    unsigned sub = UINT32_MAX;
    for (uint32_t cy = 2 * ty; cy < 2 * ty + 2 && cy < pi->ty[level - 1]; cy++)
        for (uint32_t cx = 2 * tx; cx < 2 * tx + 2 && cx < pi->tx[level - 1]; cx++)
            all &= visit(s, eye, level - 1, cx, cy, pri_base, draw, &sub);
    if (all || !draw)
        return 1;
    /* some finer tile is missing: the nearest resident ancestor stands in */
    unemit_to(s, mark);
    if (emit(s, key)) {
        s->fallback++;
        uint32_t depth = level - sub;
        s->fallback_depth = depth > s->fallback_depth ? depth : s->fallback_depth;
        return 1;
    }
    *minlev = sub < *minlev ? sub : *minlev;
    /* no ancestor here either: keep what the children had */
    for (uint32_t cy = 2 * ty; cy < 2 * ty + 2 && cy < pi->ty[level - 1]; cy++)
        for (uint32_t cx = 2 * tx; cx < 2 * tx + 2 && cx < pi->tx[level - 1]; cx++) {
            uint64_t ck = tile_key(level - 1, cx, cy);
            if (tile_ring_state(s->ring, ck) == TILE_READY)
                emit(s, ck);
        }
    return 0;
}

/* Shell sort by priority (stable enough; no allocation). */
static void sort_needs(need *a, uint32_t n)
{
    static const uint32_t gaps[] = {701, 301, 132, 57, 23, 10, 4, 1};
    for (size_t g = 0; g < sizeof gaps / sizeof gaps[0]; g++) {
        uint32_t gap = gaps[g];
        for (uint32_t i = gap; i < n; i++) {
            need t = a[i];
            uint32_t j = i;
            /* nearest first; on a tie the coarser tile (the fallback) first */
            while (j >= gap && (a[j - gap].pri > t.pri ||
                                (a[j - gap].pri == t.pri && (a[j - gap].level < t.level ||
                                                             (a[j - gap].level == t.level &&
                                                              a[j - gap].key > t.key))))) {
                a[j] = a[j - gap];
                j -= gap;
            }
            a[j] = t;
        }
    }
}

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
    window_of(pi, j->rq.level, j->rq.tx, j->rq.ty, &j->wd);
    size_t np = (size_t)j->wd.ww * (size_t)j->wd.wh;
    j->eh = arena_push_array(&ld->scratch, np, sizeof(float), 64);
    j->ec = arena_push_array(&ld->scratch, np * 3, sizeof(float), 64);
    if (!j->eh || !j->ec)
        return err_set(e, VF_ERR_NOMEM, "tile scratch: %s", ld->scratch.error);
    window_fill(pi, &j->wd, ld->h, ld->rgb, j->eh, j->ec, &j->er, &j->cr);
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
    arena_init(&j->out, (unsigned char *)j->rq.ref.data + HDR_BYTES,
               tile_ring_slot_bytes(s->ring) - HDR_BYTES, "slot");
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
                     render_hf_inst_bytes(j->wd.nx, j->wd.ny) + cols * 8 + 8192;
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
 * a grid keeps the frame on the ray path). Returns 1 when the load is
 * published here (no grid to build). */
static int job_map(stream *s, loader *ld)
{
    job *j = &ld->jb;
    slot_hdr *hd = j->rq.ref.data;
    if (s->hf_thr > 0) {
        vf_err he;
        if (render_hf_build_inst(&j->out, &hd->inst, s->hf_thr, &hd->hf, &he) != VF_OK)
            memset(&hd->hf, 0, sizeof hd->hf);
    }
    vf_err se; /* hd->sw is NULL since FINISH */
    if (s->sweep_tiles && hd->hf.si &&
        render_sweep_tile_begin(&j->out, &hd->inst, &hd->hf, s->sun_dir, &j->grid, &se) == VF_OK)
        return 0;
    job_publish(s, ld);
    return 1;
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
        if (job_map(s, ld))
            return 1;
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

uint64_t stream_chunks_run(const stream *s)
{
    return atomic_load_explicit(&s->chunks, memory_order_relaxed);
}

static void *loader_main(void *arg)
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
         * that starts mid-load shares its cores with one chunk at most. */
        const pack_entry *en = &s->index[j->rq.id];
        vf_err e;
        err_clear(&e);
        vf_status st = s->read(s->user, en->offset, ld->buf, en->bytes, &e);
        job_begin(ld, 1);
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

static vf_status loader_init(stream *s, arena *a, loader *ld, vf_err *e)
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
static vf_status staging_init(stream *s, arena *a, job *j, vf_err *e)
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

size_t stream_fixed_bytes(const stream_desc *d)
{
    const pack_info *pi = d->pi;
    size_t n = (size_t)pi->side * pi->side;
    size_t per_loader = pi->record_bytes + n * 4 + n * 3 + stream_model_scratch_bytes(pi) + 4 * 64;
    int nl = d->loaders > 0 ? d->loaders : 1;
    /* the loader's staging: a tile's column tables */
    per_loader += (size_t)pi->tile * pi->tile * 14 + 4 * 64;
    size_t slots = d->slots ? d->slots : 65536;
    return 4096 + (size_t)pi->tile_count * 5 + 128 + PLAN_CAP * sizeof(need) + 64 +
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
    if (d->sweep_tiles && !(d->hf_threshold > 0))
        return err_set(e, VF_ERR_INVALID, "stream: sweep grids need the surface maps");
    size_t slot_bytes = stream_slot_bytes(pi, d->sweep_tiles);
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
    s->sweep_tiles = d->sweep_tiles != 0;
    {
        scene sun; /* the frames' scenes keep the default sun (scene_init) */
        memset(&sun, 0, sizeof sun);
        scene_set_sun(&sun, SCENE_DEFAULT_SUN_AZ, SCENE_DEFAULT_SUN_EL);
        memcpy(s->sun_dir, sun.sun_dir, sizeof s->sun_dir);
    }
    s->failed = arena_push_zero(a, pi->tile_count, 64);
    s->stamp = arena_push_zero(a, (size_t)pi->tile_count * sizeof(uint32_t), 64);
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
    if (!s->failed || !s->stamp || !s->needs || !s->drawn || !s->slot_key || !s->req_keys || !s->evicted ||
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
        vf_status st = loader_init(s, a, &s->loaders[i], e);
        if (st != VF_OK)
            return st;
    }
    vf_status st = tile_ring_create(a, slots, slot_bytes, &s->ring, e);
    for (int i = 0; i < nl && st == VF_OK; i++)
        st = staging_init(s, a, &s->loaders[i].jb, e);
    if (st != VF_OK)
        return st;
    if (pthread_mutex_init(&s->mu, NULL) || pthread_cond_init(&s->cv, NULL) ||
        pthread_cond_init(&s->idle, NULL) || pthread_cond_init(&s->gate_cv, NULL))
        return err_set(e, VF_ERR_SYSTEM, "stream: cannot create the queue lock");
    for (int i = 0; i < d->loaders; i++) {
        if (pthread_create(&s->loaders[i].th, NULL, loader_main, &s->loaders[i]) != 0) {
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
    pthread_cond_destroy(&s->cv);
    pthread_cond_destroy(&s->idle);
    pthread_cond_destroy(&s->gate_cv);
    pthread_mutex_destroy(&s->mu);
}

/* Claims a slot for a need and queues it; 0 when the ring is full. */
static int request_tile(stream *s, const need *n)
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
    s->q[(s->qhead + s->qlen) % s->qcap] = rq;
    s->qlen++;
    pthread_cond_signal(&s->cv);
    pthread_mutex_unlock(&s->mu);
    return 1;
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

vf_status stream_prime(stream *s, vf_err *e)
{
    const pack_info *pi = s->pi;
    unsigned L = pi->levels - 1;
    s->nneeds = 0;
    s->nreq = s->nevicted = 0;
    for (uint32_t ty = 0; ty < pi->ty[L]; ty++)
        for (uint32_t tx = 0; tx < pi->tx[L]; tx++)
            if (!(s->index[pack_tile_id(pi, L, tx, ty)].flags & PACK_TILE_VOID))
                add_need(s, 0, L, tx, ty);
    for (uint32_t i = 0; i < s->nneeds; i++)
        request_tile(s, &s->needs[i]);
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

vf_status stream_begin_frame(stream *s, const stream_view *v, arena *frame, scene *sc,
                             stream_stats *st, vf_err *e)
{
    const pack_info *pi = s->pi;
    tile_ring_tick(s->ring);
    s->view = v;
    s->nneeds = s->ndrawn = s->fallback = s->missing = 0;
    s->nwanted = s->nancestors = s->fallback_depth = 0;
    s->nreq = s->nevicted = 0;
    if (++s->frame_no == 0) { /* wrapped (after 2^32 frames): stale stamps could match */
        memset(s->stamp, 0, (size_t)pi->tile_count * sizeof(uint32_t));
        s->frame_no = 1;
    }
    build_frustum(s, v);
    unsigned L = pi->levels - 1;
    unsigned minlev = UINT32_MAX;
    for (uint32_t ty = 0; ty < pi->ty[L]; ty++)
        for (uint32_t tx = 0; tx < pi->tx[L]; tx++)
            visit(s, v->cam.eye, L, tx, ty, 0, 1, &minlev);
    /* the missing tiles' ancestors, nearest missing tile first */
    sort_needs(s->needs, s->nneeds);
    uint32_t nview = s->nneeds;
    for (uint32_t i = 0; i < nview; i++)
        walk_ancestors(s, &s->needs[i]);
    uint32_t now = s->nneeds;
    /* look-ahead: where the camera will be */
    double la = s->lookahead_s;
    double speed2 = v->vel[0] * v->vel[0] + v->vel[1] * v->vel[1] + v->vel[2] * v->vel[2];
    if (la > 0 && speed2 > 0) {
        double eye[3];
        for (int i = 0; i < 3; i++)
            eye[i] = v->cam.eye[i] + v->vel[i] * la;
        for (uint32_t ty = 0; ty < pi->ty[L]; ty++)
            for (uint32_t tx = 0; tx < pi->tx[L]; tx++)
                visit(s, eye, L, tx, ty, 1e15, 0, &minlev);
    }
    if (now > nview)
        sort_needs(s->needs, now);
    sort_needs(s->needs + now, s->nneeds - now);
    /* Claims this frame: at most max_requests loads outstanding (queued or
     * loading), so the queue never holds stale requests that the loaders
     * would take frames to reach: a fast camera that outruns the loaders
     * then asks for what it needs now, not for where it was seconds ago. */
    uint32_t room = s->max_requests, out;
    if (s->nloaders == 0) {
        out = s->qlen + (s->loaders[0].jb.next != STREAM_CHUNK_NONE);
    } else {
        pthread_mutex_lock(&s->mu);
        out = s->qlen + s->busy;
        pthread_mutex_unlock(&s->mu);
    }
    room = out >= room ? 0 : room - out;
    /* coarse tiles first: they are every subtree's fallback */
    for (uint32_t i = 0; i < s->nneeds && s->nreq < s->max_requests; i++) {
        const need *n = &s->needs[i];
        tile_state ts = tile_ring_state(s->ring, n->key);
        if (ts == TILE_READY) {
            tile_ref r; /* touch: keeps look-ahead tiles fresh in the LRU */
            if (i >= now && tile_ring_acquire(s->ring, n->key, &r))
                tile_ring_release(s->ring, &r);
            continue;
        }
        if (ts == TILE_LOADING || s->nreq >= room)
            continue;
        if (!request_tile(s, n))
            break;
    }
    /* the frame's scene: the drawn tiles' prepared instances */
    vf_status rs = scene_init(sc, frame, (int)(s->ndrawn ? s->ndrawn : 1), e);
    if (rs != VF_OK) {
        stream_end_frame(s);
        return rs;
    }
    for (uint32_t i = 0; i < s->ndrawn; i++) {
        const slot_hdr *hd = s->drawn[i].data;
        sc->inst[sc->count++] = hd->inst;
    }
    if (st) {
        memset(st, 0, sizeof *st);
        st->needed = s->nwanted;
        st->ancestors = s->nancestors;
        st->drawn = s->ndrawn;
        st->fallback = s->fallback;
        st->fallback_depth = s->fallback_depth;
        st->missing = s->missing;
        st->requested = s->nreq;
        st->evicted = s->nevicted;
        uint32_t pinned;
        tile_ring_counts(s->ring, &st->resident, &st->loading, &pinned);
        st->loads = atomic_load_explicit(&s->loads, memory_order_relaxed);
        st->load_errors = atomic_load_explicit(&s->errors, memory_order_relaxed);
        pthread_mutex_lock(&s->mu);
        memcpy(st->last_error, s->last_error, sizeof st->last_error);
        pthread_mutex_unlock(&s->mu);
    }
    return VF_OK;
}

size_t stream_frame_hf_bytes(uint32_t n)
{
    return sizeof(render_hf) + (size_t)n * (sizeof(render_hf_inst) + sizeof(void *)) + 3 * 64;
}

vf_status stream_frame_hf(stream *s, arena *frame, const scene *sc, render_hf **out, vf_err *e)
{
    *out = NULL;
    if (s->hf_thr <= 0)
        return VF_OK;
    if ((uint32_t)sc->count != s->ndrawn)
        return err_set(e, VF_ERR_INVALID, "stream: surface maps: scene is not this frame's");
    uint32_t n = s->ndrawn;
    render_hf *hf = arena_push_zero(frame, sizeof *hf, 64);
    render_hf_inst *in = arena_push_array(frame, n ? n : 1, sizeof *in, 64);
    const render_hf_inst **maps = arena_push_array(frame, n ? n : 1, sizeof *maps, 64);
    if (!hf || !in || !maps)
        return err_set(e, VF_ERR_NOMEM, "stream: surface maps: %s", frame->error);
    for (uint32_t i = 0; i < n; i++) {
        const slot_hdr *hd = s->drawn[i].data;
        maps[i] = hd->hf.si ? &hd->hf : NULL;
    }
    render_hf_view(hf, sc, in, maps);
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
    if (!s->sweep_tiles)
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

void stream_end_frame(stream *s) { unemit_to(s, 0); }

vf_status stream_pin_level(stream *s, arena *a, unsigned level, scene *sc, render_hf **hf,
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
    s->nneeds = 0;
    s->nreq = s->nevicted = 0;
    for (uint32_t ty = 0; ty < pi->ty[level]; ty++)
        for (uint32_t tx = 0; tx < pi->tx[level]; tx++)
            if (!(s->index[pack_tile_id(pi, level, tx, ty)].flags & PACK_TILE_VOID))
                add_need(s, 0, level, tx, ty);
    /* pin what is already resident first, so the claims below cannot evict it */
    uint32_t np = 0;
    vf_status st = VF_OK;
    for (uint32_t i = 0; i < s->nneeds; i++)
        if (tile_ring_acquire(s->ring, s->needs[i].key, &pins[np]))
            np++;
    for (uint32_t i = 0; i < s->nneeds && st == VF_OK; i++)
        if (tile_ring_state(s->ring, s->needs[i].key) == TILE_FREE && !request_tile(s, &s->needs[i]))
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
        render_hf *h = arena_push_zero(a, sizeof *h, 64);
        render_hf_inst *in = arena_push_array(a, np ? np : 1, sizeof *in, 64);
        const render_hf_inst **maps = arena_push_array(a, np ? np : 1, sizeof *maps, 64);
        if (!h || !in || !maps) {
            st = err_set(e, VF_ERR_NOMEM, "stream: pin level: %s", a->error);
        } else {
            for (uint32_t i = 0; i < np; i++) {
                const slot_hdr *hd = pins[i].data;
                maps[i] = hd->hf.si ? &hd->hf : NULL;
            }
            render_hf_view(h, sc, in, maps);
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
