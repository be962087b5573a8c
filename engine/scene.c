/* scene — instances, their placement, their empty-space pyramids, and the
 * scene file parser.
 *
 * Invariants: 0 <= count <= cap; every instance's to_local is the inverse of
 * its to_world; lo/hi bound the instance's volume box in world metres; its
 * accel bounds (conservatively) every height at which the renderer's
 * sampling of that volume can see density > 0.
 *
 * The parser reads a bounded buffer (no NUL needed), never reads past it,
 * and reports the first error with its line number. */
#include "scene.h"

#include "fmt_slc.h"
#include "maxpyr.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const double PI = 3.14159265358979323846;

static const char *const kind_names[] = {"terrain", "object", "media"};

const char *scene_kind_name(scene_kind k)
{
    return (unsigned)k < 3 ? kind_names[k] : "?";
}

vf_status scene_init(scene *s, arena *a, int cap, vf_err *e)
{
    memset(s, 0, sizeof *s);
    if (cap < 1)
        return err_set(e, VF_ERR_INVALID, "scene: capacity %d (want >= 1)", cap);
    s->inst = arena_push_array(a, (size_t)cap, sizeof *s->inst, 64);
    if (!s->inst)
        return err_set(e, VF_ERR_NOMEM, "scene: %d instances: %s", cap, a->error);
    s->a = a;
    s->cap = cap;
    scene_set_sun(s, SCENE_DEFAULT_SUN_AZ, SCENE_DEFAULT_SUN_EL);
    return VF_OK;
}

void scene_set_sun(scene *s, double az_deg, double el_deg)
{
    s->sun_az = az_deg;
    s->sun_el = el_deg;
    double az = az_deg * PI / 180.0, el = el_deg * PI / 180.0;
    s->sun_dir[0] = sin(az) * cos(el);
    s->sun_dir[1] = cos(az) * cos(el);
    s->sun_dir[2] = sin(el);
}

/* Fills the dual-grid pyramid from the volume's top[] (edge columns
 * replicated: conservative for both edge modes the renderer uses). */
/* 1 + the highest k of column (i, j) with density >= 128 (0 if none),
 * searched from top[] down (the fuzz above a splatted surface is thin). */
static uint16_t surface_top(const volume *v, int i, int j)
{
    size_t c = (size_t)j * (size_t)v->nx + (size_t)i;
    if (!v->sparse) {
        const uint32_t *col = v->vox + c * (size_t)v->nz;
        for (int k = (int)v->top[c] - 1; k >= 0; k--)
            if (vox_density(col[k]) >= 128)
                return (uint16_t)(k + 1);
        return 0;
    }
    for (int k = (int)v->top[c] - 1; k >= 0; k--)
        if (vox_density(volume_get(v, i, j, k)) >= 128)
            return (uint16_t)(k + 1);
    return 0;
}

/* accel.s from the volume: level 0 is the max of the 2x2 columns each dual
 * cell touches (edge columns replicated, as for m[]), computed row by row
 * with the column to the left carried along; levels above take 2x2 maxima. */
static void surface_fill(scene_accel *ac, const volume *v)
{
    int nx = v->nx, ny = v->ny;
    uint16_t *s0 = ac->s[0];
    for (int y = 0; y <= ny; y++) {
        int j0 = y - 1 < 0 ? 0 : y - 1, j1 = y > ny - 1 ? ny - 1 : y;
        uint16_t prev = 0;
        for (int x = 0; x <= nx; x++) {
            int i1 = x > nx - 1 ? nx - 1 : x;
            uint16_t a = surface_top(v, i1, j0), b = surface_top(v, i1, j1);
            uint16_t cur = a > b ? a : b;
            if (x == 0)
                prev = cur;
            s0[(size_t)y * (nx + 1) + x] = cur > prev ? cur : prev;
            prev = cur;
        }
    }
    maxpyr_build_u16(ac->s, ac->w, ac->h, ac->levels);
}

static void accel_fill(scene_accel *ac, const volume *v)
{
    int nx = v->nx, ny = v->ny;
    if (ac->s[0])
        surface_fill(ac, v);
    maxpyr_corners_u16(v->top, nx, ny, ac->m[0]);
    maxpyr_build_u16(ac->m, ac->w, ac->h, ac->levels);
}

