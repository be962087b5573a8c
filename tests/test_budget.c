/* Suite: budget — the controller holds a budget on a synthetic cost model,
 * restores quality with headroom, does not oscillate, counts every miss;
 * and the engine's frames follow it on the platform's clock alone.
 *
 * This suite is linked with the null platform (platform/plat_null.c,
 * Makefile NULL_PLAT_TESTS): its clock is the one the test sets and steps,
 * so no result here depends on the host's speed or load. */
#include <check.h>
#include <stdlib.h>
#include <string.h>

#include "budget.h"
#include "fly_rig.h"
#include "plat.h"
#include "testutil.h"

/* A frame's cost at a step: base ms scaled by the knobs (rays ~ res^2,
 * samples ~ 1/step), plus deterministic noise of +-noise_frac. */
static double cost(double base, int step, uint64_t *rng, double noise_frac)
{
    budget_knobs k = budget_knobs_at(step);
    double c = base * k.res_scale * k.res_scale / k.step_scale;
    double u = (double)(test_rand(rng) >> 11) / (double)(1ull << 53);
    return c * (1 + noise_frac * (2 * u - 1));
}

START_TEST(ladder_is_monotone)
{
    for (int s = 1; s < BUDGET_STEPS; s++) {
        budget_knobs a = budget_knobs_at(s - 1), b = budget_knobs_at(s);
        ck_assert(b.res_scale <= a.res_scale);
        ck_assert(b.step_scale >= a.step_scale);
        ck_assert(b.lod_bias >= a.lod_bias);
        ck_assert(b.res_scale * b.res_scale / b.step_scale <
                  a.res_scale * a.res_scale / a.step_scale);
    }
    ck_assert_float_eq(budget_knobs_at(-4).res_scale, 1.0f);
    ck_assert_float_eq(budget_knobs_at(99).res_scale, budget_knobs_at(BUDGET_STEPS - 1).res_scale);
}
END_TEST

START_TEST(fits_when_cheap)
{
    budget b;
    budget_init(&b, 16.0);
    for (int i = 0; i < 500; i++)
        ck_assert_int_eq(budget_update(&b, 5.0), 0);
    ck_assert_uint_eq(b.missed, 0);
    ck_assert_uint_eq(b.changes, 0);
}
END_TEST

START_TEST(degrades_to_hold_budget_then_settles)
{
    budget b;
    budget_init(&b, 16.0);
    uint64_t rng = 7;
    int step = 0;
    uint64_t misses_late = 0, changes_mid = 0;
    for (int i = 0; i < 3000; i++) {
        double ms = cost(40.0, step, &rng, 0.05); /* full quality costs 2.5x the budget */
        if (i >= 300 && ms > 16.0)
            misses_late++;
        if (i == 300)
            changes_mid = b.changes;
        step = budget_update(&b, ms);
    }
    /* 40 * res^2/step <= 16 * 0.9 first holds at step 4 (40*0.3025/1.5 = 8.1) or 3 */
    ck_assert_int_ge(step, 3);
    ck_assert_int_le(step, 5);
    ck_assert_uint_eq(misses_late, 0);
    /* settled: at most a few learned probes after the first 300 frames */
    ck_assert_msg(b.changes - changes_mid <= 12, "%llu changes after settling",
                  (unsigned long long)(b.changes - changes_mid));
    ck_assert_uint_gt(b.missed, 0); /* the first frames did miss, and are counted */
}
END_TEST

START_TEST(restores_when_load_drops)
{
    budget b;
    budget_init(&b, 16.0);
    uint64_t rng = 1;
    int step = 0;
    for (int i = 0; i < 200; i++)
        step = budget_update(&b, cost(50.0, step, &rng, 0.02));
    ck_assert_int_gt(step, 3);
    for (int i = 0; i < 2000; i++)
        step = budget_update(&b, cost(6.0, step, &rng, 0.02));
    ck_assert_int_eq(step, 0); /* the light scene fits at full quality */
}
END_TEST

START_TEST(no_oscillation_at_a_boundary)
{
    /* Step 0 costs just over the budget, step 1 comfortably under. A naive
     * controller flips every few frames; this one learns and backs off. */
    budget b;
    budget_init(&b, 16.0);
    int step = 0, flips = 0, prev = 0;
    uint64_t misses = 0;
    for (int i = 0; i < 6000; i++) {
        double ms = step == 0 ? 17.0 : 9.0;
        misses += ms > 16.0;
        step = budget_update(&b, ms);
        flips += step != prev;
        prev = step;
    }
    ck_assert_msg(flips < 30, "%d changes in 6000 frames", flips);
    ck_assert_uint_eq(b.missed, misses);
    ck_assert_uint_lt(misses, 60); /* 1% of frames */
}
END_TEST

/* A machine that now and then preempts a worker: every 150th frame takes
 * 1.45x its neighbours. Step 1 (12 ms steady) fits the budget but its
 * spikes (17.4 ms) do not; step 2 (10 ms, spikes 14.5 ms) fits both. The
 * controller learns the jitter from the first spikes and holds a step
 * whose spikes fit: after the first 1000 frames no frame misses. Without
 * spikes the same costs settle at step 1 (the jitter stays near 1). */
