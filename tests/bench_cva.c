/* Benchmark: cva voxelization time against cell count and worker count, in
 * the report's setting (Table 2.3: the blunt fin, BFIN, at 1000x1000x160).
 *
 * The grids are generated: a blunt-fin-like curvilinear block (a half
 * annulus swept along the fin, stretched towards the wall and gently
 * warped) of 40x32x32 nodes, each hexahedron split into 5 tetrahedra with the
 * alternating (checkerboard) pattern so neighbours share face diagonals:
 * 39*31*31*5 = 187,395 tetrahedra, as in the issue. A larger one has
 * 80x64x64 nodes (1,567,755 tetrahedra). Times are medians of 3 runs (one at
 * 1000x1000x160) of
 * cva_voxelize alone (reading and checking excluded). Writes
 * out/bench/cva.md and out/bench/cva.csv (algorithm,case,threads,seconds
 * rows, which `vfly model` reads; threads = processors, as in the report). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cva.h"
#include "plat.h"
#include "pool.h"
#include "testutil.h"

/* Hex corner (VTK order) -> offset (di, dj, dk). */
static const int corner[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                 {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
static const int tets_even[5][4] = {{1, 0, 2, 5}, {3, 0, 2, 7}, {4, 0, 5, 7}, {6, 2, 5, 7}, {0, 2, 5, 7}};
static const int tets_odd[5][4] = {{0, 1, 3, 4}, {2, 1, 3, 6}, {5, 1, 4, 6}, {7, 3, 4, 6}, {1, 3, 4, 6}};

static int make_fin(arena *a, int ni, int nj, int nk, vtk_grid *g)
{
    memset(g, 0, sizeof *g);
    size_t np = (size_t)ni * nj * nk;
    size_t nh = (size_t)(ni - 1) * (nj - 1) * (nk - 1);
    size_t nc = nh * 5;
    g->npoints = (uint32_t)np;
    g->ncells = (uint32_t)nc;
    g->pts = arena_push_array(a, np * 3, sizeof(double), 8);
    g->scalar = arena_push_array(a, np, sizeof(float), 4);
    g->offsets = arena_push_array(a, nc + 1, sizeof(uint32_t), 4);
    g->conn = arena_push_array(a, nc * 4, sizeof(uint32_t), 4);
    g->types = arena_push_array(a, nc, 1, 1);
    if (!g->pts || !g->scalar || !g->offsets || !g->conn || !g->types)
        return -1;
    const double pi = 3.14159265358979323846;
    for (int k = 0; k < nk; k++)
        for (int j = 0; j < nj; j++)
            for (int i = 0; i < ni; i++) {
                double u = (double)i / (ni - 1), v = (double)j / (nj - 1), w = (double)k / (nk - 1);
                double r = 0.2 + 0.8 * pow(v, 1.6); /* clustered at the fin wall */
                double th = pi * w;
                double x = 4.0 * u + 0.08 * sin(2 * pi * v) * sin(pi * w);
                double y = r * cos(th) * (1.0 + 0.3 * u);
                double z = r * sin(th) * (1.0 + 0.3 * u) * 0.4;
                size_t p = (size_t)i + (size_t)ni * ((size_t)j + (size_t)nj * (size_t)k);
                g->pts[3 * p] = x;
                g->pts[3 * p + 1] = y;
                g->pts[3 * p + 2] = z;
                g->scalar[p] = (float)(exp(-3 * v) * (1 + 0.5 * sin(3 * pi * u)));
            }
    size_t c = 0;
    for (int k = 0; k < nk - 1; k++)
        for (int j = 0; j < nj - 1; j++)
            for (int i = 0; i < ni - 1; i++) {
                uint32_t h[8];
                for (int q = 0; q < 8; q++)
                    h[q] = (uint32_t)((i + corner[q][0]) +
                                      ni * ((j + corner[q][1]) + nj * (k + corner[q][2])));
                const int(*T)[4] = ((i + j + k) & 1) ? tets_odd : tets_even;
                for (int t = 0; t < 5; t++, c++) {
                    g->offsets[c] = (uint32_t)(4 * c);
                    g->types[c] = VTK_TETRA;
                    for (int q = 0; q < 4; q++)
                        g->conn[4 * c + (size_t)q] = h[T[t][q]];
                }
            }
    g->offsets[nc] = (uint32_t)(4 * nc);
    g->cell_type_count[VTK_TETRA] = (int)nc;
    g->scalar_cells = 0;
    strcpy(g->scalar_name, "f");
    double *b = g->bounds;
    b[0] = b[2] = b[4] = INFINITY;
    b[1] = b[3] = b[5] = -INFINITY;
    g->smin = INFINITY;
    g->smax = -INFINITY;
    for (size_t p = 0; p < np; p++) {
        for (int q = 0; q < 3; q++) {
            b[2 * q] = fmin(b[2 * q], g->pts[3 * p + (size_t)q]);
            b[2 * q + 1] = fmax(b[2 * q + 1], g->pts[3 * p + (size_t)q]);
        }
        g->smin = fmin(g->smin, g->scalar[p]);
        g->smax = fmax(g->smax, g->scalar[p]);
    }
    return 0;
}

int main(void)
{
    size_t cap = (size_t)8 << 30;
    void *m = plat_mem_reserve(cap);
    if (!m) {
        fprintf(stderr, "bench_cva: cannot reserve memory\n");
        return 1;
    }
    arena a;
    arena_init(&a, m, cap, "bench_cva");
    FILE *md = fopen("out/bench/cva.md", "w");
    FILE *csv = fopen("out/bench/cva.csv", "w");
    if (!md || !csv) {
        fprintf(stderr, "bench_cva: cannot write out/bench/\n");
        return 1;
    }
    static const struct {
        const char *name;
        int ni, nj, nk;
    } grids[] = {{"BFIN", 40, 32, 32}, {"BFIN8", 80, 64, 64}};
    static const int res[][3] = {{256, 256, 40}, {1000, 1000, 160}};
    static const int threads[] = {0, 1, 2};
    int cpus = plat_cpu_count();
    fprintf(md, "# cva voxelization (%d cores)\n\n", cpus);
    fprintf(md, "| grid | tets | volume | processors | median s | min s | Mvoxels/s | inside |\n"
                "|---|---|---|---|---|---|---|---|\n");
    fprintf(csv, "algorithm,case,threads,seconds\n");
    printf("cva voxelization (%d cores): median of repeats\n", cpus);
    for (size_t gi = 0; gi < sizeof grids / sizeof grids[0]; gi++) {
        arena_mark gm = arena_get_mark(&a);
        vtk_grid g;
        vf_err e;
        if (make_fin(&a, grids[gi].ni, grids[gi].nj, grids[gi].nk, &g) ||
            cva_check_cells(&g, &e)) {
            fprintf(stderr, "bench_cva: grid %s: %s\n", grids[gi].name, e.msg);
            return 1;
        }
        for (size_t ri = 0; ri < sizeof res / sizeof res[0]; ri++) {
            cva_desc d;
            memset(&d, 0, sizeof d);
            memcpy(d.dims, res[ri], sizeof d.dims);
            size_t total = (size_t)d.dims[0] * d.dims[1] * d.dims[2];
            arena_mark rm = arena_get_mark(&a);
            uint8_t *slc = arena_push(&a, total, 64);
            if (!slc) {
                fprintf(stderr, "bench_cva: %s\n", a.error);
                return 1;
            }
            int reps = total > 50000000 ? 1 : 3; /* 2 shared cores: keep make bench short */
            for (size_t ti = 0; ti < sizeof threads / sizeof threads[0]; ti++) {
                arena_mark pm = arena_get_mark(&a);
                pool *p;
                if (pool_create(&a, threads[ti], &p, &e)) {
                    fprintf(stderr, "bench_cva: %s\n", e.msg);
                    return 1;
                }
                double t[5];
                cva_out o;
                for (int r = 0; r < reps; r++) {
                    memset(&o, 0, sizeof o);
                    o.slc = slc;
                    uint64_t t0 = plat_now_ns();
                    if (cva_voxelize(&g, &d, p, &a, &o, &e)) {
                        fprintf(stderr, "bench_cva: %s\n", e.msg);
                        return 1;
                    }
                    t[r] = (double)(plat_now_ns() - t0) / 1e9;
                }
                pool_destroy(p);
                arena_rewind(&a, pm);
                qsort(t, (size_t)reps, sizeof t[0], test_cmp_double);
                double med = t[reps / 2];
                int procs = threads[ti] + 1;
                char cs[64];
                snprintf(cs, sizeof cs, "%s-%dx%dx%d", grids[gi].name, d.dims[0], d.dims[1],
                         d.dims[2]);
                printf("  %-22s tets=%8u p=%d  %8.3f s (min %.3f)  %7.1f Mvox/s  inside %llu\n", cs,
                       g.ncells, procs, med, t[0], total / med / 1e6,
                       (unsigned long long)o.writes);
                fprintf(md, "| %s | %u | %dx%dx%d | %d | %.3f | %.3f | %.1f | %llu |\n",
                        grids[gi].name, g.ncells, d.dims[0], d.dims[1], d.dims[2], procs, med,
                        t[0], total / med / 1e6, (unsigned long long)o.writes);
                fprintf(csv, "CVA,%s,%d,%.6f\n", cs, procs, med);
                fflush(stdout);
            }
            arena_rewind(&a, rm);
        }
        arena_rewind(&a, gm);
    }
    fprintf(md, "\nTimes are cva_voxelize alone (clearing the output, scan conversion, "
                "filling), median of 3 runs at 256x256x40, one run at 1000x1000x160. Report Table 2.3 (16-CPU R10000, 1998): BFIN "
                "3.78 / 14.23 / 94.86 s on 1 CPU at its three resolutions.\n");
    fclose(md);
    fclose(csv);
    plat_mem_release(m, cap);
    return 0;
}