static vf_status accel_alloc(arena *a, scene_accel *ac, int nx, int ny, int surface, vf_err *e)
{
    int w = nx + 1, h = ny + 1;
    ac->levels = maxpyr_shape(w, h, SCENE_ACCEL_LEVELS, ac->w, ac->h);
    if (ac->w[ac->levels - 1] != 1 || ac->h[ac->levels - 1] != 1)
        return err_set(e, VF_ERR_RANGE, "scene: volume %dx%d too wide for the pyramid", nx, ny);
    if (!maxpyr_alloc_u16(a, w, h, SCENE_ACCEL_LEVELS, 0, 0, ac->w, ac->h, ac->m))
        return err_set(e, VF_ERR_NOMEM, "scene: pyramid: %s", a->error);
    if (surface && !maxpyr_alloc_u16(a, w, h, SCENE_ACCEL_LEVELS, 0, 0, ac->w, ac->h, ac->s))
        return err_set(e, VF_ERR_NOMEM, "scene: surface pyramid: %s", a->error);
    return VF_OK;
}

void scene_inst_box(scene_inst *in)
{
    const volume *v = in->vol;
    for (int i = 0; i < 3; i++) {
        in->lo[i] = INFINITY;
        in->hi[i] = -INFINITY;
    }
    for (int c = 0; c < 8; c++) {
        double p[3] = {(c & 1) ? v->nx : 0, (c & 2) ? v->ny : 0, (c & 4) ? v->nz : 0};
        for (int i = 0; i < 3; i++) {
            double w = in->translate[i] + in->to_world[i * 3] * p[0] +
                       in->to_world[i * 3 + 1] * p[1] + in->to_world[i * 3 + 2] * p[2];
            in->lo[i] = fmin(in->lo[i], w);
            in->hi[i] = fmax(in->hi[i], w);
        }
    }
}

void scene_inst_place(scene_inst *in, const double translate[3], const double rotate[3],
                      const double sc[3], const float albedo[3], float sigma)
{
    memcpy(in->translate, translate, sizeof in->translate);
    scene_frame(rotate, sc, in->to_world, in->to_local);
    scene_inst_box(in);
    int alb0 = albedo[0] == 0 && albedo[1] == 0 && albedo[2] == 0;
    for (int i = 0; i < 3; i++)
        in->albedo[i] = alb0 ? 1.0f : albedo[i];
    in->sigma = sigma == 0 ? SCENE_DEFAULT_SIGMA : sigma;
}

static void mat_mul(const double a[9], const double b[9], double out[9])
{
    double r[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            r[i * 3 + j] = a[i * 3] * b[j] + a[i * 3 + 1] * b[3 + j] + a[i * 3 + 2] * b[6 + j];
    memcpy(out, r, sizeof r);
}

void scene_frame(const double rotate_deg[3], const double sc[3], double to_world[9],
                 double to_local[9])
{
    double rx = rotate_deg[0] * PI / 180.0, ry = rotate_deg[1] * PI / 180.0,
           rz = rotate_deg[2] * PI / 180.0;
    double Rx[9] = {1, 0, 0, 0, cos(rx), -sin(rx), 0, sin(rx), cos(rx)};
    double Ry[9] = {cos(ry), 0, sin(ry), 0, 1, 0, -sin(ry), 0, cos(ry)};
    double Rz[9] = {cos(rz), -sin(rz), 0, sin(rz), cos(rz), 0, 0, 0, 1};
    double R[9];
    mat_mul(Ry, Rx, R);
    mat_mul(Rz, R, R);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            to_world[i * 3 + j] = R[i * 3 + j] * sc[j];
            to_local[j * 3 + i] = R[i * 3 + j] / sc[j]; /* (R S)^-1 = S^-1 R^T */
        }
}

static int finite_pos3(const double v[3])
{
    return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]) && v[0] > 0 && v[1] > 0 && v[2] > 0;
}

