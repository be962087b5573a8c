/* scene_parse — the plain-text scene file (docs/formats.md, "Scene file")
 * into a scene_file: instances, sun, fog, height fog, the flight line.
 *
 * The parser reads a bounded buffer (no NUL needed), never reads past it,
 * and reports the first error with its line number. Paths are kept as
 * written (NUL-terminated copies in the arena); the tools resolve and load
 * them. */
#include "scene_parse.h"

#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

static const char *const kind_names[] = {"terrain", "object", "media"};

const char *scene_kind_name(scene_kind k)
{
    return (unsigned)k < 3 ? kind_names[k] : "?";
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
