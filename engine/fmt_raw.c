/* fmt_raw — raw grids and their ENVI headers.
 *
 * The ENVI header is parsed from a text buffer with explicit bounds into a
 * fixed-size scratch (no allocation): "key = value" lines, values in braces
 * may span lines. Unknown keys are ignored; unsupported data types,
 * interleaves and byte orders are refused with their value. The map info's
 * reference pixel is 1-based and names the pixel's top-left corner; the
 * georeference is stored as post (pixel centre) positions. */
#include "fmt_raw.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

int fmt_raw_type_size(vf_type t)
{
    switch (t) {
    case VF_TYPE_U8:
        return 1;
    case VF_TYPE_U16:
    case VF_TYPE_S16:
        return 2;
    case VF_TYPE_F32:
        return 4;
    }
    return 0;
}

static void layout_defaults(fmt_raw_layout *l)
{
    memset(l, 0, sizeof *l);
    l->bands = 1;
    l->type = VF_TYPE_U8;
    l->interleave = RAW_BSQ;
}

/* Copies [s, s+n) trimmed and lower-cased (keys) into dst (cap bytes). */
static void copy_trim(char *dst, size_t cap, const char *s, size_t n, int lower)
{
    while (n && isspace((unsigned char)*s))
        s++, n--;
    while (n && isspace((unsigned char)s[n - 1]))
        n--;
    if (n >= cap)
        n = cap - 1;
    for (size_t i = 0; i < n; i++)
        dst[i] = lower ? (char)tolower((unsigned char)s[i]) : s[i];
    dst[n] = 0;
}

static int parse_long(const char *s, long lo, long hi, long *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    while (*end && isspace((unsigned char)*end))
        end++;
    if (errno || end == s || *end || v < lo || v > hi)
        return -1;
    *out = v;
    return 0;
}

static int parse_double(const char *s, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    while (*end && isspace((unsigned char)*end))
        end++;
    if (errno || end == s || *end || !isfinite(v))
        return -1;
    *out = v;
    return 0;
}

/* map info = {proj, refx, refy, easting, northing, xsize, ysize, ...} */
static vf_status parse_map_info(const char *v, fmt_raw_layout *l, vf_err *e)
{
    char field[8][96];
    int nf = 0;
    const char *p = v;
    if (*p == '{')
        p++;
    while (*p && nf < 8) {
        const char *q = p;
        while (*q && *q != ',' && *q != '}')
            q++;
        copy_trim(field[nf++], sizeof field[0], p, (size_t)(q - p), 0);
        if (*q != ',')
            break;
        p = q + 1;
    }
    double d[6];
    if (nf < 7)
        return err_set(e, VF_ERR_FORMAT, "ENVI: map info has %d fields, needs 7", nf);
    for (int i = 0; i < 6; i++)
        if (parse_double(field[i + 1], &d[i]))
            return err_set(e, VF_ERR_FORMAT, "ENVI: map info field %d '%s' is not a number",
                           i + 2, field[i + 1]);
    if (!(d[4] > 0) || !(d[5] > 0))
        return err_set(e, VF_ERR_FORMAT, "ENVI: map info pixel size must be positive");
    char proj[96];
    copy_trim(proj, sizeof proj, field[0], strlen(field[0]), 1);
    l->g.geographic = strstr(proj, "geographic") != NULL;
    double x0 = d[2] - (d[0] - 1.0) * d[4]; /* left edge of column 0 */
    double y0 = d[3] + (d[1] - 1.0) * d[5]; /* top edge of row 0 */
    l->g.valid = 1;
    l->g.west = x0 + 0.5 * d[4];
    l->g.north = y0 - 0.5 * d[5];
    l->g.dx = d[4];
    l->g.dy = d[5];
    return VF_OK;
}

/* Fills the bounds that depend on the size; unit spacing into dx/dy. */
static void finish_geo(fmt_raw_layout *l)
{
    if (!l->g.valid)
        return;
    l->g.east = l->g.west + (double)(l->width - 1) * l->g.dx;
    l->g.south = l->g.north - (double)(l->height - 1) * l->g.dy;
    if (l->g.geographic) {
        l->g.dx *= 3600.0;
        l->g.dy *= 3600.0;
    }
}

