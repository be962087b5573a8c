/* Suite: path — parsing and its errors, keys interpolated exactly, constant
 * speed by arc length, orientation frames, looping, the bundled path. */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "path.h"
#include "testutil.h"

static _Alignas(64) unsigned char mem[4 << 20];

static vf_status parse(const char *txt, path *p, vf_err *e)
{
    static arena a;
    arena_init(&a, mem, sizeof mem, "t");
    vf_status s = path_parse(&a, txt, strlen(txt), p, e);
    if (s == VF_OK)
        s = path_resolve(&a, p, 1000, 2000, 500, e);
    return s;
}

static double dist3(const double *a, const double *b)
{
    return sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                (a[2] - b[2]) * (a[2] - b[2]));
}

START_TEST(straight_line)
{
    path p;
    vf_err e;
    ck_assert_int_eq(parse("# a line\nspeed 10\nkey 0 0 100\nkey 1000 0 100\n", &p, &e), VF_OK);
    ck_assert_int_eq(p.nkeys, 2);
    ck_assert_double_eq_tol(p.length, 1000, 1e-6);
    path_pose o;
    path_at_time(&p, 25, &o); /* 250 m along */
    ck_assert_double_eq_tol(o.eye[0], 250, 1e-6);
    ck_assert_double_eq_tol(o.eye[2], 100, 1e-9);
    /* looking east, level */
    ck_assert_double_eq_tol(o.fwd[0], 1, 1e-9);
    ck_assert_double_eq_tol(o.up[2], 1, 1e-9);
    path_at_time(&p, 1000, &o); /* clamped at the end */
    ck_assert_double_eq_tol(o.eye[0], 1000, 1e-9);
}
END_TEST

START_TEST(passes_through_keys_at_constant_speed)
{
    path p;
    vf_err e;
    const char *txt = "speed 50\nkey 0 0 100\nkey 400 300 150\nkey 800 0 120\nkey 1200 500 90\n";
    ck_assert_int_eq(parse(txt, &p, &e), VF_OK);
    /* the spline passes through every key: find each key's distance */
    path_pose o;
    for (int k = 0; k < p.nkeys; k++) {
        double best = 1e30;
        for (int i = 0; i <= 20000; i++) {
            path_eval(&p, p.length * i / 20000.0, &o);
            double d = dist3(o.eye, p.keys[k].pos);
            if (d < best)
                best = d;
        }
        ck_assert_msg(best < 0.2, "key %d missed by %g m", k, best);
    }
    /* equal distance steps give equal chord steps (constant speed) */
    double step = p.length / 1000, mn = 1e30, mx = 0;
    path_pose a, b;
    path_eval(&p, 0, &a);
    for (int i = 1; i <= 1000; i++) {
        path_eval(&p, step * i, &b);
        double d = dist3(a.eye, b.eye);
        mn = d < mn ? d : mn;
        mx = d > mx ? d : mx;
        a = b;
    }
    ck_assert_msg(mx / mn < 1.01, "speed varies: step %g..%g m", mn, mx);
    ck_assert_double_le_tol(fabs(mx - step), step * 0.01, 1e-12);
}
END_TEST

START_TEST(orientation_frames)
{
    path_pose o;
    path_frame_from_angles(90, 0, 0, &o); /* east */
    ck_assert_double_eq_tol(o.fwd[0], 1, 1e-12);
    ck_assert_double_eq_tol(o.right[1], -1, 1e-12); /* right of east is south */
    path_frame_from_angles(0, 30, 0, &o);
    ck_assert_double_eq_tol(o.fwd[2], 0.5, 1e-12);
    path_frame_from_angles(0, 0, 90, &o); /* rolled right: right wing points down */
    ck_assert_double_eq_tol(o.right[2], -1, 1e-12);
    ck_assert_double_eq_tol(o.up[0], 1, 1e-12);
    /* orthonormal for an arbitrary pose */
    path_frame_from_angles(37, -12, 21, &o);
    double ff = 0, rr = 0, uu = 0, fr = 0, fu = 0, ru = 0;
    for (int c = 0; c < 3; c++) {
        ff += o.fwd[c] * o.fwd[c];
        rr += o.right[c] * o.right[c];
        uu += o.up[c] * o.up[c];
        fr += o.fwd[c] * o.right[c];
        fu += o.fwd[c] * o.up[c];
        ru += o.right[c] * o.up[c];
    }
    ck_assert_double_eq_tol(ff, 1, 1e-12);
    ck_assert_double_eq_tol(rr, 1, 1e-12);
    ck_assert_double_eq_tol(uu, 1, 1e-12);
    ck_assert_double_eq_tol(fr + fu + ru, 0, 1e-12);
}
END_TEST

