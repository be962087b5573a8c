/* Suite: fmt_manifest — every fixture in tests/data (except the ugrid/ meshes)
 * read by load_any and by the `vfly info` / `vfly probe` commands, compared
 * with MANIFEST.json (written by GDAL/ImageMagick, not by us): format,
 * size, type, min/max/mean, voids, georeference and the oracle's samples.
 *
 * The manifest is read with a small JSON scanner below (no dependency). */
#include <check.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "arena.h"
#include "cli.h"
#include "fmt.h"
#include "load.h"
#include "plat.h"
#include "testutil.h"

int cmd_info(int argc, char **argv);
int cmd_probe(int argc, char **argv);
int cmd_format(int argc, char **argv);

/* ---- a minimal JSON tree: enough for the manifest ---------------------- */
enum { J_NULL, J_BOOL, J_NUM, J_STR, J_ARR, J_OBJ };
typedef struct jnode {
    int type;
    const char *s; /* J_STR: raw contents (escapes left as is) */
    int slen;
    double num;
    const char *key; /* member name when inside an object */
    int klen;
    int child, next; /* indices, -1 = none */
} jnode;

#define JMAX 200000
static jnode jt[JMAX];
static int jcount;
static const char *jp, *jend;

static void jws(void)
{
    while (jp < jend && (*jp == ' ' || *jp == '\n' || *jp == '\r' || *jp == '\t'))
        jp++;
}

static int jstring(const char **s, int *n)
{
    if (jp >= jend || *jp != '"')
        return -1;
    const char *b = ++jp;
    while (jp < jend && *jp != '"')
        jp += *jp == '\\' ? 2 : 1;
    if (jp >= jend)
        return -1;
    *s = b;
    *n = (int)(jp - b);
    jp++;
    return 0;
}

static int jvalue(void)
{
    jws();
    if (jp >= jend || jcount >= JMAX)
        return -1;
    int id = jcount++;
    jnode *n = &jt[id];
    memset(n, 0, sizeof *n);
    n->child = n->next = -1;
    if (*jp == '{' || *jp == '[') {
        int obj = *jp == '{';
        n->type = obj ? J_OBJ : J_ARR;
        jp++;
        int last = -1;
        for (;;) {
            jws();
            if (jp < jend && (*jp == '}' || *jp == ']')) {
                jp++;
                break;
            }
            const char *k = NULL;
            int kl = 0;
            if (obj) {
                if (jstring(&k, &kl))
                    return -1;
                jws();
                if (jp >= jend || *jp != ':')
                    return -1;
                jp++;
            }
            int c = jvalue();
            if (c < 0)
                return -1;
            jt[c].key = k;
            jt[c].klen = kl;
            if (last < 0)
                jt[id].child = c;
            else
                jt[last].next = c;
            last = c;
            jws();
            if (jp < jend && *jp == ',')
                jp++;
        }
    } else if (*jp == '"') {
        n->type = J_STR;
        if (jstring(&n->s, &n->slen))
            return -1;
    } else if (!strncmp(jp, "null", 4)) {
        n->type = J_NULL;
        jp += 4;
    } else if (!strncmp(jp, "true", 4) || !strncmp(jp, "false", 5)) {
        n->type = J_BOOL;
        n->num = *jp == 't';
        jp += *jp == 't' ? 4 : 5;
    } else {
        char *end;
        n->type = J_NUM;
        n->num = strtod(jp, &end);
        if (end == jp)
            return -1;
        jp = end;
    }
    return id;
}

static int jget(int obj, const char *key)
{
    if (obj < 0 || jt[obj].type != J_OBJ)
        return -1;
    size_t kl = strlen(key);
    for (int c = jt[obj].child; c >= 0; c = jt[c].next)
        if ((size_t)jt[c].klen == kl && !memcmp(jt[c].key, key, kl))
            return c;
    return -1;
}

static int jstreq(int n, const char *s)
{
    return n >= 0 && jt[n].type == J_STR && (size_t)jt[n].slen == strlen(s) &&
           !memcmp(jt[n].s, s, strlen(s));
}