START_TEST(learns_jitter)
{
    static const double steady[4] = {17.0, 12.0, 10.0, 8.0};
    for (int spikes = 0; spikes <= 1; spikes++) {
        budget b;
        budget_init(&b, 16.667);
        int step = 0;
        uint64_t late = 0;
        int at1 = 0;
        for (int i = 0; i < 6000; i++) {
            double ms = steady[step < 3 ? step : 3];
            if (spikes && i % 150 == 149)
                ms *= 1.45;
            if (i >= 1000) {
                late += ms > 16.667;
                at1 += step == 1;
            }
            step = budget_update(&b, ms);
        }
        if (spikes) {
            ck_assert_msg(late == 0, "%llu misses after learning the jitter",
                          (unsigned long long)late);
            ck_assert_msg(b.jitter > 1.3 && b.jitter <= 1.6, "jitter %g", b.jitter);
        } else {
            ck_assert_msg(at1 >= 4900, "steady: %d of 5000 late frames at step 1", at1);
            ck_assert_msg(b.jitter < 1.05, "steady jitter %g", b.jitter);
        }
    }
}
END_TEST

/* A host's own ladder costs (budget.cost) decide where a jump lands: two
 * frames of 40 ms against 16 jump to the finest step predicted at 0.7 x
 * 16 = 11.2 ms: step 5 on the generic res^2 model (40 x 0.25 = 10), step 2
 * with costs 1, .5, .25, ... (40 x .25 = 10). */
START_TEST(host_costs_guide_the_jump)
{
    static const float cost[BUDGET_STEPS] = {1.0f,  0.5f,  0.25f,  0.12f,  0.06f,
                                             0.03f, 0.02f, 0.01f, 0.005f, 0.002f};
    for (int own = 0; own <= 1; own++) {
        budget b;
        budget_init(&b, 16.0);
        ck_assert_ptr_null(b.cost);
        if (own)
            b.cost = cost;
        budget_update(&b, 40.0);
        int step = budget_update(&b, 40.0);
        ck_assert_int_eq(step, own ? 2 : 5);
        ck_assert(budget_step_cost(&b, -3) == budget_step_cost(&b, 0));
        ck_assert(budget_step_cost(&b, 99) == budget_step_cost(&b, BUDGET_STEPS - 1));
    }
}
END_TEST

/* A host ladder longer than BUDGET_STEPS (frame.c's with media live: 12
 * steps): with max_step raised and a cost table that long, a hopeless
 * budget walks to its last step, and the cost clamps there. */
START_TEST(host_ladder_longer_than_the_default)
{
    float cost[BUDGET_MAX_STEPS];
    for (int s = 0; s < BUDGET_MAX_STEPS; s++)
        cost[s] = 1.0f / (float)(1 << (s < 12 ? s : 11));
    budget b;
    budget_init(&b, 16.0);
    b.cost = cost;
    b.max_step = 11;
    int step = 0;
    for (int i = 0; i < 200; i++)
        step = budget_update(&b, 100.0);
    ck_assert_int_eq(step, 11);
    ck_assert(budget_step_cost(&b, 99) == cost[11]);
    ck_assert(budget_step_cost(&b, 10) == cost[10]);
    /* the default ladder still clamps at BUDGET_STEPS - 1 */
    b.cost = NULL;
    ck_assert(budget_step_cost(&b, 11) == budget_step_cost(&b, BUDGET_STEPS - 1));
}
END_TEST

/* Elastic work in the slack (inline loads) does not push quality down:
 * steering by the frame's own 5 ms while the whole frame takes 13 ms keeps
 * step 0; a whole frame over the budget is a miss all the same. The same
 * totals through budget_update step down. */
START_TEST(elastic_work_does_not_degrade)
{
    budget b, plain;
    budget_init(&b, 16.0);
    budget_init(&plain, 16.0);
    for (int i = 0; i < 600; i++) {
        double own = 5.0 + (i % 7) * 0.1, total = i % 100 == 50 ? 17.0 : 13.0;
        budget_update_split(&b, own, total);
        budget_update(&plain, total);
    }
    ck_assert_int_eq(b.step, 0);
    ck_assert_uint_eq(b.changes, 0);
    ck_assert_uint_eq(b.missed, 6);
    ck_assert_int_gt(plain.step, 0);
    ck_assert_uint_eq(plain.missed, 6);
}
END_TEST

START_TEST(every_miss_counted)
{
    budget b;
    budget_init(&b, 10.0);
    double t[] = {5, 11, 10, 10.001, 30, 2};
    for (int i = 0; i < 6; i++)
        budget_update(&b, t[i]);
    ck_assert_uint_eq(b.missed, 3);
    ck_assert_uint_eq(b.frames, 6);
}
END_TEST

/* The pack of the engine tests, read through the null platform's files. */
static vf_status null_read(void *user, uint64_t off, void *buf, size_t len)
{
    vf_err e;
    return plat_read_at(*(const int *)user, off, buf, len, &e);
}

