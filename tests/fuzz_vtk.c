/* Fuzz target: the VTK legacy reader and, for grids it accepts, the cell
 * checks and a tiny voxelization (so every accepted grid is also safe to
 * voxelize). Seeds: tests/corpus/vtk/ (small hand-made files, ASCII and
 * binary, every cell type). */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "cva.h"
#include "vtk.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static _Alignas(64) unsigned char mem[64 << 20];

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    arena a;
    arena_init(&a, mem, sizeof mem, "fuzz");
    vtk_grid g;
    vf_err e;
    if (vtk_read(data, size, NULL, &a, &g, &e) != VF_OK)
        return 0;
    if (cva_check_cells(&g, &e) != VF_OK || g.npoints == 0)
        return 0;
    static uint8_t slc[8 * 8 * 8];
    cva_desc d;
    memset(&d, 0, sizeof d);
    d.dims[0] = d.dims[1] = d.dims[2] = 8;
    cva_out o;
    memset(&o, 0, sizeof o);
    o.slc = slc;
    if (cva_voxelize(&g, &d, NULL, &a, &o, &e) == VF_OK) {
        uint64_t inside = 0;
        for (size_t i = 0; i < sizeof slc; i++)
            inside += slc[i] != 0;
        /* every written voxel is distinct unless a tie failed: never more */
        if (o.writes < inside)
            __builtin_trap();
    }
    return 0;
}
