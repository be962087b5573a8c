/* flight_args — what `vfly fly` and `vfly movie` share on the command line:
 * the INPUT and the flight options, checked alike with the same messages,
 * and the camera path file. */
#ifndef VF_FLIGHT_ARGS_H
#define VF_FLIGHT_ARGS_H

#include "arena.h"
#include "path.h"

/* INPUT (one at most) and --fps, --arena-mb, --tile, --fov, --path,
 * --color; each field points at the command's own variable. */
typedef struct flight_opts {
    const char **input;
    double *fps, *fov;
    int *arena_mb, *tile;
    const char **path, **color;
} flight_opts;

/* Parses argv[*i] for command cmd ("vfly: CMD: --fps expects ..."): 0 when
 * it was INPUT or one of flight_opts' options (*i then at the option's
 * value), 2 after a usage error (printed, then usage; an option without a
 * value is one), 1 when it is another option: *i is then at its value. */
int flight_arg(const char *cmd, const char *usage, int argc, char **argv, int *i,
               const flight_opts *o);

/* The camera path file `name`, parsed and resolved over a terrain of
 * width_m x height_m up to hmax metres, into cp (memory from a). Returns
 * 0, or 1 after printing "vfly: NAME: reason". */
int flight_path_load(const char *name, arena *a, double width_m, double height_m, double hmax,
                     path *cp);

#endif
