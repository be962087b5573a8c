/* Suite: media_seq — time-varying media: `vfly media-pack` (tools/
 * cmd_media_pack.c) voxelizes a 100-frame smoke plume (VTK unstructured
 * grids written at test time by tests/smoke_seq.h) into a media pack
 * (engine/vmp.c), and the engine streams it (engine/media_seq.c, vfly.h
 * "media sequences") and plays it at a rate in a flight.
 *  - round trip: each frame of the pack is exactly `vfly voxelize-grid` of
 *    that grid over the pack's bounds and range; the pack's bytes do not
 *    depend on the thread count;
 *  - bad inputs: an empty list, a pattern that matches nothing, grids that
 *    disagree, a truncated pack, a bad magic, a wrong header or frame CRC,
 *    a frame whose size does not match the dims: each one clean error;
 *  - the frame drawn follows the clock (floor(t * rate) mod frames, or held
 *    at the last with once) and is that frame's voxels: the image equals
 *    the same frame registered as a static media volume;
 *  - nothing allocated per frame (the loader thread streaming), images the
 *    same for any thread count and with or without the loader thread;
 *  - `vfly fly --fps 60 --dump --media smoke.vmp@...:60` shows frame
 *    n mod 100 at frame n (wrapping), allocates nothing in the loop,
 *    and its frames do not depend on --threads. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "arena.h"
#include "fly_rig.h"
#include "fmt_slc.h"
#include "pack.h"
#include "packer.h"
#include "save.h"
#include "smoke_seq.h"
#include "testutil.h"
#include "vfly.h"
#include "vmp.h"

int cmd_fly(int argc, char **argv);
int cmd_media_pack(int argc, char **argv);
int cmd_voxelize_grid(int argc, char **argv);

#define NFRAMES 100

/* sanitizer builds fly fewer frames (no wrap-around then) */
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define SANITIZED 1
#endif
#endif
#ifndef SANITIZED
#define SANITIZED 0
#endif
#define DIMS "20x20x30"
#define NX 20
#define NY 20
#define NZ 30
#define W 96
#define H 54

static char dir[] = "/tmp/vfly_mseq_XXXXXX";
static char pack_path[256], pattern_path[256];
static char pack_out[8192]; /* media-pack's report */
static uint8_t *pack_buf;
static size_t pack_len;

/* ---- helpers ---------------------------------------------------------- */

static int run(int (*fn)(int, char **), char **argv, char *out, char *err)
{
    int argc = 0;
    while (argv[argc])
        argc++;
    static char o[16384], e[16384];
    int rc = test_run_split(fn, argc, argv, out ? out : o, err ? err : e, 16384);
    return rc;
}

static void write_file(const char *path, const uint8_t *b, size_t n)
{
    FILE *f = fopen(path, "wb");
    ck_assert_ptr_nonnull(f);
    ck_assert_uint_eq(fwrite(b, 1, n, f), n);
    ck_assert_int_eq(fclose(f), 0);
}

typedef struct membuf {
    const uint8_t *b;
    size_t n;
} membuf;

static vf_status mem_read(void *user, uint64_t off, void *buf, size_t len)
{
    const membuf *m = user;
    if (off > m->n || len > m->n - off)
        return VF_ERR_IO;
    memcpy(buf, m->b + off, len);
    return VF_OK;
}

static vf_status pack_read(void *user, uint64_t off, void *buf, size_t len)
{
    vf_err e;
    return packer_mem_read(user, off, buf, len, &e);
}

/* The err output is one `vfly: ` line that names what. */
static void one_line(const char *err, const char *what, const char *how)
{
    ck_assert_msg(!strncmp(err, "vfly: ", 6), "%s: %s", how, err);
    const char *nl = strchr(err, '\n');
    ck_assert_msg(nl && strstr(nl + 1, "vfly: ") == NULL, "%s: more than one line: %s", how, err);
    ck_assert_msg(strstr(err, what) != NULL, "%s: '%s' not named: %s", how, what, err);
}

/* ---- round trip ------------------------------------------------------- */

