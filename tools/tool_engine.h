/* tool_engine — the tool side of vfly.h's offline calls: an engine over
 * the rest of a command's tool arena, the tools' rasters as vf_raster, and
 * scene files' volumes read through the platform (vf_file_io).
 *
 * `vfly render`, `vfly voxelize` and `vfly bench` reach the engine through
 * vfly.h and these helpers only. */
#ifndef VF_TOOL_ENGINE_H
#define VF_TOOL_ENGINE_H

#include "arena.h"
#include "plat.h"
#include "raster.h"
#include "vfly.h"

/* An engine (workers besides the caller, quality 0) in every byte the tool
 * arena a has left; the engine's arena takes a's name (its messages read
 * as the command's own) and a's fault countdown (tests). Returns 0, or
 * prints one "vfly: CMD: ..." line and returns 1. tool_engine_close joins
 * the workers; the bytes are a's again after rewinding a to before. */
int tool_engine_open(arena *a, int workers, const char *cmd, vf_engine **out);
void tool_engine_close(vf_engine *e);

/* r as the engine's view of it (no copy). */
vf_raster tool_raster(const raster *r);

/* Files mapped through the platform (plat_file_map) into slot, one at a
 * time. */
vf_file_io tool_file_io(plat_file *slot);

#endif
