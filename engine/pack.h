/* pack — the streamable terrain pack (.vfp): layout, writer, validating reader.
 *
 * A pack holds a terrain as fixed-size square tiles of height + colour at
 * every LOD level, an index, and the georeference, so that reading one tile
 * is one positioned read of index[i].bytes at index[i].offset.
 *
 * Layout (all little-endian):
 *   header   PACK_HEADER_BYTES (see pack_write_header for every field;
 *            it ends with a CRC-32 of the bytes before it)
 *   index    tile_count entries of PACK_ENTRY_BYTES:
 *              u64 offset, u32 bytes, u32 crc32, f32 hmin, f32 hmax,
 *              u32 flags (bit 0: every post void), u32 reserved (0),
 *              u64 ready_offset, u32 ready_bytes, u32 ready_crc32
 *              (the tile's ready-to-draw record; all 0 when it has none)
 *   tiles    records, each record_bytes long: side*side u16 heights, then
 *            (with colour) side*side*3 u8 RGB; rows north first. side is
 *            tile + 2 * apron: a record holds its tile's posts plus an apron
 *            of `apron` posts of each neighbour (void beyond the level grid),
 *            so a streamed tile is voxelized exactly like the same region of
 *            the untiled level (the splat, thin sheet and void rule of vtm
 *            read up to radius + 2 posts around a column).
 *   ready    (version 3, header flag PACK_READY) after the tile records:
 *            per non-void tile one ready-to-draw record, variable length,
 *            in tile order: the ring slot the loader would build from the
 *            tile record (volume, scene instance, surface map, sweep grid;
 *            stream_ready.h), pointers stored as offsets, then a trailer.
 *            A load is one positioned read into the slot, a CRC check, a
 *            validation of every offset and length and the pointer fix-up.
 *            The records hold the maps for one density threshold and sun
 *            and one engine struct layout (header fields); a stream whose
 *            settings differ loads the tile record instead.
 * Levels: level l has w_l = ceil(width / 2^l) x h_l posts, each the mean of
 * the valid posts of its 2x2 block one level down (box filter); its post
 * spacing is spacing * 2^l, and its tiles are voxelized with voxels
 * dz * 2^l high (isotropic levels, since version 3: a coarse tile of steep
 * terrain has columns as short in voxels as a fine one, so its voxels are
 * bounded by its posts). Levels continue until one tile holds the level.
 * Tiles of level l are numbered after every tile of the finer levels, ty
 * (counted from the SOUTH, as vtm does) major, tx minor. Tile (tx, ty) holds
 * level posts [tx*T, tx*T+T) x rows-from-south [ty*T, ty*T+T); posts beyond
 * the level grid are void. A height is q in 0..65534 mapped linearly onto
 * the entry's [hmin, hmax]; 65535 is void.
 *
 * Everything parses from memory buffers with explicit lengths; the platform
 * layer does the reads. No allocation here: callers pass the buffers. */
#ifndef VF_PACK_H
#define VF_PACK_H

#include <stddef.h>
#include <stdint.h>

#include "err.h"
#include "raster.h"

#define PACK_MAGIC "VFLYPAK1"
#define PACK_VERSION 3
#define PACK_HEADER_BYTES 256
#define PACK_ENTRY_BYTES 48
#define PACK_MAX_LEVELS 16
#define PACK_MIN_TILE 8
#define PACK_MAX_TILE 1024
#define PACK_VOID_Q 65535u

typedef struct pack_info {
    uint32_t width, height; /* level-0 posts */
    uint32_t tile;          /* posts per tile side */
    uint32_t levels;
    uint32_t tile_count;
    uint32_t has_color;
    uint32_t record_bytes;  /* bytes of one tile record */
    uint32_t apron;         /* neighbour posts stored on each side */
    uint32_t side;          /* tile + 2 * apron: posts per record side */
    double splat_sigma;     /* vtm splat the tiles are modelled with (0 = none) */
    double qstep;           /* metres per height quantum (hmin + q * qstep) */
    double spacing_x, spacing_y; /* metres per post at level 0 */
    double dz;              /* metres per voxel vertically at level 0; level l: dz * 2^l */
    double hmin, hmax;      /* valid heights over the whole terrain */
    uint64_t max_volume_bytes;  /* largest voxelized tile (volume part) */
    uint64_t max_scratch_bytes; /* largest voxelizer scratch */
    geo g;
    uint64_t index_offset, data_offset, file_bytes;
    /* ready-to-draw records (version 3; PACK_READY): file_bytes is the end
     * of the tile records (data_end) plus ready_total */
    uint32_t ready;          /* PACK_READY when the pack has them */
    uint32_t ready_layout;   /* stream_ready_layout() of the build that wrote them */
    uint32_t ready_max;      /* largest ready record, bytes */
    double ready_thr;        /* surface-map density threshold they were built for */
    double ready_sun[3];     /* unit vector towards the sun their lit colours use */
    uint64_t data_end;       /* end of the tile records = first ready record */
    uint64_t ready_total;    /* bytes of all ready records */
    /* derived, per level */
    uint32_t lw[PACK_MAX_LEVELS], lh[PACK_MAX_LEVELS]; /* level grid */
    uint32_t tx[PACK_MAX_LEVELS], ty[PACK_MAX_LEVELS]; /* tiles across, up */
    uint32_t first[PACK_MAX_LEVELS];                   /* index of its first tile */
} pack_info;

