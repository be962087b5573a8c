/* fmt — content detection, dispatch to the readers, and statistics (the
 * raster allocation the readers share is fmt_bytes.c).
 *
 * Detection looks at magic numbers only (the extension is never trusted),
 * so a renamed file is still read correctly. Memory: rasters come from the
 * caller's arena; nothing here allocates otherwise. */
#include "fmt.h"

#include "util.h"

#include <math.h>
#include <string.h>

#include "fmt_dted.h"
#include "fmt_hgt.h"
#include "fmt_pnm.h"
#include "fmt_raw.h"
#include "fmt_sgi.h"

static const char *const kind_names[FMT_KIND_COUNT] = {
    [FMT_UNKNOWN] = "unknown", [FMT_DTED] = "dted", [FMT_SGI] = "sgi",
    [FMT_RAW] = "raw",         [FMT_HGT] = "hgt",   [FMT_PNG] = "png",
    [FMT_PGM] = "pgm",         [FMT_PPM] = "ppm",   [FMT_SLC] = "slc",
    [FMT_TEX] = "tex",
};

const char *fmt_kind_name(fmt_kind k)
{
    if ((unsigned)k >= FMT_KIND_COUNT)
        return "unknown";
    return kind_names[k];
}


/* "MAGIC" as the first token of an ASCII header (leading blanks allowed). */
static int ascii_magic(const uint8_t *buf, size_t len, const char *magic)
{
    size_t i = 0, n = strlen(magic);
    while (i < len && i < 64 && is_space(buf[i]))
        i++;
    if (len - i < n + 1 || memcmp(buf + i, magic, n) != 0)
        return 0;
    return is_space(buf[i + n]);
}

fmt_kind fmt_detect(const uint8_t *buf, size_t len)
{
    static const uint8_t png_sig[8] = {0x89, 'P', 'N', 'G', 0x0d, 0x0a, 0x1a, 0x0a};
    if (len >= 8 && memcmp(buf, png_sig, 8) == 0)
        return FMT_PNG;
    if (len >= 4 && memcmp(buf, "UHL1", 4) == 0)
        return FMT_DTED;
    if (len >= 3 && (memcmp(buf, "VOL", 3) == 0 || memcmp(buf, "HDR", 3) == 0)) {
        /* tape labels: a UHL record must follow within a few 80-byte records */
        for (size_t off = 80; off <= 4 * 80 && off + 3 <= len; off += 80)
            if (memcmp(buf + off, "UHL", 3) == 0)
                return FMT_DTED;
    }
    if (len >= 2 && fmt_be16(buf) == 474)
        return FMT_SGI;
    if (len >= 3 && buf[0] == 'P' && (buf[1] == '5' || buf[1] == '6') && is_space(buf[2]))
        return buf[1] == '5' ? FMT_PGM : FMT_PPM;
    if (ascii_magic(buf, len, "11111"))
        return FMT_SLC;
    if (ascii_magic(buf, len, "11112"))
        return FMT_TEX;
    if (len == (size_t)1201 * 1201 * 2 || len == (size_t)3601 * 3601 * 2)
        return FMT_HGT;
    return FMT_UNKNOWN;
}

vf_status fmt_decode(fmt_kind k, const uint8_t *buf, size_t len, const fmt_hint *hint, arena *a,
                     raster *out, vf_err *e)
{
    switch (k) {
    case FMT_DTED:
        return fmt_dted_read(buf, len, a, out, e);
    case FMT_SGI:
        return fmt_sgi_read(buf, len, a, out, e);
    case FMT_PGM:
    case FMT_PPM:
        return fmt_pnm_read(buf, len, a, out, e);
    case FMT_HGT:
        return fmt_hgt_read(buf, len, hint ? hint->name : NULL, a, out, e);
    case FMT_RAW:
        if (!hint || !hint->raw)
            return err_set(e, VF_ERR_INVALID, "raw data needs a layout (ENVI .hdr or --raw)");
        return fmt_raw_read(buf, len, hint->raw, a, out, e);
    case FMT_PNG:
        return err_set(e, VF_ERR_UNSUPPORTED, "PNG is decoded by the platform layer");
    case FMT_SLC:
    case FMT_TEX:
        return err_set(e, VF_ERR_UNSUPPORTED, "%s is a volume, not a raster",
                       fmt_kind_name(k));
    default:
        break;
    }
    return err_set(e, VF_ERR_FORMAT, "unrecognised format (no known signature)");
}

void fmt_stats_start(fmt_stats_sum *a)
{
    *a = (fmt_stats_sum){.mn = INFINITY, .mx = -INFINITY};
}

void fmt_stats_add(fmt_stats_sum *a, const float *v, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        float x = v[i];
        if (isnan(x)) {
            a->voids++;
            continue;
        }
        if (x < a->mn)
            a->mn = x;
        if (x > a->mx)
            a->mx = x;
        a->sum += x;
        a->valid++;
    }
}

void fmt_stats_end(const fmt_stats_sum *a, fmt_stats *s)
{
    s->valid = a->valid;
    s->voids = a->voids;
    if (a->valid) {
        s->min = a->mn;
        s->max = a->mx;
        s->mean = a->sum / (double)a->valid;
    } else {
        s->min = s->max = s->mean = NAN;
    }
}

void fmt_stats_compute(const raster *r, fmt_stats *s)
{
    fmt_stats_sum a;
    fmt_stats_start(&a);
    fmt_stats_add(&a, r->data, (size_t)r->width * (size_t)r->height * (size_t)r->channels);
    fmt_stats_end(&a, s);
}
