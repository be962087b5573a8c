/* Suite: fmt_roundtrip — every writer, read back, gives identical values
 * (SGI 8/16-bit RLE/verbatim 1-4 channels, PNG 8/16-bit 1-4 channels,
 * PGM/PPM, SLC/TEX compressed and raw, through memory and through files);
 * synthetic DTED cells exercise sign-magnitude, voids, checksums and the
 * zone rule; raw layouts and ENVI headers; absurd headers are refused
 * before any allocation. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "arena.h"
#include "fmt.h"
#include "fmt_dted.h"
#include "fmt_hgt.h"
#include "fmt_pnm.h"
#include "fmt_raw.h"
#include "fmt_sgi.h"
#include "fmt_slc.h"
#include "load.h"
#include "plat.h"
#include "png_raster.h"
#include "save.h"
#include "testutil.h"

static arena A;
static void *amem;
static const size_t ASIZE = (size_t)1 << 30;

static void setup(void)
{
    amem = plat_mem_reserve(ASIZE);
    ck_assert_ptr_nonnull(amem);
    arena_init(&A, amem, ASIZE, "test");
}
static void teardown(void) { plat_mem_release(amem, ASIZE); }

/* A raster of random values in [0, hi] with some long runs (RLE paths). */
static void random_raster(raster *r, int w, int h, int ch, vf_type t, long hi, uint64_t seed)
{
    vf_err e;
    ck_assert_int_eq(fmt_raster_alloc(&A, w, h, ch, t, r, &e), VF_OK);
    size_t n = (size_t)w * h * ch;
    for (size_t k = 0; k < n; k++) {
        uint64_t x = test_rand(&seed);
        if (k > 0 && (x & 3) == 0)
            r->data[k] = r->data[k - 1];
        else
            r->data[k] = (float)((x >> 8) % (uint64_t)(hi + 1));
    }
    /* a run longer than 127 and the extremes */
    for (size_t k = 0; k < n && k < 300; k++)
        r->data[k] = (float)hi;
    r->data[n - 1] = 0;
}

static void same(const raster *a, const raster *b, const char *what)
{
    ck_assert_int_eq(a->width, b->width);
    ck_assert_int_eq(a->height, b->height);
    ck_assert_int_eq(a->channels, b->channels);
    size_t n = (size_t)a->width * a->height * a->channels;
    for (size_t k = 0; k < n; k++)
        ck_assert_msg(a->data[k] == b->data[k], "%s: sample %zu: %g vs %g", what, k,
                      (double)a->data[k], (double)b->data[k]);
}

START_TEST(sgi_every_depth_storage_and_channel_count)
{
    static const int sizes[][2] = {{1, 1}, {7, 1}, {300, 5}, {61, 87}};
    for (int bpc = 1; bpc <= 2; bpc++)
        for (int rle = 0; rle <= 1; rle++)
            for (int ch = 1; ch <= 4; ch++)
                for (int s = 0; s < 4; s++) {
                    arena_mark m = arena_get_mark(&A);
                    raster r, back;
                    random_raster(&r, sizes[s][0], sizes[s][1], ch,
                                  bpc == 1 ? VF_TYPE_U8 : VF_TYPE_U16, bpc == 1 ? 255 : 65535,
                                  (uint64_t)(bpc * 100 + rle * 10 + ch + s * 1000));
                    uint8_t *buf;
                    size_t len;
                    vf_err e;
                    ck_assert_int_eq(fmt_sgi_encode(&r, bpc, rle, &A, &buf, &len, &e), VF_OK);
                    ck_assert_int_eq(fmt_detect(buf, len), FMT_SGI);
                    ck_assert_int_eq(buf[2], rle);
                    ck_assert_int_eq(buf[3], bpc);
                    ck_assert_int_eq(fmt_sgi_read(buf, len, &A, &back, &e), VF_OK);
                    ck_assert_int_eq(back.type, bpc == 1 ? VF_TYPE_U8 : VF_TYPE_U16);
                    same(&r, &back, "sgi");
                    arena_rewind(&A, m);
                }
}
END_TEST

