/* stream_ready — encode and validate ready-to-draw slot records
 * (stream_ready.h). No allocation; any thread (a record and its slot are
 * the caller's). */
#include "stream_ready.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#include "maxpyr.h"
#include "stream_internal.h"

#define READY_MAGIC "VFRDY3\0\0"

static void put32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

uint32_t stream_ready_layout(void)
{
    /* every size and field offset the record's bytes depend on */
    const uint32_t t[] = {
        4,
        (uint32_t)sizeof(void *),
        (uint32_t)HDR_BYTES,
        (uint32_t)sizeof(slot_hdr),
        (uint32_t)offsetof(slot_hdr, inst),
        (uint32_t)offsetof(slot_hdr, hf),
        (uint32_t)offsetof(slot_hdr, sw),
        (uint32_t)offsetof(slot_hdr, key),
        (uint32_t)sizeof(volume),
        (uint32_t)offsetof(volume, origin),
        (uint32_t)offsetof(volume, spacing),
        (uint32_t)offsetof(volume, sparse),
        (uint32_t)offsetof(volume, vox),
        (uint32_t)offsetof(volume, top),
        (uint32_t)offsetof(volume, levels),
        (uint32_t)offsetof(volume, maxmip),
        (uint32_t)offsetof(volume, mip_w),
        VOLUME_MAX_LEVELS,
        (uint32_t)sizeof(scene_inst),
        (uint32_t)offsetof(scene_inst, kind),
        (uint32_t)offsetof(scene_inst, vol),
        (uint32_t)offsetof(scene_inst, translate),
        (uint32_t)offsetof(scene_inst, albedo),
        (uint32_t)offsetof(scene_inst, accel),
        (uint32_t)sizeof(scene_accel),
        SCENE_ACCEL_LEVELS,
        (uint32_t)sizeof(surface_map_inst),
        (uint32_t)offsetof(surface_map_inst, zs),
        (uint32_t)offsetof(surface_map_inst, mx),
        (uint32_t)sizeof(render_sweep),
        (uint32_t)offsetof(render_sweep, z),
        (uint32_t)offsetof(render_sweep, face_inst),
        (uint32_t)offsetof(render_sweep, mx),
        (uint32_t)offsetof(render_sweep, zmax),
        (uint32_t)offsetof(render_sweep, sky),
        RENDER_SWEEP_LEVELS,
        RENDER_SWEEP_SKY_LUT,
        RENDER_SWEEP_TILE_SUB,
    };
    uint8_t b[sizeof t];
    for (size_t i = 0; i < sizeof t / sizeof t[0]; i++)
        put32(b + 4 * i, t[i]);
    return pack_crc32(b, sizeof b);
}

size_t stream_ready_cap(size_t slot_bytes)
{
    return ((slot_bytes + 63) & ~(size_t)63) + STREAM_READY_TRAILER;
}

/* ---- encode ------------------------------------------------------------- */

typedef struct enc {
    uintptr_t base;
    size_t image;
    int bad;
} enc;

/* *pp (a pointer field, any pointer type) to its offset + 1 (NULL: 0). */
static void enc_ptr(enc *c, void *pp)
{
    uintptr_t v;
    memcpy(&v, pp, sizeof v);
    if (v) {
        if (v < c->base || v - c->base >= c->image)
            c->bad = 1;
        v = v - c->base + 1;
    }
    memcpy(pp, &v, sizeof v);
}

