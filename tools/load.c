/* load — the file side of the readers: mapping, sidecars, detection,
 * dispatch (engine readers from memory; PNG through tools/png_raster and
 * platform/plat_png). */
#include "load.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmt_raw.h"
#include "gdal_in.h"
#include "georef.h"
#include "pack.h"
#include "plat.h"
#include "png_raster.h"
#include "vmp.h"

/* Prefixes e->msg with "path: " unless it already starts with it. */
static vf_status with_path(const char *path, vf_status st, vf_err *e)
{
    if (st == VF_OK || !e)
        return st;
    size_t pl = strlen(path);
    if (strncmp(e->msg, path, pl) == 0 && e->msg[pl] == ':')
        return st;
    char tmp[VF_ERR_MSG];
    memcpy(tmp, e->msg, sizeof tmp);
    tmp[sizeof tmp - 1] = 0;
    return err_set(e, st, "%s: %s", path, tmp);
}

/* 1 when the header text starts (after blanks) with "ENVI": an ENVI
 * sidecar, not an ESRI .hdr (EHdr's .bil/.bip/.bsq) that GDAL reads. */
static int is_envi(const plat_file *f)
{
    size_t i = 0;
    while (i < f->size && (f->data[i] == ' ' || f->data[i] == '\t' || f->data[i] == '\r' ||
                           f->data[i] == '\n'))
        i++;
    return f->size - i >= 4 && !memcmp(f->data + i, "ENVI", 4);
}

/* Maps the ENVI sidecar of path if there is one: PATH.hdr, then
 * PATH-without-extension.hdr; a .hdr that is not ENVI is passed over.
 * 1 when found. */
static int find_sidecar(const char *path, plat_file *f, char *used, size_t cap)
{
    vf_err ignore;
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(path, '.');
    int stems = dot && (!slash || dot > slash) ? 2 : 1;
    for (int k = 0; k < stems; k++) {
        int n = k ? (int)(dot - path) : (int)strlen(path);
        snprintf(used, cap, "%.*s.hdr", n, path);
        if (plat_file_map(used, f, &ignore) == VF_OK) {
            if (is_envi(f))
                return 1;
            plat_file_unmap(f);
        }
    }
    return 0;
}

/* The layout of path's ENVI sidecar: 1 when one was found and parsed, 0
 * when there is none, -1 with the error in e (hpath names the header). A
 * header vfly does not read but GDAL does (VF_ERR_UNSUPPORTED: Int32 or
 * Float64 samples, more bands) counts as none when GDAL is there, so GDAL
 * reads the file. */
static int envi_layout(const char *path, fmt_raw_layout *layout, char *hpath, size_t cap,
                       vf_err *e)
{
    plat_file hf;
    if (!find_sidecar(path, &hf, hpath, cap))
        return 0;
    vf_status st = fmt_raw_parse_envi((const char *)hf.data, hf.size, layout, e);
    plat_file_unmap(&hf);
    if (st == VF_ERR_UNSUPPORTED && gdal_available())
        return 0;
    return st ? -1 : 1;
}

