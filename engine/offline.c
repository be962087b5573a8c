/* offline — vfly.h's offline calls: a voxelizer over the caller's rasters
 * (vtm), scenes of its tiles or of a scene file's volumes, a prepared view
 * (the terrain maps its path needs + the renderer's context) and still
 * frames of it. Every object lives in the engine's arena; frames allocate
 * nothing. The path rules are `vfly render`'s (docs/rendering.md): AUTO
 * takes the line sweep for the fast and balanced presets without
 * supersampling when the scene is terrain tiles only, else the volume path;
 * an asked sweep the scene does not support runs on the surface path. */
#include "offline.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "camera.h"
#include "engine_internal.h"
#include "fmt_slc.h"
#include "plat.h"
#include "posts_closed.h"
#include "raster.h"
#include "scene_load.h"
#include "scene_parse.h"
#include "render.h"
#include "volume.h"
#include "vtm.h"

struct vf_voxelizer {
    raster elev, color;
    vtm_plan plan;
};

struct vf_scene {
    scene s;
    int hollow; /* vf_engine_view_voxelizer's sweep-only scene: its volumes keep
                   no voxels but the outer faces' (only that view renders it) */
};

struct vf_view {
    vf_scene *sc;
    render_ctx *rc;
    surface_map *hf;   /* NULL: the volume path only */
    render_sweep *sw;  /* NULL: no sweep */
    vf_path path;      /* the resolved path */
    int sweep_only;    /* vf_engine_view_voxelizer's streamed build: no voxels kept */
    vf_quality quality;
    int max_w, max_h;
};

vf_status render_paths_build(arena *a, pool *p, const scene *s, float thr, surface_map *have_hf,
                             int sweep, int sub, surface_map **hf, render_sweep **sw, vf_err *e)
{
    *sw = NULL;
    *hf = have_hf;
    if (!have_hf) {
        vf_status st = surface_map_build(a, s, thr, hf, e);
        if (st != VF_OK) {
            *hf = NULL;
            return st;
        }
    }
    if (!sweep)
        return VF_OK;
    return render_sweep_build_sub(a, s, *hf, p, sub, sw, e);
}

const char *vf_quality_name(vf_quality q) { return render_quality_name(q); }
int vf_quality_parse(const char *name, vf_quality *q) { return render_quality_parse(name, q); }

size_t vf_engine_mark(const vf_engine *e) { return e ? arena_get_mark(&e->root) : 0; }

void vf_engine_rewind(vf_engine *e, size_t mark)
{
    if (!e || e->fly || e->media || mark > arena_get_mark(&e->root))
        return;
    arena_rewind(&e->root, mark);
}

static void raster_of(const vf_raster *in, raster *out)
{
    memset(out, 0, sizeof *out);
    out->width = in->width;
    out->height = in->height;
    out->channels = in->channels;
    out->type = VF_TYPE_F32;
    out->data = (float *)(uintptr_t)in->data; /* the plan only reads it */
    out->g.valid = in->georef != 0;
    out->g.geographic = in->geographic != 0;
    out->g.west = in->west;
    out->g.south = in->south;
    out->g.east = in->east;
    out->g.north = in->north;
    out->g.dx = in->dx;
    out->g.dy = in->dy;
}

vf_status vf_engine_voxelizer(vf_engine *e, const vf_voxelize_desc *d, vf_voxelizer **out,
                              vf_voxelize_info *info)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!d || !d->elev || !out)
        return err_set(&e->err, VF_ERR_INVALID, "voxelize: an elevation raster is required");
    arena_mark m = arena_get_mark(&e->root);
    vf_voxelizer *v = arena_push_zero(&e->root, sizeof *v, 64);
    if (!v)
        return err_set(&e->err, VF_ERR_NOMEM, "voxelize: %s", e->root.error);
    raster_of(d->elev, &v->elev);
    if (d->color)
        raster_of(d->color, &v->color);
    vtm_params p;
    memset(&p, 0, sizeof p);
    p.tiles_x = d->tiles_x;
    p.tiles_y = d->tiles_y;
    p.lod = d->lod;
    p.lod_filter = d->lod_filter == VF_LOD_GAUSS      ? VTM_LOD_GAUSS
                   : d->lod_filter == VF_LOD_DECIMATE ? VTM_LOD_DECIMATE
                                                      : VTM_LOD_BOX;
    p.splat_sigma = d->splat_sigma;
    p.splat_radius = d->splat_radius;
    p.thin = d->thin;
    p.zscale = d->zscale;
    p.exaggeration = d->exaggeration;
    p.spacing_x = d->spacing_x;
    p.spacing_y = d->spacing_y;
    vf_status s = vtm_plan_init(&v->plan, &v->elev, d->color ? &v->color : NULL, &p, &e->err);
    if (s != VF_OK) {
        arena_rewind(&e->root, m);
        return s;
    }
    if (info) {
        info->tiles_x = v->plan.tiles_x;
        info->tiles_y = v->plan.tiles_y;
        info->width = v->plan.w;
        info->height = v->plan.h;
        info->spacing[0] = v->plan.sx;
        info->spacing[1] = v->plan.sy;
        info->spacing[2] = v->plan.dz;
    }
    *out = v;
    return VF_OK;
}

