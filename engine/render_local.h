/* render_local — the frame state shared by the render front end (render.c)
 * and the scanline back end (render_cast.c). Not for other modules. */
#ifndef VF_RENDER_LOCAL_H
#define VF_RENDER_LOCAL_H

#include <math.h>

#include "render.h"

/* One visible instance, prepared camera-relative for this frame. */
typedef struct rinst {
    const scene_inst *si;
    const volume *v;
    const scene_accel *ac;
    int kind;
    int terrain;       /* edge mode: 1 = columns continue beyond x/y and below k = 0 */
    float o[3];        /* the eye in voxel units (computed in double) */
    float m[9];        /* world direction -> voxel direction (to_local) */
    float box_lo[3];   /* world box minus the eye */
    float box_hi[3];
    float mindist;     /* distance from the eye to the box (0 inside) */
    float ext[3];      /* nx, ny, nz */
    float hmax;        /* top of the pyramid + 0.5: nothing above */
    float sigma;
    float albedo[3];
    /* Direct voxel access for dense volumes (the hot path skips fetch()). */
    int dense;
    const uint32_t *vox;
    int nx, ny, nz;
    size_t sj; /* nx * nz: voxels between rows j and j + 1 */
    const uint8_t *dens8; /* media: each voxel's density (vox's top byte), vox's layout; or NULL */
    float zbox_lo, zbox_hi; /* depth range (along the view) of the box */
    const struct render_hf_inst *hf; /* render_opts.coherent's map of it, or NULL */
} rinst;

typedef struct rframe {
    int w, h;
    size_t stride;
    uint8_t *rgb;
    render_opts o;
    float fwd[3], right[3], up[3];
    float tx, ty; /* tan(fov_y / 2) * aspect, tan(fov_y / 2) */
    float near_m, far_m;
    float sun[3];
    float fog;
    float hf_a, hf_b;  /* height fog: density at the eye, 1 / scale (hf_a 0 = off) */
    float hf_rgb[3];   /* its colour */
    rinst *vis;
    int nvis;
} rframe;

/* Height fog (scene_hfog) optical depth along a segment from the eye of
 * world length t whose height changes by dzt: a t (1 - e^-x) / x with
 * x = b dzt (a the density at the eye, 1/b the scale height). */
static inline float render_hfog_tau(float a, float b, float t, float dzt)
{
    float x = b * dzt;
    if (x < -80.0f)
        return INFINITY;
    float g = fabsf(x) < 1e-4f ? 1.0f - 0.5f * x : -expm1f(-x) / x;
    return a * t * g;
}

/* The same to infinity along a unit direction rising by dz (the sky). */
static inline float render_hfog_sky_tau(float a, float b, float dz)
{
    return dz > 0.0f ? a / (b * dz) : INFINITY;
}

/* One region of a sweep frame (render_sweep.c): region coordinates (u, v)
 * put V at (vu, vv) with the region's pixels at v > vv, |u - vu| <= v - vv;
 * line k runs from V through (x0 + k dx, vref). */
typedef struct sweep_region {
    int id;          /* 0 below V, 1 above, 2 right, 3 left */
    int wu, hv;      /* region extent along u and v, pixels */
    double vu, vv, vref;
    double x0, dx;
    int k;           /* lines */
} sweep_region;

#define SWEEP_FOG_STEPS 256 /* fog table steps per unit of optical depth */
#define SWEEP_FOG_LUT (16 * SWEEP_FOG_STEPS)
#define SWEEP_HFOG_LUT 4096 /* height fog: g(x) = (1 - e^-x) / x for x in [-16, 16] */
#define SWEEP_SKY_FOG_LUT 1024 /* = RENDER_SWEEP_SKY_LUT */

