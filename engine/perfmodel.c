/* perfmodel — Green's, Tom's, Amdahl's and Gustafson's laws, fitted two ways.
 *
 * The report (chapter 2) identified both of its models from the 1- and
 * 2-CPU runs alone: R1 = Cn = t(1) and alpha = t_overhead = t(2) - t(1)/2
 * (Table 2.4's alpha column is Tom's overhead: 196.18 - 388.65/2 = 1.855).
 * perf_fit_report repeats exactly that. perf_fit_lsq uses every point.
 *
 * Why relative residuals: run times of one case span more than a factor of
 * ten between 1 and 16 CPUs, and absolute least squares would let the
 * one-CPU point decide everything; the scaling laws are about ratios.
 *
 * Nothing here allocates or keeps state; all functions are reentrant. */
#include "perfmodel.h"

#include <math.h>

const char *perf_law_name(perf_law law)
{
    switch (law) {
    case PERF_GREEN: return "green";
    case PERF_TOM: return "tom";
    case PERF_AMDAHL: return "amdahl";
    case PERF_GUSTAFSON: return "gustafson";
    default: return "?";
    }
}

double perf_time(const perf_model *m, double p)
{
    switch (m->law) {
    case PERF_GREEN: {
        double s = p * (1.0 - (m->k / m->r1) * (p - 1.0));
        return s > 0.0 ? m->r1 / s : INFINITY;
    }
    case PERF_TOM:
        return p <= 1.0 ? m->r1 : m->r1 / p + m->k;
    case PERF_AMDAHL:
        return m->r1 * (m->k + (1.0 - m->k) / p);
    case PERF_GUSTAFSON: {
        double s = p - m->k * (p - 1.0);
        return s > 0.0 ? m->r1 / s : INFINITY;
    }
    default:
        return NAN;
    }
}

double perf_speedup(const perf_model *m, double p)
{
    return perf_time(m, 1.0) / perf_time(m, p);
}

void perf_green_peak(const perf_model *m, double *p_max, double *s_max)
{
    if (!(m->k > 0.0) || !(m->r1 > 0.0)) {
        *p_max = INFINITY;
        *s_max = INFINITY;
        return;
    }
    double x = m->r1 / m->k;
    *p_max = 0.5 * (1.0 + x);
    *s_max = 0.25 * (1.0 + x) * (1.0 + 1.0 / x);
}

static int valid_points(const perf_point *pts, size_t n, vf_err *e)
{
    if (!pts || n == 0) {
        err_set(e, VF_ERR_INVALID, "no measurements");
        return 0;
    }
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(pts[i].p) || pts[i].p < 1.0) {
            err_set(e, VF_ERR_INVALID, "processor count %g is not >= 1", pts[i].p);
            return 0;
        }
        if (!isfinite(pts[i].t) || !(pts[i].t > 0.0)) {
            err_set(e, VF_ERR_INVALID, "time %g at p=%g is not a positive number", pts[i].t,
                    pts[i].p);
            return 0;
        }
    }
    return 1;
}

vf_status perf_fit_report(const perf_point *pts, size_t n, perf_model *green, perf_model *tom,
                          vf_err *e)
{
    if (!valid_points(pts, n, e))
        return VF_ERR_INVALID;
    double t1 = NAN, t2 = NAN;
    for (size_t i = 0; i < n; i++) {
        if (pts[i].p == 1.0 && isnan(t1))
            t1 = pts[i].t;
        else if (pts[i].p == 2.0 && isnan(t2))
            t2 = pts[i].t;
    }
    if (isnan(t1) || isnan(t2))
        return err_set(e, VF_ERR_INVALID,
                       "the report's procedure needs runs at 1 and at 2 threads");
    /* Tom: Cn/1 = t1, and t2 = Cn/2 + t_overhead. Green's alpha is the same
     * number in the report (Table 2.4 lists 1.85 for VTM = 1.855). */
    double over = t2 - t1 / 2.0;
    if (green)
        *green = (perf_model){.law = PERF_GREEN, .r1 = t1, .k = over};
    if (tom)
        *tom = (perf_model){.law = PERF_TOM, .r1 = t1, .k = over};
    return VF_OK;
}

/* Weighted linear least squares for t ~ a x1 + b x2 on relative residuals:
 * minimise sum (a u + b v - 1)^2 with u = x1 / t, v = x2 / t. */
typedef struct lin2 {
    double suu, suv, svv, su, sv;
} lin2;

static void lin2_add(lin2 *l, double x1, double x2, double t)
{
    double u = x1 / t, v = x2 / t;
    l->suu += u * u;
    l->suv += u * v;
    l->svv += v * v;
    l->su += u;
    l->sv += v;
}

static int lin2_solve(const lin2 *l, double *a, double *b)
{
    double det = l->suu * l->svv - l->suv * l->suv;
    if (!(fabs(det) > 1e-12 * l->suu * l->svv))
        return -1;
    *a = (l->su * l->svv - l->sv * l->suv) / det;
    *b = (l->sv * l->suu - l->su * l->suv) / det;
    return 0;
}

/* Shape of the one-parameter families: t(p) = r1 * g(p, c). */
static double shape(perf_law law, double p, double c)
{
    double s = law == PERF_GREEN ? p * (1.0 - c * (p - 1.0)) : p - c * (p - 1.0);
    return s > 0.0 ? 1.0 / s : INFINITY;
}

