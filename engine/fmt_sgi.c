/* fmt_sgi — SGI image reader and writer.
 *
 * The run-length code: a control unit c (one value: a byte, or a 16-bit
 * word at 2 bytes per channel), n = c & 0x7f; n == 0 ends the row; c & 0x80
 * copies the next n values; otherwise the next value repeats n times.
 * Decoding never writes past xsize values nor reads past the row's
 * (start, length) extent, which is checked against the file first. */
#include "fmt_sgi.h"

#include <string.h>

static unsigned unit(const uint8_t *p, int bpc) { return bpc == 1 ? p[0] : fmt_be16(p); }

/* Decodes one RLE row of xs values into dst (floats, stride ch). */
static vf_status rle_row(const uint8_t *src, size_t n, int bpc, int xs, float *dst, int ch,
                         long row, int chan, vf_err *e)
{
    size_t i = 0;
    int x = 0;
    for (;;) {
        if (i + (size_t)bpc > n) {
            if (x == xs)
                return VF_OK; /* row full, terminator omitted */
            return err_set(e, VF_ERR_FORMAT,
                           "SGI: row %ld channel %d: RLE data ends after %d of %d values", row,
                           chan, x, xs);
        }
        unsigned c = unit(src + i, bpc);
        i += (size_t)bpc;
        int cnt = (int)(c & 0x7f);
        if (cnt == 0)
            break;
        if (x + cnt > xs)
            return err_set(e, VF_ERR_FORMAT, "SGI: row %ld channel %d: RLE run past the row end",
                           row, chan);
        if (c & 0x80) {
            if (i + (size_t)cnt * (size_t)bpc > n)
                return err_set(e, VF_ERR_FORMAT,
                               "SGI: row %ld channel %d: RLE literal past the row data", row,
                               chan);
            for (int k = 0; k < cnt; k++, i += (size_t)bpc)
                dst[(size_t)(x++) * (size_t)ch] = (float)unit(src + i, bpc);
        } else {
            if (i + (size_t)bpc > n)
                return err_set(e, VF_ERR_FORMAT,
                               "SGI: row %ld channel %d: RLE repeat value past the row data",
                               row, chan);
            float v = (float)unit(src + i, bpc);
            i += (size_t)bpc;
            for (int k = 0; k < cnt; k++)
                dst[(size_t)(x++) * (size_t)ch] = v;
        }
    }
    if (x != xs)
        return err_set(e, VF_ERR_FORMAT, "SGI: row %ld channel %d: %d of %d values", row, chan,
                       x, xs);
    return VF_OK;
}

