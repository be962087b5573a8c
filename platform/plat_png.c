/* plat_png — libpng glue. Each libpng call sequence runs in a helper after
 * setjmp, with every object it touches reached through one struct, so no
 * local is modified between setjmp and a longjmp (no clobbering). */
#include "plat_png.h"

#include <png.h>
#include <setjmp.h>
#include <stdio.h>
#include <string.h>

#include "fmt.h"

typedef struct png_io {
    const uint8_t *buf;
    size_t len, pos;   /* reading */
    uint8_t *obuf;
    size_t ocap, olen; /* writing */
    char msg[VF_ERR_MSG];
    arena *a;
    raster *out;
    const raster *in;
    int bits;
    png_bytep *rows;
    uint8_t *pix;
} png_io;

static void on_error(png_structp p, png_const_charp msg)
{
    png_io *io = png_get_error_ptr(p);
    snprintf(io->msg, sizeof io->msg, "%s", msg);
    png_longjmp(p, 1);
}

static void on_warning(png_structp p, png_const_charp msg)
{
    (void)p;
    (void)msg;
}

static void on_read(png_structp p, png_bytep data, size_t n)
{
    png_io *io = png_get_io_ptr(p);
    if (io->len - io->pos < n)
        png_error(p, "truncated file");
    memcpy(data, io->buf + io->pos, n);
    io->pos += n;
}

static void on_write(png_structp p, png_bytep data, size_t n)
{
    png_io *io = png_get_io_ptr(p);
    if (io->ocap - io->olen < n)
        png_error(p, "encode buffer full");
    memcpy(io->obuf + io->olen, data, n);
    io->olen += n;
}

static void on_flush(png_structp p) { (void)p; }

/* Everything after setjmp for reading; returns 0, or -1 with io->msg. */
static int decode_body(png_structp p, png_infop info, png_io *io)
{
    png_set_read_fn(p, io, on_read);
    png_set_user_limits(p, PLAT_PNG_MAX_SIDE, PLAT_PNG_MAX_SIDE);
    png_read_info(p, info);
    png_uint_32 w = png_get_image_width(p, info), h = png_get_image_height(p, info);
    int depth = png_get_bit_depth(p, info), ct = png_get_color_type(p, info);
    if (ct == PNG_COLOR_TYPE_PALETTE)
        png_set_palette_to_rgb(p);
    if (ct == PNG_COLOR_TYPE_GRAY && depth < 8)
        png_set_expand_gray_1_2_4_to_8(p);
    if (png_get_valid(p, info, PNG_INFO_tRNS))
        png_set_tRNS_to_alpha(p);
    if (depth < 8)
        png_set_packing(p);
    png_set_interlace_handling(p);
    png_read_update_info(p, info);
    int ch = png_get_channels(p, info);
    int bd = png_get_bit_depth(p, info);
    size_t rb = png_get_rowbytes(p, info);
    if (bd != 8 && bd != 16) {
        snprintf(io->msg, sizeof io->msg, "unexpected bit depth %d", bd);
        return -1;
    }
    if (rb != (size_t)w * (size_t)ch * (size_t)(bd / 8)) {
        snprintf(io->msg, sizeof io->msg, "row size mismatch");
        return -1;
    }
    vf_err e;
    if (fmt_raster_alloc(io->a, (int)w, (int)h, ch, bd == 16 ? VF_TYPE_U16 : VF_TYPE_U8,
                         io->out, &e)) {
        snprintf(io->msg, sizeof io->msg, "%s", e.msg);
        return -1;
    }
    io->pix = arena_push_array(io->a, rb, h, 16);
    io->rows = arena_push_array(io->a, h, sizeof(png_bytep), 16);
    if (!io->pix || !io->rows) {
        snprintf(io->msg, sizeof io->msg, "%ux%u PNG: %s", (unsigned)w, (unsigned)h,
                 io->a->error);
        return -1;
    }
    for (png_uint_32 y = 0; y < h; y++)
        io->rows[y] = io->pix + (size_t)y * rb;
    png_read_image(p, io->rows);
    png_read_end(p, NULL);
    size_t n = (size_t)w * h * (size_t)ch;
    for (size_t k = 0; k < n; k++)
        io->out->data[k] = bd == 16 ? (float)(io->pix[2 * k] << 8 | io->pix[2 * k + 1])
                                    : (float)io->pix[k];
    return 0;
}

