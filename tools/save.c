/* save — encoders (engine fmt_*, platform plat_png via png_raster) into a scratch arena
 * sized for the job, then one atomic write. */
#include "save.h"

#include <stdio.h>
#include <string.h>
#include <strings.h>

#include "fmt.h"
#include "fmt_pnm.h"
#include "fmt_sgi.h"
#include "plat.h"
#include "png_raster.h"

/* A lazily committed scratch arena for one encode: pages are touched only
 * as the encoder writes, so the generous bound costs nothing. */
typedef struct scratch {
    arena a;
    void *mem;
    size_t size;
} scratch;

static vf_status scratch_open(scratch *s, size_t bytes, const char *path, vf_err *e)
{
    s->size = bytes + ((size_t)1 << 20);
    s->mem = plat_mem_reserve(s->size);
    if (!s->mem) {
        arena_init(&s->a, NULL, 0, "save");
        return err_set(e, VF_ERR_NOMEM, "%s: cannot reserve %zu bytes to encode", path, s->size);
    }
    arena_init(&s->a, s->mem, s->size, "save");
    return VF_OK;
}

static void scratch_close(scratch *s)
{
    if (s->mem)
        plat_mem_release(s->mem, s->size);
    s->mem = NULL;
}

static const char *ext_of(const char *path)
{
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(path, '.');
    return dot && (!slash || dot > slash) ? dot + 1 : "";
}

/* Encodes r for path's extension into a; *buf, *len the bytes. */
static vf_status encode(const char *path, const raster *r, const save_opts *o, arena *a,
                        uint8_t **buf, size_t *len, vf_err *e)
{
    const char *x = o && o->format ? o->format : ext_of(path);
    int bits = o && o->bits ? o->bits : 8;
    if (bits != 8 && bits != 16)
        return err_set(e, VF_ERR_INVALID, "%s: %d bits (8 or 16)", path, bits);
    vf_status st;
    if (!strcasecmp(x, "png")) {
        st = png_raster_encode(r, bits, a, buf, len, e);
    } else if (!strcasecmp(x, "ppm") || !strcasecmp(x, "pgm")) {
        if ((x[1] == 'p' || x[1] == 'P') && r->channels != 3)
            return err_set(e, VF_ERR_INVALID, "%s: PPM needs 3 channels, not %d", path,
                           r->channels);
        if ((x[1] == 'g' || x[1] == 'G') && r->channels != 1)
            return err_set(e, VF_ERR_INVALID, "%s: PGM needs 1 channel, not %d", path,
                           r->channels);
        st = fmt_pnm_encode(r, bits == 16 ? 65535 : 255, a, buf, len, e);
    } else if (!strcasecmp(x, "rgb") || !strcasecmp(x, "sgi") || !strcasecmp(x, "bw") ||
               !strcasecmp(x, "rgba") || !strcasecmp(x, "int") || !strcasecmp(x, "inta")) {
        st = fmt_sgi_encode(r, bits / 8, !(o && o->sgi_verbatim), a, buf, len, e);
        /* the header's 80-byte image name (bytes 24..103, NUL-terminated) */
        if (!st && o && o->sgi_name && *len >= 104) {
            size_t nl = strlen(o->sgi_name);
            nl = nl > 79 ? 79 : nl;
            memset(*buf + 24, 0, 80);
            memcpy(*buf + 24, o->sgi_name, nl);
        }
    } else {
        return err_set(
            e, VF_ERR_INVALID,
            "%s: unknown image format '%s' (png ppm pgm rgb sgi bw; by extension or --format)",
            path, x);
    }
    if (st && strncmp(e->msg, path, strlen(path)) != 0) {
        char tmp[VF_ERR_MSG];
        memcpy(tmp, e->msg, sizeof tmp);
        tmp[sizeof tmp - 1] = 0;
        return err_set(e, st, "%s: %s", path, tmp);
    }
    return st;
}

