/* plat_png — libpng glue (plat.h, "PNG"). Each libpng call sequence runs
 * in a helper after setjmp, with every object it touches reached through
 * one struct, so no local is modified between setjmp and a longjmp (no
 * clobbering). Samples go to and come from the caller's memory, through
 * the callbacks; nothing here knows rasters or arenas. */
#include "plat_png.h"

#include <png.h>
#include <setjmp.h>
#include <stdio.h>
#include <string.h>

typedef struct png_io {
    const uint8_t *buf;
    size_t len, pos;   /* reading */
    uint8_t *obuf;
    size_t ocap, olen; /* writing */
    char msg[VF_ERR_MSG];
    plat_png_alloc_fn alloc; /* decoding: where the samples go */
    plat_png_row_fn row;     /* encoding: where they come from */
    void *user;
    plat_png_info *info;
    const plat_png_info *in;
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
    int passes = png_set_interlace_handling(p);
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
    io->info->width = (int)w;
    io->info->height = (int)h;
    io->info->channels = ch;
    io->info->bits = bd;
    uint8_t *pix = io->alloc(io->user, io->info, io->msg, sizeof io->msg);
    if (!pix)
        return -1;
    /* row by row, every pass of an interlaced image over the same rows */
    for (int pass = 0; pass < passes; pass++)
        for (png_uint_32 y = 0; y < h; y++)
            png_read_row(p, pix + (size_t)y * rb, NULL);
    png_read_end(p, NULL);
    return 0;
}

vf_status plat_png_decode(const uint8_t *buf, size_t len, plat_png_alloc_fn alloc, void *user,
                          plat_png_info *info, vf_err *e)
{
    png_io io;
    memset(&io, 0, sizeof io);
    io.buf = buf;
    io.len = len;
    io.alloc = alloc;
    io.user = user;
    io.info = info;
    memset(info, 0, sizeof *info);
    if (len < 8 || png_sig_cmp(buf, 0, 8) != 0)
        return err_set(e, VF_ERR_FORMAT, "PNG: bad signature");
    png_structp p = png_create_read_struct(PNG_LIBPNG_VER_STRING, &io, on_error, on_warning);
    if (!p)
        return err_set(e, VF_ERR_SYSTEM, "PNG: libpng init failed");
    png_infop pinfo = png_create_info_struct(p);
    if (!pinfo) {
        png_destroy_read_struct(&p, NULL, NULL);
        return err_set(e, VF_ERR_SYSTEM, "PNG: libpng init failed");
    }
    int rc;
    if (setjmp(png_jmpbuf(p)))
        rc = -1;
    else
        rc = decode_body(p, pinfo, &io);
    png_destroy_read_struct(&p, &pinfo, NULL);
    if (rc)
        return err_set(e, VF_ERR_FORMAT, "PNG: %s", io.msg[0] ? io.msg : "decode failed");
    return VF_OK;
}

static int encode_body(png_structp p, png_infop info, png_io *io)
{
    const plat_png_info *r = io->in;
    static const int types[5] = {0, PNG_COLOR_TYPE_GRAY, PNG_COLOR_TYPE_GRAY_ALPHA,
                                 PNG_COLOR_TYPE_RGB, PNG_COLOR_TYPE_RGB_ALPHA};
    png_set_write_fn(p, io, on_write, on_flush);
    png_set_IHDR(p, info, (png_uint_32)r->width, (png_uint_32)r->height, r->bits,
                 types[r->channels], PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
                 PNG_FILTER_TYPE_DEFAULT);
    png_write_info(p, info);
    for (int y = 0; y < r->height; y++)
        png_write_row(p, io->row(io->user, y));
    png_write_end(p, info);
    return 0;
}

vf_status plat_png_encode_check(const plat_png_info *r, vf_err *e)
{
    if (r->bits != 8 && r->bits != 16)
        return err_set(e, VF_ERR_INVALID, "PNG: %d bits (8 or 16)", r->bits);
    if (r->channels < 1 || r->channels > 4 || r->width < 1 || r->height < 1 ||
        r->width > PLAT_PNG_MAX_SIDE || r->height > PLAT_PNG_MAX_SIDE)
        return err_set(e, VF_ERR_RANGE, "PNG: cannot store %dx%dx%d", r->width, r->height,
                       r->channels);
    return VF_OK;
}

size_t plat_png_encode_bound(const plat_png_info *r)
{
    size_t rb = (size_t)r->width * (size_t)r->channels * (size_t)(r->bits / 8);
    size_t raw = (rb + 1) * (size_t)r->height;
    return raw + raw / 64 + 65536; /* deflate stored blocks add 5 bytes per 64 KiB */
}

vf_status plat_png_encode(const plat_png_info *r, plat_png_row_fn row, void *user, uint8_t *out,
                          size_t cap, size_t *out_len, vf_err *e)
{
    vf_status st = plat_png_encode_check(r, e);
    if (st != VF_OK)
        return st;
    png_io io;
    memset(&io, 0, sizeof io);
    io.in = r;
    io.row = row;
    io.user = user;
    io.obuf = out;
    io.ocap = cap;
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
    *out_len = io.olen;
    return VF_OK;
}
