/* cva — coherent voxelization of unstructured grids.
 *
 * Pipeline per job (a run of consecutive cells, on one worker):
 *   cell -> tetrahedra (cell_tets) -> per tetrahedron: clear the two depth
 *   buffers over its column footprint, scan-convert its four faces (front
 *   faces to F, back faces to B, vertical faces skipped), then fill every
 *   column that got both: voxels k with F <= zc[k] < B.
 *
 * Exactness: voxel centres are tabulated once (xc, yc, zc), so every
 * comparison uses the same doubles. A face's plane and a projected edge's
 * edge function are evaluated from the vertices sorted by point id (the
 * centroid of cell c has id npoints + c), so the two tetrahedra sharing a face
 * or edge get bit-identical results with opposite roles. The half-open [F, B)
 * interval and the edge tie rule (a zero edge function counts as the sign it
 * takes after nudging the column centre by (+e, +e^2)) realise the nudge
 * described in cva.h, so shared faces, edges and vertices are claimed once.
 *
 * Memory: the caller owns the output arrays; the tabulated centres, the
 * per-worker depth buffers (2 x the largest cell footprint, doubles) and the
 * per-job statistics are pushed on the arena and rewound before returning. */
#include "cva.h"

#include "vmath.h"

#include <math.h>
#include <string.h>

typedef struct tet {
    uint64_t id[4];
    double p[4][3];
    double s[4];
} tet;

typedef struct jstat {
    uint64_t writes, tets;
    double sum, mn, mx;
} jstat;

typedef struct cctx {
    const vtk_grid *g;
    int nx, ny, nz;
    const double *xc, *yc, *zc;
    double org[3], step[3];
    double lo, scale; /* slc code = 1 + round((v - lo) * scale) */
    int flat;         /* range empty: every inside voxel is 255 */
    uint8_t *slc;
    float *val;
    double *buf; /* pool width x 2 x foot */
    int *rows;   /* pool width x 2 x ny: row spans */
    size_t foot; /* floats per depth buffer */
    uint32_t cpj;
    jstat *js;
} cctx;

/* VTK face lists (outward order does not matter: front/back is decided per
 * tetrahedron from the opposite vertex). -1 ends a triangle's list. */
static const int8_t hex_faces[6][4] = {{0, 4, 7, 3}, {1, 2, 6, 5}, {0, 1, 5, 4},
                                       {3, 7, 6, 2}, {0, 3, 2, 1}, {4, 5, 6, 7}};
static const int8_t wedge_faces[5][4] = {
    {0, 1, 2, -1}, {3, 5, 4, -1}, {0, 3, 4, 1}, {1, 4, 5, 2}, {2, 5, 3, 0}};
static const int8_t pyr_faces[5][4] = {
    {0, 3, 2, 1}, {0, 1, 4, -1}, {1, 2, 4, -1}, {2, 3, 4, -1}, {3, 0, 4, -1}};
/* VTK_VOXEL points are in x-y-z binary order; as a hexahedron: */
static const int8_t voxel_to_hex[8] = {0, 1, 3, 2, 4, 5, 7, 6};

static void sub3(const double *a, const double *b, double *o)
{
    o[0] = a[0] - b[0];
    o[1] = a[1] - b[1];
    o[2] = a[2] - b[2];
}
static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* 6 x signed volume of (a, b, c, d). */
static double orient(const double *a, const double *b, const double *c, const double *d)
{
    double u[3], v[3], w[3], x[3];
    sub3(b, a, u);
    sub3(c, a, v);
    sub3(d, a, w);
    cross3(v, w, x);
    return dot3(u, x);
}

/* Vertices of cell c in hexahedron order for voxels, VTK order otherwise. */
static int cell_verts(const vtk_grid *g, uint32_t c, uint32_t v[8])
{
    int type = g->types[c];
    int n = vtk_cell_npts(type);
    const uint32_t *cv = g->conn + g->offsets[c];
    for (int i = 0; i < n; i++)
        v[i] = type == VTK_VOXEL ? cv[voxel_to_hex[i]] : cv[i];
    return n;
}

/* Boundary triangles of a non-tetrahedral cell as local vertex numbers; each
 * quad is split along the diagonal through its lowest point id. */
