/* plat_null — the null platform: plat.h's clock, files, memory, process,
 * threads and window with no operating system behind them.
 *
 * - Clock: plat_now_ns() returns a counter the caller sets and steps
 *   (plat_null_clock, plat_null_clock_step); each read may also advance it
 *   by a fixed tick, so code that times itself sees the same durations on
 *   every host, at any load. plat_sleep_until moves the clock to its
 *   deadline at once.
 * - Files: a table of memory files (plat_null_file_add registers the
 *   caller's bytes; plat_write_atomic stores a copy). plat_file_map finds a
 *   path by exact name; plat_read_at reads the file plat_null_file_fd
 *   named. The fault injection counts these operations as plat_posix.c's.
 * - Memory: plat_mem_reserve is calloc. One CPU. No executable folder.
 * - Threads: no priority classes, no pinning (both hints refused, -1).
 * - Window: none (plat_window_open is VF_ERR_UNSUPPORTED).
 * Frame dumps, PNG and the HUD font are the real ones (plat_dump.c,
 * plat_png.c, plat_hud.c).
 *
 * Not part of libvfly.a: the Makefile links it into the suites listed in
 * NULL_PLAT_TESTS ahead of the library, so the linker takes these symbols
 * and never pulls plat_posix.o, plat_thread.o or plat_sdl2.o. The file
 * table is process-wide and not thread safe (set it up before starting
 * threads); the clock is atomic. */
#include "plat.h"

#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

/* ---- clock ---------------------------------------------------------------- */

static _Atomic uint64_t clock_now, clock_tick;

void plat_null_clock(uint64_t now_ns, uint64_t tick_ns)
{
    atomic_store(&clock_now, now_ns);
    atomic_store(&clock_tick, tick_ns);
}

void plat_null_clock_step(uint64_t ns) { atomic_fetch_add(&clock_now, ns); }

uint64_t plat_now_ns(void) { return atomic_fetch_add(&clock_now, atomic_load(&clock_tick)); }

double plat_thread_cpu_s(void) { return 0; }

double plat_process_age_s(void) { return -1; }

void plat_sleep_until(uint64_t t_ns)
{
    uint64_t now = atomic_load(&clock_now);
    while (now < t_ns && !atomic_compare_exchange_weak(&clock_now, &now, t_ns)) {
    }
}

/* ---- fault injection ------------------------------------------------------ */

static _Atomic long fault_left, fault_fired;

void plat_fault_arm(long n)
{
    atomic_store(&fault_fired, 0);
    atomic_store(&fault_left, n > 0 ? n : 0);
}

long plat_fault_fired(void) { return atomic_load(&fault_fired); }

static int fault_fires(void)
{
    if (atomic_load(&fault_left) <= 0 || atomic_fetch_sub(&fault_left, 1) != 1)
        return 0;
    atomic_fetch_add(&fault_fired, 1);
    return 1;
}

/* ---- files ---------------------------------------------------------------- */

typedef struct mem_file {
    char path[256];
    const uint8_t *data;
    size_t size;
    uint8_t *owned; /* plat_write_atomic's copy (data == owned), else NULL */
} mem_file;

static mem_file files[PLAT_NULL_FILES];

static int find(const char *path)
{
    for (int i = 0; i < PLAT_NULL_FILES; i++)
        if (files[i].path[0] && !strcmp(files[i].path, path))
            return i;
    return -1;
}

/* The entry for path: its own, else a free one (emptied); -1 when full. */
static int slot_for(const char *path)
{
    int i = find(path);
    for (int k = 0; i < 0 && k < PLAT_NULL_FILES; k++)
        if (!files[k].path[0])
            i = k;
    if (i >= 0) {
        free(files[i].owned);
        memset(&files[i], 0, sizeof files[i]);
        strcpy(files[i].path, path);
    }
    return i;
}

vf_status plat_null_file_add(const char *path, const void *data, size_t len)
{
    if (!path || strlen(path) >= sizeof files[0].path || (!data && len))
        return VF_ERR_INVALID;
    int i = slot_for(path);
    if (i < 0)
        return VF_ERR_NOMEM;
    files[i].data = data;
    files[i].size = len;
    return VF_OK;
}

const uint8_t *plat_null_file_get(const char *path, size_t *len)
{
    int i = find(path);
    if (i < 0)
        return NULL;
    *len = files[i].size;
    return files[i].data;
}

int plat_null_file_fd(const char *path) { return find(path); }

