/* gdal_in — libgdal behind vfly's raster struct (see gdal_in.h). */
#include "gdal_in.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "fmt.h"

int gdal_looks_foreign(const unsigned char *buf, size_t len)
{
    if (len >= 4 && ((buf[0] == 'I' && buf[1] == 'I' && (buf[2] == 42 || buf[2] == 43) && !buf[3]) ||
                     (buf[0] == 'M' && buf[1] == 'M' && !buf[2] && (buf[3] == 42 || buf[3] == 43))))
        return 1; /* TIFF, BigTIFF */
    if (len >= 3 && buf[0] == 0xFF && buf[1] == 0xD8 && buf[2] == 0xFF)
        return 1; /* JPEG */
    if (len >= 12 && !memcmp(buf, "\0\0\0\x0cjP  ", 8))
        return 1; /* JPEG 2000 */
    if (len >= 6 && (!memcmp(buf, "GIF87a", 6) || !memcmp(buf, "GIF89a", 6)))
        return 1;
    if (len >= 2 && buf[0] == 'B' && buf[1] == 'M')
        return 1;
    size_t n = len < 512 ? len : 512;
    for (size_t i = 0; i + 11 <= n; i++)
        if (!memcmp(buf + i, "<VRTDataset", 11))
            return 1;
    return 0;
}

#ifndef VF_HAVE_GDAL

#define NO_GDAL "not a format vfly reads natively; this vfly was built without GDAL"

int gdal_available(void) { return 0; }

vf_status gdal_open(const char *const *paths, int n, gdal_ds **out, vf_err *e)
{
    *out = NULL;
    return err_set(e, VF_ERR_UNSUPPORTED, "%s: " NO_GDAL, n > 0 ? paths[0] : "input");
}

void gdal_close(gdal_ds *ds) { (void)ds; }

const gdal_desc *gdal_describe(const gdal_ds *ds)
{
    (void)ds;
    return NULL;
}

int gdal_strip_rows(const gdal_ds *ds)
{
    (void)ds;
    return 0;
}

vf_status gdal_read(gdal_ds *ds, int nbands, double x0, double y0, double w, double h, int bw,
                    int bh, float *out, vf_err *e)
{
    (void)ds, (void)nbands, (void)x0, (void)y0, (void)w, (void)h, (void)bw, (void)bh, (void)out;
    return err_set(e, VF_ERR_UNSUPPORTED, NO_GDAL);
}

vf_status gdal_load(const char *path, arena *a, raster *out, char *driver, vf_err *e)
{
    (void)path, (void)a, (void)out, (void)driver;
    return err_set(e, VF_ERR_UNSUPPORTED, NO_GDAL);
}

#else

#include <dlfcn.h>
#include <pthread.h>

#include <cpl_conv.h>
#include <cpl_error.h>
#include <gdal.h>
#include <gdal_utils.h>
#include <ogr_srs_api.h>

struct gdal_ds {
    GDALDatasetH h;
    gdal_desc d;
    int has_nodata[4];
    double nodata[4];
    int masked; /* band 1's mask is a per-dataset mask or alpha */
    double mul[4], add[4]; /* value = raw * mul + add: the band's scale, offset and unit, in metres */
    int flip;              /* a south-up file: row 0 of the raster is the south row */
    int pal;               /* band 1 is palette indices, read as RGB through rgb[] */
    float rgb[256][3];     /* the palette; NaN for entries with alpha 0 (voids) */
};

static pthread_once_t once = PTHREAD_ONCE_INIT;

/* libgdal is opened on first use (dlopen), not linked: its ~110 libraries
 * would cost every vfly command ~50 ms of start-up (0.04-0.05 s of CPU),
 * GDAL input or not. Each GDAL function vfly calls is a pointer of the
 * header's own type in api, filled by dlsym. */
