/* plat — every operating-system service the engine and the tools use, in
 * one list (as Quake III's qcommon.h lists its Sys_* calls): clock, files,
 * memory, CPUs and threads, the window and input, the HUD font, frame
 * dumps and the PNG codec.
 *
 * The engine proper (engine/) never calls the OS for files, clocks or
 * windows: it gets buffers and times from here. This header (and every
 * platform header) includes nothing of the engine but err.h, so the
 * platform sits below the engine and knows nothing of rasters or voxels;
 * the tools do the glue (tools/png_raster.c for PNG <-> raster).
 *
 * Implementations, by section:
 *   plat_posix.c   clock, files, memory, CPU count, process, fault injection
 *   plat_thread.c  thread priority and placement (Linux; no-ops elsewhere)
 *   plat_sdl2.c    window and input (SDL2)
 *   plat_hud.c     HUD text drawn into a frame (no OS)
 *   plat_dump.c    frame sinks (Y4M, raw RGB, numbered PNGs)
 *   plat_png.c     PNG decode/encode between memory buffers (libpng)
 *   plat_null.c    the null platform: a clock the caller steps, files from
 *                  memory, no window, no thread hints. Not in libvfly.a:
 *                  a test binary links it in place of plat_posix.c,
 *                  plat_thread.c and plat_sdl2.c (Makefile NULL_PLAT_TESTS)
 *                  so its timings cannot depend on the host.
 * plat_thread.h, plat_sdl2.h, plat_dump.h and plat_png.h include this
 * header, for the files that name one service. */
#ifndef VF_PLAT_H
#define VF_PLAT_H

#include <pthread.h>
#include <stddef.h>
#include <stdint.h>

#include "err.h"

/* ---- clock ---------------------------------------------------------------- */

/* Monotonic clock in nanoseconds. */
uint64_t plat_now_ns(void);

/* Sleeps until plat_now_ns() reaches t_ns (returns at once when it has). */
void plat_sleep_until(uint64_t t_ns);

/* CPU seconds the calling thread has used (0 where the clock is missing;
 * the null platform counts none). For benchmarks' per-thread figures. */
double plat_thread_cpu_s(void);

/* Seconds since this process started (its exec, dynamic linking included;
 * Linux: /proc/self/stat's start time, kernel ticks of 10 ms at the usual
 * 100 Hz), or -1 where unknown (the null platform). */
double plat_process_age_s(void);

/* ---- files ---------------------------------------------------------------- */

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

/* Creates a directory and its parents (like mkdir -p). */
vf_status plat_mkdir_p(const char *path, vf_err *e);

/* ---- memory --------------------------------------------------------------- */

/* A large zeroed block for an arena: reserved lazily (pages are committed on
 * first touch), so tools can ask for generous sizes. NULL on failure. */
void *plat_mem_reserve(size_t size);
void plat_mem_release(void *p, size_t size);

/* ---- CPUs and threads ----------------------------------------------------- */

/* Number of online CPUs (>= 1). */
int plat_cpu_count(void);

/* plat_thread_background: the tile loaders share the cores with the render
 * workers, and a frame must never wait for them. This puts the calling
 * thread in the lowest class the OS has (Linux: SCHED_IDLE, which the
 * scheduler preempts at once for any normal thread that wakes on its core;
 * where that is refused, nice 19 for this thread only). Returns 0 when
 * applied, -1 when the OS refused both (the thread keeps its priority).
 *
 * plat_thread_pin: binds a thread to one CPU of the process's allowed set
 * (sched_getaffinity order; slot taken modulo the set's size, so slot 0 is
 * the first allowed CPU). Render workers pinned to distinct CPUs cannot be
 * stacked on the caller's CPU by the OS's wake-up placement while a
 * low-priority thread holds the other one: measured on a 2-CPU VM whose
 * kernel sees no shared cache (so it never searches for an idle CPU at
 * wake-up), 80 % of a streamed frame's jobs ran with both render threads on
 * one CPU, at half speed, until the workers were pinned (docs/performance.md).
 * Returns 0 when applied, -1 when the OS refused or has no such call. */
int plat_thread_background(void);

int plat_thread_pin(pthread_t th, unsigned slot);

/* The calling thread: plat_thread_pin(pthread_self(), slot). */
int plat_thread_pin_self(unsigned slot);

/* ---- process -------------------------------------------------------------- */

/* The folder holding the running executable (Linux: /proc/self/exe, links
 * resolved), without a trailing slash, in buf. Returns 0, or -1 when the
 * system cannot say or cap is too small. */
int plat_exe_dir(char *buf, size_t cap);

