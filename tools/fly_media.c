/* fly_media — `vfly fly`'s media arguments and scene inputs (fly_media.h). */
#include "fly_media.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "plat.h"
#include "save.h"
#include "scene.h"
#include "scene_parse.h"

#define MEDIA_USAGE "--media expects FILE.slc@X,Y,Z[,SCALE] (metres; SCALE > 0)"

int fly_media_arg(fly_media *m, const char *spec)
{
    const char *at = strrchr(spec, '@');
    if (!at || at == spec)
        return cli_fail("fly: %s, got '%s'", MEDIA_USAGE, spec) + 1;
    if (m->count >= FLY_MEDIA_MAX)
        return cli_fail("fly: more than %d media", FLY_MEDIA_MAX) + 1;
    double v[4] = {0, 0, 0, 1};
    const char *p = at + 1;
    int n = 0;
    for (;;) {
        char *end = NULL;
        v[n] = strtod(p, &end);
        if (end == p || !isfinite(v[n]))
            return cli_fail("fly: %s, got '%s'", MEDIA_USAGE, spec) + 1;
        n++;
        if (*end == 0)
            break;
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
