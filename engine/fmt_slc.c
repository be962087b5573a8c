/* fmt_slc — SLC / TEX volumes.
 *
 * The ASCII header is tokenised with explicit bounds (no sscanf on
 * unterminated memory); binary parts follow the letter X immediately. The
 * decoder writes at most the plane's size and reads at most the coded
 * length, both checked against the buffer first. */
#include "fmt_slc.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct cursor {
    const uint8_t *buf;
    size_t len, i;
} cursor;

static void skip_ws(cursor *c)
{
    while (c->i < c->len && (c->buf[c->i] == ' ' || c->buf[c->i] == '\n' ||
                             c->buf[c->i] == '\r' || c->buf[c->i] == '\t'))
        c->i++;
}

/* A token of at most 63 characters of the given set into tok. */
static int token(cursor *c, char *tok, const char *set)
{
    skip_ws(c);
    size_t n = 0;
    while (c->i < c->len && n < 63 && c->buf[c->i] && strchr(set, c->buf[c->i]))
        tok[n++] = (char)c->buf[c->i++];
    tok[n] = 0;
    return n ? 0 : -1;
}

static int read_long(cursor *c, long *v)
{
    char tok[64], *end;
    if (token(c, tok, "+-0123456789"))
        return -1;
    *v = strtol(tok, &end, 10);
    return *end || *v > 2000000000L || *v < -2000000000L ? -1 : 0;
}

static int read_float(cursor *c, float *v)
{
    char tok[64], *end;
    if (token(c, tok, "+-0123456789.eE"))
        return -1;
    double d = strtod(tok, &end);
    if (*end || !isfinite(d) || fabs(d) > 3e38)
        return -1;
    *v = (float)d;
    return 0;
}

/* "X" after optional blanks. */
static int read_x(cursor *c)
{
    skip_ws(c);
    if (c->i < c->len && c->buf[c->i] == 'X') {
        c->i++;
        return 0;
    }
    return -1;
}

static vf_status rle_plane(cursor *c, int compress, uint8_t *dst, size_t n, int ch, long z,
                           int plane, vf_err *e)
{
    if (!compress) {
        if (c->len - c->i < n)
            return err_set(e, VF_ERR_FORMAT, "SLC: truncated in slice %ld", z);
        for (size_t k = 0; k < n; k++)
            dst[k * (size_t)ch] = c->buf[c->i + k];
        c->i += n;
        return VF_OK;
    }
    long coded;
    if (read_long(c, &coded) || coded < 1 || read_x(c))
        return err_set(e, VF_ERR_FORMAT, "SLC: slice %ld plane %d: no 'N X' size", z, plane);
    if ((size_t)coded > c->len - c->i)
        return err_set(e, VF_ERR_FORMAT, "SLC: slice %ld: %ld coded bytes past the end", z,
                       coded);
    const uint8_t *s = c->buf + c->i;
    size_t sn = (size_t)coded, i = 0, x = 0;
    c->i += sn;
    while (i < sn) {
        uint8_t ctl = s[i++];
        size_t cnt = ctl & 0x7f;
        if (cnt == 0)
            break;
        if (x + cnt > n)
            return err_set(e, VF_ERR_FORMAT, "SLC: slice %ld plane %d: run past the slice end",
                           z, plane);
        if (ctl & 0x80) {
            if (sn - i < cnt)
                return err_set(e, VF_ERR_FORMAT, "SLC: slice %ld plane %d: literal past its data",
                               z, plane);
            for (size_t k = 0; k < cnt; k++)
                dst[(x++) * (size_t)ch] = s[i++];
        } else {
            if (i >= sn)
                return err_set(e, VF_ERR_FORMAT, "SLC: slice %ld plane %d: repeat past its data",
                               z, plane);
            uint8_t v = s[i++];
            for (size_t k = 0; k < cnt; k++)
                dst[(x++) * (size_t)ch] = v;
        }
    }
    if (x != n)
        return err_set(e, VF_ERR_FORMAT, "SLC: slice %ld plane %d: %zu of %zu voxels", z, plane,
                       x, n);
    return VF_OK;
}