#ifndef VF_GDAL_SONAME
#define VF_GDAL_SONAME "libgdal.so"
#endif
#define GDAL_FNS(X) \
    X(CPLErrorReset) \
    X(CPLGetConfigOption) \
    X(CPLGetLastErrorMsg) \
    X(CPLSetErrorHandler) \
    X(GDALAllRegister) \
    X(GDALBuildVRT) \
    X(GDALBuildVRTOptionsFree) \
    X(GDALBuildVRTOptionsNew) \
    X(GDALClose) \
    X(GDALDataTypeIsComplex) \
    X(GDALDatasetRasterIOEx) \
    X(GDALGetBlockSize) \
    X(GDALGetColorEntry) \
    X(GDALGetColorEntryCount) \
    X(GDALGetDatasetDriver) \
    X(GDALGetDriverShortName) \
    X(GDALGetGeoTransform) \
    X(GDALGetMaskBand) \
    X(GDALGetMaskFlags) \
    X(GDALGetOverviewCount) \
    X(GDALGetRasterBand) \
    X(GDALGetRasterColorInterpretation) \
    X(GDALGetRasterColorTable) \
    X(GDALGetRasterCount) \
    X(GDALGetRasterDataType) \
    X(GDALGetRasterNoDataValue) \
    X(GDALGetRasterOffset) \
    X(GDALGetRasterScale) \
    X(GDALGetRasterUnitType) \
    X(GDALGetRasterXSize) \
    X(GDALGetRasterYSize) \
    X(GDALGetSpatialRef) \
    X(GDALOpenEx) \
    X(GDALRasterIOEx) \
    X(GDALSetCacheMax64) \
    X(OSRGetLinearUnits) \
    X(OSRIsGeographic) \
    X(CPLQuietErrorHandler)

static struct gdal_api {
#define GDAL_FN_PTR(f) __typeof__(&f) f;
    GDAL_FNS(GDAL_FN_PTR)
#undef GDAL_FN_PTR
} api;
static int loaded;          /* api is filled */
static char load_err[200];  /* else why not */

#define GDAL_IN_CACHE_MB 96

