/* pack — .vfp layout, tile codec and validating reader (see pack.h).
 *
 * Header fields (byte offset: field):
 *     0 magic "VFLYPAK1"      8 u32 version      12 u32 header bytes (256)
 *    16 u32 width            20 u32 height       24 u32 tile
 *    28 u32 levels           32 u32 tile count   36 u32 flags (bit 0 colour)
 *    40 f64 spacing x        48 f64 spacing y    56 f64 hmin   64 f64 hmax
 *    72 f64 dz               80 u64 max volume bytes   88 u64 max scratch bytes
 *    96 u32 geo valid       100 u32 geographic  104 f64 west, south, east,
 *   north, dx, dy (to 152)  152 u64 index offset 160 u64 data offset
 *   168 u64 file bytes      176 u32 record bytes 180 u32 apron
 *   184 f64 splat sigma     192..251 zero       252 u32 CRC-32 of bytes 0..251
 * Version 2 added the apron, the splat sigma and the pack-wide height
 * lattice (qstep is derived from hmin/hmax, not stored). Version 3: level
 * l is voxelized with voxels dz * 2^l high (dz stays level 0's), so the
 * max volume bytes of a version-2 pack would not size its tiles.
 * The reader recomputes the plan from width/height/tile and refuses a
 * header whose stored counts or offsets disagree: every later offset check
 * can then trust the level tables. */
#include "pack.h"
#include "volume.h"

#include <math.h>
#include <string.h>

static void put32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        p[i] = (uint8_t)(v >> (8 * i));
}
static void put64(uint8_t *p, uint64_t v)
{
    for (int i = 0; i < 8; i++)
        p[i] = (uint8_t)(v >> (8 * i));
}
static void putf64(uint8_t *p, double d)
{
    uint64_t v;
    memcpy(&v, &d, 8);
    put64(p, v);
}
static void putf32(uint8_t *p, float f)
{
    uint32_t v;
    memcpy(&v, &f, 4);
    put32(p, v);
}
static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}
static uint64_t get64(const uint8_t *p) { return (uint64_t)get32(p) | (uint64_t)get32(p + 4) << 32; }
static double getf64(const uint8_t *p)
{
    uint64_t v = get64(p);
    double d;
    memcpy(&d, &v, 8);
    return d;
}
static float getf32(const uint8_t *p)
{
    uint32_t v = get32(p);
    float f;
    memcpy(&f, &v, 4);
    return f;
}

/* Eight bytes a step (slicing): t[k][b] is the CRC register after byte b
 * followed by k zero bytes, so the eight lookups of a step XOR to what eight
 * byte steps give. The same value as one byte at a time. */
uint32_t pack_crc32(const uint8_t *p, size_t n)
{
    uint32_t t[8][256];
    for (uint32_t i = 0; i < 256; i++) {
        uint32_t c = i;
        for (int k = 0; k < 8; k++)
            c = c & 1 ? 0xEDB88320u ^ (c >> 1) : c >> 1;
        t[0][i] = c;
    }
    uint32_t c = 0xFFFFFFFFu;
    size_t i = 0;
    if (n >= 4096) { /* the other tables cost about 2 KB of byte steps */
        for (int k = 1; k < 8; k++)
            for (uint32_t b = 0; b < 256; b++)
                t[k][b] = (t[k - 1][b] >> 8) ^ t[0][t[k - 1][b] & 0xFF];
        for (; i + 8 <= n; i += 8) {
            const uint8_t *q = p + i;
            uint32_t lo = c ^ ((uint32_t)q[0] | (uint32_t)q[1] << 8 | (uint32_t)q[2] << 16 |
                               (uint32_t)q[3] << 24);
            uint32_t hi = (uint32_t)q[4] | (uint32_t)q[5] << 8 | (uint32_t)q[6] << 16 |
                          (uint32_t)q[7] << 24;
            c = t[7][lo & 0xFF] ^ t[6][(lo >> 8) & 0xFF] ^ t[5][(lo >> 16) & 0xFF] ^
                t[4][lo >> 24] ^ t[3][hi & 0xFF] ^ t[2][(hi >> 8) & 0xFF] ^
                t[1][(hi >> 16) & 0xFF] ^ t[0][hi >> 24];
        }
    }
    for (; i < n; i++)
        c = t[0][(c ^ p[i]) & 0xFF] ^ (c >> 8);
    return c ^ 0xFFFFFFFFu;
}

