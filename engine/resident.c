/* resident — resident mode: pin the finest level, build its sweep grid,
 * calibrate the first frame's ladder step (see resident.h). */
#include "resident.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "camera.h"
#include "offline.h"
#include "plat.h"

/* Resident mode: pins the finest level, builds its sweep grid. On any
 * refusal the arena is rewound, nothing stays pinned and why says why:
 * the streamed path renders the frames. */
int resident_setup(stream *st, arena *a, int max_w, int max_h, scene *rscene, surface_map **rhf,
                   render_sweep **rsweep, char why[160])
{
    arena_mark m = arena_get_mark(a);
    vf_err re;
    err_clear(&re);
    surface_map *hf = NULL;
    vf_status s = stream_pin_level(st, a, 0, rscene, &hf, &re);
    if (s == VF_OK && !hf)
        s = err_set(&re, VF_ERR_UNSUPPORTED, "no surface maps");
    if (s == VF_OK)
        s = render_paths_build(a, NULL, rscene, 0, hf, 1,
                               render_sweep_sub_for(rscene, max_w, max_h), &hf, rsweep, &re);
    if (s == VF_OK) {
        *rhf = hf;
        why[0] = 0;
        return 1;
    }
    stream_unpin_level(st);
    arena_rewind(a, m);
    memset(rscene, 0, sizeof *rscene);
    *rsweep = NULL;
    snprintf(why, 160, "%s: %.120s", vf_status_str(s), re.msg);
    return 0;
}


/* Resident mode's calibration (at load): one untimed frame touches the
 * sweep's sample buffer (its first-touch page faults would land in the
 * first frame), then CALIB_VIEWS frames at max_w x max_h from the middle of
 * each terrain edge, above the highest point by 3 % of the longer side,
 * looking across and 14 degrees down (the bundled path's attitude); the
 * slowest sets calib_ms. The first frame starts at the finest ladder step
 * predicted (the sweep ladder's cost model, sweep_cost) to fit
 * CALIB_TARGET x its budget, instead of missing its way down from step 0. */
#define CALIB_VIEWS 4
#define CALIB_TARGET 0.7

double resident_calibrate(const pack_info *pi, vf_quality q, render_ctx *rc, pool *p,
                          const scene *rscene, const surface_map *rhf, const render_sweep *rsweep,
                          uint8_t *low, int max_w, int max_h)
{
    double wm = pi->width * pi->spacing_x, hm = pi->height * pi->spacing_y;
    double z = pi->hmax + 0.03 * (wm > hm ? wm : hm), dz = -tan(14 * M_PI / 180);
    render_opts o;
    render_opts_preset(&o, q);
    o.surface = rhf;
    o.sweep = rsweep;
    double worst = 0;
    for (int v = -1; v < CALIB_VIEWS; v++) {
        int k = v < 0 ? 0 : v;
        double ex = k == 0 ? 0.5 : k == 1 ? 0.98 : k == 2 ? 0.5 : 0.02;
        double ey = k == 0 ? 0.02 : k == 1 ? 0.5 : k == 2 ? 0.98 : 0.5;
        double eye[3] = {ex * wm, ey * hm, z};
        double look[3] = {eye[0] + (0.5 - ex), eye[1] + (0.5 - ey), z + dz * 0.5};
        double up[3] = {0, 0, 1};
        camera c;
        vf_err ce;
        if (camera_look_at(&c, eye, look, up, 60, &ce) != VF_OK)
            continue;
        render_stats rs;
        uint64_t t0 = plat_now_ns();
        if (render_frame(rc, p, rscene, &c, &o, low, max_w, max_h, (size_t)max_w * 3, &rs,
                         &ce) != VF_OK)
            continue;
        double ms = (double)(plat_now_ns() - t0) / 1e6;
        if (v >= 0 && ms > worst)
            worst = ms;
    }
    return worst;
}


/* The finest step predicted to render a w x h frame in CALIB_TARGET x
 * budget_ms from the calibration (0 without one). */
int resident_step(double calib_ms, const budget *b, int w, int h, int max_w, int max_h,
                  double budget_ms)
{
    if (!(calib_ms > 0))
        return 0;
    double full = calib_ms * ((double)w * h) / ((double)max_w * max_h);
    int s = 0;
    while (s < BUDGET_STEPS - 1 && full * budget_step_cost(b, s) > CALIB_TARGET * budget_ms)
        s++;
    return s;
}
