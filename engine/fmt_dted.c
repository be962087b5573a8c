/* fmt_dted — DTED reader. The cell is stored column by column (one record
 * per longitude line, posts south to north); the raster is north-up, so
 * post j of record i lands at row ny-1-j, column i. Every record is checked
 * (sentinel, checksum) before its posts are used; counts come from the UHL
 * and are checked against the buffer length before anything is allocated. */
#include "fmt_dted.h"

#include <math.h>
#include <string.h>

int fmt_dted_post(const uint8_t p[2])
{
    int v = ((p[0] & 0x7f) << 8) | p[1];
    if (p[0] & 0x80) {
        v = -v;
        /* some producers wrote two's complement: reinterpret as GDAL does */
        if (v < -16000 && v != DTED_VOID)
            v = (int)(int16_t)(uint16_t)((p[0] << 8) | p[1]);
    }
    return v;
}

int fmt_dted_lon_lines(int lat_points, int south_lat)
{
    int ref = south_lat < 0 ? -(south_lat + 1) : south_lat;
    int div = ref < 50 ? 1 : ref < 70 ? 2 : ref < 75 ? 3 : ref < 80 ? 4 : 6;
    return (lat_points - 1) / div + 1;
}

/* n ASCII digits at p (leading blanks allowed); -1 when not a number. */
static long digits(const uint8_t *p, int n)
{
    long v = 0;
    int i = 0, any = 0;
    while (i < n && p[i] == ' ')
        i++;
    for (; i < n; i++) {
        if (p[i] < '0' || p[i] > '9')
            return -1;
        v = v * 10 + (p[i] - '0');
        any = 1;
    }
    return any ? v : -1;
}

/* DDDMMSS at p (7 characters) in degrees, -1 when malformed. */
static double dms(const uint8_t *p)
{
    long d = digits(p, 3), m = digits(p + 3, 2), s = digits(p + 5, 2);
    if (d < 0 || m < 0 || s < 0 || m > 59 || s > 59)
        return -1;
    return (double)d + (double)m / 60.0 + (double)s / 3600.0;
}

vf_status fmt_dted_read(const uint8_t *buf, size_t len, arena *a, raster *out, vf_err *e)
{
    size_t off = 0;
    while (off + 3 <= len && off < 4 * 80 &&
           (memcmp(buf + off, "VOL", 3) == 0 || memcmp(buf + off, "HDR", 3) == 0))
        off += 80;
    if (len < off + DTED_UHL_SIZE)
        return err_set(e, VF_ERR_FORMAT, "DTED: truncated before the UHL record (%zu bytes)",
                       len);
    const uint8_t *uhl = buf + off;
    if (memcmp(uhl, "UHL", 3) != 0)
        return err_set(e, VF_ERR_FORMAT, "DTED: no UHL record at byte %zu", off);
    size_t data_off = off + DTED_UHL_SIZE + DTED_DSI_SIZE + DTED_ACC_SIZE;
    if (len < data_off)
        return err_set(e, VF_ERR_FORMAT,
                       "DTED: truncated in the DSI/ACC records (%zu of %zu header bytes)", len,
                       data_off);
    if (memcmp(uhl + DTED_UHL_SIZE, "DSI", 3) != 0)
        return err_set(e, VF_ERR_FORMAT, "DTED: DSI record missing");
    if (memcmp(uhl + DTED_UHL_SIZE + DTED_DSI_SIZE, "ACC", 3) != 0)
        return err_set(e, VF_ERR_FORMAT, "DTED: ACC record missing");

    /* UHL fields, 1-based byte positions as in the specification */
    double lon = dms(uhl + 4), lat = dms(uhl + 12);
    uint8_t hlon = uhl[11], hlat = uhl[19];
    long dlon = digits(uhl + 20, 4), dlat = digits(uhl + 24, 4);
    long nx = digits(uhl + 47, 4), ny = digits(uhl + 51, 4);
    if (lon < 0 || lat < 0)
        return err_set(e, VF_ERR_FORMAT, "DTED: UHL origin is not DDDMMSSH");
    if (dlon <= 0 || dlat <= 0)
        return err_set(e, VF_ERR_FORMAT, "DTED: UHL post interval missing or zero");
    if (nx <= 0 || ny <= 0)
        return err_set(e, VF_ERR_FORMAT, "DTED: UHL longitude lines / latitude points missing");
    /* MIL-D-89020 before amendment 1 swapped the two fields; the hemisphere
     * letters tell (as GDAL detects it). */
    if (hlon == 'N' || hlon == 'S') {
        double t = lon;
        lon = lat;
        lat = t;
        uint8_t th = hlon;
        hlon = hlat;
        hlat = th;
    }
    if ((hlon != 'E' && hlon != 'W') || (hlat != 'N' && hlat != 'S'))
        return err_set(e, VF_ERR_FORMAT, "DTED: UHL hemisphere letters '%c' '%c'",
                       hlon >= 32 && hlon < 127 ? hlon : '?',
                       hlat >= 32 && hlat < 127 ? hlat : '?');
    if (hlon == 'W')
        lon = -lon;
    if (hlat == 'S')
        lat = -lat;

    size_t rec = 12 + 2 * (size_t)ny;
    size_t need = data_off + (size_t)nx * rec;
    if (len < need)
        return err_set(e, VF_ERR_FORMAT,
                       "DTED: truncated: %zu bytes, but %ld records of %zu bytes need %zu", len,
                       nx, rec, need);
    vf_status st = fmt_raster_alloc(a, (int)nx, (int)ny, 1, VF_TYPE_S16, out, e);
    if (st)
        return st;

    size_t voids = 0;
    for (long i = 0; i < nx; i++) {
        const uint8_t *r = buf + data_off + (size_t)i * rec;
        if (r[0] != 0xAA)
            return err_set(e, VF_ERR_FORMAT,
                           "DTED: data record %ld (longitude line %ld): sentinel 0x%02X, not 0xAA",
                           i + 1, i, r[0]);
        uint32_t sum = 0;
        for (size_t k = 0; k < rec - 4; k++)
            sum += r[k];
        uint32_t stored = fmt_be32(r + rec - 4);
        if (sum != stored)
            return err_set(e, VF_ERR_FORMAT,
                           "DTED: data record %ld (longitude line %ld): bad checksum "
                           "(stored %u, computed %u)",
                           i + 1, i, stored, sum);
        for (long j = 0; j < ny; j++) {
            int v = fmt_dted_post(r + 8 + 2 * j);
            float *dst = &out->data[(size_t)(ny - 1 - j) * (size_t)nx + (size_t)i];
            if (v == DTED_VOID) {
                *dst = NAN;
                voids++;
            } else {
                *dst = (float)v;
            }
        }
    }
    out->voids = voids;
    out->g.valid = 1;
    out->g.geographic = 1;
    out->g.dx = (double)dlon / 10.0;
    out->g.dy = (double)dlat / 10.0;
    out->g.west = lon;
    out->g.south = lat;
    out->g.east = lon + (double)(nx - 1) * out->g.dx / 3600.0;
    out->g.north = lat + (double)(ny - 1) * out->g.dy / 3600.0;
    return VF_OK;
}
