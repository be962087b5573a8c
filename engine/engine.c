/* engine — the vf_engine handle: one arena, one pool, the last error.
 *
 * The engine struct is the first thing pushed into the caller's block, so an
 * engine needs no memory beyond it. Later modules (scene, streaming, frame)
 * hang their state off this struct, each carving a named sub-arena at start. */
#include "engine_internal.h"
#include "media.h"

#include <string.h>

vf_status vf_engine_create(const vf_config *cfg, vf_engine **out)
{
    if (!out)
        return VF_ERR_INVALID;
    *out = NULL;
    if (!cfg || !cfg->memory || cfg->memory_size < ENGINE_MIN_MEMORY)
        return VF_ERR_INVALID;
    if (cfg->threads < -1 || cfg->threads > 256 || (unsigned)cfg->quality >= VF_QUALITY_COUNT ||
        cfg->pin_threads < 0 || cfg->pin_threads > 1)
        return VF_ERR_INVALID;
    arena root;
    arena_init(&root, cfg->memory, cfg->memory_size, "engine");
    vf_engine *e = arena_push_zero(&root, sizeof *e, 64);
    if (!e)
        return VF_ERR_NOMEM;
    e->root = root; /* the engine now owns the arena, including itself */
    e->cfg = *cfg;
    int threads = cfg->threads;
    if (threads == -1) {
        threads = engine_default_threads();
    }
    vf_err err;
    err_clear(&err);
    if (pool_create(&e->root, threads, &e->pool, &err) != VF_OK) {
        return err.code;
    }
    if (cfg->pin_threads == 1)
        pool_pin(e->pool);
    *out = e;
    return VF_OK;
}

void vf_engine_destroy(vf_engine *e)
{
    if (!e)
        return;
    frame_shutdown(e);
    media_shutdown(e);
    pool_destroy(e->pool);
}

const char *vf_engine_error(const vf_engine *e) { return e ? e->err.msg : ""; }
size_t vf_engine_arena_used(const vf_engine *e) { return e->root.used; }
size_t vf_engine_arena_high(const vf_engine *e) { return e->root.high; }
