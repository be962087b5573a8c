/* libFuzzer target: the png reader on arbitrary bytes (see fuzz_raster.h).
 * Seeds: tests/corpus/png/. */
#include "png_raster.h"
#include "fuzz_raster.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    return fuzz_raster(data, size, png_raster_decode);
}
