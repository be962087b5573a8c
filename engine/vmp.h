/* vmp — the media pack (.vmp): a sequence of density volumes (the frames of
 * a smoke or cloud simulation, voxelized once by `vfly media-pack`), read
 * frame by frame with positioned reads (docs/formats.md, "Media pack").
 *
 * Layout (little-endian):
 *   header, VMP_HEADER_BYTES = 128:
 *     0  magic "VFLYVMP\0"        8  u32 version (1)     12 u32 frames
 *     16 u32 nx, ny, nz           28 u32 encoding (0: raw bytes)
 *     32 f64 origin[3]            centre of voxel (0, 0, 0), grid units
 *     56 f64 spacing[3]           > 0
 *     80 f64 range[2]             scalar values mapped to codes 1 and 255
 *     96 u64 file_bytes           the whole pack
 *     104 u32 index_crc           CRC-32 of the index
 *     108 u32 reserved (0)
 *     112..123 reserved (0)
 *     124 u32 header_crc          CRC-32 of bytes 0..123
 *   index, frames x 16 bytes: u64 offset, u32 bytes, u32 crc32
 *   frames: nx*ny*nz density codes each (x fastest, then y, then z; 0 empty,
 *     1..255 the scalar over range), in index order, back to back.
 *
 * The parsers read from memory buffers with explicit bounds and refuse
 * anything inconsistent with one message. */
#ifndef VF_VMP_H
#define VF_VMP_H

#include <stddef.h>
#include <stdint.h>

#include "err.h"

#define VMP_MAGIC "VFLYVMP\0"
#define VMP_VERSION 1u
#define VMP_HEADER_BYTES 128u
#define VMP_INDEX_ENTRY 16u
#define VMP_MAX_FRAMES 100000u
#define VMP_MAX_SIDE 4096

typedef struct vmp_info {
    uint32_t frames;
    int nx, ny, nz;
    double origin[3], spacing[3], range[2];
    uint64_t file_bytes;
    uint32_t index_crc;
    size_t frame_bytes; /* nx * ny * nz */
} vmp_info;

typedef struct vmp_frame {
    uint64_t offset;
    uint32_t bytes, crc;
} vmp_frame;

/* Parses and checks the header (buf holds at least its first len bytes):
 * magic, version, header CRC, counts and sizes. */
vf_status vmp_parse_header(const uint8_t *buf, size_t len, vmp_info *out, vf_err *e);

/* Bytes of the index of info (frames x 16). */
size_t vmp_index_bytes(const vmp_info *info);

/* Parses and checks the index (len bytes, vmp_index_bytes): its CRC, each
 * frame's size (= the dims), frames in order inside the file. */
vf_status vmp_parse_index(const vmp_info *info, const uint8_t *buf, size_t len, vmp_frame *out,
                          vf_err *e);

/* Checks frame k's bytes against its CRC. */
vf_status vmp_check_frame(const vmp_frame *f, uint32_t k, const uint8_t *data, vf_err *e);

/* Writes the header (VMP_HEADER_BYTES into out) of info (index_crc set by
 * the caller) and the index entries into idx (vmp_index_bytes). */
void vmp_write_header(const vmp_info *info, uint8_t *out);
void vmp_write_index(const vmp_frame *f, uint32_t frames, uint8_t *out);

#endif