START_TEST(sgi_rows_are_stored_bottom_up)
{
    raster r;
    vf_err e;
    ck_assert_int_eq(fmt_raster_alloc(&A, 2, 2, 1, VF_TYPE_U8, &r, &e), VF_OK);
    r.data[0] = 10, r.data[1] = 11, r.data[2] = 20, r.data[3] = 21; /* top row 10 11 */
    uint8_t *buf;
    size_t len;
    ck_assert_int_eq(fmt_sgi_encode(&r, 1, 0, &A, &buf, &len, &e), VF_OK);
    ck_assert_uint_eq(len, 512 + 4);
    ck_assert_int_eq(buf[512], 20); /* file row 0 = bottom */
    ck_assert_int_eq(buf[514], 10);
}
END_TEST

START_TEST(png_every_depth_and_channel_count)
{
    for (int bits = 8; bits <= 16; bits += 8)
        for (int ch = 1; ch <= 4; ch++) {
            arena_mark m = arena_get_mark(&A);
            raster r, back;
            random_raster(&r, 123, 45, ch, bits == 8 ? VF_TYPE_U8 : VF_TYPE_U16,
                          bits == 8 ? 255 : 65535, (uint64_t)(bits * 7 + ch));
            uint8_t *buf;
            size_t len;
            vf_err e;
            ck_assert_int_eq(png_raster_encode(&r, bits, &A, &buf, &len, &e), VF_OK);
            ck_assert_int_eq(fmt_detect(buf, len), FMT_PNG);
            ck_assert_int_eq(png_raster_decode(buf, len, &A, &back, &e), VF_OK);
            ck_assert_int_eq(back.type, bits == 8 ? VF_TYPE_U8 : VF_TYPE_U16);
            same(&r, &back, "png");
            arena_rewind(&A, m);
        }
}
END_TEST

START_TEST(pnm_grey_and_colour_8_and_16_bit)
{
    for (int ch = 1; ch <= 3; ch += 2)
        for (int mv = 255; mv <= 65535; mv = mv * 257) {
            raster r, back;
            random_raster(&r, 33, 17, ch, mv == 255 ? VF_TYPE_U8 : VF_TYPE_U16, mv,
                          (uint64_t)(ch * mv));
            uint8_t *buf;
            size_t len;
            vf_err e;
            ck_assert_int_eq(fmt_pnm_encode(&r, mv, &A, &buf, &len, &e), VF_OK);
            ck_assert_int_eq(fmt_detect(buf, len), ch == 1 ? FMT_PGM : FMT_PPM);
            ck_assert_int_eq(fmt_pnm_read(buf, len, &A, &back, &e), VF_OK);
            same(&r, &back, "pnm");
        }
    /* comments in the header, and a sample above maxval refused */
    static const char hdr[] = "P5\n# a comment\n2 1\n# another\n100\n\x05\x65";
    raster r;
    vf_err e;
    ck_assert_int_eq(fmt_pnm_read((const uint8_t *)hdr, sizeof hdr - 1, &A, &r, &e),
                     VF_ERR_FORMAT);
    ck_assert_msg(strstr(e.msg, "above maxval") != NULL, "%s", e.msg);
}
END_TEST

static void random_vol(vol8 *v, int nx, int ny, int nz, int ch, uint64_t seed)
{
    v->nx = nx, v->ny = ny, v->nz = nz, v->channels = ch;
    v->spacing[0] = 30.5f, v->spacing[1] = 0.125f, v->spacing[2] = 1e-3f;
    size_t n = (size_t)nx * ny * nz * ch;
    v->data = arena_push(&A, n, 64);
    ck_assert_ptr_nonnull(v->data);
    for (size_t k = 0; k < n; k++) {
        uint64_t x = test_rand(&seed);
        v->data[k] = (x & 1) ? (uint8_t)(x >> 8) : (k ? v->data[k - 1] : 0);
    }
    memset(v->data, 255, n < 500 ? n : 500); /* a run over 127 */
}

START_TEST(slc_and_tex_compressed_and_raw)
{
    for (int ch = 1; ch <= 3; ch += 2)
        for (int comp = 0; comp <= 1; comp++) {
            arena_mark m = arena_get_mark(&A);
            vol8 v, back;
            random_vol(&v, 37, 23, 9, ch, (uint64_t)(ch * 10 + comp));
            uint8_t *buf;
            size_t len;
            vf_err e;
            ck_assert_int_eq(fmt_slc_encode(&v, comp, &A, &buf, &len, &e), VF_OK);
            ck_assert_int_eq(fmt_detect(buf, len), ch == 1 ? FMT_SLC : FMT_TEX);
            ck_assert_int_eq(fmt_slc_read(buf, len, &A, &back, &e), VF_OK);
            ck_assert_int_eq(back.nx, 37);
            ck_assert_int_eq(back.ny, 23);
            ck_assert_int_eq(back.nz, 9);
            ck_assert_int_eq(back.channels, ch);
            for (int k = 0; k < 3; k++)
                ck_assert_float_eq(back.spacing[k], v.spacing[k]);
            ck_assert_mem_eq(back.data, v.data, (size_t)37 * 23 * 9 * ch);
            arena_rewind(&A, m);
        }
}
END_TEST

