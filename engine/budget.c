/* budget — quality ladder and the hysteresis controller (see budget.h).
 *
 * The ladder is ordered by cost: every step is cheaper than the one before
 * it on every knob, so "degrade" always saves time. Resolution goes first
 * because its cost is the most predictable (rays ~ scale^2); the step size
 * and the LOD bias follow. The last steps trade resolution only. */
#include "budget.h"

#include <math.h>
#include <string.h>

static const budget_knobs ladder[BUDGET_STEPS] = {
    {1.00f, 1.00f, 0.0f}, {0.85f, 1.00f, 0.0f}, {0.75f, 1.25f, 0.0f}, {0.65f, 1.25f, 0.5f},
    {0.55f, 1.50f, 0.5f}, {0.50f, 1.75f, 1.0f}, {0.40f, 2.00f, 1.0f}, {0.33f, 2.50f, 1.5f},
    /* Resolution is the knob that still buys time once the renderer samples
     * a fixed lattice (step size changes its cost by only a few percent), so
     * the cheapest steps go further down in resolution. */
    {0.25f, 2.50f, 2.0f}, {0.20f, 2.50f, 2.0f},
};

#define EMA_ALPHA 0.25
#define DOWN_FRACTION 0.90
#define UP_FRACTION 0.65
#define MAX_HOLD_MUL 64
#define JUMP_OVER 1.5   /* two frames over this x budget jump */
#define JUMP_TARGET 0.7 /* to the step predicted at this x budget */
#define JITTER_CAP 1.6
#define JITTER_DECAY 0.9996 /* per frame, of jitter - 1 */
#define JITTER_WARMUP 30
#define JITTER_DOWN 0.97 /* smoothed x jitter over this x budget: degrade */
#define JITTER_UP 0.72   /* and under this: restore (the finer step ~1.3x) */

budget_knobs budget_knobs_at(int step)
{
    step = step < 0 ? 0 : step >= BUDGET_STEPS ? BUDGET_STEPS - 1 : step;
    return ladder[step];
}

void budget_init(budget *b, double budget_ms)
{
    memset(b, 0, sizeof *b);
    b->budget_ms = budget_ms > 0 ? budget_ms : 1000.0 / 60.0;
    b->max_step = BUDGET_STEPS - 1;
    b->down_hold = 3;
    b->up_hold = 30;
    b->last_restored = -1;
    b->jitter = 1.0;
    for (int i = 0; i < BUDGET_MAX_STEPS; i++)
        b->hold_mul[i] = 1;
}

double budget_step_cost(const budget *b, int step)
{
    /* a host's table may run past BUDGET_STEPS (max_step says how far) */
    int top = b->cost && b->max_step > BUDGET_STEPS - 1 ? b->max_step : BUDGET_STEPS - 1;
    top = top >= BUDGET_MAX_STEPS ? BUDGET_MAX_STEPS - 1 : top;
    step = step < 0 ? 0 : step > top ? top : step;
    if (b->cost)
        return b->cost[step];
    return (double)ladder[step].res_scale * ladder[step].res_scale;
}

/* The finest step after `from` whose predicted time is JUMP_TARGET x the
 * budget, from a frame of ms at `from` (budget_step_cost). */
static int jump_step(const budget *b, int from, double ms)
{
    double c0 = budget_step_cost(b, from);
    int s = from + 1;
    while (s < b->max_step && ms * budget_step_cost(b, s) / c0 > JUMP_TARGET * b->budget_ms)
        s++;
    return s;
}

int budget_update(budget *b, double ms) { return budget_update_split(b, ms, ms); }

int budget_update_split(budget *b, double ms, double total_ms)
{
    b->frames++;
    if (total_ms > b->budget_ms)
        b->missed++;
    b->jitter = 1.0 + (b->jitter - 1.0) * JITTER_DECAY;
    if (b->frames > JITTER_WARMUP && b->since_change >= 2 && b->ema_ms > 0 && ms > b->ema_ms) {
        double r = ms / b->ema_ms;
        r = r < JITTER_CAP ? r : JITTER_CAP;
        b->jitter = r > b->jitter ? r : b->jitter;
    }
    b->ema_ms = b->frames == 1 ? ms : b->ema_ms + EMA_ALPHA * (ms - b->ema_ms);
    b->since_change++;
    double prev = b->prev_ms;
    b->prev_ms = ms;
    if (b->frames > 1 && ms > JUMP_OVER * b->budget_ms && prev > JUMP_OVER * b->budget_ms &&
        b->step < b->max_step) {
        b->step = jump_step(b, b->step, ms < prev ? ms : prev);
        b->since_change = 0;
        b->good_run = 0;
        b->changes++;
        b->ema_ms = ms;
        b->prev_ms = 0; /* the next jump needs two frames at the new step */
        return b->step;
    }
    int over = ms > b->budget_ms || b->ema_ms > DOWN_FRACTION * b->budget_ms ||
               b->ema_ms * b->jitter > JITTER_DOWN * b->budget_ms;
    if (over) {
        b->good_run = 0;
        if (b->step < b->max_step && b->since_change >= b->down_hold) {
            /* undoing a recent restore: that finer step does not fit */
            if (b->last_restored == b->step &&
                b->frames - (uint64_t)b->restored_at < (uint64_t)(2 * b->up_hold) &&
                b->hold_mul[b->step] < MAX_HOLD_MUL)
                b->hold_mul[b->step] *= 2;
            b->step++;
            b->since_change = 0;
            b->changes++;
            /* the old smoothed time described the costlier step */
            b->ema_ms = ms;
        }
        return b->step;
    }
    if (b->ema_ms < UP_FRACTION * b->budget_ms &&
        b->ema_ms * b->jitter < JITTER_UP * b->budget_ms)
        b->good_run++;
    else
        b->good_run = 0;
    if (b->step > 0 && b->good_run >= b->up_hold * b->hold_mul[b->step - 1]) {
        b->step--;
        b->since_change = 0;
        b->good_run = 0;
        b->changes++;
        b->last_restored = b->step;
        b->restored_at = (int)b->frames;
    }
    return b->step;
}

/* The sweep ladder (budget.h): the line spacing and the refinement
 * tolerance go first, at full resolution, where no upscale is paid. */
const sweep_step sweep_ladder[BUDGET_STEPS] = {
    {1.00f, 1.0f, 0},  {1.00f, 1.5f, 0},  {1.00f, 2.0f, 0},  {1.00f, 2.5f, 12}, {0.85f, 2.0f, 12},
    {0.75f, 2.0f, 12}, {0.65f, 2.0f, 12}, {0.50f, 2.0f, 16}, {0.33f, 2.0f, 16}, {0.20f, 2.0f, 16},
};

void sweep_cost(float cost[BUDGET_STEPS])
{
    for (int s = 0; s < BUDGET_STEPS; s++)
        cost[s] = sweep_ladder[s].res_scale * sweep_ladder[s].res_scale *
                  powf(sweep_ladder[s].spacing, -0.7f);
}