uint32_t pack_apron_for(double sigma)
{
    uint32_t r = 0;
    if (sigma > 0) {
        double c = ceil(2.0 * sigma);
        r = c < 1 ? 1 : c > 8 ? 8 : (uint32_t)c;
    }
    return r + 2;
}

void pack_set_range(pack_info *pi, double hmin, double hmax)
{
    pi->hmin = hmin;
    pi->hmax = hmax;
    pi->qstep = hmax > hmin ? (hmax - hmin) / 65534.0 : 1.0;
}

vf_status pack_plan(pack_info *pi, uint32_t width, uint32_t height, uint32_t tile, int has_color,
                    double sx, double sy, double sigma, vf_err *e)
{
    memset(pi, 0, sizeof *pi);
    if (width < 1 || height < 1 || width > (1u << 24) || height > (1u << 24))
        return err_set(e, VF_ERR_RANGE, "pack: grid %ux%u outside 1..16777216", width, height);
    if (tile < PACK_MIN_TILE || tile > PACK_MAX_TILE || (tile & (tile - 1)))
        return err_set(e, VF_ERR_RANGE, "pack: tile %u is not a power of two in %d..%d", tile,
                       PACK_MIN_TILE, PACK_MAX_TILE);
    if (!(sx > 0) || !(sy > 0) || !isfinite(sx) || !isfinite(sy))
        return err_set(e, VF_ERR_RANGE, "pack: post spacing %g x %g m", sx, sy);
    if (!(sigma >= 0) || sigma > PACK_MAX_SIGMA)
        return err_set(e, VF_ERR_RANGE, "pack: splat sigma %g outside 0..%g", sigma,
                       PACK_MAX_SIGMA);
    pi->width = width;
    pi->height = height;
    pi->tile = tile;
    pi->has_color = has_color ? 1 : 0;
    pi->spacing_x = sx;
    pi->spacing_y = sy;
    pi->splat_sigma = sigma;
    pi->apron = pack_apron_for(sigma);
    pi->side = tile + 2 * pi->apron;
    pi->record_bytes = pi->side * pi->side * (has_color ? 5u : 2u);
    pi->qstep = 1.0;
    uint64_t count = 0;
    uint32_t w = width, h = height, l = 0;
    for (;;) {
        if (l == PACK_MAX_LEVELS)
            return err_set(e, VF_ERR_RANGE, "pack: more than %d levels", PACK_MAX_LEVELS);
        pi->lw[l] = w;
        pi->lh[l] = h;
        pi->tx[l] = (w + tile - 1) / tile;
        pi->ty[l] = (h + tile - 1) / tile;
        pi->first[l] = (uint32_t)count;
        count += (uint64_t)pi->tx[l] * pi->ty[l];
        l++;
        if (w <= tile && h <= tile)
            break;
        w = (w + 1) / 2;
        h = (h + 1) / 2;
    }
    if (count > (1u << 24))
        return err_set(e, VF_ERR_RANGE, "pack: %llu tiles", (unsigned long long)count);
    pi->levels = l;
    pi->tile_count = (uint32_t)count;
    pi->index_offset = PACK_HEADER_BYTES;
    pi->data_offset = pi->index_offset + count * PACK_ENTRY_BYTES;
    pi->file_bytes = pi->data_offset + count * pi->record_bytes;
    pi->data_end = pi->file_bytes;
    pi->dz = volume_terrain_dz(sx, sy);
    return VF_OK;
}

void pack_tile_extent(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty, int *nx,
                      int *ny)
{
    uint32_t x0 = tx * pi->tile, y0 = ty * pi->tile;
    uint32_t w = pi->lw[level] - x0, h = pi->lh[level] - y0;
    *nx = (int)(w < pi->tile ? w : pi->tile);
    *ny = (int)(h < pi->tile ? h : pi->tile);
}