START_TEST(slc_reads_the_vtk_woolz_layout_with_and_without_icon)
{
    /* 2x2x1, compressed, written the way VolVis/Woolz write it */
    static const uint8_t with_icon[] = "11111\n2 2 1 8\n1 1 1\n0 0 0 1\n1 1 X\x07\x07\x07"
                                       "3 X\x04\x09\x00";
    vol8 v;
    vf_err e;
    ck_assert_int_eq(fmt_slc_read(with_icon, sizeof with_icon - 1, &A, &v, &e), VF_OK);
    ck_assert_int_eq(v.data[0], 9);
    ck_assert_int_eq(v.data[3], 9);
    static const uint8_t no_icon[] = "11111 2 2 1 8 1 1 1 0 0 0 1\n6 X\x84\x01\x02\x03\x04\x00";
    ck_assert_int_eq(fmt_slc_read(no_icon, sizeof no_icon - 1, &A, &v, &e), VF_OK);
    ck_assert_int_eq(v.data[2], 3);
    static const uint8_t overrun[] = "11111 2 2 1 8 1 1 1 0 0 0 1\n3 X\x05\x01\x00";
    ck_assert_int_eq(fmt_slc_read(overrun, sizeof overrun - 1, &A, &v, &e), VF_ERR_FORMAT);
    ck_assert_msg(strstr(e.msg, "slice 0") != NULL, "%s", e.msg);
}
END_TEST

START_TEST(files_through_save_and_load)
{
    char dir[] = "/tmp/vfly_rt_XXXXXX";
    ck_assert_ptr_nonnull(mkdtemp(dir));
    static const char *const exts[] = {"png", "ppm", "pgm", "rgb", "sgi", "bw"};
    uint8_t pix[5 * 4 * 3];
    for (size_t k = 0; k < sizeof pix; k++)
        pix[k] = (uint8_t)(k * 37);
    for (int i = 0; i < 6; i++) {
        int ch = !strcmp(exts[i], "pgm") || !strcmp(exts[i], "bw") ? 1 : 3;
        char path[256];
        snprintf(path, sizeof path, "%s/img.%s", dir, exts[i]);
        vf_err e;
        ck_assert_msg(save_image(path, pix, 5, 4, ch, &e) == VF_OK, "%s", e.msg);
        raster r;
        ck_assert_msg(load_raster(path, NULL, &A, &r, &e) == VF_OK, "%s", e.msg);
        ck_assert_int_eq(r.channels, ch);
        for (int k = 0; k < 5 * 4 * ch; k++)
            ck_assert_float_eq(r.data[k], pix[k]);
        unlink(path);
    }
    /* 16-bit raster through save_raster, and volumes */
    raster r16, back;
    random_raster(&r16, 40, 30, 1, VF_TYPE_U16, 65535, 99);
    char path[256];
    vf_err e;
    save_opts o = {.bits = 16, .sgi_verbatim = 1};
    snprintf(path, sizeof path, "%s/e.rgb", dir);
    ck_assert_int_eq(save_raster(path, &r16, &o, &e), VF_OK);
    ck_assert_int_eq(load_raster(path, NULL, &A, &back, &e), VF_OK);
    same(&r16, &back, "sgi16 file");
    unlink(path);
    vol8 v, vb;
    random_vol(&v, 10, 11, 12, 3, 5);
    snprintf(path, sizeof path, "%s/t.tex", dir);
    ck_assert_int_eq(save_slc(path, &v, &e), VF_ERR_INVALID); /* TEX data into SLC refused */
    ck_assert_int_eq(save_tex(path, &v, &e), VF_OK);
    ck_assert_int_eq(load_vol8(path, &A, &vb, &e), VF_OK);
    ck_assert_mem_eq(vb.data, v.data, 10 * 11 * 12 * 3);
    unlink(path);
    /* a failed write leaves nothing behind */
    snprintf(path, sizeof path, "%s/no/such/dir/x.png", dir);
    ck_assert_int_ne(save_image(path, pix, 5, 4, 3, &e), VF_OK);
    ck_assert_msg(strstr(e.msg, path) != NULL, "%s", e.msg);
    ck_assert_int_eq(rmdir(dir), 0); /* empty: no temporary files left */
}
END_TEST