START_TEST(pack_round_trip)
{
    vmp_info in;
    vf_err e;
    ck_assert_int_eq(vmp_parse_header(pack_buf, pack_len, &in, &e), VF_OK);
    ck_assert_uint_eq(in.frames, NFRAMES);
    ck_assert_int_eq(in.nx, NX);
    ck_assert_int_eq(in.ny, NY);
    ck_assert_int_eq(in.nz, NZ);
    ck_assert_uint_eq(in.file_bytes, pack_len);
    static vmp_frame idx[NFRAMES];
    ck_assert_int_eq(vmp_parse_index(&in, pack_buf + VMP_HEADER_BYTES,
                                     pack_len - VMP_HEADER_BYTES, idx, &e),
                     VF_OK);
    double b[6], r[2];
    const char *bl = strstr(pack_out, "bounds: "), *rl = strstr(pack_out, "range: ");
    ck_assert_ptr_nonnull(bl);
    ck_assert_ptr_nonnull(rl);
    ck_assert_int_eq(sscanf(bl, "bounds: %lf %lf %lf %lf %lf %lf", &b[0], &b[1], &b[2], &b[3],
                            &b[4], &b[5]),
                     6);
    ck_assert_int_eq(sscanf(rl, "range: %lf %lf", &r[0], &r[1]), 2);
    /* the plume moves: frames differ */
    ck_assert(memcmp(pack_buf + idx[0].offset, pack_buf + idx[99].offset, idx[0].bytes) != 0);
    const int check[] = {0, 41, 99};
    for (size_t c = 0; c < sizeof check / sizeof check[0]; c++) {
        int k = check[c];
        char grid[300], slc[300], bounds[256], range[128];
        snprintf(grid, sizeof grid, "%s/smoke_%03d.vtk", dir, k);
        snprintf(slc, sizeof slc, "%s/f%d.slc", dir, k);
        snprintf(bounds, sizeof bounds, "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", b[0], b[1], b[2],
                 b[3], b[4], b[5]);
        snprintf(range, sizeof range, "%.17g,%.17g", r[0], r[1]);
        char *argv[] = {"voxelize-grid", grid, "--dims", DIMS, "--bounds", bounds,
                        "--range", range, "--out", slc, NULL};
        static char out[16384], err[16384];
        ck_assert_msg(run(cmd_voxelize_grid, argv, out, err) == 0, "%s", err);
        static unsigned char mem[4u << 20];
        arena a;
        arena_init(&a, mem, sizeof mem, "slc");
        vol8 v;
        ck_assert_int_eq(load_vol8(slc, &a, &v, &e), VF_OK);
        ck_assert(v.nx == NX && v.ny == NY && v.nz == NZ && v.channels == 1);
        for (int i = 0; i < 3; i++)
            ck_assert_double_eq_tol(v.spacing[i], in.spacing[i], 1e-4 * in.spacing[i]);
        ck_assert_msg(!memcmp(v.data, pack_buf + idx[k].offset, in.frame_bytes),
                      "frame %d differs from voxelize-grid", k);
    }
    /* the first 8 frames on one thread, over the same bounds and range:
     * the same frames (and the list form of GRID...) */
    char p1[300], bounds[256], range[128], g[8][300];
    snprintf(p1, sizeof p1, "%s/one.vmp", dir);
    snprintf(bounds, sizeof bounds, "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", b[0], b[1], b[2], b[3],
             b[4], b[5]);
    snprintf(range, sizeof range, "%.17g,%.17g", r[0], r[1]);
    char *argv[24] = {"media-pack", "--size", DIMS, "--threads", "1", "--out", p1,
                      "--bounds", bounds, "--range", range};
    for (int k = 0; k < 8; k++) {
        snprintf(g[k], sizeof g[k], "%s/smoke_%03d.vtk", dir, k);
        argv[11 + k] = g[k];
    }
    ck_assert_int_eq(run(cmd_media_pack, argv, NULL, NULL), 0);
    size_t n1;
    uint8_t *one = test_read_file(p1, &n1);
    ck_assert_ptr_nonnull(one);
    vmp_info i1;
    ck_assert_int_eq(vmp_parse_header(one, n1, &i1, &e), VF_OK);
    ck_assert_uint_eq(i1.frames, 8);
    size_t f0 = VMP_HEADER_BYTES + vmp_index_bytes(&i1);
    ck_assert(!memcmp(one + f0, pack_buf + idx[0].offset, 8 * in.frame_bytes));
    free(one);
    /* --tf: the frames are voxelize-grid --media's densities */
    argv[11] = "--tf";
    argv[12] = "0.1,0.9,1.5";
    argv[13] = g[5];
    argv[14] = NULL;
    ck_assert_int_eq(run(cmd_media_pack, argv, NULL, NULL), 0);
    one = test_read_file(p1, &n1);
    ck_assert_ptr_nonnull(one);
    char slc[300], med[300];
    snprintf(slc, sizeof slc, "%s/t.slc", dir);
    snprintf(med, sizeof med, "%s/t_media.slc", dir);
    char *vg[] = {"voxelize-grid", g[5], "--dims", DIMS, "--bounds", bounds, "--range", range,
                  "--out", slc, "--media", med, "--tf", "0.1,0.9,1.5", NULL};
    ck_assert_int_eq(run(cmd_voxelize_grid, vg, NULL, NULL), 0);
    static unsigned char mem[4u << 20];
    arena a;
    arena_init(&a, mem, sizeof mem, "slc");
    vol8 v;
    ck_assert_int_eq(load_vol8(med, &a, &v, &e), VF_OK);
    ck_assert(!memcmp(one + VMP_HEADER_BYTES + VMP_INDEX_ENTRY, v.data, in.frame_bytes)); /* 1 frame */
    size_t zeros = 0;
    for (size_t i = 0; i < in.frame_bytes; i++)
        zeros += v.data[i] == 0;
    ck_assert_uint_gt(zeros, in.frame_bytes / 4); /* the air around the plume is empty */
    free(one);
}
END_TEST

