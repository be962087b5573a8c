/* plat_sdl2 — the SDL2 window: a streaming RGB texture, vsync, resize, and
 * the fly controls.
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
#ifndef VF_PLAT_SDL2_H
#define VF_PLAT_SDL2_H

#include <stddef.h>
#include <stdint.h>

#include "err.h"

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

/* Draws text (digits, A-Z, a few symbols; 5x7 cells scaled by `scale`) at
 * (x, y) into an RGB24 frame, white on a dark box. No allocation. */
void plat_hud_text(uint8_t *rgb, int w, int h, size_t stride, int x, int y, int scale,
                   const char *text);

#endif
