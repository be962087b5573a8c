/* bench_media_seq — a 100-frame smoke sequence played in a 60 Hz flight.
 *
 * The sequence: tests/smoke_seq.h's plume (100 VTK unstructured grids of
 * 768 hexahedra, written at bench time), packed by `vfly media-pack --size
 * 40x40x60 --tf 0.05,0.97` (96 000 voxels a frame, 9.6 MB; the density
 * below 0.05 empty, so the media pass skips the air around the plume). The flight: the bundled
 * terrain (resident, line sweep), 1280x720 `balanced`, 2 threads (the
 * caller + 1 worker), along assets/default.path at 60 Hz paced to the wall
 * clock (each frame starts on its tick, as `vfly fly --window` runs), the
 * engine clock at n / 60 s, the sequence at 30 frames/s looping (so a new
 * frame every other tick, streamed by the loader thread through 4 slots).
 * Three flights alternate, REPS times: with the smoke (placed on the path:
 * 2 km wide, 3 km tall), with frame 50 of the pack as a static media volume
 * at the same place (the media pass's own cost, without streaming), and the
 * terrain alone. Per flight: median and p99
 * frame ms, missed frames (over the 16.67 ms budget), missed frames the
 * terrain-only flight of that repetition did not miss at the same frame,
 * frames with the smoke drawn, the media pass's median, sequence frames
 * loaded and those read inside a frame (the loader was not ahead), and
 * heap allocations in the loop (tests/testutil.h's counter).
 * Writes out/bench/media_seq.md and .csv. VF_BENCH_QUICK=1: 240 frames.
 * VF_BENCH_TRACE=FILE: also one CSV line a frame (flight, frame, ms, render
 * and media pass ms, ladder step, media spacing, media drawn, missed). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "arena.h"
#include "fly_media.h"
#include "load.h"
#include "packer.h"
#include "path.h"
#include "plat.h"
#include "smoke_seq.h"
#include "testutil.h"
#include "vfly.h"
#include "vmp.h"

int cmd_media_pack(int argc, char **argv);

#define W 1280
#define H 720
#define REPS 3
#define FPS 60.0

typedef struct flight {
    vf_engine *e;
    void *mem;
    size_t bytes;
    fly_media fm;
    int seq;
} flight;

/* spec: --media's value (the sequence), or NULL; grid: a static media
 * volume instead (placed as spec would place it), or NULL. */
static int open_flight(flight *f, packer_mem *pm, const char *spec, const vf_media_grid *grid,
                       arena *a)
{
    memset(&f->fm, 0, sizeof f->fm);
    f->seq = -1;
    f->bytes = (size_t)512 << 20;
    f->mem = plat_mem_reserve(f->bytes);
    vf_config cfg = {.memory = f->mem, .memory_size = f->bytes, .threads = 1,
                     .quality = VF_QUALITY_BALANCED};
    if (!f->mem || vf_engine_create(&cfg, &f->e) != VF_OK)
        return 1;
    if (spec && (fly_media_arg(&f->fm, spec) || fly_media_volumes(&f->fm, f->e, a)))
        return 1;
    if (spec)
        f->seq = f->fm.item[0].d.volume;
    int gvol = -1;
    if (grid && vf_engine_media_volume(f->e, grid, &gvol) != VF_OK)
        return 1;
    vf_pack_desc pd = {.read = packer_mem_reader, .user = pm, .max_width = W, .max_height = H};
    if (vf_engine_load_pack(f->e, &pd) != VF_OK) {
        fprintf(stderr, "bench_media_seq: %s\n", vf_engine_error(f->e));
        return 1;
    }
    if (grid) {
        vf_media_desc d = {.volume = gvol, .translate = {12000, 4300, 800}, .scale = {5, 5, 5}};
        vf_media_id id;
        return vf_engine_media_add(f->e, &d, &id) != VF_OK;
    }
    return spec && fly_media_add(&f->fm, f->e);
}

static void close_flight(flight *f)
{
    vf_engine_destroy(f->e);
    fly_media_close(&f->fm);
    plat_mem_release(f->mem, f->bytes);
}

typedef struct result {
    double med, p99, media_med;
    int missed, drawn;
    uint64_t allocs, loads, inline_loads;
} result;

/* Flies n ticks at 60 Hz; missed_at[i] = 1 when frame i missed. */
static FILE *trace; /* VF_BENCH_TRACE=FILE: one line a frame */