static int cell_tris(const vtk_grid *g, uint32_t c, const uint32_t v[8], int tri[12][3])
{
    int type = g->types[c];
    const int8_t(*f)[4];
    int nf;
    if (type == VTK_WEDGE) {
        f = wedge_faces;
        nf = 5;
    } else if (type == VTK_PYRAMID) {
        f = pyr_faces;
        nf = 5;
    } else {
        f = hex_faces;
        nf = 6;
    }
    int nt = 0;
    for (int k = 0; k < nf; k++) {
        if (f[k][3] < 0) {
            tri[nt][0] = f[k][0];
            tri[nt][1] = f[k][1];
            tri[nt][2] = f[k][2];
            nt++;
            continue;
        }
        int m = 0;
        for (int q = 1; q < 4; q++)
            if (v[f[k][q]] < v[f[k][m]])
                m = q;
        int a = f[k][m], b = f[k][(m + 1) & 3], cc = f[k][(m + 2) & 3], d = f[k][(m + 3) & 3];
        tri[nt][0] = a;
        tri[nt][1] = b;
        tri[nt][2] = cc;
        nt++;
        tri[nt][0] = a;
        tri[nt][1] = cc;
        tri[nt][2] = d;
        nt++;
    }
    return nt;
}

static double vert_scalar(const vtk_grid *g, uint32_t c, uint32_t pid)
{
    if (!g->scalar)
        return 1.0;
    return g->scalar_cells ? g->scalar[c] : g->scalar[pid];
}

/* Tetrahedra of cell c (up to 12). */
static int cell_tets(const vtk_grid *g, uint32_t c, tet *t)
{
    uint32_t v[8];
    int n = cell_verts(g, c, v);
    if (g->types[c] == VTK_TETRA) {
        for (int i = 0; i < 4; i++) {
            t[0].id[i] = v[i];
            memcpy(t[0].p[i], g->pts + 3 * (size_t)v[i], sizeof t[0].p[i]);
            t[0].s[i] = vert_scalar(g, c, v[i]);
        }
        return 1;
    }
    double cen[3] = {0, 0, 0}, cs = 0;
    for (int i = 0; i < n; i++) {
        const double *p = g->pts + 3 * (size_t)v[i];
        cen[0] += p[0];
        cen[1] += p[1];
        cen[2] += p[2];
        cs += vert_scalar(g, c, v[i]);
    }
    for (int k = 0; k < 3; k++)
        cen[k] /= n;
    cs /= n;
    int tri[12][3];
    int nt = cell_tris(g, c, v, tri);
    for (int k = 0; k < nt; k++) {
        for (int i = 0; i < 3; i++) {
            uint32_t pid = v[tri[k][i]];
            t[k].id[i] = pid;
            memcpy(t[k].p[i], g->pts + 3 * (size_t)pid, sizeof t[k].p[i]);
            t[k].s[i] = vert_scalar(g, c, pid);
        }
        t[k].id[3] = (uint64_t)g->npoints + c;
        memcpy(t[k].p[3], cen, sizeof cen);
        t[k].s[3] = cs;
    }
    return nt;
}

static double cell_size(const vtk_grid *g, const uint32_t *v, int n)
{
    double L = 0;
    for (int i = 0; i < n; i++)
        for (int j = i + 1; j < n; j++) {
            double d[3];
            sub3(g->pts + 3 * (size_t)v[i], g->pts + 3 * (size_t)v[j], d);
            double l = sqrt(dot3(d, d));
            if (l > L)
                L = l;
        }
    return L;
}

#define CVA_DEGENERATE 1e-12 /* |6V| <= this x size^3 is flat */
#define CVA_CONVEX_TOL 1e-3  /* allowed bulge outside a face plane, x size */