typedef struct pack_entry {
    uint64_t offset;
    uint32_t bytes;
    uint32_t crc;
    float hmin, hmax;
    uint32_t flags;
    uint64_t ready_offset; /* ready-to-draw record (0 bytes: none) */
    uint32_t ready_bytes;
    uint32_t ready_crc;
} pack_entry;

#define PACK_TILE_VOID 1u
#define PACK_READY 1u          /* header flag: the pack has ready-to-draw records */
#define PACK_READY_MIN 64u     /* a ready record is at least its trailer */

#define PACK_DEFAULT_SIGMA 1.0 /* as `vfly render` */
#define PACK_MAX_SIGMA 4.0

/* Plans a pack of a width x height grid in tiles of `tile` posts (a power
 * of two in [PACK_MIN_TILE, PACK_MAX_TILE]) whose tiles are modelled with
 * splat sigma (0 = hard fill, up to PACK_MAX_SIGMA); fills the level tables,
 * the apron and the offsets. The caller sets g; packer_build sets hmin, hmax,
 * qstep, dz and max_*_bytes. */
vf_status pack_plan(pack_info *pi, uint32_t width, uint32_t height, uint32_t tile, int has_color,
                    double spacing_x, double spacing_y, double splat_sigma, vf_err *e);

/* Apron posts a splat sigma needs: vtm's radius ceil(2 sigma) (0 without
 * splat), + 1 for the thin sheet's window, + 1 for the void rule. */
uint32_t pack_apron_for(double splat_sigma);

/* Sets hmin/hmax and the quantum qstep = (hmax - hmin) / 65534 (1 when flat). */
void pack_set_range(pack_info *pi, double hmin, double hmax);

/* Level post of record post (r, c) (r = 0 the north row) of tile (tx, ty):
 * column *i and row-from-south *js. Returns 0 when it lies outside the
 * level grid (the post is void). */
static inline int pack_rec_post(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                                uint32_t r, uint32_t c, int64_t *i, int64_t *js)
{
    *i = (int64_t)tx * pi->tile - pi->apron + c;
    *js = (int64_t)ty * pi->tile - pi->apron + (pi->side - 1 - r);
    return *i >= 0 && *js >= 0 && *i < pi->lw[level] && *js < pi->lh[level];
}

/* Tile number of (level, tx, ty); the caller keeps them in range. */
static inline uint32_t pack_tile_id(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty)
{
    return pi->first[level] + ty * pi->tx[level] + tx;
}

/* Valid posts of a tile (edge tiles are cut by the level grid). */
void pack_tile_extent(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty, int *nx,
                      int *ny);

/* Serialises the header into out[PACK_HEADER_BYTES]. */
void pack_write_header(const pack_info *pi, uint8_t *out);

/* Serialises one index entry into out[PACK_ENTRY_BYTES]. */
void pack_write_entry(const pack_entry *en, uint8_t *out);

/* Encodes a record from side*side heights (row 0 north, NaN void) and,
 * with colour, side*side*3 bytes RGB, into out[record_bytes]; fills en
 * (offset is the caller's): hmin/hmax over the whole record (the tile's
 * volume may reach into the apron's heights), flag VOID when the tile's own
 * posts are all void. Needs pi->hmin and qstep (pack_set_range). */
void pack_encode_tile(const pack_info *pi, const float *h, const uint8_t *rgb, uint8_t *out,
                      pack_entry *en);

/* Parses and validates a header from buf[0..len); file_bytes is the file's
 * real size (0 = do not check). VF_ERR_FORMAT with the reason. */
vf_status pack_read_header(const uint8_t *buf, size_t len, uint64_t file_bytes, pack_info *pi,
                           vf_err *e);

/* Parses and validates the whole index (tile_count entries) from buf[0..len):
 * every record inside the data area, exactly record_bytes long, hmin <= hmax. */
vf_status pack_read_index(const pack_info *pi, const uint8_t *buf, size_t len, pack_entry *out,
                          vf_err *e);

/* Decodes a tile record (CRC checked) into side*side heights (NaN void)
 * and, with colour, side*side*3 bytes. VF_ERR_IO for a short buffer,
 * VF_ERR_FORMAT for a CRC mismatch. */
vf_status pack_decode_tile(const pack_info *pi, const pack_entry *en, const uint8_t *buf,
                           size_t len, float *h, uint8_t *rgb, vf_err *e);

/* Box-filters level grid `in` (w x h, row 0 north, NaN void, `ch` channels)
 * into out (ceil(w/2) x ceil(h/2)). For building levels from a raster. */
void pack_downsample(const float *in, int w, int h, int ch, float *out);

/* Copies the record of tile (tx, ty) of a level grid (lw x lh, row 0 north)
 * into side*side heights and RGB (grid channels 0..2, clamped to 0..255;
 * rgb may be NULL). */
void pack_extract_tile(const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                       const float *elev, const float *color, int color_ch, float *h,
                       uint8_t *rgb);

/* CRC-32 (IEEE, as zlib's crc32). */
uint32_t pack_crc32(const uint8_t *p, size_t n);

/* Sets the ready-record fields of the header from the records written
 * (total bytes, largest record); pi->ready_thr, ready_sun and ready_layout
 * are the caller's. total 0 clears them (a pack without ready records). */
void pack_set_ready(pack_info *pi, uint64_t total, uint32_t largest);

#endif
