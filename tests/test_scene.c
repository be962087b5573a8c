/* Suite: scene — the scene file parser (every item, defaults, errors with
 * line numbers, hostile bytes), instance placement and bounds, the
 * conservative dual-grid pyramid. */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmt_slc.h"
#include "scene.h"
#include "scene_load.h"
#include "scene_parse.h"
#include "testutil.h"
#include "volume.h"

static _Alignas(64) unsigned char mem[8 << 20];

static vf_status parse(const char *txt, scene_file *sf, vf_err *e)
{
    arena a;
    arena_init(&a, mem, sizeof mem, "t");
    return scene_parse(txt, strlen(txt), &a, sf, e);
}

START_TEST(parse_full)
{
    const char *txt = "# a scene\n\n  vfly-scene 1   # header\n"
                      "instance t0 kind=terrain slc=t0.slc tex=t0.tex translate=10,20.5,-3\n"
                      "instance bench kind=object slc=b.slc rotate=0,0,90 scale=2,2,1\r\n"
                      "instance cloud kind=media slc=c.slc albedo=0.9,0.8,1 sigma=0.05\n"
                      "sun 200 30\nfog 0.0002\n";
    scene_file sf;
    vf_err e;
    ck_assert_msg(parse(txt, &sf, &e) == VF_OK, "%s", e.msg);
    ck_assert_int_eq(sf.count, 3);
    ck_assert_str_eq(sf.items[0].name, "t0");
    ck_assert_int_eq(sf.items[0].kind, SCENE_TERRAIN);
    ck_assert_str_eq(sf.items[0].slc, "t0.slc");
    ck_assert_str_eq(sf.items[0].tex, "t0.tex");
    ck_assert_int_eq(sf.items[0].has_translate, 1);
    ck_assert(sf.items[0].translate[1] == 20.5 && sf.items[0].translate[2] == -3);
    ck_assert_int_eq(sf.items[0].line, 4);
    ck_assert_ptr_null(sf.items[1].tex);
    ck_assert_int_eq(sf.items[1].kind, SCENE_OBJECT);
    ck_assert(sf.items[1].rotate[2] == 90 && sf.items[1].scale[0] == 2);
    ck_assert(sf.items[1].scale[2] == 1);
    ck_assert_int_eq(sf.items[2].kind, SCENE_MEDIA);
    ck_assert(fabsf(sf.items[2].sigma - 0.05f) < 1e-7f);
    ck_assert(fabsf(sf.items[2].albedo[1] - 0.8f) < 1e-7f);
    ck_assert(sf.sun_az == 200 && sf.sun_el == 30);
    ck_assert(sf.fog == 0.0002);
    /* defaults */
    ck_assert_msg(parse("vfly-scene 1\ninstance a kind=object slc=a.slc\n", &sf, &e) == VF_OK,
                  "%s", e.msg);
    ck_assert(sf.sun_az == 315 && sf.sun_el == 45 && sf.fog == 0);
    ck_assert_int_eq(sf.items[0].has_translate, 0);
    ck_assert(sf.items[0].scale[1] == 1 && sf.items[0].albedo[2] == 1.0f);
    ck_assert(fabsf(sf.items[0].sigma - 0.01f) < 1e-9f);
}
END_TEST