static void jstr(int n, char *buf, size_t cap)
{
    buf[0] = 0;
    if (n >= 0 && jt[n].type == J_STR)
        snprintf(buf, cap, "%.*s", jt[n].slen, jt[n].s);
}

static uint8_t *manifest_text;
static int manifest_root = -1;

static int load_manifest(void)
{
    if (manifest_root >= 0)
        return manifest_root;
    size_t len;
    manifest_text = test_read_file(test_data_path("MANIFEST.json"), &len);
    ck_assert_msg(manifest_text != NULL, "cannot read %s", test_data_path("MANIFEST.json"));
    jp = (const char *)manifest_text;
    jend = jp + len;
    jcount = 0;
    manifest_root = jvalue();
    ck_assert_int_ge(manifest_root, 0);
    return manifest_root;
}

/* Calls f(entry) for every raster fixture of the manifest; returns count. */
static int for_each_fixture(void (*f)(int entry, const char *rel))
{
    int root = load_manifest();
    int files = jget(root, "files"), count = 0;
    ck_assert_int_ge(files, 0);
    for (int c = jt[files].child; c >= 0; c = jt[c].next) {
        char rel[512];
        jstr(jget(c, "file"), rel, sizeof rel);
        if (!strncmp(rel, "ugrid/", 6))
            continue; /* read by the CVA module */
        f(c, rel);
        count++;
    }
    return count;
}

/* ---- helpers ----------------------------------------------------------- */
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

static void near(double got, double want, double rel, const char *what, const char *file)
{
    double tol = rel * (fabs(want) > 1 ? fabs(want) : 1);
    ck_assert_msg(fabs(got - want) <= tol, "%s: %s = %.15g, manifest %.15g", file, what, got,
                  want);
}

/* The oracle's nodata value of band 1, or NaN. */
static double nodata_of(int entry)
{
    int bands = jget(jget(entry, "oracle"), "bands");
    int b0 = bands >= 0 ? jt[bands].child : -1;
    int nd = jget(b0, "nodata");
    return nd >= 0 && jt[nd].type == J_NUM ? jt[nd].num : NAN;
}

/* ---- the checks -------------------------------------------------------- */
static void check_decoded(int entry, const char *rel)
{
    arena_mark m = arena_get_mark(&A);
    load_result res;
    vf_err e;
    const char *path = test_data_path(rel);
    char pathbuf[1024];
    snprintf(pathbuf, sizeof pathbuf, "%s", path);
    vf_status st = load_any(pathbuf, NULL, &A, &res, &e);
    ck_assert_msg(st == VF_OK, "%s: %s", rel, e.msg);
    ck_assert(!res.is_volume);
    const raster *r = &res.r;
    int ei = jget(entry, "expected_info");
    ck_assert_msg(jstreq(jget(ei, "format"), fmt_kind_name(res.kind)), "%s: format %s", rel,
                  fmt_kind_name(res.kind));
    ck_assert_msg(jstreq(jget(ei, "type"), fmt_type_name(r->type)), "%s: type %s", rel,
                  fmt_type_name(r->type));
    ck_assert_int_eq(r->width, (int)jt[jget(ei, "width")].num);
    ck_assert_int_eq(r->height, (int)jt[jget(ei, "height")].num);
    ck_assert_int_eq(r->channels, (int)jt[jget(ei, "channels")].num);
    fmt_stats s;
    fmt_stats_compute(r, &s);
    near(s.min, jt[jget(ei, "min")].num, 0, "min", rel);
    near(s.max, jt[jget(ei, "max")].num, 0, "max", rel);
    near(s.mean, jt[jget(ei, "mean")].num, 1e-12, "mean", rel);
    ck_assert_uint_eq(s.voids, (size_t)jt[jget(ei, "voids")].num);
    ck_assert_uint_eq(r->voids, s.voids);
    static const char *const gk[] = {"west", "south", "east", "north", "dx", "dy"};
    if (jget(ei, "west") >= 0) {
        ck_assert_msg(r->g.valid, "%s: no georeference", rel);
        const double g[] = {r->g.west, r->g.south, r->g.east, r->g.north, r->g.dx, r->g.dy};
        for (int k = 0; k < 6; k++)
            near(g[k], jt[jget(ei, gk[k])].num, 1e-12, gk[k], rel);
    }
    /* samples: (col,row) from the top-left; nodata means a void */
    double nd = nodata_of(entry);
    int samples = jget(jget(entry, "oracle"), "samples");
    int ns = 0;
    for (int sp = jt[samples].child; sp >= 0; sp = jt[sp].next, ns++) {
        int col = (int)jt[jget(sp, "col")].num, row = (int)jt[jget(sp, "row")].num;
        int vals = jget(sp, "values"), ch = 0;
        for (int v = jt[vals].child; v >= 0; v = jt[v].next, ch++) {
            double want = jt[v].num;
            float got = raster_at(r, col, row, ch);
            if (!isnan(nd) && want == nd)
                ck_assert_msg(isnan(got), "%s (%d,%d): %g, expected void", rel, col, row,
                              (double)got);
            else
                ck_assert_msg((double)got == want, "%s (%d,%d) ch %d: %.9g, manifest %.9g", rel,
                              col, row, ch, (double)got, want);
        }
        ck_assert_int_eq(ch, r->channels);
    }
    ck_assert_int_ge(ns, 5);
    arena_rewind(&A, m);
}