vf_status scene_add(scene *s, const scene_inst_desc *d, vf_err *e)
{
    if (!d || !d->vol || !d->vol->top || d->vol->nx < 1 || d->vol->ny < 1 || d->vol->nz < 1)
        return err_set(e, VF_ERR_INVALID, "scene: instance without a built volume");
    if (s->count >= s->cap)
        return err_set(e, VF_ERR_NOMEM, "scene: all %d instance slots are used", s->cap);
    if ((unsigned)d->kind > SCENE_MEDIA)
        return err_set(e, VF_ERR_INVALID, "scene: bad instance kind %d", (int)d->kind);
    const volume *v = d->vol;
    double sc[3];
    for (int i = 0; i < 3; i++)
        sc[i] = (d->scale[i] == 0 ? 1.0 : d->scale[i]) * (double)v->spacing[i];
    const double *tr = d->translate ? d->translate : v->origin;
    if (!finite_pos3(sc) || !isfinite(tr[0]) || !isfinite(tr[1]) || !isfinite(tr[2]) ||
        !isfinite(d->rotate[0]) || !isfinite(d->rotate[1]) || !isfinite(d->rotate[2]) ||
        !isfinite(d->sigma) || d->sigma < 0)
        return err_set(e, VF_ERR_INVALID,
                       "scene: instance '%s': scale, spacing, translate, rotate and sigma must "
                       "be finite (scale and spacing > 0, sigma >= 0)",
                       d->name ? d->name : "");
    scene_inst *in = &s->inst[s->count];
    memset(in, 0, sizeof *in);
    arena_mark mark = arena_get_mark(s->a);
    int surf = d->surface_accel > 0 || (d->surface_accel == 0 && !v->sparse);
    vf_status st = accel_alloc(s->a, &in->accel, v->nx, v->ny, surf, e);
    if (st != VF_OK) {
        arena_rewind(s->a, mark);
        return st;
    }
    if (d->name)
        snprintf(in->name, sizeof in->name, "%s", d->name);
    in->kind = d->kind;
    in->vol = v;
    scene_inst_place(in, tr, d->rotate, sc, d->albedo, d->sigma);
    accel_fill(&in->accel, v);
    s->count++;
    return VF_OK;
}

vf_status scene_refresh(scene *s, int idx, vf_err *e)
{
    if (idx < 0 || idx >= s->count)
        return err_set(e, VF_ERR_NOT_FOUND, "scene: no instance %d", idx);
    scene_inst *in = &s->inst[idx];
    if (in->accel.w[0] != in->vol->nx + 1 || in->accel.h[0] != in->vol->ny + 1)
        return err_set(e, VF_ERR_INVALID, "scene: instance %d changed size", idx);
    accel_fill(&in->accel, in->vol);
    return VF_OK;
}

int scene_bounds(const scene *s, double lo[3], double hi[3])
{
    if (s->count == 0)
        return 0;
    for (int i = 0; i < 3; i++) {
        lo[i] = s->inst[0].lo[i];
        hi[i] = s->inst[0].hi[i];
    }
    for (int k = 1; k < s->count; k++)
        for (int i = 0; i < 3; i++) {
            lo[i] = fmin(lo[i], s->inst[k].lo[i]);
            hi[i] = fmax(hi[i], s->inst[k].hi[i]);
        }
    return 1;
}

void scene_to_local(const scene_inst *in, const double world[3], double out[3])
{
    double r[3] = {world[0] - in->translate[0], world[1] - in->translate[1],
                   world[2] - in->translate[2]};
    for (int i = 0; i < 3; i++)
        out[i] = in->to_local[i * 3] * r[0] + in->to_local[i * 3 + 1] * r[1] +
                 in->to_local[i * 3 + 2] * r[2];
}