/* Fault injection for tests: armed with n >= 1, the n-th file operation
 * from now (plat_file_map, plat_read_at, plat_write_atomic) fails once with
 * VF_ERR_IO and "injected fault" in its message; n <= 0 disarms.
 * plat_fault_fired() counts the failures injected since the last arm. */
void plat_fault_arm(long n);
long plat_fault_fired(void);

/* ---- window and input (SDL2) ---------------------------------------------- */
/* A streaming RGB texture, vsync, resize, and the fly controls.
 *
 * Controls (plat_input): W/S or Up/Down fly forward/back, A/D or Left/Right
 * strafe, R/F up/down, Q/E roll, mouse (button held) looks, Shift speeds
 * up x4, P pauses, H toggles the HUD, Esc or closing the window quits.
 * The HUD is the window title plus a bar drawn by the caller
 * (plat_hud_text draws a line of text into an RGB frame).
 *
 * One window per process (SDL's video subsystem is process-wide). Call
 * everything from the thread that opened it. Allocation happens at open
 * (SDL's own); presenting and polling allocate nothing on X11. */

typedef struct plat_window plat_window;

typedef struct plat_input {
    int quit;
    int pause_toggled, hud_toggled;
    double move[3];  /* -1..1: right, forward, up */
    double roll;     /* -1..1 */
    double look[2];  /* mouse motion this poll, pixels (x right, y down) */
    int fast;        /* shift held */
    int resized, width, height; /* drawable size after a resize */
    int interacted;  /* any fly key or mouse look this poll */
} plat_input;

/* Opens a w x h window with a streaming texture of the same size. vsync 1
 * asks for a vsynced renderer. Errors (no display, ...) in e. */
vf_status plat_window_open(plat_window **out, const char *title, int w, int h, int vsync,
                           vf_err *e);

/* Uploads a w x h RGB24 frame (rows stride bytes) and presents it; the
 * texture is recreated when the frame size changes. */
vf_status plat_window_present(plat_window *win, const uint8_t *rgb, int w, int h, size_t stride,
                              vf_err *e);

/* Drains pending events into in (cleared first). */
void plat_window_poll(plat_window *win, plat_input *in);

void plat_window_set_title(plat_window *win, const char *title);

/* Reads back the presented frame (RGB24, w x h of the window) for tests. */
vf_status plat_window_read(plat_window *win, uint8_t *rgb, int w, int h, vf_err *e);

void plat_window_close(plat_window *win);

/* ---- HUD ------------------------------------------------------------------ */

/* Draws text (digits, A-Z, a few symbols; 5x7 cells scaled by `scale`) at
 * (x, y) into an RGB24 frame, white on a dark box. No allocation. */
void plat_hud_text(uint8_t *rgb, int w, int h, size_t stride, int x, int y, int scale,
                   const char *text);

/* ---- frame dump ----------------------------------------------------------- */
/* Headless frame sinks: YUV4MPEG2 (4:2:0), raw RGB, numbered PNGs.
 *
 * The sink is picked from the name: "-" or *.y4m is Y4M (on stdout for "-"),
 * *.raw is raw RGB24 frames back to back (no header), *.png is one PNG per
 * frame with the frame number inserted before the extension
 * (out/f.png -> out/f_000000.png, ...). Y4M uses BT.601 studio range
 * (Y 16..235, Cb/Cr 16..240), chroma the mean of each 2x2 block
 * (C420jpeg siting); odd sizes round the chroma planes up. ffmpeg and mpv
 * read it as is: `vfly fly --dump - | ffmpeg -i - out.mp4`.
 *
 * Memory: the conversion buffer is allocated once at open; writing a frame
 * allocates nothing (Y4M and raw use write(2), not stdio), so a frame loop
 * that dumps stays allocation-free. PNG frames go through the PNG writer,
 * which allocates per frame (stated in docs/embedding.md).
 * One sink per thread; not thread safe. */

typedef enum plat_dump_kind { DUMP_Y4M = 0, DUMP_RAW, DUMP_PNG } plat_dump_kind;

typedef struct plat_dump {
    plat_dump_kind kind;
    int fd;
    int own_fd;
    int w, h;
    uint64_t frames;
    uint8_t *yuv; /* Y4M: "FRAME\n" + planes, allocated at open */
    size_t yuv_len;
    char path[4096];
} plat_dump;

/* The kind a name selects; -1 for an unknown extension. */
int plat_dump_kind_of(const char *name);

/* Opens a sink for w x h frames at fps (Y4M header rate). Errors are
 * "NAME: reason" in e. */
vf_status plat_dump_open(plat_dump *d, const char *name, int w, int h, int fps, vf_err *e);

/* The kind a --format word names ("y4m", "raw", "png"); -1 for others. */
int plat_dump_kind_parse(const char *fmt);

