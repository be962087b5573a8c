/* render_local — the frame state shared by the render front end (render.c)
 * and the scanline back end (render_cast.c). Not for other modules. */
#ifndef VF_RENDER_LOCAL_H
#define VF_RENDER_LOCAL_H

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
    rinst *vis;
    int nvis;
} rframe;

struct render_ctx {
    render_desc d;
    rframe f;
    rinst *vis;        /* max_instances */
    int *rowlist;      /* workers * max_instances */
    uint64_t *row_steps; /* max_h */
    uint64_t *row_miss;  /* max_h */
    int valid;         /* a frame has been set up */
};

/* Pool job: renders scanline `row` of rc->f (ctx is the render_ctx). */
void render_cast_row(void *ctx, uint32_t row, uint32_t worker);

/* Casts one ray (unit world direction d) against the visible instances in
 * list[0..n); returns the nearest opaque hit distance (INFINITY if none) and
 * the instance index and voxel-space point of the hit. */
float render_cast_opaque(const rframe *f, const int *list, int n, const float d[3], float t0,
                         float t1, int *hit_inst, float hit_p[3], uint64_t *steps);

#endif