/* ---- bad inputs ------------------------------------------------------- */

START_TEST(media_pack_bad_inputs)
{
    static char out[16384], err[16384];
    char vmp[300];
    snprintf(vmp, sizeof vmp, "%s/bad.vmp", dir);
    {
        char *argv[] = {"media-pack", "--size", "8", "--out", vmp, NULL};
        ck_assert_int_eq(run(cmd_media_pack, argv, out, err), 2);
        one_line(err, "GRID", "empty list");
    }
    {
        char *argv[] = {"media-pack", pattern_path, "--size", "0x4x4", "--out", vmp, NULL};
        ck_assert_int_eq(run(cmd_media_pack, argv, out, err), 2);
        one_line(err, "--size", "--size 0x4x4");
    }
    {
        char pat[300];
        snprintf(pat, sizeof pat, "%s/none_%%03d.vtk", dir);
        char *argv[] = {"media-pack", pat, "--size", "8", "--out", vmp, NULL};
        ck_assert_int_eq(run(cmd_media_pack, argv, out, err), 1);
        one_line(err, "no file matches", "a pattern without files");
    }
    {
        char pat[300];
        snprintf(pat, sizeof pat, "%s/smoke_%%03d_%%d.vtk", dir);
        char *argv[] = {"media-pack", pat, "--size", "8", "--out", vmp, NULL};
        ck_assert_int_eq(run(cmd_media_pack, argv, out, err), 1);
        one_line(err, "pattern", "two conversions");
    }
    {
        /* grids that disagree: the second frame has no scalar */
        char a[300], b[300];
        snprintf(a, sizeof a, "%s/smoke_000.vtk", dir);
        snprintf(b, sizeof b, "%s/noscalar.vtk", dir);
        ck_assert_int_eq(smoke_write_frame(b, 3, 10, 0), 0);
        char *argv[] = {"media-pack", a, b, "--size", "8", "--out", vmp, NULL};
        ck_assert_int_eq(run(cmd_media_pack, argv, out, err), 1);
        one_line(err, "noscalar.vtk: has no a scalar", "mismatched grids");
    }
    {
        /* a grid that is not one */
        char g[300];
        snprintf(g, sizeof g, "%s/garbage.vtk", dir);
        write_file(g, (const uint8_t *)"# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\n",
                   52);
        char *argv[] = {"media-pack", g, "--size", "8", "--out", vmp, NULL};
        ck_assert_int_eq(run(cmd_media_pack, argv, out, err), 1);
        one_line(err, "garbage.vtk: ", "not a grid");
    }
    ck_assert_int_ne(access(vmp, F_OK), 0); /* nothing half written */
}
END_TEST

/* A corrupted copy of the pack: registration (verify) fails with status
 * want and a message naming why; `vfly fly --media` prints one line. */
static void bad_pack(const char *name, const uint8_t *b, size_t n, vf_status want,
                     const char *why)
{
    membuf m = {b, n};
    void *mem;
    vf_engine *e = fly_rig_engine(&mem, 32u << 20, 0, VF_QUALITY_BALANCED);
    vf_media_seq_desc d = {.read = mem_read, .user = &m, .verify = 1};
    int vol = -1;
    vf_status s = vf_engine_media_sequence(e, &d, &vol);
    ck_assert_msg(s == want, "%s: %s (%s)", name, vf_status_str(s), vf_engine_error(e));
    ck_assert_msg(strstr(vf_engine_error(e), why), "%s: %s", name, vf_engine_error(e));
    ck_assert_int_eq(vf_engine_arena_used(e) <= (1u << 20), 1); /* rewound */
    vf_engine_destroy(e);
    free(mem);
    char path[300], spec[400];
    snprintf(path, sizeof path, "%s/%s.vmp", dir, name);
    write_file(path, b, n);
    snprintf(spec, sizeof spec, "%s@1000,1000,500:30", path);
    char *argv[] = {"fly", "--frames", "1", "--size", "32x18", "--media", spec, NULL};
    static char out[16384], err[16384];
    ck_assert_int_eq(run(cmd_fly, argv, out, err), 1);
    char what[400];
    snprintf(what, sizeof what, "%s: ", path);
    one_line(err, what, name);
}

