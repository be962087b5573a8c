/* plat_dump — headless frame sinks: YUV4MPEG2 (4:2:0), raw RGB, numbered PNGs.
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
#ifndef VF_PLAT_DUMP_H
#define VF_PLAT_DUMP_H

#include <stddef.h>
#include <stdint.h>

#include "err.h"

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

#endif