START_TEST(parse_errors)
{
    static const struct {
        const char *txt;
        const char *msg;
    } bad[] = {
        {"", "empty"},
        {"# only a comment\n", "empty"},
        {"instance a kind=object slc=a\n", "line 1: not a scene file"},
        {"vfly-scene 2\n", "version"},
        {"vfly-scene 1\ninstance a kind=object slc=a.slc color=red\n", "line 2: unknown key 'color'"},
        {"vfly-scene 1\n\ninstance a kind=rock slc=a.slc\n", "line 3: kind 'rock'"},
        {"vfly-scene 1\ninstance a slc=a.slc\n", "line 2: instance 'a' has no kind="},
        {"vfly-scene 1\ninstance a kind=media\n", "has no slc="},
        {"vfly-scene 1\ninstance kind=media slc=x\n", "needs a NAME"},
        {"vfly-scene 1\ninstance a kind=object slc=a translate=1,2\n", "three numbers"},
        {"vfly-scene 1\ninstance a kind=object slc=a translate=1,2,nan\n", "three numbers"},
        {"vfly-scene 1\ninstance a kind=object slc=a scale=1,0,1\n", "positive"},
        {"vfly-scene 1\ninstance a kind=object slc=a albedo=1,2,0\n", "albedo"},
        {"vfly-scene 1\ninstance a kind=object slc=a sigma=-1\n", "sigma"},
        {"vfly-scene 1\ninstance a kind=object slc=a kind=media\n", "twice"},
        {"vfly-scene 1\ninstance a kind=object slc=a\ninstance a kind=object slc=b\n",
         "line 3: instance name 'a' used twice"},
        {"vfly-scene 1\nsun 10\n", "line 2: sun"},
        {"vfly-scene 1\nsun 10 91\n", "sun"},
        {"vfly-scene 1\nfog -1\n", "fog"},
        {"vfly-scene 1\ncamera 1 2 3\n", "line 2: unknown item 'camera'"},
        {"vfly-scene 1\ninstance a kind=object slc=\n", "empty slc"},
        {"vfly-scene 1\ninstance a kind=object slc=a junk\n", "KEY=VALUE"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        scene_file sf;
        vf_err e;
        err_clear(&e);
        vf_status s = parse(bad[i].txt, &sf, &e);
        ck_assert_msg(s != VF_OK, "case %zu accepted", i);
        ck_assert_msg(strstr(e.msg, bad[i].msg) != NULL, "case %zu: '%s' lacks '%s'", i, e.msg,
                      bad[i].msg);
    }
    /* NUL inside, and a buffer that is not NUL-terminated */
    arena a;
    arena_init(&a, mem, sizeof mem, "t");
    scene_file sf;
    vf_err e;
    ck_assert_int_eq(scene_parse("vfly-scene 1\n\0x", 15, &a, &sf, &e), VF_ERR_FORMAT);
    char buf[12];
    memcpy(buf, "vfly-scene 1", 12);
    ck_assert_int_eq(scene_parse(buf, sizeof buf, &a, &sf, &e), VF_OK);
}
END_TEST

START_TEST(parse_random_bytes)
{
    uint64_t seed = 42;
    static char buf[512];
    for (int it = 0; it < 3000; it++) {
        size_t n = test_rand(&seed) % sizeof buf;
        static const char alpha[] = "vfly-scene 1\ninstance kind=terrain slc=a tex= ,.#=0129e";
        memcpy(buf, "vfly-scene 1\n", 13);
        for (size_t i = 13; i < n; i++)
            buf[i] = (test_rand(&seed) & 7) ? alpha[test_rand(&seed) % (sizeof alpha - 1)]
                                            : (char)test_rand(&seed);
        arena a;
        arena_init(&a, mem, sizeof mem, "t");
        scene_file sf;
        vf_err e;
        vf_status s = scene_parse(buf, n < 13 ? n : n, &a, &sf, &e);
        ck_assert(s == VF_OK || e.msg[0] != 0);
    }
}
END_TEST

START_TEST(placement_and_bounds)
{
    arena a;
    arena_init(&a, mem, sizeof mem, "t");
    vf_err e;
    volume v;
    ck_assert_int_eq(volume_create_dense(&a, 10, 20, 5, &v, &e), VF_OK);
    v.spacing[0] = 2;
    v.spacing[1] = 3;
    v.spacing[2] = 4;
    v.origin[0] = 1000;
    volume_build_accel(&v);
    scene s;
    ck_assert_int_eq(scene_init(&s, &a, 2, &e), VF_OK);
    scene_inst_desc d = {.kind = SCENE_OBJECT, .vol = &v};
    ck_assert_int_eq(scene_add(&s, &d, &e), VF_OK); /* at the volume's origin */
    ck_assert(s.inst[0].lo[0] == 1000 && s.inst[0].hi[0] == 1020 && s.inst[0].hi[1] == 60 &&
              s.inst[0].hi[2] == 20);
    double tr[3] = {5, 6, 7};
    d.translate = tr;
    d.rotate[2] = 90;
    d.scale[0] = d.scale[1] = d.scale[2] = 0.5;
    ck_assert_int_eq(scene_add(&s, &d, &e), VF_OK);
    /* rotated 90 about Z around the min corner: x' = -y, y' = x */
    const scene_inst *in = &s.inst[1];
    ck_assert(fabs(in->lo[0] - (5 - 30)) < 1e-9 && fabs(in->hi[0] - 5) < 1e-9);
    ck_assert(fabs(in->lo[1] - 6) < 1e-9 && fabs(in->hi[1] - 16) < 1e-9);
    double w[3] = {5 - 3 * 0.5 * 4, 6 + 2 * 0.5 * 2, 7 + 4 * 0.5 * 1}, l[3];
    scene_to_local(in, w, l); /* voxel (2, 4, 1) corner */
    ck_assert(fabs(l[0] - 2) < 1e-9 && fabs(l[1] - 4) < 1e-9 && fabs(l[2] - 1) < 1e-9);
    ck_assert_int_eq(scene_add(&s, &d, &e), VF_ERR_NOMEM); /* full */
    double lo[3], hi[3];
    ck_assert(scene_bounds(&s, lo, hi));
    ck_assert(lo[0] == -25 && hi[0] == 1020);
    scene_inst_desc bad = {.kind = SCENE_OBJECT, .vol = NULL};
    ck_assert_int_eq(scene_add(&s, &bad, &e), VF_ERR_INVALID);
}
END_TEST

START_TEST(pyramid_is_conservative)
{
    arena a;
    arena_init(&a, mem, sizeof mem, "t");
    vf_err e;
    volume v;
    uint64_t seed = 7;
    ck_assert_int_eq(volume_create_dense(&a, 37, 23, 40, &v, &e), VF_OK);
    for (int j = 0; j < 23; j++)
        for (int i = 0; i < 37; i++) {
            int hgt = (int)(test_rand(&seed) % 40);
            for (int k = 0; k < hgt; k++)
                v.vox[((size_t)j * 37 + i) * 40 + k] = vox_pack(1, 2, 3, 255);
        }
    volume_build_accel(&v);
    scene s;
    ck_assert_int_eq(scene_init(&s, &a, 1, &e), VF_OK);
    scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &v};
    ck_assert_int_eq(scene_add(&s, &d, &e), VF_OK);
    const scene_accel *ac = &s.inst[0].accel;
    ck_assert_int_eq(ac->w[0], 38);
    ck_assert_int_eq(ac->h[0], 24);
    ck_assert_int_eq(ac->w[ac->levels - 1], 1);
    /* every dual cell bounds the 2x2 columns it touches, at every level */
    for (int y = 0; y <= 23; y++)
        for (int x = 0; x <= 37; x++)
            for (int dj = -1; dj <= 0; dj++)
                for (int di = -1; di <= 0; di++) {
                    int i = x + di, j = y + dj;
                    if (i < 0 || j < 0 || i >= 37 || j >= 23)
                        continue;
                    int t = v.top[j * 37 + i];
                    for (int l = 0; l < ac->levels; l++)
                        ck_assert_int_ge(ac->m[l][(y >> l) * ac->w[l] + (x >> l)], t);
                }
    /* refresh after the volume changed */
    v.vox[0 * 40 + 39] = vox_pack(1, 1, 1, 9);
    volume_build_accel(&v);
    ck_assert_int_eq(scene_refresh(&s, 0, &e), VF_OK);
    ck_assert_int_eq(ac->m[ac->levels - 1][0], 40);
}
END_TEST