#define FW 96
#define FH 64
#define FRAMES 50
#define PHASE_A 10 /* frames at the first budget */

typedef struct flight_log {
    double ms[FRAMES];
    int step[FRAMES];
    uint64_t missed;
} flight_log;

/* FRAMES streamed frames (inline loads, jobs inline) over the rig's pack
 * with the null clock advancing tick_ns at every read: the first PHASE_A at
 * budget_a ms, the rest at budget_b. */
static void fly(uint64_t tick_ns, double budget_a, double budget_b, flight_log *log)
{
    static packer_mem m;
    static pack_info pi;
    if (!m.buf)
        m = fly_rig_pack(256, 32, 0, &pi);
    plat_null_reset();
    ck_assert_int_eq(plat_null_file_add("mem/rig.vfp", m.buf, (size_t)m.size), VF_OK);
    int fd = plat_null_file_fd("mem/rig.vfp");
    ck_assert_int_ge(fd, 0);
    plat_null_clock(1000000000ull, tick_ns);
    void *mem;
    vf_engine *e = fly_rig_engine(&mem, 32u << 20, 0, VF_QUALITY_FAST);
    vf_pack_desc pd = {.read = null_read, .user = &fd, .loaders = 0, .max_width = FW,
                       .max_height = FH, .flags = VF_PACK_NO_RESIDENT};
    ck_assert_msg(vf_engine_load_pack(e, &pd) == VF_OK, "%s", vf_engine_error(e));
    static uint8_t px[FW * FH * 3];
    vf_framebuffer fb = {px, FW, FH, FW * 3};
    vf_frame_stats st;
    for (int f = 0; f < FRAMES; f++) {
        double eye[3] = {800 + 20.0 * f, 600, 450}, fwd[3] = {0.2, 1, -0.4}, up[3] = {0, 0, 1};
        ck_assert_int_eq(vf_engine_set_camera(e, eye, fwd, up, 60, NULL), VF_OK);
        ck_assert_int_eq(vf_engine_frame(e, &fb, f < PHASE_A ? budget_a : budget_b, &st),
                         VF_OK);
        log->ms[f] = st.ms;
        log->step[f] = st.quality_step;
    }
    log->missed = st.frames_missed;
    vf_engine_destroy(e);
    free(mem);
}

/* On a clock that stands still, frames take no time: a budget of 1 us is
 * met by every frame at full quality (on the host's clock every one of
 * them would miss). On a clock that moves 2 ms at every read, frames take
 * whole multiples of 2 ms: a 1 us budget is missed by every frame and
 * sends the ladder down, a generous one then restores it (a step per 30
 * good frames); two flights give the same times and steps to the bit. */
START_TEST(engine_frames_follow_the_platform_clock)
{
    static flight_log still, a, b;
    fly(0, 1e-3, 1e-3, &still);
    for (int f = 0; f < FRAMES; f++) {
        ck_assert_double_eq(still.ms[f], 0.0);
        ck_assert_int_eq(still.step[f], 0);
    }
    ck_assert_uint_eq(still.missed, 0);
    fly(2000000, 1e-3, 1e6, &a);
    fly(2000000, 1e-3, 1e6, &b);
    ck_assert_mem_eq(a.ms, b.ms, sizeof a.ms);
    ck_assert_mem_eq(a.step, b.step, sizeof a.step);
    ck_assert_uint_eq(a.missed, PHASE_A);
    int deepest = 0;
    for (int f = 0; f < FRAMES; f++) {
        double q = a.ms[f] / 2.0;
        ck_assert_msg(q >= 1 && q == (double)(long)q, "frame %d: %g ms", f, a.ms[f]);
        if (f < PHASE_A && a.step[f] > deepest)
            deepest = a.step[f];
    }
    ck_assert_msg(deepest >= BUDGET_STEPS / 2, "ladder reached step %d", deepest);
    ck_assert_msg(a.step[FRAMES - 1] < deepest, "step %d after %d good frames (from %d)",
                  a.step[FRAMES - 1], FRAMES - PHASE_A, deepest);
    plat_null_reset();
}
END_TEST

int main(void)
{
    Suite *s = suite_create("budget");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, ladder_is_monotone);
    tcase_add_test(tc, fits_when_cheap);
    tcase_add_test(tc, degrades_to_hold_budget_then_settles);
    tcase_add_test(tc, restores_when_load_drops);
    tcase_add_test(tc, no_oscillation_at_a_boundary);
    tcase_add_test(tc, learns_jitter);
    tcase_add_test(tc, host_costs_guide_the_jump);
    tcase_add_test(tc, every_miss_counted);
    tcase_add_test(tc, elastic_work_does_not_degrade);
    tcase_add_test(tc, host_ladder_longer_than_the_default);
    suite_add_tcase(s, tc);
    TCase *te = tcase_create("engine");
    tcase_set_timeout(te, 60);
    tcase_add_test(te, engine_frames_follow_the_platform_clock);
    suite_add_tcase(s, te);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