vf_status fmt_slc_read(const uint8_t *buf, size_t len, arena *a, vol8 *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    cursor c = {buf, len, 0};
    long magic, nx, ny, nz, bits, units, origin, modif, comp;
    float sp[3];
    if (read_long(&c, &magic) || (magic != SLC_MAGIC && magic != TEX_MAGIC))
        return err_set(e, VF_ERR_FORMAT, "SLC: no 11111 (SLC) or 11112 (TEX) magic");
    int ch = magic == SLC_MAGIC ? 1 : 3;
    const char *what = ch == 1 ? "SLC" : "TEX";
    if (read_long(&c, &nx) || read_long(&c, &ny) || read_long(&c, &nz) || read_long(&c, &bits))
        return err_set(e, VF_ERR_FORMAT, "%s: truncated or malformed size line", what);
    if (nx < 1 || ny < 1 || nz < 1 || nx > 65535 || ny > 65535 || nz > 65535)
        return err_set(e, VF_ERR_RANGE, "%s: size %ldx%ldx%ld outside 1..65535", what, nx, ny,
                       nz);
    if (bits != 8 * ch)
        return err_set(e, VF_ERR_UNSUPPORTED, "%s: %ld bits per voxel (%d supported)", what,
                       bits, 8 * ch);
    if (read_float(&c, &sp[0]) || read_float(&c, &sp[1]) || read_float(&c, &sp[2]))
        return err_set(e, VF_ERR_FORMAT, "%s: truncated or malformed spacing line", what);
    if (read_long(&c, &units) || read_long(&c, &origin) || read_long(&c, &modif) ||
        read_long(&c, &comp))
        return err_set(e, VF_ERR_FORMAT, "%s: truncated or malformed units line", what);
    if (comp != 0 && comp != 1)
        return err_set(e, VF_ERR_UNSUPPORTED, "%s: compression %ld (0 or 1)", what, comp);
    /* icon: "W H X" + 3*W*H bytes; some old writers omit it */
    size_t mark = c.i;
    long iw, ih;
    if (read_long(&c, &iw) == 0 && read_long(&c, &ih) == 0 && read_x(&c) == 0) {
        if (iw < 0 || ih < 0 || iw > 65535 || ih > 65535)
            return err_set(e, VF_ERR_FORMAT, "%s: icon size %ldx%ld", what, iw, ih);
        size_t ib = (size_t)iw * (size_t)ih * 3;
        if (ib > len - c.i)
            return err_set(e, VF_ERR_FORMAT, "%s: truncated in the %ldx%ld icon", what, iw, ih);
        c.i += ib;
    } else {
        c.i = mark;
        if (!comp)
            skip_ws(&c);
    }
    size_t plane = (size_t)nx * (size_t)ny;
    size_t total = plane * (size_t)nz * (size_t)ch;
    if (total > SLC_MAX_BYTES)
        return err_set(e, VF_ERR_RANGE, "%s: %zu voxel bytes exceed the %zu limit", what, total,
                       SLC_MAX_BYTES);
    size_t rest = len - c.i;
    if (!comp && rest < total)
        return err_set(e, VF_ERR_FORMAT, "%s: truncated: %zu data bytes, %ldx%ldx%ld needs %zu",
                       what, rest, nx, ny, nz, total);
    if (comp && total / 64 > rest)
        return err_set(e, VF_ERR_FORMAT,
                       "%s: %zu coded bytes cannot hold %ldx%ldx%ld voxels", what, rest, nx, ny,
                       nz);
    uint8_t *d = arena_push(a, total, 64);
    if (!d)
        return err_set(e, VF_ERR_NOMEM, "%s: %zu-byte volume: %s", what, total, a->error);
    for (long z = 0; z < nz; z++)
        for (int p = 0; p < ch; p++) {
            vf_status st = rle_plane(&c, (int)comp, d + (size_t)z * plane * (size_t)ch +
                                                        (size_t)p,
                                     plane, ch, z, p, e);
            if (st)
                return st;
        }
    out->nx = (int)nx;
    out->ny = (int)ny;
    out->nz = (int)nz;
    out->channels = ch;
    memcpy(out->spacing, sp, sizeof sp);
    out->data = d;
    return VF_OK;
}

/* Byte run-length coding, runs of at most 127; returns bytes written.
 * src is read with stride. */
