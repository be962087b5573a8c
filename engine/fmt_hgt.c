/* fmt_hgt — SRTM HGT reader. The size alone tells the grid; the name tells
 * where it is. */
#include "fmt_hgt.h"

#include <math.h>
#include <string.h>

int fmt_hgt_name_origin(const char *name, int *lat, int *lon)
{
    if (!name)
        return -1;
    const char *b = strrchr(name, '/');
    b = b ? b + 1 : name;
    char ns = b[0], ew;
    if (ns != 'N' && ns != 'S' && ns != 'n' && ns != 's')
        return -1;
    int d[5];
    for (int i = 0; i < 2; i++) {
        if (b[1 + i] < '0' || b[1 + i] > '9')
            return -1;
        d[i] = b[1 + i] - '0';
    }
    ew = b[3];
    if (ew != 'E' && ew != 'W' && ew != 'e' && ew != 'w')
        return -1;
    for (int i = 0; i < 3; i++) {
        if (b[4 + i] < '0' || b[4 + i] > '9')
            return -1;
        d[2 + i] = b[4 + i] - '0';
    }
    int la = d[0] * 10 + d[1], lo = d[2] * 100 + d[3] * 10 + d[4];
    if (la > 90 || lo > 180)
        return -1;
    *lat = (ns == 'S' || ns == 's') ? -la : la;
    *lon = (ew == 'W' || ew == 'w') ? -lo : lo;
    return 0;
}

vf_status fmt_hgt_read(const uint8_t *buf, size_t len, const char *name, arena *a, raster *out,
                       vf_err *e)
{
    int n;
    if (len == (size_t)1201 * 1201 * 2)
        n = 1201;
    else if (len == (size_t)3601 * 3601 * 2)
        n = 3601;
    else
        return err_set(e, VF_ERR_FORMAT,
                       "HGT: %zu bytes is neither 1201x1201 nor 3601x3601 16-bit posts", len);
    vf_status st = fmt_raster_alloc(a, n, n, 1, VF_TYPE_S16, out, e);
    if (st)
        return st;
    size_t cnt = (size_t)n * (size_t)n, voids = 0;
    for (size_t i = 0; i < cnt; i++) {
        int v = (int16_t)fmt_be16(buf + 2 * i);
        if (v == HGT_VOID) {
            out->data[i] = NAN;
            voids++;
        } else {
            out->data[i] = (float)v;
        }
    }
    out->voids = voids;
    int lat, lon;
    if (fmt_hgt_name_origin(name, &lat, &lon) == 0) {
        out->g.valid = 1;
        out->g.geographic = 1;
        out->g.west = lon;
        out->g.south = lat;
        out->g.east = lon + 1;
        out->g.north = lat + 1;
        out->g.dx = out->g.dy = 3600.0 / (n - 1);
    }
    return VF_OK;
}