START_TEST(bad_packs)
{
    uint8_t *b = malloc(pack_len);
    ck_assert_ptr_nonnull(b);
    /* truncated: mid-frames, and inside the header */
    memcpy(b, pack_buf, pack_len);
    bad_pack("truncated", b, pack_len / 2, VF_ERR_IO, "truncated");
    bad_pack("truncated_header", b, 60, VF_ERR_IO, "truncated");
    /* bad magic */
    b[0] ^= 0x20;
    bad_pack("magic", b, pack_len, VF_ERR_FORMAT, "bad magic");
    b[0] ^= 0x20;
    /* a header byte flipped: the header CRC */
    b[40] ^= 1;
    bad_pack("header_crc", b, pack_len, VF_ERR_FORMAT, "header CRC");
    b[40] ^= 1;
    /* a voxel of frame 50 flipped: its CRC */
    vmp_info in;
    vf_err e;
    ck_assert_int_eq(vmp_parse_header(b, pack_len, &in, &e), VF_OK);
    size_t at50 = VMP_HEADER_BYTES + vmp_index_bytes(&in) + 50 * in.frame_bytes + 77;
    b[at50] ^= 0x10;
    bad_pack("frame_crc", b, pack_len, VF_ERR_FORMAT, "frame 50: CRC mismatch");
    /* without verify the pack opens, and the frame fails when it is due */
    {
        pack_info pi;
        packer_mem terrain = fly_rig_pack(128, 64, 0, &pi);
        void *mem;
        vf_engine *eng = fly_rig_engine(&mem, 64u << 20, 0, VF_QUALITY_BALANCED);
        membuf m = {b, pack_len};
        vf_media_seq_desc d = {.read = mem_read, .user = &m, .rate = 10, .loader = -1};
        int vol;
        ck_assert_int_eq(vf_engine_media_sequence(eng, &d, &vol), VF_OK);
        vf_pack_desc pd = {.read = pack_read, .user = &terrain, .max_width = 32, .max_height = 18};
        ck_assert_msg(vf_engine_load_pack(eng, &pd) == VF_OK, "%s", vf_engine_error(eng));
        vf_media_desc md = {.volume = vol, .translate = {300, 300, 100}};
        vf_media_id id;
        ck_assert_int_eq(vf_engine_media_add(eng, &md, &id), VF_OK);
        static uint8_t rgb[32 * 18 * 3];
        vf_framebuffer fb = {rgb, 32, 18, 32 * 3};
        double eye[3] = {100, 100, 700}, fwd[3] = {1, 1, -0.5}, up[3] = {0, 0, 1};
        ck_assert_int_eq(vf_engine_set_camera(eng, eye, fwd, up, 60, NULL), VF_OK);
        ck_assert_int_eq(vf_engine_set_time(eng, 4.9), VF_OK); /* frame 49: fine */
        ck_assert_msg(vf_engine_frame(eng, &fb, 1000, NULL) == VF_OK, "%s", vf_engine_error(eng));
        ck_assert_int_eq(vf_engine_set_time(eng, 5.0), VF_OK); /* frame 50 */
        ck_assert_int_eq(vf_engine_frame(eng, &fb, 1000, NULL), VF_ERR_FORMAT);
        ck_assert_ptr_nonnull(strstr(vf_engine_error(eng), "frame 50: CRC mismatch"));
        ck_assert_int_eq(vf_engine_set_time(eng, 5.1), VF_OK); /* frame 51: fine again */
        ck_assert_int_eq(vf_engine_frame(eng, &fb, 1000, NULL), VF_OK);
        ck_assert_int_eq(vf_engine_set_time(eng, -1), VF_ERR_INVALID);
        ck_assert_int_eq(vf_engine_set_time(eng, NAN), VF_ERR_INVALID);
        vf_engine_destroy(eng);
        free(mem);
        free(terrain.buf);
    }
    b[at50] ^= 0x10;
    /* a frame whose size does not match the dims: nx one less, the header
     * made consistent again (sizes, CRC), the index as it was */
    {
        memcpy(b, pack_buf, pack_len);
        vmp_info w = in;
        w.nx = in.nx - 1;
        w.frame_bytes = (size_t)w.nx * w.ny * w.nz;
        w.file_bytes = VMP_HEADER_BYTES + (uint64_t)w.frames * (VMP_INDEX_ENTRY + w.frame_bytes);
        vmp_write_header(&w, b);
        bad_pack("dims", b, w.file_bytes, VF_ERR_FORMAT, "but the dims 19x20x30 need");
    }
    /* a header that claims more bytes than there are: truncated */
    {
        memcpy(b, pack_buf, pack_len);
        bad_pack("short", b, pack_len - 1, VF_ERR_IO, "truncated");
    }
    free(b);
    /* desc errors */
    void *mem;
    vf_engine *e2 = fly_rig_engine(&mem, 32u << 20, 0, VF_QUALITY_BALANCED);
    membuf m = {pack_buf, pack_len};
    int vol;
    vf_media_seq_desc bad1 = {.read = mem_read, .user = &m, .rate = -1};
    ck_assert_int_eq(vf_engine_media_sequence(e2, &bad1, &vol), VF_ERR_INVALID);
    vf_media_seq_desc bad2 = {.read = mem_read, .user = &m, .slots = 1};
    ck_assert_int_eq(vf_engine_media_sequence(e2, &bad2, &vol), VF_ERR_INVALID);
    vf_media_seq_desc bad3 = {.user = &m};
    ck_assert_int_eq(vf_engine_media_sequence(e2, &bad3, &vol), VF_ERR_INVALID);
    vf_media_seq_stats ss;
    ck_assert_int_eq(vf_engine_media_seq_stats(e2, 0, &ss), VF_ERR_NOT_FOUND);
    vf_engine_destroy(e2);
    free(mem);
}
END_TEST

