/* scene — the flat scene graph (volume instances with placement). The
 * plain-text scene file is scene_parse.h; volumes from SLC/TEX scene_load.h.
 *
 * An instance is a volume placed in the world: voxel-space point p (voxel
 * units, voxel (i,j,k) spans [i,i+1) x [j,j+1) x [k,k+1)) maps to
 *   world = translate + R * (scale * spacing * p)
 * with R = Rz * Ry * Rx (degrees about X, then Y, then Z, around the
 * volume's minimum corner). Each instance keeps its world bounding box and a
 * conservative empty-space pyramid for the renderer (scene_accel, built at
 * scene_add from the volume's top[]; see render_cast.c).
 *
 * Memory: everything comes from the arena given to scene_init.
 * Not thread safe while being modified; read-only during rendering. */
#ifndef VF_SCENE_H
#define VF_SCENE_H

#include <stdint.h>

#include "arena.h"
#include "volume.h"

typedef enum scene_kind { SCENE_TERRAIN = 0, SCENE_OBJECT, SCENE_MEDIA } scene_kind;

#define SCENE_NAME_MAX 64
#define SCENE_DEFAULT_SUN_AZ 315.0
#define SCENE_DEFAULT_SUN_EL 45.0
#define SCENE_DEFAULT_SIGMA 0.01f

/* A conservative bound on where trilinear (or nearest) density can be
 * non-zero, on the dual grid (cell u covers voxel x in [u - 0.5, u + 0.5)):
 * level 0 is (nx+1) x (ny+1), each the max top[] of the 2x2 columns it
 * touches; level l is the max of 2x2 cells of level l-1. */
#define SCENE_ACCEL_LEVELS 18 /* enough for nx + 1 = VOLUME_MAX_SIDE + 1 */

typedef struct scene_accel {
    int levels;
    int w[SCENE_ACCEL_LEVELS], h[SCENE_ACCEL_LEVELS];
    uint16_t *m[SCENE_ACCEL_LEVELS];
    /* Optional (scene_inst_desc.surface_accel), same grid: the max over the
     * cell's columns of 1 + the highest k with density >= 128, so density
     * above 127.5 is impossible from there up (NULL when not built). For
     * splatted terrain it sits near the iso surface while m[] sits on top
     * of the thin fuzz above it. */
    uint16_t *s[SCENE_ACCEL_LEVELS];
} scene_accel;

/* What a caller fills to add an instance (zero = default where noted). */
typedef struct scene_inst_desc {
    const char *name;       /* copied (truncated to SCENE_NAME_MAX - 1); may be NULL */
    scene_kind kind;
    const volume *vol;      /* required; must outlive the scene */
    const double *translate; /* world min corner; NULL = vol->origin */
    double rotate[3];       /* degrees */
    double scale[3];        /* 0 = 1 */
    float albedo[3];        /* media; all 0 = 1,1,1 */
    float sigma;            /* media; extinction per metre at density 255; 0 = default */
    int surface_accel;      /* accel.s, the surface pyramid (about 2.7 more bytes per
                               column; renderers with a threshold >= 127.5 then skip the
                               low-density fuzz of splatted terrain): 0 = built for dense
                               volumes only, 1 = always, -1 = never */
} scene_inst_desc;

typedef struct scene_inst {
    char name[SCENE_NAME_MAX];
    scene_kind kind;
    const volume *vol;
    double translate[3];
    double to_world[9]; /* row-major 3x3: voxel units -> world metres */
    double to_local[9]; /* its inverse */
    double lo[3], hi[3]; /* world bounding box of the volume */
    float albedo[3];
    float sigma;
    scene_accel accel;
} scene_inst;

/* Analytic height fog: extinction density * exp(-(z - base) / scale) per
 * metre at height z, towards colour rgb (all 0 = the sky's horizon
 * colour). density 0 = off. */
typedef struct scene_hfog {
    double density, scale, base;
    float rgb[3];
} scene_hfog;

typedef struct scene {
    arena *a;
    scene_inst *inst;
    int count, cap;
    double sun_az, sun_el; /* degrees: azimuth clockwise from north, elevation */
    double sun_dir[3];     /* unit vector towards the sun */
    double fog;            /* aerial perspective extinction per metre (0 = none) */
    scene_hfog hfog;       /* height fog (density 0 = none) */
} scene;

/* Starts an empty scene with room for cap instances, sun at the default,
 * no fog. Allocates the instance table from a; later scene_add calls also
 * allocate from a. */
vf_status scene_init(scene *s, arena *a, int cap, vf_err *e);

/* Adds an instance; builds its bounds and empty-space pyramid (allocates
 * from the scene's arena). VF_ERR_NOMEM when full or out of memory,
 * VF_ERR_INVALID for a missing volume or a non-finite / non-positive value. */
vf_status scene_add(scene *s, const scene_inst_desc *d, vf_err *e);

/* An instance's frame: to_world = R * diag(sc) with R = Rz Ry Rx of
 * rotate_deg (degrees), and its inverse to_local = diag(1/sc) R^T (both
 * row-major 3x3). Shared by scene instances and media instances. */
void scene_frame(const double rotate_deg[3], const double sc[3], double to_world[9],
                 double to_local[9]);

/* Places in (its vol set) at translate (world min corner) with rotate
 * (degrees) and scale sc: its frame (scene_frame), its world box lo/hi,
 * albedo (all 0 = 1, 1, 1) and sigma (0 = SCENE_DEFAULT_SIGMA). What
 * scene_add does for every instance and media placement for a copy. */
void scene_inst_place(scene_inst *in, const double translate[3], const double rotate[3],
                      const double sc[3], const float albedo[3], float sigma);

/* in->lo, in->hi: the world box of in's volume under its to_world and
 * translate (after a move). */
void scene_inst_box(scene_inst *in);

/* Rebuilds instance idx's pyramid after its volume's voxels changed (a
 * streamed tile refilled in place); the volume must keep its nx, ny.
 * Allocates nothing. */
vf_status scene_refresh(scene *s, int idx, vf_err *e);

/* Sets the sun from azimuth / elevation in degrees. */
void scene_set_sun(scene *s, double az_deg, double el_deg);

/* Union of the instances' world boxes; 0 when the scene is empty. */
int scene_bounds(const scene *s, double lo[3], double hi[3]);

/* Transforms a world point to instance voxel space (double, exact). */
void scene_to_local(const scene_inst *in, const double world[3], double out[3]);

#endif
