/* offline — the engine side of vfly.h's offline calls (voxelizer, scenes,
 * views, still frames) and the one terrain pipeline every renderer of a
 * whole scene assembles: surface maps -> sweep grid (render_paths_build),
 * used by vf_engine_view and by resident mode (resident.c). Internal. */
#ifndef VF_OFFLINE_H
#define VF_OFFLINE_H

#include "arena.h"
#include "pool.h"
#include "terrain_map.h"
#include "scene.h"

/* The terrain maps of scene s for threshold thr: its surface maps (*hf;
 * built here unless have_hf, the loaders' maps, is given) and, when sweep
 * is 1, its line-sweep grid (*sw, with sub posts a column spacing, as
 * render_sweep_sub_for gives them; on p's jobs, or serially when p is NULL:
 * the same grid). Returns the sweep's status as is, so the caller
 * chooses what a VF_ERR_UNSUPPORTED sweep means (its message in e); *sw
 * is NULL unless the sweep was built. Nothing is rewound here. */
vf_status render_paths_build(arena *a, pool *p, const scene *s, float thr, surface_map *have_hf,
                             int sweep, int sub, surface_map **hf, render_sweep **sw, vf_err *e);

#endif
