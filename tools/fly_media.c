/* fly_media — `vfly fly`'s media arguments and scene inputs (fly_media.h). */
#include "fly_media.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <unistd.h>

#include "cli.h"
#include "plat.h"
#include "save.h"
#include "scene.h"
#include "scene_parse.h"
#include "vmp.h"

#define MEDIA_USAGE                                                                                \
    "--media expects FILE.slc@X,Y,Z[,SCALE] or FILE.vmp@X,Y,Z[,SCALE][:RATE[:loop|once]] "          \
    "(metres; SCALE > 0; RATE frames/s > 0)"

int fly_media_arg(fly_media *m, const char *spec)
{
    const char *at = strrchr(spec, '@');
    if (!at || at == spec)
        return cli_fail("fly: %s, got '%s'", MEDIA_USAGE, spec) + 1;
    if (m->count >= FLY_MEDIA_MAX)
        return cli_fail("fly: more than %d media", FLY_MEDIA_MAX) + 1;
    double v[4] = {0, 0, 0, 1}, rate = 0;
    const char *p = at + 1;
    int n = 0, has_rate = 0, once = 0;
    for (;;) {
        char *end = NULL;
        v[n] = strtod(p, &end);
        if (end == p || !isfinite(v[n]))
            return cli_fail("fly: %s, got '%s'", MEDIA_USAGE, spec) + 1;
        n++;
        if (*end == 0)
            break;
        if (*end == ':') { /* :RATE[:loop|once] */
            p = end + 1;
            rate = strtod(p, &end);
            if (end == p || !isfinite(rate) || !(rate > 0) || rate > 1e6)
                return cli_fail("fly: %s, got '%s'", MEDIA_USAGE, spec) + 1;
            has_rate = 1;
            if (*end == ':' && !strcmp(end + 1, "once"))
                once = 1;
            else if (*end && !(*end == ':' && !strcmp(end + 1, "loop")))
                return cli_fail("fly: %s, got '%s'", MEDIA_USAGE, spec) + 1;
            break;
        }
        if (*end != ',' || n == 4)
            return cli_fail("fly: %s, got '%s'", MEDIA_USAGE, spec) + 1;
        p = end + 1;
    }
    if (n < 3 || (n == 4 && !(v[3] > 0)))
        return cli_fail("fly: %s, got '%s'", MEDIA_USAGE, spec) + 1;
    fly_media_item *it = &m->item[m->count];
    memset(it, 0, sizeof *it);
    if ((size_t)(at - spec) >= sizeof it->arg)
        return cli_fail("fly: --media: file name too long") + 1;
    memcpy(it->arg, spec, (size_t)(at - spec));
    it->arg[at - spec] = 0;
    it->slc = it->arg;
    it->rate = rate;
    it->once = once;
    it->has_rate = has_rate;
    it->fd = -1;
    for (int i = 0; i < 3; i++) {
        it->d.translate[i] = v[i];
        it->d.scale[i] = v[3];
    }
    m->count++;
    return 0;
}

int fly_media_is_scene(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return 0;
    char buf[512];
    size_t n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    size_t i = 0;
    while (i < n) {
        if (buf[i] == '#') {
            while (i < n && buf[i] != '\n')
                i++;
        } else if (buf[i] == ' ' || buf[i] == '\t' || buf[i] == '\r' || buf[i] == '\n') {
            i++;
        } else {
            break;
        }
    }
    return n - i >= 10 && memcmp(buf + i, "vfly-scene", 10) == 0;
}

/* path's folder + rel, from a (rel as written in the scene file). */
static const char *join_dir(arena *a, const char *path, const char *rel)
{
    const char *slash = strrchr(path, '/');
    size_t n = strlen(rel) + (slash ? (size_t)(slash - path) + 1 : 0) + 1;
    char *out = arena_push(a, n, 1);
    if (!out)
        return NULL;
    if (rel[0] == '/' || !slash)
        snprintf(out, n, "%s", rel);
    else
        snprintf(out, n, "%.*s/%s", (int)(slash - path), path, rel);
    return out;
}

