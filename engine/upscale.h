/* upscale — bilinear upscale of a low-resolution frame into the output
 * frame buffer, on the pool in bands of rows (the budget's resolution
 * scale; frame.c calls it after rendering at less than full size).
 *
 * Pixel centres are aligned, edges clamped; per channel the result is the
 * exact (sum of the four taps x 8-bit weights + 2^15) >> 16, so every
 * output byte depends only on the source image, never on the thread count.
 * Allocates nothing: the caller carves xmap and hrows once. */
#ifndef VF_UPSCALE_H
#define VF_UPSCALE_H

#include <stdint.h>

#include "pool.h"
#include "vfly.h"

/* Bilinear upscale of the lw x lh RGB8 image lo (rows lw * 3 bytes) into fb
 * (pixel centres aligned, edges clamped; per channel the exact (sum of the
 * four taps x 8-bit weights + 2^15) >> 16), on p (NULL: inline). xmap holds
 * fb->width entries, hrows pool_width(p) * 2 * fb->width * 3. */
void frame_upscale(const uint8_t *lo, int lw, int lh, const vf_framebuffer *fb, uint32_t *xmap,
                   uint16_t *hrows, pool *p);

#endif