vf_status vf_voxelizer_bytes(vf_engine *e, const vf_voxelizer *vz, size_t *bytes)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!vz || !bytes)
        return err_set(&e->err, VF_ERR_INVALID, "voxelize: no voxelizer");
    /* What vf_voxelizer_scene keeps (every tile's volume and its header)
     * plus the largest tile's scratch, measured tile by tile. */
    size_t sum = 4096, scratch = vtm_measure_bytes(&vz->plan, e->pool);
    for (int ty = 0; ty < vz->plan.tiles_y; ty++)
        for (int tx = 0; tx < vz->plan.tiles_x; tx++) {
            vtm_tile t;
            vf_status s = vtm_tile_measure(&vz->plan, tx, ty, &e->root, e->pool, &t, &e->err);
            if (s != VF_OK)
                return s;
            sum += t.volume_bytes + sizeof(volume) + 2 * 64;
            scratch = t.scratch_bytes > scratch ? t.scratch_bytes : scratch;
        }
    *bytes = sum + scratch;
    return VF_OK;
}

static void tile_of(const volume *v, vf_voxel_tile *o)
{
    o->nx = v->nx;
    o->ny = v->ny;
    o->nz = v->nz;
    for (int i = 0; i < 3; i++) {
        o->origin[i] = v->origin[i];
        o->spacing[i] = v->spacing[i];
    }
    o->stored = volume_stored_voxels(v);
    o->dense = !v->sparse;
    o->voxels = v->vox;
    o->volume = (const struct vf_volume *)(const void *)v;
}

vf_status vf_voxelizer_tile(vf_engine *e, const vf_voxelizer *vz, int tx, int ty,
                            vf_voxel_tile *out)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!vz || !out)
        return err_set(&e->err, VF_ERR_INVALID, "voxelize: no voxelizer");
    arena *a = &e->root;
    arena_mark m = arena_get_mark(a);
    volume *v = arena_push_zero(a, sizeof *v, 64);
    if (!v)
        return err_set(&e->err, VF_ERR_NOMEM, "voxelize: %s", a->error);
    vtm_tile t;
    vf_status s = vtm_tile_measure(&vz->plan, tx, ty, a, e->pool, &t, &e->err);
    if (s == VF_OK)
        s = vtm_voxelize_tile(&vz->plan, &t, a, e->pool, v, &e->err);
    if (s != VF_OK) {
        arena_rewind(a, m);
        return s;
    }
    memset(out, 0, sizeof *out);
    tile_of(v, out);
    out->tx = tx;
    out->ty = ty;
    out->stored = t.stored;
    memcpy(out->origin, t.origin, sizeof out->origin);
    return VF_OK;
}

vf_status vf_engine_tile_planes(vf_engine *e, const vf_voxel_tile *t, uint8_t **density,
                                uint8_t **rgb)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!t || !t->volume || !density || !rgb)
        return err_set(&e->err, VF_ERR_INVALID, "tile planes: no tile");
    const volume *v = (const volume *)(const void *)t->volume;
    size_t nvox = (size_t)v->nx * v->ny * v->nz;
    arena_mark m = arena_get_mark(&e->root);
    uint8_t *slc = arena_push(&e->root, nvox, 64);
    uint8_t *tex = arena_push_array(&e->root, nvox, 3, 64);
    if (!slc || !tex) {
        arena_rewind(&e->root, m);
        return err_set(&e->err, VF_ERR_NOMEM, "voxelize: tile %d,%d: %s", t->tx, t->ty,
                       e->root.error);
    }
    /* Dense SLC + TEX planes of a tile (slice-major, x fastest) from its columns. */
    size_t nx = (size_t)v->nx, ny = (size_t)v->ny;
    for (int j = 0; j < v->ny; j++)
        for (int i = 0; i < v->nx; i++)
            for (int k = 0; k < v->nz; k++) {
                uint32_t x = volume_get(v, i, j, k);
                size_t at = ((size_t)k * ny + (size_t)j) * nx + (size_t)i;
                slc[at] = (uint8_t)(x >> 24);
                tex[at * 3] = (uint8_t)x;
                tex[at * 3 + 1] = (uint8_t)(x >> 8);
                tex[at * 3 + 2] = (uint8_t)(x >> 16);
            }
    *density = slc;
    *rgb = tex;
    return VF_OK;
}

