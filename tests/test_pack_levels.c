/* Suite: pack_levels — isotropic levels and the pack command's pipeline:
 * a coarse tile of steep terrain needs no more slot bytes than its posts
 * allow (level l is voxelized with voxels dz * 2^l high), steep terrain
 * packs and flies in a small arena, a version-2 pack is refused with one
 * clear line, and the pack's bytes do not depend on --threads (the level
 * pyramid by row bands, the range without a pass over the tiles). */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "georef.h"
#include "load.h"
#include "pack.h"
#include "packer.h"
#include "stream.h"
#include "testutil.h"
#include "tile_model.h"

int cmd_pack(int argc, char **argv);
int cmd_fly(int argc, char **argv);

static unsigned char *mem;
#define MEM (512u << 20)
#define GRID 8192 /* the steep terrain's grid: its slopes at 1 m posts */

/* The steep terrain of issue 16 as a tile source: the south-west corner
 * of its GRID^2 version (up to 11.4 m of height per 1 m post). */
static void steep(void *user, const pack_info *p, unsigned l, uint32_t tx, uint32_t ty, float *h,
                  uint8_t *rgb)
{
    (void)user;
    uint32_t S = p->side;
    double f = ldexp(1.0, (int)l);
    for (uint32_t r = 0; r < S; r++)
        for (uint32_t c = 0; c < S; c++) {
            int64_t i, js;
            size_t o = (size_t)r * S + c;
            memset(rgb + 3 * o, 90, 3);
            if (!pack_rec_post(p, l, tx, ty, r, c, &i, &js)) {
                h[o] = NAN;
                continue;
            }
            double x = ((double)i + 0.5) * f / GRID, y = ((double)js + 0.5) * f / GRID;
            h[o] = (float)(2000 + 800 * sin(37 * x) * cos(23 * y) + 300 * sin(211 * x + 97 * y));
        }
}

/* Every tile of every level measured as the loader models it: the largest
 * tile's volume bytes of a level stay within its posts' bound, at level 0
 * and at every coarser level alike (with level 0's voxel height the level-l
 * columns are 2^l times taller: 4x the bytes at level 3 here). */
START_TEST(coarse_slots_bounded_on_steep_terrain)
{
    vf_err e;
    pack_info pi;
    ck_assert_int_eq(pack_plan(&pi, 512, 512, 32, 1, 1, 1, PACK_DEFAULT_SIGMA, &e), VF_OK);
    arena a;
    arena_init(&a, mem, MEM, "t");
    packer_mem m = {arena_push(&a, pi.file_bytes, 64), pi.file_bytes};
    ck_assert_ptr_nonnull(m.buf);
    ck_assert_int_eq(packer_build(&pi, steep, NULL, packer_mem_write, &m, &a, 0, &e), VF_OK);
    pack_info rd;
    ck_assert_int_eq(pack_read_header(m.buf, m.size, m.size, &rd, &e), VF_OK);
    ck_assert_uint_ge(rd.levels, 4);
    pack_entry *ix = arena_push_array(&a, rd.tile_count, sizeof *ix, 64);
    size_t n = (size_t)rd.side * rd.side;
    float *h = arena_push_array(&a, n, sizeof(float), 64);
    uint8_t *rgb = arena_push(&a, n * 3, 64);
    ck_assert(ix && h && rgb);
    ck_assert_int_eq(pack_read_index(&rd, m.buf + rd.index_offset, m.size - rd.index_offset, ix, &e),
                     VF_OK);
    arena scratch;
    ck_assert_int_eq(arena_sub(&a, &scratch, 256u << 20, "scratch", &e), VF_OK);
    size_t all = 0;
    for (unsigned l = 0; l < rd.levels; l++) {
        vtm_params prm;
        stream_tile_params(&rd, l, &prm);
        ck_assert_double_eq(prm.zscale, ldexp(rd.dz, (int)l)); /* isotropic */
        size_t most = 0;
        for (uint32_t ty = 0; ty < rd.ty[l]; ty++)
            for (uint32_t tx = 0; tx < rd.tx[l]; tx++) {
                const pack_entry *en = &ix[pack_tile_id(&rd, l, tx, ty)];
                ck_assert_int_eq(pack_decode_tile(&rd, en, m.buf + en->offset, en->bytes, h, rgb,
                                                  &e),
                                 VF_OK);
                volume v;
                size_t bytes = 0, scr = 0;
                ck_assert_int_eq(stream_model_tile(&rd, l, tx, ty, h, rgb, &scratch, NULL, &v, NULL,
                                                   &bytes, &scr, &e),
                                 VF_OK);
                most = bytes > most ? bytes : most;
            }
        /* the bound from the posts: a column spans the slope to its
         * neighbours on both sides (at most 11.4 m per 1 m post at level 0,
         * and no more in the level's own voxels at any level: a level-l
         * post step is 2^l level-0 steps, its voxel 2^l level-0 voxels)
         * plus the splat's reach above and below; 4 bytes a voxel, 2.5x
         * for the occupancy pyramid and the surface accel, and the column
         * tables. Level 0's voxel height at level 1 already needs ~1.3x
         * this, at level 4 ~5x. */
        double per_col = 2 * 11.4 + 2.0 * (rd.apron + 1);
        double bound = (4.0 * per_col * 2.5 + 16) * rd.tile * rd.tile + 65536;
        printf("level %u: largest tile %zu bytes (bound %.0f)\n", l, most, bound);
        ck_assert_msg((double)most <= bound, "level %u: a tile needs %zu bytes, over %.0f", l, most,
                      bound);
        all = most > all ? most : all;
    }
    /* the header's slot size is the largest tile's, so the ring follows */
    ck_assert_uint_eq(rd.max_volume_bytes, all);
    ck_assert_uint_le(stream_slot_bytes(&rd, 1), all + (4u << 20));
}
END_TEST