void pack_write_header(const pack_info *pi, uint8_t *o)
{
    memset(o, 0, PACK_HEADER_BYTES);
    memcpy(o, PACK_MAGIC, 8);
    put32(o + 8, PACK_VERSION);
    put32(o + 12, PACK_HEADER_BYTES);
    put32(o + 16, pi->width);
    put32(o + 20, pi->height);
    put32(o + 24, pi->tile);
    put32(o + 28, pi->levels);
    put32(o + 32, pi->tile_count);
    put32(o + 36, pi->has_color);
    putf64(o + 40, pi->spacing_x);
    putf64(o + 48, pi->spacing_y);
    putf64(o + 56, pi->hmin);
    putf64(o + 64, pi->hmax);
    putf64(o + 72, pi->dz);
    put64(o + 80, pi->max_volume_bytes);
    put64(o + 88, pi->max_scratch_bytes);
    put32(o + 96, (uint32_t)pi->g.valid);
    put32(o + 100, (uint32_t)pi->g.geographic);
    putf64(o + 104, pi->g.west);
    putf64(o + 112, pi->g.south);
    putf64(o + 120, pi->g.east);
    putf64(o + 128, pi->g.north);
    putf64(o + 136, pi->g.dx);
    putf64(o + 144, pi->g.dy);
    put64(o + 152, pi->index_offset);
    put64(o + 160, pi->data_offset);
    put64(o + 168, pi->file_bytes);
    put32(o + 176, pi->record_bytes);
    put32(o + 180, pi->apron);
    putf64(o + 184, pi->splat_sigma);
    put32(o + 192, pi->ready);
    put32(o + 196, pi->ready_layout);
    putf64(o + 200, pi->ready_thr);
    putf64(o + 208, pi->ready_sun[0]);
    putf64(o + 216, pi->ready_sun[1]);
    putf64(o + 224, pi->ready_sun[2]);
    put64(o + 232, pi->ready_total);
    put32(o + 240, pi->ready_max);
    put32(o + 252, pack_crc32(o, 252));
}

void pack_write_entry(const pack_entry *en, uint8_t *o)
{
    put64(o, en->offset);
    put32(o + 8, en->bytes);
    put32(o + 12, en->crc);
    putf32(o + 16, en->hmin);
    putf32(o + 20, en->hmax);
    put32(o + 24, en->flags);
    put32(o + 28, 0);
    put64(o + 32, en->ready_offset);
    put32(o + 40, en->ready_bytes);
    put32(o + 44, en->ready_crc);
}

void pack_set_ready(pack_info *pi, uint64_t total, uint32_t largest)
{
    if (total == 0) {
        pi->ready = 0;
        pi->ready_layout = pi->ready_max = 0;
        pi->ready_thr = 0;
        pi->ready_sun[0] = pi->ready_sun[1] = pi->ready_sun[2] = 0;
    } else {
        pi->ready = PACK_READY;
        pi->ready_max = largest;
    }
    pi->ready_total = total;
    pi->file_bytes = pi->data_end + total;
}

void pack_encode_tile(const pack_info *pi, const float *h, const uint8_t *rgb, uint8_t *out,
                      pack_entry *en)
{
    size_t n = (size_t)pi->side * pi->side;
    float lo = INFINITY, hi = -INFINITY;
    int own = 0; /* valid posts of the tile itself (not the apron) */
    uint32_t a = pi->apron, T = pi->tile;
    for (uint32_t r = 0; r < pi->side; r++)
        for (uint32_t c = 0; c < pi->side; c++) {
            size_t i = (size_t)r * pi->side + c;
            if (!isnan(h[i])) {
                lo = h[i] < lo ? h[i] : lo;
                hi = h[i] > hi ? h[i] : hi;
                own |= r >= a && r < a + T && c >= a && c < a + T;
            }
        }
    en->flags = own ? 0 : PACK_TILE_VOID;
    if (lo > hi)
        lo = hi = (float)pi->hmin;
    double inv = 1.0 / pi->qstep;
    for (size_t i = 0; i < n; i++) {
        uint32_t q = PACK_VOID_Q;
        if (!isnan(h[i])) {
            /* floor(y) clamped to 0 .. 65534: floor(y) < 0 iff y < 0, > 65534
             * iff y >= 65535, and in between it is y truncated */
            double y = ((double)h[i] - pi->hmin) * inv + 0.5;
            q = y < 0 ? 0 : y >= 65535 ? 65534 : (uint32_t)y;
        }
        out[2 * i] = (uint8_t)q;
        out[2 * i + 1] = (uint8_t)(q >> 8);
    }
    if (pi->has_color)
        memcpy(out + 2 * n, rgb, n * 3);
    en->bytes = pi->record_bytes;
    en->crc = pack_crc32(out, pi->record_bytes);
    en->ready_offset = 0; /* the packer's ready pass sets them */
    en->ready_bytes = en->ready_crc = 0;
    en->hmin = lo;
    en->hmax = hi;
}

