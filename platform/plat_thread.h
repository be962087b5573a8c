/* plat_thread — thread priority and placement hints for the engine's
 * helper threads. The declarations are in plat.h, section "CPUs and
 * threads"; this header is for the files that use that one service. */
#ifndef VF_PLAT_THREAD_H
#define VF_PLAT_THREAD_H

#include "plat.h"

#endif
