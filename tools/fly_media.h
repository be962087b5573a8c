/* fly_media — `vfly fly`'s media: the --media FILE.slc@X,Y,Z[,SCALE]
 * arguments and scene-file inputs (terrain from the scene's `flight` line,
 * media from its `kind=media` instances), loaded into an engine through
 * the embedding API (vf_engine_media_volume before the pack, then
 * vf_engine_media_add). */
#ifndef VF_FLY_MEDIA_H
#define VF_FLY_MEDIA_H

#include "arena.h"
#include "vfly.h"

#define FLY_MEDIA_MAX 64

typedef struct fly_media_item {
    const char *slc; /* path to load */
    char arg[512];   /* --media's file name (its copy) */
    vf_media_desc d; /* d.volume filled by fly_media_volumes */
    double rate;     /* a media pack's :RATE (frames/s; 0 = the default, 30) */
    int once;        /* :once (1) or :loop (0, the default) */
    int has_rate;    /* :RATE given (only for a media pack) */
    int fd;          /* a media pack's file, read through the flight; -1 none */
} fly_media_item;

typedef struct fly_media {
    fly_media_item item[FLY_MEDIA_MAX];
    int count;
    const char *terrain, *color; /* a scene's `flight` line (paths joined); NULL else */
    int from_scene;
    vf_fog fog; /* a scene's `heightfog` line (density 0: none) */
} fly_media;

/* Parses one --media value into m: FILE@X,Y,Z[,SCALE][:RATE[:loop|once]]
 * (RATE and the mode only for a media pack, FILE.vmp). Returns 0, or prints the `vfly: fly:
 * --media ...` line and returns 2 (a usage error). */
int fly_media_arg(fly_media *m, const char *spec);

/* 1 when the file at path starts like a scene file (`vfly-scene`). */
int fly_media_is_scene(const char *path);

/* Reads a scene file: its media instances into m, its `flight` terrain
 * into m->terrain / m->color. Returns 0, or prints `vfly: FILE: ...` and
 * returns 1. Strings come from a. */
int fly_media_scene(fly_media *m, const char *path, arena *a);

/* Loads each item's SLC (into a) and registers the volumes with e (a file
 * named twice loads once); a media pack (by its magic) is opened and
 * registered as a sequence (vf_engine_media_sequence: read ahead by a loader
 * thread, every frame's CRC checked first), so a bad pack is one
 * `vfly: FILE: reason` line here. Returns 0, or prints `vfly: FILE: ...` and
 * returns 1. Before vf_engine_load_pack. */
int fly_media_volumes(fly_media *m, vf_engine *e, arena *a);

/* Adds every item to e (after vf_engine_load_pack) and sets the scene's
 * height fog. Returns 0, or prints and returns 1. */
int fly_media_add(const fly_media *m, vf_engine *e);

/* Closes the media packs' files (after vf_engine_destroy). */
void fly_media_close(fly_media *m);

#endif