static void init_gdal(void)
{
    void *h = dlopen(VF_GDAL_SONAME, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        snprintf(load_err, sizeof load_err, "%s", dlerror());
        return;
    }
#define GDAL_FN_LOAD(f)                                                                            \
    {                                                                                              \
        void *p = dlsym(h, #f);                                                                    \
        if (!p) {                                                                                  \
            snprintf(load_err, sizeof load_err, "%s has no %s", VF_GDAL_SONAME, #f);               \
            return;                                                                                \
        }                                                                                          \
        memcpy(&api.f, &p, sizeof p);                                                              \
    }
    GDAL_FNS(GDAL_FN_LOAD)
#undef GDAL_FN_LOAD
    api.CPLSetErrorHandler(api.CPLQuietErrorHandler); /* messages go through vf_err */
    api.GDALAllRegister();
    /* GDAL's block cache defaults to 5% of RAM, which holds a whole mid-size
     * file decoded; vfly reads windows, so a bounded cache suffices (the
     * GDAL_CACHEMAX setting still overrides) */
    if (!api.CPLGetConfigOption("GDAL_CACHEMAX", NULL))
        api.GDALSetCacheMax64((GIntBig)GDAL_IN_CACHE_MB << 20);
    loaded = 1;
}

int gdal_available(void)
{
    pthread_once(&once, init_gdal);
    return loaded;
}

/* GDAL's last message, on one line. */
static const char *last_msg(char *buf, size_t cap)
{
    const char *m = api.CPLGetLastErrorMsg();
    snprintf(buf, cap, "%s", m && *m ? m : "not a format it recognises");
    for (char *p = buf; *p; p++)
        if (*p == '\n' || *p == '\r')
            *p = ' ';
    return buf;
}

static vf_type type_of(GDALDataType t)
{
    switch (t) {
    case GDT_Byte:
        return VF_TYPE_U8;
    case GDT_UInt16:
        return VF_TYPE_U16;
    case GDT_Int16:
        return VF_TYPE_S16;
    default:
        return VF_TYPE_F32;
    }
}

/* v, or v rounded to a multiple of 1/scale when it lies within 1e-3 of
 * that step of it. */
static double snap(double v, double scale)
{
    double r = round(v * scale) / scale;
    return fabs(r - v) < 1e-3 / scale ? r : v;
}

/* Metres per unit of a band's unit name (GDALGetRasterUnitType): 1 for
 * metres and for names that are not a length (a colour band's "DN"), so
 * only the lengths named here are converted. */
static double unit_metres(const char *u)
{
    static const struct {
        const char *name;
        double m;
    } units[] = {
        {"ft", 0.3048},
        {"foot", 0.3048},
        {"feet", 0.3048},
        {"international foot", 0.3048},
        {"international feet", 0.3048},
        {"us-ft", 1200.0 / 3937.0},
        {"ftus", 1200.0 / 3937.0},
        {"us ft", 1200.0 / 3937.0},
        {"us_ft", 1200.0 / 3937.0},
        {"us survey foot", 1200.0 / 3937.0},
        {"us survey feet", 1200.0 / 3937.0},
        {"us_survey_foot", 1200.0 / 3937.0},
        {"foot_us", 1200.0 / 3937.0},
        {"km", 1000.0},
        {"dm", 0.1},
        {"cm", 0.01},
        {"mm", 0.001},
    };
    for (size_t i = 0; u && i < sizeof units / sizeof units[0]; i++)
        if (!strcasecmp(u, units[i].name))
            return units[i].m;
    return 1;
}

static vf_status describe(gdal_ds *ds, const char *name, vf_err *e)
{
    gdal_desc *d = &ds->d;
    memset(d, 0, sizeof *d);
    d->width = api.GDALGetRasterXSize(ds->h);
    d->height = api.GDALGetRasterYSize(ds->h);
    int bands = api.GDALGetRasterCount(ds->h);
    if (bands < 1)
        return err_set(e, VF_ERR_FORMAT, "%s: no raster bands", name);
    if (bands > 4)
        return err_set(e, VF_ERR_UNSUPPORTED, "%s: %d bands (1 to 4 supported)", name, bands);
    if (d->width < 1 || d->height < 1 || d->width > FMT_MAX_SIDE || d->height > FMT_MAX_SIDE)
        return err_set(e, VF_ERR_RANGE, "%s: size %dx%d outside 1..%d", name, d->width, d->height,
                       FMT_MAX_SIDE);
    d->channels = bands;
    GDALRasterBandH b1 = api.GDALGetRasterBand(ds->h, 1);
    GDALDataType t = api.GDALGetRasterDataType(b1);
    if (api.GDALDataTypeIsComplex(t))
        return err_set(e, VF_ERR_UNSUPPORTED, "%s: complex samples", name);
    d->type = type_of(t);
    d->overviews = api.GDALGetOverviewCount(b1);
    GDALDriverH drv = api.GDALGetDatasetDriver(ds->h);
    const char *dn = drv ? api.GDALGetDriverShortName(drv) : "gdal";
    size_t k = 0;
    for (; dn[k] && k + 1 < sizeof d->driver; k++)
        d->driver[k] = (char)(dn[k] >= 'A' && dn[k] <= 'Z' ? dn[k] - 'A' + 'a' : dn[k]);
    d->driver[k] = 0;
    GDALColorTableH ct = api.GDALGetRasterColorTable(b1);
    if (bands == 1 && ct && api.GDALGetRasterColorInterpretation(b1) == GCI_PaletteIndex &&
        (t == GDT_Byte || t == GDT_UInt16)) {
        /* palette indices (GIF, BMP, a paletted TIFF): colour, as the
         * native PNG reader expands its palettes */
        ds->pal = 1;
        d->channels = 3;
        d->type = VF_TYPE_U8;
        int n = api.GDALGetColorEntryCount(ct);
        for (int i = 0; i < 256; i++) {
            const GDALColorEntry *c = i < n ? api.GDALGetColorEntry(ct, i) : NULL;
            int clear = !c || c->c4 == 0;
            ds->rgb[i][0] = clear ? NAN : (float)c->c1;
            ds->rgb[i][1] = clear ? NAN : (float)c->c2;
            ds->rgb[i][2] = clear ? NAN : (float)c->c3;
        }
    }
    int scaled = 0;
    for (int i = 0; i < bands; i++) {
        GDALRasterBandH b = api.GDALGetRasterBand(ds->h, i + 1);
        ds->nodata[i] = api.GDALGetRasterNoDataValue(b, &ds->has_nodata[i]);
        /* the values the file states: raw * scale + offset, in its unit */
        int hs = 0, ho = 0;
        double sc = api.GDALGetRasterScale(b, &hs), of = api.GDALGetRasterOffset(b, &ho);
        double u = unit_metres(api.GDALGetRasterUnitType(b));
        ds->mul[i] = (hs ? sc : 1) * u;
        ds->add[i] = (ho ? of : 0) * u;
        if (!isfinite(ds->mul[i]) || ds->mul[i] == 0 || !isfinite(ds->add[i]))
            return err_set(e, VF_ERR_FORMAT, "%s: band %d has scale %g and offset %g", name,
                           i + 1, hs ? sc : 1, ho ? of : 0);
        scaled |= ds->mul[i] != 1 || ds->add[i] != 0;
    }
    if (scaled && ds->pal)
        return err_set(e, VF_ERR_UNSUPPORTED, "%s: a palette band with a scale or offset", name);
    if (scaled)
        d->type = VF_TYPE_F32; /* scaled samples are no longer the stored integers */
    int mf = api.GDALGetMaskFlags(b1);
    ds->masked = !(mf & (GMF_ALL_VALID | GMF_NODATA)) && (mf & (GMF_PER_DATASET | GMF_ALPHA));

    double gt[6];
    if (api.GDALGetGeoTransform(ds->h, gt) != CE_None)
        return VF_OK; /* no georeference */
    if (gt[2] != 0 || gt[4] != 0 || !(gt[1] > 0) || gt[5] == 0 || !isfinite(gt[5]))
        return err_set(e, VF_ERR_UNSUPPORTED,
                       "%s: rotated or east-to-west geotransform (make it north-up first, e.g. "
                       "gdalwarp)",
                       name);
    if (gt[5] > 0) { /* south-up: read bottom row first, as if north-up */
        ds->flip = 1;
        gt[3] += gt[5] * d->height;
        gt[5] = -gt[5];
    }
    OGRSpatialReferenceH srs = api.GDALGetSpatialRef(ds->h);
    int geographic;
    if (srs) {
        geographic = api.OSRIsGeographic(srs) != 0;
        double lu = geographic ? 1 : api.OSRGetLinearUnits(srs, NULL); /* metres per map unit */
        if (lu > 0 && isfinite(lu) && lu != 1)
            for (int i = 0; i < 6; i++)
                gt[i] *= i == 2 || i == 4 ? 1 : lu;
    } else
        geographic = gt[0] >= -180.5 && gt[0] + gt[1] * d->width <= 360.5 && gt[3] <= 90.5 &&
                     gt[3] + gt[5] * d->height >= -90.5 && gt[1] < 0.1 && -gt[5] < 0.1;
    geo *g = &d->g;
    g->valid = 1;
    g->geographic = geographic;
    /* pixel centres; values within rounding of a round number (5 for
     * 4.9958333 + 0.0041666) are taken as that number, as the native
     * readers state them */
    double k2 = geographic ? 3600.0 : 1.0;
    g->west = snap(gt[0] + 0.5 * gt[1], 1e9);
    g->north = snap(gt[3] + 0.5 * gt[5], 1e9);
    g->dx = snap(gt[1] * k2, 1e6);
    g->dy = snap(-gt[5] * k2, 1e6);
    g->east = g->west + (double)(d->width - 1) * g->dx / k2;
    g->south = g->north - (double)(d->height - 1) * g->dy / k2;
    return VF_OK;
}

vf_status gdal_open(const char *const *paths, int n, gdal_ds **out, vf_err *e)
{
    *out = NULL;
    if (!gdal_available())
        return err_set(e, VF_ERR_UNSUPPORTED, "%s: GDAL could not be loaded (%s)",
                       n > 0 ? paths[0] : "input", load_err);
    char msg[200];
    gdal_ds *ds = calloc(1, sizeof *ds);
    if (!ds)
        return err_set(e, VF_ERR_NOMEM, "%s: out of memory", paths[0]);
    api.CPLErrorReset();
    if (n == 1) {
        ds->h = api.GDALOpenEx(paths[0], GDAL_OF_RASTER | GDAL_OF_READONLY, NULL, NULL, NULL);
        if (!ds->h) {
            free(ds);
            return err_set(e, VF_ERR_FORMAT,
                           "%s: unrecognised format (raw data needs an ENVI .hdr or --raw "
                           "WxH:TYPE; GDAL: %s)",
                           paths[0], last_msg(msg, sizeof msg));
        }
    } else {
        /* every input must open on its own first, for a message naming it */
        for (int i = 0; i < n; i++) {
            GDALDatasetH t = api.GDALOpenEx(paths[i], GDAL_OF_RASTER | GDAL_OF_READONLY, NULL, NULL,
                                        NULL);
            if (!t) {
                free(ds);
                return err_set(e, VF_ERR_FORMAT, "%s: not a raster GDAL reads (GDAL: %s)",
                               paths[i], last_msg(msg, sizeof msg));
            }
            api.GDALClose(t);
        }
        GDALBuildVRTOptions *o = api.GDALBuildVRTOptionsNew(NULL, NULL);
        int usage = 0;
        ds->h = api.GDALBuildVRT("", n, NULL, paths, o, &usage);
        api.GDALBuildVRTOptionsFree(o);
        if (!ds->h) {
            free(ds);
            return err_set(e, VF_ERR_FORMAT, "%s: cannot mosaic with the other inputs (GDAL: %s)",
                           paths[0], last_msg(msg, sizeof msg));
        }
    }
    vf_status st = describe(ds, paths[0], e);
    if (st) {
        gdal_close(ds);
        return st;
    }
    *out = ds;
    return VF_OK;
}

void gdal_close(gdal_ds *ds)
{
    if (!ds)
        return;
    if (ds->h)
        api.GDALClose(ds->h);
    free(ds);
}

const gdal_desc *gdal_describe(const gdal_ds *ds) { return &ds->d; }

int gdal_strip_rows(const gdal_ds *ds)
{
    int bx = 0, by = 0;
    api.GDALGetBlockSize(api.GDALGetRasterBand(ds->h, 1), &bx, &by);
    by = by < 1 ? 1 : by;
    size_t row = (size_t)ds->d.width * (size_t)ds->d.channels;
    size_t strip = (size_t)by * ((((size_t)1 << 22) / row / (size_t)by) + 1);
    if (strip * row > ((size_t)1 << 24)) /* a strip TIFF's one block of the whole image */
        strip = ((size_t)1 << 24) / row > 0 ? ((size_t)1 << 24) / row : 1;
    return strip < (size_t)ds->d.height ? (int)strip : ds->d.height;
}

/* nodata and mask -> NaN over a buffer of bw x bh x nb samples. */
static vf_status apply_voids(gdal_ds *ds, int nb, int xo, int yo, int xs, int ys, int bw, int bh,
                             GDALRasterIOExtraArg *ex, float *out, int stride, vf_err *e)
{
    for (int b = 0; b < nb; b++) {
        if (!ds->has_nodata[b])
            continue;
        float nd = (float)ds->nodata[b];
        for (int y = 0; y < bh; y++)
            for (int x = 0; x < bw; x++) {
                float *v = &out[((size_t)y * (size_t)stride + (size_t)x) * (size_t)nb + (size_t)b];
                if (*v == nd)
                    *v = NAN;
            }
    }
    if (!ds->masked)
        return VF_OK;
    unsigned char *m = malloc((size_t)bw * (size_t)bh);
    if (!m)
        return err_set(e, VF_ERR_NOMEM, "mask: out of memory");
    GDALRasterBandH mb = api.GDALGetMaskBand(api.GDALGetRasterBand(ds->h, 1));
    char msg[200];
    api.CPLErrorReset();
    if (api.GDALRasterIOEx(mb, GF_Read, xo, yo, xs, ys, m, bw, bh, GDT_Byte, 1, bw, ex) != CE_None) {
        free(m);
        return err_set(e, VF_ERR_IO, "GDAL: %s", last_msg(msg, sizeof msg));
    }
    for (int y = 0; y < bh; y++)
        for (int x = 0; x < bw; x++)
            if (!m[(size_t)y * (size_t)bw + (size_t)x])
                for (int b = 0; b < nb; b++)
                    out[((size_t)y * (size_t)stride + (size_t)x) * (size_t)nb + (size_t)b] = NAN;
    free(m);
    return VF_OK;
}

/* Buffer pixels [b0, b1) of one axis that touch [0, n), split where a
 * pixel is cut by the raster's edge: up to 3 segments, each with its
 * window [w0, w1) in raster posts. Returns the segment count. */
typedef struct seg {
    int b0, b1;
    double w0, w1;
} seg;
static int segments(double x0, double f, int bw, int n, seg out[3])
{
    int k0 = (int)floor(-x0 / f + 1e-9), k1 = (int)ceil((n - x0) / f - 1e-9);
    k0 = k0 < 0 ? 0 : k0;
    k1 = k1 > bw ? bw : k1;
    if (k1 <= k0)
        return 0;
    /* full pixels lie inside [0, n) */
    int f0 = (int)ceil(-x0 / f - 1e-9), f1 = (int)floor((n - x0) / f + 1e-9);
    f0 = f0 < k0 ? k0 : f0;
    f1 = f1 > k1 ? k1 : f1;
    int m = 0;
    if (f1 <= f0) { /* one pixel covers the whole raster span */
        out[m++] = (seg){k0, k1, fmax(0, x0 + k0 * f), fmin(n, x0 + k1 * f)};
        return m;
    }
    if (k0 < f0)
        out[m++] = (seg){k0, f0, 0, x0 + f0 * f};
    out[m++] = (seg){f0, f1, x0 + f0 * f, x0 + f1 * f};
    if (f1 < k1)
        out[m++] = (seg){f1, k1, x0 + f1 * f, n};
    return m;
}

vf_status gdal_read(gdal_ds *ds, int nb, double x0, double y0, double w, double h, int bw, int bh,
                    float *out, vf_err *e)
{
    const gdal_desc *d = &ds->d;
    if (nb < 1 || nb > d->channels)
        nb = d->channels;
    if (ds->pal && nb != 3)
        return err_set(e, VF_ERR_INVALID, "GDAL: a palette band reads as its 3 colour channels");
    if (ds->flip) /* the same rows counted from the south; flipped back below */
        y0 = d->height - y0 - h;
    size_t total = (size_t)bw * (size_t)bh * (size_t)nb;
    for (size_t i = 0; i < total; i++)
        out[i] = NAN;
    int nr = ds->pal ? 1 : nb; /* bands read: a palette's indices land in channel 0 */
    double fx = w / bw, fy = h / bh;
    seg sx[3], sy[3];
    int nx = segments(x0, fx, bw, d->width, sx), ny = segments(y0, fy, bh, d->height, sy);
    /* each rectangle maps its window exactly onto its buffer pixels */
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
            int nbw = sx[i].b1 - sx[i].b0, nbh = sy[j].b1 - sy[j].b0;
            double wx0 = sx[i].w0, wx1 = sx[i].w1, wy0 = sy[j].w0, wy1 = sy[j].w1;
            int ix0 = (int)floor(wx0 + 1e-9), iy0 = (int)floor(wy0 + 1e-9);
            int ix1 = (int)ceil(wx1 - 1e-9), iy1 = (int)ceil(wy1 - 1e-9);
            GDALRasterIOExtraArg ex;
            INIT_RASTERIO_EXTRA_ARG(ex);
            if (nbw != ix1 - ix0 || nbh != iy1 - iy0) {
                /* indices do not average: the nearest entry, then its colour */
                ex.eResampleAlg = ds->pal ? GRIORA_NearestNeighbour : GRIORA_Average;
                ex.bFloatingPointWindowValidity = TRUE;
                ex.dfXOff = wx0;
                ex.dfYOff = wy0;
                ex.dfXSize = wx1 - wx0;
                ex.dfYSize = wy1 - wy0;
            }
            float *dst = out + ((size_t)sy[j].b0 * (size_t)bw + (size_t)sx[i].b0) * (size_t)nb;
            GSpacing ps = (GSpacing)sizeof(float) * nb, ls = ps * bw;
            char msg[200];
            api.CPLErrorReset();
            if (api.GDALDatasetRasterIOEx(ds->h, GF_Read, ix0, iy0, ix1 - ix0, iy1 - iy0, dst, nbw,
                                      nbh, GDT_Float32, nr, NULL, ps, ls, sizeof(float),
                                      &ex) != CE_None)
                return err_set(e, VF_ERR_IO, "GDAL: %s", last_msg(msg, sizeof msg));
            vf_status st =
                apply_voids(ds, nb, ix0, iy0, ix1 - ix0, iy1 - iy0, nbw, nbh, &ex, dst, bw, e);
            if (st)
                return st;
        }
    for (size_t i = 0; ds->pal && i < total; i += 3) {
        float k = out[i];
        const float *c = k >= 0 && k < 256 ? ds->rgb[(int)k] : NULL; /* NaN: a void */
        for (int j = 0; j < 3; j++)
            out[i + (size_t)j] = c ? c[j] : NAN;
    }
    for (int b = 0; b < nb && !ds->pal; b++)
        if (ds->mul[b] != 1 || ds->add[b] != 0)
            for (size_t i = (size_t)b; i < total; i += (size_t)nb)
                out[i] = (float)(out[i] * ds->mul[b] + ds->add[b]);
    size_t row = (size_t)bw * (size_t)nb;
    for (int y = 0; ds->flip && y < bh / 2; y++) {
        float *p = out + (size_t)y * row, *q = out + (size_t)(bh - 1 - y) * row;
        for (size_t i = 0; i < row; i++) {
            float t = p[i];
            p[i] = q[i];
            q[i] = t;
        }
    }
    return VF_OK;
}

vf_status gdal_load(const char *path, arena *a, raster *out, char *driver, vf_err *e)
{
    gdal_ds *ds;
    vf_status st = gdal_open(&path, 1, &ds, e);
    if (st)
        return st;
    const gdal_desc *d = &ds->d;
    size_t samples = (size_t)d->width * (size_t)d->height * (size_t)d->channels;
    if (samples > FMT_MAX_SAMPLES) {
        err_set(e, VF_ERR_RANGE,
                "%dx%dx%d samples exceed the limit of %zu for a raster loaded whole; 'vfly "
                "pack' reads any size by windows, and 'vfly fly' draws the pack",
                d->width, d->height, d->channels, (size_t)FMT_MAX_SAMPLES);
        gdal_close(ds);
        return VF_ERR_RANGE;
    }
    st = fmt_raster_alloc(a, d->width, d->height, d->channels, d->type, out, e);
    if (st) {
        gdal_close(ds);
        return st;
    }
    out->g = d->g;
    if (driver)
        snprintf(driver, 32, "%s", d->driver);
    size_t row = (size_t)d->width * (size_t)d->channels;
    int strip = gdal_strip_rows(ds);
    for (int y = 0; y < d->height && st == VF_OK; y += strip) {
        int hh = d->height - y < strip ? d->height - y : strip;
        st = gdal_read(ds, d->channels, 0, y, d->width, hh, d->width, hh,
                       out->data + (size_t)y * row, e);
    }
    size_t n = row * (size_t)d->height;
    gdal_close(ds);
    if (st)
        return st;
    for (size_t i = 0; i < n; i++)
        out->voids += isnan(out->data[i]) ? 1 : 0;
    return VF_OK;
}

#endif