vf_status vf_voxelizer_scene(vf_engine *e, const vf_voxelizer *vz, vf_scene **out)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!vz || !out)
        return err_set(&e->err, VF_ERR_INVALID, "voxelize: no voxelizer");
    arena *a = &e->root;
    arena_mark m = arena_get_mark(a);
    vf_scene *sc = arena_push_zero(a, sizeof *sc, 64);
    vtm_result *res = arena_push_zero(a, sizeof *res, 64);
    if (!sc || !res) {
        arena_rewind(a, m);
        return err_set(&e->err, VF_ERR_NOMEM, "voxelize: %s", a->error);
    }
    vf_status s = vtm_voxelize(&vz->plan, a, e->pool, res, &e->err);
    if (s == VF_OK)
        s = scene_init(&sc->s, a, res->count, &e->err);
    for (int i = 0; s == VF_OK && i < res->count; i++) {
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &res->vols[i]};
        s = scene_add(&sc->s, &d, &e->err);
    }
    if (s != VF_OK) {
        arena_rewind(a, m);
        return s;
    }
    *out = sc;
    return VF_OK;
}

int vf_scene_count(const vf_scene *s) { return s ? s->s.count : 0; }

vf_status vf_scene_tile(const vf_scene *s, int i, vf_voxel_tile *out)
{
    if (!s || !out)
        return VF_ERR_INVALID;
    if (i < 0 || i >= s->s.count)
        return VF_ERR_RANGE;
    if (s->hollow)
        return VF_ERR_UNSUPPORTED;
    memset(out, 0, sizeof *out);
    tile_of(s->s.inst[i].vol, out);
    return VF_OK;
}

/* Folder of path + rel (rel as written in the scene file). */
static void join_dir(char *out, size_t cap, const char *path, const char *rel)
{
    const char *slash = strrchr(path, '/');
    if (rel[0] == '/' || !slash)
        snprintf(out, cap, "%s", rel);
    else
        snprintf(out, cap, "%.*s/%s", (int)(slash - path), path, rel);
}

/* One SLC / TEX file of a scene through io, parsed into the arena. */
static vf_status scene_vol(vf_engine *e, const vf_file_io *io, const char *p, vol8 *out)
{
    const uint8_t *data = NULL;
    size_t size = 0;
    char msg[256] = "";
    vf_status s = io->open(io->user, p, &data, &size, msg);
    if (s != VF_OK)
        return err_set(&e->err, s, "%s", msg[0] ? msg : vf_status_str(s));
    s = fmt_slc_read(data, size, &e->root, out, &e->err);
    if (io->close)
        io->close(io->user, data, size);
    if (s != VF_OK) {
        char tmp[VF_ERR_MSG];
        memcpy(tmp, e->err.msg, sizeof tmp);
        tmp[sizeof tmp - 1] = 0;
        return err_set(&e->err, s, "%s: %s", p, tmp);
    }
    return VF_OK;
}

vf_status vf_engine_scene_file(vf_engine *e, const char *path, const char *text, size_t len,
                               const vf_file_io *io, vf_scene **out)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!path || !text || !io || !io->open || !out)
        return err_set(&e->err, VF_ERR_INVALID, "scene file: path, text and io are required");
    arena *a = &e->root;
    arena_mark m = arena_get_mark(a);
    vf_err *er = &e->err;
    vf_status s = VF_OK;
    scene_file sf;
    vf_scene *sc = arena_push_zero(a, sizeof *sc, 64);
    if (!sc) {
        s = err_set(er, VF_ERR_NOMEM, "%s: %s", path, a->error);
        goto fail;
    }
    if ((s = scene_parse(text, len, a, &sf, er)) != VF_OK) {
        char tmp[VF_ERR_MSG];
        memcpy(tmp, er->msg, sizeof tmp);
        tmp[sizeof tmp - 1] = 0;
        s = err_set(er, s, "%s: %s", path, tmp);
        goto fail;
    }
    if (sf.count == 0) {
        s = err_set(er, VF_ERR_FORMAT, "%s: the scene has no instances", path);
        goto fail;
    }
    if ((s = scene_init(&sc->s, a, sf.count, er)) != VF_OK) {
        char tmp[VF_ERR_MSG];
        memcpy(tmp, er->msg, sizeof tmp);
        tmp[sizeof tmp - 1] = 0;
        s = err_set(er, s, "%s: %s", path, tmp);
        goto fail;
    }
    scene_set_sun(&sc->s, sf.sun_az, sf.sun_el);
    sc->s.fog = sf.fog;
    sc->s.hfog = sf.hfog;
    for (int i = 0; i < sf.count; i++) {
        const scene_item *it = &sf.items[i];
        char p[4096];
        vol8 slc, tex;
        join_dir(p, sizeof p, path, it->slc);
        if ((s = scene_vol(e, io, p, &slc)) != VF_OK)
            goto fail;
        if (slc.channels != 1) {
            s = err_set(er, VF_ERR_FORMAT, "%s: line %d: slc= names a colour (TEX) volume", path,
                        it->line);
            goto fail;
        }
        if (it->tex) {
            join_dir(p, sizeof p, path, it->tex);
            if ((s = scene_vol(e, io, p, &tex)) != VF_OK)
                goto fail;
        }
        volume *v = arena_push_zero(a, sizeof *v, 64);
        if (!v) {
            s = err_set(er, VF_ERR_NOMEM, "%s: %s", path, a->error);
            goto fail;
        }
        char tmp[VF_ERR_MSG];
        if ((s = scene_volume_from_slc(a, &slc, it->tex ? &tex : NULL, v, er)) != VF_OK) {
            memcpy(tmp, er->msg, sizeof tmp);
            tmp[sizeof tmp - 1] = 0;
            s = err_set(er, s, "%s: line %d: %s", path, it->line, tmp);
            goto fail;
        }
        scene_inst_desc d = {.name = it->name, .kind = it->kind, .vol = v,
                             .translate = it->has_translate ? it->translate : NULL,
                             .sigma = it->sigma};
        memcpy(d.rotate, it->rotate, sizeof d.rotate);
        memcpy(d.scale, it->scale, sizeof d.scale);
        memcpy(d.albedo, it->albedo, sizeof d.albedo);
        if ((s = scene_add(&sc->s, &d, er)) != VF_OK) {
            memcpy(tmp, er->msg, sizeof tmp);
            tmp[sizeof tmp - 1] = 0;
            s = err_set(er, s, "%s: line %d: %s", path, it->line, tmp);
            goto fail;
        }
    }
    *out = sc;
    return VF_OK;