vf_status cva_check_cells(const vtk_grid *g, vf_err *e)
{
    for (uint32_t c = 0; c < g->ncells; c++) {
        uint32_t v[8];
        int n = cell_verts(g, c, v);
        const char *name = vtk_cell_name(g->types[c]);
        double L = cell_size(g, v, n);
        double flat = CVA_DEGENERATE * L * L * L;
        if (!(L > 0))
            return err_set(e, VF_ERR_FORMAT, "cell %u: degenerate %s (all points coincide)", c,
                           name);
        if (g->types[c] == VTK_TETRA) {
            double o = orient(g->pts + 3 * (size_t)v[0], g->pts + 3 * (size_t)v[1],
                              g->pts + 3 * (size_t)v[2], g->pts + 3 * (size_t)v[3]);
            if (!(fabs(o) > flat))
                return err_set(e, VF_ERR_FORMAT,
                               "cell %u: degenerate tetra (volume %.3g, size %.3g)", c, o / 6,
                               L);
            continue;
        }
        tet t[12];
        int nt = cell_tets(g, c, t);
        int sign = 0;
        for (int k = 0; k < nt; k++) {
            double o = orient(t[k].p[0], t[k].p[1], t[k].p[2], t[k].p[3]);
            int s = o > flat ? 1 : o < -flat ? -1 : 0;
            if (s == 0 || (sign && s != sign))
                return err_set(e, VF_ERR_FORMAT,
                               "cell %u: degenerate %s (face triangle %d is flat or inverted "
                               "seen from the centroid)",
                               c, name, k);
            sign = s;
        }
        /* convexity: no vertex beyond any boundary triangle's plane */
        for (int k = 0; k < nt; k++) {
            double u[3], w[3], nn[3];
            sub3(t[k].p[1], t[k].p[0], u);
            sub3(t[k].p[2], t[k].p[0], w);
            cross3(u, w, nn);
            double len = sqrt(dot3(nn, nn));
            double d[3];
            sub3(t[k].p[3], t[k].p[0], d);
            double inward = dot3(nn, d) > 0 ? 1 : -1;
            for (int i = 0; i < n; i++) {
                sub3(g->pts + 3 * (size_t)v[i], t[k].p[0], d);
                double out = -inward * dot3(nn, d) / len;
                if (out > CVA_CONVEX_TOL * L)
                    return err_set(e, VF_ERR_FORMAT,
                                   "cell %u: non-convex %s (point %u lies %.3g outside face "
                                   "triangle %d)",
                                   c, name, v[i], out, k);
            }
        }
    }
    return VF_OK;
}

/* First index in [0, n] whose centre is >= v (or > v when strict). */
static int first_at(const double *cc, int n, double org, double step, double v, int strict)
{
    double f = (v - org) / step;
    int i;
    if (!(f > -1.0))
        i = 0;
    else if (!(f < (double)n))
        i = n;
    else
        i = (int)f;
    while (i > 0 && (strict ? cc[i - 1] > v : cc[i - 1] >= v))
        i--;
    while (i < n && (strict ? cc[i] <= v : cc[i] < v))
        i++;
    return i;
}

static int desc_ok(const cva_desc *d)
{
    for (int k = 0; k < 3; k++)
        if (d->dims[k] < 1 || d->dims[k] > CVA_MAX_SIDE)
            return 0;
    if (d->have_bounds)
        for (int k = 0; k < 3; k++)
            if (!(isfinite(d->bounds[2 * k]) && isfinite(d->bounds[2 * k + 1]) &&
                  d->bounds[2 * k + 1] > d->bounds[2 * k]))
                return 0;
    return 1;
}

static void grid_frame(const vtk_grid *g, const cva_desc *d, double org[3], double step[3])
{
    for (int k = 0; k < 3; k++) {
        double lo = d->have_bounds ? d->bounds[2 * k] : g->bounds[2 * k];
        double hi = d->have_bounds ? d->bounds[2 * k + 1] : g->bounds[2 * k + 1];
        step[k] = (hi - lo) / d->dims[k];
        org[k] = lo; /* centre i is lo + (i + 0.5) * step */
    }
}

/* The xy bounding box of cell c: b = {xmin, xmax, ymin, ymax}. */
static void cell_xy_box(const vtk_grid *g, uint32_t c, double b[4])
{
    const uint32_t *v = g->conn + g->offsets[c];
    int n = vtk_cell_npts(g->types[c]);
    b[0] = INFINITY;
    b[1] = -INFINITY;
    b[2] = INFINITY;
    b[3] = -INFINITY;
    for (int i = 0; i < n; i++) {
        const double *p = g->pts + 3 * (size_t)v[i];
        b[0] = fmin(b[0], p[0]);
        b[1] = fmax(b[1], p[0]);
        b[2] = fmin(b[2], p[1]);
        b[3] = fmax(b[3], p[1]);
    }
}

