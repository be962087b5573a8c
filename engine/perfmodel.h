/* perfmodel — parallel performance models fitted to measured run times.
 *
 * Pure arithmetic: no I/O, no allocation, no globals; every function is
 * thread safe. Input is a set of (threads, seconds) points of one algorithm
 * on one case; output is a perf_model, two parameters per law:
 *
 *   Green      s(p) = p (R1 - alpha (p - 1)) / R1         t(p) = R1 / s(p)
 *              p_max = (1 + R1/alpha) / 2,  s_max = (1 + R1/alpha)(1 + alpha/R1) / 4
 *   Tom        t(1) = Cn,  t(p) = Cn / p + t_overhead  (p > 1: the overhead
 *              is what adding CPUs costs, so the one-CPU run carries none)
 *   Amdahl     t(p) = T1 (f + (1 - f) / p)               f = serial fraction
 *   Gustafson  s(p) = p - sigma (p - 1)                  t(p) = T1 / s(p)
 *
 * In every law r1 is the model's one-CPU time in seconds and k the law's
 * overhead parameter (Green alpha in seconds, Tom t_overhead in seconds,
 * Amdahl f and Gustafson sigma as fractions). Green's speedup depends only
 * on alpha / R1.
 *
 * Two ways to fit:
 *   perf_fit_report  the report's procedure (chapter 2): R1 = Cn = t(1) and
 *                    alpha = t_overhead = t(2) - t(1)/2, from p = 1 and 2 only.
 *   perf_fit_lsq     least squares over every point, on relative residuals
 *                    ((model - t) / t), so a 16-CPU run counts as much as the
 *                    one-CPU run. Tom and Amdahl are linear (closed form);
 *                    Green and Gustafson are linear in r1 for a fixed k, and
 *                    k is found by a bracketed scan plus golden-section search. */
#ifndef VF_PERFMODEL_H
#define VF_PERFMODEL_H

#include <stddef.h>

#include "err.h"

typedef enum perf_law {
    PERF_GREEN = 0,
    PERF_TOM,
    PERF_AMDAHL,
    PERF_GUSTAFSON,
    PERF_LAW_COUNT
} perf_law;

typedef struct perf_point {
    double p; /* processors (threads), >= 1 */
    double t; /* seconds, > 0 */
} perf_point;

typedef struct perf_model {
    perf_law law;
    double r1; /* one-CPU time of the model, seconds */
    double k;  /* alpha | t_overhead | f | sigma (see the top of this file) */
} perf_model;

/* "green", "tom", "amdahl", "gustafson"; "?" for anything else. */
const char *perf_law_name(perf_law law);

/* The model's time and speedup t(1)/t(p) at p processors. Green's time is
 * +inf past the point where its speedup reaches 0. */
double perf_time(const perf_model *m, double p);
double perf_speedup(const perf_model *m, double p);

/* Green's peak: p_max and s_max from R1 and alpha (m->law must be
 * PERF_GREEN). alpha <= 0 has no peak: both are +inf. */
void perf_green_peak(const perf_model *m, double *p_max, double *s_max);

/* The report's two-point procedure. pts need one point at p = 1 and one at
 * p = 2 (if there are several at the same p, the caller aggregates first:
 * the first one found is used). Fills green (law PERF_GREEN) and tom
 * (PERF_TOM); either may be NULL. VF_ERR_INVALID when p = 1 or 2 is missing
 * or a time is not positive and finite. */
vf_status perf_fit_report(const perf_point *pts, size_t n, perf_model *green, perf_model *tom,
                          vf_err *e);

/* Least-squares fit of one law over all n points (relative residuals; see
 * the top of the file). Needs at least two distinct p (and p = 1 or two
 * distinct p > 1 for Tom). Constraints: Green alpha >= 0 and positive speedup
 * at every measured p; Amdahl f in [0, 1]; Gustafson sigma in [0, 1]; Tom is
 * unconstrained (a negative overhead is a superlinear measurement).
 * VF_ERR_INVALID on too few points or bad values. */
vf_status perf_fit_lsq(perf_law law, const perf_point *pts, size_t n, perf_model *out, vf_err *e);

/* Root mean square of the relative residuals (model - t) / t over the points
 * (0 for n = 0; +inf if the model is infinite at a measured p). */
double perf_rms_rel(const perf_model *m, const perf_point *pts, size_t n);

#endif
