/* stream_plan — the frame's plan: which tiles to draw, which to load, in
 * which order (the rules are stream.h's).
 *
 * Per frame: the view frustum (five planes through the eye), a walk of the
 * pack's LOD quadtree from the coarsest level (a culled or void subtree is
 * skipped, a tile coarser than its distance asks for is refined, a wanted
 * tile is drawn when resident, else the nearest resident ancestor stands
 * in for its subtree), the fallback chain of every missing tile, the
 * look-ahead camera's needs, then the claims (stream_request_tile).
 *
 * Invariants: owner thread only; everything lives in the stream (lists
 * sized at stream_create: PLAN_CAP needs, one drawn ref per slot), nothing
 * is allocated but the frame scene's instance table from the caller's
 * frame arena. Every tile drawn is pinned (tile_ring_acquire) until
 * stream_end_frame, so no load can reuse its slot while the frame renders.
 * The order of needs is total (priority, then level, then key), so the
 * plan does not depend on timing, only on what is resident. */
#include "stream_internal.h"
#include "vmath.h"

#include <math.h>
#include <string.h>

/* ---- view geometry ------------------------------------------------------ */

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
    double m = ((double)pi->apron - 1) * stream_level_dz(pi, level);
    lo[2] = (double)en->hmin - m;
    hi[2] = (double)en->hmax + m;
}

/* ---- the plan ----------------------------------------------------------- */

void stream_add_need(stream *s, double pri, unsigned level, uint32_t tx, uint32_t ty)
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
    n->later = 0;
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
        stream_add_need(s, n->pri - lv * PRI_LEVEL, lv, ax, ay);
        s->nancestors++;
    }
}

/* Finer stand-ins: a wanted tile that is not resident is drawn by the
 * resident tiles below it that cover its visible part, down to FINER_DEPTH
 * levels finer, before a coarser ancestor would stand in: after the budget
 * made the view coarser (a lower resolution, a LOD bias) or a warm start
 * loaded the finer tiles, what is resident is finer than what is wanted.
 * Returns 1 with the cover emitted, else 0 with nothing emitted. */
#define FINER_DEPTH 4
static int cover_finer(stream *s, const double eye[3], unsigned level, uint32_t tx, uint32_t ty,
                       int depth)
{
    const pack_info *pi = s->pi;
    uint32_t mark = s->ndrawn;
    unsigned cl = level - 1;
    for (uint32_t cy = 2 * ty; cy < 2 * ty + 2 && cy < pi->ty[cl]; cy++)
        for (uint32_t cx = 2 * tx; cx < 2 * tx + 2 && cx < pi->tx[cl]; cx++) {
            if (s->index[pack_tile_id(pi, cl, cx, cy)].flags & PACK_TILE_VOID)
                continue;
            double lo[3], hi[3];
            tile_box(s, cl, cx, cy, lo, hi);
            if (box_culled(s, eye, lo, hi) || emit(s, tile_key(cl, cx, cy)))
                continue;
            if (depth > 1 && cl > 0 && cover_finer(s, eye, cl, cx, cy, depth - 1))
                continue;
            unemit_to(s, mark);
            return 0;
        }
    return 1;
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
        stream_add_need(s, pri_base + d, level, tx, ty);
        if (!draw)
            return 1;
        s->nwanted++;
        if (emit(s, key))
            return 1;
        if (level > 0 && cover_finer(s, eye, level, tx, ty, FINER_DEPTH)) {
            s->finer++; /* still requested; no ancestor needed */
            return 1;
        }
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

/* The view's needs: its tiles from the top level down (draw = 1: the
 * resident ones drawn, as visit), sorted nearest first, then the
 * ancestors of the missing ones (all = 1: of every one) after them.
 * Resets the frame's counters; returns the view's own needs. */
static uint32_t plan_view(stream *s, const stream_view *v, int draw, int all, unsigned *minlev)
{
    const pack_info *pi = s->pi;
    s->view = v;
    s->nneeds = s->fallback = s->missing = s->finer = 0;
    s->nwanted = s->nancestors = s->fallback_depth = 0;
    s->nreq = s->nevicted = 0;
    if (++s->frame_no == 0) { /* wrapped (after 2^32 frames): stale stamps could match */
        memset(s->stamp, 0, (size_t)pi->tile_count * sizeof(uint32_t));
        memset(s->wseen, 0, (size_t)pi->tile_count * sizeof(uint32_t));
        s->frame_no = 1;
    }
    build_frustum(s, v);
    unsigned L = pi->levels - 1;
    for (uint32_t ty = 0; ty < pi->ty[L]; ty++)
        for (uint32_t tx = 0; tx < pi->tx[L]; tx++)
            visit(s, v->cam.eye, L, tx, ty, 0, draw, minlev);
    sort_needs(s->needs, s->nneeds);
    uint32_t nview = s->nneeds;
    for (uint32_t i = 0; i < nview; i++) {
        if (all)
            s->needs[i].missing = 1;
        walk_ancestors(s, &s->needs[i]);
    }
    return nview;
}

vf_status stream_begin_frame(stream *s, const stream_view *v, arena *frame, scene *sc,
                             stream_stats *st, vf_err *e)
{
    const pack_info *pi = s->pi;
    tile_ring_tick(s->ring);
    s->ndrawn = 0;
    unsigned L = pi->levels - 1;
    unsigned minlev = UINT32_MAX;
    uint32_t nview = plan_view(s, v, 1, 0, &minlev);
    uint32_t now = s->nneeds;
    /* what the view asks of the loaders: wanted tiles that come into the
     * view (not wanted by the frame before) not resident, and every frame's
     * wanted tiles drawn by neither themselves nor finer ones */
    for (uint32_t i = 0; i < nview; i++) {
        const need *n = &s->needs[i];
        int fresh = s->wseen[n->id] == 0 || s->wseen[n->id] + 1 != s->frame_no;
        s->wseen[n->id] = s->frame_no;
        s->wanted_frames += n->missing;
        if (fresh && tile_ring_state(s->ring, n->key) != TILE_READY)
            s->wanted++;
    }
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
    for (uint32_t i = now; i < s->nneeds; i++)
        s->needs[i].later = 1;
    /* Claims this frame: at most max_requests loads outstanding (queued or
     * loading), so the queue never holds stale requests that the loaders
     * would take frames to reach: a fast camera that outruns the loaders
     * then asks for what it needs now, not for where it was seconds ago. */
    /* The view's own needs count only the view requests ahead of them (the
     * queue puts them before older look-ahead ones) and what is loading;
     * look-ahead claims count everything outstanding. */
    uint32_t out, out_now;
    if (s->nloaders == 0) {
        uint32_t busy = s->loaders[0].jb.next != STREAM_CHUNK_NONE;
        out = s->qlen + busy;
        out_now = s->qnow + busy;
    } else {
        pthread_mutex_lock(&s->mu);
        out = s->qlen + s->busy;
        out_now = s->qnow + s->busy;
        pthread_mutex_unlock(&s->mu);
    }
    uint32_t room_la = out >= s->max_requests ? 0 : s->max_requests - out;
    uint32_t room_now = out_now >= s->max_requests ? 0 : s->max_requests - out_now;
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
        if (ts == TILE_LOADING && i < now) { /* queued as look-ahead: now the view's */
            stream_promote(s, n->key);
            continue;
        }
        if (ts == TILE_LOADING || s->nreq >= (i < now ? room_now : room_la))
            continue;
        if (!stream_request_tile(s, n))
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
        stream_counts(s, st); /* the totals; the rest is this frame's */
        st->needed = s->nwanted;
        st->ancestors = s->nancestors;
        st->drawn = s->ndrawn;
        st->fallback = s->fallback;
        st->fallback_depth = s->fallback_depth;
        st->finer = s->finer;
        st->missing = s->missing;
        st->requested = s->nreq;
        st->evicted = s->nevicted;
    }
    return VF_OK;
}