vf_status fmt_raw_parse_envi(const char *text, size_t len, fmt_raw_layout *out, vf_err *e)
{
    layout_defaults(out);
    size_t i = 0;
    while (i < len && isspace((unsigned char)text[i]))
        i++;
    if (len - i < 4 || memcmp(text + i, "ENVI", 4) != 0)
        return err_set(e, VF_ERR_FORMAT, "ENVI: header does not start with 'ENVI'");
    i += 4;
    int have_w = 0, have_h = 0, have_t = 0;
    char mapinfo[512] = "";
    while (i < len) {
        /* one entry: key up to '=', value to end of line or matching '}' */
        size_t ks = i;
        while (i < len && text[i] != '=' && text[i] != '\n')
            i++;
        if (i >= len || text[i] == '\n') {
            i++;
            continue; /* blank or key-less line */
        }
        char key[64];
        copy_trim(key, sizeof key, text + ks, i - ks, 1);
        i++;
        size_t vs = i;
        while (i < len && text[i] != '\n' && text[i] != '{')
            i++;
        if (i < len && text[i] == '{') {
            while (i < len && text[i] != '}')
                i++;
            if (i >= len)
                return err_set(e, VF_ERR_FORMAT, "ENVI: unterminated '{' in '%s'", key);
            i++;
        }
        char val[512];
        copy_trim(val, sizeof val, text + vs, i - vs, 0);
        while (i < len && text[i] != '\n')
            i++;
        long v;
        if (!strcmp(key, "samples") || !strcmp(key, "lines") || !strcmp(key, "bands")) {
            if (parse_long(val, 1, FMT_MAX_SIDE, &v))
                return err_set(e, VF_ERR_FORMAT, "ENVI: %s = '%s' (1..%d)", key, val,
                               FMT_MAX_SIDE);
            if (key[0] == 's')
                out->width = (int)v, have_w = 1;
            else if (key[0] == 'l')
                out->height = (int)v, have_h = 1;
            else if (v > 4)
                return err_set(e, VF_ERR_UNSUPPORTED, "ENVI: %ld bands (1 to 4 supported)", v);
            else
                out->bands = (int)v;
        } else if (!strcmp(key, "header offset")) {
            if (parse_long(val, 0, 1L << 30, &v))
                return err_set(e, VF_ERR_FORMAT, "ENVI: header offset = '%s'", val);
            out->offset = (size_t)v;
        } else if (!strcmp(key, "data type")) {
            if (parse_long(val, 0, 1000, &v))
                return err_set(e, VF_ERR_FORMAT, "ENVI: data type = '%s'", val);
            switch (v) {
            case 1:
                out->type = VF_TYPE_U8;
                break;
            case 2:
                out->type = VF_TYPE_S16;
                break;
            case 4:
                out->type = VF_TYPE_F32;
                break;
            case 12:
                out->type = VF_TYPE_U16;
                break;
            default:
                return err_set(e, VF_ERR_UNSUPPORTED,
                               "ENVI: data type %ld (1 u8, 2 s16, 4 f32, 12 u16 supported)", v);
            }
            have_t = 1;
        } else if (!strcmp(key, "byte order")) {
            if (parse_long(val, 0, 1, &v))
                return err_set(e, VF_ERR_FORMAT, "ENVI: byte order = '%s' (0 or 1)", val);
            out->big_endian = (int)v;
        } else if (!strcmp(key, "interleave")) {
            char lv[16];
            copy_trim(lv, sizeof lv, val, strlen(val), 1);
            if (!strcmp(lv, "bsq"))
                out->interleave = RAW_BSQ;
            else if (!strcmp(lv, "bil"))
                out->interleave = RAW_BIL;
            else if (!strcmp(lv, "bip"))
                out->interleave = RAW_BIP;
            else
                return err_set(e, VF_ERR_UNSUPPORTED, "ENVI: interleave '%s'", val);
        } else if (!strcmp(key, "data ignore value")) {
            if (parse_double(val, &out->nodata))
                return err_set(e, VF_ERR_FORMAT, "ENVI: data ignore value = '%s'", val);
            out->has_nodata = 1;
        } else if (!strcmp(key, "map info")) {
            memcpy(mapinfo, val, sizeof mapinfo);
        } else if (!strcmp(key, "file type")) {
            if (!strstr(val, "ENVI"))
                return err_set(e, VF_ERR_UNSUPPORTED, "ENVI: file type '%s'", val);
        }
    }
    if (!have_w || !have_h || !have_t)
        return err_set(e, VF_ERR_FORMAT, "ENVI: header lacks %s",
                       !have_w ? "samples" : !have_h ? "lines" : "data type");
    if (mapinfo[0]) {
        vf_status st = parse_map_info(mapinfo, out, e);
        if (st)
            return st;
    }
    finish_geo(out);
    return VF_OK;
}