/* ---- DTED built in memory --------------------------------------------- */
static void put_digits(uint8_t *p, long v, int n)
{
    for (int i = n - 1; i >= 0; i--, v /= 10)
        p[i] = (uint8_t)('0' + v % 10);
}

/* A cell of nx x ny posts, value(i, j) = f; returns the buffer. */
static uint8_t *make_dted(int nx, int ny, int lat, int lon, const int16_t *posts, size_t *len)
{
    size_t rec = 12 + 2 * (size_t)ny;
    size_t n = 80 + 648 + 2700 + (size_t)nx * rec;
    uint8_t *b = arena_push_zero(&A, n, 16);
    memset(b, ' ', 80 + 648 + 2700);
    memcpy(b, "UHL1", 4);
    put_digits(b + 4, labs(lon), 3);
    memcpy(b + 7, "0000", 4);
    b[11] = lon < 0 ? 'W' : 'E';
    put_digits(b + 12, labs(lat), 3);
    memcpy(b + 15, "0000", 4);
    b[19] = lat < 0 ? 'S' : 'N';
    /* tenths of arc second: one degree across the cell when it fits 4 digits */
    put_digits(b + 20, nx > 4 ? 36000 / (nx - 1) : 300, 4);
    put_digits(b + 24, ny > 4 ? 36000 / (ny - 1) : 300, 4);
    put_digits(b + 47, nx, 4);
    put_digits(b + 51, ny, 4);
    memcpy(b + 80, "DSI", 3);
    memcpy(b + 80 + 648, "ACC", 3);
    for (int i = 0; i < nx; i++) {
        uint8_t *r = b + 3428 + (size_t)i * rec;
        r[0] = 0xAA;
        r[3] = (uint8_t)i;
        r[5] = (uint8_t)i;
        for (int j = 0; j < ny; j++) {
            int v = posts[(size_t)i * ny + j];
            int mag = v < 0 ? -v : v;
            r[8 + 2 * j] = (uint8_t)((mag >> 8) | (v < 0 ? 0x80 : 0));
            r[9 + 2 * j] = (uint8_t)mag;
        }
        uint32_t sum = 0;
        for (size_t k = 0; k < rec - 4; k++)
            sum += r[k];
        fmt_put_be32(r + rec - 4, sum);
    }
    *len = n;
    return b;
}

START_TEST(dted_sign_magnitude_voids_orientation_and_checksums)
{
    int16_t posts[3 * 4]; /* 3 longitude lines of 4 posts, south to north */
    for (int i = 0; i < 12; i++)
        posts[i] = (int16_t)(i * 100 - 300);
    posts[5] = -1;       /* 0x8001: -1, not the void */
    posts[6] = DTED_VOID; /* 0xFFFF */
    size_t len;
    uint8_t *b = make_dted(3, 4, -8, -35, posts, &len);
    raster r;
    vf_err e;
    ck_assert_int_eq(fmt_detect(b, len), FMT_DTED);
    ck_assert_msg(fmt_dted_read(b, len, &A, &r, &e) == VF_OK, "%s", e.msg);
    ck_assert_int_eq(r.width, 3);
    ck_assert_int_eq(r.height, 4);
    /* record i = column i; post j (south->north) = row 3 - j */
    ck_assert_float_eq(raster_at(&r, 0, 3, 0), -300);
    ck_assert_float_eq(raster_at(&r, 0, 0, 0), 0);
    ck_assert_float_eq(raster_at(&r, 1, 2, 0), -1);
    ck_assert(isnan(raster_at(&r, 1, 1, 0)));
    ck_assert_uint_eq(r.voids, 1);
    ck_assert_double_eq(r.g.west, -35);
    ck_assert_double_eq(r.g.south, -8);
    ck_assert_double_eq(r.g.dx, 30);
    ck_assert_double_eq(r.g.east, -35 + 60.0 / 3600);
    ck_assert_double_eq(r.g.north, -8 + 90.0 / 3600);
    /* two's complement negatives (other than the void) as GDAL reads them */
    static const uint8_t tc[2] = {0xFF, 0xFE};
    ck_assert_int_eq(fmt_dted_post(tc), -2);
    static const uint8_t sm[2] = {0x80, 0x01};
    ck_assert_int_eq(fmt_dted_post(sm), -1);
    /* a bad checksum names the record */
    b[3428 + 20 + 9] ^= 1;
    ck_assert_int_eq(fmt_dted_read(b, len, &A, &r, &e), VF_ERR_FORMAT);
    ck_assert_msg(strstr(e.msg, "record 2") && strstr(e.msg, "checksum"), "%s", e.msg);
    b[3428 + 20 + 9] ^= 1;
    b[3428 + 20] = 0xAB;
    ck_assert_int_eq(fmt_dted_read(b, len, &A, &r, &e), VF_ERR_FORMAT);
    ck_assert_msg(strstr(e.msg, "sentinel") != NULL, "%s", e.msg);
}
END_TEST

