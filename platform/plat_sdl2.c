/* plat_sdl2 — SDL2 window, streaming texture and input (the HUD font is
 * plat_hud.c).
 *
 * The frame is uploaded with SDL_UpdateTexture into a streaming RGB24
 * texture and stretched to the window by SDL_RenderCopy, so a resized
 * window scales the image while the engine keeps rendering at its size.
 * Read-back (tests) uses SDL_RenderReadPixels before the next present. */
#include "plat_sdl2.h"

#include <SDL.h>
#include <string.h>

struct plat_window {
    SDL_Window *win;
    SDL_Renderer *ren;
    SDL_Texture *tex;
    int tw, th;
    int mouse_look;
};

vf_status plat_window_open(plat_window **out, const char *title, int w, int h, int vsync,
                           vf_err *e)
{
    *out = NULL;
    if (SDL_Init(SDL_INIT_VIDEO) != 0)
        return err_set(e, VF_ERR_UNSUPPORTED, "window: %s", SDL_GetError());
    plat_window *pw = SDL_calloc(1, sizeof *pw);
    if (!pw) {
        SDL_Quit();
        return err_set(e, VF_ERR_NOMEM, "window: out of memory");
    }
    pw->win = SDL_CreateWindow(title, SDL_WINDOWPOS_CENTERED, SDL_WINDOWPOS_CENTERED, w, h,
                               SDL_WINDOW_RESIZABLE);
    if (pw->win)
        pw->ren = SDL_CreateRenderer(pw->win, -1, vsync ? SDL_RENDERER_PRESENTVSYNC : 0);
    if (!pw->win || !pw->ren) {
        vf_status s = err_set(e, VF_ERR_UNSUPPORTED, "window: %s", SDL_GetError());
        plat_window_close(pw);
        return s;
    }
    *out = pw;
    return VF_OK;
}

vf_status plat_window_present(plat_window *pw, const uint8_t *rgb, int w, int h, size_t stride,
                              vf_err *e)
{
    if (!pw->tex || pw->tw != w || pw->th != h) {
        if (pw->tex)
            SDL_DestroyTexture(pw->tex);
        pw->tex = SDL_CreateTexture(pw->ren, SDL_PIXELFORMAT_RGB24, SDL_TEXTUREACCESS_STREAMING, w,
                                    h);
        if (!pw->tex)
            return err_set(e, VF_ERR_SYSTEM, "window: texture: %s", SDL_GetError());
        pw->tw = w;
        pw->th = h;
    }
    if (SDL_UpdateTexture(pw->tex, NULL, rgb, (int)stride) != 0 ||
        SDL_RenderClear(pw->ren) != 0 || SDL_RenderCopy(pw->ren, pw->tex, NULL, NULL) != 0)
        return err_set(e, VF_ERR_SYSTEM, "window: present: %s", SDL_GetError());
    SDL_RenderPresent(pw->ren);
    return VF_OK;
}

void plat_window_poll(plat_window *pw, plat_input *in)
{
    memset(in, 0, sizeof *in);
    SDL_Event ev;
    while (SDL_PollEvent(&ev)) {
        switch (ev.type) {
        case SDL_QUIT:
            in->quit = 1;
            break;
        case SDL_KEYDOWN:
            if (ev.key.repeat)
                break;
            if (ev.key.keysym.sym == SDLK_ESCAPE)
                in->quit = 1;
            else if (ev.key.keysym.sym == SDLK_p)
                in->pause_toggled = 1;
            else if (ev.key.keysym.sym == SDLK_h)
                in->hud_toggled = 1;
            break;
        case SDL_MOUSEBUTTONDOWN:
            pw->mouse_look = 1;
            break;
        case SDL_MOUSEBUTTONUP:
            pw->mouse_look = 0;
            break;
        case SDL_MOUSEMOTION:
            if (pw->mouse_look) {
                in->look[0] += ev.motion.xrel;
                in->look[1] += ev.motion.yrel;
                in->interacted = 1;
            }
            break;
        case SDL_WINDOWEVENT:
            if (ev.window.event == SDL_WINDOWEVENT_SIZE_CHANGED) {
                in->resized = 1;
                in->width = ev.window.data1;
                in->height = ev.window.data2;
            }
            break;
        default:
            break;
        }
    }
    const Uint8 *k = SDL_GetKeyboardState(NULL);
    in->move[1] = (k[SDL_SCANCODE_W] || k[SDL_SCANCODE_UP]) - (k[SDL_SCANCODE_S] || k[SDL_SCANCODE_DOWN]);
    in->move[0] =
        (k[SDL_SCANCODE_D] || k[SDL_SCANCODE_RIGHT]) - (k[SDL_SCANCODE_A] || k[SDL_SCANCODE_LEFT]);
    in->move[2] = k[SDL_SCANCODE_R] - k[SDL_SCANCODE_F];
    in->roll = k[SDL_SCANCODE_E] - k[SDL_SCANCODE_Q];
    in->fast = k[SDL_SCANCODE_LSHIFT] || k[SDL_SCANCODE_RSHIFT];
    if (in->move[0] != 0 || in->move[1] != 0 || in->move[2] != 0 || in->roll != 0)
        in->interacted = 1;
}

void plat_window_set_title(plat_window *pw, const char *title)
{
    SDL_SetWindowTitle(pw->win, title);
}

vf_status plat_window_read(plat_window *pw, uint8_t *rgb, int w, int h, vf_err *e)
{
    SDL_Rect r = {0, 0, w, h};
    if (SDL_RenderReadPixels(pw->ren, &r, SDL_PIXELFORMAT_RGB24, rgb, w * 3) != 0)
        return err_set(e, VF_ERR_SYSTEM, "window: read back: %s", SDL_GetError());
    return VF_OK;
}

void plat_window_close(plat_window *pw)
{
    if (!pw)
        return;
    if (pw->tex)
        SDL_DestroyTexture(pw->tex);
    if (pw->ren)
        SDL_DestroyRenderer(pw->ren);
    if (pw->win)
        SDL_DestroyWindow(pw->win);
    SDL_free(pw);
    SDL_Quit();
}
