/* plat_dump — Y4M / raw RGB / numbered PNG frame sinks (see plat_dump.h).
 *
 * Y4M stream: "YUV4MPEG2 W<w> H<h> F<fps>:1 Ip A1:1 C420jpeg\n", then per
 * frame "FRAME\n" and the Y, Cb, Cr planes. The frame record is built in one
 * buffer allocated at open and written with write(2): no allocation per
 * frame, and a consumer reading the pipe sees whole frames. */
#include "plat_dump.h"

#include <errno.h>
#include <fcntl.h>
#include <png.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static int ends_with(const char *s, const char *suf)
{
    size_t n = strlen(s), m = strlen(suf);
    return n >= m && strcmp(s + n - m, suf) == 0;
}

int plat_dump_kind_of(const char *name)
{
    if (!strcmp(name, "-") || ends_with(name, ".y4m"))
        return DUMP_Y4M;
    if (ends_with(name, ".raw") || ends_with(name, ".rgb"))
        return DUMP_RAW;
    if (ends_with(name, ".png"))
        return DUMP_PNG;
    return -1;
}

static vf_status write_all(plat_dump *d, const void *buf, size_t len, vf_err *e)
{
    const uint8_t *p = buf;
    while (len) {
        ssize_t n = write(d->fd, p, len);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0)
            return err_set(e, VF_ERR_IO, "%s: write failed: %s", d->path,
                           n < 0 ? strerror(errno) : "no progress");
        p += n;
        len -= (size_t)n;
    }
    return VF_OK;
}

int plat_dump_kind_parse(const char *fmt)
{
    if (!strcmp(fmt, "y4m"))
        return DUMP_Y4M;
    if (!strcmp(fmt, "raw"))
        return DUMP_RAW;
    if (!strcmp(fmt, "png"))
        return DUMP_PNG;
    return -1;
}

vf_status plat_dump_open(plat_dump *d, const char *name, int w, int h, int fps, vf_err *e)
{
    return plat_dump_open_as(d, name, plat_dump_kind_of(name), w, h, fps, e);
}