START_TEST(slc_to_volume)
{
    arena a;
    arena_init(&a, mem, sizeof mem, "t");
    vf_err e;
    uint8_t d8[2 * 3 * 4], t8[2 * 3 * 4 * 3];
    for (int i = 0; i < 24; i++) {
        d8[i] = (uint8_t)(i * 10);
        t8[3 * i] = (uint8_t)i, t8[3 * i + 1] = 100, t8[3 * i + 2] = (uint8_t)(200 - i);
    }
    vol8 slc = {.nx = 2, .ny = 3, .nz = 4, .channels = 1, .spacing = {1, 2, 3}, .data = d8};
    vol8 tex = {.nx = 2, .ny = 3, .nz = 4, .channels = 3, .spacing = {1, 2, 3}, .data = t8};
    volume v;
    ck_assert_int_eq(scene_volume_from_slc(&a, &slc, &tex, &v, &e), VF_OK);
    /* voxel (1, 2, 3): slice-major index (3 * 3 + 2) * 2 + 1 = 23 */
    uint32_t x = volume_get(&v, 1, 2, 3);
    ck_assert_uint_eq(x, vox_pack(23, 100, 177, 230));
    ck_assert(v.spacing[1] == 2);
    ck_assert_int_eq(v.top[2 * 2 + 1], 4);
    tex.nz = 3;
    ck_assert_int_eq(scene_volume_from_slc(&a, &slc, &tex, &v, &e), VF_ERR_INVALID);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("scene");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, parse_full);
    tcase_add_test(tc, parse_errors);
    tcase_add_test(tc, parse_random_bytes);
    tcase_add_test(tc, placement_and_bounds);
    tcase_add_test(tc, pyramid_is_conservative);
    tcase_add_test(tc, slc_to_volume);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
