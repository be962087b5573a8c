/* plat — the operating-system services the engine and tools use.
 *
 * The engine proper (engine/) never calls the OS for files, clocks or
 * windows: it gets buffers and times from here. Implementations:
 * plat_posix.c (files, memory, clock), plat_sdl2.c (window, input) and a
 * headless path (frame dump) in plat_dump.c. */
#ifndef VF_PLAT_H
#define VF_PLAT_H

#include <stddef.h>
#include <stdint.h>

#include "err.h"

/* Monotonic clock in nanoseconds. */
uint64_t plat_now_ns(void);

/* Sleeps until plat_now_ns() reaches t_ns (returns at once when it has). */
void plat_sleep_until(uint64_t t_ns);

/* A read-only view of a whole file. */
typedef struct plat_file {
    const uint8_t *data;
    size_t size;
    void *priv_map; /* mmap base, or NULL */
    size_t priv_len;
} plat_file;

/* Maps (or reads) a whole file. Errors are "FILE: reason" in e. */
vf_status plat_file_map(const char *path, plat_file *f, vf_err *e);
void plat_file_unmap(plat_file *f);

/* Writes buf to path atomically: a temporary name in the same folder, fsync,
 * rename. On failure nothing is left behind and path is untouched. "-" is
 * standard output, and a path that names a device or a pipe (/dev/null, a
 * FIFO) is written in place. */
vf_status plat_write_atomic(const char *path, const void *buf, size_t len, vf_err *e);

/* Removes PATH.tmp.PID files beside path whose writer process no longer
 * runs (a killed plat_write_atomic, pack or movie); a live writer's stay. */
void plat_remove_stale_tmp(const char *path);

/* Positioned read of len bytes at offset (short reads are VF_ERR_IO). */
vf_status plat_read_at(int fd, uint64_t offset, void *buf, size_t len, vf_err *e);

/* A large zeroed block for an arena: reserved lazily (pages are committed on
 * first touch), so tools can ask for generous sizes. NULL on failure. */
void *plat_mem_reserve(size_t size);
void plat_mem_release(void *p, size_t size);

/* Number of online CPUs (>= 1). */
int plat_cpu_count(void);

/* Fault injection for tests: armed with n >= 1, the n-th file operation
 * from now (plat_file_map, plat_read_at, plat_write_atomic) fails once with
 * VF_ERR_IO and "injected fault" in its message; n <= 0 disarms.
 * plat_fault_fired() counts the failures injected since the last arm. */
void plat_fault_arm(long n);
long plat_fault_fired(void);

/* The folder holding the running executable (Linux: /proc/self/exe, links
 * resolved), without a trailing slash, in buf. Returns 0, or -1 when the
 * system cannot say or cap is too small. */
int plat_exe_dir(char *buf, size_t cap);

/* Creates a directory and its parents (like mkdir -p). */
vf_status plat_mkdir_p(const char *path, vf_err *e);

#endif
