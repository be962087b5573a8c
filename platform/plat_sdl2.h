/* plat_sdl2 — the SDL2 window and input, and the HUD font. The
 * declarations are in plat.h, sections "window and input" and "HUD"; this
 * header is for the files that use those services. */
#ifndef VF_PLAT_SDL2_H
#define VF_PLAT_SDL2_H

#include "plat.h"

#endif
