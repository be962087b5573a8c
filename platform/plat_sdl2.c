/* plat_sdl2 — SDL2 window, streaming texture, input, and a tiny HUD font.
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

/* 5x7 glyphs, one byte per row, bit 4 = leftmost column. */
static const struct {
    char c;
    uint8_t rows[7];
} font[] = {
    {'0', {14, 17, 19, 21, 25, 17, 14}}, {'1', {4, 12, 4, 4, 4, 4, 14}},
    {'2', {14, 17, 1, 2, 4, 8, 31}},     {'3', {31, 2, 4, 2, 1, 17, 14}},
    {'4', {2, 6, 10, 18, 31, 2, 2}},     {'5', {31, 16, 30, 1, 1, 17, 14}},
    {'6', {6, 8, 16, 30, 17, 17, 14}},   {'7', {31, 1, 2, 4, 8, 8, 8}},
    {'8', {14, 17, 17, 14, 17, 17, 14}}, {'9', {14, 17, 17, 15, 1, 2, 12}},
    {'A', {14, 17, 17, 31, 17, 17, 17}}, {'B', {30, 17, 17, 30, 17, 17, 30}},
    {'C', {14, 17, 16, 16, 16, 17, 14}}, {'D', {28, 18, 17, 17, 17, 18, 28}},
    {'E', {31, 16, 16, 30, 16, 16, 31}}, {'F', {31, 16, 16, 30, 16, 16, 16}},
    {'G', {14, 17, 16, 23, 17, 17, 15}}, {'H', {17, 17, 17, 31, 17, 17, 17}},
    {'I', {14, 4, 4, 4, 4, 4, 14}},      {'K', {17, 18, 20, 24, 20, 18, 17}},
    {'L', {16, 16, 16, 16, 16, 16, 31}}, {'M', {17, 27, 21, 21, 17, 17, 17}},
    {'N', {17, 17, 25, 21, 19, 17, 17}}, {'O', {14, 17, 17, 17, 17, 17, 14}},
    {'P', {30, 17, 17, 30, 16, 16, 16}}, {'Q', {14, 17, 17, 17, 21, 18, 13}},
    {'R', {30, 17, 17, 30, 20, 18, 17}}, {'S', {15, 16, 16, 14, 1, 1, 30}},
    {'T', {31, 4, 4, 4, 4, 4, 4}},       {'U', {17, 17, 17, 17, 17, 17, 14}},
    {'V', {17, 17, 17, 17, 17, 10, 4}},  {'W', {17, 17, 17, 21, 21, 21, 10}},
    {'X', {17, 17, 10, 4, 10, 17, 17}},  {'Y', {17, 17, 10, 4, 4, 4, 4}},
    {'.', {0, 0, 0, 0, 0, 12, 12}},      {':', {0, 12, 12, 0, 12, 12, 0}},
    {'/', {1, 1, 2, 4, 8, 16, 16}},      {'-', {0, 0, 0, 31, 0, 0, 0}},
    {'%', {24, 25, 2, 4, 8, 19, 3}},     {'=', {0, 0, 31, 0, 31, 0, 0}},
};

static const uint8_t *glyph(char c)
{
    if (c >= 'a' && c <= 'z')
        c = (char)(c - 'a' + 'A');
    for (size_t i = 0; i < sizeof font / sizeof font[0]; i++)
        if (font[i].c == c)
            return font[i].rows;
    return NULL;
}

void plat_hud_text(uint8_t *rgb, int w, int h, size_t stride, int x0, int y0, int scale,
                   const char *text)
{
    int n = (int)strlen(text);
    int bw = (n * 6 + 1) * scale, bh = 9 * scale;
    for (int y = y0; y < y0 + bh && y < h; y++)
        for (int x = x0; x < x0 + bw && x < w; x++) {
            if (x < 0 || y < 0)
                continue;
            uint8_t *p = rgb + (size_t)y * stride + (size_t)x * 3;
            p[0] = (uint8_t)(p[0] / 4);
            p[1] = (uint8_t)(p[1] / 4);
            p[2] = (uint8_t)(p[2] / 4);
        }
    for (int i = 0; i < n; i++) {
        const uint8_t *g = glyph(text[i]);
        if (!g)
            continue;
        for (int r = 0; r < 7; r++)
            for (int c = 0; c < 5; c++) {
                if (!(g[r] & (16 >> c)))
                    continue;
                for (int sy = 0; sy < scale; sy++)
                    for (int sx = 0; sx < scale; sx++) {
                        int x = x0 + (1 + i * 6 + c) * scale + sx, y = y0 + (1 + r) * scale + sy;
                        if (x < 0 || y < 0 || x >= w || y >= h)
                            continue;
                        memset(rgb + (size_t)y * stride + (size_t)x * 3, 255, 3);
                    }
            }
    }
}