/* For a fixed c the best r1 is closed form; returns the residual sum of
 * squares and stores r1. */
static double profile(perf_law law, const perf_point *pts, size_t n, double c, double *r1)
{
    double sw = 0.0, sww = 0.0;
    for (size_t i = 0; i < n; i++) {
        double w = shape(law, pts[i].p, c) / pts[i].t;
        if (!isfinite(w))
            return INFINITY;
        sw += w;
        sww += w * w;
    }
    *r1 = sw / sww;
    double ss = 0.0;
    for (size_t i = 0; i < n; i++) {
        double d = *r1 * shape(law, pts[i].p, c) / pts[i].t - 1.0;
        ss += d * d;
    }
    return ss;
}

/* Minimises profile() over c in [lo, hi]: a uniform scan finds the basin
 * (the objective need not be convex in c), golden-section search polishes it.
 * Deterministic: same points, same answer. */
static double search_c(perf_law law, const perf_point *pts, size_t n, double lo, double hi)
{
    enum { SCAN = 2000, GOLDEN = 200 };
    double r1, best = INFINITY;
    int bi = 0;
    for (int i = 0; i <= SCAN; i++) {
        double c = lo + (hi - lo) * i / SCAN;
        double j = profile(law, pts, n, c, &r1);
        if (j < best) {
            best = j;
            bi = i;
        }
    }
    double a = lo + (hi - lo) * (bi > 0 ? bi - 1 : 0) / SCAN;
    double b = lo + (hi - lo) * (bi < SCAN ? bi + 1 : SCAN) / SCAN;
    const double g = 0.6180339887498949;
    double x1 = b - g * (b - a), x2 = a + g * (b - a);
    double f1 = profile(law, pts, n, x1, &r1), f2 = profile(law, pts, n, x2, &r1);
    for (int it = 0; it < GOLDEN && b - a > 1e-15 * (1.0 + fabs(a)); it++) {
        if (f1 <= f2) {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = profile(law, pts, n, x1, &r1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = profile(law, pts, n, x2, &r1);
        }
    }
    double c = f1 <= f2 ? x1 : x2;
    double cbest = lo + (hi - lo) * bi / SCAN;
    return profile(law, pts, n, c, &r1) <= best ? c : cbest;
}

vf_status perf_fit_lsq(perf_law law, const perf_point *pts, size_t n, perf_model *out, vf_err *e)
{
    if (!valid_points(pts, n, e))
        return VF_ERR_INVALID;
    double pmin = pts[0].p, pmax = pts[0].p;
    for (size_t i = 1; i < n; i++) {
        pmin = fmin(pmin, pts[i].p);
        pmax = fmax(pmax, pts[i].p);
    }
    if (pmin == pmax)
        return err_set(e, VF_ERR_INVALID,
                       "a least-squares fit needs runs at two or more thread counts");
    out->law = law;
    switch (law) {
    case PERF_TOM: {
        lin2 l = {0};
        for (size_t i = 0; i < n; i++)
            lin2_add(&l, 1.0 / pts[i].p, pts[i].p > 1.0 ? 1.0 : 0.0, pts[i].t);
        if (lin2_solve(&l, &out->r1, &out->k))
            return err_set(e, VF_ERR_INVALID,
                           "Tom's model needs a 1-thread run or two thread counts above 1");
        return VF_OK;
    }
    case PERF_AMDAHL: {
        /* t = s + q / p with s = T1 f, q = T1 (1 - f), both >= 0. */
        lin2 l = {0};
        for (size_t i = 0; i < n; i++)
            lin2_add(&l, 1.0, 1.0 / pts[i].p, pts[i].t);
        double s, q;
        if (lin2_solve(&l, &s, &q))
            return err_set(e, VF_ERR_INVALID, "Amdahl's law: degenerate thread counts");
        if (s < 0.0) { /* superlinear data: best with no serial part */
            s = 0.0;
            q = l.sv / l.svv;
        } else if (q < 0.0) {
            q = 0.0;
            s = l.su / l.suu;
        }
        out->r1 = s + q;
        out->k = s / (s + q);
        return VF_OK;
    }
    case PERF_GREEN: {
        /* c = alpha / R1 in [0, 1/(pmax - 1)): speedup stays positive at every
         * measured p. */
        double hi = (1.0 / (pmax - 1.0)) * (1.0 - 1e-9);
        double c = search_c(law, pts, n, 0.0, hi), r1;
        profile(law, pts, n, c, &r1);
        out->r1 = r1;
        out->k = c * r1;
        return VF_OK;
    }
    case PERF_GUSTAFSON: {
        double c = search_c(law, pts, n, 0.0, 1.0), r1;
        profile(law, pts, n, c, &r1);
        out->r1 = r1;
        out->k = c;
        return VF_OK;
    }
    default:
        return err_set(e, VF_ERR_INVALID, "unknown model %d", (int)law);
    }
}

double perf_rms_rel(const perf_model *m, const perf_point *pts, size_t n)
{
    if (n == 0)
        return 0.0;
    double ss = 0.0;
    for (size_t i = 0; i < n; i++) {
        double d = (perf_time(m, pts[i].p) - pts[i].t) / pts[i].t;
        ss += d * d;
    }
    return sqrt(ss / (double)n);
}
