/* source — windowed pack tiles through GDAL (see source.h). */
#include "source.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "georef.h"
#include "load.h"

size_t source_exact_samples = SOURCE_EXACT_SAMPLES;

vf_status source_open(pack_source *s, const char *const *paths, int n, const char *color,
                      arena *a, vf_err *e)
{
    memset(s, 0, sizeof *s);
    pthread_mutex_init(&s->mu, NULL);
    snprintf(s->name, sizeof s->name, "%s", n > 0 ? paths[0] : "input");
    vf_status st = gdal_open(paths, n, &s->elev, e);
    if (st)
        return st;
    s->ed = *gdal_describe(s->elev);
    if (s->ed.channels != 1 && !color) {
        /* elevation is band 1; more bands are refused as with native files */
        return err_set(e, VF_ERR_INVALID, "%s: elevation has %d channels, need 1", paths[0],
                       s->ed.channels);
    }
    if (!color)
        return VF_OK;
    s->has_color = 1;
    if (load_is_native(color, NULL)) {
        st = load_raster(color, NULL, a, &s->cmem, e);
        if (st)
            return st;
        s->cw = s->cmem.width;
        s->ch = s->cmem.height;
        s->cnc = s->cmem.channels;
        s->cg = s->cmem.g;
        s->cscale = s->cmem.type == VF_TYPE_U16 ? 1.0 / 257 : 1.0;
    } else {
        st = gdal_open(&color, 1, &s->cds, e);
        if (st)
            return st;
        const gdal_desc *cd = gdal_describe(s->cds);
        s->cw = cd->width;
        s->ch = cd->height;
        s->cnc = cd->channels >= 3 ? 3 : 1;
        s->cg = cd->g;
        s->cscale = cd->type == VF_TYPE_U16 ? 1.0 / 257 : 1.0;
    }
    if (s->ed.g.valid && s->cg.valid && s->ed.g.geographic != s->cg.geographic)
        return err_set(e, VF_ERR_INVALID,
                       "%s: colour is georeferenced in %s coordinates, the elevation in %s", color,
                       s->cg.geographic ? "geographic" : "projected",
                       s->ed.g.geographic ? "geographic" : "projected");
    return VF_OK;
}

void source_close(pack_source *s)
{
    gdal_close(s->elev);
    gdal_close(s->cds);
    s->elev = s->cds = NULL;
    pthread_mutex_destroy(&s->mu);
}

vf_status source_status(pack_source *s, vf_err *e)
{
    if (s->st && e)
        err_set(e, s->st, "%s: %s", s->name, s->err.msg);
    return s->st;
}

static void keep_error(pack_source *s, vf_status st, const vf_err *e)
{
    if (st && !s->st) {
        s->st = st;
        s->err = *e;
    }
}

/* RGB (0..255 floats) of nx x ny elevation posts at level-0 positions
 * (i0 + x * step, j0 + y * step). Called under the lock. */
static vf_status color_posts(pack_source *s, double i0, double j0, double step, int nx, int ny,
                             float *out, vf_err *e)
{
    const gdal_desc *d = &s->ed;
    const float *img;
    int iw, ih;
    double ox = 0, oy = 0, fx = 1, fy = 1; /* colour pixel u -> image (u - ox + .5) / fx - .5 */
    float *buf = NULL;
    if (s->cmem.data) {
        img = s->cmem.data;
        iw = s->cw;
        ih = s->ch;
    } else {
        double u[4], v[4];
        for (int k = 0; k < 4; k++)
            georef_color_px(&d->g, d->width, d->height, &s->cg, s->cw, s->ch,
                            i0 + (k & 1 ? nx - 1 : 0) * step, j0 + (k & 2 ? ny - 1 : 0) * step,
                            &u[k], &v[k]);
        double u0 = fmin(fmin(u[0], u[1]), fmin(u[2], u[3])), u1 = fmax(fmax(u[0], u[1]), fmax(u[2], u[3]));
        double v0 = fmin(fmin(v[0], v[1]), fmin(v[2], v[3])), v1 = fmax(fmax(v[0], v[1]), fmax(v[2], v[3]));
        ox = floor(u0) - 1;
        oy = floor(v0) - 1;
        double ww = ceil(u1) + 2 - ox, hh = ceil(v1) + 2 - oy;
        if (ww < 1 || hh < 1 || ww > 1e7 || hh > 1e7)
            goto fill;
        /* no finer than the posts: finer colour is averaged down by GDAL */
        iw = (int)fmin(ww, nx + 4.0);
        ih = (int)fmin(hh, ny + 4.0);
        fx = ww / iw;
        fy = hh / ih;
        buf = malloc((size_t)iw * (size_t)ih * (size_t)s->cnc * sizeof(float));
        if (!buf)
            return err_set(e, VF_ERR_NOMEM, "colour window: out of memory");
        vf_status st = gdal_read(s->cds, s->cnc, ox, oy, ww, hh, iw, ih, buf, e);
        if (st) {
            free(buf);
            return st;
        }
        img = buf;
    }
    for (int y = 0; y < ny; y++)
        for (int x = 0; x < nx; x++) {
            double u, v;
            georef_color_px(&d->g, d->width, d->height, &s->cg, s->cw, s->ch, i0 + x * step,
                            j0 + y * step, &u, &v);
            float px[4];
            int nc = s->cnc;
            if (!(u >= -0.5 && u <= s->cw - 0.5 && v >= -0.5 && v <= s->ch - 0.5))
                px[0] = px[1] = px[2] = px[3] = 0;
            else
                georef_bilinear(img, iw, ih, nc, (u - ox + 0.5) / fx - 0.5,
                                (v - oy + 0.5) / fy - 0.5, px);
            float *o = out + ((size_t)y * (size_t)nx + (size_t)x) * 3;
            for (int c = 0; c < 3; c++)
                o[c] = (float)(px[nc >= 3 ? c : 0] * s->cscale);
        }
    free(buf);
    return VF_OK;
fill:
    memset(out, 0, (size_t)nx * (size_t)ny * 3 * sizeof(float));
    return VF_OK;
}