vf_status plat_dump_open_as(plat_dump *d, const char *name, int kind, int w, int h, int fps,
                            vf_err *e)
{
    memset(d, 0, sizeof *d);
    d->fd = -1;
    snprintf(d->path, sizeof d->path, "%s", name);
    if (kind == DUMP_PNG && !strcmp(name, "-"))
        return err_set(e, VF_ERR_UNSUPPORTED, "-: PNG frames go one file each, not to stdout");
    if (kind < 0)
        return err_set(e, VF_ERR_UNSUPPORTED,
                       "%s: unknown frame format (use .y4m, .raw, .png, - or --format y4m|raw|png)",
                       name);
    if (w < 1 || h < 1 || w > 16384 || h > 16384 || fps < 1)
        return err_set(e, VF_ERR_RANGE, "%s: bad frame size %dx%d at %d fps", name, w, h, fps);
    d->kind = (plat_dump_kind)kind;
    d->w = w;
    d->h = h;
    if (d->kind == DUMP_PNG)
        return VF_OK; /* one file per frame */
    if (!strcmp(name, "-")) {
        d->fd = STDOUT_FILENO;
    } else {
        d->fd = open(name, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
        if (d->fd < 0)
            return err_set(e, VF_ERR_IO, "%s: %s", name, strerror(errno));
        d->own_fd = 1;
    }
    if (d->kind == DUMP_Y4M) {
        size_t cw = (size_t)(w + 1) / 2, ch = (size_t)(h + 1) / 2;
        d->yuv_len = 6 + (size_t)w * (size_t)h + 2 * cw * ch;
        d->yuv = malloc(d->yuv_len);
        if (!d->yuv) {
            plat_dump_close(d, NULL);
            return err_set(e, VF_ERR_NOMEM, "%s: no memory for a %dx%d frame", name, w, h);
        }
        memcpy(d->yuv, "FRAME\n", 6);
        char hdr[128];
        int n = snprintf(hdr, sizeof hdr, "YUV4MPEG2 W%d H%d F%d:1 Ip A1:1 C420jpeg\n", w, h, fps);
        vf_status s = write_all(d, hdr, (size_t)n, e);
        if (s != VF_OK) {
            plat_dump_close(d, NULL);
            return s;
        }
    }
    return VF_OK;
}

static uint8_t clamp_u8(int v) { return (uint8_t)(v < 0 ? 0 : v > 255 ? 255 : v); }

void plat_rgb_to_i420(const uint8_t *rgb, int w, int h, uint8_t *y, uint8_t *cb, uint8_t *cr)
{
    /* BT.601 studio range, fixed point (x 2^16), rounded */
    for (int j = 0; j < h; j++)
        for (int i = 0; i < w; i++) {
            const uint8_t *p = rgb + ((size_t)j * (size_t)w + (size_t)i) * 3;
            int v = (16829 * p[0] + 33039 * p[1] + 6416 * p[2] + (16 << 16) + 32768) >> 16;
            y[(size_t)j * (size_t)w + (size_t)i] = clamp_u8(v);
        }
    int cw = (w + 1) / 2, ch = (h + 1) / 2;
    for (int j = 0; j < ch; j++)
        for (int i = 0; i < cw; i++) {
            int r = 0, g = 0, b = 0, n = 0;
            for (int dy = 0; dy < 2; dy++)
                for (int dx = 0; dx < 2; dx++) {
                    int x = 2 * i + dx, yy = 2 * j + dy;
                    if (x >= w || yy >= h)
                        continue;
                    const uint8_t *p = rgb + ((size_t)yy * (size_t)w + (size_t)x) * 3;
                    r += p[0];
                    g += p[1];
                    b += p[2];
                    n++;
                }
            /* sums of n pixels: scale the coefficients by 1/n after */
            int u = (-9714 * r - 19070 * g + 28784 * b) / n;
            int v = (28784 * r - 24103 * g - 4681 * b) / n;
            cb[(size_t)j * (size_t)cw + (size_t)i] = clamp_u8((u + (128 << 16) + 32768) >> 16);
            cr[(size_t)j * (size_t)cw + (size_t)i] = clamp_u8((v + (128 << 16) + 32768) >> 16);
        }
}

static vf_status write_png(plat_dump *d, const uint8_t *rgb, vf_err *e)
{
    char name[4200];
    size_t n = strlen(d->path) - 4; /* strip ".png" */
    snprintf(name, sizeof name, "%.*s_%06llu.png", (int)n, d->path, (unsigned long long)d->frames);
    png_image img;
    memset(&img, 0, sizeof img);
    img.version = PNG_IMAGE_VERSION;
    img.width = (png_uint_32)d->w;
    img.height = (png_uint_32)d->h;
    img.format = PNG_FORMAT_RGB;
    if (!png_image_write_to_file(&img, name, 0, rgb, d->w * 3, NULL))
        return err_set(e, VF_ERR_IO, "%s: %s", name, img.message);
    return VF_OK;
}

vf_status plat_dump_frame(plat_dump *d, const uint8_t *rgb, vf_err *e)
{
    vf_status s;
    size_t npx = (size_t)d->w * (size_t)d->h;
    switch (d->kind) {
    case DUMP_Y4M: {
        size_t cw = (size_t)(d->w + 1) / 2, ch = (size_t)(d->h + 1) / 2;
        uint8_t *y = d->yuv + 6;
        plat_rgb_to_i420(rgb, d->w, d->h, y, y + npx, y + npx + cw * ch);
        s = write_all(d, d->yuv, d->yuv_len, e);
        break;
    }
    case DUMP_RAW:
        s = write_all(d, rgb, npx * 3, e);
        break;
    default:
        s = write_png(d, rgb, e);
        break;
    }
    if (s == VF_OK)
        d->frames++;
    return s;
}

vf_status plat_dump_close(plat_dump *d, vf_err *e)
{
    vf_status s = VF_OK;
    if (d->own_fd && d->fd >= 0 && close(d->fd) != 0)
        s = err_set(e, VF_ERR_IO, "%s: close failed: %s", d->path, strerror(errno));
    d->fd = -1;
    d->own_fd = 0;
    free(d->yuv);
    d->yuv = NULL;
    return s;
}
