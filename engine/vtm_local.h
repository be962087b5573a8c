/* vtm_local — what the two halves of volume texture modeling share: vtm.c
 * (plan, tile geometry, grid, ranges, measure, the voxelize driver) and
 * vtm_fill.c (colours and the column fill, hard and splatted). Not for other
 * modules. */
#ifndef VF_VTM_LOCAL_H
#define VF_VTM_LOCAL_H

#include "vtm.h"

#include <math.h>
#include <stdint.h>

/* SIMD: SSE2 (baseline on x86-64) and AVX2 (picked at run time) paths do the
 * same IEEE operations in the same order as the portable code, so every path
 * writes the same bits. VTM_NO_SIMD / VTM_NO_AVX2 force the others (tests). */
#if defined(__SSE2__) && !defined(VTM_NO_SIMD)
#define VTM_SSE2 1
#include <emmintrin.h>
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(VTM_NO_AVX2)
#define VTM_AVX2 1
#include <immintrin.h>
#define VTM_AVX2_FN __attribute__((target("avx2")))
#endif
#endif

/* Exact floor and ceil for |x| < 2^31 (heights stay below 2^29 voxels, checked
 * in vtm_plan_init). The libm calls cost more than the rest of a column. */
static inline int ifloor(double x)
{
    int i = (int)x;
    return i > x ? i - 1 : i;
}
static inline int iceil(double x)
{
    int i = (int)x;
    return i < x ? i + 1 : i;
}

/* x / d with d fixed. A power of two divides exactly as a multiply by its
 * reciprocal (both round the same real number), so that case skips the
 * divider; any other d divides. Results are identical either way. */
typedef struct divisor {
    double d, inv;
    int pow2;
} divisor;

static inline divisor divisor_of(double d)
{
    int ex;
    divisor q = {d, 1.0 / d, 0};
    q.pow2 = isfinite(d) && d > 0 && frexp(d, &ex) == 0.5 && isfinite(q.inv) && q.inv != 0;
    return q;
}

static inline double div_by(double x, const divisor *q)
{
    return q->pow2 ? x * q->inv : x / q->d;
}

typedef struct row_stat {
    int lo_min, hi_max;
    long long edge_n;
    long long edge_hi_sum;
    long long inner_sum;
} row_stat;

/* Dense measure: raw level heights of one level row over the apron windows. */
typedef struct hstat {
    double mn1;    /* min over the tile dilated by R + 1 posts */
    double mn, mx; /* min, max over the tile dilated by R posts (+-inf outside) */
} hstat;

#define FILL_BAND 8   /* splat: tile rows per fill job (profile rows are reused) */
#define DENSE_BAND 16 /* dense hard fill: tile rows per fill job (hv rows are reused) */

/* doubles per ring row: gw and a padding the SIMD pairs may read, 64-byte rows */
static inline int ring_stride(int gw)
{
    return (gw + 8 + 7) & ~7;
}

/* Everything the jobs of one tile share. Read-only during a phase except the
 * rows/columns each job owns. */
typedef struct tile_ctx {
    const vtm_plan *pl;
    int col0, j0, nx, ny, A, gw, gh, R;
    int z0, nz;
    int pw;          /* splat: profile doubles per post, 2R + 2 */
    double *grid;    /* gw * gh, hv in voxel units; row gy = level row j0 - A + gy */
    int *wrows;      /* per worker: 3 * gw ints (vertical window passes) */
    int *wcols;      /* per worker: 3 * nx ints (lo, blo, bhi of one tile row) */
    double *wband;   /* per worker: 2 * (nz + pw + 2) doubles (splat accumulators) */
    double *wprof;   /* per worker: (2R + 1) grid rows * gw * pw doubles (profile ring) */
    int *wplo;       /* per worker: (2R + 1) * gw: global k of each profile's entry 0 */
    double *wring;   /* dense hard fill, per worker: 3 hv rows of ring_stride(gw) */
    row_stat *stats; /* thin measure: one per tile row */
    hstat *hst;      /* dense measure: one per level row of the dilated tile */
    int hJ0, hJR0, hJR1, hI[4]; /* dense measure: row and column ranges */
    volume *v;
    divisor dz, dx2, dy2, vscale, hrange, seg[4]; /* colour and grid divisors */
    double rt[4][8]; /* ramp segment s: stop, width, colour at the stop, colour change */
    double rq[8][4]; /* rt transposed: quantity q of segments 0..3 */
    int avx2;        /* the CPU runs the AVX2 paths */
    double pk[2 * VTM_MAX_RADIUS + 3];            /* P at integer knots m = -R-1 .. R+1 */
    double wt[(2 * VTM_MAX_RADIUS + 1) * (2 * VTM_MAX_RADIUS + 1)]; /* g(u) g(v) */
} tile_ctx;

/* vtm.c: grid row gy (level row j0 - A + gy, clamped) into row[0 .. gw). */
void vtm_grid_row(const tile_ctx *t, int gy, double *row);

/* vtm.c: the lo, blo, bhi bounds of tile row j in worker's scratch. */
void vtm_row_ranges(const tile_ctx *t, int j, uint32_t worker, int **lo_out, int **blo_out,
                    int **bhi_out);

/* vtm_fill.c: the colour ramp and divisors of t. */
void vtm_colour_init(tile_ctx *t);

/* vtm_fill.c: pool job jj of the fill (a band of tile rows). */
void vtm_fill_job(void *c, uint32_t jj, uint32_t worker);

#endif
