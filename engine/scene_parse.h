/* scene_parse — the plain-text scene file (docs/formats.md, "Scene file").
 *
 * Parsed from a memory buffer by scene_parse into a scene_file (paths as
 * written, relative to the file's folder); the tools load the volumes
 * (scene_load.h) and call scene_add. Memory: everything comes from the
 * arena given to scene_parse. */
#ifndef VF_SCENE_PARSE_H
#define VF_SCENE_PARSE_H

#include <stddef.h>

#include "arena.h"
#include "err.h"
#include "scene.h"

typedef struct scene_item {
    char name[SCENE_NAME_MAX];
    scene_kind kind;
    const char *slc; /* as written (NUL-terminated copy in the arena) */
    const char *tex; /* NULL when absent */
    int has_translate;
    double translate[3];
    double rotate[3];
    double scale[3];
    float albedo[3];
    float sigma;
    int line; /* 1-based line number in the file */
} scene_item;

typedef struct scene_file {
    scene_item *items;
    int count;
    int has_sun;
    double sun_az, sun_el;
    double fog;
    const char *flight;       /* `flight TERRAIN [COLOR]`: what `vfly fly` streams under
                                 the scene's media (as written; NULL when absent) */
    const char *flight_color;
    scene_hfog hfog; /* `heightfog DENSITY SCALE_M [BASE_M [R,G,B]]` (density 0: none) */
} scene_file;

/* Parses a scene file held in [text, text + len) (need not be
 * NUL-terminated). Errors are VF_ERR_FORMAT with "line N: what" in e. */
vf_status scene_parse(const char *text, size_t len, arena *a, scene_file *out, vf_err *e);

/* The kind's name in the file ("terrain", "object", "media"). */
const char *scene_kind_name(scene_kind k);

#endif
