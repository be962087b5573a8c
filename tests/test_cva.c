/* Suite: cva — the unstructured-grid voxelizer.
 *
 * Against the shared fixtures: the inside mask equals the manifest's bit
 * mask (numpy barycentric point-in-tetrahedron at 64^3 voxel centres, eps
 * 1e-9; cross-checked with VTK), the inside count and the interpolated
 * scalar's sum/min/max/samples match. Against analytic counts: the unit
 * tetrahedron, a cube split into 5 and into 6 tetrahedra, hexahedra, voxels,
 * wedges and pyramids (every voxel claimed exactly once: writes == inside).
 * Against an independent brute-force point-in-tetrahedron count written
 * here. Determinism over thread counts and job sizes; degenerate, sliver and
 * non-convex cells; a grid that does not fit the arena. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cva.h"
#include "testutil.h"

static unsigned char *mem;
#define MEM_SIZE ((size_t)512 << 20)
static arena A;

static void reset(void) { arena_init(&A, mem, MEM_SIZE, "cva-test"); }

static vtk_grid grid_text(const char *text)
{
    vtk_grid g;
    vf_err e;
    vf_status s = vtk_read((const uint8_t *)text, strlen(text), NULL, &A, &g, &e);
    ck_assert_msg(s == VF_OK, "read: %s", e.msg);
    return g;
}

static vtk_grid grid_file(const char *rel)
{
    size_t len;
    uint8_t *buf = test_read_file(test_data_path(rel), &len);
    ck_assert_msg(buf != NULL, "missing %s", rel);
    /* the grid's arrays live in A; the file buffer can go */
    vtk_grid g;
    vf_err e;
    vf_status s = vtk_read(buf, len, NULL, &A, &g, &e);
    free(buf);
    ck_assert_msg(s == VF_OK, "%s: %s", rel, e.msg);
    ck_assert_msg(cva_check_cells(&g, &e) == VF_OK, "%s: %s", rel, e.msg);
    return g;
}

typedef struct run {
    uint8_t *slc;
    float *val;
    cva_out o;
    size_t n;
    uint64_t inside;
} run;

static run voxelize(const vtk_grid *g, const cva_desc *d, int threads, int want_val)
{
    run r;
    memset(&r, 0, sizeof r);
    r.n = (size_t)d->dims[0] * (size_t)d->dims[1] * (size_t)d->dims[2];
    r.slc = malloc(r.n);
    r.val = want_val ? malloc(r.n * sizeof(float)) : NULL;
    r.o.slc = r.slc;
    r.o.value = r.val;
    pool *p = NULL;
    vf_err e;
    arena_mark m = arena_get_mark(&A);
    if (threads >= 0)
        ck_assert_int_eq(pool_create(&A, threads, &p, &e), VF_OK);
    vf_status s = cva_voxelize(g, d, p, &A, &r.o, &e);
    ck_assert_msg(s == VF_OK, "voxelize: %s", e.msg);
    if (p)
        pool_destroy(p);
    arena_rewind(&A, m);
    for (size_t i = 0; i < r.n; i++)
        r.inside += r.slc[i] != 0;
    return r;
}

static void run_free(run *r)
{
    free(r->slc);
    free(r->val);
}

static cva_desc cube_desc(int nx, int ny, int nz)
{
    cva_desc d;
    memset(&d, 0, sizeof d);
    d.dims[0] = nx;
    d.dims[1] = ny;
    d.dims[2] = nz;
    return d;
}

/* ---- the shared fixtures ------------------------------------------------ */

typedef struct fx {
    const char *path;
    uint64_t inside;
    double sum, vmin, vmax;
    int samples[5][3];
    double sample_val[5];
} fx;

