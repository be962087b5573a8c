/* fly_rig — the generated terrain pack and the engine set-up shared by the
 * flythrough suites (test_fly, test_fly_sweep): rolling hills of 10 m posts
 * packed in memory, an engine over a malloc'ed block. Header-only (static
 * inline), so each suite takes what it uses. */
#ifndef VF_TEST_FLY_RIG_H
#define VF_TEST_FLY_RIG_H

#include <check.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#include "pack.h"
#include "packer.h"
#include "vfly.h"

/* packer_build's source: heights around 300 m, green-dominant colours
 * (terrain G > B, the sky is blue). user: an int (may be NULL); non-zero
 * leaves the south-west level-0 tile all void. */
static inline void fly_rig_synth(void *user, const pack_info *p, unsigned l, uint32_t tx,
                                 uint32_t ty, float *h, uint8_t *rgb)
{
    int void_tile = user && *(const int *)user;
    uint32_t S = p->side;
    for (uint32_t r = 0; r < S; r++)
        for (uint32_t c = 0; c < S; c++) {
            int64_t i, js;
            int in = pack_rec_post(p, l, tx, ty, r, c, &i, &js);
            size_t o = (size_t)r * S + c;
            double x = ((double)i + 0.5) * (1 << l), y = ((double)js + 0.5) * (1 << l);
            int hole = void_tile && l == 0 && i < (int64_t)p->tile && js < (int64_t)p->tile;
            h[o] = !in || hole
                       ? NAN
                       : (float)(300 + 80 * sin(x * 0.02) * cos(y * 0.017) + 20 * sin(x * 0.11));
            rgb[3 * o] = (uint8_t)(80 + 60 * sin(x * 0.01));
            rgb[3 * o + 1] = 140;
            rgb[3 * o + 2] = 70;
        }
}

/* A generated pack in memory: side x side posts of 10 m in tiles of
 * `tile`; void_tile: see fly_rig_synth. The caller frees the returned buf. */
static inline packer_mem fly_rig_pack(uint32_t side, uint32_t tile, int void_tile, pack_info *pi)
{
    /* static: still reachable (LeakSanitizer) if an assertion ends the test */
    static unsigned char *scratch;
    size_t sb = 64u << 20;
    scratch = malloc(sb);
    ck_assert_ptr_nonnull(scratch);
    arena a;
    arena_init(&a, scratch, sb, "gen");
    vf_err e;
    ck_assert_int_eq(pack_plan(pi, side, side, tile, 1, 10, 10, PACK_DEFAULT_SIGMA, &e), VF_OK);
    packer_mem m = {malloc(pi->file_bytes), pi->file_bytes};
    ck_assert_int_eq(packer_build(pi, fly_rig_synth, &void_tile, packer_mem_write, &m, &a, 0, &e),
                     VF_OK);
    free(scratch);
    return m;
}

/* An engine over a new block of `bytes` (*mem, malloc'ed: the caller frees
 * it after vf_engine_destroy) with `threads` workers at quality q. */
static inline vf_engine *fly_rig_engine(void **mem, size_t bytes, int threads, vf_quality q)
{
    *mem = malloc(bytes);
    ck_assert_ptr_nonnull(*mem);
    vf_config cfg = {.memory = *mem, .memory_size = bytes, .threads = threads, .quality = q};
    vf_engine *e;
    ck_assert_int_eq(vf_engine_create(&cfg, &e), VF_OK);
    return e;
}

#endif