START_TEST(dted_longitude_lines_shrink_with_latitude)
{
    ck_assert_int_eq(fmt_dted_lon_lines(1201, 36), 1201);
    ck_assert_int_eq(fmt_dted_lon_lines(1201, 49), 1201);
    ck_assert_int_eq(fmt_dted_lon_lines(1201, 50), 601);
    ck_assert_int_eq(fmt_dted_lon_lines(1201, -51), 601); /* S51 cell spans 51..50 S */
    ck_assert_int_eq(fmt_dted_lon_lines(1201, -50), 1201);
    ck_assert_int_eq(fmt_dted_lon_lines(1201, 70), 401);
    ck_assert_int_eq(fmt_dted_lon_lines(1201, 75), 301);
    ck_assert_int_eq(fmt_dted_lon_lines(1201, 80), 201);
    ck_assert_int_eq(fmt_dted_lon_lines(121, 60), 61);
    ck_assert_int_eq(fmt_dted_lon_lines(3601, 85), 601);
    /* a 60 N level-0 cell: 61 lines at 60", posts still reach the east edge */
    int16_t posts[61 * 121] = {0};
    size_t len;
    uint8_t *b = make_dted(61, 121, 60, 10, posts, &len);
    raster r;
    vf_err e;
    ck_assert_int_eq(fmt_dted_read(b, len, &A, &r, &e), VF_OK);
    ck_assert_double_eq(r.g.dx, 60);
    ck_assert_double_eq(r.g.dy, 30);
    ck_assert_double_eq(r.g.east, 11);
}
END_TEST

START_TEST(hgt_names_give_the_origin)
{
    int lat, lon;
    ck_assert_int_eq(fmt_hgt_name_origin("/data/N36W085.hgt", &lat, &lon), 0);
    ck_assert_int_eq(lat, 36);
    ck_assert_int_eq(lon, -85);
    ck_assert_int_eq(fmt_hgt_name_origin("s08e174.HGT", &lat, &lon), 0);
    ck_assert_int_eq(lat, -8);
    ck_assert_int_eq(lon, 174);
    ck_assert_int_eq(fmt_hgt_name_origin("tile.hgt", &lat, &lon), -1);
    ck_assert_int_eq(fmt_hgt_name_origin("N95E000.hgt", &lat, &lon), -1);
    raster r;
    vf_err e;
    static const uint8_t small[16] = {0};
    ck_assert_int_eq(fmt_hgt_read(small, sizeof small, "N00E000.hgt", &A, &r, &e),
                     VF_ERR_FORMAT);
}
END_TEST