/* MANIFEST.json voxelization.center (64^3 over the point bbox). */
static const fx fxs[] = {
    {"ugrid/diskoutref_tet_v42_binary.vtk", 160896, 61567080.570860095, 293.15401983233966,
     907.624798489091,
     {{26, 0, 0}, {51, 8, 22}, {15, 58, 38}, {53, 30, 51}, {37, 63, 63}},
     {293.1540198323397, 316.5512388646184, 311.2969143714836, 325.21628578920223,
      301.49701233963424}},
    {"ugrid/blob_density_v51_binary.vtk", 96085, 48643.621614541094, 0.173866334486609,
     0.9948805099500071,
     {{29, 28, 0}, {40, 58, 18}, {22, 9, 29}, {35, 15, 39}, {34, 28, 63}},
     {0.1752628105706284, 0.47496966336716523, 0.4803884750415206, 0.4922896733762699,
      0.2207250201562799}},
    {"ugrid/blob_density_v51_ascii.vtk", 96085, 48643.62262232755, 0.17386626183827852,
     0.9948805180249104,
     {{29, 28, 0}, {40, 58, 18}, {22, 9, 29}, {35, 15, 39}, {34, 28, 63}},
     {0.17526286755417347, 0.47496938327874494, 0.4803886396677095, 0.4922897773627687,
      0.22072520273447263}},
    {"ugrid/blob_gmsh_v2_ascii.vtk", 96085, 96085.0, 1, 1,
     {{29, 28, 0}, {40, 58, 18}, {22, 9, 29}, {35, 15, 39}, {34, 28, 63}},
     {1, 1, 1, 1, 1}},
};

START_TEST(fixture_mask_and_values)
{
    const fx *f = &fxs[_i];
    reset();
    vtk_grid g = grid_file(f->path);
    cva_desc d = cube_desc(64, 64, 64);
    run r = voxelize(&g, &d, 2, 1);
    ck_assert_uint_eq(r.inside, f->inside);
    ck_assert_uint_eq(r.o.writes, f->inside); /* each inside voxel written once */
    /* the mask, bit for bit: the tie rule never fires here (the manifest has
     * no centre within 1e-9 of a face), so the bound is 0 differences */
    char bits_rel[256];
    snprintf(bits_rel, sizeof bits_rel, "%s.vox64_center_inside.bits", f->path);
    size_t blen;
    uint8_t *bits = test_read_file(test_data_path(bits_rel), &blen);
    ck_assert_ptr_nonnull(bits);
    ck_assert_uint_eq(blen, 32768);
    size_t differ = 0;
    for (size_t i = 0; i < r.n; i++)
        differ += ((bits[i >> 3] >> (i & 7)) & 1) != (r.slc[i] != 0);
    ck_assert_uint_eq(differ, 0);
    free(bits);
    /* interpolation: P1 within each tet; our sum is over float32-stored values */
    double sum = 0;
    for (size_t i = 0; i < r.n; i++)
        if (r.slc[i])
            sum += r.val[i];
    double tol = 1e-6 * fabs(f->sum);
    ck_assert_msg(fabs(sum - f->sum) <= tol, "sum %.12g vs %.12g", sum, f->sum);
    ck_assert_msg(fabs(r.o.vsum - f->sum) <= 1e-9 * fabs(f->sum), "vsum %.15g vs %.15g", r.o.vsum,
                  f->sum);
    ck_assert_msg(fabs(r.o.vmin - f->vmin) <= 1e-9 * fabs(f->vmin), "min %.15g", r.o.vmin);
    ck_assert_msg(fabs(r.o.vmax - f->vmax) <= 1e-9 * fabs(f->vmax), "max %.15g", r.o.vmax);
    for (int s = 0; s < 5; s++) {
        size_t idx = (size_t)f->samples[s][0] +
                     64 * ((size_t)f->samples[s][1] + 64 * (size_t)f->samples[s][2]);
        ck_assert_msg(r.slc[idx] != 0, "sample %d outside", s);
        double want = f->sample_val[s];
        ck_assert_msg(fabs(r.val[idx] - want) <= 1e-6 * fabs(want), "sample %d: %.9g vs %.9g", s,
                      r.val[idx], want);
        /* the SLC code maps the file's scalar range linearly onto 1..255 */
        if (g.smax > g.smin) {
            double q = (r.val[idx] - g.smin) / (g.smax - g.smin) * 254.0;
            ck_assert_int_eq(r.slc[idx], 1 + (int)(q + 0.5));
        } else {
            ck_assert_int_eq(r.slc[idx], 255);
        }
    }
    run_free(&r);
}
END_TEST

/* ---- an independent point-in-tetrahedron count --------------------------- */

static double det3(const double *a, const double *b, const double *c, const double *p)
{
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double w[3] = {p[0] - a[0], p[1] - a[1], p[2] - a[2]};
    return u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
           u[2] * (v[0] * w[1] - v[1] * w[0]);
}

