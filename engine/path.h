/* path — a camera path: keyframes of position + orientation, flown along a
 * Catmull-Rom spline at constant speed (parametrised by arc length).
 *
 * Path file (text, one directive per line, '#' starts a comment):
 *   speed S        metres per second along the path (default 100)
 *   duration T     seconds for the whole path (overrides speed)
 *   loop           closed path: the last key joins the first
 *   pitch D        degrees added to the pitch of keys without angles
 *                  (look down along the path with a negative value)
 *   relative       key positions are fractions of the terrain: X = x * W,
 *                  Y = y * H, Z = hmax + z * max(W, H) (see path_resolve)
 *   key X Y Z [YAW PITCH ROLL]
 *                  a keyframe, metres (X east, Y north, Z up). Angles in
 *                  degrees: yaw 0 = north (+Y), 90 = east; pitch up > 0;
 *                  roll right-wing-down > 0. Without angles the camera looks
 *                  along the path (tangent), level.
 * At least two keys. The path lives in the arena given to path_parse; it is
 * immutable afterwards, so path_eval may be called from any thread. */
#ifndef VF_PATH_H
#define VF_PATH_H

#include <stddef.h>

#include "arena.h"

#define PATH_MAX_KEYS 4096
#define PATH_SAMPLES 32 /* arc-length samples per segment */

typedef struct path_key {
    double pos[3];
    double ang[3]; /* yaw, pitch, roll in degrees */
    int oriented;  /* 0: follow the tangent */
} path_key;

typedef struct path {
    int nkeys;
    int loop;
    int relative;
    int all_oriented; /* every key has angles */
    double speed;     /* m/s, after path_resolve */
    double duration;  /* s, 0 unless given */
    double tangent_pitch; /* degrees, for keys without angles */
    path_key *keys;
    double *arclen;   /* cumulative length at each sample: nseg*PATH_SAMPLES+1 */
    int nseg;
    double length;
} path;

/* A camera pose: eye position and an orthonormal frame (forward, right, up). */
typedef struct path_pose {
    double eye[3];
    double fwd[3], right[3], up[3];
} path_pose;

/* Parses text[0..len) into *out, allocating keys from a. Errors name the
 * line: "line 7: expected 3 or 6 numbers after 'key'". Does not build the
 * arc-length table: call path_resolve next. */
vf_status path_parse(arena *a, const char *text, size_t len, path *out, vf_err *e);

/* Maps relative keys onto a terrain of W x H metres whose highest point is
 * hmax (no-op for absolute paths), then builds the arc-length table from a.
 * Fails with VF_ERR_RANGE on a path of zero length. */
vf_status path_resolve(arena *a, path *p, double w, double h, double hmax, vf_err *e);

/* The pose at distance s along the path (wrapped when looping, clamped
 * otherwise). Thread safe; no allocation. */
void path_eval(const path *p, double s, path_pose *out);

/* The pose at time t seconds (distance = speed * t). */
void path_at_time(const path *p, double t, path_pose *out);

/* The simulated time of fixed-rate frame n: n / fps, computed from the
 * frame count, never accumulated (summing 1/fps drifts: after 10^6 frames
 * at 60 Hz the sum is off by ~1e-8 s and grows with n). */
static inline double path_frame_time(unsigned long long n, double fps)
{
    return (double)n / fps;
}

/* Orientation frame from yaw/pitch/roll in degrees (see the file format). */
void path_frame_from_angles(double yaw, double pitch, double roll, path_pose *out);

#endif