/* ---- raw and ENVI ------------------------------------------------------ */
START_TEST(raw_every_type_order_and_interleave)
{
    static const vf_type types[] = {VF_TYPE_U8, VF_TYPE_U16, VF_TYPE_S16, VF_TYPE_F32};
    static const float vals[] = {0, 255, 65535, -32768, 32767, -1.5f, 1e-3f, 4300};
    for (int t = 0; t < 4; t++)
        for (int be = 0; be <= 1; be++)
            for (int il = 0; il < 3; il++) {
                int w = 5, h = 3, b = il ? 3 : 1;
                if (il == 0 && t == 0)
                    b = 3; /* planar colour */
                int ts = fmt_raw_type_size(types[t]);
                size_t n = (size_t)w * h * b;
                uint8_t *buf = arena_push(&A, n * (size_t)ts + 7, 16);
                float *want = arena_push_array(&A, n, sizeof(float), 16);
                for (int y = 0; y < h; y++)
                    for (int x = 0; x < w; x++)
                        for (int c = 0; c < b; c++) {
                            size_t k = ((size_t)y * w + x) * b + c;
                            float v = vals[(k * 7 + (size_t)t) % 8];
                            if (types[t] == VF_TYPE_U8)
                                v = (float)((k * 13) % 256);
                            if (types[t] == VF_TYPE_U16)
                                v = fabsf(floorf(v));
                            if (types[t] == VF_TYPE_S16)
                                v = fmaxf(-32768, fminf(32767, floorf(v)));
                            want[k] = v;
                            size_t idx = il == RAW_BSQ   ? ((size_t)c * h + y) * w + x
                                         : il == RAW_BIL ? ((size_t)y * b + c) * w + x
                                                         : k;
                            uint8_t *p = buf + 7 + idx * (size_t)ts;
                            uint32_t u = 0;
                            if (types[t] == VF_TYPE_F32)
                                memcpy(&u, &v, 4);
                            else
                                u = (uint32_t)(int32_t)v;
                            for (int i = 0; i < ts; i++)
                                p[be ? ts - 1 - i : i] = (uint8_t)(u >> (8 * i));
                        }
                fmt_raw_layout l = {.width = w, .height = h, .bands = b, .type = types[t],
                                    .big_endian = be, .interleave = (fmt_interleave)il,
                                    .offset = 7};
                raster r;
                vf_err e;
                ck_assert_msg(fmt_raw_read(buf, n * (size_t)ts + 7, &l, &A, &r, &e) == VF_OK,
                              "%s", e.msg);
                for (size_t k = 0; k < n; k++)
                    ck_assert_msg(r.data[k] == want[k], "type %d be %d il %d k %zu: %g vs %g", t,
                                  be, il, k, (double)r.data[k], (double)want[k]);
                ck_assert_int_eq(fmt_raw_read(buf, n * (size_t)ts + 6, &l, &A, &r, &e),
                                 VF_ERR_FORMAT);
                ck_assert_int_eq(fmt_raw_read(buf, n * (size_t)ts + 8 - 1 + 1, &l, &A, &r, &e),
                                 VF_ERR_FORMAT);
            }
}
END_TEST

START_TEST(raw_specs)
{
    fmt_raw_layout l;
    vf_err e;
    ck_assert_int_eq(fmt_raw_parse_spec("403x344:s16", &l, &e), VF_OK);
    ck_assert(l.width == 403 && l.height == 344 && l.bands == 1 && !l.big_endian);
    ck_assert_int_eq(fmt_raw_parse_spec("10x20:u8:planar", &l, &e), VF_OK);
    ck_assert(l.bands == 3 && l.interleave == RAW_BSQ);
    ck_assert_int_eq(fmt_raw_parse_spec("10x20:u8:be:interleaved", &l, &e), VF_OK);
    ck_assert(l.bands == 3 && l.interleave == RAW_BIP && l.big_endian);
    ck_assert_int_eq(fmt_raw_parse_spec("1201x1201:f32:be", &l, &e), VF_OK);
    ck_assert_int_eq(l.type, VF_TYPE_F32);
    ck_assert_int_eq(fmt_raw_parse_spec("10x20", &l, &e), VF_ERR_INVALID);
    ck_assert_int_eq(fmt_raw_parse_spec("0x20:u8", &l, &e), VF_ERR_INVALID);
    ck_assert_int_eq(fmt_raw_parse_spec("2147483648x2147483648:u8", &l, &e), VF_ERR_INVALID);
    ck_assert_int_eq(fmt_raw_parse_spec("10x20:s32", &l, &e), VF_ERR_INVALID);
    ck_assert_int_eq(fmt_raw_parse_spec("10x20:u8:sideways", &l, &e), VF_ERR_INVALID);
}
END_TEST