fail:
    arena_rewind(a, m);
    return s;
}

/* d's knobs over the preset of d->quality. */
static void opts_of(const vf_render_desc *d, render_opts *o)
{
    render_opts_preset(o, d->quality);
    if (d->ssaa > 0)
        o->ssaa = d->ssaa;
    if (d->sweep_spacing > 0)
        o->sweep_spacing = d->sweep_spacing;
    if (d->flags & VF_RENDER_SWEEP_TOL)
        o->sweep_tol = d->sweep_tol;
    if (d->flags & VF_RENDER_SWEEP_RECAST)
        o->sweep_recast = d->sweep_recast;
    if (d->step > 0)
        o->step = d->step;
    if (d->flags & VF_RENDER_REFINE)
        o->refine = d->refine;
    if (d->interp == VF_INTERP_NEAREST)
        o->interp = RENDER_NEAREST;
    else if (d->interp == VF_INTERP_TRILINEAR)
        o->interp = RENDER_TRILINEAR;
    if (d->flags & VF_RENDER_NO_SKIP)
        o->skip = 0;
    if (d->flags & VF_RENDER_CENTRAL_NORMALS)
        o->normal = RENDER_NORMAL_CENTRAL;
}

vf_status vf_engine_view(vf_engine *e, const vf_render_desc *d, vf_view **out,
                         vf_view_info *info)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!d || !d->scene || !out || d->width < 1 || d->height < 1 ||
        (unsigned)d->quality >= VF_QUALITY_COUNT || (unsigned)d->path > VF_PATH_SWEEP)
        return err_set(&e->err, VF_ERR_INVALID, "render: a scene, a size and a quality");
    if (d->scene->hollow)
        return err_set(&e->err, VF_ERR_INVALID,
                       "render: the scene was built for its own line-sweep view only");
    arena *a = &e->root;
    arena_mark m0 = arena_get_mark(a);
    scene *s = &d->scene->s;
    if (d->flags & VF_RENDER_SUN)
        scene_set_sun(s, d->sun_az, d->sun_el);
    if (d->flags & VF_RENDER_FOG)
        s->fog = d->fog;
    render_opts o;
    opts_of(d, &o);
    vf_view *v = arena_push_zero(a, sizeof *v, 64);
    if (!v)
        return err_set(&e->err, VF_ERR_NOMEM, "render: %s", a->error);
    v->sc = d->scene;
    v->quality = d->quality;
    v->max_w = d->width;
    v->max_h = d->height;
    vf_view_info vi;
    memset(&vi, 0, sizeof vi);
    int surface = 0, sweep = 0, auto_path = 0;
    if (d->path == VF_PATH_AUTO)
        auto_path = surface = sweep =
            (d->quality == VF_QUALITY_FAST || d->quality == VF_QUALITY_BALANCED) && o.ssaa == 1;
    else if (d->path == VF_PATH_SURFACE)
        surface = 1;
    else if (d->path == VF_PATH_SWEEP)
        surface = sweep = 1;
    vf_status st;
    if (surface) {
        /* the terrain surface map (and sweep grid), once, before any frame */
        uint64_t t0 = plat_now_ns();
        arena_mark mk = arena_get_mark(a);
        /* posts a column from the frame's pixels (render_sweep_sub_for) */
        st = render_paths_build(a, e->pool, s, o.threshold, NULL, sweep,
                                render_sweep_sub_for(s, d->width, d->height), &v->hf, &v->sw,
                                &e->err);
        if (st == VF_ERR_UNSUPPORTED && sweep && v->hf && auto_path) {
            arena_rewind(a, mk); /* not terrain tiles only: the volume path */
            v->hf = NULL;
        } else if (st == VF_ERR_UNSUPPORTED && sweep && v->hf) {
            snprintf(vi.note, sizeof vi.note, "%.150s", e->err.msg);
        } else if (st != VF_OK) {
            arena_rewind(a, m0);
            return st;
        }
        vi.map_ms = (double)(plat_now_ns() - t0) / 1e6;
    }
    render_desc rd = {.max_w = d->width, .max_h = d->height, .max_instances = s->count,
                      .workers = (int)pool_width(e->pool), .sweep = v->sw != NULL};
    st = render_ctx_create(a, &rd, &v->rc, &e->err);
    if (st == VF_ERR_NOMEM && auto_path && rd.sweep) {
        /* the sweep's sample buffer does not fit: the volume path needs none */
        rd.sweep = 0;
        v->sw = NULL;
        st = render_ctx_create(a, &rd, &v->rc, &e->err);
    }
    if (st != VF_OK) {
        arena_rewind(a, m0);
        return st;
    }
    v->path = v->sw ? VF_PATH_SWEEP : v->hf ? VF_PATH_SURFACE : VF_PATH_VOLUME;
    vi.path = v->path;
    if (info)
        *info = vi;
    *out = v;
    return VF_OK;
}