typedef struct sweep_frame {
    const struct render_sweep *sw; /* the grid (with set: the first tile's, for the sky) */
    const struct render_sweep_set *set; /* NULL: sw alone */
    double eye[3];   /* the camera's eye, world metres */
    double vx, vy;   /* V in pixel coordinates */
    int nadir;       /* V is the nadir: elevation grows away from V */
    double ex, ey;   /* the eye in sweep-grid cell units */
    double ez;       /* eye height above the grid's gz0, metres */
    sweep_region r;  /* the region being rendered */
    uint32_t *buf;   /* r.k x r.hv samples */
    int32_t *rows;   /* per line: the first and last row it sampled (v0 > v1: none) */
    int32_t nrows;   /* lines rows holds */
    int pass;        /* 0: every line; -n: every n-th line; n > 0: refining the lines
                        halfway between lines 2n apart (walked before) */
    uint32_t tol;    /* refining: a row whose two neighbour samples differ by less than
                        this on every channel takes their mean instead of a walk */
    uint32_t recast; /* > 0: a pixel whose two lines' depth codes differ by this or
                        more (or sky next to terrain) walks its own ray; refining
                        also needs the codes closer than this */
    uint64_t *wsteps; /* per worker, 8 apart */
    uint32_t horizon; /* the fog colour, RGB8 */
    uint16_t fog_lut[SWEEP_FOG_LUT + 1]; /* exp(-depth) in 1/256 */
    int hf_on;        /* height fog (rframe.hf_a > 0) */
    uint32_t hf_rgb;  /* its colour, RGB8 */
    float hf_a, hf_b; /* rframe's */
    float hf_g[SWEEP_HFOG_LUT + 1];
    uint32_t skyf[SWEEP_SKY_FOG_LUT + 1]; /* the grid's sky table with the height fog */
} sweep_frame;

struct render_ctx {
    render_desc d;
    rframe f;
    rinst *vis;        /* max_instances */
    int *rowlist;      /* workers * max_instances */
    uint64_t *row_steps; /* max_h */
    uint64_t *row_miss;  /* max_h */
    int valid;         /* a frame has been set up */
    camera cam;        /* its camera (the media pass, render_media.c) */
    uint32_t *swbuf;   /* sweep samples (render_desc.sweep), swcap entries */
    size_t swcap;
    uint32_t *swline;  /* per worker swline_n entries: one row's samples in line order */
    size_t swline_n;
    uint64_t *wsteps;  /* workers * 8 */
    sweep_frame sf;
};

/* The voxel-access part of an rinst for instance si (the rest untouched). */
static inline void render_inst_voxels(rinst *ri, const scene_inst *si)
{
    ri->si = si;
    ri->v = si->vol;
    ri->kind = si->kind;
    ri->terrain = si->kind == SCENE_TERRAIN;
    for (int i = 0; i < 9; i++)
        ri->m[i] = (float)si->to_local[i];
    ri->dense = !si->vol->sparse;
    ri->vox = si->vol->vox;
    ri->nx = si->vol->nx;
    ri->ny = si->vol->ny;
    ri->nz = si->vol->nz;
    ri->sj = (size_t)si->vol->nx * (size_t)si->vol->nz;
}

/* One level of a float max pyramid: dst (dw x dh) cell = the max of the
 * (up to) 2x2 cells of src (sw x sh) below it. */
static inline void render_max2x2(const float *src, int sw, int sh, float *dst, int dw, int dh)
{
    for (int y = 0; y < dh; y++)
        for (int x = 0; x < dw; x++) {
            float m = -INFINITY;
            for (int q = 0; q < 4; q++) {
                int xx = 2 * x + (q & 1), yy = 2 * y + (q >> 1);
                if (xx < sw && yy < sh) {
                    float v = src[(size_t)yy * (size_t)sw + (size_t)xx];
                    m = v > m ? v : m;
                }
            }
            dst[(size_t)y * (size_t)dw + (size_t)x] = m;
        }
}

/* Carves the levels of a float max pyramid over a w x h level 0 from a:
 * each level half the one below (rounded up) until 1 x 1, at most maxl;
 * fills ws, hs, mx. Returns the level count, 0 when a push failed. */
static inline int render_pyramid_alloc(arena *a, int w, int h, int maxl, int *ws, int *hs,
                                       float **mx)
{
    int l = 0;
    while (l < maxl) {
        ws[l] = w;
        hs[l] = h;
        mx[l] = arena_push_array(a, (size_t)w * (size_t)h, sizeof(float), 64);
        if (!mx[l])
            return 0;
        l++;
        if (w == 1 && h == 1)
            break;
        w = (w + 1) / 2;
        h = (h + 1) / 2;
    }
    return l;
}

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

/* Pool job: renders scanline `row` of rc->f (ctx is the render_ctx). */
void render_cast_row(void *ctx, uint32_t row, uint32_t worker);

