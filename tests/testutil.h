/* testutil — shared test helpers: allocation counting, fixture paths,
 * in-process commands, test inputs (a hills PGM, a corrupted pack, a
 * rolling pack source) and the benchmarks' statistics.
 *
 * Test binaries are linked with --wrap=malloc/calloc/realloc/free, so every
 * heap allocation made by code under test is counted here. A suite asserts
 * "no allocation in the frame loop" by comparing test_alloc_count() before
 * and after. */
#ifndef VF_TESTUTIL_H
#define VF_TESTUTIL_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "pack.h"

/* Heap allocations (malloc + calloc + realloc) since the process started. */
uint64_t test_alloc_count(void);

/* The test fixture folder: $VF_DATA, else the repository's tests/data
 * (found from the working directory or the test binary's location). */
const char *test_data_dir(void);

/* Joins test_data_dir() and rel into a static buffer (not thread safe). */
const char *test_data_path(const char *rel);

/* Reads a whole file into a malloc'ed buffer (caller frees); NULL if absent. */
uint8_t *test_read_file(const char *path, size_t *len);

/* A deterministic PRNG (splitmix64) for seeded tests. */
uint64_t test_rand(uint64_t *state);

/* plat_now_ns() 60 s from now: the bound of a test's wait for loader
 * threads, against a hang only. Such waits loop until their condition or
 * this; a working build is done long before, even with a background
 * loader on a busy host (CI), where fixed frame counts were too few. */
uint64_t test_hang_deadline(void);

/* 1 when the suite runs under TSan (VF_TSAN set): suites may shrink loops. */
int test_under_tsan(void);

/* Runs a vfly command in-process (cmd_render, cmd_info, ...) with its
 * stdout, and with with_stderr its stderr too, captured into out (NUL-
 * terminated, at most cap - 1 bytes); the command's return value, or -1
 * when the capture could not be set up. */
int test_run_captured(int (*cmd)(int, char **), int argc, char **argv, int with_stderr, char *out,
                      size_t cap);

/* The same with stdout into out and stderr into err, apart (each NUL-
 * terminated, at most cap - 1 bytes). */
int test_run_split(int (*cmd)(int, char **), int argc, char **argv, char *out, char *err,
                   size_t cap);

/* The build folder of this run: $VF_BUILD (tools/run_tests.sh exports it),
 * else "build". */
const char *test_build_dir(void);

/* 1 when no file in dir has a name starting with prefix (or dir is absent). */
int test_no_file_like(const char *dir, const char *prefix);

/* 1 when both files exist with the same bytes. */
int test_same_file(const char *a, const char *b);

/* Writes a 256^2 16-bit PGM of rolling hills (1 m posts, ~40 m of relief),
 * plus ripple metres of short waves, to path. 0, or -1 when it cannot. */
int test_write_hills_pgm(const char *path, double ripple);

/* Writes issue 16's steep terrain as a 16-bit PGM (1 m posts): the south-
 * west side^2 posts of its grid^2 version (grid >= side; grid = side is the
 * whole terrain), 2000 + 800 sin(37x) cos(23y) + 300 sin(211x + 97y) m
 * rounded to metres, x, y = (post + 0.5) / grid from the west and the
 * south. 0, or -1. */
int test_write_steep_pgm(const char *path, int side, int grid);

/* Corrupts every tile record of the pack at path but the coarsest level's
 * (every 7th byte XOR 0x5a), in place. 0, or -1 when the pack cannot be
 * read, parsed or written back. */
int test_corrupt_fine_levels(const char *path);

/* Rolling terrain as a pack tile source (packer_build's callback): 10 m
 * posts, 100..700 m, colour by height; user is unused. */
void test_rolling_tile(void *user, const pack_info *p, unsigned l, uint32_t tx, uint32_t ty,
                       float *h, uint8_t *rgb);

/* qsort's comparison of doubles, ascending. */
int test_cmp_double(const void *a, const void *b);

/* Sorts v[0..n) and returns its median (the mean of the middle two for
 * even n). */
double test_median(double *v, int n);

/* Sorts v[0..n) and returns the element at rank (n - 1) q (q in 0..1,
 * rounded down): 0.5 the lower median, 0.99 the 99th percentile. */
double test_quantile(double *v, int n, double q);

/* The 1-minute load average (/proc/loadavg), or -1. Benchmarks print it:
 * the machine is shared, and their figures are read with it. */
double test_load_avg(void);

/* The bundled flight, assets/default.path (from the working directory: the
 * benchmarks run from the checkout), parsed and resolved over a terrain of
 * width_m x height_m up to hmax metres; memory from a. */
struct path; /* path.h's (not included here: its typedef would shadow names) */
vf_status test_default_path(arena *a, double width_m, double height_m, double hmax,
                            struct path *p, vf_err *e);

/* The mean and variance of the n luma bytes of a Y4M frame (its Y plane,
 * after "FRAME\n"). */
void test_luma_stats(const uint8_t *y, size_t n, double *mean, double *var);

/* Copies a text file (a benchmark's Markdown table) to stdout; nothing
 * when it cannot be read. */
void test_print_file(const char *fname);

/* Runs a Check suite (CK_NORMAL) and frees it: 0 when every test passed,
 * else 1 (a suite's exit status). */
struct Suite;
int test_run_suite(struct Suite *s);

#endif