/* `vfly fly --media` with a :RATE: malformed values are usage errors, a
 * rate on an SLC a runtime error. */
START_TEST(fly_media_rate_errors)
{
    static char out[16384], err[16384];
    const char *bad[] = {"x.vmp@1,2,3:0", "x.vmp@1,2,3:abc", "x.vmp@1,2,3:30:sometimes",
                         "x.vmp@1,2,3:-5", "x.vmp@1,2:30"};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        char *argv[] = {"fly", "--frames", "1", "--size", "32x18", "--media", (char *)bad[k],
                        NULL};
        ck_assert_msg(run(cmd_fly, argv, out, err) == 2, "%s: %s", bad[k], err);
        one_line(err, "--media expects", bad[k]);
    }
    char *argv[] = {"fly", "--frames", "1", "--size", "32x18", "--media",
                    "assets/clouds/cloud.slc@1,2,3:30", NULL};
    ck_assert_int_eq(run(cmd_fly, argv, out, err), 1);
    one_line(err, ":RATE is for media packs", "rate on an SLC");
}
END_TEST

/* ---- playing ---------------------------------------------------------- */

typedef struct rig {
    packer_mem terrain;
    membuf pk;
    void *mem;
    vf_engine *e;
    int seq, stat[3]; /* the sequence; frames 0, 41, 99 as static volumes */
} rig;

static const int STAT_FRAMES[3] = {0, 41, 99};
static const double EYE[3] = {700, 600, 560}, FWD[3] = {1, 0.8, -0.35}, UP[3] = {0, 0, 1};

static void rig_open(rig *r, int threads, int loader, int once, double rate)
{
    pack_info pi;
    r->terrain = fly_rig_pack(256, 64, 0, &pi);
    r->e = fly_rig_engine(&r->mem, 96u << 20, threads, VF_QUALITY_BALANCED);
    r->pk = (membuf){pack_buf, pack_len};
    vf_media_seq_desc d = {.read = mem_read, .user = &r->pk, .rate = rate, .once = once,
                           .loader = loader};
    ck_assert_msg(vf_engine_media_sequence(r->e, &d, &r->seq) == VF_OK, "%s",
                  vf_engine_error(r->e));
    vmp_info in;
    vf_err er;
    ck_assert_int_eq(vmp_parse_header(pack_buf, pack_len, &in, &er), VF_OK);
    for (int k = 0; k < 3; k++) {
        size_t at = VMP_HEADER_BYTES + vmp_index_bytes(&in) + STAT_FRAMES[k] * in.frame_bytes;
        vf_media_grid g = {.density = pack_buf + at, .nx = in.nx, .ny = in.ny, .nz = in.nz,
                           .spacing = {in.spacing[0], in.spacing[1], in.spacing[2]}};
        ck_assert_int_eq(vf_engine_media_volume(r->e, &g, &r->stat[k]), VF_OK);
    }
    vf_pack_desc pd = {.read = pack_read, .user = &r->terrain, .max_width = W, .max_height = H};
    ck_assert_msg(vf_engine_load_pack(r->e, &pd) == VF_OK, "%s", vf_engine_error(r->e));
}