vf_status vf_engine_render(vf_engine *e, vf_view *v, const vf_render_desc *d,
                           const vf_framebuffer *fb, vf_render_stats *st)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!v || !d || !fb || !fb->rgb || fb->width < 1 || fb->height < 1 ||
        fb->width > v->max_w || fb->height > v->max_h || fb->stride < (size_t)fb->width * 3 ||
        (unsigned)d->quality >= VF_QUALITY_COUNT || (unsigned)d->path > VF_PATH_SWEEP)
        return err_set(&e->err, VF_ERR_INVALID, "render: frame %dx%d (view %dx%d)",
                       fb ? fb->width : 0, fb ? fb->height : 0, v ? v->max_w : 0,
                       v ? v->max_h : 0);
    const scene *s = &v->sc->s;
    render_opts o;
    opts_of(d, &o);
    vf_path path = d->path == VF_PATH_AUTO ? v->path : d->path;
    if (v->sweep_only &&
        (path != VF_PATH_SWEEP || o.ssaa != 1 || !render_sweep_matches(v->sw, s, o.threshold)))
        return err_set(&e->err, VF_ERR_INVALID,
                       "render: the view keeps no voxels: the line sweep at its threshold, "
                       "without --ssaa, only");
    if (path != VF_PATH_VOLUME)
        o.surface = v->hf;
    if (path == VF_PATH_SWEEP)
        o.sweep = v->sw;
    double eye[3], look[3], up[3] = {0, 0, 1};
    if (d->up)
        memcpy(up, d->up, sizeof up);
    double lo[3], hi[3];
    scene_bounds(s, lo, hi);
    if (d->eye && d->look) {
        memcpy(eye, d->eye, sizeof eye);
        memcpy(look, d->look, sizeof look);
    } else {
        double ex = hi[0] - lo[0], ey = hi[1] - lo[1], ez = hi[2] - lo[2];
        double span = ex > ey ? ex : ey;
        eye[0] = lo[0] + 0.5 * ex;
        eye[1] = lo[1] - 0.02 * ey;
        eye[2] = hi[2] + 0.12 * span;
        look[0] = eye[0];
        look[1] = lo[1] + 0.6 * ey;
        look[2] = lo[2] + 0.3 * ez;
    }
    camera cam;
    vf_status cs = camera_look_at(&cam, eye, look, up,
                                  d->fov_deg > 0 ? d->fov_deg : CAMERA_DEFAULT_FOV_DEG, &e->err);
    if (cs != VF_OK)
        return cs;
    if (!(d->flags & VF_RENDER_FULL_RANGE)) {
        double far_m = 0;
        for (int c = 0; c < 8; c++) {
            double d2 = 0;
            for (int i = 0; i < 3; i++) {
                double q2 = ((c >> i) & 1 ? hi[i] : lo[i]) - eye[i];
                d2 += q2 * q2;
            }
            far_m = fmax(far_m, sqrt(d2));
        }
        vf_err re;
        camera_set_range(&cam, CAMERA_DEFAULT_NEAR, fmax(far_m * 1.01, 1.0), &re);
    }
    render_stats rs;
    vf_status r = render_frame(v->rc, e->pool, s, &cam, &o, fb->rgb, fb->width, fb->height,
                               fb->stride, &rs, &e->err);
    if (r != VF_OK)
        return r;
    if (st) {
        memset(st, 0, sizeof *st);
        st->path = rs.swept ? VF_PATH_SWEEP : (o.surface ? VF_PATH_SURFACE : VF_PATH_VOLUME);
        st->instances = s->count;
        st->visible = rs.visible;
        st->rays = rs.rays;
        st->steps = rs.steps;
        st->misses = rs.misses;
        memcpy(st->eye, eye, sizeof eye);
        memcpy(st->look, look, sizeof look);
    }
    return VF_OK;
}

/* ---- the sweep-only view of a voxelizer (vf_engine_view_voxelizer) ------ */

