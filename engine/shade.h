/* shade — the volume path's sampling and lighting of a terrain or object
 * volume, without a render frame.
 *
 * One shading code for every consumer: the ray caster (render_cast.c:
 * density along its rays, the lit colour of its hits), the line sweep's
 * side faces (render_sweep.c) and the terrain maps built at load time
 * (terrain_map.c: the sweep grid's iso heights and lit colours), so a
 * swept or mapped pixel is shaded exactly as the volume path shades it.
 * Below the renderer and the map builder: it knows volumes and scene
 * instances, nothing of frames, cameras or fog.
 *
 * Sampling is cell-centred (voxel k's sample sits at k + 0.5); terrain
 * columns continue beyond x/y (clamped) and stay solid below k = 0. The
 * sampling functions are inline here because the ray marcher's inner loop
 * calls them; the lighting (shade.c) runs once per hit. Everything reads
 * the volume only: any number of threads. */
#ifndef VF_SHADE_H
#define VF_SHADE_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "err.h"
#include "vmath.h"
#include "scene.h"
#include "volume.h"

/* Interpolation and normal modes (render.h's render_interp and
 * render_normal take these values). */
enum { SHADE_NEAREST = 0, SHADE_TRILINEAR = 1 };
enum { SHADE_NORMAL_CELL = 0, SHADE_NORMAL_CENTRAL = 1 };

/* Sky and lighting constants shared by the ray and sweep back ends. */
#define SKY_ZENITH_R 0.24f
#define SKY_ZENITH_G 0.42f
#define SKY_ZENITH_B 0.78f
#define SKY_HORIZON_R 0.72f
#define SKY_HORIZON_G 0.80f
#define SKY_HORIZON_B 0.90f
#define AMBIENT 0.35f
#define DIFFUSE 0.75f

/* Sky colour (linear 0..1) seen along unit direction d: the horizon
 * colour at and below the horizon (what a ray sees past the terrain's far
 * edge), rising towards the zenith colour by k = z^2 / (z + E)^1.5
 * (normalised to 1 at the zenith): ~sqrt(z) well above the horizon, but
 * with zero slope at z = 0, so the sky joins the haze below it without a
 * line (SKY_HORIZON_E: the height of that band). */
#define SKY_HORIZON_E 0.02f
static inline void render_sky(const float d[3], float c[3])
{
    float z = d[2] > 0.0f ? d[2] : 0.0f;
    float q = z + SKY_HORIZON_E;
    /* (1 + E)^1.5 / (z + E)^1.5 = n / (q sqrt q), n = (1 + E)^1.5 */
    float k = z * z * (1.0301495f / (q * sqrtf(q)));
    c[0] = SKY_HORIZON_R + (SKY_ZENITH_R - SKY_HORIZON_R) * k;
    c[1] = SKY_HORIZON_G + (SKY_ZENITH_G - SKY_HORIZON_G) * k;
    c[2] = SKY_HORIZON_B + (SKY_ZENITH_B - SKY_HORIZON_B) * k;
}

/* Linear RGB (clamped to 0..1) as RGB8, R in the low byte, rounded. */
static inline uint32_t shade_pack_rgb(const float c[3])
{
    uint32_t r = 0;
    for (int i = 0; i < 3; i++) {
        float v = c[i] < 0.0f ? 0.0f : (c[i] > 1.0f ? 1.0f : c[i]);
        r |= (uint32_t)(v * 255.0f + 0.5f) << (8 * i);
    }
    return r;
}

/* floorf without a libm call (the x86-64 baseline has no roundss); |x| is
 * far below 2^31 here: sample points lie inside (or 1 voxel around) a box. */
static inline int render_ifloor(float x) { return vm_ifloor(x); }

/* The voxel access of one instance's volume (the hot path reads a dense
 * volume directly and skips shade_fetch). */
typedef struct shade_vox {
    const volume *v;
    int terrain; /* edge mode: 1 = columns continue beyond x/y and below k = 0 */
    int dense;
    const uint32_t *vox;
    int nx, ny, nz;
    size_t sj; /* nx * nz: voxels between rows j and j + 1 */
} shade_vox;