size_t stream_ready_encode(uint8_t *slot, size_t image, size_t cap, size_t stored)
{
    size_t pad = (image + 63) & ~(size_t)63, bytes = pad + STREAM_READY_TRAILER;
    if (image < HDR_BYTES || bytes > cap || stored > UINT32_MAX || image > UINT32_MAX)
        return 0;
    enc c = {(uintptr_t)slot, image, 0};
    slot_hdr *hd = (slot_hdr *)(void *)slot;
    uint32_t sw_off = 0;
    if (hd->sw) {
        render_sweep *sw = hd->sw;
        uintptr_t a = (uintptr_t)sw;
        if (a < c.base + HDR_BYTES || a - c.base > image - sizeof *sw)
            return 0;
        sw_off = (uint32_t)(a - c.base);
        enc_ptr(&c, &sw->s);
        enc_ptr(&c, &sw->z);
        enc_ptr(&c, &sw->lit);
        enc_ptr(&c, &sw->side);
        for (int k = 0; k < 4; k++)
            enc_ptr(&c, &sw->face_inst[k]);
        for (int l = 0; l < RENDER_SWEEP_LEVELS; l++)
            enc_ptr(&c, &sw->mx[l]);
        enc_ptr(&c, &hd->sw);
    }
    volume *v = &hd->vol;
    enc_ptr(&c, &v->vox);
    enc_ptr(&c, &v->col_off);
    enc_ptr(&c, &v->col_lo);
    enc_ptr(&c, &v->col_n);
    enc_ptr(&c, &v->top);
    for (int l = 0; l < VOLUME_MAX_LEVELS; l++)
        enc_ptr(&c, &v->maxmip[l]);
    scene_inst *in = &hd->inst;
    enc_ptr(&c, &in->vol);
    for (int l = 0; l < SCENE_ACCEL_LEVELS; l++) {
        enc_ptr(&c, &in->accel.m[l]);
        enc_ptr(&c, &in->accel.s[l]);
    }
    surface_map_inst *hf = &hd->hf;
    uint32_t flags = hf->si ? 1u : 0u;
    enc_ptr(&c, &hf->si);
    enc_ptr(&c, &hf->zs);
    for (int l = 0; l < SCENE_ACCEL_LEVELS; l++)
        enc_ptr(&c, &hf->mx[l]);
    hd->key = 0;
    if (c.bad)
        return 0;
    memset(slot + image, 0, bytes - image);
    uint8_t *t = slot + pad;
    memcpy(t, READY_MAGIC, 8);
    put32(t + 8, (uint32_t)image);
    put32(t + 12, (uint32_t)stored);
    put32(t + 16, sw_off);
    put32(t + 20, stream_ready_layout());
    put32(t + 24, flags);
    return bytes;
}

/* ---- decode ------------------------------------------------------------- */

typedef struct dec {
    uint8_t *base;
    size_t image;
    vf_err *e;
    vf_status st;
} dec;

static int dec_fail(dec *d, const char *what)
{
    if (d->st == VF_OK)
        d->st = err_set(d->e, VF_ERR_FORMAT, "ready record: %s", what);
    return 0;
}

/* The pointer field at pp: NULL (when may_null) or an array of `bytes`
 * bytes, `align`-aligned, inside the arena part of the image. Rewrites it
 * as a pointer into this slot; returns it (NULL for NULL or on failure). */
static void *dec_ptr(dec *d, void *pp, size_t bytes, size_t align, int may_null, const char *what)
{
    uintptr_t v;
    memcpy(&v, pp, sizeof v);
    void *p = NULL;
    if (v == 0) {
        if (!may_null)
            dec_fail(d, what);
    } else {
        uintptr_t off = v - 1;
        if (off < HDR_BYTES || off > d->image || bytes > d->image - off || (off & (align - 1)))
            dec_fail(d, what);
        else
            p = d->base + off;
    }
    memcpy(pp, &p, sizeof p);
    return p;
}

/* A pointer field that must be NULL. */
static void dec_null(dec *d, void *pp, const char *what)
{
    uintptr_t v;
    memcpy(&v, pp, sizeof v);
    if (v)
        dec_fail(d, what);
    void *p = NULL;
    memcpy(pp, &p, sizeof p);
}

static int finite_all(const double *x, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i]))
            return 0;
    return 1;
}

static int finitef_all(const float *x, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(x[i]))
            return 0;
    return 1;
}

/* Level shapes ws/hs (levels) must be those of maxpyr_shape(w, h, maxl). */
static int shape_ok(int levels, const int *ws, const int *hs, int w, int h, int maxl)
{
    int ew[MAXPYR_MAX_LEVELS], eh[MAXPYR_MAX_LEVELS];
    int n = maxpyr_shape(w, h, maxl, ew, eh);
    if (levels != n)
        return 0;
    for (int l = 0; l < n; l++)
        if (ws[l] != ew[l] || hs[l] != eh[l])
            return 0;
    return 1;
}

static int u16_le(const uint16_t *x, size_t n, unsigned hi)
{
    for (size_t i = 0; i < n; i++)
        if (x[i] > hi)
            return 0;
    return 1;
}