vf_status plat_png_decode(const uint8_t *buf, size_t len, arena *a, raster *out, vf_err *e)
{
    png_io io;
    memset(&io, 0, sizeof io);
    io.buf = buf;
    io.len = len;
    io.a = a;
    io.out = out;
    memset(out, 0, sizeof *out);
    if (len < 8 || png_sig_cmp(buf, 0, 8) != 0)
        return err_set(e, VF_ERR_FORMAT, "PNG: bad signature");
    png_structp p = png_create_read_struct(PNG_LIBPNG_VER_STRING, &io, on_error, on_warning);
    if (!p)
        return err_set(e, VF_ERR_SYSTEM, "PNG: libpng init failed");
    png_infop info = png_create_info_struct(p);
    if (!info) {
        png_destroy_read_struct(&p, NULL, NULL);
        return err_set(e, VF_ERR_SYSTEM, "PNG: libpng init failed");
    }
    arena_mark m = arena_get_mark(a);
    int rc;
    if (setjmp(png_jmpbuf(p)))
        rc = -1;
    else
        rc = decode_body(p, info, &io);
    png_destroy_read_struct(&p, &info, NULL);
    if (rc) {
        arena_rewind(a, m);
        memset(out, 0, sizeof *out);
        return err_set(e, VF_ERR_FORMAT, "PNG: %s", io.msg[0] ? io.msg : "decode failed");
    }
    /* the staging rows are not needed any more, but they sit above the
     * raster in the arena: keep them (rewinding would free the raster). */
    return VF_OK;
}

static int encode_body(png_structp p, png_infop info, png_io *io)
{
    const raster *r = io->in;
    static const int types[5] = {0, PNG_COLOR_TYPE_GRAY, PNG_COLOR_TYPE_GRAY_ALPHA,
                                 PNG_COLOR_TYPE_RGB, PNG_COLOR_TYPE_RGB_ALPHA};
    png_set_write_fn(p, io, on_write, on_flush);
    png_set_IHDR(p, info, (png_uint_32)r->width, (png_uint_32)r->height, io->bits,
                 types[r->channels], PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
                 PNG_FILTER_TYPE_DEFAULT);
    png_write_info(p, info);
    size_t rb = (size_t)r->width * (size_t)r->channels * (size_t)(io->bits / 8);
    long hi = io->bits == 16 ? 65535 : 255;
    for (int y = 0; y < r->height; y++) {
        const float *src = r->data + (size_t)y * (size_t)r->width * (size_t)r->channels;
        for (size_t k = 0; k < (size_t)r->width * (size_t)r->channels; k++) {
            long v = fmt_clamp_round(src[k], 0, hi);
            if (io->bits == 16) {
                io->pix[2 * k] = (uint8_t)(v >> 8);
                io->pix[2 * k + 1] = (uint8_t)v;
            } else {
                io->pix[k] = (uint8_t)v;
            }
        }
        png_write_row(p, io->pix);
    }
    (void)rb;
    png_write_end(p, info);
    return 0;
}

vf_status plat_png_encode(const raster *r, int bits, arena *a, uint8_t **out, size_t *out_len,
                          vf_err *e)
{
    if (bits != 8 && bits != 16)
        return err_set(e, VF_ERR_INVALID, "PNG: %d bits (8 or 16)", bits);
    if (r->channels < 1 || r->channels > 4 || r->width < 1 || r->height < 1 ||
        r->width > PLAT_PNG_MAX_SIDE || r->height > PLAT_PNG_MAX_SIDE)
        return err_set(e, VF_ERR_RANGE, "PNG: cannot store %dx%dx%d", r->width, r->height,
                       r->channels);
    png_io io;
    memset(&io, 0, sizeof io);
    io.in = r;
    io.bits = bits;
    size_t rb = (size_t)r->width * (size_t)r->channels * (size_t)(bits / 8);
    size_t raw = (rb + 1) * (size_t)r->height;
    io.ocap = raw + raw / 64 + 65536; /* deflate stored blocks add 5 bytes per 64 KiB */
    io.obuf = arena_push(a, io.ocap, 16);
    io.pix = arena_push(a, rb, 16);
    if (!io.obuf || !io.pix)
        return err_set(e, VF_ERR_NOMEM, "PNG: encode buffer: %s", a->error);
    png_structp p = png_create_write_struct(PNG_LIBPNG_VER_STRING, &io, on_error, on_warning);
    if (!p)
        return err_set(e, VF_ERR_SYSTEM, "PNG: libpng init failed");
    png_infop info = png_create_info_struct(p);
    if (!info) {
        png_destroy_write_struct(&p, NULL);
        return err_set(e, VF_ERR_SYSTEM, "PNG: libpng init failed");
    }
    int rc;
    if (setjmp(png_jmpbuf(p)))
        rc = -1;
    else
        rc = encode_body(p, info, &io);
    png_destroy_write_struct(&p, &info);
    if (rc)
        return err_set(e, VF_ERR_IO, "PNG: %s", io.msg[0] ? io.msg : "encode failed");
    *out = io.obuf;
    *out_len = io.olen;
    return VF_OK;
}