/* 1 inside, 0 outside, -1 within eps (relative) of a face. */
static int brute_in_tet(const double *P[4], const double *x, double eps)
{
    double vol = det3(P[0], P[1], P[2], P[3]);
    double l[4] = {det3(x, P[1], P[2], P[3]) / vol, det3(P[0], x, P[2], P[3]) / vol,
                   det3(P[0], P[1], x, P[3]) / vol, det3(P[0], P[1], P[2], x) / vol};
    int near = 0;
    for (int k = 0; k < 4; k++) {
        if (l[k] < -eps)
            return 0;
        if (l[k] <= eps)
            near = 1;
    }
    return near ? -1 : 1;
}

START_TEST(matches_brute_force_off_grid)
{
    /* the blob at an odd size and shifted bounds: no ties to hide behind */
    reset();
    vtk_grid g = grid_file("ugrid/blob_density_v51_ascii.vtk");
    cva_desc d = cube_desc(37, 29, 41);
    d.have_bounds = 1;
    double b[6] = {-1.3, 1.41, -1.1, 0.97, -0.9, 1.2};
    memcpy(d.bounds, b, sizeof b);
    run r = voxelize(&g, &d, 1, 1);
    double sx = (b[1] - b[0]) / 37, sy = (b[3] - b[2]) / 29, sz = (b[5] - b[4]) / 41;
    uint8_t *want = calloc(r.n, 1);
    double *wval = calloc(r.n, sizeof(double));
    size_t near = 0;
    for (uint32_t c = 0; c < g.ncells; c++) {
        const uint32_t *v = g.conn + g.offsets[c];
        const double *P[4];
        double lo[3] = {1e9, 1e9, 1e9}, hi[3] = {-1e9, -1e9, -1e9};
        for (int k = 0; k < 4; k++) {
            P[k] = g.pts + 3 * (size_t)v[k];
            for (int q = 0; q < 3; q++) {
                lo[q] = fmin(lo[q], P[k][q]);
                hi[q] = fmax(hi[q], P[k][q]);
            }
        }
        /* only the centres near the tet's box (a loose index range) */
        int ia = (int)fmax(0, floor((lo[0] - b[0]) / sx) - 1), ib = (int)fmin(37, ceil((hi[0] - b[0]) / sx) + 1);
        int ja = (int)fmax(0, floor((lo[1] - b[2]) / sy) - 1), jb = (int)fmin(29, ceil((hi[1] - b[2]) / sy) + 1);
        int ka = (int)fmax(0, floor((lo[2] - b[4]) / sz) - 1), kb = (int)fmin(41, ceil((hi[2] - b[4]) / sz) + 1);
        for (int k = ka; k < kb; k++)
            for (int j = ja; j < jb; j++)
                for (int i = ia; i < ib; i++) {
                    double x[3] = {b[0] + (i + 0.5) * sx, b[2] + (j + 0.5) * sy,
                                   b[4] + (k + 0.5) * sz};
                    if (x[0] < lo[0] || x[0] > hi[0] || x[1] < lo[1] || x[1] > hi[1] ||
                        x[2] < lo[2] || x[2] > hi[2])
                        continue;
                    int in = brute_in_tet(P, x, 1e-9);
                    size_t idx = (size_t)i + 37 * ((size_t)j + 29 * (size_t)k);
                    if (in == -1)
                        near++;
                    if (in) {
                        want[idx] = 1;
                        double vol = det3(P[0], P[1], P[2], P[3]);
                        double l1 = det3(P[0], x, P[2], P[3]) / vol,
                               l2 = det3(P[0], P[1], x, P[3]) / vol,
                               l3 = det3(P[0], P[1], P[2], x) / vol;
                        double l0 = 1 - l1 - l2 - l3;
                        wval[idx] = l0 * g.scalar[v[0]] + l1 * g.scalar[v[1]] +
                                    l2 * g.scalar[v[2]] + l3 * g.scalar[v[3]];
                    }
                }
    }
    ck_assert_uint_eq(near, 0);
    size_t differ = 0, count = 0;
    double maxerr = 0;
    for (size_t i = 0; i < r.n; i++) {
        differ += want[i] != (r.slc[i] != 0);
        count += want[i];
        if (want[i] && r.slc[i])
            maxerr = fmax(maxerr, fabs(wval[i] - r.val[i]));
    }
    ck_assert_uint_eq(differ, 0);
    ck_assert_uint_eq(r.o.writes, count);
    ck_assert_msg(maxerr <= 1e-6, "max interpolation error %g", maxerr); /* float32 output */
    free(want);
    free(wval);
    run_free(&r);
}
END_TEST