START_TEST(envi_headers)
{
    static const char h[] =
        "ENVI\ndescription = {\n  two\n  lines}\nsamples = 95\nlines   = 90\nbands   = 1\n"
        "header offset = 0\nfile type = ENVI Standard\ndata type = 2\ninterleave = bsq\n"
        "byte order = 1\nmap info = {Geographic Lat/Lon, 1, 1, 5.74166666666667, "
        "50.1916666666667, 0.00833333333333334, 0.00833333333333333,WGS-84}\n"
        "data ignore value = -32768\n";
    fmt_raw_layout l;
    vf_err e;
    ck_assert_msg(fmt_raw_parse_envi(h, sizeof h - 1, &l, &e) == VF_OK, "%s", e.msg);
    ck_assert(l.width == 95 && l.height == 90 && l.type == VF_TYPE_S16 && l.big_endian);
    ck_assert(l.has_nodata && l.nodata == -32768);
    ck_assert(l.g.valid && l.g.geographic);
    ck_assert(fabs(l.g.west - (5.74166666666667 + 0.00416666666666667)) < 1e-12);
    ck_assert(fabs(l.g.dx - 30) < 1e-9);
    ck_assert(fabs(l.g.south - (50.1916666666667 - 0.00416666666666667 - 89 * 0.00833333333333333)) <
              1e-12);
    static const char bad[] = "ENVI\nsamples = 10\nlines = 10\ndata type = 5\n";
    ck_assert_int_eq(fmt_raw_parse_envi(bad, sizeof bad - 1, &l, &e), VF_ERR_UNSUPPORTED);
    static const char huge[] = "ENVI\nsamples = 2147483648\nlines = 2147483648\ndata type = 1\n";
    ck_assert_int_eq(fmt_raw_parse_envi(huge, sizeof huge - 1, &l, &e), VF_ERR_FORMAT);
    static const char open[] = "ENVI\nsamples = 10\nmap info = {Geographic";
    ck_assert_int_eq(fmt_raw_parse_envi(open, sizeof open - 1, &l, &e), VF_ERR_FORMAT);
    static const char nodims[] = "ENVI\nbands = 1\n";
    ck_assert_int_eq(fmt_raw_parse_envi(nodims, sizeof nodims - 1, &l, &e), VF_ERR_FORMAT);
}
END_TEST

/* ---- absurd headers: refused with a reason before any allocation -------- */
static uint32_t crc_table[256];
static uint32_t crc32_of(const uint8_t *p, size_t n)
{
    if (!crc_table[1])
        for (uint32_t i = 0; i < 256; i++) {
            uint32_t c = i;
            for (int k = 0; k < 8; k++)
                c = c & 1 ? 0xEDB88320u ^ (c >> 1) : c >> 1;
            crc_table[i] = c;
        }
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; i++)
        c = crc_table[(c ^ p[i]) & 0xff] ^ (c >> 8);
    return c ^ 0xFFFFFFFFu;
}