static vf_status dec_volume(dec *d, volume *v, size_t stored, int nx, int ny)
{
    if (v->sparse != 1 || v->nx != nx || v->ny != ny || v->nz < 1 || v->nz > 65535)
        return dec_fail(d, "volume dimensions"), d->st;
    if (!finite_all(v->origin, 3) || !(v->spacing[0] > 0) || !(v->spacing[1] > 0) ||
        !(v->spacing[2] > 0) || !isfinite(v->spacing[0]) || !isfinite(v->spacing[1]) ||
        !isfinite(v->spacing[2]))
        return dec_fail(d, "volume origin or spacing"), d->st;
    size_t cols = (size_t)nx * (size_t)ny;
    if (stored > cols * (size_t)v->nz)
        return dec_fail(d, "stored voxels"), d->st;
    dec_ptr(d, &v->vox, (stored ? stored : 1) * 4, 4, 0, "voxels");
    dec_ptr(d, &v->col_off, cols * 4, 4, 0, "column offsets");
    dec_ptr(d, &v->col_lo, cols * 2, 2, 0, "column bottoms");
    dec_ptr(d, &v->col_n, cols * 2, 2, 0, "column lengths");
    uintptr_t t0, m0;
    memcpy(&t0, &v->top, sizeof t0);
    memcpy(&m0, &v->maxmip[0], sizeof m0);
    dec_ptr(d, &v->top, cols * 2, 2, 0, "column tops");
    if (t0 != m0 || !shape_ok(v->levels, v->mip_w, v->mip_h, nx, ny, VOLUME_MAX_LEVELS))
        return dec_fail(d, "volume pyramid"), d->st;
    v->maxmip[0] = v->top;
    for (int l = 1; l < VOLUME_MAX_LEVELS; l++)
        if (l < v->levels)
            dec_ptr(d, &v->maxmip[l], (size_t)v->mip_w[l] * (size_t)v->mip_h[l] * 2, 2, 0,
                    "volume pyramid level");
        else
            dec_null(d, &v->maxmip[l], "volume pyramid level");
    if (d->st != VF_OK)
        return d->st;
    if ((size_t)v->col_off[cols - 1] + v->col_n[cols - 1] != stored) /* volume_stored_voxels */
        return dec_fail(d, "stored voxels disagree with the columns"), d->st;
    for (size_t c = 0; c < cols; c++)
        if ((size_t)v->col_off[c] + v->col_n[c] > stored || v->col_lo[c] + v->col_n[c] > v->nz ||
            v->top[c] > v->nz)
            return dec_fail(d, "voxel column out of range"), d->st;
    for (int l = 1; l < v->levels; l++)
        if (!u16_le(v->maxmip[l], (size_t)v->mip_w[l] * (size_t)v->mip_h[l], (unsigned)v->nz))
            return dec_fail(d, "volume pyramid heights"), d->st;
    return VF_OK;
}

static vf_status dec_inst(dec *d, slot_hdr *hd)
{
    scene_inst *in = &hd->inst;
    const volume *v = &hd->vol;
    uintptr_t vv;
    memcpy(&vv, &in->vol, sizeof vv);
    if (vv != 1) /* offset 0 + 1: the slot's own volume */
        return dec_fail(d, "instance volume"), d->st;
    in->vol = &hd->vol;
    if (in->kind != SCENE_TERRAIN || memchr(in->name, 0, sizeof in->name) == NULL)
        return dec_fail(d, "instance kind or name"), d->st;
    if (!finite_all(in->translate, 3) || !finite_all(in->to_world, 9) ||
        !finite_all(in->to_local, 9) || !finite_all(in->lo, 3) || !finite_all(in->hi, 3) ||
        !isfinite(in->albedo[0]) || !isfinite(in->albedo[1]) || !isfinite(in->albedo[2]) ||
        !isfinite(in->sigma))
        return dec_fail(d, "instance placement"), d->st;
    scene_accel *ac = &in->accel;
    if (!shape_ok(ac->levels, ac->w, ac->h, v->nx + 1, v->ny + 1, SCENE_ACCEL_LEVELS))
        return dec_fail(d, "instance pyramid"), d->st;
    uintptr_t s0;
    memcpy(&s0, &ac->s[0], sizeof s0);
    for (int l = 0; l < SCENE_ACCEL_LEVELS; l++) {
        size_t n = l < ac->levels ? (size_t)ac->w[l] * (size_t)ac->h[l] : 0;
        if (n) {
            dec_ptr(d, &ac->m[l], n * 2, 2, 0, "instance pyramid level");
            dec_ptr(d, &ac->s[l], n * 2, 2, s0 == 0, "instance surface pyramid level");
        } else {
            dec_null(d, &ac->m[l], "instance pyramid level");
            dec_null(d, &ac->s[l], "instance surface pyramid level");
        }
        if (d->st != VF_OK)
            return d->st;
        if ((s0 == 0) != (ac->s[l] == NULL) && n)
            return dec_fail(d, "instance surface pyramid"), d->st;
        if (n && (!u16_le(ac->m[l], n, (unsigned)v->nz) ||
                  (ac->s[l] && !u16_le(ac->s[l], n, (unsigned)v->nz))))
            return dec_fail(d, "instance pyramid heights"), d->st;
    }
    return VF_OK;
}

