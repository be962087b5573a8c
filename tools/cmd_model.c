/* cmd_model — `vfly model FILE.csv [--fit report|lsq] [--plot DIR]`.
 *
 * Reads `algorithm,case,threads,seconds` rows (extra columns are ignored,
 * `#` lines are comments), fits the performance laws of engine/perfmodel.h
 * to every (algorithm, case) and prints, in the order cases first appear:
 *
 *   green ALG CASE R1=… alpha=… p_max=… s_max=…
 *   tom ALG CASE p=P predicted=SECONDS        for P in 4 8 12 16 32 64
 *
 * then Markdown tables like the report's Tables 2.4 and 2.5 (with the
 * measured times and the prediction error where a P was measured) and a
 * comparison of Green, Tom, Amdahl and Gustafson by residual. Numbers in the
 * contract lines carry 8 significant digits (at least two decimals); the
 * tables round. With --fit report the tables truncate to two decimals, as the
 * report printed its figures, so they compare digit for digit.
 *
 * Several rows at the same (algorithm, case, threads) are repeats: their
 * median is the time at that thread count. When the header has an
 * `oversubscribed` column (vfly bench writes one), rows with 1 there are
 * left out: more threads than CPUs measures the scheduler, not the
 * algorithm.
 *
 * --plot DIR writes DIR/speedup.dat and DIR/speedup.gp (speedup against p,
 * measured and both models) and, when gnuplot is installed, runs it to make
 * DIR/speedup-ALG-CASE.png and .svg.
 *
 * Memory: one tool arena (cli_arena_init); the CSV is mapped, names point
 * into the mapping. */
#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "arena.h"
#include "cli.h"
#include "perfmodel.h"
#include "plat.h"

int cmd_model(int argc, char **argv);

enum { MAX_CASES = 4096, HASH_SLOTS = 8192, MAX_NAME = 64, MAX_FIELDS = 16 };

static const int predict_p[] = {4, 8, 12, 16, 32, 64};
#define NPRED ((int)(sizeof predict_p / sizeof predict_p[0]))

typedef struct text {
    const char *s;
    size_t n;
} text;

typedef struct row {
    uint32_t group;
    double p, t;
} row;

typedef struct group {
    text alg, cas;
    size_t count;       /* rows */
    perf_point *pts;    /* aggregated: one per distinct p, ascending */
    size_t n;
    perf_model green, tom;                /* from the chosen fit */
    perf_model lsq[PERF_LAW_COUNT];       /* least squares, for the comparison */
    double rms[PERF_LAW_COUNT];
} group;

typedef struct model_run {
    const char *path;
    arena *a;
    row *rows;
    size_t nrows;
    group *groups;
    size_t ngroups;
    int32_t *slots; /* hash of (alg, case) -> group index, -1 empty */
    int report;
    int over_col;       /* index of an `oversubscribed` column, -1 if none */
    size_t over_rows;   /* rows skipped because they were oversubscribed */
} model_run;

/* ---- CSV ------------------------------------------------------------------ */

static text trim(const char *s, size_t n)
{
    while (n && (s[0] == ' ' || s[0] == '\t')) {
        s++;
        n--;
    }
    while (n && (s[n - 1] == ' ' || s[n - 1] == '\t' || s[n - 1] == '\r'))
        n--;
    return (text){s, n};
}

static int text_eq(text a, const char *lit)
{
    size_t n = strlen(lit);
    return a.n == n && memcmp(a.s, lit, n) == 0;
}

/* Splits line into up to max comma-separated fields; returns the count. */
static int split(text line, text *f, int max)
{
    int k = 0;
    size_t start = 0;
    for (size_t i = 0; i <= line.n; i++) {
        if (i == line.n || line.s[i] == ',') {
            if (k < max)
                f[k] = trim(line.s + start, i - start);
            k++;
            start = i + 1;
        }
    }
    return k;
}