vf_status pack_read_header(const uint8_t *b, size_t len, uint64_t file_bytes, pack_info *pi,
                           vf_err *e)
{
    if (len < PACK_HEADER_BYTES)
        return err_set(e, VF_ERR_FORMAT, "pack header: %zu bytes, need %d", len,
                       PACK_HEADER_BYTES);
    if (memcmp(b, PACK_MAGIC, 8) != 0)
        return err_set(e, VF_ERR_FORMAT, "not a vfly pack (bad magic)");
    if (get32(b + 8) < PACK_VERSION)
        return err_set(e, VF_ERR_UNSUPPORTED,
                       "pack version %u; this vfly reads version %d only (its levels are "
                       "voxelized with their own voxel height): rebuild it with `vfly pack`",
                       get32(b + 8), PACK_VERSION);
    if (get32(b + 8) != PACK_VERSION)
        return err_set(e, VF_ERR_UNSUPPORTED,
                       "pack version %u; this vfly reads version %d only (rebuild it with "
                       "`vfly pack`)",
                       get32(b + 8), PACK_VERSION);
    if (get32(b + 12) != PACK_HEADER_BYTES)
        return err_set(e, VF_ERR_FORMAT, "pack header size %u", get32(b + 12));
    if (get32(b + 252) != pack_crc32(b, 252))
        return err_set(e, VF_ERR_FORMAT, "pack header checksum mismatch");
    uint32_t flags = get32(b + 36);
    if (flags > 1)
        return err_set(e, VF_ERR_FORMAT, "pack flags 0x%x", flags);
    vf_err pe;
    if (pack_plan(pi, get32(b + 16), get32(b + 20), get32(b + 24), (int)flags, getf64(b + 40),
                  getf64(b + 48), getf64(b + 184), &pe) != VF_OK)
        return err_set(e, VF_ERR_FORMAT, "pack header: %s", pe.msg);
    pi->ready = get32(b + 192);
    pi->ready_layout = get32(b + 196);
    pi->ready_thr = getf64(b + 200);
    for (int k = 0; k < 3; k++)
        pi->ready_sun[k] = getf64(b + 208 + 8 * k);
    pi->ready_total = get64(b + 232);
    pi->ready_max = get32(b + 240);
    if (pi->ready > PACK_READY || get32(b + 244) || get32(b + 248))
        return err_set(e, VF_ERR_FORMAT, "pack header: ready flags 0x%x", pi->ready);
    if (pi->ready) {
        double sl = 0;
        for (int k = 0; k < 3; k++)
            sl += pi->ready_sun[k] * pi->ready_sun[k];
        if (pi->ready_total == 0 || pi->ready_total > ((uint64_t)1 << 46) ||
            pi->ready_max < PACK_READY_MIN || pi->ready_max > pi->ready_total ||
            !(pi->ready_thr > 0 && pi->ready_thr < 255) || !(fabs(sl - 1) < 1e-6))
            return err_set(e, VF_ERR_FORMAT,
                           "pack header: ready records (%llu bytes, largest %u, threshold %g)",
                           (unsigned long long)pi->ready_total, pi->ready_max, pi->ready_thr);
    } else if (pi->ready_total || pi->ready_max || pi->ready_layout || pi->ready_thr != 0) {
        return err_set(e, VF_ERR_FORMAT, "pack header: ready fields without ready records");
    }
    pi->file_bytes = pi->data_end + pi->ready_total;
    if (get32(b + 28) != pi->levels || get32(b + 32) != pi->tile_count ||
        get64(b + 152) != pi->index_offset || get64(b + 160) != pi->data_offset ||
        get64(b + 168) != pi->file_bytes || get32(b + 176) != pi->record_bytes ||
        get32(b + 180) != pi->apron)
        return err_set(e, VF_ERR_FORMAT, "pack header: counts or offsets disagree with the grid");
    pack_set_range(pi, getf64(b + 56), getf64(b + 64));
    pi->dz = getf64(b + 72);
    pi->max_volume_bytes = get64(b + 80);
    pi->max_scratch_bytes = get64(b + 88);
    if (!isfinite(pi->hmin) || !isfinite(pi->hmax) || pi->hmin > pi->hmax ||
        fabs(pi->hmin) > 1e6 || fabs(pi->hmax) > 1e6)
        return err_set(e, VF_ERR_FORMAT, "pack height range %g..%g", pi->hmin, pi->hmax);
    if (!(pi->dz > 0) || !isfinite(pi->dz) || (pi->hmax - pi->hmin) / pi->dz > 60000)
        return err_set(e, VF_ERR_FORMAT, "pack voxel height %g m", pi->dz);
    if (pi->max_volume_bytes == 0 || pi->max_volume_bytes > ((uint64_t)1 << 36) ||
        pi->max_scratch_bytes > ((uint64_t)1 << 36))
        return err_set(e, VF_ERR_FORMAT, "pack tile sizes %llu / %llu bytes",
                       (unsigned long long)pi->max_volume_bytes,
                       (unsigned long long)pi->max_scratch_bytes);
    pi->g.valid = (int)get32(b + 96);
    pi->g.geographic = (int)get32(b + 100);
    pi->g.west = getf64(b + 104);
    pi->g.south = getf64(b + 112);
    pi->g.east = getf64(b + 120);
    pi->g.north = getf64(b + 128);
    pi->g.dx = getf64(b + 136);
    pi->g.dy = getf64(b + 144);
    if (pi->g.valid != 0 && pi->g.valid != 1)
        return err_set(e, VF_ERR_FORMAT, "pack georeference flag %d", pi->g.valid);
    if (file_bytes && file_bytes != pi->file_bytes)
        return err_set(e, VF_ERR_FORMAT, "pack is %llu bytes, header says %llu (truncated?)",
                       (unsigned long long)file_bytes, (unsigned long long)pi->file_bytes);
    return VF_OK;
}