static vf_status dec_hf(dec *d, slot_hdr *hd, int has, float thr)
{
    surface_map_inst *h = &hd->hf;
    uintptr_t si;
    memcpy(&si, &h->si, sizeof si);
    if (!has) {
        surface_map_inst z;
        memset(&z, 0, sizeof z);
        if (memcmp(h, &z, sizeof z) != 0)
            return dec_fail(d, "surface map without its flag"), d->st;
        return VF_OK;
    }
    if (si != offsetof(slot_hdr, inst) + 1)
        return dec_fail(d, "surface map instance"), d->st;
    h->si = &hd->inst;
    if (h->nx != hd->vol.nx || h->ny != hd->vol.ny || h->thr != thr ||
        !shape_ok(h->levels, h->w, h->h, h->nx + 1, h->ny + 1, SCENE_ACCEL_LEVELS))
        return dec_fail(d, "surface map dimensions or threshold"), d->st;
    size_t cols = (size_t)h->nx * (size_t)h->ny;
    float *zs = dec_ptr(d, &h->zs, cols * 4, 4, 0, "surface heights");
    for (int l = 0; l < SCENE_ACCEL_LEVELS; l++)
        if (l < h->levels)
            dec_ptr(d, &h->mx[l], (size_t)h->w[l] * (size_t)h->h[l] * 4, 4, 0,
                    "surface pyramid level");
        else
            dec_null(d, &h->mx[l], "surface pyramid level");
    if (d->st != VF_OK)
        return d->st;
    if (!finitef_all(zs, cols))
        return dec_fail(d, "surface heights not finite"), d->st;
    for (int l = 0; l < h->levels; l++)
        if (!finitef_all(h->mx[l], (size_t)h->w[l] * (size_t)h->h[l]))
            return dec_fail(d, "surface pyramid not finite"), d->st;
    return VF_OK;
}