vf_status fmt_sgi_read(const uint8_t *buf, size_t len, arena *a, raster *out, vf_err *e)
{
    if (len < SGI_HEADER)
        return err_set(e, VF_ERR_FORMAT, "SGI: truncated header (%zu of 512 bytes)", len);
    if (fmt_be16(buf) != SGI_MAGIC)
        return err_set(e, VF_ERR_FORMAT, "SGI: bad magic %u", fmt_be16(buf));
    int storage = buf[2], bpc = buf[3];
    unsigned dim = fmt_be16(buf + 4);
    long xs = fmt_be16(buf + 6), ys = fmt_be16(buf + 8), zs = fmt_be16(buf + 10);
    uint32_t cmap = fmt_be32(buf + 104);
    if (storage > 1)
        return err_set(e, VF_ERR_FORMAT, "SGI: storage %d (0 verbatim, 1 RLE)", storage);
    if (bpc != 1 && bpc != 2)
        return err_set(e, VF_ERR_FORMAT, "SGI: %d bytes per channel (1 or 2)", bpc);
    if (dim < 1 || dim > 3)
        return err_set(e, VF_ERR_FORMAT, "SGI: dimension %u (1 to 3)", dim);
    if (cmap != 0)
        return err_set(e, VF_ERR_UNSUPPORTED, "SGI: colormap type %u (only 0, normal)", cmap);
    if (dim == 1)
        ys = 1;
    if (dim < 3)
        zs = 1;
    if (xs < 1 || ys < 1 || zs < 1)
        return err_set(e, VF_ERR_FORMAT, "SGI: zero size %ldx%ldx%ld", xs, ys, zs);
    if (zs > 4)
        return err_set(e, VF_ERR_UNSUPPORTED, "SGI: %ld channels (1 to 4 supported)", zs);
    size_t rows = (size_t)ys * (size_t)zs;
    size_t rowbytes = (size_t)xs * (size_t)bpc;
    if (storage == 0) {
        size_t need = SGI_HEADER + rows * rowbytes;
        if (len < need)
            return err_set(e, VF_ERR_FORMAT,
                           "SGI: truncated: %zu bytes, %ldx%ldx%ld verbatim needs %zu", len, xs,
                           ys, zs, need);
    } else {
        size_t need = SGI_HEADER + rows * 8;
        if (len < need)
            return err_set(e, VF_ERR_FORMAT,
                           "SGI: truncated RLE tables: %zu bytes, %zu rows need %zu", len, rows,
                           need);
        for (size_t k = 0; k < rows; k++) {
            uint32_t s = fmt_be32(buf + SGI_HEADER + 4 * k);
            uint32_t n = fmt_be32(buf + SGI_HEADER + 4 * rows + 4 * k);
            if ((uint64_t)s + n > len || s < SGI_HEADER)
                return err_set(e, VF_ERR_FORMAT,
                               "SGI: RLE row %zu channel %zu at %u+%u outside the %zu-byte file",
                               k % (size_t)ys, k / (size_t)ys, s, n, len);
        }
    }
    vf_status st =
        fmt_raster_alloc(a, (int)xs, (int)ys, (int)zs, bpc == 1 ? VF_TYPE_U8 : VF_TYPE_U16, out, e);
    if (st)
        return st;
    int ch = (int)zs;
    for (long c = 0; c < zs; c++)
        for (long y = 0; y < ys; y++) {
            float *dst = out->data + ((size_t)(ys - 1 - y) * (size_t)xs) * (size_t)ch + (size_t)c;
            size_t k = (size_t)y + (size_t)c * (size_t)ys;
            if (storage == 0) {
                const uint8_t *src = buf + SGI_HEADER + k * rowbytes;
                for (long x = 0; x < xs; x++)
                    dst[(size_t)x * (size_t)ch] = (float)unit(src + (size_t)x * (size_t)bpc, bpc);
            } else {
                uint32_t s = fmt_be32(buf + SGI_HEADER + 4 * k);
                uint32_t n = fmt_be32(buf + SGI_HEADER + 4 * rows + 4 * k);
                st = rle_row(buf + s, n, bpc, (int)xs, dst, ch, y, (int)c, e);
                if (st)
                    return st;
            }
        }
    return VF_OK;
}

/* Largest encoded size of one RLE row of xs values, in values. */
static size_t rle_bound(size_t xs) { return xs + (xs + 126) / 127 + 1; }

static void put_unit(uint8_t **p, unsigned v, int bpc)
{
    if (bpc == 1) {
        *(*p)++ = (uint8_t)v;
    } else {
        fmt_put_be16(*p, v);
        *p += 2;
    }
}

/* Encodes vals[0..n) (already clamped) at p; returns bytes written. Runs of
 * three or more equal values become repeats, the rest literals (max 127). */
