/* scene_load — a scene volume from VolVis SLC density and TEX colour
 * volumes (fmt_slc.h's vol8): voxels packed RGBA8 with density in alpha,
 * spacing from the SLC, and the volume's pyramid. Keeps the scene model
 * (scene.c) free of file formats. */
#include "scene_load.h"

#include <string.h>

vf_status scene_volume_from_slc(arena *a, const struct vol8 *slc, const struct vol8 *tex,
                                volume *out, vf_err *e)
{
    if (!slc || slc->channels != 1)
        return err_set(e, VF_ERR_INVALID, "scene: density volume must have 1 channel");
    if (tex && (tex->channels != 3 || tex->nx != slc->nx || tex->ny != slc->ny ||
                tex->nz != slc->nz))
        return err_set(e, VF_ERR_INVALID,
                       "scene: colour volume %dx%dx%d (%d channels) does not match density "
                       "volume %dx%dx%d",
                       tex->nx, tex->ny, tex->nz, tex->channels, slc->nx, slc->ny, slc->nz);
    vf_status s = volume_create_dense_uninit(a, slc->nx, slc->ny, slc->nz, out, e);
    if (s != VF_OK)
        return s;
    int nx = slc->nx, ny = slc->ny, nz = slc->nz;
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
            uint32_t *col = out->vox + ((size_t)j * nx + i) * nz;
            for (int k = 0; k < nz; k++) {
                size_t at = ((size_t)k * ny + j) * nx + i;
                unsigned r = 200, g = 200, b = 200;
                if (tex) {
                    r = tex->data[at * 3];
                    g = tex->data[at * 3 + 1];
                    b = tex->data[at * 3 + 2];
                }
                col[k] = vox_pack(r, g, b, slc->data[at]);
            }
        }
    for (int i = 0; i < 3; i++) {
        out->spacing[i] = slc->spacing[i] > 0 ? slc->spacing[i] : 1.0f;
        out->origin[i] = 0;
    }
    volume_build_accel(out);
    return VF_OK;
}
