/* shade — the lit colour and the iso height of a volume point (shade.h).
 *
 * Invariants: this is the volume path's shading, the only one. The ray
 * caster's hits (render_cast.c, which adds distance fog), the line sweep's
 * side faces (render_sweep.c) and the terrain maps' posts (terrain_map.c)
 * all come here, so their colours agree bit for bit at the same point.
 * No render frame: a caller passes the volume access, the world-to-voxel
 * matrix, the interpolation and normal modes and the sun. Reads the
 * volume only; allocates nothing; any number of threads. */
#include "shade.h"

#include <string.h>

/* Density-weighted trilinear colour and the local gradient at p. */
static void surface(const shade_vox *ri, int interp, int normal, const float p[3], float col[3],
                    float g[3])
{
    const volume *v = ri->v;
    shade_cell8 c8;
    if (interp == SHADE_TRILINEAR && normal == SHADE_NORMAL_CENTRAL && ri->dense) {
        /* The common case in one pass over the 2x2x2 block and its 24
         * face neighbours (same arithmetic as the general path below). */
        float u = p[0] - 0.5f, vv = p[1] - 0.5f, s = p[2] - 0.5f;
        int i = render_ifloor(u), j = render_ifloor(vv), k = render_ifloor(s);
        if (i >= 1 && j >= 1 && k >= 1 && i + 2 < ri->nx && j + 2 < ri->ny && k + 2 < ri->nz) {
            float fx = u - (float)i, fy = vv - (float)j, fz = s - (float)k;
            size_t si = (size_t)ri->nz, sj = ri->sj;
            const uint32_t *q0 = ri->vox + (size_t)j * sj + (size_t)i * si + (size_t)k;
            const size_t off[8] = {0, si, sj, sj + si, 1, si + 1, sj + 1, sj + si + 1};
            float sr = 0, sg = 0, sb = 0, sw = 0, g0 = 0, g1 = 0, g2 = 0;
            float gx = 1.0f - fx, gy = 1.0f - fy, gz = 1.0f - fz;
            const float wt[8] = {gx * gy * gz, fx * gy * gz, gx * fy * gz, fx * fy * gz,
                                 gx * gy * fz, fx * gy * fz, gx * fy * fz, fx * fy * fz};
            for (int n = 0; n < 8; n++) {
                float wn = wt[n];
                /* a corner of weight 0 adds +-0 to sums that are never -0:
                 * skipping it changes no bit (the sweep's posts at column
                 * centres have 2 or 4 such corners of 8) */
                if (wn == 0.0f)
                    continue;
                const uint32_t *q = q0 + off[n];
                uint32_t c = q[0];
                float wa = wn * SHADE_A8(c);
                sr += wa * (float)(c & 255);
                sg += wa * (float)((c >> 8) & 255);
                sb += wa * (float)((c >> 16) & 255);
                sw += wa;
                g0 += wn * (float)((int)(q[si] >> 24) - (int)(q[-(ptrdiff_t)si] >> 24));
                g1 += wn * (float)((int)(q[sj] >> 24) - (int)(q[-(ptrdiff_t)sj] >> 24));
                g2 += wn * (float)((int)(q[1] >> 24) - (int)(q[-1] >> 24));
            }
            float inv = sw > 0.0f ? 1.0f / (255.0f * sw) : 0.0f;
            col[0] = sr * inv;
            col[1] = sg * inv;
            col[2] = sb * inv;
            g[0] = g0;
            g[1] = g1;
            g[2] = g2;
            return;
        }
    }
    if (interp == SHADE_NEAREST) {
        uint32_t vx =
            shade_fetch(v, ri->terrain, (int)floorf(p[0]), (int)floorf(p[1]), (int)floorf(p[2]));
        col[0] = (float)(vx & 255) / 255.0f;
        col[1] = (float)((vx >> 8) & 255) / 255.0f;
        col[2] = (float)((vx >> 16) & 255) / 255.0f;
    }
    shade_gather(v, ri->terrain, p[0], p[1], p[2], &c8);
    float w[8], a[8];
    for (int n = 0; n < 8; n++) {
        float wx = (n & 1) ? c8.fx : 1.0f - c8.fx;
        float wy = (n & 2) ? c8.fy : 1.0f - c8.fy;
        float wz = (n & 4) ? c8.fz : 1.0f - c8.fz;
        a[n] = (float)(c8.c[n] >> 24);
        w[n] = wx * wy * wz;
    }
    if (interp != SHADE_NEAREST) {
        float sr = 0, sg = 0, sb = 0, sw = 0;
        for (int n = 0; n < 8; n++) {
            float wa = w[n] * a[n];
            sr += wa * (float)(c8.c[n] & 255);
            sg += wa * (float)((c8.c[n] >> 8) & 255);
            sb += wa * (float)((c8.c[n] >> 16) & 255);
            sw += wa;
        }
        float inv = sw > 0.0f ? 1.0f / (255.0f * sw) : 0.0f;
        col[0] = sr * inv;
        col[1] = sg * inv;
        col[2] = sb * inv;
    }
    if (normal == SHADE_NORMAL_CENTRAL) {
        /* f(p + e) - f(p - e) for a whole-voxel offset e keeps the cell
         * fractions, so it is the trilinear blend (weights w) of the voxel
         * central differences: 32 reads instead of 6 x 8. */
        float u = p[0] - 0.5f, vv = p[1] - 0.5f, s = p[2] - 0.5f;
        int i = render_ifloor(u), j = render_ifloor(vv), k = render_ifloor(s);
        if (ri->dense && i >= 1 && j >= 1 && k >= 1 && i + 2 < ri->nx && j + 2 < ri->ny &&
            k + 2 < ri->nz) {
            size_t si = (size_t)ri->nz, sj = ri->sj;
            const uint32_t *q0 = ri->vox + (size_t)j * sj + (size_t)i * si + (size_t)k;
            g[0] = g[1] = g[2] = 0.0f;
            const size_t off[8] = {0, si, sj, sj + si, 1, si + 1, sj + 1, sj + si + 1};
            for (int n = 0; n < 8; n++) {
                const uint32_t *q = q0 + off[n];
                /* integer differences: one conversion each, exact */
                g[0] += w[n] * (float)((int)(q[si] >> 24) - (int)(q[-(ptrdiff_t)si] >> 24));
                g[1] += w[n] * (float)((int)(q[sj] >> 24) - (int)(q[-(ptrdiff_t)sj] >> 24));
                g[2] += w[n] * (float)((int)(q[1] >> 24) - (int)(q[-1] >> 24));
            }
            return;
        }
        const int in = SHADE_TRILINEAR;
        g[0] = shade_density(ri, in, p[0] + 1, p[1], p[2]) -
               shade_density(ri, in, p[0] - 1, p[1], p[2]);
        g[1] = shade_density(ri, in, p[0], p[1] + 1, p[2]) -
               shade_density(ri, in, p[0], p[1] - 1, p[2]);
        g[2] = shade_density(ri, in, p[0], p[1], p[2] + 1) -
               shade_density(ri, in, p[0], p[1], p[2] - 1);
    } else {
        /* d/dx of the trilinear form inside the cell. */
        float fx = c8.fx, fy = c8.fy, fz = c8.fz;
        g[0] = ((a[1] - a[0]) * (1 - fy) + (a[3] - a[2]) * fy) * (1 - fz) +
               ((a[5] - a[4]) * (1 - fy) + (a[7] - a[6]) * fy) * fz;
        g[1] = ((a[2] - a[0]) * (1 - fx) + (a[3] - a[1]) * fx) * (1 - fz) +
               ((a[6] - a[4]) * (1 - fx) + (a[7] - a[5]) * fx) * fz;
        g[2] = ((a[4] - a[0]) * (1 - fx) + (a[5] - a[1]) * fx) * (1 - fy) +
               ((a[6] - a[2]) * (1 - fx) + (a[7] - a[3]) * fx) * fy;
    }
}