static size_t rle_encode(const uint16_t *vals, size_t n, int bpc, uint8_t *p)
{
    uint8_t *start = p;
    size_t i = 0;
    while (i < n) {
        size_t run = 1;
        while (i + run < n && run < 127 && vals[i + run] == vals[i])
            run++;
        if (run >= 3) {
            put_unit(&p, (unsigned)run, bpc);
            put_unit(&p, vals[i], bpc);
            i += run;
            continue;
        }
        size_t j = i;
        while (j < n && j - i < 127) {
            if (j + 2 < n && vals[j] == vals[j + 1] && vals[j] == vals[j + 2])
                break;
            j++;
        }
        put_unit(&p, 0x80u | (unsigned)(j - i), bpc);
        for (; i < j; i++)
            put_unit(&p, vals[i], bpc);
    }
    put_unit(&p, 0, bpc);
    return (size_t)(p - start);
}

vf_status fmt_sgi_encode(const raster *r, int bpc, int rle, arena *a, uint8_t **out,
                         size_t *out_len, vf_err *e)
{
    if (bpc != 1 && bpc != 2)
        return err_set(e, VF_ERR_INVALID, "SGI: %d bytes per channel (1 or 2)", bpc);
    if (r->width < 1 || r->height < 1 || r->width > 65535 || r->height > 65535 ||
        r->channels < 1 || r->channels > 4)
        return err_set(e, VF_ERR_RANGE, "SGI: cannot store %dx%dx%d", r->width, r->height,
                       r->channels);
    size_t xs = (size_t)r->width, ys = (size_t)r->height, zs = (size_t)r->channels;
    size_t rows = ys * zs;
    long hi = bpc == 1 ? 255 : 65535;
    size_t cap = SGI_HEADER + (rle ? rows * 8 + rows * rle_bound(xs) * (size_t)bpc
                                   : rows * xs * (size_t)bpc);
    uint8_t *f = arena_push(a, cap, 16);
    uint16_t *vals = arena_push_array(a, xs, sizeof *vals, 16);
    if (!f || !vals)
        return err_set(e, VF_ERR_NOMEM, "SGI: %zu-byte encode buffer: %s", cap, a->error);
    memset(f, 0, SGI_HEADER);
    long mn = hi, mx = 0;
    size_t n = xs * ys * zs;
    for (size_t i = 0; i < n; i++) {
        long v = fmt_clamp_round(r->data[i], 0, hi);
        mn = v < mn ? v : mn;
        mx = v > mx ? v : mx;
    }
    fmt_put_be16(f, SGI_MAGIC);
    f[2] = (uint8_t)(rle ? 1 : 0);
    f[3] = (uint8_t)bpc;
    fmt_put_be16(f + 4, zs > 1 ? 3 : (ys > 1 ? 2 : 1));
    fmt_put_be16(f + 6, (unsigned)xs);
    fmt_put_be16(f + 8, (unsigned)ys);
    fmt_put_be16(f + 10, (unsigned)zs);
    fmt_put_be32(f + 12, (uint32_t)mn);
    fmt_put_be32(f + 16, (uint32_t)mx);
    memcpy(f + 24, "vfly", 4);
    uint8_t *p = f + SGI_HEADER + (rle ? rows * 8 : 0);
    for (size_t c = 0; c < zs; c++)
        for (size_t y = 0; y < ys; y++) {
            const float *src = r->data + (ys - 1 - y) * xs * zs + c;
            for (size_t x = 0; x < xs; x++)
                vals[x] = (uint16_t)fmt_clamp_round(src[x * zs], 0, hi);
            size_t k = y + c * ys;
            if (rle) {
                size_t nb = rle_encode(vals, xs, bpc, p);
                fmt_put_be32(f + SGI_HEADER + 4 * k, (uint32_t)(p - f));
                fmt_put_be32(f + SGI_HEADER + 4 * rows + 4 * k, (uint32_t)nb);
                p += nb;
            } else {
                for (size_t x = 0; x < xs; x++)
                    put_unit(&p, vals[x], bpc);
            }
        }
    size_t total = (size_t)(p - f);
    if (rle && total > UINT32_MAX)
        return err_set(e, VF_ERR_RANGE, "SGI: RLE file over 4 GiB");
    *out = f;
    *out_len = total;
    return VF_OK;
}