vf_status scene_volume_from_slc(arena *a, const struct vol8 *slc, const struct vol8 *tex,
                                volume *out, vf_err *e)
{
    if (!slc || slc->channels != 1)
        return err_set(e, VF_ERR_INVALID, "scene: density volume must have 1 channel");
    if (tex && (tex->channels != 3 || tex->nx != slc->nx || tex->ny != slc->ny ||
                tex->nz != slc->nz))
        return err_set(e, VF_ERR_INVALID,
                       "scene: colour volume %dx%dx%d (%d channels) does not match density "
                       "volume %dx%dx%d",
                       tex->nx, tex->ny, tex->nz, tex->channels, slc->nx, slc->ny, slc->nz);
    vf_status s = volume_create_dense_uninit(a, slc->nx, slc->ny, slc->nz, out, e);
    if (s != VF_OK)
        return s;
    int nx = slc->nx, ny = slc->ny, nz = slc->nz;
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
            uint32_t *col = out->vox + ((size_t)j * nx + i) * nz;
            for (int k = 0; k < nz; k++) {
                size_t at = ((size_t)k * ny + j) * nx + i;
                unsigned r = 200, g = 200, b = 200;
                if (tex) {
                    r = tex->data[at * 3];
                    g = tex->data[at * 3 + 1];
                    b = tex->data[at * 3 + 2];
                }
                col[k] = vox_pack(r, g, b, slc->data[at]);
            }
        }
    for (int i = 0; i < 3; i++) {
        out->spacing[i] = slc->spacing[i] > 0 ? slc->spacing[i] : 1.0f;
        out->origin[i] = 0;
    }
    volume_build_accel(out);
    return VF_OK;
}

/* ---- parser ------------------------------------------------------------ */

typedef struct tok {
    const char *p;
    size_t n;
} tok;

static int tok_is(tok t, const char *s)
{
    return t.n == strlen(s) && memcmp(t.p, s, t.n) == 0;
}

/* Splits one line (comment already cut) into up to max tokens. */
static int split(const char *p, size_t n, tok *out, int max)
{
    int k = 0;
    size_t i = 0;
    while (i < n) {
        while (i < n && (p[i] == ' ' || p[i] == '\t' || p[i] == '\r'))
            i++;
        if (i >= n)
            break;
        size_t st = i;
        while (i < n && p[i] != ' ' && p[i] != '\t' && p[i] != '\r')
            i++;
        if (k == max)
            return -1;
        out[k].p = p + st;
        out[k].n = i - st;
        k++;
    }
    return k;
}

/* Parses count comma-separated finite numbers filling the whole token. */
static int parse_nums(tok t, double *out, int count)
{
    char buf[256];
    if (t.n == 0 || t.n >= sizeof buf)
        return -1;
    memcpy(buf, t.p, t.n);
    buf[t.n] = 0;
    const char *p = buf;
    for (int i = 0; i < count; i++) {
        char *end;
        errno = 0;
        out[i] = strtod(p, &end);
        if (errno || end == p || !isfinite(out[i]))
            return -1;
        if (i < count - 1) {
            if (*end != ',')
                return -1;
            p = end + 1;
        } else if (*end) {
            return -1;
        }
    }
    return 0;
}

static const char *dup_tok(arena *a, tok t)
{
    char *s = arena_push(a, t.n + 1, 1);
    if (s) {
        memcpy(s, t.p, t.n);
        s[t.n] = 0;
    }
    return s;
}

#define MAX_TOKS 16