/* Largest column footprint (columns) of any cell: sizes the depth buffers. */
static size_t max_footprint(const vtk_grid *g, const cva_desc *d, const double *xc,
                            const double *yc, const double org[3], const double step[3])
{
    size_t best = 1;
    for (uint32_t c = 0; c < g->ncells; c++) {
        double b[4];
        cell_xy_box(g, c, b);
        int i0 = first_at(xc, d->dims[0], org[0] + 0.5 * step[0], step[0], b[0], 0);
        int i1 = first_at(xc, d->dims[0], org[0] + 0.5 * step[0], step[0], b[1], 1);
        int j0 = first_at(yc, d->dims[1], org[1] + 0.5 * step[1], step[1], b[2], 0);
        int j1 = first_at(yc, d->dims[1], org[1] + 0.5 * step[1], step[1], b[3], 1);
        if (i1 > i0 && j1 > j0) {
            size_t f = (size_t)(i1 - i0) * (size_t)(j1 - j0);
            if (f > best)
                best = f;
        }
    }
    return best;
}

size_t cva_scratch_bytes(const vtk_grid *g, const cva_desc *d, uint32_t workers)
{
    if (!desc_ok(d) || workers < 1)
        return 0;
    double org[3], step[3];
    grid_frame(g, d, org, step);
    /* the footprint needs the centres; a conservative bound avoids them */
    size_t foot = 1;
    for (uint32_t c = 0; c < g->ncells; c++) {
        double b[4];
        cell_xy_box(g, c, b);
        double wx = fmin((b[1] - b[0]) / step[0] + 2, d->dims[0]);
        double wy = fmin((b[3] - b[2]) / step[1] + 2, d->dims[1]);
        size_t f = (size_t)wx * (size_t)wy;
        if (f > foot)
            foot = f;
    }
    uint32_t cpj = d->cells_per_job ? d->cells_per_job : 256;
    size_t jobs = g->ncells / cpj + 1;
    return (size_t)(d->dims[0] + d->dims[1] + d->dims[2]) * sizeof(double) +
           (size_t)workers * 2 * foot * sizeof(double) +
           (size_t)workers * 2 * (size_t)d->dims[1] * sizeof(int) + jobs * sizeof(jstat) + 6 * 64;
}

/* One projected edge u->v (u < v by id) of a face. */
typedef struct edge {
    double ux, uy, dx, dy;
    double tie; /* sign the edge function takes at a nudged centre on the edge */
    double sig; /* side of the triangle's third vertex */
} edge;

static double edge_eval(const edge *e, double x, double y)
{
    double v = e->dx * (y - e->uy) - e->dy * (x - e->ux);
    return v != 0 ? v : e->tie;
}

static void edge_make(edge *e, const double *u, const double *v, const double *w)
{
    e->ux = u[0];
    e->uy = u[1];
    e->dx = v[0] - u[0];
    e->dy = v[1] - u[1];
    /* E(p + (e, e^2)) = E(p) + dx e^2 - dy e */
    e->tie = e->dy != 0 ? -e->dy : e->dx;
    double s = e->dx * (w[1] - e->uy) - e->dy * (w[0] - e->ux);
    e->sig = s > 0 ? 1 : s < 0 ? -1 : 0;
}

/* Per-worker scratch of one tetrahedron: the two depth buffers over its
 * footprint (w columns per row) and, per row, the span [lo, hi) of columns
 * initialised so far (only spans are cleared, so cost follows the covered
 * area, not the bounding box). */
typedef struct tbuf {
    double *F, *B;
    int *lo, *hi;
    int i0, i1, j0, j1, w;
} tbuf;

