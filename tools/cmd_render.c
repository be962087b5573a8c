/* cmd_render — `vfly render`: one frame of a terrain file or a scene file.
 *
 * A terrain file (any format load_raster reads, optional --color) is
 * voxelized by vtm into tiles of at most 256 x 256 columns; a scene file
 * (`vfly-scene 1`, docs/formats.md) names SLC/TEX volumes relative to its
 * folder. On the line sweep a terrain file's grid is built tile by tile as
 * the tiles are voxelized, no volume staying (vf_engine_view_voxelizer).
 * The frame is rendered --repeat times and `ms:` reports the median
 * (rendering only: no loading, no voxelization); `first_frame_ms:` is
 * the process's age when the first frame is complete in memory (before
 * the file write). Everything lives in one
 * tool arena; rendering itself allocates nothing. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "arena.h"
#include "cli.h"
#include "georef.h"
#include "load.h"
#include "plat.h"
#include "save.h"
#include "tool_engine.h"
#include "vfly.h"

int cmd_render(int argc, char **argv);

#define USAGE                                                                                      \
    "usage: vfly render INPUT [--color FILE (default: none)] --size WxH "                          \
    "[--eye X,Y,Z --look X,Y,Z (default: south of the terrain, looking north) [--up X,Y,Z "        \
    "(default: 0,0,1)]] [--fov DEG (default: 60)] [--quality fast|balanced|high|reference "        \
    "(default: balanced)] [--ssaa N] [--step VOXELS] [--interp nearest|trilinear] [--refine N] "   \
    "(defaults: the preset's) [--sun AZ,EL] [--fog PER_M] (default: the scene's) "                 \
    "[--threads N (default: every CPU)] [--splat SIGMA (default: 1)] [--zscale M (default: the "   \
    "post spacing)] [--repeat N (default: 1)] [--path auto|volume|surface|sweep (default: "        \
    "auto)] [--posts closed|voxel (default: closed)] [--sweep-spacing PX] [--sweep-tol N] [--sweep-recast N] (defaults: the preset's) "     \
    "--out FILE.png|FILE.ppm|- [--format png|ppm (default: from the --out name)]"

/* Terrain inputs are voxelized with the report's Gaussian splat by default:
 * without it the surface is stair-stepped at the vertical voxel size. */
#define RENDER_DEFAULT_SPLAT 1.0

static const char *ext_of(const char *path)
{
    const char *slash = strrchr(path, '/'), *dot = strrchr(path, '.');
    return dot && (!slash || dot > slash) ? dot + 1 : "";
}

static int parse_num(const char *s, double lo, double hi, double *out)
{
    if (!s || !*s)
        return -1;
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno || *end || !isfinite(v) || v < lo || v > hi)
        return -1;
    *out = v;
    return 0;
}

static int is_scene_file(const plat_file *f)
{
    size_t i = 0;
    while (i < f->size) {
        char c = (char)f->data[i];
        if (c == '#') {
            while (i < f->size && f->data[i] != '\n')
                i++;
        } else if (c == ' ' || c == '\t' || c == '\r' || c == '\n') {
            i++;
        } else {
            break;
        }
    }
    return f->size - i >= 10 && memcmp(f->data + i, "vfly-scene", 10) == 0;
}