static void rig_close(rig *r)
{
    vf_engine_destroy(r->e);
    free(r->mem);
    free(r->terrain.buf);
}

static vf_media_id add(rig *r, int vol)
{
    vf_media_desc d = {.volume = vol, .translate = {1000, 900, 150}, .sigma = 0.03f};
    vf_media_id id = 0;
    ck_assert_msg(vf_engine_media_add(r->e, &d, &id) == VF_OK, "%s", vf_engine_error(r->e));
    return id;
}

static void frame(rig *r, double t, uint8_t *rgb, vf_frame_stats *st)
{
    ck_assert_int_eq(vf_engine_set_time(r->e, t), VF_OK);
    ck_assert_int_eq(vf_engine_set_camera(r->e, EYE, FWD, UP, 60, NULL), VF_OK);
    vf_framebuffer fb = {rgb, W, H, (size_t)W * 3};
    ck_assert_msg(vf_engine_frame(r->e, &fb, 1000, st) == VF_OK, "%s", vf_engine_error(r->e));
    ck_assert_int_eq(st->quality_step, 0);
}

static int shown(rig *r)
{
    vf_media_seq_stats ss;
    ck_assert_int_eq(vf_engine_media_seq_stats(r->e, r->seq, &ss), VF_OK);
    return ss.shown;
}

/* The frame of the clock is drawn, and it is that frame's voxels: the
 * image equals the same frame as a static volume. Loop and once. */
START_TEST(frames_follow_the_clock)
{
    static uint8_t a[W * H * 3], b[W * H * 3], bare[W * H * 3];
    for (int once = 0; once <= 1; once++) {
        rig r;
        rig_open(&r, 1, 0, once, 20);
        vf_frame_stats st;
        frame(&r, 0, bare, &st);
        ck_assert_int_eq(shown(&r), -1); /* no instance yet */
        vf_media_id id = add(&r, r.seq);
        /* (t, frame): loop 20 frames/s over 100 frames; once holds 99 */
        const struct {
            double t;
            int loop, once, stat;
        } c[] = {{0, 0, 0, 0}, {2.05, 41, 41, 1}, {4.95, 99, 99, 2}, {5.0, 0, 99, -1},
                 {7.05, 41, 99, -1}, {9.96, 99, 99, 2}, {1e4, 0, 99, -1}};
        for (size_t k = 0; k < sizeof c / sizeof c[0]; k++) {
            frame(&r, c[k].t, a, &st);
            int want = once ? c[k].once : c[k].loop;
            ck_assert_msg(shown(&r) == want, "once %d t %g: frame %d, want %d", once, c[k].t,
                          shown(&r), want);
            ck_assert_int_eq(st.media, 1);
            ck_assert(memcmp(a, bare, sizeof a) != 0); /* the smoke is in view */
            int s = -1;
            for (int j = 0; j < 3; j++)
                if (STAT_FRAMES[j] == want)
                    s = j;
            if (s < 0)
                continue;
            /* the same frame as a static volume: the same image */
            ck_assert_int_eq(vf_engine_media_remove(r.e, id), VF_OK);
            vf_media_id sid = add(&r, r.stat[s]);
            frame(&r, c[k].t, b, &st);
            ck_assert_msg(!memcmp(a, b, sizeof a), "once %d t %g: frame %d differs from its "
                                                   "static volume",
                          once, c[k].t, want);
            ck_assert_int_eq(vf_engine_media_remove(r.e, sid), VF_OK);
            id = add(&r, r.seq);
        }
        rig_close(&r);
    }
}
END_TEST

static uint64_t fnv(const uint8_t *p, size_t n)
{
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; i++)
        h = (h ^ p[i]) * 1099511628211ull;
    return h;
}

/* 120 frames at 60 Hz of a 60 frames/s sequence (wrapping once): nothing
 * allocated, the clock's frame each time, and the same images with 0 or 1
 * workers and with or without the loader thread. */
