/* georef — world files and colour fitting (see georef.h). */
#include "georef.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmt.h"
#include "load.h"
#include "plat.h"

int georef_guess_geographic(double x0, double y0, double sx, double sy, int w, int h)
{
    return x0 >= -180.5 && x0 + sx * (w - 1) <= 360.5 && y0 <= 90.5 && y0 - sy * (h - 1) >= -90.5 &&
           sx < 0.1 && sy < 0.1;
}

static int parse_world(const char *wpath, double v[6])
{
    plat_file f;
    vf_err ignore;
    if (plat_file_map(wpath, &f, &ignore) != VF_OK)
        return 0;
    char buf[1024];
    size_t n = f.size < sizeof buf - 1 ? f.size : sizeof buf - 1;
    memcpy(buf, f.data, n);
    buf[n] = 0;
    plat_file_unmap(&f);
    char *p = buf;
    for (int k = 0; k < 6; k++) {
        char *end;
        v[k] = strtod(p, &end);
        if (end == p || !isfinite(v[k]))
            return 0;
        p = end;
    }
    return 1;
}

int georef_world_file(const char *path, raster *r)
{
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(path, '.');
    if (!dot || (slash && dot < slash) || strlen(dot) < 3 || strlen(path) > 4000)
        return 0;
    size_t stem = (size_t)(dot - path), el = strlen(dot + 1);
    char cand[3][4100];
    snprintf(cand[0], sizeof cand[0], "%.*s.%c%cw", (int)stem, path, dot[1], dot[el]);
    snprintf(cand[1], sizeof cand[1], "%sw", path);
    snprintf(cand[2], sizeof cand[2], "%.*s.wld", (int)stem, path);
    double v[6];
    for (int k = 0; k < 3; k++) {
        if (!parse_world(cand[k], v))
            continue;
        /* A, D, B, E, C, F */
        if (v[1] != 0 || v[2] != 0 || !(v[0] > 0) || !(v[3] < 0))
            return 0; /* rotated or south-up: left ungeoreferenced */
        geo *g = &r->g;
        g->valid = 1;
        g->geographic = georef_guess_geographic(v[4], v[5], v[0], -v[3], r->width, r->height);
        g->west = v[4];
        g->north = v[5];
        g->east = v[4] + v[0] * (r->width - 1);
        g->south = v[5] + v[3] * (r->height - 1);
        double k2 = g->geographic ? 3600.0 : 1.0;
        g->dx = v[0] * k2;
        g->dy = -v[3] * k2;
        return 1;
    }
    return 0;
}

void georef_color_px(const geo *eg, int ew, int eh, const geo *cg, int cw, int ch, double i,
                     double j, double *u, double *v)
{
    if (eg->valid && cg->valid && cg->dx > 0 && cg->dy > 0) {
        double ke = eg->geographic ? 3600.0 : 1.0, kc = cg->geographic ? 3600.0 : 1.0;
        double x = eg->west + i * eg->dx / ke, y = eg->north - j * eg->dy / ke;
        *u = (x - cg->west) * kc / cg->dx;
        *v = (cg->north - y) * kc / cg->dy;
        return;
    }
    *u = (i + 0.5) * cw / ew - 0.5;
    *v = (j + 0.5) * ch / eh - 0.5;
}

void georef_bilinear(const float *img, int w, int h, int nc, double u, double v, float *out)
{
    if (!(u >= -0.5 && u <= w - 0.5 && v >= -0.5 && v <= h - 0.5)) {
        for (int c = 0; c < nc; c++)
            out[c] = 0;
        return;
    }
    u = u < 0 ? 0 : u > w - 1 ? w - 1 : u;
    v = v < 0 ? 0 : v > h - 1 ? h - 1 : v;
    int x0 = (int)floor(u), y0 = (int)floor(v);
    int x1 = x0 + 1 < w ? x0 + 1 : x0, y1 = y0 + 1 < h ? y0 + 1 : y0;
    double fx = u - x0, fy = v - y0;
    const int xs[4] = {x0, x1, x0, x1}, ys[4] = {y0, y0, y1, y1};
    const double wt[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
    for (int c = 0; c < nc; c++) {
        double s = 0, ws = 0;
        for (int k = 0; k < 4; k++) {
            float p = img[((size_t)ys[k] * (size_t)w + (size_t)xs[k]) * (size_t)nc + (size_t)c];
            if (!isnan(p) && wt[k] > 0) {
                s += wt[k] * p;
                ws += wt[k];
            }
        }
        out[c] = ws > 0 ? (float)(s / ws) : 0.0f;
    }
}

int georef_same_grid(const raster *a, const raster *b)
{
    if (a->width != b->width || a->height != b->height)
        return 0;
    if (!a->g.valid || !b->g.valid)
        return 1;
    double ka = a->g.geographic ? 3600.0 : 1.0, kb = b->g.geographic ? 3600.0 : 1.0;
    double tol = 1e-3 * a->g.dx / ka;
    return a->g.geographic == b->g.geographic && fabs(a->g.west - b->g.west) < tol &&
           fabs(a->g.north - b->g.north) < tol && fabs(a->g.dx / ka - b->g.dx / kb) < tol &&
           fabs(a->g.dy / ka - b->g.dy / kb) < tol;
}

vf_status load_color(const char *path, const struct load_opts *opt, const raster *elev, arena *a,
                     raster *out, vf_err *e)
{
    raster c;
    vf_status st = load_raster(path, opt, a, &c, e);
    if (st)
        return st;
    if (!elev || !elev->g.valid || !c.g.valid || georef_same_grid(elev, &c)) {
        *out = c;
        return VF_OK;
    }
    if (c.g.geographic != elev->g.geographic)
        return err_set(e, VF_ERR_INVALID,
                       "%s: colour is georeferenced in %s coordinates, the elevation in %s", path,
                       c.g.geographic ? "geographic" : "projected",
                       elev->g.geographic ? "geographic" : "projected");
    raster r;
    st = fmt_raster_alloc(a, elev->width, elev->height, c.channels, c.type, &r, e);
    if (st)
        return err_set(e, st, "%s: colour on the elevation's posts: %s", path, e->msg);
    r.g = elev->g;
    size_t inside = 0;
    for (int j = 0; j < elev->height; j++)
        for (int i = 0; i < elev->width; i++) {
            double u, v;
            georef_color_px(&elev->g, elev->width, elev->height, &c.g, c.width, c.height, i, j,
                            &u, &v);
            inside += u >= -0.5 && u <= c.width - 0.5 && v >= -0.5 && v <= c.height - 0.5;
            georef_bilinear(c.data, c.width, c.height, c.channels, u, v,
                            r.data + ((size_t)j * (size_t)elev->width + (size_t)i) *
                                         (size_t)c.channels);
        }
    if (!inside)
        return err_set(e, VF_ERR_INVALID, "%s: colour does not overlap the elevation", path);
    *out = r;
    return VF_OK;
}
