/* camera — a perspective pinhole camera: eye, orthonormal basis, field of view.
 *
 * World units are metres, X east, Y north, Z up. The eye is double so a
 * camera 10^7 m from the origin stays exact; the renderer subtracts the eye
 * from every world position (in double) before going to float.
 *
 * Basis: fwd (view direction), right, up; right = fwd x up, all unit length.
 * Pixel (x, y) of a w x h image (y = 0 the top row; x + 0.5, y + 0.5 its
 * centre) looks along fwd + sx * right + sy * up with
 *   sx = (2 (x + 0.5) / w - 1) * tan(fov_y / 2) * w / h,
 *   sy = (1 - 2 (y + 0.5) / h) * tan(fov_y / 2).
 * near/far are distances along fwd (planes), not along the ray. */
#ifndef VF_CAMERA_H
#define VF_CAMERA_H

#include "err.h"

typedef struct camera {
    double eye[3];
    double fwd[3], right[3], up[3];
    double fov_y;  /* radians, in (0, pi) */
    double near_m; /* > 0 */
    double far_m;  /* > near_m */
} camera;

#define CAMERA_DEFAULT_FOV_DEG 60.0
#define CAMERA_DEFAULT_NEAR 0.1
#define CAMERA_DEFAULT_FAR 1.0e6

/* Camera at eye looking at look, with up as the screen's up hint (it need
 * not be orthogonal to the view). When up is parallel to the view (e.g. the
 * default up 0,0,1 while looking straight down), +Y (north) is used as the
 * hint instead, then +X: looking straight down or up is allowed. Errors
 * (VF_ERR_INVALID, message in e): a non-finite value, eye == look, a zero up,
 * fov not in (0, 180) degrees. near/far are set to the defaults. */
vf_status camera_look_at(camera *c, const double eye[3], const double look[3], const double up[3],
                         double fov_deg, vf_err *e);

/* Camera from heading angles in degrees: yaw clockwise from north (0 looks
 * +Y, 90 looks +X), pitch up from the horizon ([-90, 90]; -90 looks straight
 * down), roll clockwise about the view (the horizon tilts left-down for
 * roll > 0). Same errors as camera_look_at. */
vf_status camera_from_angles(camera *c, const double eye[3], double yaw_deg, double pitch_deg,
                             double roll_deg, double fov_deg, vf_err *e);

/* Sets the clip distances; VF_ERR_INVALID unless 0 < near < far, finite. */
vf_status camera_set_range(camera *c, double near_m, double far_m, vf_err *e);

/* Unit direction (world) through the image point (px, py) in pixel units
 * (pixel centres at x + 0.5). Thread safe, no allocation. */
void camera_ray_dir(const camera *c, int w, int h, double px, double py, double dir[3]);

#endif
