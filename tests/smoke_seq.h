/* smoke_seq — writes a smoke plume simulation's frames as VTK legacy
 * unstructured grids, for the media-sequence tests and bench (nothing big
 * is committed: the frames are written at test time).
 *
 * The mesh: (SMOKE_NX-1) x (SMOKE_NY-1) x (SMOKE_NZ-1) hexahedra over a
 * 400 m x 400 m x 600 m box (the same every frame). Point scalar `density`
 * of frame f of n (s = f / (n - 1)): a puff rising from 60 m to 480 m,
 * widening from 40 m to 150 m, its top leaning downwind (+x) as it rises,
 * over a thinner stalk below it, fading by half by the last frame. */
#ifndef VF_SMOKE_SEQ_H
#define VF_SMOKE_SEQ_H

#include <math.h>
#include <stdio.h>

#define SMOKE_NX 9
#define SMOKE_NY 9
#define SMOKE_NZ 13

static inline double smoke_density(double x, double y, double z, double s)
{
    double zc = 60 + 420 * s, r = 40 + 110 * s;
    double xc = 200 + 80 * s * (z / 600), yc = 200;
    double dx = x - xc, dy = y - yc, dz = z - zc;
    double puff = exp(-(dx * dx + dy * dy) / (r * r) - dz * dz / (1.5 * r * 1.5 * r));
    double stalk = z < zc ? 0.45 * exp(-(dx * dx + dy * dy) / (0.35 * r * 0.35 * r)) : 0;
    return (puff > stalk ? puff : stalk) * (1 - 0.5 * s);
}

/* Writes frame f of n to fname (with_scalar 0: no POINT_DATA). 0, or -1. */
static inline int smoke_write_frame(const char *fname, int f, int n, int with_scalar)
{
    FILE *fp = fopen(fname, "w");
    if (!fp)
        return -1;
    double s = n > 1 ? (double)f / (n - 1) : 0;
    int np = SMOKE_NX * SMOKE_NY * SMOKE_NZ;
    int nc = (SMOKE_NX - 1) * (SMOKE_NY - 1) * (SMOKE_NZ - 1);
    fprintf(fp, "# vtk DataFile Version 3.0\nsmoke plume frame %d of %d\nASCII\n"
                "DATASET UNSTRUCTURED_GRID\nPOINTS %d float\n",
            f, n, np);
    for (int k = 0; k < SMOKE_NZ; k++)
        for (int j = 0; j < SMOKE_NY; j++)
            for (int i = 0; i < SMOKE_NX; i++)
                fprintf(fp, "%g %g %g\n", 400.0 * i / (SMOKE_NX - 1), 400.0 * j / (SMOKE_NY - 1),
                        600.0 * k / (SMOKE_NZ - 1));
    fprintf(fp, "CELLS %d %d\n", nc, nc * 9);
#define SMOKE_P(i, j, k) (((k) * SMOKE_NY + (j)) * SMOKE_NX + (i))
    for (int k = 0; k + 1 < SMOKE_NZ; k++)
        for (int j = 0; j + 1 < SMOKE_NY; j++)
            for (int i = 0; i + 1 < SMOKE_NX; i++)
                fprintf(fp, "8 %d %d %d %d %d %d %d %d\n", SMOKE_P(i, j, k), SMOKE_P(i + 1, j, k),
                        SMOKE_P(i + 1, j + 1, k), SMOKE_P(i, j + 1, k), SMOKE_P(i, j, k + 1),
                        SMOKE_P(i + 1, j, k + 1), SMOKE_P(i + 1, j + 1, k + 1),
                        SMOKE_P(i, j + 1, k + 1));
#undef SMOKE_P
    fprintf(fp, "CELL_TYPES %d\n", nc);
    for (int c = 0; c < nc; c++)
        fputs("12\n", fp);
    if (with_scalar) {
        fprintf(fp, "POINT_DATA %d\nSCALARS density float 1\nLOOKUP_TABLE default\n", np);
        for (int k = 0; k < SMOKE_NZ; k++)
            for (int j = 0; j < SMOKE_NY; j++)
                for (int i = 0; i < SMOKE_NX; i++)
                    fprintf(fp, "%.6g\n",
                            smoke_density(400.0 * i / (SMOKE_NX - 1), 400.0 * j / (SMOKE_NY - 1),
                                          600.0 * k / (SMOKE_NZ - 1), s));
    }
    return fclose(fp) == 0 ? 0 : -1;
}

/* Writes frames 0..n-1 as dir/smoke_%03d.vtk. 0, or -1. */
static inline int smoke_write_sequence(const char *dir, int n)
{
    char fname[1024];
    for (int f = 0; f < n; f++) {
        snprintf(fname, sizeof fname, "%s/smoke_%03d.vtk", dir, f);
        if (smoke_write_frame(fname, f, n, 1))
            return -1;
    }
    return 0;
}

#endif
