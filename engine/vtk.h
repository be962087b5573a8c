/* vtk — reader for VTK legacy UNSTRUCTURED_GRID files, from a memory buffer.
 *
 * Accepts file versions 1.0 .. 5.1, ASCII and BINARY (binary is big-endian,
 * as every legacy writer emits it), the pre-5.0 cell list (`CELLS n size`,
 * each cell `npts id...`) and the 5.x layout (`CELLS n+1 m`, then `OFFSETS`
 * and `CONNECTIVITY` arrays). Cells must be 3D convex cell types: tetrahedron
 * (10), voxel (11), hexahedron (12), wedge (13), pyramid (14). The scalar is
 * a SCALARS array of POINT_DATA (preferred) or CELL_DATA, or a 1-component
 * FIELD array; component 0 is used. Other attributes (VECTORS, NORMALS,
 * TENSORS, TEXTURE_COORDINATES, COLOR_SCALARS, LOOKUP_TABLE, FIELD, METADATA)
 * are skipped.
 *
 * Everything read is validated: counts against each other and against the
 * bytes left, indices against the point count, vertex counts against the
 * cell type, finite coordinates and scalars. Geometric checks (degenerate,
 * non-convex cells) are cva_check_cells's job. All output lives in the arena
 * given; on failure the arena may hold partial data (rewind it). */
#ifndef VF_VTK_H
#define VF_VTK_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"

enum {
    VTK_TETRA = 10,
    VTK_VOXEL = 11,
    VTK_HEXAHEDRON = 12,
    VTK_WEDGE = 13,
    VTK_PYRAMID = 14
};

/* Largest accepted point and cell counts and connectivity length. */
#define VTK_MAX_POINTS ((uint32_t)1 << 30)
#define VTK_MAX_CELLS ((uint32_t)1 << 30)

typedef struct vtk_grid {
    uint32_t npoints, ncells;
    double *pts;        /* 3 * npoints: x, y, z */
    uint32_t *offsets;  /* ncells + 1: cell c uses conn[offsets[c] .. offsets[c+1]) */
    uint32_t *conn;     /* point indices, VTK vertex order */
    uint8_t *types;     /* ncells VTK cell type codes */
    float *scalar;      /* npoints (or ncells when scalar_cells) values; NULL if none */
    int scalar_cells;   /* 1: the scalar is CELL_DATA */
    char scalar_name[64];
    double smin, smax;  /* scalar range (0, 0 without a scalar) */
    double bounds[6];   /* xmin, xmax, ymin, ymax, zmin, zmax over all points */
    int version_major, version_minor;
    int binary;
    int cell_type_count[15]; /* cells per type code (index = code) */
} vtk_grid;

/* Parses buf[0, len). want_scalar: the name of the array to use as the
 * scalar, or NULL for the first SCALARS of POINT_DATA, else of CELL_DATA,
 * else the first 1-component FIELD array of either. A named array that is
 * absent is VF_ERR_NOT_FOUND. Errors say where ("cell 17: ...", "POINTS:
 * ..."). Thread safe for distinct arenas; allocates only from a. */
vf_status vtk_read(const uint8_t *buf, size_t len, const char *want_scalar, arena *a,
                   vtk_grid *out, vf_err *e);

/* Number of vertices of a supported cell type; 0 for anything else. */
int vtk_cell_npts(int type);

/* Short name of a cell type ("tetra", "hexahedron", ...; "type N" unknown
 * types share a static "other"). */
const char *vtk_cell_name(int type);

#endif
