/* sim_loop — a minimal simulator embedding vfly (docs/embedding.md).
 *
 *   build/examples/sim_loop PACK.vfp [TICKS] [WxH]
 *
 * A fixed 60 Hz physics tick moves a body along a circle over the terrain
 * (simple integration of velocity and a turn rate); every tick the camera
 * rides on the body and vf_engine_frame renders into the simulator's own
 * buffer within a 16.6 ms budget. Prints one line per 60 ticks and a
 * summary: ticks, missed frames, tiles loaded, arena high-water mark.
 * Uses only the public API (vfly.h) and the platform's positioned read. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <unistd.h>

#include "plat.h"
#include "vfly.h"

static vf_status read_pack(void *user, uint64_t off, void *buf, size_t len)
{
    vf_err e;
    return plat_read_at(*(int *)user, off, buf, len, &e);
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: sim_loop PACK.vfp [TICKS] [WxH]\n");
        return 2;
    }
    int ticks = argc > 2 ? atoi(argv[2]) : 600, w = 320, h = 180;
    if (argc > 3 && sscanf(argv[3], "%dx%d", &w, &h) != 2)
        return 2;
    int fd = open(argv[1], O_RDONLY);
    if (fd < 0) {
        perror(argv[1]);
        return 1;
    }
    size_t mem_size = (size_t)128 << 20;
    void *mem = plat_mem_reserve(mem_size);
    vf_config cfg = {.memory = mem, .memory_size = mem_size, .threads = 1,
                     .quality = VF_QUALITY_FAST};
    vf_engine *eng;
    if (!mem || vf_engine_create(&cfg, &eng) != VF_OK) {
        fprintf(stderr, "sim_loop: cannot create the engine\n");
        return 1;
    }
    vf_pack_desc pd = {.read = read_pack, .user = &fd, .loaders = 1, .max_width = w,
                       .max_height = h};
    if (vf_engine_load_pack(eng, &pd) != VF_OK) {
        fprintf(stderr, "sim_loop: %s: %s\n", argv[1], vf_engine_error(eng));
        return 1;
    }
    vf_terrain_info ti;
    vf_engine_terrain(eng, &ti);
    uint8_t *fb_mem = malloc((size_t)w * h * 3); /* the host's buffer, allocated once */
    if (!fb_mem)
        return 1;
    /* written once now, so the first frame does not pay its page faults
     * (not 0: malloc + memset 0 may become calloc, which does not touch) */
    memset(fb_mem, 0x40, (size_t)w * h * 3);
    vf_framebuffer fb = {fb_mem, w, h, (size_t)w * 3};
    /* the body: position, heading, speed; a 60 Hz tick */
    const double dt = 1.0 / 60;
    double cx = ti.width_m / 2, cy = ti.height_m / 2, r = 0.3 * fmin(ti.width_m, ti.height_m);
    double pos[3] = {cx + r, cy, ti.hmax + 0.05 * fmax(ti.width_m, ti.height_m)};
    double speed = 2 * M_PI * r / 60; /* one lap a minute */
    vf_frame_stats st = {0};
    for (int t = 0; t < ticks; t++) {
        /* the tick's time is counted, not summed (no drift over long runs);
         * the body's state on its circle is a function of that time */
        double time = (double)(t + 1) / 60.0, heading = time * 2 * M_PI / 60;
        double vel[3] = {-sin(heading) * speed, cos(heading) * speed, 0};
        pos[0] = cx + r * cos(heading);
        pos[1] = cy + r * sin(heading);
        double fwd[3] = {vel[0], vel[1], -0.3 * speed}, up[3] = {0, 0, 1};
        if (vf_engine_set_camera(eng, pos, fwd, up, 60, vel) != VF_OK ||
            vf_engine_frame(eng, &fb, 1000.0 * dt, &st) != VF_OK) {
            fprintf(stderr, "sim_loop: tick %d: %s\n", t, vf_engine_error(eng));
            return 1;
        }
        if (t % 60 == 59)
            printf("tick %d: %.2f ms, step %d, %u tiles drawn, %u resident\n", t + 1, st.ms,
                   st.quality_step, st.tiles_drawn, st.tiles_resident);
    }
    printf("ticks: %d\nmissed: %llu\ntiles_loaded: %llu\nload_errors: %llu\narena_bytes: %zu\n",
           ticks, (unsigned long long)st.frames_missed, (unsigned long long)st.tiles_loaded,
           (unsigned long long)st.load_errors, vf_engine_arena_high(eng));
    vf_engine_destroy(eng);
    plat_mem_release(mem, mem_size);
    free(fb_mem);
    close(fd);
    return 0;
}