static size_t rle8(const uint8_t *src, size_t n, size_t stride, uint8_t *p)
{
    uint8_t *start = p;
    size_t i = 0;
#define AT(k) src[(k) * stride]
    while (i < n) {
        size_t run = 1;
        while (i + run < n && run < 127 && AT(i + run) == AT(i))
            run++;
        if (run >= 3) {
            *p++ = (uint8_t)run;
            *p++ = AT(i);
            i += run;
            continue;
        }
        size_t j = i;
        while (j < n && j - i < 127) {
            if (j + 2 < n && AT(j) == AT(j + 1) && AT(j) == AT(j + 2))
                break;
            j++;
        }
        *p++ = (uint8_t)(0x80 | (j - i));
        for (; i < j; i++)
            *p++ = AT(i);
    }
#undef AT
    *p++ = 0;
    return (size_t)(p - start);
}

vf_status fmt_slc_encode(const vol8 *v, int compress, arena *a, uint8_t **out, size_t *out_len,
                         vf_err *e)
{
    if (v->channels != 1 && v->channels != 3)
        return err_set(e, VF_ERR_INVALID, "SLC/TEX: %d channels (1 = SLC, 3 = TEX)", v->channels);
    if (v->nx < 1 || v->ny < 1 || v->nz < 1 || v->nx > 65535 || v->ny > 65535 || v->nz > 65535)
        return err_set(e, VF_ERR_RANGE, "SLC/TEX: size %dx%dx%d", v->nx, v->ny, v->nz);
    for (int k = 0; k < 3; k++)
        if (!isfinite(v->spacing[k]))
            return err_set(e, VF_ERR_INVALID, "SLC/TEX: spacing is not finite");
    size_t ch = (size_t)v->channels;
    size_t plane = (size_t)v->nx * (size_t)v->ny;
    if (plane * (size_t)v->nz * ch > SLC_MAX_BYTES)
        return err_set(e, VF_ERR_RANGE, "SLC/TEX: volume over %zu bytes", SLC_MAX_BYTES);
    int iw = v->nx < 100 ? v->nx : 100, ih = v->ny < 100 ? v->ny : 100;
    size_t per_plane = compress ? 24 + plane + (plane + 126) / 127 + 1 : plane;
    size_t cap = 512 + (size_t)iw * (size_t)ih * 3 + per_plane * ch * (size_t)v->nz;
    uint8_t *f = arena_push(a, cap, 16);
    if (!f)
        return err_set(e, VF_ERR_NOMEM, "SLC/TEX: %zu-byte encode buffer: %s", cap, a->error);
    int hl = snprintf((char *)f, 512, "%d\n%d %d %d %d\n%.9g %.9g %.9g\n0 0 0 %d\n%d %d X",
                      ch == 1 ? SLC_MAGIC : TEX_MAGIC, v->nx, v->ny, v->nz, (int)(8 * ch),
                      (double)v->spacing[0], (double)v->spacing[1], (double)v->spacing[2],
                      compress ? 1 : 0, iw, ih);
    uint8_t *p = f + hl;
    const uint8_t *mid = v->data + (size_t)(v->nz / 2) * plane * ch;
    for (size_t c = 0; c < 3; c++)
        for (int y = 0; y < ih; y++)
            for (int x = 0; x < iw; x++) {
                size_t sx = (size_t)x * (size_t)v->nx / (size_t)iw;
                size_t sy = (size_t)y * (size_t)v->ny / (size_t)ih;
                *p++ = mid[(sy * (size_t)v->nx + sx) * ch + (ch == 1 ? 0 : c)];
            }
    for (size_t z = 0; z < (size_t)v->nz; z++)
        for (size_t c = 0; c < ch; c++) {
            const uint8_t *src = v->data + z * plane * ch + c;
            if (!compress) {
                for (size_t k = 0; k < plane; k++)
                    *p++ = src[k * ch];
                continue;
            }
            /* code first, then the size in front of it */
            uint8_t *body = p + 24;
            size_t nb = rle8(src, plane, ch, body);
            int sl = snprintf((char *)p, 24, "%zu X", nb);
            memmove(p + sl, body, nb);
            p += (size_t)sl + nb;
        }
    *out = f;
    *out_len = (size_t)(p - f);
    return VF_OK;
}
