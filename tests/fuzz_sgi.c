/* libFuzzer target: the sgi reader on arbitrary bytes (see fuzz_raster.h).
 * Seeds: tests/corpus/sgi/. */
#include "fmt_sgi.h"
#include "fuzz_raster.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    return fuzz_raster(data, size, fmt_sgi_read);
}