void stream_end_frame(stream *s) { unemit_to(s, 0); }

/* ---- warm start --------------------------------------------------------- */

vf_status stream_warm(stream *s, const stream_view *v, uint64_t deadline_ns,
                      stream_warm_stats *w, vf_err *e)
{
    memset(w, 0, sizeof *w);
    if (!v || v->w < 1 || v->h < 1 || !(v->cam.fov_y > 0))
        return err_set(e, VF_ERR_INVALID, "stream: warm start: no view");
    if (s->ndrawn)
        return err_set(e, VF_ERR_INVALID, "stream: warm start inside a frame");
    /* the view's fallback chain too (its tiles' ancestors below the pinned
     * top, coarsest first): one tile that goes missing later (the camera
     * moved, the budget changed the levels) then falls back one level
     * where it is, not its whole subtree to the top level */
    unsigned minlev = UINT32_MAX;
    uint32_t nview = plan_view(s, v, 0, 1, &minlev);
    sort_needs(s->needs + nview, s->nneeds - nview);
    uint64_t loads0 = atomic_load_explicit(&s->loads, memory_order_relaxed);
    /* pin what is resident first: the claims below then evict other tiles */
    for (uint32_t i = 0; i < s->nneeds; i++) {
        const need *n = &s->needs[i];
        if (atomic_load_explicit(&s->failed[n->id], memory_order_relaxed))
            continue;
        if (s->ndrawn < s->nslots && emit(s, n->key))
            w->resident += i < nview;
    }
    /* the chain first (it is every subtree's stand-in), then the view's tiles */
    int full = 0;
    for (uint32_t k = 0; k < s->nneeds; k++) {
        uint32_t i = k < s->nneeds - nview ? nview + k : k - (s->nneeds - nview);
        const need *n = &s->needs[i];
        if (atomic_load_explicit(&s->failed[n->id], memory_order_relaxed) ||
            tile_ring_state(s->ring, n->key) != TILE_FREE)
            continue;
        if (full || !stream_request_tile(s, n)) {
            full = 1;
            w->skipped += i < nview;
        }
    }
    w->timed_out = stream_help(s, deadline_ns);
    unemit_to(s, 0);
    w->wanted = nview;
    w->ancestors = s->nneeds - nview;
    for (uint32_t i = 0; i < nview; i++) {
        const need *n = &s->needs[i];
        if (atomic_load_explicit(&s->failed[n->id], memory_order_relaxed))
            w->failed++;
        else if (tile_ring_state(s->ring, n->key) == TILE_READY)
            w->ready++;
    }
    w->loads = atomic_load_explicit(&s->loads, memory_order_relaxed) - loads0;
    s->nneeds = 0;
    return VF_OK;
}