/* Makes columns [a, b) of row j valid in F and B (NaN = not covered). */
static void span_cover(tbuf *tb, int j, int a, int b)
{
    int r = j - tb->j0;
    double *F = tb->F + (size_t)r * (size_t)tb->w - tb->i0;
    double *B = tb->B + (size_t)r * (size_t)tb->w - tb->i0;
    if (tb->lo[r] >= tb->hi[r]) {
        for (int i = a; i < b; i++)
            F[i] = B[i] = NAN;
        tb->lo[r] = a;
        tb->hi[r] = b;
        return;
    }
    for (int i = a; i < tb->lo[r]; i++)
        F[i] = B[i] = NAN;
    for (int i = tb->hi[r]; i < b; i++)
        F[i] = B[i] = NAN;
    if (a < tb->lo[r])
        tb->lo[r] = a;
    if (b > tb->hi[r])
        tb->hi[r] = b;
}

/* Scan-converts the face of t opposite vertex `opp` into F (front) or B. */
static void raster_face(const cctx *x, const tet *t, int opp, tbuf *tb)
{
    int q[3], n = 0;
    for (int k = 0; k < 4; k++)
        if (k != opp)
            q[n++] = k;
    /* canonical order: ascending id */
    for (int a = 0; a < 2; a++)
        for (int b = a + 1; b < 3; b++)
            if (t->id[q[b]] < t->id[q[a]]) {
                int tmp = q[a];
                q[a] = q[b];
                q[b] = tmp;
            }
    const double *A = t->p[q[0]], *Bp = t->p[q[1]], *C = t->p[q[2]];
    double u[3], w[3], nn[3], d[3];
    sub3(Bp, A, u);
    sub3(C, A, w);
    cross3(u, w, nn);
    if (nn[2] == 0)
        return; /* vertical: covers no column */
    sub3(t->p[opp], A, d);
    double side = dot3(nn, d);
    if (side == 0)
        return;
    int front = (side > 0) == (nn[2] > 0);
    edge e[3];
    edge_make(&e[0], A, Bp, C);
    edge_make(&e[1], Bp, C, A);
    edge_make(&e[2], A, C, Bp);
    if (e[0].sig == 0 || e[1].sig == 0 || e[2].sig == 0)
        return;
    double by0 = fmin(A[1], fmin(Bp[1], C[1])), by1 = fmax(A[1], fmax(Bp[1], C[1]));
    const double yorg = x->org[1] + 0.5 * x->step[1], xorg = x->org[0] + 0.5 * x->step[0];
    int fj0 = first_at(x->yc, x->ny, yorg, x->step[1], by0, 0);
    int fj1 = first_at(x->yc, x->ny, yorg, x->step[1], by1, 1);
    if (fj0 < tb->j0)
        fj0 = tb->j0;
    if (fj1 > tb->j1)
        fj1 = tb->j1;
    double gx = -nn[0] / nn[2], gy = -nn[1] / nn[2];
    const double *V[3] = {A, Bp, C};
    for (int j = fj0; j < fj1; j++) {
        double yy = x->yc[j];
        /* the row's x extent from the edge crossings (approximate: the exact
         * edge test below decides; one column of margin absorbs rounding) */
        double xl = INFINITY, xr = -INFINITY;
        for (int k = 0; k < 3; k++) {
            const double *P0 = V[k], *P1 = V[(k + 1) % 3];
            double ylo = fmin(P0[1], P1[1]), yhi = fmax(P0[1], P1[1]);
            if (yy < ylo || yy > yhi)
                continue;
            double xx;
            if (P1[1] == P0[1]) {
                xl = fmin(xl, fmin(P0[0], P1[0]));
                xr = fmax(xr, fmax(P0[0], P1[0]));
                continue;
            }
            xx = P0[0] + (yy - P0[1]) * (P1[0] - P0[0]) / (P1[1] - P0[1]);
            xl = fmin(xl, xx);
            xr = fmax(xr, xx);
        }
        if (!(xl <= xr))
            continue;
        int ia = first_at(x->xc, x->nx, xorg, x->step[0], xl, 0) - 1;
        int ib = first_at(x->xc, x->nx, xorg, x->step[0], xr, 1) + 1;
        if (ia < tb->i0)
            ia = tb->i0;
        if (ib > tb->i1)
            ib = tb->i1;
        if (ia >= ib)
            continue;
        span_cover(tb, j, ia, ib);
        double *row = (front ? tb->F : tb->B) + (size_t)(j - tb->j0) * (size_t)tb->w - tb->i0;
        for (int i = ia; i < ib; i++) {
            double xx = x->xc[i];
            if (e[0].sig * edge_eval(&e[0], xx, yy) > 0 && e[1].sig * edge_eval(&e[1], xx, yy) > 0 &&
                e[2].sig * edge_eval(&e[2], xx, yy) > 0)
                row[i] = A[2] + gx * (xx - A[0]) + gy * (yy - A[1]);
        }
    }
}