static vf_status parse_instance(arena *a, tok *tk, int nt, int line, scene_item *it, vf_err *e)
{
    memset(it, 0, sizeof *it);
    it->line = line;
    it->kind = (scene_kind)-1;
    it->scale[0] = it->scale[1] = it->scale[2] = 1.0;
    it->albedo[0] = it->albedo[1] = it->albedo[2] = 1.0f;
    it->sigma = SCENE_DEFAULT_SIGMA;
    if (nt < 2 || memchr(tk[1].p, '=', tk[1].n))
        return err_set(e, VF_ERR_FORMAT, "line %d: instance needs a NAME", line);
    if (tk[1].n >= SCENE_NAME_MAX)
        return err_set(e, VF_ERR_FORMAT, "line %d: instance name longer than %d bytes", line,
                       SCENE_NAME_MAX - 1);
    memcpy(it->name, tk[1].p, tk[1].n);
    unsigned seen = 0;
    for (int i = 2; i < nt; i++) {
        const char *eq = memchr(tk[i].p, '=', tk[i].n);
        if (!eq)
            return err_set(e, VF_ERR_FORMAT, "line %d: expected KEY=VALUE, got '%.*s'", line,
                           (int)tk[i].n, tk[i].p);
        tok key = {tk[i].p, (size_t)(eq - tk[i].p)};
        tok val = {eq + 1, tk[i].n - key.n - 1};
        static const char *const keys[] = {"kind",  "slc",    "tex",   "translate",
                                           "rotate", "scale", "albedo", "sigma"};
        int k = -1;
        for (int j = 0; j < 8; j++)
            if (tok_is(key, keys[j]))
                k = j;
        if (k < 0)
            return err_set(e, VF_ERR_FORMAT, "line %d: unknown key '%.*s'", line, (int)key.n,
                           key.p);
        if (seen & (1u << k))
            return err_set(e, VF_ERR_FORMAT, "line %d: key '%s' given twice", line, keys[k]);
        seen |= 1u << k;
        double v[3];
        switch (k) {
        case 0:
            for (int j = 0; j < 3; j++)
                if (tok_is(val, kind_names[j]))
                    it->kind = (scene_kind)j;
            if ((int)it->kind < 0)
                return err_set(e, VF_ERR_FORMAT,
                               "line %d: kind '%.*s' (want terrain, object or media)", line,
                               (int)val.n, val.p);
            break;
        case 1:
        case 2:
            if (val.n == 0)
                return err_set(e, VF_ERR_FORMAT, "line %d: empty %s path", line, keys[k]);
            {
                const char *pth = dup_tok(a, val);
                if (!pth)
                    return err_set(e, VF_ERR_NOMEM, "line %d: %s", line, a->error);
                if (k == 1)
                    it->slc = pth;
                else
                    it->tex = pth;
            }
            break;
        case 3:
        case 4:
        case 5:
        case 6:
            if (parse_nums(val, v, 3) != 0)
                return err_set(e, VF_ERR_FORMAT, "line %d: %s wants three numbers X,Y,Z", line,
                               keys[k]);
            if (k == 3) {
                memcpy(it->translate, v, sizeof v);
                it->has_translate = 1;
            } else if (k == 4) {
                memcpy(it->rotate, v, sizeof v);
            } else if (k == 5) {
                if (!(v[0] > 0 && v[1] > 0 && v[2] > 0))
                    return err_set(e, VF_ERR_FORMAT, "line %d: scale must be positive", line);
                memcpy(it->scale, v, sizeof v);
            } else {
                for (int j = 0; j < 3; j++) {
                    if (v[j] < 0 || v[j] > 1)
                        return err_set(e, VF_ERR_FORMAT, "line %d: albedo must be in 0..1",
                                       line);
                    it->albedo[j] = (float)v[j];
                }
            }
            break;
        default:
            if (parse_nums(val, v, 1) != 0 || v[0] < 0)
                return err_set(e, VF_ERR_FORMAT, "line %d: sigma wants a number >= 0", line);
            it->sigma = (float)v[0];
            break;
        }
    }
    if ((int)it->kind < 0)
        return err_set(e, VF_ERR_FORMAT, "line %d: instance '%s' has no kind=", line, it->name);
    if (!it->slc)
        return err_set(e, VF_ERR_FORMAT, "line %d: instance '%s' has no slc=", line, it->name);
    return VF_OK;
}

