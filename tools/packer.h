/* packer — builds a .vfp terrain pack (engine/pack.h) from a tile source.
 *
 * The source fills one tile's posts (tile*tile heights, row 0 north, NaN
 * void, and RGB) for any (level, tx, ty); packer_raster_source serves them
 * from a decoded raster (+ colour) by building every LOD level first, and
 * tests/benchmarks use procedural sources for packs far larger than memory.
 * Each tile is measured by the same voxelizer the stream uses, so the
 * header's max tile bytes size the ring slots exactly. Output goes through
 * a positioned write callback (a file, or a memory buffer). */
#ifndef VF_PACKER_H
#define VF_PACKER_H

#include <stdint.h>

#include "arena.h"
#include "pack.h"

typedef void (*packer_tile_fn)(void *user, const pack_info *pi, unsigned level, uint32_t tx,
                               uint32_t ty, float *h, uint8_t *rgb);
typedef vf_status (*packer_write_fn)(void *user, uint64_t offset, const void *buf, size_t len,
                                     vf_err *e);

/* Writes the pack planned in *pi (pack_plan; g set by the caller). Scratch
 * comes from a (rewound before returning). progress: print "pack: N%" on
 * stderr as tiles complete (for a terminal). Fills hmin/hmax/max bytes. */
vf_status packer_build(pack_info *pi, packer_tile_fn src, void *src_user, packer_write_fn out,
                       void *out_user, arena *a, int progress, vf_err *e);

/* The work split of packer_build_split: tiles dealt in blocks of 8 ids,
 * block b to rank b % ranks, a rank's blocks over `threads` threads in all
 * (the caller included; the source must then be thread safe: it is called
 * from every thread, as `out` is). combine (ranks > 1: mpi_job_minmax)
 * reduces v[0..n) over the ranks, the first nmin by minimum and the rest
 * by maximum; every rank writes its tiles' records and index entries, rank
 * 0 the header. The bytes do not depend on threads or ranks. */
typedef struct packer_split {
    int threads;
    int rank, ranks;
    vf_status (*combine)(void *user, double *v, int nmin, int n, vf_err *e);
    void *user;
    double *thread_cpu_s; /* NULL, or `threads` entries: each thread's CPU seconds in the
                             per-tile work (benchmarks: the critical path on a shared host) */
    int range_known;      /* 1: range[0..1] is the minimum and maximum valid height of every
                             record (packer_raster_prepare_mt's), so the pass that reads every
                             tile for it is skipped */
    double range[2];
    int ready;            /* 1: also write each tile's ready-to-draw record (the ring slot a
                             stream loader would build, stream_ready.h) for the default
                             threshold and sun; with ranks, the ranks split each round of
                             records and exchange their lengths through combine (the same
                             bytes for any rank count) */
    double *ready_s;      /* NULL, or: wall seconds the ready records took */
} packer_split;

vf_status packer_build_split(pack_info *pi, packer_tile_fn src, void *src_user,
                             packer_write_fn out, void *out_user, arena *a, int progress,
                             const packer_split *sp, vf_err *e);

/* A source over a raster: every level is built in a (kept until done). */
typedef struct packer_raster_src {
    const float *lev_h[PACK_MAX_LEVELS];
    const float *lev_c[PACK_MAX_LEVELS];
    int color_ch;
} packer_raster_src;

vf_status packer_raster_prepare(packer_raster_src *src, const pack_info *pi, const raster *elev,
                                const raster *color, arena *a, vf_err *e);
/* The same on `threads` threads in all (the caller included; a pool for the
 * call): level l by row bands once level l - 1 is built, with the same
 * values for any thread count. range (or NULL) gets the minimum and maximum
 * valid height over every level, which is every record's: what
 * packer_split.range takes. */
vf_status packer_raster_prepare_mt(packer_raster_src *src, const pack_info *pi,
                                   const raster *elev, const raster *color, arena *a,
                                   int threads, double range[2], vf_err *e);
void packer_raster_tile(void *user, const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                        float *h, uint8_t *rgb);

/* A memory sink: buf of pi->file_bytes. */
typedef struct packer_mem {
    uint8_t *buf;
    uint64_t size;
} packer_mem;
vf_status packer_mem_write(void *user, uint64_t offset, const void *buf, size_t len, vf_err *e);
vf_status packer_mem_read(void *user, uint64_t offset, void *buf, size_t len, vf_err *e);
/* packer_mem_read as a vf_read_fn (vf_pack_desc.read over a packer_mem in
 * user): the status without the message. */
vf_status packer_mem_reader(void *user, uint64_t offset, void *buf, size_t len);

/* Metres per post of a georeferenced raster (geographic: arc seconds at the
 * grid's mid latitude on a sphere of radius 6371008.8 m); 1 m for none. */
void packer_spacing(const raster *r, double *sx, double *sy);

/* Builds a pack of a raster (+ optional colour) into a memory buffer from a
 * (kept): the in-memory pack `vfly fly TERRAIN` streams from. */
vf_status packer_build_mem(const raster *elev, const raster *color, uint32_t tile, arena *a,
                           packer_mem *out, vf_err *e);

#endif