START_TEST(every_fixture_decodes_as_the_manifest_says)
{
    int n = for_each_fixture(check_decoded);
    ck_assert_int_eq(n, 29); /* 33 files, 4 of them unstructured grids */
}
END_TEST

/* Runs a command in-process with stdout captured into out. */
static int run_captured(int (*cmd)(int, char **), int argc, char **argv, char *out, size_t cap)
{
    int rc = test_run_captured(cmd, argc, argv, 0, out, cap);
    ck_assert_int_ge(rc, 0);
    return rc;
}

static void check_commands(int entry, const char *rel)
{
    static char out[1 << 16];
    char path[1024];
    snprintf(path, sizeof path, "%s", test_data_path(rel));
    char *iargv[] = {"info", path};
    ck_assert_int_eq(run_captured(cmd_info, 2, iargv, out, sizeof out), 0);
    /* every expected key appears, with the same value */
    int ei = jget(entry, "expected_info");
    for (int k = jt[ei].child; k >= 0; k = jt[k].next) {
        char key[64], line[80];
        snprintf(key, sizeof key, "%.*s", jt[k].klen, jt[k].key);
        if (!strcmp(key, "bounds_convention"))
            continue;
        snprintf(line, sizeof line, "\n%s: ", key);
        const char *at = !strncmp(out, line + 1, strlen(line + 1)) ? out - 1 : strstr(out, line);
        ck_assert_msg(at != NULL, "%s: info lacks '%s'\n%s", rel, key, out);
        const char *v = at + strlen(line);
        if (jt[k].type == J_STR) {
            ck_assert_msg(!strncmp(v, jt[k].s, (size_t)jt[k].slen) && v[jt[k].slen] == '\n',
                          "%s: %s", rel, key);
        } else {
            char *end;
            double got = strtod(v, &end);
            ck_assert_msg(*end == '\n', "%s: %s value '%.20s'", rel, key, v);
            near(got, jt[k].num, 1e-12, key, rel);
            if (jt[k].num == floor(jt[k].num) && strcmp(key, "mean"))
                ck_assert_msg(!strchr(v, '.') || strchr(v, '.') > end, "%s: %s printed '%.*s'",
                              rel, key, (int)(end - v), v);
        }
    }
    /* probe every oracle sample at once: one line each */
    char *pargv[64] = {"probe", path};
    char coords[64][16];
    int pc = 2, nc = 0;
    int samples = jget(jget(entry, "oracle"), "samples");
    for (int sp = jt[samples].child; sp >= 0 && pc < 60; sp = jt[sp].next) {
        snprintf(coords[nc], 16, "%d", (int)jt[jget(sp, "col")].num);
        pargv[pc++] = coords[nc++];
        snprintf(coords[nc], 16, "%d", (int)jt[jget(sp, "row")].num);
        pargv[pc++] = coords[nc++];
    }
    ck_assert_int_eq(run_captured(cmd_probe, pc, pargv, out, sizeof out), 0);
    double nd = nodata_of(entry);
    const char *line = out;
    for (int sp = jt[samples].child; sp >= 0; sp = jt[sp].next) {
        int vals = jget(sp, "values");
        const char *eol = strchr(line, '\n');
        ck_assert_msg(eol != NULL, "%s: probe printed too few lines", rel);
        if (!isnan(nd) && jt[jt[vals].child].num == nd) {
            ck_assert_msg(!strncmp(line, "void\n", 5), "%s: expected void, got %.*s", rel,
                          (int)(eol - line), line);
        } else {
            const char *p = line;
            for (int v = jt[vals].child; v >= 0; v = jt[v].next) {
                char *end;
                double got = strtod(p, &end);
                ck_assert_msg(end != p && got == jt[v].num, "%s: probe line '%.*s'", rel,
                              (int)(eol - line), line);
                p = end;
            }
            ck_assert_msg(p == eol, "%s: probe line '%.*s' has extra values", rel,
                          (int)(eol - line), line);
        }
        line = eol + 1;
    }
    ck_assert_msg(*line == 0, "%s: probe printed extra lines", rel);
}

