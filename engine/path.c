/* path — keyframed camera paths: parse, Catmull-Rom, constant speed.
 *
 * Positions follow a uniform Catmull-Rom spline through the keys (the ends
 * of an open path use mirrored phantom keys, so the curve starts and stops
 * on the first and last key). Constant speed: each segment is sampled
 * PATH_SAMPLES times, the cumulative chord length is a table, and a distance
 * is mapped to a spline parameter by binary search plus linear
 * interpolation inside one sample; with 32 samples per segment the speed is
 * constant to well under 1% on ordinary paths (tests measure it).
 *
 * Orientation: between two keys that both carry angles, yaw/pitch/roll are
 * interpolated with the same spline (yaw unwrapped to the shortest turn);
 * otherwise the camera looks along the tangent, level.
 *
 * Memory: keys and the table come from the caller's arena; a parsed path is
 * read-only, so evaluation is thread safe. */
#include "path.h"

#include "util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846
#define DEG (PI / 180.0)

/* Parses up to max doubles from s; returns the count, -1 on garbage. */
static int parse_numbers(const char *s, double *out, int max)
{
    int n = 0;
    for (;;) {
        while (is_space(*s))
            s++;
        if (!*s || *s == '#')
            return n;
        if (n == max)
            return -1;
        char *end;
        double v = strtod(s, &end);
        if (end == s || !isfinite(v) || (*end && !is_space(*end) && *end != '#'))
            return -1;
        out[n++] = v;
        s = end;
    }
}

static int word_is(const char *s, const char *w, const char **rest)
{
    size_t n = strlen(w);
    if (strncmp(s, w, n) != 0 || (s[n] && !is_space(s[n]) && s[n] != '#'))
        return 0;
    *rest = s + n;
    return 1;
}

vf_status path_parse(arena *a, const char *text, size_t len, path *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    out->speed = 100.0;
    path_key *keys = arena_push_array(a, PATH_MAX_KEYS, sizeof *keys, 8);
    if (!keys)
        return err_set(e, VF_ERR_NOMEM, "path: %s", a->error);
    int n = 0, line_no = 0;
    size_t pos = 0;
    while (pos < len) {
        char line[512];
        size_t ll, start = text_line(text, len, &pos, &ll);
        line_no++;
        if (ll >= sizeof line)
            return err_set(e, VF_ERR_FORMAT, "line %d: longer than %zu characters", line_no,
                           sizeof line - 1);
        memcpy(line, text + start, ll);
        line[ll] = 0;
        if (memchr(line, 0, ll))
            return err_set(e, VF_ERR_FORMAT, "line %d: NUL byte", line_no);
        const char *s = line, *rest;
        while (is_space(*s))
            s++;
        if (!*s || *s == '#')
            continue;
        double v[6];
        if (word_is(s, "key", &rest)) {
            int c = parse_numbers(rest, v, 6);
            if (c != 3 && c != 6)
                return err_set(e, VF_ERR_FORMAT, "line %d: expected 3 or 6 numbers after 'key'",
                               line_no);
            if (n == PATH_MAX_KEYS)
                return err_set(e, VF_ERR_RANGE, "line %d: more than %d keys", line_no,
                               PATH_MAX_KEYS);
            path_key *k = &keys[n++];
            memcpy(k->pos, v, sizeof k->pos);
            k->oriented = c == 6;
            if (c == 6)
                memcpy(k->ang, v + 3, sizeof k->ang);
            else
                memset(k->ang, 0, sizeof k->ang);
        } else if (word_is(s, "speed", &rest) || word_is(s, "duration", &rest)) {
            int is_speed = s[0] == 's';
            if (parse_numbers(rest, v, 1) != 1 || !(v[0] > 0))
                return err_set(e, VF_ERR_FORMAT, "line %d: '%s' needs one positive number",
                               line_no, is_speed ? "speed" : "duration");
            if (is_speed)
                out->speed = v[0];
            else
                out->duration = v[0];
        } else if (word_is(s, "pitch", &rest)) {
            if (parse_numbers(rest, v, 1) != 1 || v[0] < -89 || v[0] > 89)
                return err_set(e, VF_ERR_FORMAT, "line %d: 'pitch' needs degrees in -89..89",
                               line_no);
            out->tangent_pitch = v[0];
        } else if (word_is(s, "loop", &rest) && parse_numbers(rest, v, 0) == 0) {
            out->loop = 1;
        } else if (word_is(s, "relative", &rest) && parse_numbers(rest, v, 0) == 0) {
            out->relative = 1;
        } else {
            return err_set(e, VF_ERR_FORMAT, "line %d: unknown directive '%.40s'", line_no, s);
        }
    }
    if (n < 2)
        return err_set(e, VF_ERR_FORMAT, "a path needs at least 2 keys, found %d", n);
    out->keys = keys;
    out->nkeys = n;
    out->all_oriented = 1;
    for (int i = 0; i < n; i++)
        out->all_oriented &= keys[i].oriented;
    out->nseg = out->loop ? n : n - 1;
    return VF_OK;
}

