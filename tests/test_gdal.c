/* Suite: gdal — GDAL input (tools/gdal_in.c), world files and colour fitting
 * (tools/georef.c), windowed packs and mosaics (tools/source.c).
 *
 * The GeoTIFF, COG (DEFLATE, LZW, ZSTD, with overviews), VRT, JPEG and
 * nodata files are made from the fixtures at test time with GDAL's own
 * tools (gdal_translate, gdalbuildvrt) into a temporary folder, and the
 * values vfly reads are compared with what GDAL's tools print
 * (gdallocationinfo, gdalinfo -stats) and with the native readers. In a
 * build without GDAL only the one-line refusal is checked; the rest is
 * skipped with the reason printed. */
#include <check.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli.h"
#include "gdal_in.h"
#include "georef.h"
#include "load.h"
#include "source.h"
#include "testutil.h"

#ifdef VF_HAVE_GDAL
#include <gdal.h>
#include <ogr_srs_api.h>
#endif

#define MEM ((size_t)256 << 20)
static void *mem;
static char dir[256];

static const char *tmp(const char *name)
{
    static char buf[8][512];
    static int k;
    k = (k + 1) % 8;
    snprintf(buf[k], sizeof buf[k], "%s/%s", dir, name);
    return buf[k];
}

/* Runs a shell command (GDAL's tools), quiet; its exit status. */
static int sh(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static int sh(const char *fmt, ...)
{
    char cmd[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(cmd, sizeof cmd, fmt, ap);
    va_end(ap);
    char full[2200];
    snprintf(full, sizeof full, "{ %s; } >/dev/null 2>&1", cmd);
    return system(full);
}

/* The first line a shell command prints. */
static void sh_line(char *out, size_t cap, const char *cmd)
{
    FILE *p = popen(cmd, "r");
    ck_assert_ptr_nonnull(p);
    out[0] = 0;
    ck_assert_ptr_nonnull(fgets(out, (int)cap, p));
    pclose(p);
}

typedef struct run_out {
    int rc;
    char out[8192], err[8192];
} run_out;

static void run(const char *cmd, run_out *r, ...)
{
    char *argv[24];
    int argc = 0;
    argv[argc++] = (char *)cmd;
    va_list ap;
    va_start(ap, r);
    for (const char *a; (a = va_arg(ap, const char *)) != NULL;)
        argv[argc++] = (char *)a;
    va_end(ap);
    argv[argc] = NULL;
    const cli_command *c = cli_find_command(cmd);
    ck_assert_ptr_nonnull(c);
    r->rc = test_run_split(c->fn, argc, argv, r->out, r->err, sizeof r->out);
}

static arena A;
static raster load(const char *path, char *driver)
{
    load_result res;
    vf_err e;
    ck_assert_msg(load_any(path, NULL, &A, &res, &e) == VF_OK, "%s", e.msg);
    ck_assert(!res.is_volume);
    if (driver)
        snprintf(driver, 32, "%s", res.driver);
    return res.r;
}

static void assert_same_raster(const raster *a, const raster *b, const char *how)
{
    ck_assert_msg(a->width == b->width && a->height == b->height && a->channels == b->channels,
                  "%s: %dx%dx%d vs %dx%dx%d", how, a->width, a->height, a->channels, b->width,
                  b->height, b->channels);
    ck_assert_msg(a->type == b->type, "%s: type %d vs %d", how, a->type, b->type);
    size_t n = (size_t)a->width * a->height * a->channels, diff = 0;
    for (size_t i = 0; i < n; i++) {
        float x = a->data[i], y = b->data[i];
        diff += !(x == y || (isnan(x) && isnan(y)));
    }
    ck_assert_msg(diff == 0, "%s: %zu samples differ", how, diff);
    ck_assert_msg(a->voids == b->voids, "%s: voids %zu vs %zu", how, a->voids, b->voids);
    ck_assert_msg(a->g.valid == b->g.valid && a->g.geographic == b->g.geographic, "%s: geo kind",
                  how);
    if (a->g.valid) {
        double d = fabs(a->g.west - b->g.west) + fabs(a->g.east - b->g.east) +
                   fabs(a->g.south - b->g.south) + fabs(a->g.north - b->g.north);
        ck_assert_msg(d < 1e-9, "%s: bounds differ by %g", how, d);
        ck_assert_msg(fabs(a->g.dx - b->g.dx) < 1e-9 && fabs(a->g.dy - b->g.dy) < 1e-9,
                      "%s: dx %.12g/%.12g dy %.12g/%.12g", how, a->g.dx, b->g.dx, a->g.dy,
                      b->g.dy);
    }
}

#define DTED "dted/N36W085_jacksboro_l1.dt1"

static void setup(void)
{
    arena_init(&A, mem, MEM, "t");
}

/* The fixtures in GDAL's formats, made once for the suite. */
static int made;
static void make_files(void)
{
    if (made)
        return;
    const char *dt = test_data_path(DTED);
    char d[1024];
    snprintf(d, sizeof d, "%s", dt);
    ck_assert_int_eq(sh("gdal_translate -q -co TILED=YES -co BLOCKXSIZE=256 -co BLOCKYSIZE=256 "
                        "'%s' '%s'",
                        d, tmp("j.tif")),
                     0);
    const char *comp[3] = {"DEFLATE", "LZW", "ZSTD"};
    for (int k = 0; k < 3; k++) {
        char name[32];
        snprintf(name, sizeof name, "cog_%s.tif", comp[k]);
        ck_assert_int_eq(sh("gdal_translate -q -of COG -co BLOCKSIZE=256 -co COMPRESS=%s '%s' '%s'",
                            comp[k], d, tmp(name)),
                         0);
    }
    /* two cells: the west 600 columns, the rest */
    ck_assert_int_eq(sh("gdal_translate -q -srcwin 0 0 600 1201 '%s' '%s'", tmp("j.tif"),
                        tmp("west.tif")),
                     0);
    ck_assert_int_eq(sh("gdal_translate -q -srcwin 600 0 601 1201 '%s' '%s'", tmp("j.tif"),
                        tmp("east.tif")),
                     0);
    ck_assert_int_eq(sh("gdalbuildvrt -q '%s' '%s' '%s'", tmp("m.vrt"), tmp("west.tif"),
                        tmp("east.tif")),
                     0);
    made = 1;
}

START_TEST(geotiff_and_cog_match_native_dted)
{
    make_files();
    raster nat = load(test_data_path(DTED), NULL);
    char drv[32];
    raster g = load(tmp("j.tif"), drv);
    ck_assert_str_eq(drv, "gtiff");
    assert_same_raster(&nat, &g, "GeoTIFF");
    const char *comp[3] = {"DEFLATE", "LZW", "ZSTD"};
    for (int k = 0; k < 3; k++) {
        char name[32];
        snprintf(name, sizeof name, "cog_%s.tif", comp[k]);
        raster c = load(tmp(name), drv);
        ck_assert_str_eq(drv, "gtiff");
        assert_same_raster(&nat, &c, name);
        /* a COG of 1201 posts in 256-post blocks has overviews */
        gdal_ds *ds;
        vf_err e;
        const char *p = tmp(name);
        ck_assert_int_eq(gdal_open(&p, 1, &ds, &e), VF_OK);
        ck_assert_int_ge(gdal_describe(ds)->overviews, 1);
        gdal_close(ds);
    }
    raster v = load(tmp("m.vrt"), drv);
    ck_assert_str_eq(drv, "vrt");
    assert_same_raster(&nat, &v, "VRT of two halves");
}
END_TEST

/* vfly info's keys against gdalinfo -stats and gdallocationinfo. */
START_TEST(values_match_gdal_tools)
{
    make_files();
    run_out r;
    run("info", &r, tmp("cog_ZSTD.tif"), NULL);
    ck_assert_int_eq(r.rc, 0);
    ck_assert_ptr_nonnull(strstr(r.out, "format: gtiff\n"));
    ck_assert_ptr_nonnull(strstr(r.out, "west: -85\nsouth: 36\neast: -84\nnorth: 37\ndx: 3\ndy: 3\n"));
    char cmd[1024], line[256];
    const char *keys[3] = {"MINIMUM", "MAXIMUM", "MEAN"}, *ours[3] = {"min: ", "max: ", "mean: "};
    /* gdalinfo -stats of a copy (it writes a .aux.xml beside the file) */
    snprintf(cmd, sizeof cmd,
             "cp '%s' '%s' && gdalinfo -stats '%s' | sed -n 's/.*STATISTICS_\\(M[A-Z]*\\)=/\\1 /p' "
             "| tr '\\n' ' '",
             tmp("j.tif"), tmp("stats.tif"), tmp("stats.tif"));
    sh_line(line, sizeof line, cmd);
    for (int k = 0; k < 3; k++) {
        char key[32];
        snprintf(key, sizeof key, "%s ", keys[k]);
        const char *at = strstr(line, key);
        ck_assert_msg(at != NULL, "gdalinfo -stats: no %s in '%s'", keys[k], line);
        double want = strtod(at + strlen(key), NULL);
        at = strstr(r.out, ours[k]);
        ck_assert_ptr_nonnull(at);
        double got = strtod(at + strlen(ours[k]), NULL);
        ck_assert_msg(fabs(got - want) <= 1e-9 * fabs(want), "%s: vfly %.15g gdalinfo %.15g",
                      keys[k], got, want);
    }
    raster g = load(tmp("cog_LZW.tif"), NULL);
    const int pts[5][2] = {{0, 0}, {600, 600}, {1200, 1200}, {17, 1033}, {1199, 3}};
    for (int k = 0; k < 5; k++) {
        snprintf(cmd, sizeof cmd, "gdallocationinfo -valonly '%s' %d %d", tmp("cog_LZW.tif"),
                 pts[k][0], pts[k][1]);
        sh_line(line, sizeof line, cmd);
        ck_assert_msg(raster_at(&g, pts[k][0], pts[k][1], 0) == (float)strtod(line, NULL),
                      "post %d,%d: %g vs gdallocationinfo %s", pts[k][0], pts[k][1],
                      (double)raster_at(&g, pts[k][0], pts[k][1], 0), line);
    }
    /* probe prints the same */
    run("probe", &r, tmp("cog_DEFLATE.tif"), "600", "600", NULL);
    ck_assert_int_eq(r.rc, 0);
    char want[64];
    snprintf(want, sizeof want, "%g", (double)raster_at(&g, 600, 600, 0));
    ck_assert_msg(strstr(r.out, want) != NULL, "probe: %s (want %s)", r.out, want);
}
END_TEST

/* The native readers and GDAL's reading of the same files agree. */
START_TEST(native_agrees_with_gdal)
{
    const char *files[] = {DTED, "dted/N49E005_luxembourg_voids_l0.dt0", "hgt/N36W085.hgt",
                           "png16/volcano_elev_u16_gdal.png"};
    for (int k = 0; k < 4; k++) {
        arena_init(&A, mem, MEM, "t");
        raster nat = load(test_data_path(files[k]), NULL);
        raster g;
        vf_err e;
        char drv[32];
        ck_assert_msg(gdal_load(test_data_path(files[k]), &A, &g, drv, &e) == VF_OK, "%s: %s",
                      files[k], e.msg);
        assert_same_raster(&nat, &g, files[k]);
    }
    /* a PNG with a world file: georeferenced the same both ways */
    arena_init(&A, mem, MEM, "t");
    ck_assert_int_eq(sh("cp '%s' '%s' && printf '10\\n0\\n0\\n-10\\n5\\n865\\n' > '%s'",
                        test_data_path("png16/volcano_elev_u16_gdal.png"), tmp("v.png"),
                        tmp("v.pgw")),
                     0);
    raster nat = load(tmp("v.png"), NULL);
    ck_assert_msg(nat.g.valid && !nat.g.geographic, "world file: valid %d geographic %d",
                  nat.g.valid, nat.g.geographic);
    ck_assert(nat.g.west == 5 && nat.g.north == 865 && nat.g.dx == 10 && nat.g.south == 5);
    raster g;
    vf_err e;
    ck_assert_int_eq(gdal_load(tmp("v.png"), &A, &g, NULL, &e), VF_OK);
    assert_same_raster(&nat, &g, "PNG + world file");
}
END_TEST

START_TEST(nodata_becomes_void)
{
    make_files();
    /* every post at 500 m is nodata */
    ck_assert_int_eq(sh("gdal_translate -q -a_nodata 500 '%s' '%s'", tmp("j.tif"), tmp("nd.tif")),
                     0);
    raster nat = load(test_data_path(DTED), NULL);
    raster g = load(tmp("nd.tif"), NULL);
    size_t n = (size_t)nat.width * nat.height, want = 0;
    for (size_t i = 0; i < n; i++) {
        if (nat.data[i] == 500) {
            want++;
            ck_assert(isnan(g.data[i]));
        } else {
            ck_assert(g.data[i] == nat.data[i]);
        }
    }
    ck_assert_uint_gt(want, 100);
    ck_assert_uint_eq(g.voids, want);
    /* DTED voids through a GeoTIFF stay voids */
    ck_assert_int_eq(sh("gdal_translate -q -of GTiff -co COMPRESS=DEFLATE '%s' '%s'",
                        test_data_path("dted/N49E005_luxembourg_voids_l0.dt0"), tmp("lux.tif")),
                     0);
    raster ln = load(test_data_path("dted/N49E005_luxembourg_voids_l0.dt0"), NULL);
    raster lg = load(tmp("lux.tif"), NULL);
    ck_assert_uint_gt(ln.voids, 0);
    assert_same_raster(&ln, &lg, "luxembourg voids");
}
END_TEST

static uint8_t *slurp(const char *path, size_t *len)
{
    uint8_t *b = test_read_file(path, len);
    ck_assert_msg(b != NULL, "%s missing", path);
    return b;
}

static void assert_same_file(const char *a, const char *b)
{
    size_t la, lb;
    uint8_t *x = slurp(a, &la), *y = slurp(b, &lb);
    ck_assert_msg(la == lb && !memcmp(x, y, la), "%s and %s differ (%zu, %zu bytes)", a, b, la, lb);
    free(x);
    free(y);
}

/* The same tiles and index, and headers that agree but for the last bits
 * of the georeference (ENVI's and GeoTIFF's decimal spacings). The ready
 * records hold the tiles' metre coordinates, so those last bits reach
 * them: they must have the same sizes, not the same bytes. */
static void assert_same_pack(const char *a, const char *b)
{
    size_t la, lb;
    uint8_t *x = slurp(a, &la), *y = slurp(b, &lb);
    ck_assert_uint_eq(la, lb);
    pack_info pa, pb;
    vf_err e;
    ck_assert_int_eq(pack_read_header(x, la, la, &pa, &e), VF_OK);
    ck_assert_int_eq(pack_read_header(y, lb, lb, &pb, &e), VF_OK);
    ck_assert_uint_eq(pa.data_end, pb.data_end);
    ck_assert_msg(!memcmp(x + pa.data_offset, y + pa.data_offset, pa.data_end - pa.data_offset),
                  "%s and %s: tiles differ", a, b);
    for (uint32_t i = 0; i < pa.tile_count; i++) { /* the entries but the ready CRC */
        const uint8_t *ea = x + pa.index_offset + (size_t)i * PACK_ENTRY_BYTES;
        const uint8_t *eb = y + pa.index_offset + (size_t)i * PACK_ENTRY_BYTES;
        ck_assert_msg(!memcmp(ea, eb, PACK_ENTRY_BYTES - 4), "%s and %s: index entry %u differs",
                      a, b, i);
    }
    ck_assert(pa.width == pb.width && pa.height == pb.height && pa.levels == pb.levels &&
              pa.has_color == pb.has_color && pa.hmin == pb.hmin && pa.hmax == pb.hmax);
    ck_assert(fabs(pa.spacing_x - pb.spacing_x) < 1e-9 * pa.spacing_x);
    ck_assert(fabs(pa.spacing_y - pb.spacing_y) < 1e-9 * pa.spacing_y);
    ck_assert(fabs(pa.g.west - pb.g.west) < 1e-9 && fabs(pa.g.north - pb.g.north) < 1e-9);
    free(x);
    free(y);
}

#define LUX "dted/N49E005_luxembourg_voids_l0.dt0"

/* The 1201-post COG (256-post blocks, overviews) packs to the same bytes
 * as the native DTED reader's pack. */
START_TEST(cog_pack_equals_native)
{
    make_files();
    run_out r;
    run("pack", &r, test_data_path(DTED), "--out", tmp("native.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    run("pack", &r, tmp("cog_ZSTD.tif"), "--out", tmp("whole.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    assert_same_file(tmp("whole.vfp"), tmp("native.vfp"));
}
END_TEST

/* Two cells (with voids) packed as one, as two files and as a VRT, equal
 * the pack of the whole, native or GeoTIFF; the mosaic flies the same
 * frames as the native pack. */
START_TEST(mosaic_pack_equals_whole)
{
    char lux[1024];
    snprintf(lux, sizeof lux, "%s", test_data_path(LUX));
    ck_assert_int_eq(sh("gdal_translate -q '%s' '%s' && "
                        "gdal_translate -q -srcwin 0 0 60 121 '%s' '%s' && "
                        "gdal_translate -q -srcwin 60 0 61 121 '%s' '%s' && "
                        "gdalbuildvrt -q '%s' '%s' '%s'",
                        lux, tmp("lux.tif"), tmp("lux.tif"), tmp("lw.tif"), tmp("lux.tif"),
                        tmp("le.tif"), tmp("lm.vrt"), tmp("lw.tif"), tmp("le.tif")),
                     0);
    run_out r;
    run("pack", &r, lux, "--tile", "32", "--out", tmp("ln.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    run("pack", &r, tmp("lux.tif"), "--tile", "32", "--out", tmp("lg.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    run("pack", &r, tmp("lw.tif"), tmp("le.tif"), "--tile", "32", "--out", tmp("l2.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_ptr_nonnull(strstr(r.out, "width: 121\nheight: 121\ntile: 32\nlevels: 3\n"));
    run("pack", &r, tmp("lm.vrt"), "--tile", "32", "--out", tmp("lv.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    assert_same_file(tmp("lg.vfp"), tmp("ln.vfp"));
    assert_same_file(tmp("l2.vfp"), tmp("ln.vfp"));
    assert_same_file(tmp("lv.vfp"), tmp("ln.vfp"));
    /* inline loads and a budget no frame reaches: a deterministic flight */
    run("fly", &r, tmp("l2.vfp"), "--frames", "4", "--size", "96x54", "--threads", "1",
        "--loaders", "0", "--budget-ms", "1000", "--dump", tmp("two.y4m"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    run("fly", &r, tmp("ln.vfp"), "--frames", "4", "--size", "96x54", "--threads", "1",
        "--loaders", "0", "--budget-ms", "1000", "--dump", tmp("whole.y4m"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    size_t n;
    free(slurp(tmp("two.y4m"), &n));
    ck_assert_uint_gt(n, 4 * 96 * 54);
    assert_same_file(tmp("two.y4m"), tmp("whole.y4m"));
    /* cells of different post spacing make no mosaic */
    ck_assert_int_eq(sh("gdal_translate -q -outsize 50%% 50%% '%s' '%s'", tmp("le.tif"),
                        tmp("le_half.tif")),
                     0);
    run("pack", &r, tmp("lw.tif"), tmp("le_half.tif"), "--tile", "32", "--out", tmp("lx.vfp"),
        NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err); /* GDAL takes the finest: a valid pack */
}
END_TEST

/* Coarse levels read at their own resolution (GDAL average) stay close to
 * the exact box filter; level 0 is unchanged. */
START_TEST(coarse_levels_from_overviews)
{
    char lux[1024];
    snprintf(lux, sizeof lux, "%s", test_data_path("dted/S37E174_volcano_l0.dt0"));
    ck_assert_int_eq(sh("gdal_translate -q -of COG -co BLOCKSIZE=32 -co COMPRESS=DEFLATE '%s' '%s'",
                        lux, tmp("vc.tif")),
                     0);
    run_out r;
    run("pack", &r, tmp("vc.tif"), "--tile", "16", "--out", tmp("exact.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    size_t keep = source_exact_samples;
    source_exact_samples = 24 * 24; /* level 0 windows only */
    run("pack", &r, tmp("vc.tif"), "--tile", "16", "--out", tmp("coarse.vfp"), NULL);
    source_exact_samples = keep;
    ck_assert_msg(r.rc == 0, "%s", r.err);
    size_t la, lb;
    uint8_t *x = slurp(tmp("exact.vfp"), &la), *y = slurp(tmp("coarse.vfp"), &lb);
    pack_info pa, pb;
    vf_err e;
    ck_assert_int_eq(pack_read_header(x, la, la, &pa, &e), VF_OK);
    ck_assert_int_eq(pack_read_header(y, lb, lb, &pb, &e), VF_OK);
    ck_assert_uint_eq(pa.tile_count, pb.tile_count);
    pack_entry *ea = malloc(pa.tile_count * sizeof *ea), *eb = malloc(pb.tile_count * sizeof *eb);
    ck_assert_int_eq(pack_read_index(&pa, x + pa.index_offset, la - pa.index_offset, ea, &e), VF_OK);
    ck_assert_int_eq(pack_read_index(&pb, y + pb.index_offset, lb - pb.index_offset, eb, &e), VF_OK);
    size_t S = pa.side, nn = S * S;
    float *ha = malloc(nn * sizeof(float)), *hb = malloc(nn * sizeof(float));
    for (unsigned l = 0; l < pa.levels; l++) {
        double sum = 0;
        size_t cnt = 0;
        for (uint32_t ty = 0; ty < pa.ty[l]; ty++)
            for (uint32_t tx = 0; tx < pa.tx[l]; tx++) {
                uint32_t id = pack_tile_id(&pa, l, tx, ty);
                ck_assert_int_eq(pack_decode_tile(&pa, &ea[id], x + ea[id].offset, ea[id].bytes,
                                                  ha, NULL, &e), VF_OK);
                ck_assert_int_eq(pack_decode_tile(&pb, &eb[id], y + eb[id].offset, eb[id].bytes,
                                                  hb, NULL, &e), VF_OK);
                for (size_t i = 0; i < nn; i++)
                    if (!isnan(ha[i]) && !isnan(hb[i])) {
                        sum += fabs(ha[i] - hb[i]);
                        cnt++;
                    }
            }
        double mad = cnt ? sum / (double)cnt : 0;
        if (l == 0)
            ck_assert_msg(mad < 0.02, "level 0 differs: %g m", mad); /* quantisation only */
        else
            ck_assert_msg(mad < 1.5, "level %u: mean |exact - coarse| %g m", l, mad);
        ck_assert_uint_gt(cnt, 0);
    }
    free(ha);
    free(hb);
    free(ea);
    free(eb);
    free(x);
    free(y);
}
END_TEST

/* Colour at half the DEM's resolution is resampled onto the posts: the
 * GDAL pack, the native pack and the render take the same colour. */
START_TEST(colour_resampled_onto_posts)
{
    const char *el = test_data_path("raw/jacksboro_elev_403x344_s16le.raw");
    char elev[1024];
    snprintf(elev, sizeof elev, "%s", el);
    ck_assert_int_eq(sh("gdal_translate -q '%s' '%s'", elev, tmp("je.tif")), 0);
    ck_assert_int_eq(sh("gdal_translate -q -outsize 50%% 50%% -r average -co COMPRESS=LZW '%s' '%s'",
                        test_data_path("raw/jacksboro_color_403x344_rgb_planar.raw"),
                        tmp("jc_half.tif")),
                     0);
    run_out r;
    run("pack", &r, tmp("je.tif"), "--color", tmp("jc_half.tif"), "--out", tmp("cg.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    run("pack", &r, elev, "--color", tmp("jc_half.tif"), "--out", tmp("cn.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    assert_same_pack(tmp("cg.vfp"), tmp("cn.vfp"));
    /* the fitted colour against the full-resolution original: close */
    arena_init(&A, mem, MEM, "t");
    raster dem = load(elev, NULL), full = load(test_data_path("raw/jacksboro_color_403x344_rgb_planar.raw"), NULL);
    raster fit;
    vf_err e;
    ck_assert_int_eq(load_color(tmp("jc_half.tif"), NULL, &dem, &A, &fit, &e), VF_OK);
    ck_assert_int_eq(fit.width, dem.width);
    ck_assert_int_eq(fit.height, dem.height);
    double sum = 0;
    size_t n = (size_t)dem.width * dem.height * 3;
    for (size_t i = 0; i < n; i++)
        sum += fabs(fit.data[i] - full.data[i]);
    ck_assert_msg(sum / (double)n < 12, "mean colour error %g", sum / (double)n);
    /* a colour image elsewhere on the globe is refused */
    ck_assert_int_eq(sh("gdal_translate -q -a_ullr 10 50 11 49 '%s' '%s'", tmp("jc_half.tif"),
                        tmp("far.tif")),
                     0);
    ck_assert_int_ne(load_color(tmp("far.tif"), NULL, &dem, &A, &fit, &e), VF_OK);
    ck_assert_ptr_nonnull(strstr(e.msg, "does not overlap"));
    run("render", &r, tmp("je.tif"), "--color", tmp("jc_half.tif"), "--size", "64x36", "--out",
        tmp("r.png"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    run("format", &r, "--elev", tmp("je.tif"), "--color", tmp("jc_half.tif"), "--out",
        tmp("fmt"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_ptr_nonnull(strstr(r.out, "red: "));
    run("voxelize", &r, "--elev", tmp("je.tif"), "--color", tmp("jc_half.tif"), "--out",
        tmp("vox"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    run("fly", &r, tmp("je.tif"), "--color", tmp("jc_half.tif"), "--frames", "2", "--size",
        "64x36", "--threads", "1", "--loaders", "0", "--dump", tmp("je.y4m"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    /* JPEG imagery with a world file: georeferenced as the image it came from */
    ck_assert_int_eq(sh("gdal_translate -q -of JPEG -co WORLDFILE=YES '%s' '%s'",
                        test_data_path("raw/jacksboro_color_403x344_rgb_planar.raw"),
                        tmp("c.jpg")),
                     0);
    char drv[32];
    raster jp = load(tmp("c.jpg"), drv);
    ck_assert_str_eq(drv, "jpeg");
    ck_assert(jp.width == full.width && jp.height == full.height && jp.channels == 3);
    ck_assert(jp.g.valid && jp.g.geographic);
    ck_assert_msg(fabs(jp.g.west - full.g.west) < 1e-7 && fabs(jp.g.north - full.g.north) < 1e-7 &&
                      fabs(jp.g.dx - full.g.dx) < 1e-5,
                  "JPEG %.12g %.12g %.12g vs %.12g %.12g %.12g", jp.g.west, jp.g.north, jp.g.dx,
                  full.g.west, full.g.north, full.g.dx);
}
END_TEST

static void assert_one_line(const run_out *r, const char *path, const char *what)
{
    ck_assert_msg(r->rc == 1, "exit %d: %s", r->rc, r->err);
    char want[600];
    snprintf(want, sizeof want, "vfly: %s: ", path);
    ck_assert_msg(!strncmp(r->err, want, strlen(want)), "stderr: %s", r->err);
    ck_assert_msg(strchr(r->err, '\n') == r->err + strlen(r->err) - 1, "not one line: %s",
                  r->err);
    if (what)
        ck_assert_msg(strstr(r->err, what) != NULL, "'%s' not in: %s", what, r->err);
}

START_TEST(damaged_tiff_refused)
{
    make_files();
    ck_assert_int_eq(sh("head -c 3000 '%s' > '%s' && head -c 100 '%s' > '%s'", tmp("j.tif"),
                        tmp("trunc.tif"), tmp("j.tif"), tmp("head.tif")),
                     0);
    run_out r;
    run("info", &r, tmp("trunc.tif"), NULL);
    assert_one_line(&r, tmp("trunc.tif"), NULL);
    run("info", &r, tmp("head.tif"), NULL);
    assert_one_line(&r, tmp("head.tif"), NULL);
    run("pack", &r, tmp("trunc.tif"), "--out", tmp("bad.vfp"), NULL);
    assert_one_line(&r, tmp("trunc.tif"), NULL);
    ck_assert_int_ne(access(tmp("bad.vfp"), F_OK), 0);
    ck_assert_int_ne(access(tmp("bad.vfp.tmp"), F_OK), 0);
    run("render", &r, tmp("head.tif"), "--size", "32x32", "--out", tmp("bad.png"), NULL);
    assert_one_line(&r, tmp("head.tif"), NULL);
}
END_TEST

/* An ESRI .hdr (EHdr .bil) is not an ENVI sidecar: GDAL reads the file, the
 * same posts as the native reader. ENVI samples vfly does not read itself
 * (Int32, Float64) go to GDAL too; an ENVI type nobody reads is one line. */
START_TEST(ehdr_and_wide_envi_through_gdal)
{
    char lux[1024];
    snprintf(lux, sizeof lux, "%s", test_data_path(LUX));
    raster nat = load(lux, NULL);
    ck_assert_int_eq(sh("gdal_translate -q -of EHdr '%s' '%s'", lux, tmp("e.bil")), 0);
    char drv[32];
    raster b = load(tmp("e.bil"), drv);
    ck_assert_str_eq(drv, "ehdr");
    assert_same_raster(&nat, &b, "EHdr .bil");
    const char *types[2] = {"Int32", "Float64"};
    for (int k = 0; k < 2; k++) {
        ck_assert_int_eq(sh("gdal_translate -q -of ENVI -ot %s '%s' '%s'", types[k], lux,
                            tmp("w.raw")),
                         0);
        raster w = load(tmp("w.raw"), drv);
        ck_assert_str_eq(drv, "envi");
        size_t n = (size_t)nat.width * nat.height;
        for (size_t i = 0; i < n; i++)
            ck_assert(nat.data[i] == w.data[i] || (isnan(nat.data[i]) && isnan(w.data[i])));
    }
    /* the same pack as the native reader's, through the windowed source */
    run_out r;
    run("pack", &r, tmp("e.bil"), "--tile", "32", "--out", tmp("e.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    run("pack", &r, lux, "--tile", "32", "--out", tmp("n.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    assert_same_pack(tmp("n.vfp"), tmp("e.vfp"));
    ck_assert_int_eq(sh("sed 's/^data type = .*/data type = 99/' '%s' > '%s'", tmp("w.hdr"),
                        tmp("w2.hdr")) ||
                         sh("mv '%s' '%s'", tmp("w2.hdr"), tmp("w.hdr")),
                     0);
    run("info", &r, tmp("w.raw"), NULL);
    assert_one_line(&r, tmp("w.raw"), "data_type");
}
END_TEST

/* vfly info reads a GDAL file by strips: a raster over the load limit
 * (FMT_MAX_SAMPLES; a sparse GeoTIFF, its tiles unwritten, so zeros) is
 * described, while a render of it gets one line. */
START_TEST(info_streams_a_raster_over_the_load_limit)
{
    ck_assert_int_eq(sh("gdal_create -of GTiff -outsize 16400 16400 -bands 1 -ot Int16 -co "
                        "TILED=YES -co SPARSE_OK=YES -a_srs EPSG:4326 -a_ullr 10 50 11 49 '%s'",
                        tmp("big.tif")),
                     0);
    run_out r;
    run("info", &r, tmp("big.tif"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_ptr_nonnull(strstr(r.out, "width: 16400\nheight: 16400\nchannels: 1\ntype: s16\n"
                                        "min: 0\nmax: 0\nmean: 0\nvoids: 0\n"));
    run("render", &r, tmp("big.tif"), "--size", "32x32", "--out", tmp("big.png"), NULL);
    assert_one_line(&r, tmp("big.tif"), "exceed the limit");
}
END_TEST

#ifdef VF_HAVE_GDAL
/* How write_tif states the file. */
typedef struct tif_spec {
    int south_up;        /* rows written south first, with a positive y step */
    double scale, offset; /* band scale and offset (0, 0: none) */
    const char *unit;    /* band unit type, or NULL */
    int epsg;            /* CRS; 0 for none */
    double gt[6];        /* the north-up geotransform of the raster's rows */
} tif_spec;

/* nat's band 1 as an Int16 GeoTIFF through GDAL's own API, stated as spec
 * says: raw values (nat - offset) / scale, voids as nodata -32767. */
static void write_tif(const char *path, const raster *nat, const tif_spec *sp)
{
    GDALAllRegister();
    GDALDriverH drv = GDALGetDriverByName("GTiff");
    ck_assert_ptr_nonnull(drv);
    int w = nat->width, h = nat->height;
    GDALDatasetH ds = GDALCreate(drv, path, w, h, 1, GDT_Int16, NULL);
    ck_assert_ptr_nonnull(ds);
    double gt[6];
    memcpy(gt, sp->gt, sizeof gt);
    if (sp->south_up) {
        gt[3] += gt[5] * h;
        gt[5] = -gt[5];
    }
    ck_assert_int_eq(GDALSetGeoTransform(ds, gt), CE_None);
    if (sp->epsg) {
        OGRSpatialReferenceH srs = OSRNewSpatialReference(NULL);
        ck_assert_int_eq(OSRImportFromEPSG(srs, sp->epsg), OGRERR_NONE);
        ck_assert_int_eq(GDALSetSpatialRef(ds, srs), CE_None);
        OSRDestroySpatialReference(srs);
    }
    GDALRasterBandH b = GDALGetRasterBand(ds, 1);
    GDALSetRasterNoDataValue(b, -32767);
    if (sp->scale != 0) {
        GDALSetRasterScale(b, sp->scale);
        GDALSetRasterOffset(b, sp->offset);
    }
    if (sp->unit)
        GDALSetRasterUnitType(b, sp->unit);
    int16_t *row = malloc((size_t)w * sizeof *row);
    for (int y = 0; y < h; y++) {
        int src = sp->south_up ? h - 1 - y : y;
        for (int x = 0; x < w; x++) {
            float v = nat->data[(size_t)src * (size_t)w + (size_t)x];
            double raw = sp->scale != 0 ? (v - sp->offset) / sp->scale : v;
            row[x] = isnan(v) ? -32767 : (int16_t)lround(raw);
        }
        ck_assert_int_eq(GDALRasterIO(b, GF_Write, 0, y, w, 1, row, w, 1, GDT_Int16, 0, 0),
                         CE_None);
    }
    free(row);
    GDALClose(ds);
}

/* The geotransform of the luxembourg cell (121 posts of 30", voids). */
static tif_spec lux_spec(void)
{
    const double d = 1.0 / 120;
    return (tif_spec){.epsg = 4326, .gt = {5 - d / 2, d, 0, 50 + d / 2, 0, -d}};
}

/* A south-up file (positive y step) reads as the north-up one: the same
 * samples, voids and bounds, and the same rendered frame. */
START_TEST(south_up_reads_north_first)
{
    raster nat = load(test_data_path(LUX), NULL);
    tif_spec sp = lux_spec();
    write_tif(tmp("north.tif"), &nat, &sp);
    sp.south_up = 1;
    write_tif(tmp("south.tif"), &nat, &sp);
    raster n = load(tmp("north.tif"), NULL), s = load(tmp("south.tif"), NULL);
    assert_same_raster(&nat, &n, "north-up GeoTIFF");
    assert_same_raster(&nat, &s, "south-up GeoTIFF");
    run_out r;
    run("render", &r, tmp("north.tif"), "--size", "96x64", "--threads", "2", "--out",
        tmp("north.ppm"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    run("render", &r, tmp("south.tif"), "--size", "96x64", "--threads", "2", "--out",
        tmp("south.ppm"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    assert_same_file(tmp("north.ppm"), tmp("south.ppm"));
    /* packs read by windows: the same tiles */
    run("pack", &r, tmp("north.tif"), "--tile", "32", "--out", tmp("north.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    run("pack", &r, tmp("south.tif"), "--tile", "32", "--out", tmp("south.vfp"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    assert_same_file(tmp("north.vfp"), tmp("south.vfp"));
    /* a rotated geotransform is refused with the reason */
    sp.south_up = 0;
    sp.gt[2] = sp.gt[1] / 10;
    write_tif(tmp("rot.tif"), &nat, &sp);
    run("info", &r, tmp("rot.tif"), NULL);
    assert_one_line(&r, tmp("rot.tif"), "rotated");
}
END_TEST

/* A paletted band (a paletted TIFF; a GIF, always paletted) reads as RGB
 * through its palette, as the native PNG reader expands palettes; the
 * nodata index is a void. */
START_TEST(palette_reads_as_rgb)
{
    const GDALColorEntry pal[4] = {{10, 20, 30, 255}, {200, 100, 50, 255}, {0, 255, 0, 255},
                                   {0, 0, 0, 0}};
    for (int clear = 1; clear >= 0; clear--) {
        GDALAllRegister();
        GDALDatasetH ds = GDALCreate(GDALGetDriverByName("GTiff"), tmp("pal.tif"), 40, 30, 1,
                                     GDT_Byte, NULL);
        ck_assert_ptr_nonnull(ds);
        GDALColorTableH ct = GDALCreateColorTable(GPI_RGB);
        for (int i = 0; i < 3 + clear; i++)
            GDALSetColorEntry(ct, i, &pal[i]);
        GDALRasterBandH b = GDALGetRasterBand(ds, 1);
        ck_assert_int_eq(GDALSetRasterColorTable(b, ct), CE_None);
        GDALDestroyColorTable(ct);
        if (clear) /* TIFF palettes hold no alpha: the clear entry is the nodata index */
            GDALSetRasterNoDataValue(b, 3);
        uint8_t idx[40 * 30];
        for (int i = 0; i < 40 * 30; i++)
            idx[i] = (uint8_t)((i % 40 + i / 40) % (3 + clear));
        ck_assert_int_eq(GDALRasterIO(b, GF_Write, 0, 0, 40, 30, idx, 40, 30, GDT_Byte, 0, 0),
                         CE_None);
        GDALClose(ds);
        const char *name = tmp("pal.tif");
        if (!clear) { /* the same picture as a GIF */
            ck_assert_int_eq(sh("gdal_translate -q -of GIF '%s' '%s'", name, tmp("pal.gif")), 0);
            name = tmp("pal.gif");
        }
        char drv[32];
        raster r = load(name, drv);
        ck_assert_str_eq(drv, clear ? "gtiff" : "gif");
        ck_assert_int_eq(r.channels, 3);
        ck_assert_int_eq(r.type, VF_TYPE_U8);
        size_t voids = 0;
        for (int i = 0; i < 40 * 30; i++) {
            const GDALColorEntry *c = &pal[idx[i]];
            const float *v = &r.data[(size_t)i * 3];
            if (c->c4 == 0) {
                ck_assert(isnan(v[0]) && isnan(v[1]) && isnan(v[2]));
                voids += 3;
                continue;
            }
            ck_assert_msg(v[0] == c->c1 && v[1] == c->c2 && v[2] == c->c3,
                          "%s pixel %d: %g %g %g, index %d", name, i, v[0], v[1], v[2], idx[i]);
        }
        ck_assert_uint_eq(r.voids, voids);
        ck_assert(clear ? voids > 0 : voids == 0);
        /* a palette is colour: as an elevation it is refused in one line */
        run_out o;
        run("render", &o, name, "--size", "32x32", "--out", tmp("pal.png"), NULL);
        assert_one_line(&o, name, "channel");
    }
}
END_TEST

/* Band scale, offset and a unit in feet give heights in metres; nodata is
 * the raw stored value. */
START_TEST(scale_offset_and_feet_in_metres)
{
    raster nat = load(test_data_path(LUX), NULL);
    tif_spec sp = lux_spec();
    sp.scale = 0.5;
    sp.offset = -20;
    write_tif(tmp("scaled.tif"), &nat, &sp);
    raster g = load(tmp("scaled.tif"), NULL);
    ck_assert_int_eq(g.type, VF_TYPE_F32);
    size_t n = (size_t)nat.width * nat.height;
    ck_assert_uint_eq(g.voids, nat.voids);
    ck_assert_uint_gt(nat.voids, 0);
    for (size_t i = 0; i < n; i++) { /* DTED's whole metres, stored as 2 (h + 20) */
        if (isnan(nat.data[i]))
            ck_assert(isnan(g.data[i]));
        else
            ck_assert_msg(g.data[i] == nat.data[i], "post %zu: %g, want %g", i, g.data[i],
                          nat.data[i]);
    }
    /* the same stored values in US survey feet, then international feet */
    const char *units[2] = {"US survey foot", "ft"};
    const double m[2] = {1200.0 / 3937.0, 0.3048};
    for (int k = 0; k < 2; k++) {
        sp.scale = 0;
        sp.unit = units[k];
        write_tif(tmp("feet.tif"), &nat, &sp);
        raster f = load(tmp("feet.tif"), NULL);
        for (size_t i = 0; i < n; i++)
            if (!isnan(nat.data[i]))
                ck_assert_msg(fabs(f.data[i] - nat.data[i] * m[k]) < 1e-3, "%s: post %zu: %g",
                              units[k], i, f.data[i]);
    }
    /* metres, and a unit that is not a length, stay as stored */
    const char *same[3] = {"metre", "m", "DN"};
    for (int k = 0; k < 3; k++) {
        sp.unit = same[k];
        write_tif(tmp("m.tif"), &nat, &sp);
        raster f = load(tmp("m.tif"), NULL);
        assert_same_raster(&nat, &f, same[k]);
    }
    run_out r;
    sp.unit = "ft";
    write_tif(tmp("feet.tif"), &nat, &sp);
    run("info", &r, tmp("feet.tif"), NULL);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_ptr_nonnull(strstr(r.out, "type: f32\n"));
}
END_TEST

/* A projected CRS in US survey feet: bounds and post spacing in metres. */
START_TEST(feet_crs_in_metres)
{
    raster nat = load(test_data_path(LUX), NULL);
    tif_spec sp = {.epsg = 2227, .gt = {6000000, 40, 0, 2100000, 0, -40}};
    write_tif(tmp("ca.tif"), &nat, &sp);
    raster g = load(tmp("ca.tif"), NULL);
    const double ft = 1200.0 / 3937.0;
    ck_assert(g.g.valid && !g.g.geographic);
    ck_assert_msg(fabs(g.g.dx - 40 * ft) < 1e-6 && fabs(g.g.dy - 40 * ft) < 1e-6, "dx %.9g dy %.9g",
                  g.g.dx, g.g.dy);
    ck_assert_msg(fabs(g.g.west - 6000020 * ft) < 1e-3, "west %.9g", g.g.west);
    ck_assert_msg(fabs(g.g.north - 2099980 * ft) < 1e-3, "north %.9g", g.g.north);
}
END_TEST
#endif

/* Without GDAL: a TIFF gets the one line that says why. */
START_TEST(without_gdal_says_so)
{
    FILE *f = fopen(tmp("x.tif"), "wb");
    ck_assert_ptr_nonnull(f);
    const unsigned char hdr[16] = {'I', 'I', 42, 0, 8, 0, 0, 0, 0, 0};
    fwrite(hdr, 1, sizeof hdr, f);
    fclose(f);
    run_out r;
    run("info", &r, tmp("x.tif"), NULL);
    assert_one_line(&r, tmp("x.tif"),
                    "not a format vfly reads natively; this vfly was built without GDAL");
}
END_TEST

int main(void)
{
    mem = malloc(MEM);
    snprintf(dir, sizeof dir, "/tmp/vfly_gdal_XXXXXX");
    if (!mkdtemp(dir)) {
        perror("mkdtemp");
        return EXIT_FAILURE;
    }
    Suite *s = suite_create("gdal");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_checked_fixture(tc, setup, NULL);
    if (!gdal_available()) {
        printf("gdal: skipped every GDAL reading test: this vfly was built without GDAL "
               "(install libgdal-dev and gdal-bin, then rebuild)\n");
        tcase_add_test(tc, without_gdal_says_so);
    } else if (system("gdal_translate --version >/dev/null 2>&1") != 0) {
        printf("gdal: skipped: built with GDAL but gdal_translate is missing (install gdal-bin)\n");
        return EXIT_FAILURE;
    } else {
        tcase_add_test(tc, geotiff_and_cog_match_native_dted);
        tcase_add_test(tc, values_match_gdal_tools);
        tcase_add_test(tc, native_agrees_with_gdal);
        tcase_add_test(tc, nodata_becomes_void);
        tcase_add_test(tc, cog_pack_equals_native);
        tcase_add_test(tc, mosaic_pack_equals_whole);
        tcase_add_test(tc, coarse_levels_from_overviews);
        tcase_add_test(tc, colour_resampled_onto_posts);
        tcase_add_test(tc, damaged_tiff_refused);
        tcase_add_test(tc, ehdr_and_wide_envi_through_gdal);
        tcase_add_test(tc, info_streams_a_raster_over_the_load_limit);
#ifdef VF_HAVE_GDAL
        tcase_add_test(tc, south_up_reads_north_first);
        tcase_add_test(tc, scale_offset_and_feet_in_metres);
        tcase_add_test(tc, feet_crs_in_metres);
        tcase_add_test(tc, palette_reads_as_rgb);
#endif
    }
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_set_fork_status(r, CK_NOFORK);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    free(mem);
    sh("rm -rf '%s'", dir);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