/* The terrain file (and its colour) into the tool arena, for the voxelizer. */
static int load_terrain(const char *path, const char *color, arena *a, raster **elev_out,
                        raster **col_out)
{
    vf_err e;
    err_clear(&e);
    raster *elev = arena_push_zero(a, sizeof *elev, 64);
    raster *col = color ? arena_push_zero(a, sizeof *col, 64) : NULL;
    if (!elev || (color && !col))
        return cli_fail("%s: %s", path, a->error);
    if (load_raster(path, NULL, a, elev, &e) != VF_OK)
        return cli_fail_err(&e);
    if (elev->channels != 1)
        return cli_fail("%s: elevation must have 1 channel, not %d", path, elev->channels);
    if (color && load_color(color, NULL, elev, a, col, &e) != VF_OK)
        return cli_fail_err(&e);
    *elev_out = elev;
    *col_out = col;
    return 0;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

int cmd_render(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    const char *input = NULL, *color = NULL, *out = NULL, *quality = "balanced";
    const char *interp = NULL, *format = NULL;
    int w = 0, h = 0, have_eye = 0, have_look = 0, have_up = 0, threads = cli_default_workers(),
        repeat = 1;
    double eye[3], look[3], up[3] = {0, 0, 1}, fov = 60; /* vf_render_desc's default */
    double ssaa = 0, step = 0, refine = -1, fog = -1, sun[3], spacing = 0, tol = -1;
    double recast = -1;
    double splat = RENDER_DEFAULT_SPLAT, zscale = 0;
    int have_sun = 0;
    const char *path = "auto", *posts = "closed";
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        int two = 1;
        if (!strcmp(a, "--color"))
            color = v;
        else if (!strcmp(a, "--out"))
            out = v;
        else if (!strcmp(a, "--quality"))
            quality = v;
        else if (!strcmp(a, "--interp"))
            interp = v;
        else if (!strcmp(a, "--surface") || !strcmp(a, "--coherent")) {
            /* = --path surface; --coherent is its old spelling, still accepted */
            path = "surface";
            two = 0;
        } else if (!strcmp(a, "--sweep")) { /* = --path sweep */
            path = "sweep";
            two = 0;
        } else if (!strcmp(a, "--path"))
            path = v;
        else if (!strcmp(a, "--posts"))
            posts = v;
        else if (!strcmp(a, "--size")) {
            if (!v || cli_parse_size(v, 16384, &w, &h))
                return cli_usage_error(USAGE, "--size: expected WxH (1..16384), got '%s'",
                                       v ? v : "");
        } else if (!strcmp(a, "--eye")) {
            if (!v || cli_parse_vec3(v, eye))
                return cli_usage_error(USAGE, "--eye: expected X,Y,Z, got '%s'", v ? v : "");
            have_eye = 1;
        } else if (!strcmp(a, "--look")) {
            if (!v || cli_parse_vec3(v, look))
                return cli_usage_error(USAGE, "--look: expected X,Y,Z, got '%s'", v ? v : "");
            have_look = 1;
        } else if (!strcmp(a, "--up")) {
            if (!v || cli_parse_vec3(v, up))
                return cli_usage_error(USAGE, "--up: expected X,Y,Z, got '%s'", v ? v : "");
            have_up = 1;
        } else if (!strcmp(a, "--sun")) {
            if (!v || sscanf(v, "%lf,%lf", &sun[0], &sun[1]) != 2 || !isfinite(sun[0]) ||
                !(sun[1] >= -90 && sun[1] <= 90))
                return cli_usage_error(USAGE, "--sun: expected AZ,EL in degrees, got '%s'",
                                       v ? v : "");
            have_sun = 1;
        } else if (!strcmp(a, "--fov")) {
            if (parse_num(v, 1, 170, &fov))
                return cli_usage_error(USAGE, "--fov: expected degrees in 1..170, got '%s'",
                                       v ? v : "");
        } else if (!strcmp(a, "--fog")) {
            if (parse_num(v, 0, 1, &fog))
                return cli_usage_error(USAGE, "--fog: expected a density per metre 0..1, got '%s'",
                                       v ? v : "");
        } else if (!strcmp(a, "--ssaa")) {
            if (parse_num(v, 1, 8, &ssaa) || ssaa != floor(ssaa))
                return cli_usage_error(USAGE, "--ssaa: expected 1..8, got '%s'", v ? v : "");
        } else if (!strcmp(a, "--sweep-spacing")) {
            if (parse_num(v, 1, 4, &spacing))
                return cli_usage_error(USAGE, "--sweep-spacing: expected pixels 1..4, got '%s'",
                                       v ? v : "");
        } else if (!strcmp(a, "--sweep-recast")) {
            if (parse_num(v, 0, 255, &recast) || recast != floor(recast))
                return cli_usage_error(
                    USAGE, "--sweep-recast: expected depth codes 0..255, got '%s'", v ? v : "");
        } else if (!strcmp(a, "--sweep-tol")) {
            if (parse_num(v, 0, 255, &tol) || tol != floor(tol))
                return cli_usage_error(USAGE, "--sweep-tol: expected 0..255, got '%s'", v ? v : "");
        } else if (!strcmp(a, "--step")) {
            if (parse_num(v, 0.001, 64, &step))
                return cli_usage_error(USAGE, "--step: expected voxels 0.001..64, got '%s'",
                                       v ? v : "");
        } else if (!strcmp(a, "--splat")) {
            if (parse_num(v, 0, 8, &splat))
                return cli_usage_error(USAGE, "--splat: expected a sigma in voxels 0..8, got '%s'",
                                       v ? v : "");
        } else if (!strcmp(a, "--zscale")) {
            if (parse_num(v, 1e-3, 1e5, &zscale))
                return cli_usage_error(
                    USAGE, "--zscale: expected metres per voxel 0.001..100000, got '%s'",
                    v ? v : "");
        } else if (!strcmp(a, "--refine")) {
            if (parse_num(v, 0, 64, &refine) || refine != floor(refine))
                return cli_usage_error(USAGE, "--refine: expected 0..64, got '%s'", v ? v : "");
        } else if (!strcmp(a, "--repeat")) {
            double r;
            if (parse_num(v, 1, 100000, &r) || r != floor(r))
                return cli_usage_error(USAGE, "--repeat: expected 1..100000, got '%s'", v ? v : "");
            repeat = (int)r;
        } else if (!strcmp(a, "--threads")) {
            if (cli_threads_opt("render", USAGE, v, &threads))
                return 2;
        } else if (!strcmp(a, "--format")) {
            format = v;
            if (v && strcmp(v, "png") && strcmp(v, "ppm"))
                return cli_usage_error(USAGE, "render: --format expects png|ppm, got '%s'", v);
        } else if (a[0] == '-' && a[1]) {
            return cli_usage_error(USAGE, "render: unknown option '%s'", a);
        } else {
            two = 0;
            if (input)
                return cli_usage_error(USAGE, "render: more than one INPUT ('%s', '%s')", input, a);
            input = a;
        }
        if (two) {
            if (!v)
                return cli_usage_error(USAGE, "render: %s needs a value", a);
            i++;
        }
    }
    if (!input)
        return cli_usage_error(USAGE, "render: no INPUT given");
    if (!out)
        return cli_usage_error(USAGE, "render: --out FILE is required");
    if (!w)
        return cli_usage_error(USAGE, "render: --size WxH is required");
    if (!format &&
        (!strcmp(out, "-") || (strcmp(ext_of(out), "png") && strcmp(ext_of(out), "ppm"))))
        return cli_usage_error(
            USAGE, "render: --out %s: name it .png or .ppm, or give --format png|ppm", out);
    if (have_eye != have_look)
        return cli_usage_error(USAGE, "render: --eye and --look go together");
    (void)have_up;
    vf_quality q;
    if (vf_quality_parse(quality, &q))
        return cli_usage_error(
            USAGE, "--quality: expected fast, balanced, high or reference, got '%s'", quality);
    vf_render_desc rd = {.quality = q, .width = w, .height = h, .fov_deg = fov,
                         .ssaa = (int)ssaa, .sweep_spacing = (float)spacing,
                         .step = (float)step, .up = up};
    /* the sweep grid's posts of a terrain input: closed form from the
     * heights (default) or from every tile's voxels */
    if (!posts || (strcmp(posts, "closed") && strcmp(posts, "voxel")))
        return cli_usage_error(USAGE, "--posts: expected closed or voxel, got '%s'",
                               posts ? posts : "");
    if (!strcmp(posts, "voxel"))
        rd.flags |= VF_RENDER_POSTS_VOXEL;
    if (tol >= 0) {
        rd.sweep_tol = (int)tol;
        rd.flags |= VF_RENDER_SWEEP_TOL;
    }
    if (recast >= 0) {
        rd.sweep_recast = (int)recast;
        rd.flags |= VF_RENDER_SWEEP_RECAST;
    }
    if (refine >= 0) {
        rd.refine = (int)refine;
        rd.flags |= VF_RENDER_REFINE;
    }
    if (have_sun) {
        rd.sun_az = sun[0];
        rd.sun_el = sun[1];
        rd.flags |= VF_RENDER_SUN;
    }
    if (fog >= 0) {
        rd.fog = fog;
        rd.flags |= VF_RENDER_FOG;
    }
    if (have_eye) {
        rd.eye = eye;
        rd.look = look;
    }
    /* Path: auto takes the terrain line sweep for `fast` and `balanced`
     * when the scene is terrain tiles only, else the volume ray path (and
     * for `high`, `reference` and --ssaa). At 1280x720 the sweep is ~25x
     * (fast) and ~15x (balanced) faster than the volume path, at 37.5 / 38.6
     * dB against reference on the bench flight and 40-47 dB (balanced) on
     * the default views of the six DEMs in tests/data; the volume
     * path's trilinear staircase on relief exaggerated 10x (--zscale 10) is
     * where they part most (23-29 dB there): docs/rendering.md. The rule
     * is the engine's (vf_engine_view). */
    if (!path)
        return cli_usage_error(USAGE, "--path: expected auto, volume, surface or sweep");
    if (!strcmp(path, "auto"))
        rd.path = VF_PATH_AUTO;
    else if (!strcmp(path, "surface") || !strcmp(path, "coherent")) /* coherent: old spelling */
        rd.path = VF_PATH_SURFACE;
    else if (!strcmp(path, "sweep"))
        rd.path = VF_PATH_SWEEP;
    else if (!strcmp(path, "volume"))
        rd.path = VF_PATH_VOLUME;
    else
        return cli_usage_error(USAGE, "--path: expected auto, volume, surface or sweep, got '%s'",
                               path);
    if (interp) {
        if (!strcmp(interp, "nearest"))
            rd.interp = VF_INTERP_NEAREST;
        else if (!strcmp(interp, "trilinear"))
            rd.interp = VF_INTERP_TRILINEAR;
        else
            return cli_usage_error(USAGE, "--interp: expected nearest or trilinear, got '%s'",
                                   interp);
    }
    arena a;
    size_t plan = cli_arena_plan((const char *const[]){input, color}, color ? 2 : 1,
                                 CLI_ARENA_VOXEL_POST, (size_t)w * (size_t)h * CLI_ARENA_PER_PIXEL);
    int replanned = 0;
replan:
    if (cli_arena_init(&a, plan, "render"))
        return 1;
    int rc = 1;
    vf_err e;
    err_clear(&e);
    vf_engine *eng = NULL;
    uint8_t *img = arena_push(&a, (size_t)w * h * 3, 64);
    double *times = arena_push_array(&a, (size_t)repeat, sizeof(double), 64);
    if (!img || !times) {
        cli_fail("render: %s", a.error);
        goto done;
    }
    plat_file f;
    if (plat_file_map(input, &f, &e) != VF_OK) {
        cli_fail_err(&e);
        goto done;
    }
    int scn = is_scene_file(&f);
    if (!scn)
        plat_file_unmap(&f);
    raster *elev = NULL, *col = NULL;
    if (!scn && load_terrain(input, color, &a, &elev, &col)) {
        goto done;
    }
    size_t eng_cap = arena_free_bytes(&a);
    if (tool_engine_open(&a, threads, "render", &eng)) {
        if (scn)
            plat_file_unmap(&f);
        goto done;
    }
    vf_scene *s = NULL;
    vf_view *view = NULL;
    vf_view_info vi;
    if (scn) {
        plat_file vf = {0};
        vf_file_io io = tool_file_io(&vf);
        vf_status ss = vf_engine_scene_file(eng, input, (const char *)f.data, f.size, &io, &s);
        plat_file_unmap(&f);
        if (ss != VF_OK) {
            cli_fail("%s", vf_engine_error(eng));
            goto done;
        }
    } else {
        vf_raster er = tool_raster(elev), cr = col ? tool_raster(col) : er;
        vf_voxelize_desc vd = {.elev = &er, .color = col ? &cr : NULL,
                               .tiles_x = (elev->width + 255) / 256,
                               .tiles_y = (elev->height + 255) / 256,
                               .splat_sigma = splat, .zscale = zscale};
        vf_voxelizer *vz;
        if (vf_engine_voxelizer(eng, &vd, &vz, NULL) != VF_OK) {
            cli_fail("%s: %s", input, vf_engine_error(eng));
            goto done;
        }
        /* The plan counted posts; tall or steep terrain needs columns as
         * deep as its height range: measure the tiles and plan again once
         * when the volumes would not fit (unless $VF_TOOL_ARENA_MB says). */
        size_t need, used = vf_engine_arena_used(eng);
        const char *fixed = getenv("VF_TOOL_ARENA_MB");
        /* (the sweep's closed-form posts keep no tile's volume: no replan) */
        int closed = !(rd.flags & VF_RENDER_POSTS_VOXEL) && (int)ssaa <= 1 &&
                     (rd.path == VF_PATH_SWEEP ||
                      (rd.path == VF_PATH_AUTO &&
                       (q == VF_QUALITY_FAST || q == VF_QUALITY_BALANCED)));
        if (!replanned && !closed && !(fixed && *fixed) &&
            vf_voxelizer_bytes(eng, vz, &need) == VF_OK &&
            used + need > eng_cap) {
            plan = a.cap + (used + need - eng_cap) + ((size_t)64 << 20);
            replanned = 1;
            tool_engine_close(eng);
            eng = NULL;
            cli_arena_release(&a);
            goto replan;
        }
        /* the sweep's grid tile by tile as the tiles are voxelized, keeping
         * no volumes; any other path voxelizes the whole scene first */
        if (vf_engine_view_voxelizer(eng, vz, &rd, &s, &view, &vi) != VF_OK) {
            cli_fail("%s: %s", input, vf_engine_error(eng));
            goto done;
        }
    }
    if (scn && color) {
        cli_fail("%s: --color applies to terrain files, not scene files", input);
        goto done;
    }
    rd.scene = s;
    if (scn && vf_engine_view(eng, &rd, &view, &vi) != VF_OK) {
        cli_fail("render: %s", vf_engine_error(eng));
        goto done;
    }
    if (vi.note[0])
        fprintf(stderr, "vfly: render: %s; using the surface path\n", vi.note);
    vf_framebuffer fb = {img, w, h, (size_t)w * 3};
    vf_render_stats st;
    double first_s = -1;
    for (int r = 0; r < repeat; r++) {
        uint64_t t0 = plat_now_ns();
        if (vf_engine_render(eng, view, &rd, &fb, &st) != VF_OK) {
            cli_fail("render: %s", vf_engine_error(eng));
            goto done;
        }
        times[r] = (double)(plat_now_ns() - t0) / 1e6;
        if (r == 0) /* the first frame complete in memory, before any file write */
            first_s = plat_process_age_s();
    }
    qsort(times, (size_t)repeat, sizeof *times, cmp_double);
    if (save_image_as(out, format, img, w, h, 3, &e) != VF_OK) {
        cli_fail_err(&e);
        goto done;
    }
    /* the report goes to stderr when the image goes to stdout */
    FILE *rep = !strcmp(out, "-") ? stderr : stdout;
    fprintf(rep, "quality: %s\n", vf_quality_name(q));
    fprintf(rep, "size: %dx%d\n", w, h);
    fprintf(rep, "threads: %d\n", threads + 1);
    fprintf(rep, "instances: %d\n", st.instances);
    fprintf(rep, "visible: %d\n", st.visible);
    fprintf(rep, "ms: %.3f\n", times[repeat / 2]);
    fprintf(rep, "rays: %llu\n", (unsigned long long)st.rays);
    fprintf(rep, "sky_rays: %llu\n", (unsigned long long)st.misses);
    fprintf(rep, "steps_per_ray: %.2f\n", (double)st.steps / (double)st.rays);
    fprintf(rep, "path: %s\n", st.path == VF_PATH_SWEEP     ? "sweep"
                               : st.path == VF_PATH_SURFACE ? "surface"
                                                            : "volume");
    if (vi.path != VF_PATH_VOLUME)
        fprintf(rep, "map_ms: %.3f\n", vi.map_ms);
    if (first_s >= 0) /* process start (exec, linking, reading) to the first frame */
        fprintf(rep, "first_frame_ms: %.0f\n", first_s * 1e3);
    fprintf(rep, "eye: %.3f,%.3f,%.3f\n", st.eye[0], st.eye[1], st.eye[2]);
    fprintf(rep, "look: %.3f,%.3f,%.3f\n", st.look[0], st.look[1], st.look[2]);
    rc = 0;
done:
    if (eng)
        tool_engine_close(eng);
    cli_arena_release(&a);
    return rc;
}