/* ---- analytic counts ----------------------------------------------------- */

static const char unit_tet[] = "# vtk DataFile Version 2.0\nunit tet\nASCII\n"
                               "DATASET UNSTRUCTURED_GRID\nPOINTS 4 double\n"
                               "0 0 0 1 0 0 0 1 0 0 0 1\nCELLS 1 5\n4 0 1 2 3\n"
                               "CELL_TYPES 1\n10\n";

START_TEST(unit_tetrahedron)
{
    /* centres (i + .5)/n with i + j + k + 1.5 <= n: C(n + 1, 3) of them */
    static const int ns[] = {1, 2, 3, 4, 10, 33, 64};
    for (size_t t = 0; t < sizeof ns / sizeof ns[0]; t++) {
        reset();
        vtk_grid g = grid_text(unit_tet);
        int n = ns[t];
        cva_desc d = cube_desc(n, n, n);
        run r = voxelize(&g, &d, 0, 0);
        uint64_t want = (uint64_t)(n + 1) * (uint64_t)n * (uint64_t)(n - 1) / 6;
        ck_assert_msg(r.inside == want, "n=%d: %llu vs %llu", n, (unsigned long long)r.inside,
                      (unsigned long long)want);
        ck_assert_uint_eq(r.o.writes, want);
        run_free(&r);
    }
}
END_TEST

/* The unit cube's corners, VTK hexahedron order. */
static const char cube_pts[] = "POINTS 8 double\n0 0 0 1 0 0 1 1 0 0 1 0 0 0 1 1 0 1 1 1 1 0 1 1\n";

static vtk_grid cube_split(int six)
{
    static char text[2048];
    /* 5 tets: four corner tets around the central one; 6 tets: Kuhn split
     * around the diagonal 0-6, all sharing it. */
    const char *cells5 = "CELLS 5 25\n4 0 1 2 5\n4 0 2 3 7\n4 0 5 7 4\n4 2 7 5 6\n4 0 2 7 5\n"
                         "CELL_TYPES 5\n10 10 10 10 10\n";
    const char *cells6 = "CELLS 6 30\n4 0 1 2 6\n4 0 2 3 6\n4 0 3 7 6\n4 0 7 4 6\n4 0 4 5 6\n"
                         "4 0 5 1 6\nCELL_TYPES 6\n10 10 10 10 10 10\n";
    snprintf(text, sizeof text, "# vtk DataFile Version 3.0\ncube\nASCII\n"
                                "DATASET UNSTRUCTURED_GRID\n%s%s",
             cube_pts, six ? cells6 : cells5);
    vtk_grid g = grid_text(text);
    vf_err e;
    ck_assert_msg(cva_check_cells(&g, &e) == VF_OK, "%s", e.msg);
    return g;
}

START_TEST(cube_in_5_and_6_tets)
{
    /* centres on the internal faces (x = y, y = z, x + y + z = 1 ...) are
     * frequent at these sizes: the tie rule must count each once */
    static const int ns[] = {1, 2, 3, 4, 5, 8, 16, 31};
    for (int six = 0; six <= 1; six++)
        for (size_t t = 0; t < sizeof ns / sizeof ns[0]; t++) {
            reset();
            vtk_grid g = cube_split(six);
            int n = ns[t];
            cva_desc d = cube_desc(n, n, n);
            run r = voxelize(&g, &d, 0, 0);
            uint64_t want = (uint64_t)n * n * n;
            ck_assert_msg(r.inside == want && r.o.writes == want,
                          "%d tets, n=%d: inside %llu writes %llu want %llu", six ? 6 : 5, n,
                          (unsigned long long)r.inside, (unsigned long long)r.o.writes,
                          (unsigned long long)want);
            run_free(&r);
        }
}
END_TEST

