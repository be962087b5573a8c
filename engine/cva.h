/* cva — coherent voxelization of unstructured grids (the report's 2.2.3).
 *
 * Every cell of a vtk_grid is decomposed into tetrahedra (a tetrahedron is
 * itself; any other cell is a fan from its centroid to its boundary, each
 * quad face split along the diagonal through its lowest point index, so two
 * cells sharing a face split it the same way). Per tetrahedron, its faces
 * are scan-converted into two small depth buffers over its footprint on the
 * XY grid of voxel columns: front faces (outward normal pointing to -Z) into
 * the front buffer, back faces into the back buffer; the voxels between the
 * two buffers are filled, the scalar interpolated linearly (barycentric).
 *
 * Membership and the tie rule: voxel (i, j, k) with centre c belongs to a
 * cell when c is inside it; when c lies exactly on a face, edge or vertex,
 * it belongs to the cell that contains c + (e1, e1^2, e0) for infinitesimal
 * e0 >> e1 > 0 (a nudge up in Z first, then +X, then +Y). Every face, edge
 * and plane is evaluated from its vertices in one canonical order (sorted
 * point index), so the two cells sharing it compute bit-identical values and
 * every voxel inside the mesh is claimed exactly once.
 *
 * Parallelism: cells are split into jobs of consecutive cells on the pool;
 * cells do not overlap, so workers write disjoint voxels without locks; the
 * depth buffers are per-worker scratch from the arena. Output and statistics
 * do not depend on the thread count (statistics are summed per job, in job
 * order). Allocates only from the arena given; nothing per cell. */
#ifndef VF_CVA_H
#define VF_CVA_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "pool.h"
#include "volume.h"
#include "vtk.h"

/* Largest accepted side of the output grid. */
#define CVA_MAX_SIDE 16384

typedef struct cva_desc {
    int dims[3];            /* output voxels along X, Y, Z; each in [1, CVA_MAX_SIDE] */
    int have_bounds;        /* 0: the points' bounding box */
    double bounds[6];       /* xmin, xmax, ymin, ymax, zmin, zmax (max > min) */
    int have_range;         /* 0: the grid's scalar range */
    double range[2];        /* scalar values mapped to SLC codes 1 and 255 */
    uint32_t cells_per_job; /* 0: 256 */
} cva_desc;

/* Output arrays (either may be NULL) and statistics. Both arrays hold
 * nx*ny*nz entries, x fastest, then y, z slowest (index i + nx*(j + ny*k)).
 * cva_voxelize fills every entry: slc 0 outside every cell, 1..255 inside
 * (the scalar mapped linearly from range[0]..range[1]); value NaN outside,
 * the interpolated scalar inside (1 without a scalar). */
typedef struct cva_out {
    uint8_t *slc;
    float *value;
    /* results */
    uint64_t writes;      /* voxels written by cells (= inside voxels when no tie fails) */
    uint64_t tets;        /* tetrahedra scan-converted */
    double vmin, vmax;    /* interpolated scalar over written voxels */
    double vsum;
    double range[2];      /* the range used for the SLC codes */
    double origin[3];     /* centre of voxel (0, 0, 0) */
    double spacing[3];    /* (max - min) / dims */
} cva_out;

/* Checks every cell's geometry: degenerate (zero volume, or a fan tetrahedron
 * of a cell that is flat or inverted) and non-convex cells (a vertex more than
 * 1e-3 of the cell size outside one of its face planes) are refused with the
 * lowest bad cell's number and the reason. Read-only; thread safe. */
vf_status cva_check_cells(const vtk_grid *g, vf_err *e);

/* Bytes of arena scratch cva_voxelize needs for this grid, description and
 * pool width (so a caller can budget); 0 if the description is invalid. */
size_t cva_scratch_bytes(const vtk_grid *g, const cva_desc *d, uint32_t workers);

/* Voxelizes g (already checked by cva_check_cells) into out's arrays. The
 * pool may be NULL (inline). Scratch comes from a and is released (rewound)
 * before return. VF_ERR_NOMEM when the scratch does not fit: nothing is
 * written then. Call from the pool's owner thread. */
vf_status cva_voxelize(const vtk_grid *g, const cva_desc *d, pool *p, arena *a, cva_out *out,
                       vf_err *e);

/* Transfer function from SLC codes (scalar mapped to 1..255) to media: codes
 * whose scalar is below lo are empty; density rises as
 * ((s - lo) / (hi - lo))^gamma to 255 at hi; colour blends from rgb_lo to
 * rgb_hi over the same ramp. */
typedef struct cva_tf {
    double lo, hi; /* in scalar units; lo == hi == 0: the SLC range */
    double gamma;  /* 0: 1 */
    uint8_t rgb_lo[3], rgb_hi[3];
} cva_tf;

/* lut[code] for code 0..255 as a packed RGBA voxel (alpha = density);
 * lut[0] is empty. range is cva_out.range (the SLC mapping). */
void cva_tf_lut(const cva_tf *tf, const double range[2], uint32_t lut[256]);

/* Maps n SLC codes through lut into density bytes (and rgb triples when rgb
 * is not NULL). */
void cva_apply_lut(const uint8_t *slc, size_t n, const uint32_t lut[256], uint8_t *density,
                   uint8_t *rgb);

/* Fills a dense volume (created with the same nx, ny, nz) with lut[slc] in
 * the renderer's column-contiguous layout and builds its pyramid: a media
 * volume for the scene. */
void cva_fill_volume(const uint8_t *slc, const uint32_t lut[256], volume *v);

#endif