int fly_media_scene(fly_media *m, const char *path, arena *a)
{
    vf_err e;
    err_clear(&e);
    plat_file pf;
    if (plat_file_map(path, &pf, &e) != VF_OK)
        return cli_fail_err(&e);
    scene_file sf;
    vf_status s = scene_parse((const char *)pf.data, pf.size, a, &sf, &e);
    plat_file_unmap(&pf);
    if (s != VF_OK)
        return cli_fail("%s: %s", path, e.msg);
    if (!sf.flight)
        return cli_fail("%s: fly needs a 'flight TERRAIN [COLOR]' line (a DEM or .vfp pack)",
                        path);
    m->from_scene = 1;
    m->fog.density = sf.hfog.density;
    m->fog.scale = sf.hfog.scale;
    m->fog.base = sf.hfog.base;
    memcpy(m->fog.rgb, sf.hfog.rgb, sizeof m->fog.rgb);
    m->terrain = join_dir(a, path, sf.flight);
    m->color = sf.flight_color ? join_dir(a, path, sf.flight_color) : NULL;
    if (!m->terrain || (sf.flight_color && !m->color))
        return cli_fail("%s: %s", path, a->error);
    for (int i = 0; i < sf.count; i++) {
        const scene_item *it = &sf.items[i];
        if (it->kind != SCENE_MEDIA)
            continue; /* the voxelized terrain is render's; fly streams `flight` */
        if (m->count >= FLY_MEDIA_MAX)
            return cli_fail("%s: line %d: more than %d media", path, it->line, FLY_MEDIA_MAX);
        if (!it->has_translate)
            return cli_fail("%s: line %d: fly places media by translate=X,Y,Z", path, it->line);
        fly_media_item *mi = &m->item[m->count++];
        memset(mi, 0, sizeof *mi);
        mi->fd = -1;
        mi->slc = join_dir(a, path, it->slc);
        if (!mi->slc)
            return cli_fail("%s: %s", path, a->error);
        memcpy(mi->d.translate, it->translate, sizeof mi->d.translate);
        memcpy(mi->d.scale, it->scale, sizeof mi->d.scale);
        memcpy(mi->d.rotate, it->rotate, sizeof mi->d.rotate);
        memcpy(mi->d.albedo, it->albedo, sizeof mi->d.albedo);
        mi->d.sigma = it->sigma;
    }
    return 0;
}

static vf_status fd_read(void *user, uint64_t off, void *buf, size_t len)
{
    vf_err e;
    return plat_read_at(*(const int *)user, off, buf, len, &e);
}

/* 1 when it->slc is a media pack, registered as a sequence with eng; 0
 * when it is not one; -1 after printing the error. */
static int fly_media_pack(fly_media_item *it, vf_engine *eng)
{
    int fd = open(it->slc, O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return 0; /* load_vol8 names the error */
    char mg[8];
    if (read(fd, mg, 8) != 8 || memcmp(mg, VMP_MAGIC, 8) != 0) {
        close(fd);
        return 0;
    }
    it->fd = fd;
    vf_media_seq_desc sd = {.read = fd_read, .user = &it->fd, .rate = it->rate,
                            .once = it->once, .verify = 1};
    if (vf_engine_media_sequence(eng, &sd, &it->d.volume) != VF_OK) {
        cli_fail("%s: %s", it->slc, vf_engine_error(eng));
        return -1;
    }
    return 1;
}

void fly_media_close(fly_media *m)
{
    for (int i = 0; i < m->count; i++)
        if (m->item[i].fd >= 0) {
            close(m->item[i].fd);
            m->item[i].fd = -1;
        }
}

int fly_media_volumes(fly_media *m, vf_engine *eng, arena *a)
{
    for (int i = 0; i < m->count; i++) {
        fly_media_item *it = &m->item[i];
        int j = 0;
        while (j < i && strcmp(m->item[j].slc, it->slc))
            j++;
        if (j < i) {
            it->d.volume = m->item[j].d.volume;
            continue;
        }
        vf_err e;
        err_clear(&e);
        int is_pack = fly_media_pack(it, eng);
        if (is_pack < 0)
            return 1;
        if (is_pack)
            continue;
        if (it->has_rate)
            return cli_fail("%s: :RATE is for media packs (.vmp, written by vfly media-pack); "
                            "this is not one",
                            it->slc);
        arena_mark mk = arena_get_mark(a);
        vol8 v;
        if (load_vol8(it->slc, a, &v, &e) != VF_OK)
            return cli_fail_err(&e);
        if (v.channels != 1)
            return cli_fail("%s: a colour (TEX) volume, not a density (SLC) one", it->slc);
        vf_media_grid g = {.density = v.data, .nx = v.nx, .ny = v.ny, .nz = v.nz,
                           .spacing = {v.spacing[0], v.spacing[1], v.spacing[2]}};
        vf_status s = vf_engine_media_volume(eng, &g, &it->d.volume);
        arena_rewind(a, mk); /* the engine copied it */
        if (s != VF_OK)
            return cli_fail("%s: %s", it->slc, vf_engine_error(eng));
    }
    return 0;
}

int fly_media_add(const fly_media *m, vf_engine *eng)
{
    if (vf_engine_set_fog(eng, &m->fog) != VF_OK)
        return cli_fail("fly: %s", vf_engine_error(eng));
    for (int i = 0; i < m->count; i++) {
        vf_media_id id;
        if (vf_engine_media_add(eng, &m->item[i].d, &id) != VF_OK)
            return cli_fail("%s: %s", m->item[i].slc, vf_engine_error(eng));
    }
    return 0;
}
