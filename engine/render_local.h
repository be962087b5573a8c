/* render_local — the frame state shared by the render front end (render.c)
 * and the scanline back end (render_cast.c). Not for other modules. */
#ifndef VF_RENDER_LOCAL_H
#define VF_RENDER_LOCAL_H

#include <math.h>

#include "render.h"
#include "shade.h"
#include "vmath.h"

/* One visible instance, prepared camera-relative for this frame. */
typedef struct rinst {
    const scene_inst *si;
    shade_vox sv;      /* voxel access (shade.h) */
    const scene_accel *ac;
    int kind;
    float o[3];        /* the eye in voxel units (computed in double) */
    float m[9];        /* world direction -> voxel direction (to_local) */
    float box_lo[3];   /* world box minus the eye */
    float box_hi[3];
    float mindist;     /* distance from the eye to the box (0 inside) */
    float ext[3];      /* nx, ny, nz */
    float hmax;        /* top of the pyramid + 0.5: nothing above */
    float sigma;
    float albedo[3];
    const uint8_t *dens8; /* media: each voxel's density (vox's top byte), vox's layout; or NULL */
    const struct media_occ *occ; /* media: its empty-space grid (media_occ.h), or NULL */
    float zbox_lo, zbox_hi; /* depth range (along the view) of the box */
    const struct surface_map_inst *hf; /* render_opts.surface's map of it, or NULL */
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
static inline float render_fog_tau(float a, float b, float t, float dzt)
{
    float x = b * dzt;
    if (x < -80.0f)
        return INFINITY;
    float g = fabsf(x) < 1e-4f ? 1.0f - 0.5f * x : -expm1f(-x) / x;
    return a * t * g;
}

/* The same to infinity along a unit direction rising by dz (the sky). */
static inline float render_fog_sky_tau(float a, float b, float dz)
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
                        halfway between lines 2n apart, then n apart, ... (each group of
                        lines on one worker) */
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
    int lod_n;        /* levels above 0 the walk may use (0: level 0 only) */
    double lod_s[18]; /* level l from ground distance lod_s[l] (metres from the eye) on;
                         lod_s[lod_n + 1] = infinity */
    double lod_ex[18], lod_ey[18]; /* the eye in level l's grid units */
    int vsub;         /* rays a pixel row on each line (render_opts.sweep_vsub), 1..4 */
} sweep_frame;

typedef struct render_vorder {
    float dist; /* the instance's box distance from the eye */
    int k;      /* its scene index */
} render_vorder;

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
    render_vorder *vorder; /* max_instances: the frame set-up's visible list by distance */
};

/* The voxel-access part of an rinst for instance si (the rest untouched). */
static inline void render_inst_voxels(rinst *ri, const scene_inst *si)
{
    ri->si = si;
    ri->kind = si->kind;
    for (int i = 0; i < 9; i++)
        ri->m[i] = (float)si->to_local[i];
    shade_vox_of(&ri->sv, si);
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

/* Renders rc->f (set up by render_frame) with the line sweep of sw (or,
 * with set non-NULL, the set's tiles; sw is then ignored), lines
 * at most spacing (>= 1) pixels apart on a row, refined with tolerance tol
 * (render_opts.sweep_tol; 0 = every line walked), silhouette pixels
 * re-cast at recast depth codes (render_opts.sweep_recast; 0 = off), far
 * ground walked on sw's prefiltered levels at tolerance lod
 * (render_opts.sweep_lod; 0 = level 0; sets ignore it), vsub rays a pixel
 * row on each line, their mean (render_opts.sweep_vsub; <= 1: one); adds
 * cells walked and sky samples to *steps and *miss. */
void render_sweep_run(render_ctx *rc, pool *p, const struct render_sweep *sw,
                      const struct render_sweep_set *set, const camera *c, double spacing,
                      int tol, int recast, double lod, int vsub, uint64_t *steps,
                      uint64_t *miss);

/* Clips the ray o + t d to the box [lo, hi] (lo NULL: 0, 0, 0) within
 * [*t0, *t1] (narrowed in place); returns 0 when it misses. Always
 * inlined, so a NULL lo folds to the constant (the per-ray clips of the
 * volume and media casters). */
static inline __attribute__((always_inline)) int render_clip_box(const float o[3], const float d[3],
                                                                 const float lo[3], const float hi[3],
                                                                 float *t0, float *t1)
{
    float a = *t0, b = *t1;
    for (int i = 0; i < 3; i++) {
        float l = lo ? lo[i] : 0.0f;
        if (d[i] == 0.0f) {
            if (o[i] < l || o[i] > hi[i])
                return 0;
            continue;
        }
        float inv = 1.0f / d[i];
        float ta = (l - o[i]) * inv, tb = (hi[i] - o[i]) * inv;
        if (ta > tb) {
            float tmp = ta;
            ta = tb;
            tb = tmp;
        }
        a = ta > a ? ta : a;
        b = tb < b ? tb : b;
    }
    *t0 = a;
    *t1 = b;
    return a <= b;
}


#endif