void shade_lit(const shade_vox *sv, const float m[9], int interp, int normal, const float sun[3],
               const float p[3], float c[3])
{
    float col[3] = {0, 0, 0}, g[3] = {0, 0, 0};
    surface(sv, interp, normal, p, col, g);
    /* Outward normal in world: -(to_local^T grad). */
    float n[3];
    for (int i = 0; i < 3; i++)
        n[i] = -(m[i] * g[0] + m[3 + i] * g[1] + m[6 + i] * g[2]);
    float nl = sqrtf(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    float lam;
    if (nl > 1e-12f) {
        float nd = (n[0] * sun[0] + n[1] * sun[1] + n[2] * sun[2]) / nl;
        lam = nd > 0.0f ? nd : 0.0f;
    } else {
        lam = 0.0f; /* inside uniform solid (camera in the ground): ambient only */
    }
    float k = AMBIENT + DIFFUSE * lam;
    for (int i = 0; i < 3; i++)
        c[i] = col[i] * k;
}

/* The voxel access and world-to-voxel matrix of si; 0 for an empty instance. */
static int local_inst(const scene_inst *si, shade_vox *sv, float m[9])
{
    if (!si || !si->vol || si->vol->nx < 1 || si->vol->ny < 1 || si->vol->nz < 1)
        return 0;
    memset(sv, 0, sizeof *sv);
    shade_vox_of(sv, si);
    for (int i = 0; i < 9; i++)
        m[i] = (float)si->to_local[i];
    return 1;
}

vf_status render_shade_local(const scene_inst *si, const float sun[3], const float p[3],
                             float c[3])
{
    shade_vox sv;
    float m[9];
    if (!local_inst(si, &sv, m))
        return VF_ERR_INVALID;
    shade_lit(&sv, m, SHADE_TRILINEAR, SHADE_NORMAL_CENTRAL, sun, p, c);
    return VF_OK;
}

float render_iso_local(const scene_inst *si, float thr, float x, float y)
{
    shade_vox ri;
    float m[9];
    if (!local_inst(si, &ri, m))
        return 0.0f;
    const volume *v = si->vol;
    /* highest voxel with any density among the (clamped) columns the
     * trilinear blend at (x, y) reads */
    int i0 = render_ifloor(x - 0.5f), j0 = render_ifloor(y - 0.5f), kt = 0;
    for (int q = 0; q < 4; q++) {
        int i = i0 + (q & 1), j = j0 + (q >> 1);
        i = i < 0 ? 0 : (i >= v->nx ? v->nx - 1 : i);
        j = j < 0 ? 0 : (j >= v->ny ? v->ny - 1 : j);
        int t = (int)v->top[(size_t)j * (size_t)v->nx + (size_t)i];
        kt = t > kt ? t : kt;
    }
    /* at fixed (x, y) trilinear density is linear in z between voxel
     * centres: the first centre from the top above thr brackets the crossing */
    float above = 0.0f;
    for (int k = kt; k >= 0; k--) {
        float a = shade_density(&ri, SHADE_TRILINEAR, x, y, (float)k + 0.5f);
        if (a > thr)
            return (float)k + 0.5f + (a - thr) / (a - above);
        above = a;
    }
    return -0.5f + (255.0f - thr) / (255.0f - above); /* solid below the volume */
}