/* The four control points of segment i (phantoms mirrored at open ends). */
static void seg_points(const path *p, int i, const double *pt[4], double ph[2][3])
{
    int n = p->nkeys;
    const path_key *k = p->keys;
    int i1 = i, i2 = (i + 1) % n;
    pt[1] = k[i1].pos;
    pt[2] = k[i2].pos;
    if (p->loop) {
        pt[0] = k[(i + n - 1) % n].pos;
        pt[3] = k[(i + 2) % n].pos;
        return;
    }
    if (i1 > 0) {
        pt[0] = k[i1 - 1].pos;
    } else {
        for (int c = 0; c < 3; c++)
            ph[0][c] = 2 * pt[1][c] - pt[2][c];
        pt[0] = ph[0];
    }
    if (i2 + 1 < n) {
        pt[3] = k[i2 + 1].pos;
    } else {
        for (int c = 0; c < 3; c++)
            ph[1][c] = 2 * pt[2][c] - pt[1][c];
        pt[3] = ph[1];
    }
}

static double cr(double p0, double p1, double p2, double p3, double u)
{
    return 0.5 * (2 * p1 + (-p0 + p2) * u + (2 * p0 - 5 * p1 + 4 * p2 - p3) * u * u +
                  (-p0 + 3 * p1 - 3 * p2 + p3) * u * u * u);
}

static double cr_d(double p0, double p1, double p2, double p3, double u)
{
    return 0.5 * ((-p0 + p2) + 2 * (2 * p0 - 5 * p1 + 4 * p2 - p3) * u +
                  3 * (-p0 + 3 * p1 - 3 * p2 + p3) * u * u);
}

static void seg_eval(const path *p, int i, double u, double pos[3], double tan[3])
{
    const double *pt[4];
    double ph[2][3];
    seg_points(p, i, pt, ph);
    for (int c = 0; c < 3; c++) {
        pos[c] = cr(pt[0][c], pt[1][c], pt[2][c], pt[3][c], u);
        if (tan)
            tan[c] = cr_d(pt[0][c], pt[1][c], pt[2][c], pt[3][c], u);
    }
}

vf_status path_resolve(arena *a, path *p, double w, double h, double hmax, vf_err *e)
{
    if (p->relative) {
        double side = w > h ? w : h;
        for (int i = 0; i < p->nkeys; i++) {
            double *q = p->keys[i].pos;
            q[0] *= w;
            q[1] *= h;
            q[2] = hmax + q[2] * side;
        }
        p->relative = 0;
    }
    size_t ns = (size_t)p->nseg * PATH_SAMPLES + 1;
    p->arclen = arena_push_array(a, ns, sizeof *p->arclen, 8);
    if (!p->arclen)
        return err_set(e, VF_ERR_NOMEM, "path: %s", a->error);
    double prev[3], acc = 0;
    seg_eval(p, 0, 0.0, prev, NULL);
    p->arclen[0] = 0;
    for (int i = 0; i < p->nseg; i++)
        for (int j = 1; j <= PATH_SAMPLES; j++) {
            double q[3];
            seg_eval(p, i, (double)j / PATH_SAMPLES, q, NULL);
            acc += sqrt((q[0] - prev[0]) * (q[0] - prev[0]) + (q[1] - prev[1]) * (q[1] - prev[1]) +
                        (q[2] - prev[2]) * (q[2] - prev[2]));
            memcpy(prev, q, sizeof prev);
            p->arclen[(size_t)i * PATH_SAMPLES + (size_t)j] = acc;
        }
    p->length = acc;
    if (!(acc > 1e-9))
        return err_set(e, VF_ERR_RANGE, "path has zero length (all keys at one point)");
    if (p->duration > 0)
        p->speed = acc / p->duration;
    return VF_OK;
}

