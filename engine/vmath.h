/* vmath — small arithmetic helpers shared across engine/ (header only). */
#ifndef VF_VMATH_H
#define VF_VMATH_H

/* v clamped to [lo, hi] (lo <= hi). */
static inline int clampi(int v, int lo, int hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

/* o = a x b (o may be a or b). */
static inline void cross3(const double a[3], const double b[3], double o[3])
{
    double r0 = a[1] * b[2] - a[2] * b[1], r1 = a[2] * b[0] - a[0] * b[2],
           r2 = a[0] * b[1] - a[1] * b[0];
    o[0] = r0;
    o[1] = r1;
    o[2] = r2;
}

/* floorf without a libm call (the x86-64 baseline has no roundss); for
 * |x| far below 2^31. */
static inline int vm_ifloor(float x)
{
    int i = (int)x;
    return i - (x < (float)i);
}

#endif
