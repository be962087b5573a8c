/* testutil — shared test helpers: allocation counting and fixture paths.
 *
 * Test binaries are linked with --wrap=malloc/calloc/realloc/free, so every
 * heap allocation made by code under test is counted here. A suite asserts
 * "no allocation in the frame loop" by comparing test_alloc_count() before
 * and after. */
#ifndef VF_TESTUTIL_H
#define VF_TESTUTIL_H

#include <stddef.h>
#include <stdint.h>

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

#endif