START_TEST(oriented_keys_and_yaw_wrap)
{
    path p;
    vf_err e;
    /* yaw 350 -> 10 turns 20 degrees through north, not 340 the long way */
    ck_assert_int_eq(parse("key 0 0 0 350 0 0\nkey 0 100 0 10 0 0\n", &p, &e), VF_OK);
    path_pose o;
    path_eval(&p, p.length / 2, &o);
    ck_assert_double_eq_tol(o.fwd[0], 0, 1e-9); /* yaw 0 at the middle */
    ck_assert_double_eq_tol(o.fwd[1], 1, 1e-9);
    path_eval(&p, 0, &o);
    ck_assert_double_eq_tol(atan2(o.fwd[0], o.fwd[1]) * 180 / M_PI, -10, 1e-9);
}
END_TEST

START_TEST(loop_wraps)
{
    path p;
    vf_err e;
    ck_assert_int_eq(
        parse("loop\nduration 20\nkey 0 0 10\nkey 100 0 10\nkey 100 100 10\nkey 0 100 10\n", &p,
              &e),
        VF_OK);
    ck_assert_int_eq(p.nseg, 4);
    ck_assert_double_eq_tol(p.speed * 20, p.length, 1e-9);
    path_pose a, b;
    path_at_time(&p, 3, &a);
    path_at_time(&p, 23, &b); /* one lap later: the same place */
    ck_assert_double_le_tol(dist3(a.eye, b.eye), 0, 1e-6);
    path_eval(&p, -1, &a);
    path_eval(&p, p.length - 1, &b);
    ck_assert_double_le_tol(dist3(a.eye, b.eye), 0, 1e-6);
}
END_TEST

START_TEST(relative_keys)
{
    path p;
    vf_err e;
    ck_assert_int_eq(parse("relative\nkey 0.5 0 0.1\nkey 0.5 1 0.1\n", &p, &e), VF_OK);
    /* W=1000, H=2000, hmax=500: x = 500, z = 500 + 0.1 * 2000 */
    ck_assert_double_eq_tol(p.keys[0].pos[0], 500, 1e-9);
    ck_assert_double_eq_tol(p.keys[1].pos[1], 2000, 1e-9);
    ck_assert_double_eq_tol(p.keys[0].pos[2], 700, 1e-9);
}
END_TEST

START_TEST(errors_name_the_line)
{
    path p;
    vf_err e;
    ck_assert_int_eq(parse("key 0 0 0\nkey 1 2\n", &p, &e), VF_ERR_FORMAT);
    ck_assert_str_eq(e.msg, "line 2: expected 3 or 6 numbers after 'key'");
    ck_assert_int_eq(parse("key 0 0 0\n\nfly 1\n", &p, &e), VF_ERR_FORMAT);
    ck_assert_str_eq(e.msg, "line 3: unknown directive 'fly 1'");
    ck_assert_int_eq(parse("key 0 0 0\n", &p, &e), VF_ERR_FORMAT);
    ck_assert_int_eq(parse("", &p, &e), VF_ERR_FORMAT);
    ck_assert_int_eq(parse("speed -3\nkey 0 0 0\nkey 1 0 0\n", &p, &e), VF_ERR_FORMAT);
    ck_assert_int_eq(parse("key 0 0 nan\nkey 1 0 0\n", &p, &e), VF_ERR_FORMAT);
    ck_assert_int_eq(parse("key 0 0 0x\nkey 1 0 0\n", &p, &e), VF_ERR_FORMAT);
    ck_assert_int_eq(parse("key 5 5 5\nkey 5 5 5\n", &p, &e), VF_ERR_RANGE);
    ck_assert_int_eq(parse("loops\nkey 0 0 0\nkey 1 0 0\n", &p, &e), VF_ERR_FORMAT);
    /* not NUL-terminated: the parser honours len */
    static arena a;
    arena_init(&a, mem, sizeof mem, "t");
    const char buf[] = {'k', 'e', 'y', ' ', '1', ' ', '2', ' ', '3', '\n',
                        'k', 'e', 'y', ' ', '4', ' ', '5', ' ', '6', '7'};
    ck_assert_int_eq(path_parse(&a, buf, sizeof buf - 1, &p, &e), VF_OK);
    ck_assert_double_eq(p.keys[1].pos[2], 6);
    /* too small an arena */
    arena_init(&a, mem, 1024, "tiny");
    ck_assert_int_eq(path_parse(&a, buf, sizeof buf, &p, &e), VF_ERR_NOMEM);
}
END_TEST

