/* render_surface — ray vs the bilinear terrain surface over a max-mip (Tevs et
 * al., "Maximum mipmaps for fast, accurate, and scalable dynamic height
 * field rendering", 2008), for render_opts.surface.
 *
 * The map (z_s per column, the max-mip of the bilinear patches) is built
 * by terrain_map.c.
 *
 * Cast: clip to the box x in [0, nx], y in [0, ny], z in [-1, top of the
 * pyramid]; walk the pyramid as render_cast.c walks scene_accel (descend on
 * a cell the ray dips below, skip and climb otherwise); in a level-0 cell
 * h(s) = z(s) - B(x(s), y(s)) is a quadratic in the ray parameter and its
 * first root in the cell is the hit. Everything is float, camera-relative
 * (o is the eye in voxel units, computed in double by the front end).
 *
 * Memory: none; casting reads the maps only (any number of threads). */
#include "render_surface.h"

#include "maxpyr.h"
#include "render_local.h"

#include <math.h>



/* First s in [0, S] with C + B s + A s^2 <= 0, given C > 0; -1 if none. */
static inline float first_root(float A, float B, float C, float S)
{
    float r = -1.0f;
    if (fabsf(A) * S < 1e-6f * (fabsf(B) + 1e-20f)) {
        if (B < 0.0f)
            r = -C / B;
    } else {
        float disc = B * B - 4.0f * A * C;
        if (disc < 0.0f)
            return -1.0f;
        float q = -0.5f * (B + (B >= 0.0f ? sqrtf(disc) : -sqrtf(disc)));
        float r1 = q / A, r2 = q != 0.0f ? C / q : -1.0f;
        float lo = r1 < r2 ? r1 : r2, hi = r1 < r2 ? r2 : r1;
        r = lo >= 0.0f ? lo : hi;
    }
    return r >= 0.0f && r <= S ? r : -1.0f;
}

int render_surface_cast(const surface_map_inst *h, const float o[3], const float d[3], float t0,
                   float t1, int l0, float *t_hit, uint64_t *steps)
{
    const int top = h->levels - 1;
    const float lo[3] = {0.0f, 0.0f, -1.0f};
    const float hi[3] = {(float)h->nx, (float)h->ny, h->mx[top][0] + 1e-3f};
    float ta = t0, tb = t1;
    if (!render_clip_box(o, d, lo, hi, &ta, &tb))
        return 0;
    const float dx = d[0], dy = d[1], dz = d[2];
    const float ox = o[0] + 0.5f, oy = o[1] + 0.5f, oz = o[2];
    const float idx = dx != 0.0f ? 1.0f / dx : INFINITY;
    const float idy = dy != 0.0f ? 1.0f / dy : INFINITY;
    const int ax = dx > 0.0f, ay = dy > 0.0f;
    const float eps = 1e-4f / (fabsf(dx) + fabsf(dy) + 1e-20f);
    const int nx = h->nx, ny = h->ny;
    const maxpyr_ray r = {ox, oy, oz, dx, dy, dz, idx, idy, eps, ax, ay, top};
    int l = l0 < top ? (l0 < 0 ? 0 : l0) : top;
    float t = ta;
    while (t < tb) {
        (*steps)++;
        maxpyr_cell ps = maxpyr_cell_at(&r, l, h->w[l], h->h[l], t, tb);
        int cx = ps.cx, cy = ps.cy;
        float te = ps.te;
        float H = h->mx[l][(size_t)cy * (size_t)h->w[l] + (size_t)cx] + 1e-3f;
        if (maxpyr_skip(&r, &ps, H, &l, &t))
            continue;
        float px = ox + dx * t, py = oy + dy * t, z0 = oz + dz * t;
        /* the bilinear patch of dual cell (cx, cy) over s in [0, te - t] */
        int i0 = clampi(cx - 1, 0, nx - 1), i1 = clampi(cx, 0, nx - 1);
        int j0 = clampi(cy - 1, 0, ny - 1), j1 = clampi(cy, 0, ny - 1);
        const float *r0 = h->zs + (size_t)j0 * (size_t)nx, *r1 = h->zs + (size_t)j1 * (size_t)nx;
        float z00 = r0[i0], z10 = r0[i1], z01 = r1[i0], z11 = r1[i1];
        float bx = z10 - z00, by = z01 - z00, bxy = z00 - z10 - z01 + z11;
        float fx = px - (float)cx, fy = py - (float)cy;
        float C = z0 - (z00 + bx * fx + by * fy + bxy * fx * fy);
        if (C <= 0.0f) {
            *t_hit = t;
            return 1;
        }
        float B = dz - (bx * dx + by * dy + bxy * (fx * dy + fy * dx));
        float A = -bxy * dx * dy;
        float s = first_root(A, B, C, te - t);
        if (s >= 0.0f) {
            *t_hit = t + s;
            return 1;
        }
        maxpyr_leave(&ps, &l, &t);
    }
    return 0;
}