/* A 3x2x2 block of unit hexahedra (or voxels), structured, all sharing faces. */
static vtk_grid hex_block(int as_voxel)
{
    static char text[1 << 15];
    int nxp = 4, nyp = 3, nzp = 3;
    size_t n = (size_t)snprintf(text, sizeof text,
                                "# vtk DataFile Version 4.2\nblock\nASCII\n"
                                "DATASET UNSTRUCTURED_GRID\nPOINTS %d float\n",
                                nxp * nyp * nzp);
    for (int k = 0; k < nzp; k++)
        for (int j = 0; j < nyp; j++)
            for (int i = 0; i < nxp; i++)
                n += (size_t)snprintf(text + n, sizeof text - n, "%d %d %d\n", i, j, k);
    int nc = 3 * 2 * 2;
    n += (size_t)snprintf(text + n, sizeof text - n, "CELLS %d %d\n", nc, nc * 9);
#define PID(i, j, k) ((i) + nxp * ((j) + nyp * (k)))
    for (int k = 0; k < 2; k++)
        for (int j = 0; j < 2; j++)
            for (int i = 0; i < 3; i++) {
                int h[8] = {PID(i, j, k),         PID(i + 1, j, k),     PID(i + 1, j + 1, k),
                            PID(i, j + 1, k),     PID(i, j, k + 1),     PID(i + 1, j, k + 1),
                            PID(i + 1, j + 1, k + 1), PID(i, j + 1, k + 1)};
                if (as_voxel) /* x-y-z binary order */
                    n += (size_t)snprintf(text + n, sizeof text - n, "8 %d %d %d %d %d %d %d %d\n",
                                          h[0], h[1], h[3], h[2], h[4], h[5], h[7], h[6]);
                else
                    n += (size_t)snprintf(text + n, sizeof text - n, "8 %d %d %d %d %d %d %d %d\n",
                                          h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7]);
            }
#undef PID
    n += (size_t)snprintf(text + n, sizeof text - n, "CELL_TYPES %d\n", nc);
    for (int c = 0; c < nc; c++)
        n += (size_t)snprintf(text + n, sizeof text - n, "%d\n", as_voxel ? 11 : 12);
    /* a linear field: interpolation over the fan must reproduce it exactly */
    n += (size_t)snprintf(text + n, sizeof text - n, "POINT_DATA %d\nSCALARS f double\n",
                          nxp * nyp * nzp);
    for (int k = 0; k < nzp; k++)
        for (int j = 0; j < nyp; j++)
            for (int i = 0; i < nxp; i++)
                n += (size_t)snprintf(text + n, sizeof text - n, "%d\n", i + 2 * j + 4 * k);
    vtk_grid g = grid_text(text);
    vf_err e;
    ck_assert_msg(cva_check_cells(&g, &e) == VF_OK, "%s", e.msg);
    return g;
}

START_TEST(hexahedra_and_voxels)
{
    static const int ns[][3] = {{3, 2, 2}, {6, 4, 4}, {9, 7, 5}, {30, 20, 20}};
    for (int vox = 0; vox <= 1; vox++)
        for (size_t t = 0; t < sizeof ns / sizeof ns[0]; t++) {
            reset();
            vtk_grid g = hex_block(vox);
            cva_desc d = cube_desc(ns[t][0], ns[t][1], ns[t][2]);
            run r = voxelize(&g, &d, 1, 1);
            uint64_t want = (uint64_t)ns[t][0] * ns[t][1] * ns[t][2];
            ck_assert_msg(r.inside == want && r.o.writes == want, "vox=%d dims %d: %llu/%llu", vox,
                          (int)t, (unsigned long long)r.inside, (unsigned long long)r.o.writes);
            ck_assert_uint_eq(r.o.tets, 12 * 12); /* a 12-tet fan per cell */
            for (int k = 0; k < ns[t][2]; k++)
                for (int j = 0; j < ns[t][1]; j++)
                    for (int i = 0; i < ns[t][0]; i++) {
                        double x = (i + 0.5) * 3.0 / ns[t][0], y = (j + 0.5) * 2.0 / ns[t][1],
                               z = (k + 0.5) * 2.0 / ns[t][2];
                        size_t idx = (size_t)i + (size_t)ns[t][0] * ((size_t)j + (size_t)ns[t][1] * (size_t)k);
                        if (!(fabs(r.val[idx] - (x + 2 * y + 4 * z)) < 1e-5))
                            ck_abort_msg("value at %d %d %d: %g", i, j, k, r.val[idx]);
                    }
            run_free(&r);
        }
}
END_TEST