static void fly(flight *f, const path *p, int n, uint8_t *fb, double *ms, double *mms,
                uint8_t *missed_at, result *r, const char *name, int rep)
{
    vf_framebuffer b = {fb, W, H, (size_t)W * 3};
    memset(r, 0, sizeof *r);
    vf_media_seq_stats s0 = {0}, s1 = {0};
    if (f->seq >= 0)
        vf_engine_media_seq_stats(f->e, f->seq, &s0);
    uint64_t a0 = test_alloc_count();
    uint64_t t0 = plat_now_ns();
    int nm = 0;
    for (int i = 0; i < n; i++) {
        double t = path_frame_time((unsigned long long)i, FPS);
        path_pose q;
        path_at_time(p, t, &q);
        vf_frame_stats st;
        if (vf_engine_set_time(f->e, t) != VF_OK ||
            vf_engine_set_camera(f->e, q.eye, q.fwd, q.up, 60, NULL) != VF_OK ||
            vf_engine_frame(f->e, &b, 1000.0 / FPS, &st) != VF_OK) {
            fprintf(stderr, "bench_media_seq: %s\n", vf_engine_error(f->e));
            exit(1);
        }
        ms[i] = st.ms;
        missed_at[i] = (uint8_t)st.missed;
        r->missed += st.missed;
        if (st.media) {
            r->drawn++;
            mms[nm++] = st.media_ms;
        }
        if (trace)
            fprintf(trace, "%d,%s,%d,%.3f,%.3f,%.3f,%d,%.1f,%d,%d\n", rep, name, i, st.ms,
                    st.render_ms, st.media_ms, st.quality_step, (double)st.media_step,
                    st.media, st.missed);
        plat_sleep_until(t0 + (uint64_t)((i + 1) * 1e9 / FPS));
    }
    r->allocs = test_alloc_count() - a0;
    if (f->seq >= 0)
        vf_engine_media_seq_stats(f->e, f->seq, &s1);
    r->loads = s1.loads - s0.loads;
    r->inline_loads = s1.loads_inline - s0.loads_inline;
    r->med = test_quantile(ms, n, 0.5);
    r->p99 = test_quantile(ms, n, 0.99);
    r->media_med = nm ? test_quantile(mms, nm, 0.5) : 0;
}