/* plat_dump_open with the kind given (a plat_dump_kind; -1 is refused)
 * instead of taken from the name: for "-", /dev/null or a pipe. */
vf_status plat_dump_open_as(plat_dump *d, const char *name, int kind, int w, int h, int fps,
                            vf_err *e);

/* Writes one frame of w*h*3 bytes RGB24, rows top first. */
vf_status plat_dump_frame(plat_dump *d, const uint8_t *rgb, vf_err *e);

/* Flushes and closes (stdout is left open). Safe on a zeroed sink. */
vf_status plat_dump_close(plat_dump *d, vf_err *e);

/* RGB24 -> Y4M planes (Y then Cb then Cr, studio range): exposed for tests. */
void plat_rgb_to_i420(const uint8_t *rgb, int w, int h, uint8_t *y, uint8_t *cb, uint8_t *cr);

/* ---- PNG ------------------------------------------------------------------ */
/* PNG decode/encode between memory buffers, through libpng. libpng
 * allocates internally and reports errors by longjmp, so it lives here, not
 * in engine/; its own allocations are freed before return. Samples are
 * 8-bit, or 16-bit big-endian (two bytes each), rows top first; the caller
 * provides their memory (tools/png_raster.c turns them into rasters). */

/* Largest PNG side accepted (also set as libpng's user limit). */
#define PLAT_PNG_MAX_SIDE 32768

typedef struct plat_png_info {
    int width, height;
    int channels; /* 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA */
    int bits;     /* 8 or 16 */
} plat_png_info;

/* Called once a PNG's header is read (info filled in): returns the buffer
 * for its width x height x channels samples (of bits / 8 bytes), or NULL
 * after writing the reason (NUL-terminated) into msg[0..cap). */
typedef void *(*plat_png_alloc_fn)(void *user, const plat_png_info *info, char *msg, size_t cap);

/* Decodes a PNG: grey, grey+alpha, RGB, RGBA at 8 or 16 bits (palette and
 * low bit depths are expanded to 8 bits) into the buffer alloc returns;
 * *info gets its size. Errors name what libpng objected to ("PNG: ..."). */
vf_status plat_png_decode(const uint8_t *buf, size_t len, plat_png_alloc_fn alloc, void *user,
                          plat_png_info *info, vf_err *e);

/* Whether info can be encoded: VF_ERR_INVALID for bits other than 8 or 16,
 * VF_ERR_RANGE for channels outside 1..4 or a side outside
 * 1..PLAT_PNG_MAX_SIDE (messages "PNG: ..."). */
vf_status plat_png_encode_check(const plat_png_info *info, vf_err *e);

/* Bytes plat_png_encode may need for info (stored deflate blocks: the raw
 * rows plus their filter bytes, 5 bytes per 64 KiB and the headers). */
size_t plat_png_encode_bound(const plat_png_info *info);

/* Returns row y (0 = top) of the image to encode: width x channels samples. */
typedef const uint8_t *(*plat_png_row_fn)(void *user, int y);

/* Encodes the rows row(user, 0..height-1) as a PNG into out[0..cap) and
 * sets *out_len. A cap below plat_png_encode_bound can fail with VF_ERR_IO
 * ("PNG: encode buffer full"). */
vf_status plat_png_encode(const plat_png_info *info, plat_png_row_fn row, void *user, uint8_t *out,
                          size_t cap, size_t *out_len, vf_err *e);

/* ---- the null platform's controls (plat_null.c only) --------------------- */
/* Defined only by plat_null.c: a suite linked with it (Makefile
 * NULL_PLAT_TESTS) drives its clock and files with these. */

#define PLAT_NULL_FILES 32 /* memory files at once */

/* Sets the clock to now_ns; from then on every plat_now_ns() read returns
 * the clock and advances it by tick_ns (0: it moves only when stepped). */
void plat_null_clock(uint64_t now_ns, uint64_t tick_ns);

/* Advances the clock by ns. */
void plat_null_clock_step(uint64_t ns);

/* Registers len bytes at data (not copied: they must outlive their use) as
 * the file path, replacing any file of that name. VF_ERR_NOMEM when the
 * table is full, VF_ERR_INVALID for a name of 256 bytes or more. */
vf_status plat_null_file_add(const char *path, const void *data, size_t len);

/* The bytes of memory file path (added, or written by plat_write_atomic),
 * NULL when there is none. */
const uint8_t *plat_null_file_get(const char *path, size_t *len);

/* A descriptor of memory file path for plat_read_at; -1 when absent. */
int plat_null_file_fd(const char *path);

/* Drops every memory file, sets the clock to 0 (tick 0), disarms faults. */
void plat_null_reset(void);

#endif