START_TEST(streams_without_allocating)
{
    int n = SANITIZED ? 40 : 120;
    static uint64_t hash[3][120];
    static uint8_t rgb[W * H * 3];
    const int threads[3] = {1, 0, 1}, loader[3] = {0, -1, -1};
    for (int run_i = 0; run_i < 3; run_i++) {
        rig r;
        rig_open(&r, threads[run_i], loader[run_i], 0, 60);
        add(&r, r.seq);
        vf_frame_stats st;
        frame(&r, 0, rgb, &st); /* warm */
        /* no ck_assert in the loop (Check's bookkeeping allocates) */
        static int got[120];
        int bad = -1;
        vf_framebuffer fb = {rgb, W, H, (size_t)W * 3};
        uint64_t a0 = test_alloc_count();
        for (int f = 0; f < n && bad < 0; f++) {
            vf_media_seq_stats ss;
            if (vf_engine_set_time(r.e, (double)f / 60) != VF_OK ||
                vf_engine_set_camera(r.e, EYE, FWD, UP, 60, NULL) != VF_OK ||
                vf_engine_frame(r.e, &fb, 1000, &st) != VF_OK || st.quality_step != 0 ||
                vf_engine_media_seq_stats(r.e, r.seq, &ss) != VF_OK)
                bad = f;
            got[f] = ss.shown;
            hash[run_i][f] = fnv(rgb, sizeof rgb);
        }
        uint64_t allocs = test_alloc_count() - a0;
        ck_assert_msg(bad < 0, "frame %d: %s", bad, vf_engine_error(r.e));
        ck_assert_uint_eq(allocs, 0);
        for (int f = 0; f < n; f++)
            ck_assert_msg(got[f] == f % NFRAMES, "frame %d: sequence frame %d, want %d", f, got[f],
                          f % NFRAMES);
        vf_media_seq_stats ss;
        ck_assert_int_eq(vf_engine_media_seq_stats(r.e, r.seq, &ss), VF_OK);
        ck_assert_int_eq(ss.slots, 4);
        ck_assert_uint_ge(ss.loads, (uint64_t)(n / 2));
        if (loader[run_i] < 0)
            ck_assert_uint_eq(ss.loads_inline, ss.loads);
        fprintf(stderr, "media_seq: threads %d loader %s: %llu loads, %llu inline\n",
                threads[run_i] + 1, loader[run_i] ? "off" : "on", (unsigned long long)ss.loads,
                (unsigned long long)ss.loads_inline);
        rig_close(&r);
    }
    for (int f = 0; f < n; f++) {
        ck_assert_msg(hash[0][f] == hash[1][f], "frame %d: 2 threads + loader != inline", f);
        ck_assert_msg(hash[0][f] == hash[2][f], "frame %d: loader on != off", f);
    }
}
END_TEST

/* Reads the media_frame column (the last) of fly's --stats CSV. */
static int read_csv_frames(const char *path, int *out, int cap)
{
    FILE *f = fopen(path, "r");
    ck_assert_ptr_nonnull(f);
    char line[1024];
    ck_assert_ptr_nonnull(fgets(line, sizeof line, f));
    ck_assert_ptr_nonnull(strstr(line, ",media_frame\n"));
    int n = 0;
    while (n < cap && fgets(line, sizeof line, f)) {
        const char *c = strrchr(line, ',');
        ck_assert_ptr_nonnull(c);
        out[n++] = atoi(c + 1);
    }
    fclose(f);
    return n;
}

START_TEST(plays_in_fly)
{
    int frames = SANITIZED ? 30 : 120;
    char nframes[16];
    snprintf(nframes, sizeof nframes, "%d", frames);
    char spec[400], y4m[3][300], csv[300];
    snprintf(spec, sizeof spec, "%s@12000,4300,800,5:60", pack_path);
    snprintf(csv, sizeof csv, "%s/fly.csv", dir);
    static char out[16384], err[16384];
    for (int k = 0; k < 3; k++) {
        snprintf(y4m[k], sizeof y4m[k], "%s/fly%d.y4m", dir, k);
        char *argv[] = {"fly",     "assets/jacksboro_elev_403x344_s16le.raw",
                        "--color", "assets/jacksboro_color_403x344_rgb_planar.raw",
                        "--fps",   "60",
                        "--frames", nframes,
                        "--size",  "64x36",
                        "--budget-ms", "100000",
                        "--threads", k == 1 ? "1" : "2",
                        "--dump",  y4m[k],
                        "--stats", csv,
                        "--media", spec,
                        NULL};
        if (k == 2)
            argv[18] = NULL; /* no media */
        int rc = run(cmd_fly, argv, out, err);
        ck_assert_msg(rc == 0, "fly %d: %s", k, err);
        ck_assert_msg(strstr(out, "allocs_in_loop: 0\n"), "%s", out);
        if (k == 2)
            continue;
        ck_assert_msg(strstr(out, "\nmedia: 1\n"), "%s", out);
        const char *ms = strstr(out, "media_seq: frames 100, shown ");
        ck_assert_msg(ms, "%s", out);
        static int got[120];
        int n = read_csv_frames(csv, got, 120);
        ck_assert_int_eq(n, frames);
        for (int f = 0; f < n; f++) /* 60 frames/s at 60 Hz: frame f mod 100 */
            ck_assert_msg(got[f] == f % NFRAMES, "fly frame %d shows %d, want %d", f, got[f],
                          f % NFRAMES);
    }
    size_t n0, n1, n2;
    uint8_t *d0 = test_read_file(y4m[0], &n0), *d1 = test_read_file(y4m[1], &n1),
            *d2 = test_read_file(y4m[2], &n2);
    ck_assert(d0 && d1 && d2);
    ck_assert_uint_eq(n0, n1);
    ck_assert_msg(!memcmp(d0, d1, n0), "fly frames depend on --threads");
    ck_assert_uint_eq(n0, n2);
    ck_assert(memcmp(d0, d2, n0) != 0); /* the smoke is drawn */
    free(d0);
    free(d1);
    free(d2);
}
END_TEST

