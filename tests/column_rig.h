/* column_rig — the Comanche-style "voxel space" column renderer the benches
 * compare against (bench_render, bench_terrain): per screen column, front to
 * back over a heightfield with a y-buffer, one colour per post, no
 * filtering. Header-only (static inline), run as pool jobs of one column. */
#ifndef VF_TEST_COLUMN_RIG_H
#define VF_TEST_COLUMN_RIG_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

/* A post grid: w x h heights (m), row J from the south, sx, sy metres
 * apart, and each post's top-voxel colour (R | G << 8 | B << 16). */
typedef struct colmap {
    const float *hgt;
    const uint32_t *col;
    int w, h;
    double sx, sy;
} colmap;

/* One frame: the camera (eye in metres; yaw from north, pitch, vertical
 * fov, radians), the w x h RGB8 image, the far distance and the first
 * march step (metres; it grows 0.4 % a step). */
typedef struct column_ctx {
    const colmap *t;
    double eye[3], yaw, pitch, fov;
    int w, h;
    uint8_t *img;
    double far_m, step_m;
} column_ctx;

static inline void column_job(void *cv, uint32_t xcol, uint32_t worker)
{
    (void)worker;
    column_ctx *c = cv;
    const colmap *t = c->t;
    double tx = tan(c->fov * 0.5) * c->w / c->h;
    double sxn = (2.0 * (xcol + 0.5) / c->w - 1.0) * tx;
    double fx = sin(c->yaw), fy = cos(c->yaw), rx = cos(c->yaw), ry = -sin(c->yaw);
    double dx = fx + sxn * rx, dy = fy + sxn * ry; /* per metre of depth */
    double focal = (c->h * 0.5) / tan(c->fov * 0.5);
    double horizon = c->h * 0.5 + tan(c->pitch) * focal;
    int ybuf = c->h; /* lowest drawn row + 1 (rows grow downwards) */
    double step = c->step_m;
    for (double z = 1.0; z < c->far_m && ybuf > 0; z += step, step *= 1.004) {
        double px = c->eye[0] + dx * z, py = c->eye[1] + dy * z;
        int I = (int)(px / t->sx), J = (int)(py / t->sy);
        if (px < 0 || py < 0 || I >= t->w || J >= t->h)
            continue;
        size_t at = (size_t)J * t->w + I;
        double ys = (c->eye[2] - t->hgt[at]) / z * focal + horizon;
        int y = ys < 0 ? 0 : (int)ys;
        if (y >= ybuf)
            continue;
        uint32_t col = t->col[at];
        for (int r = y; r < ybuf; r++) {
            uint8_t *o = c->img + ((size_t)r * c->w + xcol) * 3;
            o[0] = col & 255, o[1] = (col >> 8) & 255, o[2] = (col >> 16) & 255;
        }
        ybuf = y;
    }
    for (int r = 0; r < ybuf; r++) {
        uint8_t *o = c->img + ((size_t)r * c->w + xcol) * 3;
        o[0] = 180, o[1] = 200, o[2] = 230;
    }
}

#endif
