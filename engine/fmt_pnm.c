/* fmt_pnm — Netpbm binary grey and colour maps. The header is ASCII
 * (magic, width, height, maxval, '#' comments to end of line), then exactly
 * one whitespace byte, then the samples. */
#include "fmt_pnm.h"

#include <stdio.h>
#include <string.h>

static int pnm_space(uint8_t c)
{
    return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f';
}

/* Reads an unsigned decimal after blanks and comments; -1 when malformed. */
static long pnm_int(const uint8_t *buf, size_t len, size_t *i)
{
    for (;;) {
        while (*i < len && pnm_space(buf[*i]))
            (*i)++;
        if (*i < len && buf[*i] == '#') {
            while (*i < len && buf[*i] != '\n')
                (*i)++;
            continue;
        }
        break;
    }
    long v = 0;
    int any = 0;
    while (*i < len && buf[*i] >= '0' && buf[*i] <= '9') {
        v = v * 10 + (buf[*i] - '0');
        if (v > 1000000000L)
            return -1;
        (*i)++;
        any = 1;
    }
    return any ? v : -1;
}

vf_status fmt_pnm_read(const uint8_t *buf, size_t len, arena *a, raster *out, vf_err *e)
{
    if (len < 3 || buf[0] != 'P' || (buf[1] != '5' && buf[1] != '6'))
        return err_set(e, VF_ERR_FORMAT, "PNM: not a binary PGM/PPM (P5/P6)");
    int ch = buf[1] == '5' ? 1 : 3;
    size_t i = 2;
    long w = pnm_int(buf, len, &i), h = pnm_int(buf, len, &i), mv = pnm_int(buf, len, &i);
    if (w < 0 || h < 0 || mv < 0)
        return err_set(e, VF_ERR_FORMAT, "PNM: malformed or truncated header");
    if (i >= len || !pnm_space(buf[i]))
        return err_set(e, VF_ERR_FORMAT, "PNM: no whitespace after maxval");
    i++;
    if (w < 1 || h < 1 || w > FMT_MAX_SIDE || h > FMT_MAX_SIDE)
        return err_set(e, VF_ERR_RANGE, "PNM: size %ldx%ld outside 1..%d", w, h, FMT_MAX_SIDE);
    if (mv < 1 || mv > 65535)
        return err_set(e, VF_ERR_FORMAT, "PNM: maxval %ld (1 to 65535)", mv);
    size_t bps = mv > 255 ? 2 : 1;
    size_t n = (size_t)w * (size_t)h * (size_t)ch;
    if (len - i < n * bps)
        return err_set(e, VF_ERR_FORMAT, "PNM: truncated: %zu data bytes, %ldx%ld needs %zu",
                       len - i, w, h, n * bps);
    vf_status st =
        fmt_raster_alloc(a, (int)w, (int)h, ch, bps == 1 ? VF_TYPE_U8 : VF_TYPE_U16, out, e);
    if (st)
        return st;
    const uint8_t *p = buf + i;
    for (size_t k = 0; k < n; k++) {
        unsigned v = bps == 1 ? p[k] : fmt_be16(p + 2 * k);
        if (v > (unsigned)mv)
            return err_set(e, VF_ERR_FORMAT, "PNM: sample %zu is %u, above maxval %ld", k, v, mv);
        out->data[k] = (float)v;
    }
    return VF_OK;
}

vf_status fmt_pnm_encode(const raster *r, int maxval, arena *a, uint8_t **out, size_t *out_len,
                         vf_err *e)
{
    if (r->channels != 1 && r->channels != 3)
        return err_set(e, VF_ERR_INVALID, "PNM: %d channels (1 or 3)", r->channels);
    if (maxval != 255 && maxval != 65535)
        return err_set(e, VF_ERR_INVALID, "PNM: maxval %d (255 or 65535)", maxval);
    size_t bps = maxval > 255 ? 2 : 1;
    size_t n = (size_t)r->width * (size_t)r->height * (size_t)r->channels;
    char hdr[64];
    int hl = snprintf(hdr, sizeof hdr, "P%c\n%d %d\n%d\n", r->channels == 1 ? '5' : '6',
                      r->width, r->height, maxval);
    uint8_t *f = arena_push(a, (size_t)hl + n * bps, 16);
    if (!f)
        return err_set(e, VF_ERR_NOMEM, "PNM: encode buffer: %s", a->error);
    memcpy(f, hdr, (size_t)hl);
    uint8_t *p = f + hl;
    for (size_t k = 0; k < n; k++) {
        long v = fmt_clamp_round(r->data[k], 0, maxval);
        if (bps == 1)
            *p++ = (uint8_t)v;
        else
            fmt_put_be16(p, (unsigned)v), p += 2;
    }
    *out = f;
    *out_len = (size_t)(p - f);
    return VF_OK;
}
