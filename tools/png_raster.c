/* png_raster — rasters to and from the platform's PNG codec (png_raster.h).
 * Decoding: the codec asks for its sample buffer once the header is read;
 * the raster is allocated first (under fmt_bytes.h's size limits), then the
 * staging samples, which become the raster's floats after the decode.
 * Encoding: the codec asks for one row at a time, converted into a one-row
 * buffer. */
#include "png_raster.h"

#include <stdio.h>
#include <string.h>

#include "fmt_bytes.h"
#include "plat.h"

typedef struct dec_ctx {
    arena *a;
    raster *out;
    uint8_t *pix;
} dec_ctx;

static void *dec_alloc(void *user, const plat_png_info *info, char *msg, size_t cap)
{
    dec_ctx *c = user;
    int w = info->width, h = info->height, ch = info->channels, bd = info->bits;
    vf_err e;
    if (fmt_raster_alloc(c->a, w, h, ch, bd == 16 ? VF_TYPE_U16 : VF_TYPE_U8, c->out, &e)) {
        snprintf(msg, cap, "%s", e.msg);
        return NULL;
    }
    size_t rb = (size_t)w * (size_t)ch * (size_t)(bd / 8);
    c->pix = arena_push_array(c->a, rb, (size_t)h, 16);
    if (!c->pix)
        snprintf(msg, cap, "%ux%u PNG: %s", (unsigned)w, (unsigned)h, c->a->error);
    return c->pix;
}

vf_status png_raster_decode(const uint8_t *buf, size_t len, arena *a, raster *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    arena_mark m = arena_get_mark(a);
    dec_ctx c = {a, out, NULL};
    plat_png_info info;
    vf_status s = plat_png_decode(buf, len, dec_alloc, &c, &info, e);
    if (s != VF_OK) {
        arena_rewind(a, m);
        memset(out, 0, sizeof *out);
        return s;
    }
    size_t n = (size_t)info.width * (size_t)info.height * (size_t)info.channels;
    const uint8_t *pix = c.pix;
    for (size_t k = 0; k < n; k++)
        out->data[k] =
            info.bits == 16 ? (float)(pix[2 * k] << 8 | pix[2 * k + 1]) : (float)pix[k];
    /* the staging samples are not needed any more, but they sit above the
     * raster in the arena: keep them (rewinding would free the raster). */
    return VF_OK;
}

typedef struct enc_ctx {
    const raster *r;
    int bits;
    uint8_t *pix;
} enc_ctx;

static const uint8_t *enc_row(void *user, int y)
{
    const enc_ctx *c = user;
    const raster *r = c->r;
    long hi = c->bits == 16 ? 65535 : 255;
    const float *src = r->data + (size_t)y * (size_t)r->width * (size_t)r->channels;
    for (size_t k = 0; k < (size_t)r->width * (size_t)r->channels; k++) {
        long v = fmt_clamp_round(src[k], 0, hi);
        if (c->bits == 16) {
            c->pix[2 * k] = (uint8_t)(v >> 8);
            c->pix[2 * k + 1] = (uint8_t)v;
        } else {
            c->pix[k] = (uint8_t)v;
        }
    }
    return c->pix;
}

vf_status png_raster_encode(const raster *r, int bits, arena *a, uint8_t **out, size_t *out_len,
                            vf_err *e)
{
    plat_png_info info = {r->width, r->height, r->channels, bits};
    vf_status s = plat_png_encode_check(&info, e);
    if (s != VF_OK)
        return s;
    size_t rb = (size_t)r->width * (size_t)r->channels * (size_t)(bits / 8);
    size_t cap = plat_png_encode_bound(&info);
    uint8_t *obuf = arena_push(a, cap, 16);
    uint8_t *pix = arena_push(a, rb, 16);
    if (!obuf || !pix)
        return err_set(e, VF_ERR_NOMEM, "PNG: encode buffer: %s", a->error);
    enc_ctx c = {r, bits, pix};
    s = plat_png_encode(&info, enc_row, &c, obuf, cap, out_len, e);
    if (s != VF_OK)
        return s;
    *out = obuf;
    return VF_OK;
}