void path_frame_from_angles(double yaw, double pitch, double roll, path_pose *o)
{
    double cy = cos(yaw * DEG), sy = sin(yaw * DEG);
    double cp = cos(pitch * DEG), sp = sin(pitch * DEG);
    double cr_ = cos(roll * DEG), sr = sin(roll * DEG);
    double f[3] = {sy * cp, cy * cp, sp};
    double r0[3] = {cy, -sy, 0};
    /* up0 = r0 x f */
    double u0[3] = {r0[1] * f[2] - r0[2] * f[1], r0[2] * f[0] - r0[0] * f[2],
                    r0[0] * f[1] - r0[1] * f[0]};
    for (int c = 0; c < 3; c++) {
        o->fwd[c] = f[c];
        o->right[c] = r0[c] * cr_ - u0[c] * sr;
        o->up[c] = u0[c] * cr_ + r0[c] * sr;
    }
}

/* Yaw of b moved by whole turns to within 180 degrees of a. */
static double unwrap(double a, double b)
{
    while (b - a > 180)
        b -= 360;
    while (b - a < -180)
        b += 360;
    return b;
}

static void seg_angles(const path *p, int i, double u, double out[3])
{
    int n = p->nkeys;
    const path_key *k = p->keys;
    int i1 = i, i2 = (i + 1) % n;
    int i0 = p->loop ? (i + n - 1) % n : (i1 > 0 ? i1 - 1 : -1);
    int i3 = p->loop ? (i + 2) % n : (i2 + 1 < n ? i2 + 1 : -1);
    for (int c = 0; c < 3; c++) {
        double a1 = k[i1].ang[c], a2 = k[i2].ang[c];
        double a0 = i0 >= 0 && k[i0].oriented ? k[i0].ang[c] : 2 * a1 - a2;
        double a3 = i3 >= 0 && k[i3].oriented ? k[i3].ang[c] : 2 * a2 - a1;
        if (c == 0) {
            a0 = unwrap(a1, a0);
            a2 = unwrap(a1, a2);
            a3 = unwrap(a2, a3);
        }
        out[c] = cr(a0, a1, a2, a3, u);
    }
}

void path_eval(const path *p, double s, path_pose *out)
{
    double L = p->length;
    if (p->loop) {
        s = fmod(s, L);
        if (s < 0)
            s += L;
    } else {
        s = s < 0 ? 0 : s > L ? L : s;
    }
    /* binary search: the last sample with arclen <= s */
    size_t lo = 0, hi = (size_t)p->nseg * PATH_SAMPLES;
    while (hi - lo > 1) {
        size_t mid = (lo + hi) / 2;
        if (p->arclen[mid] <= s)
            lo = mid;
        else
            hi = mid;
    }
    double d = p->arclen[hi] - p->arclen[lo];
    double f = d > 0 ? (s - p->arclen[lo]) / d : 0;
    f = f < 0 ? 0 : f > 1 ? 1 : f;
    double g = ((double)lo + f) / PATH_SAMPLES; /* global parameter */
    int seg = (int)g;
    if (seg >= p->nseg)
        seg = p->nseg - 1;
    double u = g - seg;
    double tan[3];
    seg_eval(p, seg, u, out->eye, tan);
    /* Refine u so the chord from the sample start matches the wanted
     * distance: the parametric speed varies inside a sample on tight turns
     * (Newton on chord length; chord = arc to 1e-4 inside one sample). */
    double u0 = (double)lo / PATH_SAMPLES - seg, start[3], want = s - p->arclen[lo];
    if (u0 >= 0 && want > 0) {
        seg_eval(p, seg, u0, start, NULL);
        for (int it = 0; it < 3; it++) {
            double c2 = 0, sp2 = 0;
            for (int c = 0; c < 3; c++) {
                c2 += (out->eye[c] - start[c]) * (out->eye[c] - start[c]);
                sp2 += tan[c] * tan[c];
            }
            if (!(sp2 > 0))
                break;
            double nu = u + (want - sqrt(c2)) / sqrt(sp2);
            double hi_u = (double)hi / PATH_SAMPLES - seg;
            u = nu < u0 ? u0 : nu > hi_u ? hi_u : nu;
            seg_eval(p, seg, u, out->eye, tan);
        }
    }
    const path_key *k1 = &p->keys[seg], *k2 = &p->keys[(seg + 1) % p->nkeys];
    if (k1->oriented && k2->oriented) {
        double ang[3];
        seg_angles(p, seg, u, ang);
        path_frame_from_angles(ang[0], ang[1], ang[2], out);
        return;
    }
    double hz = sqrt(tan[0] * tan[0] + tan[1] * tan[1]);
    double yaw = hz > 0 ? atan2(tan[0], tan[1]) / DEG : 0;
    double pitch = atan2(tan[2], hz > 0 ? hz : 1e-12) / DEG;
    path_frame_from_angles(yaw, pitch + p->tangent_pitch, 0, out);
}

void path_at_time(const path *p, double t, path_pose *out) { path_eval(p, p->speed * t, out); }