vf_status fmt_raw_parse_spec(const char *spec, fmt_raw_layout *out, vf_err *e)
{
    layout_defaults(out);
    char buf[128];
    size_t n = strlen(spec);
    if (n >= sizeof buf)
        return err_set(e, VF_ERR_INVALID, "--raw: spec too long");
    memcpy(buf, spec, n + 1);
    char *save = NULL;
    char *tok = strtok_r(buf, ":", &save);
    char *x = tok ? strchr(tok, 'x') : NULL;
    if (!x)
        return err_set(e, VF_ERR_INVALID, "--raw '%s': expected WxH:TYPE[:le|be][:planar|interleaved]",
                       spec);
    *x = 0;
    long w, h;
    if (parse_long(tok, 1, FMT_MAX_SIDE, &w) || parse_long(x + 1, 1, FMT_MAX_SIDE, &h))
        return err_set(e, VF_ERR_INVALID, "--raw '%s': size must be WxH, each 1..%d", spec,
                       FMT_MAX_SIDE);
    out->width = (int)w;
    out->height = (int)h;
    tok = strtok_r(NULL, ":", &save);
    if (!tok)
        return err_set(e, VF_ERR_INVALID, "--raw '%s': missing TYPE (u8, u16, s16, f32)", spec);
    if (!strcmp(tok, "u8"))
        out->type = VF_TYPE_U8;
    else if (!strcmp(tok, "u16"))
        out->type = VF_TYPE_U16;
    else if (!strcmp(tok, "s16"))
        out->type = VF_TYPE_S16;
    else if (!strcmp(tok, "f32"))
        out->type = VF_TYPE_F32;
    else if (!strcmp(tok, "rgb"))
        out->type = VF_TYPE_U8, out->bands = 3;
    else
        return err_set(e, VF_ERR_INVALID, "--raw '%s': type '%s' (u8, u16, s16, f32, rgb)", spec,
                       tok);
    while ((tok = strtok_r(NULL, ":", &save))) {
        if (!strcmp(tok, "le"))
            out->big_endian = 0;
        else if (!strcmp(tok, "be"))
            out->big_endian = 1;
        else if (!strcmp(tok, "planar") || !strcmp(tok, "bsq"))
            out->interleave = RAW_BSQ, out->bands = 3;
        else if (!strcmp(tok, "interleaved") || !strcmp(tok, "bip"))
            out->interleave = RAW_BIP, out->bands = 3;
        else
            return err_set(e, VF_ERR_INVALID, "--raw '%s': unknown option '%s'", spec, tok);
    }
    return VF_OK;
}

static float sample(const uint8_t *p, vf_type t, int be)
{
    switch (t) {
    case VF_TYPE_U8:
        return p[0];
    case VF_TYPE_U16:
        return (float)(be ? (p[0] << 8 | p[1]) : (p[1] << 8 | p[0]));
    case VF_TYPE_S16:
        return (float)(int16_t)(uint16_t)(be ? (p[0] << 8 | p[1]) : (p[1] << 8 | p[0]));
    case VF_TYPE_F32: {
        uint32_t u = be ? fmt_be32(p)
                        : ((uint32_t)p[3] << 24 | (uint32_t)p[2] << 16 | (uint32_t)p[1] << 8 | p[0]);
        float f;
        memcpy(&f, &u, sizeof f);
        return f;
    }
    }
    return 0;
}

vf_status fmt_raw_read(const uint8_t *buf, size_t len, const fmt_raw_layout *l, arena *a,
                       raster *out, vf_err *e)
{
    int ts = fmt_raw_type_size(l->type);
    if (ts == 0 || l->width < 1 || l->height < 1 || l->bands < 1 || l->bands > 4)
        return err_set(e, VF_ERR_INVALID, "raw: bad layout %dx%dx%d", l->width, l->height,
                       l->bands);
    size_t w = (size_t)l->width, h = (size_t)l->height, b = (size_t)l->bands;
    size_t n = w * h * b;
    size_t need = n * (size_t)ts;
    if (l->offset > len || len - l->offset != need)
        return err_set(e, VF_ERR_FORMAT,
                       "raw: file has %zu bytes, layout %zux%zu x %zu band(s) of %s needs %zu "
                       "(+%zu header)",
                       len, w, h, b, fmt_type_name(l->type), need, l->offset);
    vf_status st = fmt_raster_alloc(a, l->width, l->height, l->bands, l->type, out, e);
    if (st)
        return st;
    const uint8_t *p = buf + l->offset;
    size_t voids = 0;
    for (size_t y = 0; y < h; y++)
        for (size_t x = 0; x < w; x++)
            for (size_t c = 0; c < b; c++) {
                size_t idx;
                if (l->interleave == RAW_BSQ)
                    idx = (c * h + y) * w + x;
                else if (l->interleave == RAW_BIL)
                    idx = (y * b + c) * w + x;
                else
                    idx = (y * w + x) * b + c;
                float v = sample(p + idx * (size_t)ts, l->type, l->big_endian);
                if (isnan(v) || (l->has_nodata && (double)v == l->nodata)) {
                    v = NAN;
                    voids++;
                }
                out->data[(y * w + x) * b + c] = v;
            }
    out->voids = voids;
    out->g = l->g;
    return VF_OK;
}