vf_status pack_read_index(const pack_info *pi, const uint8_t *b, size_t len, pack_entry *out,
                          vf_err *e)
{
    if (len / PACK_ENTRY_BYTES < pi->tile_count)
        return err_set(e, VF_ERR_FORMAT, "pack index: %zu bytes for %u tiles", len,
                       pi->tile_count);
    for (uint32_t i = 0; i < pi->tile_count; i++) {
        const uint8_t *p = b + (size_t)i * PACK_ENTRY_BYTES;
        pack_entry *en = &out[i];
        en->offset = get64(p);
        en->bytes = get32(p + 8);
        en->crc = get32(p + 12);
        en->hmin = getf32(p + 16);
        en->hmax = getf32(p + 20);
        en->flags = get32(p + 24);
        en->ready_offset = get64(p + 32);
        en->ready_bytes = get32(p + 40);
        en->ready_crc = get32(p + 44);
        if (get32(p + 28) != 0)
            return err_set(e, VF_ERR_FORMAT, "pack index: tile %u reserved field 0x%x", i,
                           get32(p + 28));
        if (en->ready_bytes == 0 ? en->ready_offset != 0 || en->ready_crc != 0
                                 : !pi->ready || en->ready_bytes < PACK_READY_MIN ||
                                       en->ready_bytes > pi->ready_max ||
                                       en->ready_offset < pi->data_end ||
                                       en->ready_offset > pi->file_bytes - en->ready_bytes)
            return err_set(e, VF_ERR_FORMAT,
                           "pack index: tile %u ready record at %llu+%u outside the ready data",
                           i, (unsigned long long)en->ready_offset, en->ready_bytes);
        if (en->bytes != pi->record_bytes || en->offset < pi->data_offset ||
            en->offset > pi->data_end - en->bytes)
            return err_set(e, VF_ERR_FORMAT, "pack index: tile %u at %llu+%u outside the data",
                           i, (unsigned long long)en->offset, en->bytes);
        if (!isfinite(en->hmin) || !isfinite(en->hmax) || en->hmin > en->hmax ||
            en->hmin < pi->hmin - 1 || en->hmax > pi->hmax + 1 || en->flags > 1)
            return err_set(e, VF_ERR_FORMAT, "pack index: tile %u height range %g..%g", i,
                           (double)en->hmin, (double)en->hmax);
    }
    return VF_OK;
}