/* Casts one ray (unit world direction d) against the visible instances in
 * list[0..n); returns the nearest opaque hit distance (INFINITY if none) and
 * the instance index and voxel-space point of the hit. */
float render_cast_opaque(const rframe *f, const int *list, int n, const float d[3], float t0,
                         float t1, int *hit_inst, float hit_p[3], uint64_t *steps);

/* Front-to-back emission/absorption along unit world direction dw through
 * the media instances f->vis[list[0..n)] (each in list order, skipping
 * non-media), from t0 up to t_end (world metres), stopping once the
 * transmittance is below 1/256: returns the transmittance and adds the
 * emitted light (linear RGB) into acc. The volume path's media model
 * (render_cast.c), shared by the fast path's media pass (render_media.c). */
float render_composite_media(const rframe *f, const int *list, int n, const float dw[3],
                             float t0, float t_end, float acc[3], uint64_t *steps);

/* The lit colour (linear RGB, no fog) of terrain/object instance si at
 * voxel-space point p under unit sun direction sun: the volume path's
 * shading (density-weighted trilinear colour, central-difference normal,
 * Lambert + ambient). VF_ERR_INVALID for an empty instance. */
vf_status render_shade_local(const scene_inst *si, const float sun[3], const float p[3],
                             float c[3]);

/* Renders rc->f (set up by render_frame) with the line sweep of sw (or,
 * with set non-NULL, the set's tiles; sw is then ignored), lines
 * at most spacing (>= 1) pixels apart on a row, refined with tolerance tol
 * (render_opts.sweep_tol; 0 = every line walked), silhouette pixels
 * re-cast at recast depth codes (render_opts.sweep_recast; 0 = off); adds
 * cells walked and sky samples to *steps and *miss. */
void render_sweep_run(render_ctx *rc, pool *p, const struct render_sweep *sw,
                      const struct render_sweep_set *set, const camera *c, double spacing,
                      int tol, int recast, uint64_t *steps, uint64_t *miss);

/* Height (voxel units) where the trilinear density of terrain instance si
 * along the vertical through voxel-space (x, y) first exceeds thr from
 * above (the volume path's iso surface there; linear in z between voxel
 * centres, so exact); below the volume it is solid. */
float render_iso_local(const scene_inst *si, float thr, float x, float y);

/* floorf without a libm call (the x86-64 baseline has no roundss); |x| is
 * far below 2^31 here: sample points lie inside (or 1 voxel around) a box. */
static inline int render_ifloor(float x)
{
    int i = (int)x;
    return i - (x < (float)i);
}

/* One step of a max-pyramid walk in the xy plane, shared by the volume and
 * the heightfield casters. The ray is (ox + dx t, oy + dy t) in pyramid-grid
 * units; idx, idy are 1/dx, 1/dy (INFINITY where 0); ax, ay are 1 when the
 * ray leaves cells through their + edge; eps is the minimum sideways
 * progress. Returns the level-l cell under the ray at t, clamped to the
 * wl x hl grid, and te, where the ray leaves it: at least a minimum step
 * past t (so rounding cannot stall), at most tb. */
typedef struct pyr_step {
    int cx, cy, xexit;
    float te;
} pyr_step;

static inline pyr_step pyr_cell_exit(float ox, float oy, float dx, float dy, float idx, float idy,
                                     int ax, int ay, float eps, int l, int wl, int hl, float t,
                                     float tb)
{
    pyr_step s;
    float px = ox + dx * t, py = oy + dy * t;
    int ix = render_ifloor(px), iy = render_ifloor(py);
    ix = ix < 0 ? 0 : ix;
    iy = iy < 0 ? 0 : iy;
    int cx = ix >> l, cy = iy >> l;
    cx = cx >= wl ? wl - 1 : cx;
    cy = cy >= hl ? hl - 1 : cy;
    float tx = dx != 0.0f ? ((float)((cx + ax) << l) - ox) * idx : INFINITY;
    float ty = dy != 0.0f ? ((float)((cy + ay) << l) - oy) * idy : INFINITY;
    s.xexit = tx <= ty;
    float te = s.xexit ? tx : ty;
    float minstep = t * 2.5e-7f;
    minstep = minstep > eps ? minstep : eps;
    if (te < t + minstep)
        te = t + minstep;
    if (te > tb)
        te = tb;
    s.cx = cx;
    s.cy = cy;
    s.te = te;
    return s;
}

#endif