START_TEST(info_and_probe_print_the_manifest_values)
{
    ck_assert_int_eq(for_each_fixture(check_commands), 29);
}
END_TEST

/* DTED headers: what the manifest's dted_header_check records. */
static void check_dted_header(int entry, const char *rel)
{
    int h = jget(entry, "dted_header_check");
    if (h < 0)
        return;
    size_t len;
    uint8_t *b = test_read_file(test_data_path(rel), &len);
    ck_assert_ptr_nonnull(b);
    ck_assert_uint_eq(len, (size_t)jt[jget(h, "file_size_expected")].num);
    size_t rec = (size_t)jt[jget(h, "record_length_bytes")].num;
    ck_assert_uint_eq(rec, 12 + 2 * (size_t)jt[jget(h, "UHL_latitude_points")].num);
    char lon[16];
    jstr(jget(h, "UHL_origin_lon"), lon, sizeof lon);
    ck_assert(!memcmp(b + 4, lon, 8));
    free(b);
}

START_TEST(dted_headers_match_the_manifest)
{
    for_each_fixture(check_dted_header);
}
END_TEST

START_TEST(content_detection_ignores_the_extension)
{
    /* the same bytes under a misleading name still decode as DTED */
    size_t len;
    uint8_t *b = test_read_file(test_data_path("dted/S37E174_volcano_l0.dt0"), &len);
    ck_assert_ptr_nonnull(b);
    char tmp[] = "/tmp/vfly_misnamed_XXXXXX";
    int fd = mkstemp(tmp);
    ck_assert_int_ge(fd, 0);
    ck_assert_int_eq(write(fd, b, len), (ssize_t)len);
    close(fd);
    char named[64];
    snprintf(named, sizeof named, "%s.png", tmp);
    ck_assert_int_eq(rename(tmp, named), 0);
    raster r;
    vf_err e;
    ck_assert_int_eq(load_raster(named, NULL, &A, &r, &e), VF_OK);
    ck_assert_int_eq(r.type, VF_TYPE_S16);
    ck_assert_float_eq(raster_at(&r, 60, 93, 0), 194);
    unlink(named);
    free(b);
}
END_TEST