/* A scene's `kind=media slc=FILE.vmp` instance plays the pack (30 frames/s,
 * looping) in `vfly fly SCENE`. */
START_TEST(scene_with_a_media_pack)
{
    char scn[300], cwd[1024];
    ck_assert_ptr_nonnull(getcwd(cwd, sizeof cwd));
    snprintf(scn, sizeof scn, "%s/fly.scene", dir);
    FILE *f = fopen(scn, "w");
    ck_assert_ptr_nonnull(f);
    fprintf(f, "vfly-scene 1\nflight %s/assets/jacksboro_elev_403x344_s16le.raw "
               "%s/assets/jacksboro_color_403x344_rgb_planar.raw\n"
               "instance smoke kind=media slc=smoke.vmp translate=12000,4300,800 scale=5,5,5\n",
            cwd, cwd);
    ck_assert_int_eq(fclose(f), 0);
    char *argv[] = {"fly", scn, "--frames", "30", "--size", "64x36", "--budget-ms", "100000",
                    NULL};
    static char out[16384], err[16384];
    ck_assert_msg(run(cmd_fly, argv, out, err) == 0, "%s", err);
    /* frame 29 at 60 Hz: t = 29/60 s, sequence frame floor(29 / 60 * 30) = 14 */
    ck_assert_msg(strstr(out, "media_seq: frames 100, shown 14, "), "%s", out);
    ck_assert_msg(strstr(out, "\nmedia: 1\n"), "%s", out);
}
END_TEST

static Suite *suite(void)
{
    Suite *s = suite_create("media_seq");
    /* one case per test (CK_RUN_CASE=NAME runs one) */
#define CASE(fn)                                                                                   \
    do {                                                                                           \
        TCase *t = tcase_create(#fn);                                                              \
        tcase_set_timeout(t, 120);                                                                 \
        tcase_add_test(t, fn);                                                                     \
        suite_add_tcase(s, t);                                                                     \
    } while (0)
    CASE(pack_round_trip);
    CASE(media_pack_bad_inputs);
    CASE(bad_packs);
    CASE(fly_media_rate_errors);
    CASE(frames_follow_the_clock);
    CASE(streams_without_allocating);
    CASE(plays_in_fly);
    CASE(scene_with_a_media_pack);
#undef CASE
    return s;
}

int main(void)
{
    /* the sequence and its pack, once for every test */
    if (!mkdtemp(dir) || smoke_write_sequence(dir, NFRAMES)) {
        fprintf(stderr, "media_seq: cannot write the smoke sequence in %s\n", dir);
        return 1;
    }
    snprintf(pattern_path, sizeof pattern_path, "%s/smoke_%%03d.vtk", dir);
    snprintf(pack_path, sizeof pack_path, "%s/smoke.vmp", dir);
    char *argv[] = {"media-pack", pattern_path, "--size", DIMS, "--threads", "2",
                    "--out", pack_path, NULL};
    static char err[16384];
    if (test_run_split(cmd_media_pack, 8, argv, pack_out, err, sizeof pack_out) != 0 ||
        !(pack_buf = test_read_file(pack_path, &pack_len))) {
        fprintf(stderr, "media_seq: media-pack failed: %s\n", err);
        return 1;
    }
    SRunner *r = srunner_create(suite());
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    free(pack_buf);
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0)
        fprintf(stderr, "media_seq: could not remove %s\n", dir);
    return failed ? 1 : 0;
}
