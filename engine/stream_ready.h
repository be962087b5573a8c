/* stream_ready — ready-to-draw tile records: a stream ring slot as the
 * loader builds it (slot_hdr + the slot arena: the tile's volume, scene
 * instance, surface map and sweep grid), made position-independent so that
 * a pack can store it and a load is one positioned read into the slot, a
 * CRC check (the caller's) and stream_ready_decode.
 *
 * Record (little-endian, the C struct layout of the engine that wrote it,
 * identified by stream_ready_layout()): bytes [0, image) are the slot's
 * first `image` bytes (HDR_BYTES of slot_hdr, then the arena) with every
 * pointer replaced by its offset from the slot's start plus one (0 stays
 * NULL); zero padding to a multiple of 64; then a STREAM_READY_TRAILER-byte
 * trailer: "VFRDY3\0\0", u32 image, u32 stored voxels, u32 sweep-grid
 * offset (0: none), u32 layout, u32 flags (bit 0: surface map), 36 zero
 * bytes. docs/formats.md gives every field.
 *
 * stream_ready_decode bound-checks every pointer (offset, alignment and the
 * length its dimensions imply), every dimension and level shape, every
 * voxel column's range and the index-like contents (column tops, mip
 * heights) before it turns the offsets back into pointers, so a hostile
 * record gets VF_ERR_FORMAT, never an out-of-bounds read by the renderer. */
#ifndef VF_STREAM_READY_H
#define VF_STREAM_READY_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "pack.h"

#define STREAM_READY_TRAILER 64

/* CRC of the struct layouts a ready record depends on (sizes and field
 * offsets of slot_hdr, volume, scene_inst, surface_map_inst, render_sweep,
 * HDR_BYTES, the grid's posts per column): a pack written by a build with
 * another value is loaded from its tile records instead. */
uint32_t stream_ready_layout(void);

/* Bytes a record of a slot of slot_bytes takes at most. */
size_t stream_ready_cap(size_t slot_bytes);

/* Turns the slot at `slot` (64-aligned; its arena used up to `image` bytes
 * from the slot's start) into a record in place: pointers to offsets, zero
 * padding, the trailer. cap: bytes at slot. Returns the record's bytes, 0
 * when it does not fit or a pointer leaves [0, image). */
size_t stream_ready_encode(uint8_t *slot, size_t image, size_t cap, size_t stored);

/* Validates a record of rec_bytes at slot (slot_bytes available, 64-aligned)
 * for a tile of nx x ny columns with surface maps for threshold thr, and
 * turns it back into a slot in place (pointers into this slot; the key is
 * the caller's). VF_ERR_FORMAT with the reason. */
vf_status stream_ready_decode(uint8_t *slot, size_t slot_bytes, size_t rec_bytes, int nx, int ny,
                              float thr, vf_err *e);

/* Builds ready records in a packer: a loader (scratch, staging) without a
 * stream. One per thread. */
typedef struct stream_builder stream_builder;

/* Arena bytes stream_builder_create takes (slot buffer included). */
size_t stream_builder_bytes(const pack_info *pi);

/* A builder for pi's tiles (pi->max_volume_bytes and max_scratch_bytes
 * set), their maps for threshold thr and sun (unit, towards the sun). */
vf_status stream_builder_create(arena *a, const pack_info *pi, float thr, const double sun[3],
                                stream_builder **out, vf_err *e);

/* Builds the slot of tile (level, tx, ty) from its encoded tile record
 * (rec, entry en) exactly as a stream loader does, and makes it a ready
 * record: *rec_out (in the builder, valid until the next call), *bytes. */
vf_status stream_builder_record(stream_builder *b, unsigned level, uint32_t tx, uint32_t ty,
                                const pack_entry *en, const uint8_t *rec, const uint8_t **rec_out,
                                uint32_t *bytes, vf_err *e);

/* The sun the streamed frames use (the scene default), unit vector. */
void stream_default_sun(double sun[3]);

#endif
