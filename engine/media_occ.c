/* media_occ — a medium's empty-space grid (media_occ.h). */
#include "media_occ.h"

#include <string.h>

/* Voxels a brick's value reaches beyond it on every side (media_occ.h). */
#define OCC_PAD 2

static int bricks(int n)
{
    return (n + MEDIA_OCC_B - 1) / MEDIA_OCC_B;
}

size_t media_occ_bytes(int nx, int ny, int nz)
{
    if (nx < 1 || ny < 1 || nz < 1)
        return 0;
    size_t bw = (size_t)bricks(nx), bh = (size_t)bricks(ny), bd = (size_t)bricks(nz);
    return bw * bh * bd + (size_t)nx * (size_t)ny * bd + (size_t)ny * bw * bd + 3 * 64;
}

vf_status media_occ_create(arena *a, int nx, int ny, int nz, media_occ *o, vf_err *e)
{
    memset(o, 0, sizeof *o);
    if (nx < 1 || ny < 1 || nz < 1)
        return err_set(e, VF_ERR_INVALID, "media grid: %dx%dx%d voxels", nx, ny, nz);
    o->nx = nx, o->ny = ny, o->nz = nz;
    o->bw = bricks(nx), o->bh = bricks(ny), o->bd = bricks(nz);
    size_t bd = (size_t)o->bd;
    o->bmax = arena_push(a, (size_t)o->bw * (size_t)o->bh * bd, 64);
    o->zmax = arena_push(a, (size_t)nx * (size_t)ny * bd, 64);
    o->xmax = arena_push(a, (size_t)ny * (size_t)o->bw * bd, 64);
    if (!o->bmax || !o->zmax || !o->xmax)
        return err_set(e, VF_ERR_NOMEM, "media grid: %s", a->error);
    return VF_OK;
}

/* The bricks [*b0, *b1] along an axis of nb whose padded range holds voxel i. */
static inline void brick_range(int i, int nb, int *b0, int *b1)
{
    /* brick b covers voxels [b B - PAD, b B + B - 1 + PAD] */
    int lo = i - (MEDIA_OCC_B - 1 + OCC_PAD);
    *b0 = lo <= 0 ? 0 : (lo + MEDIA_OCC_B - 1) / MEDIA_OCC_B;
    int hi = (i + OCC_PAD) / MEDIA_OCC_B;
    *b1 = hi < nb - 1 ? hi : nb - 1;
}

/* The voxels [*v0, *v1] of brick b's padded range along an axis of n voxels. */
static inline void brick_voxels(int b, int n, int *v0, int *v1)
{
    int lo = b * MEDIA_OCC_B - OCC_PAD, hi = b * MEDIA_OCC_B + MEDIA_OCC_B - 1 + OCC_PAD;
    *v0 = lo > 0 ? lo : 0;
    *v1 = hi < n - 1 ? hi : n - 1;
}

/* m[b] = max(m[b], src[b]) for b in [0, n). */
static inline void max_into(uint8_t *m, const uint8_t *src, int n)
{
    for (int b = 0; b < n; b++)
        m[b] = src[b] > m[b] ? src[b] : m[b];
}

/* The padded maximum is separable: per column along z (zmax: column (i, j),
 * z brick), then along x (xmax: row j, x brick, z brick), then along y. */
void media_occ_build(media_occ *o, const volume *v)
{
    const int bw = o->bw, bh = o->bh, bd = o->bd, nx = v->nx, ny = v->ny, nz = v->nz;
    memset(o->zmax, 0, (size_t)nx * (size_t)ny * (size_t)bd);
    int lo[3] = {nx, ny, nz}, hi[3] = {-1, -1, -1};
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
            size_t c = (size_t)j * (size_t)nx + (size_t)i;
            uint8_t *zm = o->zmax + c * (size_t)bd;
            int k0 = nz, k1 = -1;
            for (int k = 0; k < nz; k++) {
                unsigned dn = v->sparse ? vox_density(volume_column_voxel(v, c, k))
                                        : vox_density(v->vox[c * (size_t)nz + (size_t)k]);
                if (dn == 0)
                    continue;
                k0 = k < k0 ? k : k0;
                k1 = k;
                int b0, b1;
                brick_range(k, bd, &b0, &b1);
                for (int b = b0; b <= b1; b++)
                    zm[b] = dn > zm[b] ? (uint8_t)dn : zm[b];
            }
            if (k1 < 0)
                continue;
            lo[0] = i < lo[0] ? i : lo[0];
            hi[0] = i > hi[0] ? i : hi[0];
            lo[1] = j < lo[1] ? j : lo[1];
            hi[1] = j > hi[1] ? j : hi[1];
            lo[2] = k0 < lo[2] ? k0 : lo[2];
            hi[2] = k1 > hi[2] ? k1 : hi[2];
        }
    /* along x: brick bi takes the columns of its padded range */
    for (int j = 0; j < ny; j++)
        for (int bi = 0; bi < bw; bi++) {
            uint8_t *xm = o->xmax + ((size_t)j * (size_t)bw + (size_t)bi) * (size_t)bd;
            memset(xm, 0, (size_t)bd);
            int i0, i1;
            brick_voxels(bi, nx, &i0, &i1);
            for (int i = i0; i <= i1; i++)
                max_into(xm, o->zmax + ((size_t)j * (size_t)nx + (size_t)i) * (size_t)bd, bd);
        }
    /* along y */
    o->empty = 0;
    for (int bj = 0; bj < bh; bj++)
        for (int bi = 0; bi < bw; bi++) {
            uint8_t *m = o->bmax + ((size_t)bj * (size_t)bw + (size_t)bi) * (size_t)bd;
            memset(m, 0, (size_t)bd);
            int j0, j1;
            brick_voxels(bj, ny, &j0, &j1);
            for (int j = j0; j <= j1; j++)
                max_into(m, o->xmax + ((size_t)j * (size_t)bw + (size_t)bi) * (size_t)bd, bd);
            for (int b = 0; b < bd; b++)
                o->empty += m[b] == 0;
        }
    const int n[3] = {nx, ny, nz};
    for (int a = 0; a < 3; a++) {
        if (hi[a] < lo[a]) {
            o->lo[a] = 1.0f, o->hi[a] = 0.0f; /* empty */
            continue;
        }
        /* a sample reads voxel i from p = i - 0.5 to i + 1.5; one voxel more of margin */
        float l = (float)lo[a] - 1.5f, h = (float)hi[a] + 2.5f;
        o->lo[a] = l > 0.0f ? l : 0.0f;
        o->hi[a] = h < (float)n[a] ? h : (float)n[a];
    }
}
