/* maxpyr — one builder for the engine's max pyramids (see maxpyr.h).
 *
 * The bodies are written once, for an element type T with LOWEST its
 * smallest value, and stamped out for uint16_t (column tops) and float
 * (heights). The reduction compares in a fixed order starting from
 * LOWEST, so its result (down to which of two equal floats, and to how a
 * NaN would be passed over) does not depend on how a level is split into
 * rows among threads. */
#include "maxpyr.h"

#include <string.h>

int maxpyr_shape(int w, int h, int maxl, int *ws, int *hs)
{
    int l = 0;
    while (l < maxl) {
        ws[l] = w;
        hs[l] = h;
        l++;
        if (w == 1 && h == 1)
            break;
        w = (w + 1) / 2;
        h = (h + 1) / 2;
    }
    return l;
}

size_t maxpyr_bytes(int w, int h, int maxl, size_t esize)
{
    int ws[MAXPYR_MAX_LEVELS], hs[MAXPYR_MAX_LEVELS];
    int n = maxpyr_shape(w, h, maxl < MAXPYR_MAX_LEVELS ? maxl : MAXPYR_MAX_LEVELS, ws, hs);
    size_t b = 0;
    for (int l = 0; l < n; l++)
        b += (size_t)ws[l] * (size_t)hs[l] * esize + 64;
    return b;
}

#define MAXPYR_ALLOC(T, SUF)                                                                    \
    int maxpyr_alloc_##SUF(arena *a, int w, int h, int maxl, int from, int zero, int *ws,      \
                           int *hs, T **lv)                                                     \
    {                                                                                           \
        int n = maxpyr_shape(w, h, maxl, ws, hs);                                               \
        for (int l = from; l < n; l++) {                                                        \
            size_t cells = (size_t)ws[l] * (size_t)hs[l];                                       \
            lv[l] = zero ? arena_push_zero(a, cells * sizeof(T), 64)                            \
                         : arena_push_array(a, cells, sizeof(T), 64);                           \
            if (!lv[l])                                                                         \
                return 0;                                                                       \
        }                                                                                       \
        return n;                                                                               \
    }

#define MAXPYR_REDUCE(T, SUF, LOWEST)                                                           \
    void maxpyr_reduce_##SUF(const T *src, int sw, int sh, T *dst, int y0, int y1)              \
    {                                                                                           \
        int dw = (sw + 1) / 2, pairs = sw / 2;                                                  \
        for (int y = y0; y < y1; y++) {                                                         \
            /* an odd last row or column pairs with itself */                                   \
            const T *a = src + (size_t)(2 * y) * (size_t)sw;                                    \
            const T *b = 2 * y + 1 < sh ? a + sw : a;                                           \
            T *d = dst + (size_t)y * (size_t)dw;                                                \
            for (int x = 0; x < pairs; x++) {                                                   \
                T m = LOWEST;                                                                   \
                m = a[2 * x] > m ? a[2 * x] : m;                                                \
                m = a[2 * x + 1] > m ? a[2 * x + 1] : m;                                        \
                m = b[2 * x] > m ? b[2 * x] : m;                                                \
                m = b[2 * x + 1] > m ? b[2 * x + 1] : m;                                        \
                d[x] = m;                                                                       \
            }                                                                                   \
            if (pairs < dw) {                                                                   \
                T m = LOWEST;                                                                   \
                m = a[2 * pairs] > m ? a[2 * pairs] : m;                                        \
                m = b[2 * pairs] > m ? b[2 * pairs] : m;                                        \
                d[pairs] = m;                                                                   \
            }                                                                                   \
        }                                                                                       \
    }                                                                                           \
                                                                                                \
    void maxpyr_build_##SUF(T *const *lv, const int *ws, const int *hs, int levels)             \
    {                                                                                           \
        for (int l = 1; l < levels; l++)                                                        \
            maxpyr_reduce_##SUF(lv[l - 1], ws[l - 1], hs[l - 1], lv[l], 0, hs[l]);              \
    }

#define MAXPYR_CORNERS(T, SUF)                                                                  \
    void maxpyr_corners_##SUF(const T *src, int nx, int ny, T *dst)                             \
    {                                                                                           \
        for (int w = 0; w <= ny; w++) {                                                         \
            int j0 = clampi(w - 1, 0, ny - 1), j1 = clampi(w, 0, ny - 1);                 \
            const T *r0 = src + (size_t)j0 * (size_t)nx;                                        \
            const T *r1 = src + (size_t)j1 * (size_t)nx;                                        \
            T *d = dst + (size_t)w * (size_t)(nx + 1);                                          \
            for (int u = 0; u <= nx; u++) {                                                     \
                int i0 = clampi(u - 1, 0, nx - 1), i1 = clampi(u, 0, nx - 1);             \
                T z = r0[i0];                                                                   \
                z = r0[i1] > z ? r0[i1] : z;                                                    \
                z = r1[i0] > z ? r1[i0] : z;                                                    \
                z = r1[i1] > z ? r1[i1] : z;                                                    \
                d[u] = z;                                                                       \
            }                                                                                   \
        }                                                                                       \
    }

MAXPYR_ALLOC(uint16_t, u16)
MAXPYR_ALLOC(float, f32)
MAXPYR_REDUCE(uint16_t, u16, 0)
MAXPYR_REDUCE(float, f32, -INFINITY)
MAXPYR_CORNERS(uint16_t, u16)
MAXPYR_CORNERS(float, f32)