/* Whether d's view takes the line sweep (vf_engine_view's rule). */
static int takes_sweep(const vf_render_desc *d, const render_opts *o)
{
    if (o->ssaa != 1)
        return 0;
    if (d->path == VF_PATH_SWEEP)
        return 1;
    return d->path == VF_PATH_AUTO &&
           (d->quality == VF_QUALITY_FAST || d->quality == VF_QUALITY_BALANCED);
}

/* The voxels the sweep's face shading reads of tile t (render_shade_local
 * on the terrain's outer faces: the two outermost column rows or columns on
 * each side on the boundary), copied from its full volume v into f, a thin
 * sheet of v's size whose other columns are empty (never read). */
static int face_keep(const volume *v, int s_side, int n_side, int w_side, int e_side, int i, int j)
{
    return (s_side && j < 2) || (n_side && j >= v->ny - 2) || (w_side && i < 2) ||
           (e_side && i >= v->nx - 2);
}

/* face_volume's column tables (col_off, col_lo, col_n) of f. */
static void face_fill(const volume *v, int s_side, int n_side, int w_side, int e_side, volume *f)
{
    size_t stored = 0;
    for (int j = 0; j < v->ny; j++)
        for (int i = 0; i < v->nx; i++) {
            size_t c = (size_t)j * (size_t)v->nx + (size_t)i;
            int keep = face_keep(v, s_side, n_side, w_side, e_side, i, j);
            f->col_off[c] = (uint32_t)stored;
            f->col_lo[c] = 0;
            f->col_n[c] = keep ? (uint16_t)v->nz : 0;
            stored += keep ? (size_t)v->nz : 0;
        }
}

static vf_status face_volume(arena *a, const volume *v, int s_side, int n_side, int w_side,
                             int e_side, int fill, volume *f, vf_err *e)
{
    *f = *v;
    f->sparse = 1;
    size_t nc = (size_t)v->nx * (size_t)v->ny;
    f->col_off = arena_push_array(a, nc, sizeof(uint32_t), 64);
    f->col_lo = f->col_off ? arena_push_array(a, nc, sizeof(uint16_t), 64) : NULL;
    f->col_n = f->col_lo ? arena_push_array(a, nc, sizeof(uint16_t), 64) : NULL;
    if (!f->col_n)
        return err_set(e, VF_ERR_NOMEM, "sweep: face voxels: %s", a->error);
    size_t kept = 0; /* columns kept, row by row (face_fill's count) */
    for (int j = 0; j < v->ny; j++) {
        if ((s_side && j < 2) || (n_side && j >= v->ny - 2)) {
            kept += (size_t)v->nx;
            continue;
        }
        for (int i = 0; i < v->nx && i < 2; i++)
            kept += face_keep(v, s_side, n_side, w_side, e_side, i, j);
        for (int i = v->nx - 2 > 2 ? v->nx - 2 : 2; i < v->nx; i++)
            kept += face_keep(v, s_side, n_side, w_side, e_side, i, j);
    }
    size_t stored = kept * (size_t)v->nz;
    if (stored > UINT32_MAX)
        return err_set(e, VF_ERR_NOMEM, "sweep: face voxels: too many");
    f->vox = arena_push_array(a, stored ? stored : 1, sizeof(uint32_t), 64);
    if (!f->vox)
        return err_set(e, VF_ERR_NOMEM, "sweep: face voxels: %s", a->error);
    f->top = NULL; /* filled in by the caller (the tile's) */
    f->levels = 0;
    if (fill)
        face_fill(v, s_side, n_side, w_side, e_side, f);
    return VF_OK;
}

static void face_copy(const volume *v, volume *f)
{
    for (size_t c = 0; c < (size_t)v->nx * (size_t)v->ny; c++)
        for (int k = 0; k < f->col_n[c]; k++)
            f->vox[f->col_off[c] + (size_t)k] = volume_column_voxel(v, c, k);
}

/* The closed form's face voxels: of each boundary tile only the strips of
 * columns its face voxels come from are voxelized (inline: a job of the
 * posts' pass), copied into the tile's face volume, which becomes the
 * instance's volume. */
typedef struct face_strips {
    const vtm_plan *pl;
    const vtm_tile *tiles;
    volume *face;
    scene *s;
    arena *a;
    vf_status st;
    vf_err err;
} face_strips;