START_TEST(raw_without_layout_is_refused_with_a_reason)
{
    /* the raw fixture, copied away from its .hdr, is not guessed */
    size_t len;
    uint8_t *b = test_read_file(test_data_path("raw/volcano_elev_61x87_s16le.raw"), &len);
    ck_assert_ptr_nonnull(b);
    char tmp[] = "/tmp/vfly_raw_XXXXXX";
    int fd = mkstemp(tmp);
    ck_assert_int_eq(write(fd, b, len), (ssize_t)len);
    close(fd);
    raster r;
    vf_err e;
    ck_assert_int_eq(load_raster(tmp, NULL, &A, &r, &e), VF_ERR_FORMAT);
    ck_assert_msg(!strncmp(e.msg, tmp, strlen(tmp)) && strstr(e.msg, "--raw"), "%s", e.msg);
    load_opts o = {.raw_spec = "61x87:s16:le"};
    ck_assert_int_eq(load_raster(tmp, &o, &A, &r, &e), VF_OK);
    ck_assert_float_eq(raster_at(&r, 30, 67, 0), 195);
    o.raw_spec = "61x86:s16";
    ck_assert_int_eq(load_raster(tmp, &o, &A, &r, &e), VF_ERR_FORMAT);
    ck_assert_msg(strstr(e.msg, "10614 bytes") != NULL, "%s", e.msg);
    unlink(tmp);
    free(b);
}
END_TEST

START_TEST(format_splits_into_sgi_components)
{
    char dir[] = "/tmp/vfly_format_XXXXXX";
    ck_assert_ptr_nonnull(mkdtemp(dir));
    char elev[1024], color[1024], out[8192], path[1200];
    snprintf(elev, sizeof elev, "%s", test_data_path("raw/volcano_elev_61x87_s16le.raw"));
    snprintf(color, sizeof color, "%s", test_data_path("raw/volcano_color_61x87_rgb_planar.raw"));
    char *argv[] = {"format", "--elev", elev, "--color", color, "--out", dir};
    ck_assert_int_eq(run_captured(cmd_format, 7, argv, out, sizeof out), 0);
    raster e0, c0, comp;
    vf_err e;
    ck_assert_int_eq(load_raster(elev, NULL, &A, &e0, &e), VF_OK);
    ck_assert_int_eq(load_raster(color, NULL, &A, &c0, &e), VF_OK);
    static const char *const names[] = {"elev", "r", "g", "b"};
    for (int k = 0; k < 4; k++) {
        snprintf(path, sizeof path, "%s/%s.rgb", dir, names[k]);
        load_result res;
        ck_assert_msg(load_any(path, NULL, &A, &res, &e) == VF_OK, "%s", e.msg);
        ck_assert_int_eq(res.kind, FMT_SGI);
        comp = res.r;
        ck_assert_int_eq(comp.type, k ? VF_TYPE_U8 : VF_TYPE_U16);
        for (int i = 0; i < 61 * 87; i++)
            ck_assert(comp.data[i] == (k ? c0.data[i * 3 + k - 1] : e0.data[i]));
        unlink(path);
    }
    ck_assert_int_eq(rmdir(dir), 0);
    /* negative elevations are refused with --elev-offset 0; by default they
     * are shifted (test_cli checks the offset chosen and recorded) */
    snprintf(elev, sizeof elev, "%s", test_data_path("raw/olinda_elev_111x111_f32le.raw"));
    char *bad[] = {"format", "--elev", elev, "--out", dir, "--elev-offset", "0"};
    ck_assert_int_eq(run_captured(cmd_format, 7, bad, out, sizeof out), 1);
    ck_assert_int_eq(run_captured(cmd_format, 5, bad, out, sizeof out), 0);
    snprintf(path, sizeof path, "%s/elev.rgb", dir);
    ck_assert_int_eq(unlink(path), 0);
    ck_assert_int_eq(rmdir(dir), 0);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("fmt_manifest");
    TCase *tc = tcase_create("fixtures");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, every_fixture_decodes_as_the_manifest_says);
    tcase_add_test(tc, info_and_probe_print_the_manifest_values);
    tcase_add_test(tc, dted_headers_match_the_manifest);
    tcase_add_test(tc, content_detection_ignores_the_extension);
    tcase_add_test(tc, raw_without_layout_is_refused_with_a_reason);
    tcase_add_test(tc, format_splits_into_sgi_components);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
