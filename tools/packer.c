/* packer — pack building: levels, per-tile measure + encode, header last.
 *
 * Tiles are written in index order as they are produced, so memory stays at
 * one tile (plus the levels of a raster source); the header and index are
 * written at the end, when the height range and the largest tile are known.
 * A reader that finds a bad header CRC (e.g. an interrupted build) refuses
 * the file. */
#include "packer.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "stream.h"

vf_status packer_build(pack_info *pi, packer_tile_fn src, void *src_user, packer_write_fn out,
                       void *out_user, arena *a, int progress, vf_err *e)
{
    arena_mark m = arena_get_mark(a);
    size_t n = (size_t)pi->side * pi->side;
    pack_entry *ent = arena_push_array(a, pi->tile_count, sizeof *ent, 64);
    float *h = arena_push_array(a, n, sizeof(float), 64);
    uint8_t *rgb = arena_push_array(a, n, 3, 64);
    uint8_t *rec = arena_push(a, pi->record_bytes, 64);
    uint8_t *idx = arena_push_array(a, pi->tile_count, PACK_ENTRY_BYTES, 64);
    if (!ent || !h || !rgb || !rec || !idx) {
        arena_rewind(a, m);
        return err_set(e, VF_ERR_NOMEM, "pack: %s", a->error);
    }
    /* pass 1: the height range, for the pack-wide quantisation lattice */
    double lo = INFINITY, hi = -INFINITY;
    for (unsigned l = 0; l < pi->levels; l++)
        for (uint32_t ty = 0; ty < pi->ty[l]; ty++)
            for (uint32_t tx = 0; tx < pi->tx[l]; tx++) {
                src(src_user, pi, l, tx, ty, h, rgb);
                for (size_t i = 0; i < n; i++)
                    if (!isnan(h[i])) {
                        lo = h[i] < lo ? h[i] : lo;
                        hi = h[i] > hi ? h[i] : hi;
                    }
            }
    if (lo > hi)
        lo = hi = 0;
    if (!isfinite(lo) || !isfinite(hi) || fabs(lo) > 1e6 || fabs(hi) > 1e6) {
        arena_rewind(a, m);
        return err_set(e, VF_ERR_RANGE, "pack: heights %g..%g m", lo, hi);
    }
    pack_set_range(pi, lo, hi);
    size_t max_bytes = 0, max_scratch = 0;
    int tty = progress && isatty(2);
    int last_pct = -1;
    vf_status s = VF_OK;
    uint32_t done = 0;
    for (unsigned l = 0; l < pi->levels && s == VF_OK; l++)
        for (uint32_t ty = 0; ty < pi->ty[l] && s == VF_OK; ty++)
            for (uint32_t tx = 0; tx < pi->tx[l] && s == VF_OK; tx++) {
                uint32_t id = pack_tile_id(pi, l, tx, ty);
                src(src_user, pi, l, tx, ty, h, rgb);
                pack_entry *en = &ent[id];
                pack_encode_tile(pi, h, rgb, rec, en);
                en->offset = pi->data_offset + (uint64_t)id * pi->record_bytes;
                if (!(en->flags & PACK_TILE_VOID)) {
                    /* measure on the decoded (quantised) posts, as loaded */
                    pack_decode_tile(pi, en, rec, pi->record_bytes, h, rgb, NULL);
                    volume v;
                    size_t bytes = 0, scr = 0;
                    arena_mark mm = arena_get_mark(a);
                    s = stream_model_tile(pi, l, tx, ty, h, rgb, a, NULL, &v, NULL, &bytes, &scr,
                                          e);
                    arena_rewind(a, mm);
                    max_bytes = bytes > max_bytes ? bytes : max_bytes;
                    max_scratch = scr > max_scratch ? scr : max_scratch;
                }
                if (s == VF_OK)
                    s = out(out_user, en->offset, rec, pi->record_bytes, e);
                done++;
                int pct = (int)(100.0 * done / pi->tile_count);
                if (tty && pct != last_pct) {
                    fprintf(stderr, "\rpack: %3d%% (%u/%u tiles)", pct, done, pi->tile_count);
                    last_pct = pct;
                }
            }
    if (tty)
        fputc('\n', stderr);
    if (s == VF_OK) {
        pi->max_volume_bytes = max_bytes ? max_bytes : 4096;
        pi->max_scratch_bytes = max_scratch;
        uint8_t hdr[PACK_HEADER_BYTES];
        pack_write_header(pi, hdr);
        for (uint32_t i = 0; i < pi->tile_count; i++)
            pack_write_entry(&ent[i], idx + (size_t)i * PACK_ENTRY_BYTES);
        s = out(out_user, pi->index_offset, idx, (size_t)pi->tile_count * PACK_ENTRY_BYTES, e);
        if (s == VF_OK)
            s = out(out_user, 0, hdr, sizeof hdr, e);
    }
    arena_rewind(a, m);
    return s;
}