vf_status save_raster(const char *path, const raster *r, const save_opts *o, vf_err *e)
{
    size_t n = (size_t)r->width * (size_t)r->height * (size_t)r->channels;
    size_t bytes = n * 3 + (size_t)r->height * 64 + n / 32;
    scratch sc;
    vf_status st = scratch_open(&sc, bytes, path, e);
    if (st)
        return st;
    uint8_t *buf = NULL;
    size_t len = 0;
    st = encode(path, r, o, &sc.a, &buf, &len, e);
    if (!st)
        st = plat_write_atomic(path, buf, len, e);
    scratch_close(&sc);
    return st;
}

vf_status save_image(const char *path, const uint8_t *pix, int w, int h, int channels,
                     vf_err *e)
{
    return save_image_as(path, NULL, pix, w, h, channels, e);
}

vf_status save_image_as(const char *path, const char *format, const uint8_t *pix, int w, int h,
                        int channels, vf_err *e)
{
    save_opts so = {.format = format};
    if (w < 1 || h < 1 || channels < 1 || channels > 4 || !pix)
        return err_set(e, VF_ERR_INVALID, "%s: bad image %dx%dx%d", path, w, h, channels);
    size_t n = (size_t)w * (size_t)h * (size_t)channels;
    size_t bytes = n * 7 + (size_t)h * 64 + n / 32;
    scratch sc;
    vf_status st = scratch_open(&sc, bytes, path, e);
    if (st)
        return st;
    raster r;
    st = fmt_raster_alloc(&sc.a, w, h, channels, VF_TYPE_U8, &r, e);
    if (!st) {
        for (size_t k = 0; k < n; k++)
            r.data[k] = pix[k];
        uint8_t *buf = NULL;
        size_t len = 0;
        st = encode(path, &r, &so, &sc.a, &buf, &len, e);
        if (!st)
            st = plat_write_atomic(path, buf, len, e);
    }
    scratch_close(&sc);
    return st;
}

static vf_status save_vol(const char *path, const vol8 *v, int want, vf_err *e)
{
    if (v->channels != want)
        return err_set(e, VF_ERR_INVALID, "%s: %s needs %d channel(s), volume has %d", path,
                       want == 1 ? "SLC" : "TEX", want, v->channels);
    size_t n = (size_t)v->nx * (size_t)v->ny * (size_t)v->nz * (size_t)v->channels;
    size_t bytes = n + n / 64 + (size_t)v->nz * 64 * 3 + 100 * 100 * 3;
    scratch sc;
    vf_status st = scratch_open(&sc, bytes, path, e);
    if (st)
        return st;
    uint8_t *buf = NULL;
    size_t len = 0;
    st = fmt_slc_encode(v, 1, &sc.a, &buf, &len, e);
    if (st) {
        char tmp[VF_ERR_MSG];
        memcpy(tmp, e->msg, sizeof tmp);
        tmp[sizeof tmp - 1] = 0;
        st = err_set(e, st, "%s: %s", path, tmp);
    } else {
        st = plat_write_atomic(path, buf, len, e);
    }
    scratch_close(&sc);
    return st;
}

vf_status save_slc(const char *path, const vol8 *v, vf_err *e) { return save_vol(path, v, 1, e); }
vf_status save_tex(const char *path, const vol8 *v, vf_err *e) { return save_vol(path, v, 3, e); }

vf_status load_vol8(const char *path, arena *a, vol8 *out, vf_err *e)
{
    plat_file f;
    vf_status st = plat_file_map(path, &f, e);
    if (st)
        return st;
    st = fmt_slc_read(f.data, f.size, a, out, e);
    plat_file_unmap(&f);
    if (st) {
        char tmp[VF_ERR_MSG];
        memcpy(tmp, e->msg, sizeof tmp);
        tmp[sizeof tmp - 1] = 0;
        return err_set(e, st, "%s: %s", path, tmp);
    }
    return VF_OK;
}
