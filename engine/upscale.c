/* upscale — the frame's bilinear upscale (see upscale.h). */
#include "upscale.h"

#include <stddef.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

/* Bilinear upscale of a lw x lh image into the frame buffer (pixel centres
 * aligned, edges clamped), on the pool in bands of rows. A source column
 * map (xmap, carved at load: byte offset << 8 | 8-bit weight of the next
 * column) is filled once per frame; a band expands each source row it needs
 * once, across (h = a (256 - wx) + b wx, exact in 16 bits, two rows kept per
 * worker), then each output row is the rounded vertical blend
 * (h0 (256 - wy) + h1 wy + 2^15) >> 16 of its two rows. Each output byte
 * depends only on the source image, so the result does not depend on the
 * thread count. */
#define UPSCALE_BANDS 32
typedef struct upscale_job {
    const uint8_t *lo;
    int lw, lh;
    const vf_framebuffer *fb;
    const uint32_t *xmap;
    uint16_t *hrows;
} upscale_job;

/* Source sample and 8-bit weight of the next one for output coordinate o of
 * n, from a source of m: centre (o + 0.5) m / n - 0.5, clamped. */
static inline void up_coord(int o, int n, int m, int *s0, uint32_t *w)
{
    int64_t q = ((2 * (int64_t)o + 1) * m * 256) / (2 * (int64_t)n) - 128; /* 1/256 units */
    if (q < 0)
        q = 0;
    int i = (int)(q >> 8);
    *w = (uint32_t)(q & 255);
    if (i >= m - 1) {
        i = m - 1;
        *w = 0;
    }
    *s0 = i;
}

/* Source row sy expanded across to the output width. */
static void up_across(const upscale_job *u, int sy, uint16_t *h)
{
    const uint8_t *src = u->lo + (size_t)sy * (size_t)u->lw * 3;
    for (int x = 0; x < u->fb->width; x++, h += 3) {
        uint32_t m = u->xmap[x], wx = m & 255u, nx = wx ? 3u : 0u;
        const uint8_t *a = src + (m >> 8);
        for (int c = 0; c < 3; c++)
            h[c] = (uint16_t)(a[c] * (256u - wx) + a[c + nx] * wx);
    }
}

static void upscale_band(void *ctx, uint32_t band, uint32_t worker)
{
    const upscale_job *u = ctx;
    const vf_framebuffer *fb = u->fb;
    const size_t n = (size_t)fb->width * 3;
    uint16_t *buf[2] = {u->hrows + (size_t)worker * 2 * n, u->hrows + ((size_t)worker * 2 + 1) * n};
    int tag[2] = {-1, -1}; /* the source row each buffer holds */
    int y0 = (int)((int64_t)fb->height * band / UPSCALE_BANDS);
    int y1 = (int)((int64_t)fb->height * (band + 1) / UPSCALE_BANDS);
    for (int y = y0; y < y1; y++) {
        int sy;
        uint32_t wy;
        up_coord(y, fb->height, u->lh, &sy, &wy);
        int s1 = wy ? sy + 1 : sy;
        int i0 = tag[0] == sy ? 0 : (tag[1] == sy ? 1 : -1);
        if (i0 < 0) {
            i0 = tag[0] == s1 ? 1 : 0;
            up_across(u, sy, buf[i0]);
            tag[i0] = sy;
        }
        int i1 = s1 == sy ? i0 : (tag[0] == s1 ? 0 : (tag[1] == s1 ? 1 : -1));
        if (i1 < 0) {
            i1 = 1 - i0;
            up_across(u, s1, buf[i1]);
            tag[i1] = s1;
        }
        const uint16_t *h0 = buf[i0], *h1 = buf[i1];
        uint8_t *dst = fb->rgb + (size_t)y * fb->stride;
        size_t i = 0;
#if defined(__SSE2__)
        const __m128i w0 = _mm_set1_epi16((short)(256u - wy)), w1 = _mm_set1_epi16((short)wy);
        const __m128i rnd = _mm_set1_epi32(32768);
        for (; i + 16 <= n; i += 16) {
            __m128i r[2];
            for (int k = 0; k < 2; k++) {
                __m128i a = _mm_loadu_si128((const __m128i *)(const void *)(h0 + i + 8 * k));
                __m128i b = _mm_loadu_si128((const __m128i *)(const void *)(h1 + i + 8 * k));
                __m128i al = _mm_mullo_epi16(a, w0), ah = _mm_mulhi_epu16(a, w0);
                __m128i bl = _mm_mullo_epi16(b, w1), bh = _mm_mulhi_epu16(b, w1);
                __m128i lo = _mm_add_epi32(_mm_add_epi32(_mm_unpacklo_epi16(al, ah),
                                                         _mm_unpacklo_epi16(bl, bh)),
                                           rnd);
                __m128i hi = _mm_add_epi32(_mm_add_epi32(_mm_unpackhi_epi16(al, ah),
                                                         _mm_unpackhi_epi16(bl, bh)),
                                           rnd);
                r[k] = _mm_packs_epi32(_mm_srli_epi32(lo, 16), _mm_srli_epi32(hi, 16));
            }
            _mm_storeu_si128((__m128i *)(void *)(dst + i), _mm_packus_epi16(r[0], r[1]));
        }
#endif
        for (; i < n; i++)
            dst[i] = (uint8_t)((h0[i] * (256u - wy) + h1[i] * wy + 32768u) >> 16);
    }
}

void frame_upscale(const uint8_t *lo, int lw, int lh, const vf_framebuffer *fb, uint32_t *xmap,
                   uint16_t *hrows, pool *p)
{
    for (int x = 0; x < fb->width; x++) {
        int sx;
        uint32_t wx;
        up_coord(x, fb->width, lw, &sx, &wx);
        xmap[x] = (3u * (uint32_t)sx) << 8 | wx;
    }
    upscale_job u = {lo, lw, lh, fb, xmap, hrows};
    pool_run(p, upscale_band, &u, UPSCALE_BANDS);
}