static int fail_line(const model_run *m, size_t lineno, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static int fail_line(const model_run *m, size_t lineno, const char *fmt, ...)
{
    char msg[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return cli_fail("%s: line %zu: %s", m->path, lineno, msg);
}

static int valid_name(text t)
{
    if (t.n == 0 || t.n > MAX_NAME)
        return 0;
    for (size_t i = 0; i < t.n; i++) {
        unsigned char c = (unsigned char)t.s[i];
        if (c <= ' ' || c == 0x7f || c == '"')
            return 0;
    }
    return 1;
}

static int parse_double(text t, double *out)
{
    char buf[64];
    if (t.n == 0 || t.n >= sizeof buf)
        return -1;
    memcpy(buf, t.s, t.n);
    buf[t.n] = 0;
    char *end;
    errno = 0;
    *out = strtod(buf, &end);
    return errno || *end || !isfinite(*out) ? -1 : 0;
}

static int parse_threads(text t, double *out)
{
    if (t.n == 0 || t.n > 6)
        return -1;
    long v = 0;
    for (size_t i = 0; i < t.n; i++) {
        if (t.s[i] < '0' || t.s[i] > '9')
            return -1;
        v = v * 10 + (t.s[i] - '0');
    }
    if (v < 1 || v > 65536)
        return -1;
    *out = (double)v;
    return 0;
}

static uint32_t hash_names(text a, text b)
{
    uint32_t h = 2166136261u;
    for (size_t i = 0; i < a.n; i++)
        h = (h ^ (unsigned char)a.s[i]) * 16777619u;
    h = (h ^ 0xffu) * 16777619u;
    for (size_t i = 0; i < b.n; i++)
        h = (h ^ (unsigned char)b.s[i]) * 16777619u;
    return h;
}

static int same(text a, text b)
{
    return a.n == b.n && memcmp(a.s, b.s, a.n) == 0;
}

/* Group index of (alg, cas), creating it; -1 when there are too many. */
static int32_t group_of(model_run *m, text alg, text cas)
{
    uint32_t h = hash_names(alg, cas) & (HASH_SLOTS - 1);
    for (;;) {
        int32_t g = m->slots[h];
        if (g < 0)
            break;
        if (same(m->groups[g].alg, alg) && same(m->groups[g].cas, cas))
            return g;
        h = (h + 1) & (HASH_SLOTS - 1);
    }
    if (m->ngroups >= MAX_CASES)
        return -1;
    int32_t g = (int32_t)m->ngroups++;
    memset(&m->groups[g], 0, sizeof m->groups[g]);
    m->groups[g].alg = alg;
    m->groups[g].cas = cas;
    m->slots[h] = g;
    return g;
}

static int parse_csv(model_run *m, const char *data, size_t size)
{
    size_t lines = 1;
    for (size_t i = 0; i < size; i++)
        lines += data[i] == '\n';
    m->rows = arena_push_array(m->a, lines, sizeof *m->rows, 8);
    m->groups = arena_push_array(m->a, MAX_CASES, sizeof *m->groups, 8);
    m->slots = arena_push_array(m->a, HASH_SLOTS, sizeof *m->slots, 8);
    if (!m->rows || !m->groups || !m->slots)
        return cli_fail("%s: out of memory", m->path);
    memset(m->slots, 0xff, HASH_SLOTS * sizeof *m->slots);

    size_t pos = 0, lineno = 0;
    if (size >= 3 && memcmp(data, "\xEF\xBB\xBF", 3) == 0)
        pos = 3;
    int have_header = 0;
    while (pos < size) {
        size_t end = pos;
        while (end < size && data[end] != '\n')
            end++;
        lineno++;
        text line = trim(data + pos, end - pos);
        pos = end + 1;
        if (line.n == 0 || line.s[0] == '#')
            continue;
        for (size_t i = 0; i < line.n; i++)
            if (line.s[i] == 0)
                return fail_line(m, lineno, "NUL byte in a text file");
        text f[MAX_FIELDS];
        int k = split(line, f, MAX_FIELDS);
        if (!have_header) {
            if (k < 4 || !text_eq(f[0], "algorithm") || !text_eq(f[1], "case") ||
                !text_eq(f[2], "threads") || !text_eq(f[3], "seconds"))
                return fail_line(m, lineno,
                                 "expected the header algorithm,case,threads,seconds");
            m->over_col = -1;
            for (int c = 4; c < k && c < MAX_FIELDS; c++)
                if (text_eq(f[c], "oversubscribed"))
                    m->over_col = c;
            have_header = 1;
            continue;
        }
        if (k < 4)
            return fail_line(m, lineno, "expected 4 fields (algorithm,case,threads,seconds), got %d",
                             k);
        if (!valid_name(f[0]) || !valid_name(f[1]))
            return fail_line(m, lineno,
                             "algorithm and case must be 1 to %d characters without spaces "
                             "or quotes",
                             MAX_NAME);
        row r;
        if (parse_threads(f[2], &r.p))
            return fail_line(m, lineno, "threads must be an integer from 1 to 65536, got '%.*s'",
                             (int)(f[2].n > 32 ? 32 : f[2].n), f[2].s);
        if (parse_double(f[3], &r.t) || !(r.t > 0.0))
            return fail_line(m, lineno, "seconds must be a positive number, got '%.*s'",
                             (int)(f[3].n > 32 ? 32 : f[3].n), f[3].s);
        /* more threads than CPUs measures the scheduler, not the algorithm */
        if (m->over_col >= 0 && m->over_col < k && text_eq(f[m->over_col], "1")) {
            m->over_rows++;
            continue;
        }
        int32_t g = group_of(m, f[0], f[1]);
        if (g < 0)
            return fail_line(m, lineno, "more than %d (algorithm, case) pairs", MAX_CASES);
        r.group = (uint32_t)g;
        m->groups[g].count++;
        m->rows[m->nrows++] = r;
    }
    if (!have_header)
        return cli_fail("%s: no header line algorithm,case,threads,seconds", m->path);
    if (m->nrows == 0)
        return cli_fail("%s: no measurements after the header%s", m->path,
                        m->over_rows ? " (all marked oversubscribed)" : "");
    return 0;
}

static int cmp_point(const void *pa, const void *pb)
{
    const perf_point *a = pa, *b = pb;
    if (a->p != b->p)
        return a->p < b->p ? -1 : 1;
    return a->t < b->t ? -1 : a->t > b->t;
}

/* Per group: sort by (p, t), collapse repeats into their median. */
static int aggregate(model_run *m)
{
    for (size_t g = 0; g < m->ngroups; g++) {
        group *gr = &m->groups[g];
        gr->pts = arena_push_array(m->a, gr->count, sizeof *gr->pts, 8);
        if (!gr->pts)
            return cli_fail("%s: out of memory", m->path);
    }
    for (size_t i = 0; i < m->nrows; i++) {
        group *gr = &m->groups[m->rows[i].group];
        gr->pts[gr->n++] = (perf_point){m->rows[i].p, m->rows[i].t};
    }
    for (size_t g = 0; g < m->ngroups; g++) {
        group *gr = &m->groups[g];
        qsort(gr->pts, gr->n, sizeof *gr->pts, cmp_point);
        size_t out = 0;
        for (size_t i = 0; i < gr->n;) {
            size_t j = i;
            while (j < gr->n && gr->pts[j].p == gr->pts[i].p)
                j++;
            size_t c = j - i;
            double med = c % 2 ? gr->pts[i + c / 2].t
                               : 0.5 * (gr->pts[i + c / 2 - 1].t + gr->pts[i + c / 2].t);
            gr->pts[out++] = (perf_point){gr->pts[i].p, med};
            i = j;
        }
        gr->n = out;
    }
    return 0;
}

static int fit_all(model_run *m)
{
    for (size_t g = 0; g < m->ngroups; g++) {
        group *gr = &m->groups[g];
        vf_err e;
        err_clear(&e);
        vf_status st = VF_OK;
        if (m->report) {
            st = perf_fit_report(gr->pts, gr->n, &gr->green, &gr->tom, &e);
        } else {
            st = perf_fit_lsq(PERF_GREEN, gr->pts, gr->n, &gr->green, &e);
            if (st == VF_OK)
                st = perf_fit_lsq(PERF_TOM, gr->pts, gr->n, &gr->tom, &e);
        }
        for (int l = 0; st == VF_OK && l < PERF_LAW_COUNT; l++) {
            if (gr->n < 2) { /* the comparison needs two thread counts */
                gr->rms[l] = NAN;
                continue;
            }
            st = perf_fit_lsq((perf_law)l, gr->pts, gr->n, &gr->lsq[l], &e);
            gr->rms[l] = perf_rms_rel(&gr->lsq[l], gr->pts, gr->n);
        }
        if (st != VF_OK)
            return cli_fail("%s: %.*s %.*s: %s", m->path, (int)gr->alg.n, gr->alg.s,
                            (int)gr->cas.n, gr->cas.s, e.msg);
    }
    return 0;
}

/* ---- number formatting ------------------------------------------------------ */

/* 8 significant digits, at least two decimals, trailing zeros trimmed to two:
 * 105.25741, 1.855, 388.65, 0.0012345678. */
static const char *num(char *buf, size_t cap, double x)
{
    if (!isfinite(x)) {
        snprintf(buf, cap, "%s", isnan(x) ? "nan" : x > 0 ? "inf" : "-inf");
        return buf;
    }
    double ax = fabs(x);
    int mag = ax > 0.0 ? (int)floor(log10(ax)) : 0; /* 10^mag <= ax */
    int dec = 7 - mag;
    if (dec < 2)
        dec = 2;
    if (dec > 17)
        dec = 17;
    snprintf(buf, cap, "%.*f", dec, x);
    char *dot = strchr(buf, '.');
    if (dot) {
        char *last = buf + strlen(buf) - 1;
        while (last > dot + 2 && *last == '0')
            *last-- = 0;
    }
    return buf;
}

/* Table cell for seconds and other values: two decimals from 1 up, three
 * significant digits below; truncated toward zero in report mode. */
static const char *cell(char *buf, size_t cap, double x, int truncate)
{
    if (!isfinite(x)) {
        snprintf(buf, cap, "%s", isnan(x) ? "–" : "∞");
        return buf;
    }
    if (fabs(x) >= 1.0 || x == 0.0) {
        if (truncate) /* tiny bias: 31.88 is stored as 31.879999… */
            x = (x < 0 ? -1.0 : 1.0) * floor(fabs(x) * 100.0 + 1e-6) / 100.0;
        snprintf(buf, cap, "%.2f", x);
    } else {
        snprintf(buf, cap, "%.3g", x);
    }
    return buf;
}

/* ---- output ------------------------------------------------------------------ */

static const perf_point *measured_at(const group *gr, double p)
{
    for (size_t i = 0; i < gr->n; i++)
        if (gr->pts[i].p == p)
            return &gr->pts[i];
    return NULL;
}

static void print_lines(const model_run *m)
{
    char a[40], b[40], c[40], d[40];
    for (size_t g = 0; g < m->ngroups; g++) {
        const group *gr = &m->groups[g];
        double pm, sm;
        perf_green_peak(&gr->green, &pm, &sm);
        printf("green %.*s %.*s R1=%s alpha=%s p_max=%s s_max=%s\n", (int)gr->alg.n, gr->alg.s,
               (int)gr->cas.n, gr->cas.s, num(a, sizeof a, gr->green.r1),
               num(b, sizeof b, gr->green.k), num(c, sizeof c, pm), num(d, sizeof d, sm));
        for (int i = 0; i < NPRED; i++)
            printf("tom %.*s %.*s p=%d predicted=%s\n", (int)gr->alg.n, gr->alg.s,
                   (int)gr->cas.n, gr->cas.s, predict_p[i],
                   num(a, sizeof a, perf_time(&gr->tom, predict_p[i])));
    }
}

static void print_tables(const model_run *m)
{
    char a[40], b[40], c[40], d[40], f[40];
    int tr = m->report;
    const char *how = m->report
                          ? "the report's procedure: R1 = Cn = t(1), alpha = t_overhead = "
                            "t(2) - t(1)/2; figures truncated to two decimals as the report "
                            "printed them"
                          : "least squares over every measured p (relative residuals)";

    if (m->over_rows)
        printf("\nIgnored %zu rows marked oversubscribed (more threads than CPUs).\n",
               m->over_rows);
    printf("\n## Green's model (like the report's Table 2.4)\n\nFit: %s.\n\n", how);
    printf("| algorithm | case | R1 (s) | R2 (s) | alpha (s) | p_max | s_max |\n");
    printf("| --- | --- | ---: | ---: | ---: | ---: | ---: |\n");
    for (size_t g = 0; g < m->ngroups; g++) {
        const group *gr = &m->groups[g];
        const perf_point *two = measured_at(gr, 2.0);
        double pm, sm;
        perf_green_peak(&gr->green, &pm, &sm);
        char pmax[40];
        if (isfinite(pm))
            snprintf(pmax, sizeof pmax, "%.0f", pm);
        else
            snprintf(pmax, sizeof pmax, "∞");
        printf("| %.*s | %.*s | %s | %s | %s | %s | %s |\n", (int)gr->alg.n, gr->alg.s,
               (int)gr->cas.n, gr->cas.s, cell(a, sizeof a, gr->green.r1, tr),
               cell(b, sizeof b, two ? two->t : NAN, tr), cell(c, sizeof c, gr->green.k, tr),
               pmax, cell(d, sizeof d, sm, tr));
    }

    printf("\n## Tom's model (like the report's Table 2.5)\n\n"
           "Predicted seconds T(p) = Cn/p + t_overhead; measured where the CSV has that p; "
           "error = (predicted - measured) / measured.\n\n");
    printf("| algorithm | case | Cn (s) | t_overhead (s) | row |");
    for (int i = 0; i < NPRED; i++)
        printf(" %d |", predict_p[i]);
    printf("\n| --- | --- | ---: | ---: | --- |");
    for (int i = 0; i < NPRED; i++)
        printf(" ---: |");
    printf("\n");
    for (size_t g = 0; g < m->ngroups; g++) {
        const group *gr = &m->groups[g];
        printf("| %.*s | %.*s | %s | %s | predicted |", (int)gr->alg.n, gr->alg.s,
               (int)gr->cas.n, gr->cas.s, cell(a, sizeof a, gr->tom.r1, tr),
               cell(b, sizeof b, gr->tom.k, tr));
        for (int i = 0; i < NPRED; i++)
            printf(" %s |", cell(a, sizeof a, perf_time(&gr->tom, predict_p[i]), tr));
        int any = 0;
        for (int i = 0; i < NPRED; i++)
            any |= measured_at(gr, predict_p[i]) != NULL;
        printf("\n");
        if (!any)
            continue;
        printf("| | | | | measured |");
        for (int i = 0; i < NPRED; i++) {
            const perf_point *pt = measured_at(gr, predict_p[i]);
            printf(" %s |", pt ? cell(a, sizeof a, pt->t, tr) : "");
        }
        printf("\n| | | | | error |");
        for (int i = 0; i < NPRED; i++) {
            const perf_point *pt = measured_at(gr, predict_p[i]);
            if (pt)
                printf(" %+.1f%% |", 100.0 * (perf_time(&gr->tom, predict_p[i]) - pt->t) / pt->t);
            else
                printf(" |");
        }
        printf("\n");
    }

    printf("\n## Which law fits best\n\n"
           "Every law fitted by least squares over all measured p (two parameters each); "
           "rms = root mean square of (model - measured) / measured. Amdahl: "
           "T(p) = T1 (f + (1 - f)/p). Gustafson: s(p) = p - sigma (p - 1).\n\n");
    printf("| algorithm | case | points | Green rms | Tom rms | Amdahl f | Amdahl rms | "
           "Gustafson sigma | Gustafson rms | best |\n");
    printf("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |\n");
    int wins[PERF_LAW_COUNT] = {0};
    for (size_t g = 0; g < m->ngroups; g++) {
        const group *gr = &m->groups[g];
        printf("| %.*s | %.*s | %zu |", (int)gr->alg.n, gr->alg.s, (int)gr->cas.n, gr->cas.s,
               gr->n);
        if (gr->n < 2) {
            printf(" – | – | – | – | – | – | needs two thread counts |\n");
            continue;
        }
        int best = 0;
        for (int l = 1; l < PERF_LAW_COUNT; l++)
            if (gr->rms[l] < gr->rms[best])
                best = l;
        wins[best]++;
        snprintf(a, sizeof a, "%.2f%%", 100.0 * gr->rms[PERF_GREEN]);
        snprintf(b, sizeof b, "%.2f%%", 100.0 * gr->rms[PERF_TOM]);
        snprintf(c, sizeof c, "%.2f%%", 100.0 * gr->rms[PERF_AMDAHL]);
        snprintf(d, sizeof d, "%.2f%%", 100.0 * gr->rms[PERF_GUSTAFSON]);
        snprintf(f, sizeof f, "%.4f", gr->lsq[PERF_AMDAHL].k);
        printf(" %s | %s | %s | %s | %.4f | %s | %s |\n", a, b, f, c, gr->lsq[PERF_GUSTAFSON].k, d,
               perf_law_name((perf_law)best));
    }
    printf("\nBest by residual:");
    for (int l = 0; l < PERF_LAW_COUNT; l++)
        printf(" %s %d%s", perf_law_name((perf_law)l), wins[l], l + 1 < PERF_LAW_COUNT ? "," : "");
    printf(" (of %zu cases).\n", m->ngroups);
}

/* ---- plots ------------------------------------------------------------------- */

typedef struct sbuf {
    char *s;
    size_t n, cap;
    int overflow;
} sbuf;

static void sb_printf(sbuf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void sb_printf(sbuf *b, const char *fmt, ...)
{
    if (b->overflow)
        return;
    va_list ap;
    va_start(ap, fmt);
    int k = vsnprintf(b->s + b->n, b->cap - b->n, fmt, ap);
    va_end(ap);
    if (k < 0 || (size_t)k >= b->cap - b->n)
        b->overflow = 1;
    else
        b->n += (size_t)k;
}

static void safe_name(char *out, size_t cap, text alg, text cas)
{
    size_t k = 0;
    for (int part = 0; part < 2; part++) {
        text t = part ? cas : alg;
        if (part && k + 1 < cap)
            out[k++] = '-';
        for (size_t i = 0; i < t.n && k + 1 < cap; i++) {
            unsigned char c = (unsigned char)t.s[i];
            out[k++] = (char)(isalnum(c) || c == '.' || c == '_' || c == '-' ? c : '_');
        }
    }
    out[k] = 0;
}

static int have_gnuplot(void)
{
    const char *path = getenv("PATH");
    if (!path)
        return 0;
    char buf[PATH_MAX];
    for (const char *p = path; *p;) {
        const char *q = strchr(p, ':');
        size_t len = q ? (size_t)(q - p) : strlen(p);
        if (len > 0 && len + 9 < sizeof buf) {
            memcpy(buf, p, len);
            memcpy(buf + len, "/gnuplot", 9);
            if (access(buf, X_OK) == 0)
                return 1;
        }
        if (!q)
            break;
        p = q + 1;
    }
    return 0;
}

static int write_plots(const model_run *m, const char *dir)
{
    vf_err e;
    err_clear(&e);
    if (plat_mkdir_p(dir, &e) != VF_OK)
        return cli_fail_err(&e);
    size_t cap = (size_t)64 << 20;
    sbuf dat = {arena_push(m->a, cap, 64), 0, cap, 0};
    sbuf gp = {arena_push(m->a, cap, 64), 0, cap, 0};
    if (!dat.s || !gp.s)
        return cli_fail("%s: out of memory for the plot files", dir);

    sb_printf(&dat, "# vfly model %s (fit: %s): speedup t(1)/t(p)\n"
                    "# per case two blocks: measured (p speedup), then models "
                    "(p green tom linear)\n",
              m->path, m->report ? "report" : "lsq");
    sb_printf(&gp, "# gnuplot script written by vfly model; run: gnuplot speedup.gp\n"
                   "set xlabel 'processors p'\nset ylabel 'speedup t(1)/t(p)'\n"
                   "set key left top\nset grid\nset xrange [1:64]\n");
    for (int fmt = 0; fmt < 2; fmt++) {
        if (fmt == 0)
            sb_printf(&gp, "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) "
                           "{ set terminal pngcairo size 800,600 } "
                           "else { set terminal png size 800,600 }\n");
        else
            sb_printf(&gp, "set terminal svg size 800,600\n");
        for (size_t g = 0; g < m->ngroups; g++) {
            const group *gr = &m->groups[g];
            char name[2 * MAX_NAME + 2];
            safe_name(name, sizeof name, gr->alg, gr->cas);
            sb_printf(&gp,
                      "set output 'speedup-%s.%s'\nset title '%s (fit: %s)'\n"
                      "plot 'speedup.dat' index %zu using 1:2 with points pt 7 title 'measured', "
                      "'' index %zu using 1:2 with lines lw 2 title 'Green', "
                      "'' index %zu using 1:3 with lines lw 2 title 'Tom', "
                      "'' index %zu using 1:4 with lines dt 2 title 'linear'\n",
                      name, fmt ? "svg" : "png", name, m->report ? "report" : "least squares",
                      2 * g, 2 * g + 1, 2 * g + 1, 2 * g + 1);
        }
    }
    for (size_t g = 0; g < m->ngroups; g++) {
        const group *gr = &m->groups[g];
        const perf_point *one = measured_at(gr, 1.0);
        double base = one ? one->t : perf_time(&gr->tom, 1.0);
        sb_printf(&dat, "%s# %.*s %.*s measured\n", g ? "\n\n" : "", (int)gr->alg.n, gr->alg.s,
                  (int)gr->cas.n, gr->cas.s);
        for (size_t i = 0; i < gr->n; i++)
            sb_printf(&dat, "%g %.6g\n", gr->pts[i].p, base / gr->pts[i].t);
        sb_printf(&dat, "\n\n# %.*s %.*s models\n", (int)gr->alg.n, gr->alg.s, (int)gr->cas.n,
                  gr->cas.s);
        for (int p = 1; p <= 64; p++)
            sb_printf(&dat, "%d %.6g %.6g %d\n", p, perf_speedup(&gr->green, p),
                      perf_speedup(&gr->tom, p), p);
    }
    if (dat.overflow || gp.overflow)
        return cli_fail("%s: plot files too large", dir);
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s/speedup.dat", dir);
    if (plat_write_atomic(path, dat.s, dat.n, &e) != VF_OK)
        return cli_fail_err(&e);
    snprintf(path, sizeof path, "%s/speedup.gp", dir);
    if (plat_write_atomic(path, gp.s, gp.n, &e) != VF_OK)
        return cli_fail_err(&e);
    if (!have_gnuplot()) {
        printf("\nPlots: gnuplot is not installed; wrote %s/speedup.dat and %s/speedup.gp "
               "(run: cd %s && gnuplot speedup.gp).\n",
               dir, dir, dir);
        return 0;
    }
    /* Quote the folder for the shell: ' becomes '\''. */
    char cmd[PATH_MAX * 4 + 64];
    size_t k = 0;
    k += (size_t)snprintf(cmd, sizeof cmd, "cd '");
    for (const char *s = dir; *s && k + 8 < sizeof cmd; s++) {
        if (*s == '\'') {
            memcpy(cmd + k, "'\\''", 4);
            k += 4;
        } else {
            cmd[k++] = *s;
        }
    }
    snprintf(cmd + k, sizeof cmd - k, "' && gnuplot speedup.gp");
    fflush(stdout);
    if (system(cmd) != 0)
        return cli_fail("%s/speedup.gp: gnuplot failed", dir);
    printf("\nPlots: %s/speedup-ALG-CASE.png and .svg (script %s/speedup.gp).\n", dir, dir);
    return 0;
}

/* ---- command ---------------------------------------------------------------- */

#define USAGE                                                                                      \
    "usage: vfly model FILE.csv [--fit report|lsq (default: lsq)] [--plot DIR (default: none)] "   \
    "[--threads N (default: every CPU; the fits are serial)]"

int cmd_model(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    const char *path = NULL, *plot = NULL;
    int report = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--fit") && i + 1 < argc) {
            const char *v = argv[++i];
            if (!strcmp(v, "report"))
                report = 1;
            else if (!strcmp(v, "lsq"))
                report = 0;
            else
                return cli_usage_error(USAGE, "model: --fit expects report or lsq, got '%s'", v);
        } else if (!strcmp(argv[i], "--plot") && i + 1 < argc) {
            plot = argv[++i];
        } else if (!strcmp(argv[i], "--threads") && i + 1 < argc) {
            int workers; /* accepted; the fits are serial */
            if (cli_threads_opt("model", USAGE, argv[++i], &workers))
                return 2;
        } else if (argv[i][0] == '-' && argv[i][1]) {
            return cli_usage_error(USAGE, "model: unknown or incomplete option '%s'", argv[i]);
        } else if (!path) {
            path = argv[i];
        } else {
            return cli_usage_error(USAGE, "model: more than one input file ('%s')", argv[i]);
        }
    }
    if (!path)
        return cli_usage_error(USAGE, "model: no FILE.csv given");

    arena a;
    /* the CSV's bytes, and --plot's two 64 MiB text buffers (plot_files) */
    if (cli_arena_init(&a, cli_arena_plan(&path, 1, CLI_ARENA_PER_POST, (size_t)128 << 20),
                       "model"))
        return 1;
    vf_err e;
    err_clear(&e);
    plat_file f;
    int rc = 1;
    if (plat_file_map(path, &f, &e) != VF_OK) {
        cli_fail_err(&e);
        cli_arena_release(&a);
        return 1;
    }
    model_run m = {.path = path, .a = &a, .report = report};
    if (parse_csv(&m, (const char *)f.data, f.size) || aggregate(&m) || fit_all(&m))
        goto done;
    print_lines(&m);
    print_tables(&m);
    rc = plot ? write_plots(&m, plot) : 0;
    fflush(stdout);
done:
    plat_file_unmap(&f);
    cli_arena_release(&a);
    return rc;
}