#define REFUSED(call)                                                                          \
    do {                                                                                       \
        size_t used_ = A.used;                                                                 \
        vf_status st_ = (call);                                                                \
        ck_assert_msg(st_ != VF_OK, "accepted: %s", #call);                                    \
        ck_assert_msg(e.msg[0] != 0, "no reason: %s", #call);                                  \
        ck_assert_msg(A.used == used_, "allocated before refusing: %s (%s)", #call, e.msg);    \
    } while (0)

START_TEST(absurd_headers_are_refused_before_allocating)
{
    raster r;
    vol8 v;
    vf_err e;
    uint8_t sgi[600] = {0};
    fmt_put_be16(sgi, 474);
    sgi[2] = 1, sgi[3] = 2;
    fmt_put_be16(sgi + 4, 3);
    fmt_put_be16(sgi + 6, 65535), fmt_put_be16(sgi + 8, 65535), fmt_put_be16(sgi + 10, 4);
    REFUSED(fmt_sgi_read(sgi, sizeof sgi, &A, &r, &e)); /* RLE tables past the end */
    sgi[2] = 0;
    REFUSED(fmt_sgi_read(sgi, sizeof sgi, &A, &r, &e)); /* verbatim data past the end */
    fmt_put_be16(sgi + 6, 0);
    REFUSED(fmt_sgi_read(sgi, sizeof sgi, &A, &r, &e)); /* zero width */
    /* an RLE run past the row: 4-wide row, run of 127 */
    uint8_t run[512 + 8 + 3] = {0};
    fmt_put_be16(run, 474);
    run[2] = 1, run[3] = 1;
    fmt_put_be16(run + 4, 2);
    fmt_put_be16(run + 6, 4), fmt_put_be16(run + 8, 1), fmt_put_be16(run + 10, 1);
    fmt_put_be32(run + 512, 520), fmt_put_be32(run + 516, 3);
    run[520] = 127, run[521] = 9, run[522] = 0;
    ck_assert_int_eq(fmt_sgi_read(run, sizeof run, &A, &r, &e), VF_ERR_FORMAT);
    ck_assert_msg(strstr(e.msg, "past the row") && strstr(e.msg, "row 0"), "%s", e.msg);

    static const char pnm[] = "P6\n2147483648 2147483648\n255\n";
    REFUSED(fmt_pnm_read((const uint8_t *)pnm, sizeof pnm - 1, &A, &r, &e));
    static const char pnm2[] = "P5\n65535 65535\n65535\n\x00\x01";
    REFUSED(fmt_pnm_read((const uint8_t *)pnm2, sizeof pnm2 - 1, &A, &r, &e));
    static const char pnm0[] = "P5\n0 10\n255\n";
    REFUSED(fmt_pnm_read((const uint8_t *)pnm0, sizeof pnm0 - 1, &A, &r, &e));

    static const char slc[] = "11111\n2147483647 2147483647 2147483647 8\n1 1 1\n0 0 0 1\n1 1 X";
    REFUSED(fmt_slc_read((const uint8_t *)slc, sizeof slc - 1, &A, &v, &e));
    static const char slc2[] = "11111\n60000 60000 60000 8\n1 1 1\n0 0 0 1\n1 1 Xabc3 X\x01";
    REFUSED(fmt_slc_read((const uint8_t *)slc2, sizeof slc2 - 1, &A, &v, &e));
    static const char slc3[] = "11111\n4000 4000 60 8\n1 1 1\n0 0 0 1\n1 1 Xabc3 X\x01";
    REFUSED(fmt_slc_read((const uint8_t *)slc3, sizeof slc3 - 1, &A, &v, &e));
    static const char slc0[] = "11111\n0 4 4 8\n1 1 1\n0 0 0 0\n";
    REFUSED(fmt_slc_read((const uint8_t *)slc0, sizeof slc0 - 1, &A, &v, &e));

    int16_t posts[4] = {0};
    size_t len;
    uint8_t *d = make_dted(2, 2, 0, 0, posts, &len);
    put_digits(d + 47, 9999, 4);
    put_digits(d + 51, 9999, 4);
    REFUSED(fmt_dted_read(d, len, &A, &r, &e));
    put_digits(d + 47, 0, 4);
    REFUSED(fmt_dted_read(d, len, &A, &r, &e));

    /* a PNG claiming 2^31-1 x 2^31-1 (valid CRC) */
    raster small;
    random_raster(&small, 4, 4, 1, VF_TYPE_U8, 255, 1);
    uint8_t *png;
    size_t plen;
    ck_assert_int_eq(png_raster_encode(&small, 8, &A, &png, &plen, &e), VF_OK);
    fmt_put_be32(png + 16, 0x7fffffff);
    fmt_put_be32(png + 20, 0x7fffffff);
    fmt_put_be32(png + 29, crc32_of(png + 12, 17));
    REFUSED(png_raster_decode(png, plen, &A, &r, &e));
    fmt_put_be32(png + 16, 0);
    fmt_put_be32(png + 29, crc32_of(png + 12, 17));
    REFUSED(png_raster_decode(png, plen, &A, &r, &e));
}
END_TEST

int main(void)
{
    Suite *s = suite_create("fmt_roundtrip");
    TCase *tc = tcase_create("roundtrip");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, sgi_every_depth_storage_and_channel_count);
    tcase_add_test(tc, sgi_rows_are_stored_bottom_up);
    tcase_add_test(tc, png_every_depth_and_channel_count);
    tcase_add_test(tc, pnm_grey_and_colour_8_and_16_bit);
    tcase_add_test(tc, slc_and_tex_compressed_and_raw);
    tcase_add_test(tc, slc_reads_the_vtk_woolz_layout_with_and_without_icon);
    tcase_add_test(tc, files_through_save_and_load);
    tcase_add_test(tc, dted_sign_magnitude_voids_orientation_and_checksums);
    tcase_add_test(tc, dted_longitude_lines_shrink_with_latitude);
    tcase_add_test(tc, hgt_names_give_the_origin);
    tcase_add_test(tc, raw_every_type_order_and_interleave);
    tcase_add_test(tc, raw_specs);
    tcase_add_test(tc, envi_headers);
    tcase_add_test(tc, absurd_headers_are_refused_before_allocating);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
