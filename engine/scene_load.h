/* scene_load — scene volumes from VolVis SLC / TEX volumes (fmt_slc.h). */
#ifndef VF_SCENE_LOAD_H
#define VF_SCENE_LOAD_H

#include "arena.h"
#include "err.h"
#include "fmt_slc.h"
#include "volume.h"

/* Builds a dense volume from an SLC density volume (slc, channels 1) and an
 * optional TEX colour volume (tex, channels 3, same size; NULL = grey),
 * with spacing from the SLC, origin 0, and its pyramid. Allocates from a.
 * VF_ERR_INVALID when the sizes disagree. */
vf_status scene_volume_from_slc(arena *a, const struct vol8 *slc, const struct vol8 *tex,
                                volume *out, vf_err *e);

#endif