/* Paths under the build folder for this suite's files. */
static void tpath(char *buf, size_t cap, const char *name)
{
    snprintf(buf, cap, "%s/test_pack_levels_%s", test_build_dir(), name);
}

static int slot_line(const char *out, unsigned long long *v)
{
    const char *p = strstr(out, "slot_bytes: ");
    return p && sscanf(p, "slot_bytes: %llu", v) == 1;
}

/* The steep terrain (a 1024^2 corner at its real slopes) packs into a slot
 * of a few MiB and streams in a 24 MiB arena; version 2 of the same pack is
 * refused with one line naming the file. */
START_TEST(steep_terrain_packs_and_flies_small)
{
    char pgm[512], vfp[512], old[512];
    tpath(pgm, sizeof pgm, "steep.pgm");
    tpath(vfp, sizeof vfp, "steep.vfp");
    tpath(old, sizeof old, "v2.vfp");
    ck_assert_int_eq(test_write_steep_pgm(pgm, 1024, GRID), 0);
    char *pk[] = {"pack", pgm, "--tile", "64", "--out", vfp, NULL};
    static char out[1 << 16], err[1 << 16];
    ck_assert_msg(test_run_split(cmd_pack, 6, pk, out, err, sizeof out) == 0, "%s", err);
    unsigned long long slot = 0;
    ck_assert(slot_line(out, &slot));
    ck_assert_msg(slot < (4ull << 20), "slot %llu bytes", slot);
    char *fly[] = {"fly",       vfp,    "--resident", "off", "--arena-mb", "24", "--frames", "6",
                   "--size",    "96x54", "--dump",    "/dev/null", "--format", "raw", "--threads",
                   "2",         NULL};
    ck_assert_msg(test_run_split(cmd_fly, 16, fly, out, err, sizeof out) == 0, "%s", err);
    ck_assert_msg(strstr(out, "path: streamed"), "%s", out);
    /* the same pack as version 2: the header rewritten, its CRC valid */
    size_t len;
    uint8_t *d = test_read_file(vfp, &len);
    ck_assert_ptr_nonnull(d);
    ck_assert_uint_eq(d[8], PACK_VERSION);
    d[8] = 2;
    uint32_t c = pack_crc32(d, 252);
    for (int i = 0; i < 4; i++)
        d[252 + i] = (uint8_t)(c >> (8 * i));
    FILE *f = fopen(old, "wb");
    ck_assert_ptr_nonnull(f);
    ck_assert_uint_eq(fwrite(d, 1, len, f), len);
    ck_assert_int_eq(fclose(f), 0);
    free(d);
    fly[1] = old;
    int rc = test_run_split(cmd_fly, 16, fly, out, err, sizeof out);
    ck_assert_int_eq(rc, 1);
    char want[700];
    snprintf(want, sizeof want, "vfly: %s: pack version 2; this vfly reads version 3 only", old);
    ck_assert_msg(strncmp(err, want, strlen(want)) == 0, "got: %s", err);
    ck_assert_msg(strstr(err, "rebuild it with `vfly pack`\n") && !strchr(strchr(err, '\n') + 1, '\n'),
                  "not one line: %s", err);
    remove(pgm);
    remove(vfp);
    remove(old);
}
END_TEST

