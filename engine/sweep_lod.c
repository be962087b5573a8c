/* sweep_lod — prefiltered levels of a sweep grid (see sweep_lod.h). */
#include "sweep_lod.h"

#include <string.h>

#include "maxpyr.h"

/* Posts of the level above an n-post axis. */
static int half_up(int n) { return (n + 1) / 2; }

static size_t level_bytes(int nx, int ny)
{
    size_t bw = (size_t)nx + 2, bh = (size_t)ny + 2;
    return 2 * 64 + bw * bh * (sizeof(float) + sizeof(uint32_t)) +
           maxpyr_bytes(nx + 1, ny + 1, RENDER_SWEEP_LEVELS, sizeof(float));
}

size_t sweep_lod_bytes(int nx, int ny)
{
    if (nx < 1 || ny < 1 || nx > (1 << 28) || ny > (1 << 28))
        return 0;
    size_t b = 64 + (size_t)SWEEP_LOD_MAX * sizeof(render_sweep);
    for (int l = 1; l <= SWEEP_LOD_MAX && (nx > 1 || ny > 1); l++) {
        nx = half_up(nx);
        ny = half_up(ny);
        b += level_bytes(nx, ny);
    }
    return b;
}

typedef struct lod_job {
    const render_sweep *src;
    render_sweep *dst;
} lod_job;

/* Post row q of dst (bordered row q + 1) from rows 2q, 2q + 1 of src. */
static void lod_row(void *ctx, uint32_t q, uint32_t worker)
{
    (void)worker;
    const lod_job *j = ctx;
    const render_sweep *s = j->src;
    render_sweep *d = j->dst;
    int r0 = 2 * (int)q, r1 = r0 + 1 < s->ny ? r0 + 1 : r0;
    const float *za = s->z + (size_t)(r0 + 1) * (size_t)s->bw + 1;
    const float *zb = s->z + (size_t)(r1 + 1) * (size_t)s->bw + 1;
    const uint32_t *la = s->lit + (size_t)(r0 + 1) * (size_t)s->bw + 1;
    const uint32_t *lb = s->lit + (size_t)(r1 + 1) * (size_t)s->bw + 1;
    float *zo = d->z + (size_t)(q + 1) * (size_t)d->bw + 1;
    uint32_t *lo = d->lit + (size_t)(q + 1) * (size_t)d->bw + 1;
    for (int p = 0; p < d->nx; p++) {
        int c0 = 2 * p, c1 = c0 + 1 < s->nx ? c0 + 1 : c0;
        zo[p] = ((za[c0] + za[c1]) + (zb[c0] + zb[c1])) * 0.25f;
        uint32_t a = la[c0], b = la[c1], c = lb[c0], e = lb[c1];
        uint32_t rb = ((a & 0xFF00FFu) + (b & 0xFF00FFu) + (c & 0xFF00FFu) + (e & 0xFF00FFu) +
                       0x20002u) >> 2;
        uint32_t g = ((a & 0xFF00u) + (b & 0xFF00u) + (c & 0xFF00u) + (e & 0xFF00u) + 0x200u) >> 2;
        lo[p] = (rb & 0xFF00FFu) | (g & 0xFF00u);
    }
}

vf_status sweep_lod_build(arena *a, render_sweep *sw, struct pool *p, vf_err *e)
{
    arena_mark mk = arena_get_mark(a);
    sw->lod_n = 0;
    sw->lod = NULL;
    sw->lod_level = 0;
    sw->lod_base = sw;
    int n = 0;
    for (int nx = sw->nx, ny = sw->ny; n < SWEEP_LOD_MAX && (nx > 1 || ny > 1); n++) {
        nx = half_up(nx);
        ny = half_up(ny);
    }
    if (n == 0)
        return VF_OK;
    render_sweep *lv = arena_push_array(a, (size_t)n, sizeof(render_sweep), 64);
    if (!lv)
        goto nomem;
    const render_sweep *src = sw;
    for (int l = 0; l < n; l++) {
        render_sweep *d = &lv[l];
        memcpy(d, sw, sizeof *d); /* the shared tables, the sky */
        d->lod_n = 0;
        d->lod = NULL;
        d->lod_level = l + 1;
        d->lod_base = sw;
        d->nx = half_up(src->nx);
        d->ny = half_up(src->ny);
        d->bw = d->nx + 2;
        d->bh = d->ny + 2;
        d->sx = 2.0 * src->sx;
        d->sy = 2.0 * src->sy;
        d->c0 = 0.5 * src->c0 + 0.25;
        d->cx1 = 0.5 * src->cx1 + 0.25;
        d->cy1 = 0.5 * src->cy1 + 0.25;
        size_t np = (size_t)d->bw * (size_t)d->bh;
        d->z = arena_push_array(a, np, sizeof(float), 64);
        d->lit = d->z ? arena_push_array(a, np, sizeof(uint32_t), 64) : NULL;
        if (!d->lit)
            goto nomem;
        d->levels = maxpyr_alloc_f32(a, d->nx + 1, d->ny + 1, RENDER_SWEEP_LEVELS, 0, 0, d->w,
                                     d->h, d->mx);
        if (!d->levels)
            goto nomem;
        lod_job j = {src, d};
        pool_run(p, lod_row, &j, (uint32_t)d->ny);
        SWEEP_BORDER(d->z, d->bw, d->bh);
        SWEEP_BORDER(d->lit, d->bw, d->bh);
        render_sweep_maxmip(d, p); /* its max-mip and zmax, as level 0's */
        src = d;
    }
    sw->lod = lv;
    sw->lod_n = n;
    return VF_OK;
nomem:
    arena_rewind(a, mk);
    sw->lod_n = 0;
    sw->lod = NULL;
    return err_set(e, VF_ERR_NOMEM, "sweep: levels: %s", a->error);
}