static void voxelize_tet(const cctx *x, const tet *t, tbuf *tb, jstat *st)
{
    double b[4] = {INFINITY, -INFINITY, INFINITY, -INFINITY};
    for (int k = 0; k < 4; k++) {
        b[0] = fmin(b[0], t->p[k][0]);
        b[1] = fmax(b[1], t->p[k][0]);
        b[2] = fmin(b[2], t->p[k][1]);
        b[3] = fmax(b[3], t->p[k][1]);
    }
    int i0 = first_at(x->xc, x->nx, x->org[0] + 0.5 * x->step[0], x->step[0], b[0], 0);
    int i1 = first_at(x->xc, x->nx, x->org[0] + 0.5 * x->step[0], x->step[0], b[1], 1);
    int j0 = first_at(x->yc, x->ny, x->org[1] + 0.5 * x->step[1], x->step[1], b[2], 0);
    int j1 = first_at(x->yc, x->ny, x->org[1] + 0.5 * x->step[1], x->step[1], b[3], 1);
    st->tets++;
    if (i1 <= i0 || j1 <= j0)
        return;
    tb->i0 = i0;
    tb->i1 = i1;
    tb->j0 = j0;
    tb->j1 = j1;
    tb->w = i1 - i0;
    for (int r = 0; r < j1 - j0; r++)
        tb->lo[r] = tb->hi[r] = 0;
    for (int f = 0; f < 4; f++)
        raster_face(x, t, f, tb);

    /* the linear scalar: s(p) = s0 + g . (p - p0), clamped to the vertex range */
    double r1[3], r2[3], r3[3], c23[3], c31[3], c12[3];
    sub3(t->p[1], t->p[0], r1);
    sub3(t->p[2], t->p[0], r2);
    sub3(t->p[3], t->p[0], r3);
    cross3(r2, r3, c23);
    cross3(r3, r1, c31);
    cross3(r1, r2, c12);
    double det = dot3(r1, c23);
    double ds1 = t->s[1] - t->s[0], ds2 = t->s[2] - t->s[0], ds3 = t->s[3] - t->s[0];
    double gr[3];
    for (int k = 0; k < 3; k++)
        gr[k] = det != 0 ? (ds1 * c23[k] + ds2 * c31[k] + ds3 * c12[k]) / det : 0;
    double smin = fmin(fmin(t->s[0], t->s[1]), fmin(t->s[2], t->s[3]));
    double smax = fmax(fmax(t->s[0], t->s[1]), fmax(t->s[2], t->s[3]));

    const double zorg = x->org[2] + 0.5 * x->step[2];
    size_t plane = (size_t)x->nx * (size_t)x->ny;
    for (int j = j0; j < j1; j++) {
        int r = j - j0;
        const double *F = tb->F + (size_t)r * (size_t)tb->w - i0;
        const double *B = tb->B + (size_t)r * (size_t)tb->w - i0;
        for (int i = tb->lo[r]; i < tb->hi[r]; i++) {
            double zf = F[i], zb = B[i];
            if (!(zf < zb))
                continue; /* NaN (not covered by both) or empty */
            int k0 = first_at(x->zc, x->nz, zorg, x->step[2], zf, 0);
            int k1 = first_at(x->zc, x->nz, zorg, x->step[2], zb, 0);
            if (k1 <= k0)
                continue;
            double base = t->s[0] + gr[0] * (x->xc[i] - t->p[0][0]) +
                          gr[1] * (x->yc[j] - t->p[0][1]) - gr[2] * t->p[0][2];
            size_t col = (size_t)j * (size_t)x->nx + (size_t)i;
            for (int k = k0; k < k1; k++) {
                double v = base + gr[2] * x->zc[k];
                if (v < smin)
                    v = smin;
                if (v > smax)
                    v = smax;
                size_t idx = col + (size_t)k * plane;
                if (x->slc) {
                    int code = 255;
                    if (!x->flat) {
                        double q = (v - x->lo) * x->scale;
                        code = q <= 0 ? 1 : q >= 254 ? 255 : 1 + (int)(q + 0.5);
                    }
                    x->slc[idx] = (uint8_t)code;
                }
                if (x->val)
                    x->val[idx] = (float)v;
                st->sum += v;
                if (v < st->mn)
                    st->mn = v;
                if (v > st->mx)
                    st->mx = v;
            }
            st->writes += (uint64_t)(k1 - k0);
        }
    }
}