static void face_strips_job(void *ctx)
{
    face_strips *fs = ctx;
    const vtm_plan *pl = fs->pl;
    arena *a = fs->a;
    int count = pl->tiles_x * pl->tiles_y;
    for (int n = 0; fs->st == VF_OK && n < count; n++) {
        volume *fc = &fs->face[n];
        if (!fc->col_n)
            continue;
        const vtm_tile *t = &fs->tiles[n];
        int tx = n % pl->tiles_x, ty = n / pl->tiles_x;
        face_fill(fc, ty == 0, ty == pl->tiles_y - 1, tx == 0, tx == pl->tiles_x - 1, fc);
        int sx2 = t->nx < 2 ? t->nx : 2, sy2 = t->ny < 2 ? t->ny : 2;
        const int strip[4][5] = {{ty == 0, 0, 0, t->nx, sy2},
                                 {ty == pl->tiles_y - 1, 0, t->ny - sy2, t->nx, sy2},
                                 {tx == 0, 0, 0, sx2, t->ny},
                                 {tx == pl->tiles_x - 1, t->nx - sx2, 0, sx2, t->ny}};
        for (int f = 0; fs->st == VF_OK && f < 4; f++) {
            if (!strip[f][0])
                continue;
            arena_mark mk = arena_get_mark(a);
            volume sv;
            fs->st = vtm_voxelize_rect(pl, t, strip[f][1], strip[f][2], strip[f][3],
                                       strip[f][4], a, NULL, &sv, &fs->err);
            for (int j = 0; fs->st == VF_OK && j < strip[f][4]; j++)
                for (int i = 0; i < strip[f][3]; i++) {
                    size_t c = (size_t)(strip[f][2] + j) * (size_t)t->nx + (size_t)(strip[f][1] + i);
                    uint32_t *dst = fc->vox + fc->col_off[c];
                    for (int k = 0; k < fc->col_n[c]; k++)
                        dst[k] = volume_get(&sv, i, j, k);
                }
            arena_rewind(a, mk);
        }
        fs->s->inst[n].vol = fc;
    }
}