/* The voxel access of instance si. */
static inline void shade_vox_of(shade_vox *sv, const scene_inst *si)
{
    sv->v = si->vol;
    sv->terrain = si->kind == SCENE_TERRAIN;
    sv->dense = !si->vol->sparse;
    sv->vox = si->vol->vox;
    sv->nx = si->vol->nx;
    sv->ny = si->vol->ny;
    sv->nz = si->vol->nz;
    sv->sj = (size_t)si->vol->nx * (size_t)si->vol->nz;
}

static inline uint32_t shade_fetch(const volume *v, int terrain, int i, int j, int k)
{
    if (terrain) {
        i = i < 0 ? 0 : (i >= v->nx ? v->nx - 1 : i);
        j = j < 0 ? 0 : (j >= v->ny ? v->ny - 1 : j);
    } else if (i < 0 || j < 0 || k < 0 || i >= v->nx || j >= v->ny) {
        return 0;
    }
    if (k >= v->nz)
        return 0;
    return volume_column_voxel(v, (size_t)j * (size_t)v->nx + (size_t)i, k);
}


/* The 8 voxels around p (cell-centred: voxel k's sample sits at k + 0.5)
 * and the fractional position inside that cell. */
typedef struct shade_cell8 {
    uint32_t c[8]; /* index bit 0: +i, bit 1: +j, bit 2: +k */
    float fx, fy, fz;
} shade_cell8;

static inline void shade_gather(const volume *v, int terrain, float x, float y, float z,
                                shade_cell8 *g)
{
    float u = x - 0.5f, w = y - 0.5f, s = z - 0.5f;
    int i = render_ifloor(u), j = render_ifloor(w), k = render_ifloor(s);
    g->fx = u - (float)i;
    g->fy = w - (float)j;
    g->fz = s - (float)k;
    if (!v->sparse && i >= 0 && j >= 0 && k >= 0 && i + 1 < v->nx && j + 1 < v->ny &&
        k + 1 < v->nz) {
        size_t si = (size_t)v->nz, sj = (size_t)v->nx * (size_t)v->nz;
        const uint32_t *p = v->vox + (size_t)j * sj + (size_t)i * si + (size_t)k;
        g->c[0] = p[0];
        g->c[1] = p[si];
        g->c[2] = p[sj];
        g->c[3] = p[sj + si];
        g->c[4] = p[1];
        g->c[5] = p[si + 1];
        g->c[6] = p[sj + 1];
        g->c[7] = p[sj + si + 1];
        return;
    }
    for (int n = 0; n < 8; n++)
        g->c[n] = shade_fetch(v, terrain, i + (n & 1), j + ((n >> 1) & 1), k + ((n >> 2) & 1));
}

/* gather for a pure trilinear blend (tri_alpha) only: at a voxel centre in
 * x and y (fx = fy = 0: the sweep's posts and their central differences,
 * render_iso_local) the blend reads one column, so off the dense fast path
 * only its two voxels are fetched and copied to the corners of zero weight
 * (lerp(a, b, 0) = a exactly: the same value, 2 fetches instead of 8). Not
 * for the cell-gradient normal, which reads the differences across x, y. */
static inline void shade_gather_blend(const volume *v, int terrain, float x, float y, float z,
                                      shade_cell8 *g)
{
    float u = x - 0.5f, w = y - 0.5f;
    int i = render_ifloor(u), j = render_ifloor(w);
    if ((v->sparse || i < 0 || j < 0 || i + 1 >= v->nx || j + 1 >= v->ny) && u == (float)i &&
        w == (float)j) {
        float s = z - 0.5f;
        int k = render_ifloor(s);
        g->fx = 0.0f;
        g->fy = 0.0f;
        g->fz = s - (float)k;
        g->c[0] = g->c[1] = g->c[2] = g->c[3] = shade_fetch(v, terrain, i, j, k);
        g->c[4] = g->c[5] = g->c[6] = g->c[7] = shade_fetch(v, terrain, i, j, k + 1);
        return;
    }
    shade_gather(v, terrain, x, y, z, g);
}

static inline float shade_lerp(float a, float b, float t) { return a + (b - a) * t; }