vf_status packer_raster_prepare(packer_raster_src *src, const pack_info *pi, const raster *elev,
                                const raster *color, arena *a, vf_err *e)
{
    memset(src, 0, sizeof *src);
    if (elev->channels != 1)
        return err_set(e, VF_ERR_INVALID, "pack: elevation has %d channels, need 1",
                       elev->channels);
    size_t n0 = (size_t)elev->width * (size_t)elev->height;
    src->lev_h[0] = elev->data;
    if (color) {
        /* colour on the elevation's posts (nearest), 3 channels, 0..255 */
        float *c = arena_push_array(a, n0 * 3, sizeof(float), 64);
        if (!c)
            return err_set(e, VF_ERR_NOMEM, "pack: colour: %s", a->error);
        double k = color->type == VF_TYPE_U16 ? 1.0 / 257 : 1.0;
        for (int y = 0; y < elev->height; y++) {
            int cy = (int)(((double)y + 0.5) * color->height / elev->height);
            for (int x = 0; x < elev->width; x++) {
                int cx = (int)(((double)x + 0.5) * color->width / elev->width);
                for (int ch = 0; ch < 3; ch++) {
                    int sc = color->channels >= 3 ? ch : 0;
                    c[((size_t)y * (size_t)elev->width + (size_t)x) * 3 + (size_t)ch] =
                        (float)(raster_at(color, cx, cy, sc) * k);
                }
            }
        }
        src->lev_c[0] = c;
        src->color_ch = 3;
    }
    for (unsigned l = 1; l < pi->levels; l++) {
        size_t n = (size_t)pi->lw[l] * pi->lh[l];
        float *lh = arena_push_array(a, n, sizeof(float), 64);
        float *lc = color ? arena_push_array(a, n * 3, sizeof(float), 64) : NULL;
        if (!lh || (color && !lc))
            return err_set(e, VF_ERR_NOMEM, "pack: level %u: %s", l, a->error);
        pack_downsample(src->lev_h[l - 1], (int)pi->lw[l - 1], (int)pi->lh[l - 1], 1, lh);
        if (lc)
            pack_downsample(src->lev_c[l - 1], (int)pi->lw[l - 1], (int)pi->lh[l - 1], 3, lc);
        src->lev_h[l] = lh;
        src->lev_c[l] = lc;
    }
    return VF_OK;
}

void packer_raster_tile(void *user, const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                        float *h, uint8_t *rgb)
{
    const packer_raster_src *src = user;
    pack_extract_tile(pi, level, tx, ty, src->lev_h[level], src->lev_c[level], src->color_ch, h,
                      rgb);
}

vf_status packer_mem_write(void *user, uint64_t offset, const void *buf, size_t len, vf_err *e)
{
    packer_mem *m = user;
    if (offset > m->size || len > m->size - offset)
        return err_set(e, VF_ERR_RANGE, "pack: write past the end of the buffer");
    memcpy(m->buf + offset, buf, len);
    return VF_OK;
}

vf_status packer_mem_read(void *user, uint64_t offset, void *buf, size_t len, vf_err *e)
{
    packer_mem *m = user;
    if (offset > m->size || len > m->size - offset)
        return err_set(e, VF_ERR_IO, "pack: read past the end (%llu+%zu of %llu)",
                       (unsigned long long)offset, len, (unsigned long long)m->size);
    memcpy(buf, m->buf + offset, len);
    return VF_OK;
}

void packer_spacing(const raster *r, double *sx, double *sy)
{
    *sx = *sy = 1.0;
    if (!r->g.valid || !(r->g.dx > 0) || !(r->g.dy > 0))
        return;
    if (!r->g.geographic) {
        *sx = r->g.dx;
        *sy = r->g.dy;
        return;
    }
    const double R = 6371008.8, arcsec = 3.14159265358979323846 / (180.0 * 3600.0);
    double lat = 0.5 * (r->g.south + r->g.north) * 3.14159265358979323846 / 180.0;
    *sx = r->g.dx * arcsec * R * cos(lat);
    *sy = r->g.dy * arcsec * R;
}

vf_status packer_build_mem(const raster *elev, const raster *color, uint32_t tile, arena *a,
                           packer_mem *out, vf_err *e)
{
    pack_info pi;
    double sx, sy;
    packer_spacing(elev, &sx, &sy);
    vf_status s = pack_plan(&pi, (uint32_t)elev->width, (uint32_t)elev->height, tile,
                            color != NULL, sx, sy, PACK_DEFAULT_SIGMA, e);
    if (s != VF_OK)
        return s;
    pi.g = elev->g;
    out->size = pi.file_bytes;
    out->buf = arena_push(a, pi.file_bytes, 64);
    if (!out->buf)
        return err_set(e, VF_ERR_NOMEM, "pack: %s", a->error);
    arena_mark m = arena_get_mark(a);
    packer_raster_src src;
    s = packer_raster_prepare(&src, &pi, elev, color, a, e);
    if (s == VF_OK)
        s = packer_build(&pi, packer_raster_tile, &src, packer_mem_write, out, a, 0, e);
    arena_rewind(a, m);
    return s;
}
