/* volume — voxel tiles (dense or thin-sheet) and their max-height pyramid.
 *
 * Invariants: a dense volume's vox[] holds nx*ny*nz voxels, column-contiguous;
 * top[] has nx*ny entries and maxmip[0] == top; maxmip[l] for l >= 1 has
 * mip_w[l] * mip_h[l] entries. A sparse volume's col_off/col_lo/col_n have
 * nx*ny entries and col_lo[c] + col_n[c] <= nz. Every array lives in the arena
 * handed to the create function; the volume never frees anything. */
#include "volume.h"

#include "maxpyr.h"

#include <string.h>

#define VOL_ALIGN 64

static size_t round_up64(size_t n)
{
    return (n + (VOL_ALIGN - 1)) & ~(size_t)(VOL_ALIGN - 1);
}

/* Bytes of pyramid levels 1.. (level 0 is top[] itself), each 64-aligned. */
static size_t pyramid_bytes(int nx, int ny)
{
    int w[VOLUME_MAX_LEVELS], h[VOLUME_MAX_LEVELS];
    int n = maxpyr_shape(nx, ny, VOLUME_MAX_LEVELS, w, h);
    size_t total = 0;
    for (int l = 1; l < n; l++)
        total += round_up64((size_t)w[l] * (size_t)h[l] * sizeof(uint16_t));
    return total;
}

static int dims_ok(int nx, int ny, int nz)
{
    return nx >= 1 && ny >= 1 && nz >= 1 && nx <= VOLUME_MAX_SIDE && ny <= VOLUME_MAX_SIDE &&
           nz <= 65535;
}

size_t volume_accel_bytes(int nx, int ny)
{
    if (nx < 1 || ny < 1 || nx > VOLUME_MAX_SIDE || ny > VOLUME_MAX_SIDE)
        return 0;
    return round_up64((size_t)nx * (size_t)ny * sizeof(uint16_t)) + pyramid_bytes(nx, ny);
}

size_t volume_dense_bytes(int nx, int ny, int nz)
{
    if (!dims_ok(nx, ny, nz))
        return 0;
    size_t cols = (size_t)nx * (size_t)ny; /* <= 2^30: no overflow */
    if ((size_t)nz > SIZE_MAX / sizeof(uint32_t) / cols)
        return 0;
    size_t vox = cols * (size_t)nz * sizeof(uint32_t);
    if (vox > SIZE_MAX - 4 * VOL_ALIGN - volume_accel_bytes(nx, ny))
        return 0;
    /* + one alignment of slack for the first push into an unaligned arena */
    return round_up64(vox) + volume_accel_bytes(nx, ny) + VOL_ALIGN;
}

size_t volume_sparse_bytes(int nx, int ny, size_t stored)
{
    if (nx < 1 || ny < 1 || nx > VOLUME_MAX_SIDE || ny > VOLUME_MAX_SIDE)
        return 0;
    size_t cols = (size_t)nx * (size_t)ny;
    if (stored > (SIZE_MAX / 2) / sizeof(uint32_t))
        return 0;
    return round_up64((stored ? stored : 1) * sizeof(uint32_t)) +
           round_up64(cols * sizeof(uint32_t)) + 2 * round_up64(cols * sizeof(uint16_t)) +
           volume_accel_bytes(nx, ny) + VOL_ALIGN;
}

/* top[] and the pyramid levels, zeroed. */
static vf_status alloc_accel(arena *a, volume *v, vf_err *e)
{
    size_t cols = (size_t)v->nx * (size_t)v->ny;
    v->top = arena_push_zero(a, cols * sizeof(uint16_t), VOL_ALIGN);
    if (!v->top)
        return err_set(e, VF_ERR_NOMEM, "volume %dx%dx%d: %s", v->nx, v->ny, v->nz, a->error);
    v->maxmip[0] = v->top;
    v->levels = maxpyr_alloc_u16(a, v->nx, v->ny, VOLUME_MAX_LEVELS, 1, 1, v->mip_w, v->mip_h,
                                 v->maxmip);
    if (!v->levels)
        return err_set(e, VF_ERR_NOMEM, "volume pyramid: %s", a->error);
    return VF_OK;
}

static vf_status create_dense(arena *a, int nx, int ny, int nz, int zero, volume *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    if (!dims_ok(nx, ny, nz))
        return err_set(e, VF_ERR_RANGE, "volume %dx%dx%d: each side must be in 1..%d (nz <= 65535)",
                       nx, ny, nz, VOLUME_MAX_SIDE);
    size_t need = volume_dense_bytes(nx, ny, nz);
    if (need == 0 || need > arena_free_bytes(a))
        return err_set(e, VF_ERR_NOMEM, "volume %dx%dx%d needs %zu bytes, arena %s has %zu free",
                       nx, ny, nz, need, a->name, arena_free_bytes(a));
    arena_mark m = arena_get_mark(a);
    out->nx = nx;
    out->ny = ny;
    out->nz = nz;
    out->spacing[0] = out->spacing[1] = out->spacing[2] = 1.0f;
    size_t bytes = (size_t)nx * (size_t)ny * (size_t)nz * sizeof(uint32_t);
    out->vox = zero ? arena_push_zero(a, bytes, VOL_ALIGN) : arena_push(a, bytes, VOL_ALIGN);
    vf_status s = out->vox ? alloc_accel(a, out, e)
                           : err_set(e, VF_ERR_NOMEM, "volume %dx%dx%d: %s", nx, ny, nz, a->error);
    if (s != VF_OK) {
        arena_rewind(a, m);
        memset(out, 0, sizeof *out);
    }
    return s;
}