START_TEST(wedges_and_pyramids)
{
    /* the unit cube as 2 wedges (split by the x = y plane) and as 3 pyramids
     * with apex at corner 6 (each on one of the three faces away from it) */
    static const char wedges[] = "CELLS 2 14\n6 0 1 2 4 5 6\n6 0 2 3 4 6 7\n"
                                 "CELL_TYPES 2\n13 13\n";
    static const char pyramids[] = "CELLS 3 18\n5 0 1 5 4 6\n5 0 4 7 3 6\n5 0 3 2 1 6\n"
                                   "CELL_TYPES 3\n14 14 14\n";
    static const int ns[] = {1, 2, 4, 7, 16};
    for (int kind = 0; kind < 2; kind++)
        for (size_t t = 0; t < sizeof ns / sizeof ns[0]; t++) {
            reset();
            char text[1024];
            snprintf(text, sizeof text,
                     "# vtk DataFile Version 4.2\nc\nASCII\nDATASET UNSTRUCTURED_GRID\n%s%s",
                     cube_pts, kind ? pyramids : wedges);
            vtk_grid g = grid_text(text);
            vf_err e;
            ck_assert_msg(cva_check_cells(&g, &e) == VF_OK, "%s", e.msg);
            int n = ns[t];
            cva_desc d = cube_desc(n, n, n);
            run r = voxelize(&g, &d, 0, 0);
            uint64_t want = (uint64_t)n * n * n;
            ck_assert_msg(r.inside == want && r.o.writes == want, "%s n=%d: %llu/%llu",
                          kind ? "pyramids" : "wedges", n, (unsigned long long)r.inside,
                          (unsigned long long)r.o.writes);
            run_free(&r);
        }
}
END_TEST

/* ---- determinism ---------------------------------------------------------- */

START_TEST(thread_count_independent)
{
    reset();
    vtk_grid g = grid_file("ugrid/diskoutref_tet_v42_binary.vtk");
    int side = test_under_tsan() ? 24 : 96;
    cva_desc d = cube_desc(side, side, side);
    run ref = voxelize(&g, &d, -1, 1); /* no pool: inline */
    static const int threads[] = {0, 1, 2, 3};
    static const uint32_t cpj[] = {1, 7, 256, 100000};
    for (size_t t = 0; t < 4; t++) {
        d.cells_per_job = cpj[t];
        run r = voxelize(&g, &d, threads[t], 1);
        ck_assert_int_eq(memcmp(ref.slc, r.slc, r.n), 0);
        ck_assert_int_eq(memcmp(ref.val, r.val, r.n * sizeof(float)), 0);
        ck_assert_uint_eq(ref.o.writes, r.o.writes);
        if (cpj[t] == 256) /* same jobs: the sums add in the same order */
            ck_assert(ref.o.vsum == r.o.vsum);
        run_free(&r);
    }
    run_free(&ref);
}
END_TEST

/* ---- bad and awkward cells ------------------------------------------------ */