vf_status vf_engine_view_voxelizer(vf_engine *e, const vf_voxelizer *vz, const vf_render_desc *d,
                                   vf_scene **scene_out, vf_view **out, vf_view_info *info)
{
    if (!e)
        return VF_ERR_INVALID;
    if (!vz || !d || !scene_out || !out || d->width < 1 || d->height < 1 ||
        (unsigned)d->quality >= VF_QUALITY_COUNT || (unsigned)d->path > VF_PATH_SWEEP)
        return err_set(&e->err, VF_ERR_INVALID, "render: a voxelizer, a size and a quality");
    *scene_out = NULL;
    *out = NULL;
    render_opts o;
    opts_of(d, &o);
    arena *a = &e->root;
    arena_mark m0 = arena_get_mark(a);
    vf_render_desc dd = *d;
    if (!takes_sweep(d, &o)) {
    whole:;
        vf_scene *sc;
        vf_status st = vf_voxelizer_scene(e, vz, &sc);
        if (st != VF_OK)
            return st;
        dd.scene = sc;
        st = vf_engine_view(e, &dd, out, info);
        if (st != VF_OK) {
            arena_rewind(a, m0);
            return st;
        }
        *scene_out = sc;
        return VF_OK;
    }
    uint64_t t0 = plat_now_ns();
    const vtm_plan *pl = &vz->plan;
    int count = pl->tiles_x * pl->tiles_y;
    vf_err *er = &e->err;
    vf_scene *sc = arena_push_zero(a, sizeof *sc, 64);
    vtm_tile *tiles = arena_push_array(a, (size_t)count, sizeof *tiles, 64);
    volume *hdr = arena_push_array(a, (size_t)count, sizeof *hdr, 64);
    if (!sc || !tiles || !hdr) {
        arena_rewind(a, m0);
        return err_set(er, VF_ERR_NOMEM, "voxelize: %s", a->error);
    }
    vf_status st = scene_init(&sc->s, a, count, er);
    size_t maxc = 1;
    for (int n = 0; st == VF_OK && n < count; n++) {
        st = vtm_tile_measure(pl, n % pl->tiles_x, n / pl->tiles_x, a, e->pool, &tiles[n], er);
        size_t c = (size_t)tiles[n].nx * (size_t)tiles[n].ny;
        maxc = c > maxc ? c : maxc;
    }
    /* headers: each tile's placement and size (scene_add reads top[] for the
     * pyramid: zeros until the tile's voxels refresh it) */
    uint16_t *zero_top = st == VF_OK ? arena_push_zero(a, maxc * sizeof(uint16_t), 64) : NULL;
    if (st == VF_OK && !zero_top)
        st = err_set(er, VF_ERR_NOMEM, "voxelize: %s", a->error);
    for (int n = 0; st == VF_OK && n < count; n++) {
        const vtm_tile *t = &tiles[n];
        volume *h = &hdr[n];
        memset(h, 0, sizeof *h);
        h->nx = t->nx;
        h->ny = t->ny;
        h->nz = t->nz;
        memcpy(h->origin, t->origin, sizeof h->origin);
        h->spacing[0] = (float)pl->sx;
        h->spacing[1] = (float)pl->sy;
        h->spacing[2] = (float)pl->dz;
        h->sparse = t->sparse;
        h->top = zero_top;
        scene_inst_desc sd = {.kind = SCENE_TERRAIN, .vol = h, .surface_accel = -1};
        st = scene_add(&sc->s, &sd, er);
    }
    if (st == VF_OK) {
        if (d->flags & VF_RENDER_SUN)
            scene_set_sun(&sc->s, d->sun_az, d->sun_el);
        if (d->flags & VF_RENDER_FOG)
            sc->s.fog = d->fog;
    }
    render_sweep_stream b;
    if (st == VF_OK) {
        st = render_sweep_stream_begin(a, &sc->s, o.threshold,
                                       render_sweep_sub_for(&sc->s, d->width, d->height), &b, er);
        if (st == VF_ERR_UNSUPPORTED) { /* not expected of vtm's tiles: the whole scene */
            arena_rewind(a, m0);
            goto whole;
        }
    }
    /* closed form (the default; dense tiles): the posts straight from the
     * heights (posts_closed.h), and of each boundary tile only the strips
     * of columns its face voxels come from are voxelized */
    int closed = !(d->flags & VF_RENDER_POSTS_VOXEL) && !pl->p.thin;
    /* face voxels of the tiles on the outer boundary */
    volume *face = st == VF_OK ? arena_push_zero(a, (size_t)count * sizeof *face, 64) : NULL;
    if (st == VF_OK && !face)
        st = err_set(er, VF_ERR_NOMEM, "voxelize: %s", a->error);
    for (int n = 0; st == VF_OK && n < count; n++) {
        int tx = n % pl->tiles_x, ty = n / pl->tiles_x;
        if (tx > 0 && ty > 0 && tx < pl->tiles_x - 1 && ty < pl->tiles_y - 1)
            continue;
        /* (the closed form fills the column tables in its face job) */
        st = face_volume(a, &hdr[n], ty == 0, ty == pl->tiles_y - 1, tx == 0,
                         tx == pl->tiles_x - 1, !closed, &face[n], er);
        face[n].top = zero_top;
    }
    if (closed && st == VF_OK) {
        /* the face strips are one job of the posts' pass (the pass's other
         * jobs push nothing: the arena's top is the strips' alone) */
        arena_mark mk = arena_get_mark(a);
        int *z0 = arena_push_array(a, (size_t)count, sizeof(int), 64);
        if (!z0)
            st = err_set(er, VF_ERR_NOMEM, "voxelize: %s", a->error);
        for (int n = 0; z0 && n < count; n++)
            z0[n] = tiles[n].z0;
        face_strips fs = {pl, tiles, face, &sc->s, a, VF_OK, {0}};
        err_clear(&fs.err);
        if (st == VF_OK)
            st = posts_closed_fill_with(&b, pl, z0, POSTS_CLOSED_ROUGH, e->pool, face_strips_job,
                                        &fs, er);
        if (st == VF_OK && fs.st != VF_OK)
            st = err_set(er, fs.st, "%s", fs.err.msg);
        arena_rewind(a, mk);
    }
    /* one tile at a time: voxels, pyramid, the grid's posts and bottom
     * faces of its columns, its face voxels; then the voxels go */
    for (int n = 0; !closed && st == VF_OK && n < count; n++) {
        arena_mark mk = arena_get_mark(a);
        scene_inst *in = &sc->s.inst[n];
        volume *v = arena_push_zero(a, sizeof *v, 64);
        if (!v) {
            st = err_set(er, VF_ERR_NOMEM, "voxelize: %s", a->error);
            break;
        }
        st = vtm_voxelize_tile(pl, &tiles[n], a, e->pool, v, er);
        if (st == VF_OK) {
            in->vol = v;
            st = scene_refresh(&sc->s, n, er);
        }
        if (st == VF_OK)
            st = render_sweep_stream_inst(&b, n, e->pool, er);
        if (st == VF_OK && face[n].col_n)
            face_copy(v, &face[n]);
        in->vol = face[n].col_n ? &face[n] : &hdr[n];
        arena_rewind(a, mk);
    }
    render_sweep *sw = NULL;
    if (st == VF_OK)
        st = render_sweep_stream_end(&b, e->pool, &sw, er);
    vf_view *v = st == VF_OK ? arena_push_zero(a, sizeof *v, 64) : NULL;
    if (st == VF_OK && !v)
        st = err_set(er, VF_ERR_NOMEM, "render: %s", a->error);
    if (st == VF_OK) {
        sc->hollow = 1;
        v->sc = sc;
        v->sw = sw;
        v->sweep_only = 1;
        v->path = VF_PATH_SWEEP;
        v->quality = d->quality;
        v->max_w = d->width;
        v->max_h = d->height;
        render_desc rd = {.max_w = d->width, .max_h = d->height, .max_instances = count,
                          .workers = (int)pool_width(e->pool), .sweep = 1};
        st = render_ctx_create(a, &rd, &v->rc, er);
    }
    if (st != VF_OK) {
        arena_rewind(a, m0);
        return st;
    }
    if (info) {
        memset(info, 0, sizeof *info);
        info->path = VF_PATH_SWEEP;
        info->map_ms = (double)(plat_now_ns() - t0) / 1e6;
    }
    *scene_out = sc;
    *out = v;
    return VF_OK;
}
