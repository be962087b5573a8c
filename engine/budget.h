/* budget — the frame-time controller: trades accuracy for time to hold a
 * frame budget, and gives quality back when there is headroom.
 *
 * The controller walks a fixed ladder of quality steps (step 0 = the
 * preset's full quality; each higher step lowers resolution scale, lengthens
 * the ray step and biases LOD coarser). Each frame the host reports the
 * frame's time; the controller answers with the step for the next frame.
 *
 * Rules (hysteresis, so it does not oscillate):
 *  - degrade one step when a frame exceeds the budget, or the smoothed time
 *    exceeds 90% of it; at most once every `down_hold` frames (default 3),
 *    so the effect of a change is measured before the next one;
 *  - restore one step only after `up_hold` consecutive frames (default 30)
 *    with the smoothed time under 65% of the budget (the next finer step
 *    must fit);
 *  - a restore that is undone (degraded again within 2 * up_hold frames)
 *    doubles that step's up_hold (up to 64x): the controller learns the
 *    steps that do not fit and stops probing them every second;
 *  - two consecutive frames over 1.5x the budget (a cold start at full
 *    quality, a scene far heavier than the last) jump at once to the finest
 *    step whose predicted time (budget_step_cost: rays ~ res_scale^2, or
 *    the host's own ladder's costs) is 70% of the budget,
 *    instead of one step every down_hold frames; one slow frame alone (a
 *    preempted thread) never jumps.
 *  - the machine's jitter is learnt: the largest recent ratio of a frame's
 *    time to the smoothed time before it (capped at 1.6, decaying towards 1
 *    with a half-life of ~1700 frames, ~29 s at 60 Hz; steady frames only:
 *    not in the first 30 frames or right after a step change). Both rules
 *    above compare smoothed time x jitter, so on a machine where a frame
 *    now and then takes 1.5x its neighbours (a preempted worker), the
 *    controller holds the step whose spikes still fit.
 * Missed deadlines (frame time > budget) are counted, never hidden.
 * No allocation; the struct is the caller's (one per engine / loop). */
#ifndef VF_BUDGET_H
#define VF_BUDGET_H

#include <stdint.h>

#define BUDGET_STEPS 10
/* Room for a host ladder longer than BUDGET_STEPS (max_step + 1 steps with
 * its own cost table: frame.c's ladder with media live). */
#define BUDGET_MAX_STEPS 16

typedef struct budget_knobs {
    float res_scale;  /* render at this fraction of the output size (then upscale) */
    float step_scale; /* ray step multiplier (1 = the preset's step); on swept frames
                         the line spacing multiplier */
    float lod_bias;   /* added to the LOD level the distance asks for */
} budget_knobs;

typedef struct budget {
    double budget_ms;
    double ema_ms;       /* smoothed frame time */
    double jitter;       /* learnt spike factor (>= 1), see above */
    const float *cost;   /* max_step + 1 relative costs of a host's own ladder (step 0 =
                            1), for the jump; NULL (budget_init): res_scale^2 of the
                            ladder below */
    double prev_ms;      /* the last frame's time */
    int step;            /* current ladder step, 0 = best */
    int max_step;        /* BUDGET_STEPS - 1 unless capped; up to BUDGET_MAX_STEPS - 1
                            with a host's cost table of that many steps */
    int down_hold, up_hold;
    int since_change;    /* frames since the last change */
    int good_run;        /* consecutive frames with headroom */
    int last_restored;   /* the step a restore went to (-1 = none) */
    int restored_at;     /* frame count at that restore */
    int hold_mul[BUDGET_MAX_STEPS]; /* learned restore delay per step */
    uint64_t frames, missed, changes;
} budget;

/* Starts a controller for budget_ms (> 0). The step starts at 0. */
void budget_init(budget *b, double budget_ms);

/* Reports one frame's time; returns the step for the next frame. */
int budget_update(budget *b, double frame_ms);

/* The same for a frame whose total_ms includes elastic work the host fits
 * into the slack (inline tile loads): the controller steers by frame_ms
 * (the frame's own work), a miss is counted on total_ms. */
int budget_update_split(budget *b, double frame_ms, double total_ms);

/* The knobs of a ladder step (clamped to the ladder). */
budget_knobs budget_knobs_at(int step);

/* The predicted cost of a step (clamped to the ladder: BUDGET_STEPS, or a
 * host table's max_step + 1 steps) relative to step 0: b->cost's, or
 * res_scale^2 of budget_knobs_at. */
double budget_step_cost(const budget *b, int step);

/* The budget ladder of swept frames (resident mode and streamed tiles with
 * their own sweep grids; frame.c): the sweep's line spacing (times the
 * preset's) and refinement tolerance (at least) first, at full resolution,
 * then resolution as on the ladder above. Its cost model (sweep_cost, the
 * controller's jumps and the cold-start calibration): res^2 x
 * spacing^-0.7, fitted to 2 px lines costing 0.61 of 1 px on the bench
 * terrain (callgrind instructions per 1280x720 frame, every line walked);
 * the tolerance's saving is left out (conservative). */
typedef struct sweep_step {
    float res_scale, spacing;
    int tol;
} sweep_step;
extern const sweep_step sweep_ladder[BUDGET_STEPS];

/* The sweep ladder's relative costs (for budget.cost). */
void sweep_cost(float cost[BUDGET_STEPS]);

#endif