void plat_null_reset(void)
{
    for (int i = 0; i < PLAT_NULL_FILES; i++)
        free(files[i].owned);
    memset(files, 0, sizeof files);
    plat_null_clock(0, 0);
    plat_fault_arm(0);
}

vf_status plat_file_map(const char *path, plat_file *f, vf_err *e)
{
    memset(f, 0, sizeof *f);
    if (fault_fires())
        return err_set(e, VF_ERR_IO, "%s: injected fault", path);
    int i = find(path);
    if (i < 0)
        return err_set(e, VF_ERR_IO, "%s: no such file (null platform)", path);
    f->data = files[i].data;
    f->size = files[i].size;
    return VF_OK;
}

void plat_file_unmap(plat_file *f) { memset(f, 0, sizeof *f); }

vf_status plat_write_atomic(const char *path, const void *buf, size_t len, vf_err *e)
{
    if (fault_fires())
        return err_set(e, VF_ERR_IO, "%s: injected fault", path);
    uint8_t *copy = malloc(len ? len : 1);
    if (!copy)
        return err_set(e, VF_ERR_NOMEM, "%s: %zu bytes", path, len);
    memcpy(copy, buf, len);
    int i = strlen(path) < sizeof files[0].path ? slot_for(path) : -1;
    if (i < 0) {
        free(copy);
        return err_set(e, VF_ERR_NOMEM, "%s: the null platform's %d files are used", path,
                       PLAT_NULL_FILES);
    }
    files[i].data = files[i].owned = copy;
    files[i].size = len;
    return VF_OK;
}

void plat_remove_stale_tmp(const char *path) { (void)path; }

vf_status plat_read_at(int fd, uint64_t offset, void *buf, size_t len, vf_err *e)
{
    if (fault_fires())
        return err_set(e, VF_ERR_IO, "read at %llu: injected fault", (unsigned long long)offset);
    if (fd < 0 || fd >= PLAT_NULL_FILES || !files[fd].path[0])
        return err_set(e, VF_ERR_IO, "read: bad descriptor %d (null platform)", fd);
    if (offset > files[fd].size || files[fd].size - offset < len)
        return err_set(e, VF_ERR_IO, "%s: short read at %llu", files[fd].path,
                       (unsigned long long)offset);
    memcpy(buf, files[fd].data + offset, len);
    return VF_OK;
}

vf_status plat_mkdir_p(const char *path, vf_err *e)
{
    (void)path;
    (void)e;
    return VF_OK; /* folders are implicit in the memory files' names */
}

/* ---- memory, CPUs, process ------------------------------------------------ */

void *plat_mem_reserve(size_t size) { return calloc(1, size); }

void plat_mem_release(void *p, size_t size)
{
    (void)size;
    free(p);
}

int plat_cpu_count(void) { return 1; }

int plat_exe_dir(char *buf, size_t cap)
{
    (void)buf;
    (void)cap;
    return -1;
}

/* ---- threads -------------------------------------------------------------- */

int plat_thread_background(void) { return -1; }

int plat_thread_pin(pthread_t th, unsigned slot)
{
    (void)th;
    (void)slot;
    return -1;
}

int plat_thread_pin_self(unsigned slot) { return plat_thread_pin(pthread_self(), slot); }

/* ---- window --------------------------------------------------------------- */

vf_status plat_window_open(plat_window **out, const char *title, int w, int h, int vsync,
                           vf_err *e)
{
    (void)title;
    (void)w;
    (void)h;
    (void)vsync;
    *out = NULL;
    return err_set(e, VF_ERR_UNSUPPORTED, "window: the null platform has no display");
}

vf_status plat_window_present(plat_window *win, const uint8_t *rgb, int w, int h, size_t stride,
                              vf_err *e)
{
    (void)win;
    (void)rgb;
    (void)w;
    (void)h;
    (void)stride;
    return err_set(e, VF_ERR_UNSUPPORTED, "window: the null platform has no display");
}

void plat_window_poll(plat_window *win, plat_input *in)
{
    (void)win;
    memset(in, 0, sizeof *in);
}

void plat_window_set_title(plat_window *win, const char *title)
{
    (void)win;
    (void)title;
}

vf_status plat_window_read(plat_window *win, uint8_t *rgb, int w, int h, vf_err *e)
{
    (void)win;
    (void)rgb;
    (void)w;
    (void)h;
    return err_set(e, VF_ERR_UNSUPPORTED, "window: the null platform has no display");
}

void plat_window_close(plat_window *win) { (void)win; }