/* The level grid window of tile (tx, ty) into hs (S x S) and cs (S x S x 3). */
static vf_status read_tile(pack_source *s, const pack_info *pi, unsigned level, uint32_t tx,
                           uint32_t ty, float *hs, float *cs, vf_err *e)
{
    int S = (int)pi->side;
    int64_t f = (int64_t)1 << level;
    int64_t i0 = (int64_t)tx * pi->tile - pi->apron;
    int64_t top = (int64_t)pi->lh[level] - ((int64_t)ty * pi->tile - pi->apron) - S;
    int64_t n0 = (int64_t)S * f;
    vf_status st;
    if ((size_t)n0 * (size_t)n0 * (s->has_color ? 4u : 1u) <= source_exact_samples) {
        /* exact: the level-0 window, box filtered as packer_raster_prepare does */
        size_t m = (size_t)n0 * (size_t)n0;
        float *a0 = malloc(m * sizeof(float)), *c0 = NULL;
        float *a1 = malloc((m / 4 + 1) * sizeof(float)), *c1 = NULL;
        if (s->has_color) {
            c0 = malloc(m * 3 * sizeof(float));
            c1 = malloc((m / 4 + 1) * 3 * sizeof(float));
        }
        st = (!a0 || !a1 || (s->has_color && (!c0 || !c1)))
                 ? err_set(e, VF_ERR_NOMEM, "tile window: out of memory")
                 : gdal_read(s->elev, 1, (double)(i0 * f), (double)(top * f), (double)n0,
                             (double)n0, (int)n0, (int)n0, a0, e);
        if (!st && s->has_color)
            st = color_posts(s, (double)(i0 * f), (double)(top * f), 1, (int)n0, (int)n0, c0, e);
        if (!st && s->has_color) /* posts beyond the grid take no part in the means */
            for (int64_t y = 0; y < n0; y++)
                for (int64_t x = 0; x < n0; x++) {
                    int64_t gx = i0 * f + x, gy = top * f + y;
                    if (gx < 0 || gy < 0 || gx >= s->ed.width || gy >= s->ed.height)
                        for (int c = 0; c < 3; c++)
                            c0[(size_t)(y * n0 + x) * 3 + (size_t)c] = NAN;
                }
        if (!st) {
            int w = (int)n0;
            float *hp = a0, *hq = a1, *cp = c0, *cq = c1;
            for (unsigned l = 0; l < level; l++) {
                pack_downsample(hp, w, w, 1, hq);
                if (cp)
                    pack_downsample(cp, w, w, 3, cq);
                float *t = hp;
                hp = hq;
                hq = t;
                t = cp;
                cp = cq;
                cq = t;
                w /= 2;
            }
            memcpy(hs, hp, (size_t)S * S * sizeof(float));
            if (cp)
                memcpy(cs, cp, (size_t)S * S * 3 * sizeof(float));
        }
        free(a0);
        free(a1);
        free(c0);
        free(c1);
        return st;
    }
    /* coarse: at the level's resolution (GDAL average, overviews) */
    st = gdal_read(s->elev, 1, (double)(i0 * f), (double)(top * f), (double)n0, (double)n0, S, S,
                   hs, e);
    if (!st && s->has_color)
        st = color_posts(s, (double)(i0 * f) + 0.5 * (double)(f - 1),
                         (double)(top * f) + 0.5 * (double)(f - 1), (double)f, S, S, cs, e);
    return st;
}

void source_tile(void *user, const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                 float *h, uint8_t *rgb)
{
    pack_source *s = user;
    size_t S = pi->side, n = S * S;
    float *hs = malloc(n * sizeof(float));
    float *cs = s->has_color ? malloc(n * 3 * sizeof(float)) : NULL;
    vf_err e;
    vf_status st;
    pthread_mutex_lock(&s->mu);
    if (!hs || (s->has_color && !cs))
        st = err_set(&e, VF_ERR_NOMEM, "tile: out of memory");
    else
        st = read_tile(s, pi, level, tx, ty, hs, cs, &e);
    keep_error(s, st, &e);
    pthread_mutex_unlock(&s->mu);
    for (uint32_t r = 0; r < S; r++)
        for (uint32_t c = 0; c < S; c++) {
            int64_t i, js;
            size_t o = (size_t)r * S + c;
            int in = pack_rec_post(pi, level, tx, ty, r, c, &i, &js);
            h[o] = in && !st ? hs[o] : NAN;
            if (!rgb)
                continue;
            for (int k = 0; k < 3; k++) {
                float v = !in ? 0 : cs && !st ? cs[o * 3 + (size_t)k] : 160.0f;
                v = isnan(v) ? 0 : v < 0 ? 0 : v > 255 ? 255 : v;
                rgb[3 * o + (size_t)k] = (uint8_t)(v + 0.5f);
            }
        }
    free(hs);
    free(cs);
}