vf_status volume_create_dense(arena *a, int nx, int ny, int nz, volume *out, vf_err *e)
{
    return create_dense(a, nx, ny, nz, 1, out, e);
}

vf_status volume_create_dense_uninit(arena *a, int nx, int ny, int nz, volume *out, vf_err *e)
{
    return create_dense(a, nx, ny, nz, 0, out, e);
}

vf_status volume_create_sparse(arena *a, int nx, int ny, int nz, size_t stored, volume *out,
                               vf_err *e)
{
    memset(out, 0, sizeof *out);
    if (!dims_ok(nx, ny, nz))
        return err_set(e, VF_ERR_RANGE, "volume %dx%dx%d: each side must be in 1..%d (nz <= 65535)",
                       nx, ny, nz, VOLUME_MAX_SIDE);
    size_t cols = (size_t)nx * (size_t)ny;
    if (stored > UINT32_MAX || stored > cols * (size_t)nz)
        return err_set(e, VF_ERR_RANGE, "sparse volume: %zu stored voxels do not fit", stored);
    size_t need = volume_sparse_bytes(nx, ny, stored);
    if (need == 0 || need > arena_free_bytes(a))
        return err_set(e, VF_ERR_NOMEM,
                       "sparse volume %dx%dx%d (%zu voxels) needs %zu bytes, arena %s has %zu free",
                       nx, ny, nz, stored, need, a->name, arena_free_bytes(a));
    arena_mark m = arena_get_mark(a);
    out->nx = nx;
    out->ny = ny;
    out->nz = nz;
    out->sparse = 1;
    out->spacing[0] = out->spacing[1] = out->spacing[2] = 1.0f;
    /* kept, not poisoned: a loader stages a tile's voxels at this very place */
    out->vox = arena_push_keep(a, (stored ? stored : 1) * sizeof(uint32_t), VOL_ALIGN);
    out->col_off = arena_push_zero(a, cols * sizeof(uint32_t), VOL_ALIGN);
    out->col_lo = arena_push_zero(a, cols * sizeof(uint16_t), VOL_ALIGN);
    out->col_n = arena_push_zero(a, cols * sizeof(uint16_t), VOL_ALIGN);
    vf_status s = (out->vox && out->col_off && out->col_lo && out->col_n)
                      ? alloc_accel(a, out, e)
                      : err_set(e, VF_ERR_NOMEM, "sparse volume: %s", a->error);
    if (s != VF_OK) {
        arena_rewind(a, m);
        memset(out, 0, sizeof *out);
    }
    return s;
}

size_t volume_stored_voxels(const volume *v)
{
    if (!v->sparse)
        return (size_t)v->nx * (size_t)v->ny * (size_t)v->nz;
    size_t c = (size_t)v->nx * (size_t)v->ny - 1;
    return (size_t)v->col_off[c] + v->col_n[c];
}

/* 1 + the highest k with density > 0 in column c, 0 when empty. */
static uint16_t column_top(const volume *v, size_t c)
{
    if (v->sparse) {
        const uint32_t *col = v->vox + v->col_off[c];
        for (int k = v->col_n[c]; k > 0; k--)
            if (vox_density(col[k - 1]))
                return (uint16_t)(v->col_lo[c] + k);
        return v->col_lo[c]; /* below col_lo the column is solid */
    }
    const uint32_t *col = v->vox + c * (size_t)v->nz;
    for (int k = v->nz; k > 0; k--)
        if (vox_density(col[k - 1]))
            return (uint16_t)k;
    return 0;
}

void volume_build_accel(volume *v)
{
    size_t cols = (size_t)v->nx * (size_t)v->ny;
    for (size_t c = 0; c < cols; c++)
        v->top[c] = column_top(v, c);
    volume_build_pyramid(v);
}

void volume_build_pyramid_rows(volume *v, int l, int y0, int y1)
{
    maxpyr_reduce_u16(v->maxmip[l - 1], v->mip_w[l - 1], v->mip_h[l - 1], v->maxmip[l], y0, y1);
}

void volume_build_pyramid(volume *v)
{
    maxpyr_build_u16(v->maxmip, v->mip_w, v->mip_h, v->levels);
}

uint32_t volume_get(const volume *v, int i, int j, int k)
{
    if (i < 0 || j < 0 || i >= v->nx || j >= v->ny || k >= v->nz)
        return 0;
    return volume_column_voxel(v, (size_t)j * (size_t)v->nx + (size_t)i, k);
}