vf_status pack_decode_tile(const pack_info *pi, const pack_entry *en, const uint8_t *b, size_t len,
                           float *h, uint8_t *rgb, vf_err *e)
{
    if (len < en->bytes)
        return err_set(e, VF_ERR_IO, "pack tile: short read (%zu of %u bytes)", len, en->bytes);
    uint32_t crc = pack_crc32(b, en->bytes);
    if (crc != en->crc)
        return err_set(e, VF_ERR_FORMAT, "pack tile at %llu: checksum mismatch",
                       (unsigned long long)en->offset);
    size_t n = (size_t)pi->side * pi->side;
    for (size_t i = 0; i < n; i++) {
        uint32_t q = (uint32_t)b[2 * i] | (uint32_t)b[2 * i + 1] << 8;
        h[i] = q == PACK_VOID_Q ? NAN : (float)(pi->hmin + q * pi->qstep);
    }
    if (rgb && pi->has_color)
        memcpy(rgb, b + 2 * n, n * 3);
    else if (rgb)
        memset(rgb, 160, n * 3);
    return VF_OK;
}

void pack_downsample(const float *in, int w, int h, int ch, float *out)
{
    int ow = (w + 1) / 2, oh = (h + 1) / 2;
    for (int j = 0; j < oh; j++)
        for (int i = 0; i < ow; i++)
            for (int c = 0; c < ch; c++) {
                double sum = 0;
                int n = 0;
                for (int dy = 0; dy < 2; dy++)
                    for (int dx = 0; dx < 2; dx++) {
                        int x = 2 * i + dx, y = 2 * j + dy;
                        if (x >= w || y >= h)
                            continue;
                        float v = in[((size_t)y * (size_t)w + (size_t)x) * (size_t)ch + (size_t)c];
                        if (!isnan(v)) {
                            sum += v;
                            n++;
                        }
                    }
                out[((size_t)j * (size_t)ow + (size_t)i) * (size_t)ch + (size_t)c] =
                    n ? (float)(sum / n) : NAN;
            }
}

void pack_extract_tile(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                       const float *elev, const float *color, int color_ch, float *h, uint8_t *rgb)
{
    uint32_t S = pi->side, lh = pi->lh[level], lw = pi->lw[level];
    /* pack_rec_post row by row: a record row is one raster row (or none),
     * its valid posts one run of columns [c0, c1) */
    int64_t i0 = (int64_t)tx * pi->tile - pi->apron;
    uint32_t c0 = i0 < 0 ? (uint32_t)(-i0) : 0;
    int64_t ce = (int64_t)lw - i0;
    uint32_t c1 = ce < 0 ? 0 : ce > (int64_t)S ? S : (uint32_t)ce;
    c0 = c0 > c1 ? c1 : c0;
    for (uint32_t r = 0; r < S; r++) {
        int64_t js = (int64_t)ty * pi->tile - pi->apron + (pi->side - 1 - r);
        size_t o0 = (size_t)r * S;
        uint32_t a = c0, b = c1;
        if (js < 0 || js >= (int64_t)lh)
            a = b = S; /* the whole row is void */
        for (uint32_t c = 0; c < S; c++)
            if (c < a || c >= b)
                h[o0 + c] = NAN;
        if (rgb) {
            memset(rgb + 3 * o0, 0, 3 * (size_t)(a < S ? a : S));
            if (b < S)
                memset(rgb + 3 * (o0 + b), 0, 3 * (size_t)(S - b));
        }
        if (a >= b)
            continue;
        size_t src0 = (lh - 1 - (size_t)js) * lw + (size_t)(i0 + a); /* raster row, north first */
        for (uint32_t c = a; c < b; c++)
            h[o0 + c] = elev[src0 + (c - a)];
        if (!rgb)
            continue;
        uint8_t *out = rgb + 3 * (o0 + a);
        if (!color) { /* 160 clamps and rounds to 160 */
            memset(out, 160, 3 * (size_t)(b - a));
            continue;
        }
        size_t ch = (size_t)color_ch;
        const float *src = color + src0 * ch;
        for (uint32_t c = a; c < b; c++, src += ch, out += 3)
            for (int k = 0; k < 3; k++) {
                float v = src[color_ch >= 3 ? k : 0];
                v = isnan(v) ? 0 : v < 0 ? 0 : v > 255 ? 255 : v;
                out[k] = (uint8_t)(v + 0.5f);
            }
    }
}