int main(void)
{
    int quick = getenv("VF_BENCH_QUICK") && atoi(getenv("VF_BENCH_QUICK"));
    int n = quick ? 240 : 600;
    char dir[] = "/tmp/vfly_bench_mseq_XXXXXX";
    if (!mkdtemp(dir) || smoke_write_sequence(dir, 100)) {
        fprintf(stderr, "bench_media_seq: cannot write the smoke sequence\n");
        return 1;
    }
    char pattern[256], vmp[256], spec[300];
    snprintf(pattern, sizeof pattern, "%s/smoke_%%03d.vtk", dir);
    snprintf(vmp, sizeof vmp, "%s/smoke.vmp", dir);
    snprintf(spec, sizeof spec, "%s@12000,4300,800,5:30", vmp);
    static char out[16384], err[16384];
    char *pargv[] = {"media-pack", pattern, "--size", "40x40x60", "--tf", "0.05,0.97", "--out",
                     vmp, NULL};
    uint64_t tp = plat_now_ns();
    if (test_run_split(cmd_media_pack, 8, pargv, out, err, sizeof out) != 0) {
        fprintf(stderr, "bench_media_seq: media-pack: %s\n", err);
        return 1;
    }
    double pack_s = (double)(plat_now_ns() - tp) / 1e9;
    size_t ab = (size_t)1 << 30;
    void *amem = plat_mem_reserve(ab);
    arena a;
    arena_init(&a, amem, ab, "bench");
    raster el, co;
    vf_err e;
    packer_mem pm;
    if (load_raster("assets/jacksboro_elev_403x344_s16le.raw", NULL, &a, &el, &e) != VF_OK ||
        load_raster("assets/jacksboro_color_403x344_rgb_planar.raw", NULL, &a, &co, &e) != VF_OK ||
        packer_build_mem(&el, &co, 64, &a, &pm, &e) != VF_OK) {
        fprintf(stderr, "bench_media_seq: %s\n", e.msg);
        return 1;
    }
    /* frame 50 of the pack as a static volume: the media pass's own cost */
    size_t vn;
    uint8_t *vb = test_read_file(vmp, &vn);
    vmp_info vi;
    if (!vb || vmp_parse_header(vb, vn, &vi, &e) != VF_OK)
        return 1;
    vf_media_grid g50 = {.density = vb + VMP_HEADER_BYTES + vmp_index_bytes(&vi) +
                                    50 * vi.frame_bytes,
                         .nx = vi.nx, .ny = vi.ny, .nz = vi.nz,
                         .spacing = {vi.spacing[0], vi.spacing[1], vi.spacing[2]}};
    static flight bare, smoke, still;
    if (open_flight(&bare, &pm, NULL, NULL, &a) || open_flight(&smoke, &pm, spec, NULL, &a) ||
        open_flight(&still, &pm, NULL, &g50, &a))
        return 1;
    free(vb);
    vf_terrain_info ti;
    vf_engine_terrain(bare.e, &ti);
    plat_file pf;
    path p;
    if (plat_file_map("assets/default.path", &pf, &e) != VF_OK ||
        path_parse(&a, (const char *)pf.data, pf.size, &p, &e) != VF_OK ||
        path_resolve(&a, &p, ti.width_m, ti.height_m, ti.hmax, &e) != VF_OK) {
        fprintf(stderr, "bench_media_seq: path: %s\n", e.msg);
        return 1;
    }
    plat_file_unmap(&pf);
    uint8_t *fb = malloc((size_t)W * H * 3);
    double *ms = malloc(sizeof(double) * (size_t)n), *mms = malloc(sizeof(double) * (size_t)n);
    uint8_t *mb = malloc((size_t)n), *mw = malloc((size_t)n);
    if (!fb || !ms || !mms || !mb || !mw)
        return 1;
    const char *tp_ = getenv("VF_BENCH_TRACE");
    if (tp_ && *tp_ && (trace = fopen(tp_, "w")) != NULL)
        fprintf(trace, "rep,flight,frame,ms,render_ms,media_ms,step,media_step,media,missed\n");
    result rb[REPS], rs[REPS], rf[REPS];
    int extra[REPS];
    for (int r = 0; r < REPS; r++) {
        fly(&smoke, &p, n, fb, ms, mms, mw, &rs[r], "smoke", r);
        fly(&still, &p, n, fb, ms, mms, mb, &rf[r], "still", r);
        fly(&bare, &p, n, fb, ms, mms, mb, &rb[r], "bare", r);
        extra[r] = 0;
        for (int i = 0; i < n; i++)
            extra[r] += mw[i] && !mb[i];
        fprintf(stderr,
                "bench_media_seq: rep %d: terrain median %.2f p99 %.2f missed %d | smoke median "
                "%.2f p99 %.2f missed %d (%d not missed without) drawn %d media %.2f ms loads "
                "%llu inline %llu allocs %llu | frame 50 alone median %.2f p99 %.2f missed %d "
                "media %.2f ms\n",
                r, rb[r].med, rb[r].p99, rb[r].missed, rs[r].med, rs[r].p99, rs[r].missed,
                extra[r], rs[r].drawn, rs[r].media_med, (unsigned long long)rs[r].loads,
                (unsigned long long)rs[r].inline_loads, (unsigned long long)rs[r].allocs,
                rf[r].med, rf[r].p99, rf[r].missed, rf[r].media_med);
    }
    mkdir("out", 0755);
    mkdir("out/bench", 0755);
    FILE *md = fopen("out/bench/media_seq.md", "w"), *csv = fopen("out/bench/media_seq.csv", "w");
    if (!md || !csv)
        return 1;
    fprintf(md, "# bench_media_seq: a 100-frame smoke sequence (40x40x60, --tf 0.05,0.97, 30 "
                "frames/s, looping) "
                "in a %dx%d balanced 60 Hz flight, 2 threads, %d frames\n\n",
            W, H, n);
    fprintf(md, "media-pack of the 100 grids: %.2f s (every CPU).\n\n", pack_s);
    fprintf(md, "| rep | terrain median / p99 ms | missed | + smoke median / p99 ms | ratio | "
                "missed | missed only with smoke | smoke drawn | media pass ms | loads / inline "
                "| allocs in loop | frame 50 alone: median / p99 ms, missed, media pass ms |\n"
                "|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    fprintf(csv, "rep,bare_med_ms,bare_p99_ms,bare_missed,smoke_med_ms,smoke_p99_ms,smoke_missed,"
                 "smoke_extra_missed,smoke_drawn,media_med_ms,loads,inline_loads,allocs\n");
    for (int r = 0; r < REPS; r++) {
        fprintf(md, "| %d | %.2f / %.2f | %d | %.2f / %.2f | %.2f | %d | %d | %d | %.2f | %llu / "
                    "%llu | %llu | %.2f / %.2f, %d, %.2f |\n",
                r, rb[r].med, rb[r].p99, rb[r].missed, rs[r].med, rs[r].p99,
                rs[r].med / rb[r].med, rs[r].missed, extra[r], rs[r].drawn, rs[r].media_med,
                (unsigned long long)rs[r].loads, (unsigned long long)rs[r].inline_loads,
                (unsigned long long)(rs[r].allocs + rb[r].allocs), rf[r].med, rf[r].p99,
                rf[r].missed, rf[r].media_med);
        fprintf(csv, "%d,%.3f,%.3f,%d,%.3f,%.3f,%d,%d,%d,%.3f,%llu,%llu,%llu\n", r, rb[r].med,
                rb[r].p99, rb[r].missed, rs[r].med, rs[r].p99, rs[r].missed, extra[r],
                rs[r].drawn, rs[r].media_med, (unsigned long long)rs[r].loads,
                (unsigned long long)rs[r].inline_loads,
                (unsigned long long)(rs[r].allocs + rb[r].allocs));
    }
    fclose(md);
    fclose(csv);
    if (trace)
        fclose(trace);
    FILE *in = fopen("out/bench/media_seq.md", "r");
    char line[1024];
    while (in && fgets(line, sizeof line, in))
        fputs(line, stdout);
    if (in)
        fclose(in);
    close_flight(&bare);
    close_flight(&smoke);
    close_flight(&still);
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0)
        fprintf(stderr, "bench_media_seq: could not remove %s\n", dir);
    free(fb);
    free(ms);
    free(mms);
    free(mb);
    free(mw);
    return 0;
}