static void cva_job(void *vctx, uint32_t job, uint32_t worker)
{
    const cctx *x = vctx;
    tbuf tb;
    tb.F = x->buf + (size_t)worker * 2 * x->foot;
    tb.B = tb.F + x->foot;
    tb.lo = x->rows + (size_t)worker * 2 * (size_t)x->ny;
    tb.hi = tb.lo + x->ny;
    jstat *st = &x->js[job];
    st->writes = st->tets = 0;
    st->sum = 0;
    st->mn = INFINITY;
    st->mx = -INFINITY;
    uint64_t c0 = (uint64_t)job * x->cpj;
    uint64_t c1 = c0 + x->cpj;
    if (c1 > x->g->ncells)
        c1 = x->g->ncells;
    tet t[12];
    for (uint64_t c = c0; c < c1; c++) {
        int nt = cell_tets(x->g, (uint32_t)c, t);
        for (int k = 0; k < nt; k++)
            voxelize_tet(x, &t[k], &tb, st);
    }
}

vf_status cva_voxelize(const vtk_grid *g, const cva_desc *d, pool *p, arena *a, cva_out *out,
                       vf_err *e)
{
    if (!desc_ok(d))
        return err_set(e, VF_ERR_INVALID, "voxel grid: dims must be 1..%d and bounds max > min",
                       CVA_MAX_SIDE);
    if (!d->have_bounds && g->npoints == 0)
        return err_set(e, VF_ERR_INVALID, "voxel grid: the grid has no points to bound it");
    cctx x;
    memset(&x, 0, sizeof x);
    x.g = g;
    x.nx = d->dims[0];
    x.ny = d->dims[1];
    x.nz = d->dims[2];
    grid_frame(g, d, x.org, x.step);
    for (int k = 0; k < 3; k++)
        if (!(x.step[k] > 0))
            return err_set(e, VF_ERR_INVALID,
                           "voxel grid: the bounds are flat along %c (give --bounds)", 'x' + k);
    uint32_t width = p ? pool_width(p) : 1;
    x.cpj = d->cells_per_job ? d->cells_per_job : 256;
    uint32_t jobs = (uint32_t)((g->ncells + (uint64_t)x.cpj - 1) / x.cpj);

    arena_mark m = arena_get_mark(a);
    double *xc = arena_push_array(a, (size_t)x.nx, sizeof(double), 8);
    double *yc = arena_push_array(a, (size_t)x.ny, sizeof(double), 8);
    double *zc = arena_push_array(a, (size_t)x.nz, sizeof(double), 8);
    x.js = arena_push_array(a, jobs ? jobs : 1, sizeof(jstat), 64);
    if (!xc || !yc || !zc || !x.js) {
        vf_status s = err_set(e, VF_ERR_NOMEM, "voxelizer scratch: %s", a->error);
        arena_rewind(a, m);
        return s;
    }
    double *cc[3] = {xc, yc, zc};
    for (int k = 0; k < 3; k++)
        for (int i = 0; i < d->dims[k]; i++)
            cc[k][i] = x.org[k] + (i + 0.5) * x.step[k];
    x.xc = xc;
    x.yc = yc;
    x.zc = zc;
    x.foot = max_footprint(g, d, xc, yc, x.org, x.step);
    x.buf = arena_push_array(a, (size_t)width * 2, x.foot * sizeof(double), 64);
    x.rows = arena_push_array(a, (size_t)width * 2, (size_t)x.ny * sizeof(int), 64);
    if (!x.buf || !x.rows) {
        vf_status s = err_set(e, VF_ERR_NOMEM,
                              "voxelizer depth buffers (%u workers x 2 x %zu columns): %s", width,
                              x.foot, a->error);
        arena_rewind(a, m);
        return s;
    }

    double lo = d->have_range ? d->range[0] : g->smin;
    double hi = d->have_range ? d->range[1] : g->smax;
    if (!g->scalar && !d->have_range)
        lo = hi = 1.0;
    x.lo = lo;
    x.flat = !(hi > lo);
    x.scale = x.flat ? 0 : 254.0 / (hi - lo);
    x.slc = out->slc;
    x.val = out->value;
    size_t total = (size_t)x.nx * (size_t)x.ny * (size_t)x.nz;
    if (out->slc)
        memset(out->slc, 0, total);
    if (out->value)
        for (size_t i = 0; i < total; i++)
            out->value[i] = NAN;

    pool_run(p, cva_job, &x, jobs);

    out->writes = out->tets = 0;
    out->vsum = 0;
    out->vmin = INFINITY;
    out->vmax = -INFINITY;
    for (uint32_t j = 0; j < jobs; j++) {
        out->writes += x.js[j].writes;
        out->tets += x.js[j].tets;
        out->vsum += x.js[j].sum;
        if (x.js[j].mn < out->vmin)
            out->vmin = x.js[j].mn;
        if (x.js[j].mx > out->vmax)
            out->vmax = x.js[j].mx;
    }
    if (out->writes == 0)
        out->vmin = out->vmax = 0;
    out->range[0] = lo;
    out->range[1] = hi;
    for (int k = 0; k < 3; k++) {
        out->spacing[k] = x.step[k];
        out->origin[k] = x.org[k] + 0.5 * x.step[k];
    }
    arena_rewind(a, m);
    return VF_OK;
}