vf_status scene_parse(const char *text, size_t len, arena *a, scene_file *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    out->sun_az = SCENE_DEFAULT_SUN_AZ;
    out->sun_el = SCENE_DEFAULT_SUN_EL;
    /* Count candidate lines for the item table (an upper bound). */
    size_t lines = 1;
    for (size_t i = 0; i < len; i++) {
        if (text[i] == 0)
            return err_set(e, VF_ERR_FORMAT, "NUL byte at offset %zu (not a text file)", i);
        lines += text[i] == '\n';
    }
    if (lines > (size_t)1 << 24)
        return err_set(e, VF_ERR_FORMAT, "too many lines (%zu)", lines);
    int header = 0, line = 0;
    size_t pos = 0;
    scene_item *items = NULL;
    while (pos < len) {
        size_t n, st = text_line(text, len, &pos, &n);
        line++;
        const char *hash = memchr(text + st, '#', n);
        if (hash)
            n = (size_t)(hash - (text + st));
        tok tk[MAX_TOKS];
        int nt = split(text + st, n, tk, MAX_TOKS);
        if (nt < 0)
            return err_set(e, VF_ERR_FORMAT, "line %d: too many fields", line);
        if (nt == 0)
            continue;
        if (!header) {
            if (nt != 2 || !tok_is(tk[0], "vfly-scene"))
                return err_set(e, VF_ERR_FORMAT, "line %d: not a scene file (want 'vfly-scene 1')",
                               line);
            if (!tok_is(tk[1], "1"))
                return err_set(e, VF_ERR_UNSUPPORTED, "line %d: scene file version '%.*s' (want 1)",
                               line, (int)tk[1].n, tk[1].p);
            header = 1;
            continue;
        }
        if (tok_is(tk[0], "instance")) {
            if (!items) {
                items = arena_push_array(a, lines, sizeof *items, 16);
                if (!items)
                    return err_set(e, VF_ERR_NOMEM, "line %d: %s", line, a->error);
                out->items = items;
            }
            scene_item *it = &items[out->count];
            vf_status s = parse_instance(a, tk, nt, line, it, e);
            if (s != VF_OK)
                return s;
            for (int i = 0; i < out->count; i++)
                if (strcmp(items[i].name, it->name) == 0)
                    return err_set(e, VF_ERR_FORMAT, "line %d: instance name '%s' used twice",
                                   line, it->name);
            out->count++;
        } else if (tok_is(tk[0], "sun")) {
            double az, el;
            if (nt != 3 || parse_nums(tk[1], &az, 1) || parse_nums(tk[2], &el, 1) || el < -90 ||
                el > 90)
                return err_set(e, VF_ERR_FORMAT,
                               "line %d: sun wants AZIMUTH_DEG ELEVATION_DEG (elevation -90..90)",
                               line);
            out->has_sun = 1;
            out->sun_az = az;
            out->sun_el = el;
        } else if (tok_is(tk[0], "heightfog")) {
            double v[3] = {0, 1, 0}, c[3] = {0, 0, 0};
            int bad = nt < 3 || nt > 5;
            for (int i = 0; !bad && i + 1 < nt && i < 3; i++)
                bad = parse_nums(tk[i + 1], &v[i], 1);
            if (!bad && nt == 5)
                bad = parse_nums(tk[4], c, 3) || c[0] < 0 || c[0] > 1 || c[1] < 0 || c[1] > 1 ||
                      c[2] < 0 || c[2] > 1;
            if (bad || v[0] < 0 || !(v[1] > 0))
                return err_set(e, VF_ERR_FORMAT,
                               "line %d: heightfog wants DENSITY_PER_METRE (>= 0) SCALE_M (> 0) "
                               "[BASE_M [R,G,B in 0..1]]",
                               line);
            out->hfog.density = v[0];
            out->hfog.scale = v[1];
            out->hfog.base = v[2];
            for (int i = 0; i < 3; i++)
                out->hfog.rgb[i] = (float)c[i];
        } else if (tok_is(tk[0], "flight")) {
            /* the terrain `vfly fly` streams for this scene (render ignores it) */
            if (nt < 2 || nt > 3)
                return err_set(e, VF_ERR_FORMAT,
                               "line %d: flight wants TERRAIN [COLOR] (a DEM or a .vfp pack)",
                               line);
            out->flight = dup_tok(a, tk[1]);
            out->flight_color = nt == 3 ? dup_tok(a, tk[2]) : NULL;
            if (!out->flight || (nt == 3 && !out->flight_color))
                return err_set(e, VF_ERR_NOMEM, "line %d: %s", line, a->error);
        } else if (tok_is(tk[0], "fog")) {
            double f;
            if (nt != 2 || parse_nums(tk[1], &f, 1) || f < 0)
                return err_set(e, VF_ERR_FORMAT, "line %d: fog wants DENSITY_PER_METRE >= 0",
                               line);
            out->fog = f;
        } else {
            return err_set(e, VF_ERR_FORMAT, "line %d: unknown item '%.*s'", line, (int)tk[0].n,
                           tk[0].p);
        }
    }
    if (!header)
        return err_set(e, VF_ERR_FORMAT, "empty scene file (want 'vfly-scene 1')");
    return VF_OK;
}