/* `vfly pack` at 1, 2 and 3 threads writes the same bytes (with colour: the
 * colour and the pyramid by row bands), and the pipeline's range (from the
 * levels) gives the bytes of the pass over the tiles. */
START_TEST(pack_bytes_do_not_depend_on_threads)
{
    char pgm[512], ppm[512], o[3][512];
    tpath(pgm, sizeof pgm, "t.pgm");
    tpath(ppm, sizeof ppm, "t.ppm");
    ck_assert_int_eq(test_write_steep_pgm(pgm, 700, GRID), 0); /* 700: odd level sizes */
    FILE *f = fopen(ppm, "wb");
    ck_assert_ptr_nonnull(f);
    fprintf(f, "P6\n233 190\n255\n");
    for (int i = 0; i < 233 * 190 * 3; i++)
        fputc((i * 7 + i / 699) & 255, f);
    ck_assert_int_eq(fclose(f), 0);
    static char out[1 << 16], err[1 << 16];
    for (int t = 0; t < 3; t++) {
        char name[32], th[16];
        snprintf(name, sizeof name, "t%d.vfp", t + 1);
        snprintf(th, sizeof th, "%d", t + 1);
        tpath(o[t], sizeof o[t], name);
        char *pk[] = {"pack", pgm, "--color", ppm, "--tile", "32", "--threads", th, "--out", o[t],
                      NULL};
        ck_assert_msg(test_run_split(cmd_pack, 10, pk, out, err, sizeof out) == 0, "%s", err);
    }
    ck_assert_msg(test_same_file(o[0], o[1]), "1 and 2 threads differ");
    ck_assert_msg(test_same_file(o[0], o[2]), "1 and 3 threads differ");
    /* the same raster through the serial levels and the range pass */
    raster el, co;
    vf_err e;
    arena a;
    arena_init(&a, mem, MEM, "t");
    ck_assert_int_eq(load_raster(pgm, NULL, &a, &el, &e), VF_OK);
    ck_assert_int_eq(load_color(ppm, NULL, &el, &a, &co, &e), VF_OK);
    pack_info pi;
    double sx, sy;
    packer_spacing(&el, &sx, &sy);
    ck_assert_int_eq(pack_plan(&pi, (uint32_t)el.width, (uint32_t)el.height, 32, 1, sx, sy,
                               PACK_DEFAULT_SIGMA, &e),
                     VF_OK);
    pi.g = el.g;
    packer_raster_src src;
    ck_assert_int_eq(packer_raster_prepare(&src, &pi, &el, &co, &a, &e), VF_OK);
    packer_mem m = {arena_push_zero(&a, pi.file_bytes, 64), pi.file_bytes};
    ck_assert_ptr_nonnull(m.buf);
    ck_assert_int_eq(packer_build(&pi, packer_raster_tile, &src, packer_mem_write, &m, &a, 0, &e),
                     VF_OK);
    size_t len;
    uint8_t *d = test_read_file(o[1], &len);
    ck_assert_ptr_nonnull(d);
    ck_assert_msg(len == m.size && !memcmp(d, m.buf, len), "the pipeline differs from the passes");
    free(d);
    remove(pgm);
    remove(ppm);
    for (int t = 0; t < 3; t++)
        remove(o[t]);
}
END_TEST

int main(void)
{
    mem = malloc(MEM);
    if (!mem)
        return 1;
    Suite *s = suite_create("pack_levels");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, coarse_slots_bounded_on_steep_terrain);
    tcase_add_test(tc, steep_terrain_packs_and_flies_small);
    tcase_add_test(tc, pack_bytes_do_not_depend_on_threads);
    suite_add_tcase(s, tc);
    int rc = test_run_suite(s);
    free(mem);
    return rc;
}
