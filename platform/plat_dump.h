/* plat_dump — headless frame sinks: Y4M, raw RGB, numbered PNGs. The
 * declarations are in plat.h, section "frame dump"; this header is for the
 * files that use that one service. */
#ifndef VF_PLAT_DUMP_H
#define VF_PLAT_DUMP_H

#include "plat.h"

#endif
