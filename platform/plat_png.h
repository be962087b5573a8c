/* plat_png — PNG decode/encode between memory buffers (libpng). The
 * declarations are in plat.h, section "PNG"; this header is for the files
 * that use that one service. */
#ifndef VF_PLAT_PNG_H
#define VF_PLAT_PNG_H

#include "plat.h"

#endif