vf_status load_any(const char *path, const load_opts *opt, arena *a, load_result *out,
                   vf_err *e)
{
    memset(out, 0, sizeof *out);
    fmt_raw_layout layout;
    int have_layout = 0;
    vf_status st;
    if (opt && opt->raw_spec) {
        st = fmt_raw_parse_spec(opt->raw_spec, &layout, e);
        if (st)
            return with_path(path, st, e);
        have_layout = 1;
    }
    plat_file f;
    st = plat_file_map(path, &f, e);
    if (st)
        return with_path(path, st, e);
    fmt_kind k = fmt_detect(f.data, f.size);
    if (k == FMT_UNKNOWN && f.size >= 8 &&
        (!memcmp(f.data, PACK_MAGIC, 8) || !memcmp(f.data, VMP_MAGIC, 8))) {
        int terrain = !memcmp(f.data, PACK_MAGIC, 8);
        plat_file_unmap(&f);
        return err_set(e, VF_ERR_UNSUPPORTED,
                       terrain ? "%s: a terrain pack, not a raster: 'vfly fly', 'vfly movie' and "
                                 "'vfly info' read packs"
                               : "%s: a media pack, not a raster: 'vfly fly --media' and scenes "
                                 "read media packs",
                       path);
    }
    int foreign = k == FMT_UNKNOWN && gdal_looks_foreign(f.data, f.size);
    if (!have_layout && !foreign && (k == FMT_UNKNOWN || k == FMT_HGT)) {
        /* raw data has no signature: an ENVI sidecar describes it (a HGT-
         * sized raw file with a header is raw, not HGT) */
        char hpath[4096];
        int got = envi_layout(path, &layout, hpath, sizeof hpath, e);
        if (got < 0) {
            plat_file_unmap(&f);
            return with_path(hpath, e->code, e);
        }
        have_layout = got;
    }
    if (!have_layout && k == FMT_UNKNOWN && (gdal_available() || foreign)) {
        plat_file_unmap(&f); /* GDAL reads the file itself, by windows */
        st = gdal_load(path, a, &out->r, out->driver, e);
        return with_path(path, st, e);
    }
    st = load_mem(f.data, f.size, path, have_layout ? &layout : NULL, a, out, e);
    plat_file_unmap(&f);
    if (st == VF_OK && !out->is_volume && !out->r.g.valid)
        georef_world_file(path, &out->r);
    return with_path(path, st, e);
}

int load_is_native(const char *path, const load_opts *opt)
{
    if (opt && opt->raw_spec)
        return 1;
    plat_file f;
    vf_err ignore;
    if (plat_file_map(path, &f, &ignore) != VF_OK)
        return 1; /* load_any names the error */
    fmt_kind k = fmt_detect(f.data, f.size);
    int foreign = gdal_looks_foreign(f.data, f.size);
    plat_file_unmap(&f);
    if (k != FMT_UNKNOWN)
        return 1;
    if (foreign) /* a TIFF beside an ENVI header of its name is still a TIFF */
        return 0;
    char hpath[4096];
    fmt_raw_layout layout;
    vf_err e;
    return envi_layout(path, &layout, hpath, sizeof hpath, &e) != 0; /* errors: load_any's */
}

vf_status load_mem(const uint8_t *buf, size_t len, const char *name,
                   const struct fmt_raw_layout *raw, arena *a, load_result *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    fmt_kind k = raw ? FMT_RAW : fmt_detect(buf, len);
    out->kind = k;
    if (k == FMT_PNG)
        return png_raster_decode(buf, len, a, &out->r, e);
    if (k == FMT_SLC || k == FMT_TEX) {
        out->is_volume = 1;
        return fmt_slc_read(buf, len, a, &out->v, e);
    }
    if (k == FMT_UNKNOWN)
        return err_set(e, VF_ERR_FORMAT,
                       "unrecognised format (no known signature; raw data needs an ENVI .hdr "
                       "or --raw WxH:TYPE)");
    fmt_hint hint = {.name = name, .raw = raw};
    return fmt_decode(k, buf, len, &hint, a, &out->r, e);
}

vf_status load_raster(const char *path, const load_opts *opt, arena *a, raster *out, vf_err *e)
{
    load_result res;
    vf_status st = load_any(path, opt, a, &res, e);
    if (st)
        return st;
    if (res.is_volume)
        return err_set(e, VF_ERR_UNSUPPORTED, "%s: %s volume, not a raster", path,
                       fmt_kind_name(res.kind));
    *out = res.r;
    return VF_OK;
}

const char *load_num(char *buf, size_t cap, double v, int digits)
{
    if (isnan(v))
        snprintf(buf, cap, "void");
    else if (v == 0)
        snprintf(buf, cap, "0");
    else if (v == floor(v) && fabs(v) < 1e15)
        snprintf(buf, cap, "%.0f", v);
    else
        snprintf(buf, cap, "%.*g", digits, v);
    return buf;
}
