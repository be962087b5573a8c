/* camera — basis construction and primary ray directions.
 *
 * Everything here is double: a camera is built once per frame, and its
 * basis must stay orthonormal for any pitch and roll (straight down
 * included), and exact far from the origin. No memory is owned. */
#include "camera.h"

#include "vmath.h"

#include <math.h>
#include <string.h>

static const double PI = 3.14159265358979323846;

static double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static double norm3(double v[3])
{
    double n = sqrt(dot3(v, v));
    if (n > 0) {
        v[0] /= n;
        v[1] /= n;
        v[2] /= n;
    }
    return n;
}

static int finite3(const double v[3])
{
    return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]);
}

static vf_status check_fov(double fov_deg, vf_err *e)
{
    if (!isfinite(fov_deg) || fov_deg <= 0.0 || fov_deg >= 180.0)
        return err_set(e, VF_ERR_INVALID, "camera: field of view %g degrees (want 0 < fov < 180)",
                       fov_deg);
    return VF_OK;
}

/* fwd must be unit; builds right/up from the hint, falling back to +Y then
 * +X when the hint is parallel to fwd. */
static void basis_from(camera *c, const double fwd[3], const double hint[3])
{
    static const double fallback[2][3] = {{0, 1, 0}, {1, 0, 0}};
    double h[3] = {hint[0], hint[1], hint[2]};
    norm3(h);
    double r[3];
    cross3(fwd, h, r);
    for (int k = 0; k < 2 && sqrt(dot3(r, r)) < 1e-9; k++)
        cross3(fwd, fallback[k], r);
    norm3(r);
    double u[3];
    cross3(r, fwd, u);
    norm3(u);
    memcpy(c->fwd, fwd, sizeof c->fwd);
    memcpy(c->right, r, sizeof c->right);
    memcpy(c->up, u, sizeof c->up);
}

vf_status camera_look_at(camera *c, const double eye[3], const double look[3], const double up[3],
                         double fov_deg, vf_err *e)
{
    if (!finite3(eye) || !finite3(look) || !finite3(up))
        return err_set(e, VF_ERR_INVALID, "camera: eye, look and up must be finite numbers");
    double f[3] = {look[0] - eye[0], look[1] - eye[1], look[2] - eye[2]};
    /* Relative to the eye's magnitude: at 1e7 m, 1e-9 m apart is "equal". */
    double scale = fmax(1.0, sqrt(dot3(eye, eye)));
    if (sqrt(dot3(f, f)) <= scale * 1e-12)
        return err_set(e, VF_ERR_INVALID, "camera: eye and look-at point are the same");
    if (sqrt(dot3(up, up)) <= 1e-12)
        return err_set(e, VF_ERR_INVALID, "camera: up vector is zero");
    vf_status s = check_fov(fov_deg, e);
    if (s != VF_OK)
        return s;
    norm3(f);
    memcpy(c->eye, eye, sizeof c->eye);
    basis_from(c, f, up);
    c->fov_y = fov_deg * PI / 180.0;
    c->near_m = CAMERA_DEFAULT_NEAR;
    c->far_m = CAMERA_DEFAULT_FAR;
    return VF_OK;
}

vf_status camera_from_angles(camera *c, const double eye[3], double yaw_deg, double pitch_deg,
                             double roll_deg, double fov_deg, vf_err *e)
{
    if (!finite3(eye) || !isfinite(yaw_deg) || !isfinite(pitch_deg) || !isfinite(roll_deg))
        return err_set(e, VF_ERR_INVALID, "camera: eye and angles must be finite numbers");
    if (pitch_deg < -90.0 || pitch_deg > 90.0)
        return err_set(e, VF_ERR_INVALID, "camera: pitch %g degrees (want -90..90)", pitch_deg);
    vf_status s = check_fov(fov_deg, e);
    if (s != VF_OK)
        return s;
    double y = yaw_deg * PI / 180.0, p = pitch_deg * PI / 180.0, r = roll_deg * PI / 180.0;
    /* Unrolled basis: fwd from yaw/pitch; right is horizontal (yaw + 90). */
    double f[3] = {sin(y) * cos(p), cos(y) * cos(p), sin(p)};
    double r0[3] = {cos(y), -sin(y), 0.0};
    double u0[3];
    cross3(r0, f, u0);
    /* Roll clockwise (as seen from behind): right tilts down. */
    double cr = cos(r), sr = sin(r);
    for (int i = 0; i < 3; i++) {
        c->right[i] = cr * r0[i] - sr * u0[i];
        c->up[i] = sr * r0[i] + cr * u0[i];
    }
    memcpy(c->fwd, f, sizeof c->fwd);
    norm3(c->fwd);
    norm3(c->right);
    norm3(c->up);
    memcpy(c->eye, eye, sizeof c->eye);
    c->fov_y = fov_deg * PI / 180.0;
    c->near_m = CAMERA_DEFAULT_NEAR;
    c->far_m = CAMERA_DEFAULT_FAR;
    return VF_OK;
}

vf_status camera_set_range(camera *c, double near_m, double far_m, vf_err *e)
{
    if (!isfinite(near_m) || !isfinite(far_m) || near_m <= 0.0 || far_m <= near_m)
        return err_set(e, VF_ERR_INVALID, "camera: near %g, far %g (want 0 < near < far)",
                       near_m, far_m);
    c->near_m = near_m;
    c->far_m = far_m;
    return VF_OK;
}

void camera_ray_dir(const camera *c, int w, int h, double px, double py, double dir[3])
{
    double t = tan(c->fov_y * 0.5);
    double sx = (2.0 * px / w - 1.0) * t * ((double)w / h);
    double sy = (1.0 - 2.0 * py / h) * t;
    for (int i = 0; i < 3; i++)
        dir[i] = c->fwd[i] + sx * c->right[i] + sy * c->up[i];
    norm3(dir);
}
