/* vmp — the media pack format (vmp.h). Byte-order explicit, bounds
 * checked, no allocation. */
#include "vmp.h"

#include <math.h>
#include <string.h>

#include "pack.h"

static uint32_t ld32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static uint64_t ld64(const uint8_t *p)
{
    return (uint64_t)ld32(p) | (uint64_t)ld32(p + 4) << 32;
}

static double ldf64(const uint8_t *p)
{
    uint64_t u = ld64(p);
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}

static void st32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        p[i] = (uint8_t)(v >> (8 * i));
}

static void st64(uint8_t *p, uint64_t v)
{
    st32(p, (uint32_t)v);
    st32(p + 4, (uint32_t)(v >> 32));
}

static void stf64(uint8_t *p, double d)
{
    uint64_t u;
    memcpy(&u, &d, sizeof u);
    st64(p, u);
}

vf_status vmp_parse_header(const uint8_t *b, size_t len, vmp_info *o, vf_err *e)
{
    memset(o, 0, sizeof *o);
    if (len < 8 || memcmp(b, VMP_MAGIC, 8) != 0)
        return err_set(e, VF_ERR_FORMAT, "not a media pack (bad magic; expected 'VFLYVMP')");
    if (len < VMP_HEADER_BYTES)
        return err_set(e, VF_ERR_FORMAT, "media pack truncated: %zu bytes, the header is %u", len,
                       VMP_HEADER_BYTES);
    uint32_t ver = ld32(b + 8);
    if (ver != VMP_VERSION)
        return err_set(e, VF_ERR_UNSUPPORTED, "media pack version %u (this vfly reads %u)", ver,
                       VMP_VERSION);
    if (pack_crc32(b, 124) != ld32(b + 124))
        return err_set(e, VF_ERR_FORMAT, "media pack header CRC mismatch (corrupt header)");
    o->frames = ld32(b + 12);
    uint32_t n[3] = {ld32(b + 16), ld32(b + 20), ld32(b + 24)};
    uint32_t enc = ld32(b + 28);
    if (o->frames < 1 || o->frames > VMP_MAX_FRAMES)
        return err_set(e, VF_ERR_FORMAT, "media pack: %u frames (1..%u)", o->frames,
                       VMP_MAX_FRAMES);
    for (int i = 0; i < 3; i++)
        if (n[i] < 1 || n[i] > VMP_MAX_SIDE)
            return err_set(e, VF_ERR_FORMAT, "media pack: dims %ux%ux%u (each 1..%d)", n[0], n[1],
                           n[2], VMP_MAX_SIDE);
    if (enc != 0)
        return err_set(e, VF_ERR_UNSUPPORTED, "media pack: frame encoding %u (this vfly reads 0)",
                       enc);
    o->nx = (int)n[0];
    o->ny = (int)n[1];
    o->nz = (int)n[2];
    o->frame_bytes = (size_t)n[0] * n[1] * n[2];
    if (o->frame_bytes > UINT32_MAX)
        return err_set(e, VF_ERR_FORMAT, "media pack: a frame of %zu voxels (at most 2^32 - 1)",
                       o->frame_bytes);
    for (int i = 0; i < 3; i++) {
        o->origin[i] = ldf64(b + 32 + 8 * i);
        o->spacing[i] = ldf64(b + 56 + 8 * i);
        if (!isfinite(o->origin[i]) || !isfinite(o->spacing[i]) || !(o->spacing[i] > 0))
            return err_set(e, VF_ERR_FORMAT,
                           "media pack: origin and spacing must be finite, spacing > 0");
    }
    o->range[0] = ldf64(b + 80);
    o->range[1] = ldf64(b + 88);
    if (!isfinite(o->range[0]) || !isfinite(o->range[1]))
        return err_set(e, VF_ERR_FORMAT, "media pack: the scalar range is not finite");
    o->file_bytes = ld64(b + 96);
    o->index_crc = ld32(b + 104);
    uint64_t need = VMP_HEADER_BYTES + (uint64_t)o->frames * VMP_INDEX_ENTRY +
                    (uint64_t)o->frames * o->frame_bytes;
    if (o->file_bytes != need)
        return err_set(e, VF_ERR_FORMAT,
                       "media pack: header says %llu bytes, %u frames of %zu need %llu",
                       (unsigned long long)o->file_bytes, o->frames, o->frame_bytes,
                       (unsigned long long)need);
    return VF_OK;
}

size_t vmp_index_bytes(const vmp_info *info)
{
    return (size_t)info->frames * VMP_INDEX_ENTRY;
}

vf_status vmp_parse_index(const vmp_info *info, const uint8_t *b, size_t len, vmp_frame *out,
                          vf_err *e)
{
    size_t ib = vmp_index_bytes(info);
    if (len < ib)
        return err_set(e, VF_ERR_FORMAT, "media pack truncated in its index");
    if (pack_crc32(b, ib) != info->index_crc)
        return err_set(e, VF_ERR_FORMAT, "media pack index CRC mismatch (corrupt index)");
    uint64_t at = VMP_HEADER_BYTES + ib;
    for (uint32_t k = 0; k < info->frames; k++) {
        const uint8_t *p = b + (size_t)k * VMP_INDEX_ENTRY;
        out[k].offset = ld64(p);
        out[k].bytes = ld32(p + 8);
        out[k].crc = ld32(p + 12);
        if (out[k].bytes != info->frame_bytes)
            return err_set(e, VF_ERR_FORMAT,
                           "media pack frame %u: %u bytes, but the dims %dx%dx%d need %zu", k,
                           out[k].bytes, info->nx, info->ny, info->nz, info->frame_bytes);
        if (out[k].offset != at)
            return err_set(e, VF_ERR_FORMAT,
                           "media pack frame %u: at offset %llu, expected %llu (frames are back "
                           "to back)",
                           k, (unsigned long long)out[k].offset, (unsigned long long)at);
        at += out[k].bytes;
    }
    return VF_OK;
}

vf_status vmp_check_frame(const vmp_frame *f, uint32_t k, const uint8_t *data, vf_err *e)
{
    uint32_t c = pack_crc32(data, f->bytes);
    if (c != f->crc)
        return err_set(e, VF_ERR_FORMAT,
                       "media pack frame %u: CRC mismatch (stored %08x, data %08x: corrupt)", k,
                       f->crc, c);
    return VF_OK;
}

void vmp_write_header(const vmp_info *o, uint8_t *b)
{
    memset(b, 0, VMP_HEADER_BYTES);
    memcpy(b, VMP_MAGIC, 8);
    st32(b + 8, VMP_VERSION);
    st32(b + 12, o->frames);
    st32(b + 16, (uint32_t)o->nx);
    st32(b + 20, (uint32_t)o->ny);
    st32(b + 24, (uint32_t)o->nz);
    for (int i = 0; i < 3; i++) {
        stf64(b + 32 + 8 * i, o->origin[i]);
        stf64(b + 56 + 8 * i, o->spacing[i]);
    }
    stf64(b + 80, o->range[0]);
    stf64(b + 88, o->range[1]);
    st64(b + 96, o->file_bytes);
    st32(b + 104, o->index_crc);
    st32(b + 124, pack_crc32(b, 124));
}

void vmp_write_index(const vmp_frame *f, uint32_t frames, uint8_t *b)
{
    for (uint32_t k = 0; k < frames; k++) {
        uint8_t *p = b + (size_t)k * VMP_INDEX_ENTRY;
        st64(p, f[k].offset);
        st32(p + 8, f[k].bytes);
        st32(p + 12, f[k].crc);
    }
}
