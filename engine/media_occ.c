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
    return (size_t)bricks(nx) * (size_t)bricks(ny) * (size_t)bricks(nz) + 64;
}

vf_status media_occ_create(arena *a, int nx, int ny, int nz, media_occ *o, vf_err *e)
{
    memset(o, 0, sizeof *o);
    if (nx < 1 || ny < 1 || nz < 1)
        return err_set(e, VF_ERR_INVALID, "media grid: %dx%dx%d voxels", nx, ny, nz);
    o->nx = nx, o->ny = ny, o->nz = nz;
    o->bw = bricks(nx), o->bh = bricks(ny), o->bd = bricks(nz);
    o->bmax = arena_push(a, (size_t)o->bw * (size_t)o->bh * (size_t)o->bd, 64);
    if (!o->bmax)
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

void media_occ_build(media_occ *o, const volume *v)
{
    size_t nb = (size_t)o->bw * (size_t)o->bh * (size_t)o->bd;
    memset(o->bmax, 0, nb);
    int lo[3] = {v->nx, v->ny, v->nz}, hi[3] = {-1, -1, -1};
    for (int j = 0; j < v->ny; j++) {
        int j0, j1;
        brick_range(j, o->bh, &j0, &j1);
        for (int i = 0; i < v->nx; i++) {
            int i0, i1;
            brick_range(i, o->bw, &i0, &i1);
            size_t c = (size_t)j * (size_t)v->nx + (size_t)i;
            for (int k = 0; k < v->nz; k++) {
                unsigned dn = vox_density(volume_column_voxel(v, c, k));
                if (dn == 0)
                    continue;
                int ijk[3] = {i, j, k};
                for (int a = 0; a < 3; a++) {
                    lo[a] = ijk[a] < lo[a] ? ijk[a] : lo[a];
                    hi[a] = ijk[a] > hi[a] ? ijk[a] : hi[a];
                }
                int k0, k1;
                brick_range(k, o->bd, &k0, &k1);
                for (int bj = j0; bj <= j1; bj++)
                    for (int bi = i0; bi <= i1; bi++)
                        for (int bk = k0; bk <= k1; bk++) {
                            uint8_t *m = &o->bmax[((size_t)bj * (size_t)o->bw + (size_t)bi) *
                                                      (size_t)o->bd + (size_t)bk];
                            *m = dn > *m ? (uint8_t)dn : *m;
                        }
            }
        }
    }
    o->empty = 0;
    for (size_t b = 0; b < nb; b++)
        o->empty += o->bmax[b] == 0;
    const int n[3] = {v->nx, v->ny, v->nz};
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