static inline float shade_tri_alpha(const shade_cell8 *g)
{
    float a[8];
    for (int n = 0; n < 8; n++)
        a[n] = (float)(g->c[n] >> 24);
    float x0 = shade_lerp(a[0], a[1], g->fx), x1 = shade_lerp(a[2], a[3], g->fx);
    float x2 = shade_lerp(a[4], a[5], g->fx), x3 = shade_lerp(a[6], a[7], g->fx);
    return shade_lerp(shade_lerp(x0, x1, g->fy), shade_lerp(x2, x3, g->fy), g->fz);
}

#define SHADE_A8(p) ((float)((p) >> 24))

/* Density at voxel-space point (x, y, z). The dense interior (all 8
 * neighbours inside the volume) is read directly; everything else goes
 * through shade_fetch() with the edge rules. Same value either way. */
static inline __attribute__((always_inline)) float shade_density(const shade_vox *ri, int interp,
                                                                   float x, float y, float z)
{
    if (interp == SHADE_NEAREST) {
        int i = render_ifloor(x), j = render_ifloor(y), k = render_ifloor(z);
        if (ri->dense && (unsigned)i < (unsigned)ri->nx && (unsigned)j < (unsigned)ri->ny &&
            (unsigned)k < (unsigned)ri->nz)
            return SHADE_A8(ri->vox[(size_t)j * ri->sj + (size_t)i * (size_t)ri->nz + (size_t)k]);
        return SHADE_A8(shade_fetch(ri->v, ri->terrain, i, j, k));
    }
    float u = x - 0.5f, w = y - 0.5f, s = z - 0.5f;
    int i = render_ifloor(u), j = render_ifloor(w), k = render_ifloor(s);
    if (ri->dense && (unsigned)i < (unsigned)(ri->nx - 1) && (unsigned)j < (unsigned)(ri->ny - 1) &&
        (unsigned)k < (unsigned)(ri->nz - 1)) {
        float fx = u - (float)i, fy = w - (float)j, fz = s - (float)k;
        size_t si = (size_t)ri->nz, sj = ri->sj;
        const uint32_t *p = ri->vox + (size_t)j * sj + (size_t)i * si + (size_t)k;
        float x0 = shade_lerp(SHADE_A8(p[0]), SHADE_A8(p[si]), fx);
        float x1 = shade_lerp(SHADE_A8(p[sj]), SHADE_A8(p[sj + si]), fx);
        float x2 = shade_lerp(SHADE_A8(p[1]), SHADE_A8(p[si + 1]), fx);
        float x3 = shade_lerp(SHADE_A8(p[sj + 1]), SHADE_A8(p[sj + si + 1]), fx);
        return shade_lerp(shade_lerp(x0, x1, fy), shade_lerp(x2, x3, fy), fz);
    }
    shade_cell8 g;
    shade_gather_blend(ri->v, ri->terrain, x, y, z, &g);
    return shade_tri_alpha(&g);
}

/* The lit colour (linear RGB, no fog) at voxel-space point p of the volume
 * sv, for interpolation `interp` and normal mode `normal` (SHADE_*): the
 * density-weighted colour, the density gradient turned to a world normal by
 * m (world direction -> voxel direction, row-major 3x3: the normal is
 * -(m^T grad)), Lambert from unit sun direction sun + ambient. The volume
 * path's shading of a hit (render_cast.c adds the fog). */
void shade_lit(const shade_vox *sv, const float m[9], int interp, int normal, const float sun[3],
               const float p[3], float c[3]);

/* The lit colour (linear RGB, no fog) of terrain/object instance si at
 * voxel-space point p under unit sun direction sun: the volume path's
 * shading (density-weighted trilinear colour, central-difference normal,
 * Lambert + ambient). VF_ERR_INVALID for an empty instance. */
vf_status render_shade_local(const scene_inst *si, const float sun[3], const float p[3],
                             float c[3]);

/* Height (voxel units) where the trilinear density of terrain instance si
 * along the vertical through voxel-space (x, y) first exceeds thr from
 * above (the volume path's iso surface there; linear in z between voxel
 * centres, so exact); below the volume it is solid. */
float render_iso_local(const scene_inst *si, float thr, float x, float y);

#endif
