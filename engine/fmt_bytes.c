/* fmt_bytes — the readers' shared raster allocation (under the size
 * limits of fmt_bytes.h) and type names. Memory: rasters come from the
 * caller's arena; nothing here allocates otherwise. */
#include "fmt_bytes.h"

#include <string.h>

const char *fmt_type_name(vf_type t)
{
    switch (t) {
    case VF_TYPE_U8:
        return "u8";
    case VF_TYPE_U16:
        return "u16";
    case VF_TYPE_S16:
        return "s16";
    case VF_TYPE_F32:
        return "f32";
    }
    return "?";
}

vf_status fmt_raster_alloc(arena *a, int w, int h, int ch, vf_type t, raster *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    if (w < 1 || h < 1 || w > FMT_MAX_SIDE || h > FMT_MAX_SIDE)
        return err_set(e, VF_ERR_RANGE, "size %dx%d outside 1..%d", w, h, FMT_MAX_SIDE);
    if (ch < 1 || ch > 4)
        return err_set(e, VF_ERR_RANGE, "%d channels (1 to 4 supported)", ch);
    size_t n = (size_t)w * (size_t)h * (size_t)ch;
    if (n > FMT_MAX_SAMPLES)
        return err_set(e, VF_ERR_RANGE, "%dx%dx%d samples exceed the limit of %zu", w, h, ch,
                       FMT_MAX_SAMPLES);
    float *d = arena_push_array(a, n, sizeof(float), 64);
    if (!d)
        return err_set(e, VF_ERR_NOMEM, "%dx%dx%d raster: %s", w, h, ch, a->error);
    out->width = w;
    out->height = h;
    out->channels = ch;
    out->type = t;
    out->data = d;
    return VF_OK;
}
