/* media_seq — a time-varying media volume streamed from a media pack
 * (vfly.h, "media sequences"; the format in vmp.h).
 *
 * media_seq_open carves, from the arena, a ring of `slots` frame slots,
 * each a dense media volume of the pack's dims with its empty-space
 * pyramid (a one-instance-per-slot scene), two staging buffers of one frame
 * (the loader's and the frame thread's), the index and a per-frame "bad"
 * flag, then starts one loader thread. Nothing is allocated afterwards.
 *
 * Slots: FREE, LOADING (one thread reads and builds it outside the lock)
 * or READY (frame f, complete); a READY slot may be pinned by the frame
 * thread while it renders, and a pinned or LOADING slot is never taken.
 * One mutex and one condition variable guard the slot table (a sequence
 * changes frame a few tens of times a second: no contention worth a
 * lock-free ring); the voxels are written outside the lock and published
 * by the state change under it, so a reader that pins READY under the lock
 * sees the complete frame.
 *
 * The clock asks for frame f (media_seq_acquire): the loader keeps the
 * window f, f+1, ..., f+slots-1 (mod frames when looping; clamped at the
 * last frame when playing once) loaded, replacing slots outside the
 * window; the frame thread pins f's slot, waits while the loader builds f,
 * or reads f itself when no slot holds it (loads_inline counts these).
 * So the frame drawn depends only on the clock, never on the loader's
 * timing or the thread count. */
#ifndef VF_MEDIA_SEQ_H
#define VF_MEDIA_SEQ_H

#include "arena.h"
#include "err.h"
#include "scene.h"
#include "vfly.h"

typedef struct media_seq media_seq;

/* Opens the pack d describes (header, index, truncation; every frame's CRC
 * with d->verify) and carves the slots from a (media_seq_start starts the
 * loader).
 * *shape = a volume of the pack's dims and spacing (slot 0's: for the
 * instance placement only). */
vf_status media_seq_open(arena *a, const vf_media_seq_desc *d, media_seq **out,
                         const volume **shape, vf_err *e);

/* Starts the loader thread (d->loader 0; a no-op else), once the caller
 * has read the shape: from here on the loader writes the slots. */
vf_status media_seq_start(media_seq *q, vf_err *e);

/* The frame of sequence time t (seconds): floor(t * rate + 1e-7) mod frames
 * (loop) or clamped to the last (once). */
int media_seq_frame_at(const media_seq *q, double t);

/* Pins the slot holding the frame of time t (loading it first when no
 * slot does) and returns its volume, pyramid and empty-space grid
 * (media_occ.h, built with the frame's voxels by whoever loaded it; occ
 * may be NULL). One pin at a time: media_seq_release ends it.
 * VF_ERR_FORMAT / VF_ERR_IO when that frame cannot be read (the message
 * names the frame). Frame thread only. */
struct media_occ;
vf_status media_seq_acquire(media_seq *q, double t, const volume **vol, const scene_accel **acc,
                            const struct media_occ **occ, vf_err *e);
void media_seq_release(media_seq *q);

void media_seq_stats(media_seq *q, vf_media_seq_stats *out);

/* Stops and joins the loader thread (idempotent). */
void media_seq_close(media_seq *q);

#endif