static vf_status dec_sweep(dec *d, slot_hdr *hd, uint32_t sw_off, float thr)
{
    uintptr_t sv;
    memcpy(&sv, &hd->sw, sizeof sv);
    if (sw_off == 0) {
        if (sv)
            return dec_fail(d, "sweep grid without its offset"), d->st;
        return VF_OK;
    }
    if (sv != (uintptr_t)sw_off + 1 || sw_off < HDR_BYTES || (sw_off & 63) ||
        sw_off > d->image || sizeof(render_sweep) > d->image - sw_off || !hd->hf.si)
        return dec_fail(d, "sweep grid offset"), d->st;
    render_sweep *sw = (render_sweep *)(void *)(d->base + sw_off);
    hd->sw = sw;
    const volume *v = &hd->vol;
    int S = sw->sub;
    if (sw->count != 0 || S != RENDER_SWEEP_TILE_SUB || sw->cols_x != v->nx ||
        sw->cols_y != v->ny || sw->nx != S * (v->nx - 1) + 1 || sw->ny != S * (v->ny - 1) + 1 ||
        sw->bw != sw->nx + 2 || sw->bh != sw->ny + 2 || sw->thr != thr ||
        !shape_ok(sw->levels, sw->w, sw->h, sw->nx + 1, sw->ny + 1, RENDER_SWEEP_LEVELS))
        return dec_fail(d, "sweep grid dimensions"), d->st;
    double g[8] = {sw->gx0, sw->gy0, sw->gz0, sw->sx, sw->sy, sw->c0, sw->cx1, sw->cy1};
    if (!finite_all(g, 8) || !(sw->sx > 0) || !(sw->sy > 0) || sw->c0 != 1.0 - 0.5 * S ||
        sw->cx1 != (double)sw->nx + 0.5 * S || sw->cy1 != (double)sw->ny + 0.5 * S ||
        !isfinite(sw->zmax) || !isfinite(sw->sun[0]) || !isfinite(sw->sun[1]) ||
        !isfinite(sw->sun[2]))
        return dec_fail(d, "sweep grid geometry"), d->st;
    size_t posts = (size_t)sw->bw * (size_t)sw->bh;
    dec_null(d, &sw->s, "sweep grid scene");
    float *z = dec_ptr(d, &sw->z, posts * 4, 4, 0, "sweep heights");
    dec_ptr(d, &sw->lit, posts * 4, 4, 0, "sweep colours");
    dec_null(d, &sw->side, "sweep bottom shades");
    for (int k = 0; k < 4; k++)
        dec_null(d, &sw->face_inst[k], "sweep faces");
    for (int l = 0; l < RENDER_SWEEP_LEVELS; l++)
        if (l < sw->levels)
            dec_ptr(d, &sw->mx[l], (size_t)sw->w[l] * (size_t)sw->h[l] * 4, 4, 0,
                    "sweep pyramid level");
        else
            dec_null(d, &sw->mx[l], "sweep pyramid level");
    if (d->st != VF_OK)
        return d->st;
    if (!finitef_all(z, posts))
        return dec_fail(d, "sweep heights not finite"), d->st;
    for (int l = 0; l < sw->levels; l++)
        if (!finitef_all(sw->mx[l], (size_t)sw->w[l] * (size_t)sw->h[l]))
            return dec_fail(d, "sweep pyramid not finite"), d->st;
    return VF_OK;
}

vf_status stream_ready_decode(uint8_t *slot, size_t slot_bytes, size_t rec, int nx, int ny,
                              float thr, vf_err *e)
{
    if (rec < HDR_BYTES + STREAM_READY_TRAILER || rec > slot_bytes || (rec & 63))
        return err_set(e, VF_ERR_FORMAT, "ready record: %zu bytes (slot %zu)", rec, slot_bytes);
    const uint8_t *t = slot + rec - STREAM_READY_TRAILER;
    if (memcmp(t, READY_MAGIC, 8) != 0)
        return err_set(e, VF_ERR_FORMAT, "ready record: bad trailer magic");
    uint32_t image = get32(t + 8), stored = get32(t + 12), sw_off = get32(t + 16);
    uint32_t layout = get32(t + 20), flags = get32(t + 24);
    for (int k = 28; k < STREAM_READY_TRAILER; k++)
        if (t[k])
            return err_set(e, VF_ERR_FORMAT, "ready record: trailer reserved bytes");
    if (layout != stream_ready_layout())
        return err_set(e, VF_ERR_FORMAT, "ready record: written by an engine of another layout");
    if (image < HDR_BYTES || (((size_t)image + 63) & ~(size_t)63) + STREAM_READY_TRAILER != rec ||
        flags > 1)
        return err_set(e, VF_ERR_FORMAT, "ready record: image %u bytes in a record of %zu", image,
                       rec);
    dec d = {slot, image, e, VF_OK};
    slot_hdr *hd = (slot_hdr *)(void *)slot;
    if (dec_volume(&d, &hd->vol, stored, nx, ny) != VF_OK || dec_inst(&d, hd) != VF_OK ||
        dec_hf(&d, hd, (int)flags, thr) != VF_OK || dec_sweep(&d, hd, sw_off, thr) != VF_OK)
        return d.st;
    return VF_OK;
}

void stream_default_sun(double sun[3])
{
    scene s; /* the frames' scenes keep the default sun (scene_init) */
    memset(&s, 0, sizeof s);
    scene_set_sun(&s, SCENE_DEFAULT_SUN_AZ, SCENE_DEFAULT_SUN_EL);
    memcpy(sun, s.sun_dir, sizeof s.sun_dir);
}
