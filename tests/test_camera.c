/* Suite: camera — orthonormal bases for any view, angle conventions, the
 * straight-down fallback, pixel rays, and refused input. */
#include <check.h>
#include <math.h>
#include <stdlib.h>

#include "camera.h"

static double dot(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void assert_basis(const camera *c)
{
    ck_assert(fabs(dot(c->fwd, c->fwd) - 1) < 1e-12);
    ck_assert(fabs(dot(c->up, c->up) - 1) < 1e-12);
    ck_assert(fabs(dot(c->right, c->right) - 1) < 1e-12);
    ck_assert(fabs(dot(c->fwd, c->up)) < 1e-12);
    ck_assert(fabs(dot(c->fwd, c->right)) < 1e-12);
    ck_assert(fabs(dot(c->up, c->right)) < 1e-12);
    /* right-handed: right = fwd x up */
    double x[3] = {c->fwd[1] * c->up[2] - c->fwd[2] * c->up[1],
                   c->fwd[2] * c->up[0] - c->fwd[0] * c->up[2],
                   c->fwd[0] * c->up[1] - c->fwd[1] * c->up[0]};
    ck_assert(fabs(dot(x, c->right) - 1) < 1e-12);
}

START_TEST(look_at_basis)
{
    camera c;
    vf_err e;
    double eye[3] = {1e7, -1e7, 500}, look[3] = {1e7 + 100, -1e7 + 100, 400}, up[3] = {0, 0, 1};
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 60, &e), VF_OK);
    assert_basis(&c);
    ck_assert(fabs(c.up[2] - sqrt(2.0 / 3.0)) < 1e-12); /* 35.3 deg down: cos */
    ck_assert(c.right[0] > 0.5);  /* looking north-east: right points south-east */
    ck_assert(c.right[1] < -0.5);
    ck_assert(fabs(c.fov_y - M_PI / 3) < 1e-12);
}
END_TEST

START_TEST(straight_down_and_up)
{
    camera c;
    vf_err e;
    double eye[3] = {0, 0, 100}, down[3] = {0, 0, 0}, upz[3] = {0, 0, 1}, upl[3] = {0, 0, 200};
    ck_assert_int_eq(camera_look_at(&c, eye, down, upz, 45, &e), VF_OK);
    assert_basis(&c);
    ck_assert(fabs(c.up[1] - 1) < 1e-12); /* north at the top of the screen */
    ck_assert(fabs(c.fwd[2] + 1) < 1e-12);
    ck_assert_int_eq(camera_look_at(&c, eye, upl, upz, 45, &e), VF_OK);
    assert_basis(&c);
    ck_assert(fabs(c.fwd[2] - 1) < 1e-12);
}
END_TEST

START_TEST(angles)
{
    camera c;
    vf_err e;
    double eye[3] = {0, 0, 0};
    ck_assert_int_eq(camera_from_angles(&c, eye, 0, 0, 0, 60, &e), VF_OK);
    ck_assert(fabs(c.fwd[1] - 1) < 1e-12 && fabs(c.right[0] - 1) < 1e-12 &&
              fabs(c.up[2] - 1) < 1e-12);
    ck_assert_int_eq(camera_from_angles(&c, eye, 90, 0, 0, 60, &e), VF_OK);
    ck_assert(fabs(c.fwd[0] - 1) < 1e-12); /* yaw 90 looks east */
    ck_assert_int_eq(camera_from_angles(&c, eye, 0, 30, 0, 60, &e), VF_OK);
    ck_assert(fabs(c.fwd[2] - 0.5) < 1e-12);
    ck_assert_int_eq(camera_from_angles(&c, eye, 0, 0, 90, 60, &e), VF_OK);
    ck_assert(fabs(c.right[2] + 1) < 1e-12); /* roll 90 clockwise: right points down */
    for (int k = 0; k < 50; k++) {
        ck_assert_int_eq(camera_from_angles(&c, eye, k * 37.0, -90 + k * 3.6, k * 11.0 - 200, 60,
                                            &e),
                         VF_OK);
        assert_basis(&c);
    }
    ck_assert_int_eq(camera_from_angles(&c, eye, 0, -90, 0, 60, &e), VF_OK);
    assert_basis(&c);
    ck_assert(fabs(c.fwd[2] + 1) < 1e-12);
}
END_TEST

START_TEST(pixel_rays)
{
    camera c;
    vf_err e;
    double eye[3] = {0, 0, 0}, look[3] = {0, 10, 0}, up[3] = {0, 0, 1};
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 90, &e), VF_OK);
    double d[3];
    camera_ray_dir(&c, 200, 100, 100, 50, d); /* image centre: along fwd */
    ck_assert(fabs(d[1] - 1) < 1e-12);
    camera_ray_dir(&c, 200, 100, 100, 0, d); /* top edge: 45 degrees up */
    ck_assert(fabs(d[2] - sqrt(0.5)) < 1e-12 && fabs(d[1] - sqrt(0.5)) < 1e-12);
    camera_ray_dir(&c, 200, 100, 200, 50, d); /* right edge: atan(2) to the east */
    ck_assert(fabs(d[0] / d[1] - 2) < 1e-12);
}
END_TEST

START_TEST(refused)
{
    camera c;
    vf_err e;
    double eye[3] = {0, 0, 0}, look[3] = {1, 0, 0}, up[3] = {0, 0, 1}, z[3] = {0, 0, 0};
    double inf3[3] = {INFINITY, 0, 0};
    ck_assert_int_eq(camera_look_at(&c, inf3, look, up, 60, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, look, z, 60, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, eye, up, 60, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 0, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 180, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_from_angles(&c, eye, NAN, 0, 0, 60, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_from_angles(&c, eye, 0, 91, 0, 60, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_from_angles(&c, eye, 0, 0, 0, -1, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 60, &e), VF_OK);
    ck_assert_int_eq(camera_set_range(&c, 0, 10, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_set_range(&c, 5, 5, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_set_range(&c, 1, INFINITY, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_set_range(&c, 1, 100, &e), VF_OK);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("camera");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, look_at_basis);
    tcase_add_test(tc, straight_down_and_up);
    tcase_add_test(tc, angles);
    tcase_add_test(tc, pixel_rays);
    tcase_add_test(tc, refused);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
