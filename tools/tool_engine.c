/* tool_engine — engines over tool arenas, rasters, scene files (tool_engine.h). */
#include "tool_engine.h"

#include <stdio.h>
#include <string.h>

#include "cli.h"
#include "engine_internal.h"
#include "plat.h"

int tool_engine_open(arena *a, int workers, const char *cmd, vf_engine **out)
{
    *out = NULL;
    size_t bytes = arena_free_bytes(a);
    bytes = bytes > 128 ? bytes - 128 : 0;
    void *mem = bytes >= ((size_t)1 << 20) ? arena_push(a, bytes, 64) : NULL;
    if (!mem)
        return cli_fail("%s: %s", cmd, a->error[0] ? a->error : "no memory left for the engine");
    vf_config cfg = {.memory = mem, .memory_size = bytes, .threads = workers};
    vf_status s = vf_engine_create(&cfg, out);
    if (s != VF_OK)
        return cli_fail("%s: engine: %s", cmd, vf_status_str(s));
    /* tests: the fault loops reach the engine's pushes too; messages name
     * the command's arena, as when the tools pushed from it directly */
    (*out)->root.name = a->name;
    (*out)->root.fault = a->fault;
    return 0;
}

void tool_engine_close(vf_engine *e) { vf_engine_destroy(e); }

vf_raster tool_raster(const raster *r)
{
    vf_raster v = {.data = r->data, .width = r->width, .height = r->height,
                   .channels = r->channels, .georef = r->g.valid, .geographic = r->g.geographic,
                   .west = r->g.west, .south = r->g.south, .east = r->g.east, .north = r->g.north,
                   .dx = r->g.dx, .dy = r->g.dy};
    return v;
}

static vf_status file_open(void *user, const char *path, const uint8_t **data, size_t *size,
                           char *msg)
{
    plat_file *f = user;
    vf_err e;
    err_clear(&e);
    vf_status s = plat_file_map(path, f, &e);
    if (s != VF_OK) {
        snprintf(msg, 256, "%s", e.msg);
        return s;
    }
    *data = f->data;
    *size = f->size;
    return VF_OK;
}

static void file_close(void *user, const uint8_t *data, size_t size)
{
    (void)data;
    (void)size;
    plat_file_unmap(user);
}

vf_file_io tool_file_io(plat_file *slot)
{
    vf_file_io io = {file_open, file_close, slot};
    return io;
}