void cva_tf_lut(const cva_tf *tf, const double range[2], uint32_t lut[256])
{
    double lo = tf->lo, hi = tf->hi;
    if (lo == 0 && hi == 0) {
        lo = range[0];
        hi = range[1];
    }
    double gamma = tf->gamma > 0 ? tf->gamma : 1.0;
    lut[0] = 0;
    for (int code = 1; code < 256; code++) {
        /* the scalar an SLC code stands for */
        double s = range[1] > range[0] ? range[0] + (code - 1) * (range[1] - range[0]) / 254.0
                                       : range[1];
        double t = hi > lo ? (s - lo) / (hi - lo) : (s >= hi ? 1.0 : 0.0);
        if (t < 0)
            t = 0;
        if (t > 1)
            t = 1;
        double dens = pow(t, gamma);
        unsigned a = (unsigned)(dens * 255.0 + 0.5);
        unsigned rgb[3];
        for (int c = 0; c < 3; c++)
            rgb[c] = (unsigned)(tf->rgb_lo[c] + (tf->rgb_hi[c] - tf->rgb_lo[c]) * t + 0.5);
        lut[code] = vox_pack(rgb[0], rgb[1], rgb[2], a);
    }
}

void cva_apply_lut(const uint8_t *slc, size_t n, const uint32_t lut[256], uint8_t *density,
                   uint8_t *rgb)
{
    for (size_t i = 0; i < n; i++) {
        uint32_t v = lut[slc[i]];
        density[i] = (uint8_t)(v >> 24);
        if (rgb) {
            rgb[3 * i] = (uint8_t)v;
            rgb[3 * i + 1] = (uint8_t)(v >> 8);
            rgb[3 * i + 2] = (uint8_t)(v >> 16);
        }
    }
}

void cva_fill_volume(const uint8_t *slc, const uint32_t lut[256], volume *v)
{
    size_t plane = (size_t)v->nx * (size_t)v->ny;
    for (int j = 0; j < v->ny; j++)
        for (int i = 0; i < v->nx; i++) {
            size_t col = (size_t)j * (size_t)v->nx + (size_t)i;
            uint32_t *dst = v->vox + col * (size_t)v->nz;
            for (int k = 0; k < v->nz; k++)
                dst[k] = lut[slc[col + (size_t)k * plane]];
        }
    volume_build_accel(v);
}