START_TEST(degenerate_and_sliver)
{
    /* cell 1 is flat (its 4th point in the plane of the others) */
    static const char flat[] = "# vtk DataFile Version 4.2\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                               "POINTS 6 double\n0 0 0 1 0 0 0 1 0 0 0 1 1 1 0 0.5 0.5 0\n"
                               "CELLS 2 10\n4 0 1 2 3\n4 1 2 4 5\nCELL_TYPES 2\n10 10\n";
    reset();
    vtk_grid g = grid_text(flat);
    vf_err e;
    ck_assert_int_eq(cva_check_cells(&g, &e), VF_ERR_FORMAT);
    ck_assert_msg(strstr(e.msg, "cell 1: degenerate tetra") != NULL, "%s", e.msg);

    /* a sliver: volume 1e-6 of its size^3; accepted and exact */
    static const char sliver[] = "# vtk DataFile Version 4.2\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                                 "POINTS 4 double\n0 0 0 1 0 0 0 1 0 0.5 0.5 0.000006\n"
                                 "CELLS 1 5\n4 0 1 2 3\nCELL_TYPES 1\n10\n";
    reset();
    g = grid_text(sliver);
    ck_assert_msg(cva_check_cells(&g, &e) == VF_OK, "%s", e.msg);
    cva_desc d = cube_desc(16, 16, 4);
    d.have_bounds = 1;
    double b[6] = {0.0137, 1.0171, 0.0093, 1.0213, -0.0000005, 0.0000075};
    memcpy(d.bounds, b, sizeof b);
    run r = voxelize(&g, &d, 0, 0);
    /* brute force */
    uint64_t want = 0;
    const double *P[4] = {g.pts, g.pts + 3, g.pts + 6, g.pts + 9};
    for (int k = 0; k < 4; k++)
        for (int j = 0; j < 16; j++)
            for (int i = 0; i < 16; i++) {
                double x[3] = {b[0] + (i + 0.5) * (b[1] - b[0]) / 16,
                               b[2] + (j + 0.5) * (b[3] - b[2]) / 16,
                               b[4] + (k + 0.5) * (b[5] - b[4]) / 4};
                int in = brute_in_tet(P, x, 1e-12);
                ck_assert_int_ne(in, -1);
                want += (uint64_t)in;
            }
    ck_assert_uint_gt(want, 0);
    ck_assert_uint_eq(r.inside, want);
    run_free(&r);
}
END_TEST

START_TEST(non_convex_refused)
{
    /* a hexahedron whose top corner 6 is pushed down: the top quad, split
     * along 4-6 (its lowest index), folds inwards */
    static const char dent[] = "# vtk DataFile Version 4.2\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                               "POINTS 8 double\n0 0 0 1 0 0 1 1 0 0 1 0 0 0 1 1 0 1 1 1 0.8 0 1 1\n"
                               "CELLS 1 9\n8 0 1 2 3 4 5 6 7\nCELL_TYPES 1\n12\n";
    reset();
    vtk_grid g = grid_text(dent);
    vf_err e;
    ck_assert_int_eq(cva_check_cells(&g, &e), VF_ERR_FORMAT);
    ck_assert_msg(strstr(e.msg, "cell 0: non-convex hexahedron") != NULL, "%s", e.msg);

    /* an inverted (twisted) hexahedron: top face rotated half a turn */
    static const char twist[] = "# vtk DataFile Version 4.2\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                                "POINTS 8 double\n0 0 0 1 0 0 1 1 0 0 1 0 1 1 1 0 1 1 0 0 1 1 0 1\n"
                                "CELLS 1 9\n8 0 1 2 3 4 5 6 7\nCELL_TYPES 1\n12\n";
    reset();
    g = grid_text(twist);
    ck_assert_int_eq(cva_check_cells(&g, &e), VF_ERR_FORMAT);
    ck_assert_msg(strstr(e.msg, "cell 0:") != NULL, "%s", e.msg);
}
END_TEST

START_TEST(arena_too_small_refused)
{
    reset();
    vtk_grid g = grid_file("ugrid/diskoutref_tet_v42_binary.vtk");
    cva_desc d = cube_desc(512, 512, 16);
    size_t need = cva_scratch_bytes(&g, &d, 1);
    ck_assert_uint_gt(need, 4096);
    unsigned char *small = malloc(need / 2);
    arena tiny;
    arena_init(&tiny, small, need / 2, "tiny");
    uint8_t *slc = malloc(512 * 512 * 16);
    memset(slc, 0xAB, 512 * 512 * 16);
    cva_out o;
    memset(&o, 0, sizeof o);
    o.slc = slc;
    vf_err e;
    ck_assert_int_eq(cva_voxelize(&g, &d, NULL, &tiny, &o, &e), VF_ERR_NOMEM);
    ck_assert_msg(strstr(e.msg, "voxelizer") != NULL, "%s", e.msg);
    /* refused before writing anything: not a truncated volume */
    size_t touched = 0; /* (one assert: Check's asserts are costly in a loop) */
    for (size_t i = 0; i < 512 * 512 * 16; i++)
        touched += slc[i] != 0xAB;
    ck_assert_uint_eq(touched, 0);
    ck_assert_uint_eq(tiny.used, 0);
    free(small);
    /* and the bound is sufficient */
    unsigned char *big = malloc(need);
    arena_init(&tiny, big, need, "exact");
    ck_assert_int_eq(cva_voxelize(&g, &d, NULL, &tiny, &o, &e), VF_OK);
    free(big);
    free(slc);
}
END_TEST