START_TEST(bundled_default_path)
{
    size_t n;
    uint8_t *txt = test_read_file("assets/default.path", &n);
    ck_assert_ptr_nonnull(txt);
    path p;
    vf_err e;
    static arena a;
    arena_init(&a, mem, sizeof mem, "t");
    ck_assert_int_eq(path_parse(&a, (const char *)txt, n, &p, &e), VF_OK);
    ck_assert_int_eq(path_resolve(&a, &p, 30000, 28000, 1076, &e), VF_OK);
    ck_assert(p.loop);
    ck_assert_int_ge(p.nkeys, 4);
    /* stays above the highest terrain and inside the extent */
    for (int i = 0; i < 1000; i++) {
        path_pose o;
        path_eval(&p, p.length * i / 1000, &o);
        ck_assert(o.eye[2] > 1076);
        ck_assert(o.eye[0] > 0 && o.eye[0] < 30000 && o.eye[1] > 0 && o.eye[1] < 28000);
    }
    free(txt);
}
END_TEST

START_TEST(million_frames_land_where_the_path_says)
{
    /* a straight 2000 km line at 100 m/s, flown at 60 Hz: frame 10^6 is at
     * t = 10^6 / 60 s, x = 100 * t. The counted clock lands there; summing
     * dt per frame (the old loop) drifts. */
    path p;
    vf_err e;
    ck_assert_int_eq(parse("speed 100\nkey 0 0 500\nkey 2000000 0 500\n", &p, &e), VF_OK);
    const unsigned long long n = 1000000;
    const double fps = 60, dt = 1.0 / fps;
    double acc = 0;
    for (unsigned long long i = 0; i < n; i++)
        acc += dt;
    double t = path_frame_time(n, fps);
    ck_assert(t == 1e6 / 60.0); /* exact: one correctly rounded division */
    ck_assert(acc != t);        /* the accumulated clock is off */
    path_pose o, oa;
    path_at_time(&p, t, &o);
    path_at_time(&p, acc, &oa);
    double want = 100.0 * 1e6 / 60.0;
    ck_assert_double_eq_tol(o.eye[0], want, 1e-6);
    ck_assert_double_gt(fabs(oa.eye[0] - want), fabs(o.eye[0] - want));
    /* and on a loop: lap k of frame 60 * k * duration is back at the start */
    path q;
    ck_assert_int_eq(parse("duration 40\nloop\nkey 0 0 100\nkey 1000 0 100\nkey 1000 1000 100\n",
                           &q, &e),
                     VF_OK);
    path_pose a0, a1;
    path_at_time(&q, path_frame_time(0, fps), &a0);
    path_at_time(&q, path_frame_time(60ull * 40 * 416, fps), &a1); /* 998400 frames, 416 laps */
    ck_assert_double_lt(dist3(a0.eye, a1.eye), 1e-6);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("path");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, straight_line);
    tcase_add_test(tc, passes_through_keys_at_constant_speed);
    tcase_add_test(tc, orientation_frames);
    tcase_add_test(tc, oriented_keys_and_yaw_wrap);
    tcase_add_test(tc, loop_wraps);
    tcase_add_test(tc, relative_keys);
    tcase_add_test(tc, errors_name_the_line);
    tcase_add_test(tc, bundled_default_path);
    tcase_add_test(tc, million_frames_land_where_the_path_says);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