START_TEST(bad_descriptions)
{
    reset();
    vtk_grid g = grid_text(unit_tet);
    cva_out o;
    memset(&o, 0, sizeof o);
    vf_err e;
    cva_desc d = cube_desc(0, 4, 4);
    ck_assert_int_eq(cva_voxelize(&g, &d, NULL, &A, &o, &e), VF_ERR_INVALID);
    d = cube_desc(4, 4, 4);
    d.have_bounds = 1;
    double b[6] = {0, 1, 0, 1, 1, 1};
    memcpy(d.bounds, b, sizeof b);
    ck_assert_int_eq(cva_voxelize(&g, &d, NULL, &A, &o, &e), VF_ERR_INVALID);
}
END_TEST

/* ---- media --------------------------------------------------------------- */

START_TEST(transfer_function_and_volume)
{
    cva_tf tf = {.lo = 0.5, .hi = 1.0, .gamma = 1, .rgb_lo = {0, 0, 0}, .rgb_hi = {200, 100, 50}};
    double range[2] = {0.0, 1.0};
    uint32_t lut[256];
    cva_tf_lut(&tf, range, lut);
    ck_assert_uint_eq(lut[0], 0);
    ck_assert_uint_eq(vox_density(lut[1]), 0);    /* scalar 0 < lo */
    ck_assert_uint_eq(vox_density(lut[128]), 0);  /* scalar 0.5 = lo */
    ck_assert_uint_eq(vox_density(lut[255]), 255);
    ck_assert_uint_eq(lut[255] & 0xff, 200);
    for (int c = 2; c < 256; c++)
        ck_assert_uint_ge(vox_density(lut[c]), vox_density(lut[c - 1]));
    ck_assert_uint_eq(vox_density(lut[192]), (unsigned)((((191 / 254.0) - 0.5) / 0.5) * 255 + 0.5));

    /* into the renderer's column-contiguous tile */
    reset();
    vtk_grid g = grid_text(unit_tet);
    cva_desc d = cube_desc(8, 6, 5);
    run r = voxelize(&g, &d, 0, 0);
    volume v;
    vf_err e;
    ck_assert_int_eq(volume_create_dense(&A, 8, 6, 5, &v, &e), VF_OK);
    cva_fill_volume(r.slc, lut, &v);
    for (int k = 0; k < 5; k++)
        for (int j = 0; j < 6; j++)
            for (int i = 0; i < 8; i++)
                ck_assert_uint_eq(v.vox[((size_t)j * 8 + (size_t)i) * 5 + (size_t)k],
                                  lut[r.slc[(size_t)i + 8 * ((size_t)j + 6 * (size_t)k)]]);
    uint8_t dens[8 * 6 * 5], rgb[8 * 6 * 5 * 3];
    cva_apply_lut(r.slc, r.n, lut, dens, rgb);
    for (size_t i = 0; i < r.n; i++) {
        ck_assert_uint_eq(dens[i], vox_density(lut[r.slc[i]]));
        ck_assert_uint_eq(rgb[3 * i], lut[r.slc[i]] & 0xff);
    }
    run_free(&r);
}
END_TEST

int main(void)
{
    mem = malloc(MEM_SIZE);
    Suite *s = suite_create("cva");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_loop_test(tc, fixture_mask_and_values, 0, (int)(sizeof fxs / sizeof fxs[0]));
    tcase_add_test(tc, matches_brute_force_off_grid);
    tcase_add_test(tc, unit_tetrahedron);
    tcase_add_test(tc, cube_in_5_and_6_tets);
    tcase_add_test(tc, hexahedra_and_voxels);
    tcase_add_test(tc, wedges_and_pyramids);
    tcase_add_test(tc, thread_count_independent);
    tcase_add_test(tc, degenerate_and_sliver);
    tcase_add_test(tc, non_convex_refused);
    tcase_add_test(tc, arena_too_small_refused);
    tcase_add_test(tc, bad_descriptions);
    tcase_add_test(tc, transfer_function_and_volume);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    free(mem);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
