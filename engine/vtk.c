/* vtk — VTK legacy UNSTRUCTURED_GRID reader (ASCII and big-endian binary).
 *
 * The file is a sequence of keyword lines, each followed by its data: ASCII
 * numbers separated by white space, or raw big-endian values starting right
 * after the newline that ends the keyword line. A cursor (vr) walks the
 * buffer; every read is bounds-checked against the end, and every count is
 * checked against the bytes left before anything is allocated, so a header
 * that promises more than the file holds is refused, not trusted.
 *
 * Invariant after a successful vtk_read: offsets[0] == 0, offsets are
 * non-decreasing, offsets[ncells] is the connectivity length, every conn[]
 * entry is < npoints, each cell has exactly vtk_cell_npts(type) distinct
 * vertices, coordinates and scalars are finite. Memory: all arrays come from
 * the caller's arena; nothing else is allocated. */
#include "vtk.h"

#include "util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef enum vtype {
    VT_BAD = 0,
    VT_U8,
    VT_S8,
    VT_U16,
    VT_S16,
    VT_U32,
    VT_S32,
    VT_U64,
    VT_S64,
    VT_F32,
    VT_F64
} vtype;

static const int vtype_size[] = {0, 1, 1, 2, 2, 4, 4, 8, 8, 4, 8};

typedef struct vr {
    const uint8_t *p, *end;
    int binary;
    vf_err *e;
} vr;

static int lower(int c) { return c >= 'A' && c <= 'Z' ? c + 32 : c; }

static int word_eq(const char *a, const char *b)
{
    for (; *a && *b; a++, b++)
        if (lower((unsigned char)*a) != lower((unsigned char)*b))
            return 0;
    return *a == *b;
}

/* Next white-space separated word into w (truncated to cap-1); 0 at end. */
static int vr_word(vr *r, char *w, size_t cap)
{
    while (r->p < r->end && is_space(*r->p))
        r->p++;
    if (r->p >= r->end)
        return 0;
    size_t n = 0;
    while (r->p < r->end && !is_space(*r->p)) {
        if (n + 1 < cap)
            w[n++] = (char)*r->p;
        r->p++;
    }
    w[n] = '\0';
    return 1;
}

/* Skips the rest of the current line, newline included. */
static void vr_eol(vr *r)
{
    while (r->p < r->end && *r->p != '\n')
        r->p++;
    if (r->p < r->end)
        r->p++;
}

/* Words left on the current line (up to max), then moves past the newline.
 * Returns how many were stored. */
static int vr_line_words(vr *r, char w[][64], int max)
{
    int n = 0;
    for (;;) {
        while (r->p < r->end && *r->p != '\n' && is_space(*r->p))
            r->p++;
        if (r->p >= r->end || *r->p == '\n')
            break;
        size_t k = 0;
        char tmp[64];
        while (r->p < r->end && !is_space(*r->p)) {
            if (k + 1 < sizeof tmp)
                tmp[k++] = (char)*r->p;
            r->p++;
        }
        tmp[k] = '\0';
        if (n < max)
            memcpy(w[n], tmp, k + 1);
        n++;
    }
    vr_eol(r);
    return n < max ? n : max;
}

static vtype vtype_parse(const char *s)
{
    static const struct {
        const char *name;
        vtype t;
    } names[] = {
        {"unsigned_char", VT_U8}, {"char", VT_S8},          {"unsigned_short", VT_U16},
        {"short", VT_S16},        {"unsigned_int", VT_U32}, {"int", VT_S32},
        {"unsigned_long", VT_U64}, {"long", VT_S64},        {"vtktypeuint64", VT_U64},
        {"vtktypeint64", VT_S64}, {"vtktypeuint32", VT_U32}, {"vtktypeint32", VT_S32},
        {"float", VT_F32},        {"double", VT_F64},
    };
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++)
        if (word_eq(s, names[i].name))
            return names[i].t;
    return VT_BAD;
}

static uint64_t be_load(const uint8_t *p, int n)
{
    uint64_t v = 0;
    for (int i = 0; i < n; i++)
        v = (v << 8) | p[i];
    return v;
}

/* Checks that count values of type t can still be in the buffer. */
static vf_status vr_room(vr *r, vtype t, uint64_t count, const char *what)
{
    size_t left = (size_t)(r->end - r->p);
    if (r->binary) {
        if (count > left / (size_t)vtype_size[t])
            return err_set(r->e, VF_ERR_FORMAT,
                           "%s: %llu values need %llu bytes, only %zu left in the file", what,
                           (unsigned long long)count,
                           (unsigned long long)count * (unsigned long long)vtype_size[t], left);
    } else if (count > 0 && count - 1 > left / 2) {
        return err_set(r->e, VF_ERR_FORMAT,
                       "%s: %llu values cannot fit in the %zu bytes left in the file", what,
                       (unsigned long long)count, left);
    }
    return VF_OK;
}

/* Next value of type t as a double. */
static vf_status vr_num(vr *r, vtype t, double *out, const char *what)
{
    if (r->binary) {
        int n = vtype_size[t];
        if ((size_t)(r->end - r->p) < (size_t)n)
            return err_set(r->e, VF_ERR_FORMAT, "%s: file ends inside the data", what);
        uint64_t v = be_load(r->p, n);
        r->p += n;
        switch (t) {
        case VT_U8: *out = (double)(uint8_t)v; break;
        case VT_S8: *out = (double)(int8_t)(uint8_t)v; break;
        case VT_U16: *out = (double)(uint16_t)v; break;
        case VT_S16: *out = (double)(int16_t)(uint16_t)v; break;
        case VT_U32: *out = (double)(uint32_t)v; break;
        case VT_S32: *out = (double)(int32_t)(uint32_t)v; break;
        case VT_U64: *out = (double)v; break;
        case VT_S64: *out = (double)(int64_t)v; break;
        case VT_F32: {
            uint32_t b = (uint32_t)v;
            float f;
            memcpy(&f, &b, 4);
            *out = f;
            break;
        }
        case VT_F64: memcpy(out, &v, 8); break;
        default: return err_set(r->e, VF_ERR_FORMAT, "%s: bad type", what);
        }
        return VF_OK;
    }
    char w[80];
    if (!vr_word(r, w, sizeof w))
        return err_set(r->e, VF_ERR_FORMAT, "%s: file ends inside the data", what);
    char *end;
    double v = strtod(w, &end);
    if (end == w || *end)
        return err_set(r->e, VF_ERR_FORMAT, "%s: '%.40s' is not a number", what, w);
    if (t != VT_F32 && t != VT_F64 && v != floor(v))
        return err_set(r->e, VF_ERR_FORMAT, "%s: '%.40s' is not an integer", what, w);
    *out = v;
    return VF_OK;
}

/* Reads count values into out (may be NULL: skip). */
static vf_status vr_skip(vr *r, vtype t, uint64_t count, const char *what)
{
    vf_status s = vr_room(r, t, count, what);
    if (s)
        return s;
    if (r->binary) {
        r->p += count * (uint64_t)vtype_size[t];
        return VF_OK;
    }
    for (uint64_t i = 0; i < count; i++) {
        double v;
        if ((s = vr_num(r, t, &v, what)))
            return s;
    }
    return VF_OK;
}

/* A non-negative integer count from a header word. */
static vf_status parse_count(vr *r, const char *w, uint64_t max, uint64_t *out,
                             const char *what)
{
    char *end;
    if (!w[0] || w[0] == '-')
        return err_set(r->e, VF_ERR_FORMAT, "%s: expected a count, got '%.40s'", what, w);
    unsigned long long v = strtoull(w, &end, 10);
    if (*end)
        return err_set(r->e, VF_ERR_FORMAT, "%s: expected a count, got '%.40s'", what, w);
    if (v > max)
        return err_set(r->e, VF_ERR_RANGE, "%s: count %llu exceeds the limit %llu", what, v,
                       (unsigned long long)max);
    *out = v;
    return VF_OK;
}

int vtk_cell_npts(int type)
{
    switch (type) {
    case VTK_TETRA: return 4;
    case VTK_VOXEL: return 8;
    case VTK_HEXAHEDRON: return 8;
    case VTK_WEDGE: return 6;
    case VTK_PYRAMID: return 5;
    default: return 0;
    }
}

const char *vtk_cell_name(int type)
{
    switch (type) {
    case VTK_TETRA: return "tetra";
    case VTK_VOXEL: return "voxel";
    case VTK_HEXAHEDRON: return "hexahedron";
    case VTK_WEDGE: return "wedge";
    case VTK_PYRAMID: return "pyramid";
    default: return "other";
    }
}

/* State of the parse: what has been seen so far. */
typedef struct vstate {
    vr r;
    arena *a;
    vtk_grid *g;
    const char *want;
    int have_points, have_cells, have_types;
    uint64_t conn_len;
    int attr_mode;       /* 0 none, 1 POINT_DATA, 2 CELL_DATA */
    uint64_t attr_count; /* tuples in the current attribute section */
    int scalar_rank;     /* 3 named match, 2 point SCALARS, 1 cell SCALARS / field */
} vstate;

static vf_status read_points(vstate *s)
{
    char w[4][64];
    int n = vr_line_words(&s->r, w, 4);
    uint64_t np;
    vf_status st;
    if (n < 2)
        return err_set(s->r.e, VF_ERR_FORMAT, "POINTS: expected 'POINTS n type'");
    if ((st = parse_count(&s->r, w[0], VTK_MAX_POINTS, &np, "POINTS")))
        return st;
    vtype t = vtype_parse(w[1]);
    if (t == VT_BAD)
        return err_set(s->r.e, VF_ERR_UNSUPPORTED, "POINTS: type '%.40s' is not supported",
                       w[1]);
    if (s->have_points)
        return err_set(s->r.e, VF_ERR_FORMAT, "POINTS: appears twice");
    if ((st = vr_room(&s->r, t, np * 3, "POINTS")))
        return st;
    vtk_grid *g = s->g;
    g->npoints = (uint32_t)np;
    g->pts = arena_push_array(s->a, np ? np * 3 : 1, sizeof(double), 8);
    if (!g->pts)
        return err_set(s->r.e, VF_ERR_NOMEM, "POINTS: %s", s->a->error);
    for (uint64_t i = 0; i < np * 3; i++) {
        if ((st = vr_num(&s->r, t, &g->pts[i], "POINTS")))
            return st;
        if (!isfinite(g->pts[i]))
            return err_set(s->r.e, VF_ERR_FORMAT, "point %llu: coordinate is not finite",
                           (unsigned long long)(i / 3));
    }
    s->have_points = 1;
    return VF_OK;
}

/* An id array (offsets or connectivity) of count entries into out. */
static vf_status read_ids(vstate *s, vtype t, uint64_t count, uint32_t *out, const char *what)
{
    vf_status st = vr_room(&s->r, t, count, what);
    if (st)
        return st;
    for (uint64_t i = 0; i < count; i++) {
        double v;
        if ((st = vr_num(&s->r, t, &v, what)))
            return st;
        if (!(v >= 0 && v <= 4294967295.0))
            return err_set(s->r.e, VF_ERR_FORMAT, "%s: entry %llu (%.0f) is out of range", what,
                           (unsigned long long)i, v);
        out[i] = (uint32_t)v;
    }
    return VF_OK;
}

static vf_status read_cells(vstate *s)
{
    char w[4][64];
    int n = vr_line_words(&s->r, w, 4);
    uint64_t a, b;
    vf_status st;
    if (n < 2)
        return err_set(s->r.e, VF_ERR_FORMAT, "CELLS: expected 'CELLS n size'");
    if ((st = parse_count(&s->r, w[0], (uint64_t)VTK_MAX_CELLS + 1, &a, "CELLS")) ||
        (st = parse_count(&s->r, w[1], 0xffffffffu, &b, "CELLS")))
        return st;
    if (s->have_cells)
        return err_set(s->r.e, VF_ERR_FORMAT, "CELLS: appears twice");
    vtk_grid *g = s->g;
    if (g->version_major >= 5) {
        /* CELLS n+1 m / OFFSETS type / n+1 values / CONNECTIVITY type / m values */
        if (a < 1)
            return err_set(s->r.e, VF_ERR_FORMAT, "CELLS: the offsets count must be >= 1");
        g->ncells = (uint32_t)(a - 1);
        char kw[64], tn[64];
        if (!vr_word(&s->r, kw, sizeof kw) || !word_eq(kw, "OFFSETS") ||
            !vr_word(&s->r, tn, sizeof tn))
            return err_set(s->r.e, VF_ERR_FORMAT, "CELLS: expected 'OFFSETS type'");
        vtype t = vtype_parse(tn);
        if (t == VT_BAD || t == VT_F32 || t == VT_F64)
            return err_set(s->r.e, VF_ERR_UNSUPPORTED, "OFFSETS: type '%.40s' is not supported",
                           tn);
        vr_eol(&s->r);
        if ((st = vr_room(&s->r, t, a, "OFFSETS")))
            return st;
        g->offsets = arena_push_array(s->a, a, sizeof(uint32_t), 4);
        if (!g->offsets)
            return err_set(s->r.e, VF_ERR_NOMEM, "CELLS: %s", s->a->error);
        if ((st = read_ids(s, t, a, g->offsets, "OFFSETS")))
            return st;
        if (g->offsets[0] != 0)
            return err_set(s->r.e, VF_ERR_FORMAT, "OFFSETS: the first offset is %u, not 0",
                           g->offsets[0]);
        for (uint32_t c = 0; c < g->ncells; c++)
            if (g->offsets[c + 1] < g->offsets[c])
                return err_set(s->r.e, VF_ERR_FORMAT, "cell %u: offsets decrease (%u < %u)", c,
                               g->offsets[c + 1], g->offsets[c]);
        if (g->offsets[g->ncells] != b)
            return err_set(s->r.e, VF_ERR_FORMAT,
                           "CELLS: the last offset is %u but CELLS says %llu connectivity "
                           "entries",
                           g->offsets[g->ncells], (unsigned long long)b);
        if (!vr_word(&s->r, kw, sizeof kw) || !word_eq(kw, "CONNECTIVITY") ||
            !vr_word(&s->r, tn, sizeof tn))
            return err_set(s->r.e, VF_ERR_FORMAT, "CELLS: expected 'CONNECTIVITY type'");
        t = vtype_parse(tn);
        if (t == VT_BAD || t == VT_F32 || t == VT_F64)
            return err_set(s->r.e, VF_ERR_UNSUPPORTED,
                           "CONNECTIVITY: type '%.40s' is not supported", tn);
        vr_eol(&s->r);
        if ((st = vr_room(&s->r, t, b, "CONNECTIVITY")))
            return st;
        g->conn = arena_push_array(s->a, b ? b : 1, sizeof(uint32_t), 4);
        if (!g->conn)
            return err_set(s->r.e, VF_ERR_NOMEM, "CELLS: %s", s->a->error);
        if ((st = read_ids(s, t, b, g->conn, "CONNECTIVITY")))
            return st;
        s->conn_len = b;
    } else {
        /* CELLS n size, then per cell: npts id id ... (int32 in binary) */
        if (a > VTK_MAX_CELLS)
            return err_set(s->r.e, VF_ERR_RANGE, "CELLS: %llu cells exceed the limit",
                           (unsigned long long)a);
        if (b < a)
            return err_set(s->r.e, VF_ERR_FORMAT,
                           "CELLS: size %llu is too small for %llu cells",
                           (unsigned long long)b, (unsigned long long)a);
        if ((st = vr_room(&s->r, VT_S32, b, "CELLS")))
            return st;
        g->ncells = (uint32_t)a;
        g->offsets = arena_push_array(s->a, a + 1, sizeof(uint32_t), 4);
        g->conn = arena_push_array(s->a, b - a ? b - a : 1, sizeof(uint32_t), 4);
        if (!g->offsets || !g->conn)
            return err_set(s->r.e, VF_ERR_NOMEM, "CELLS: %s", s->a->error);
        uint64_t used = 0, k = 0;
        for (uint32_t c = 0; c < g->ncells; c++) {
            double v;
            if ((st = vr_num(&s->r, VT_S32, &v, "CELLS")))
                return st;
            if (!(v >= 0) || used + 1 + v > b)
                return err_set(s->r.e, VF_ERR_FORMAT,
                               "cell %u: %.0f points overrun the CELLS size %llu", c, v,
                               (unsigned long long)b);
            used += 1 + (uint64_t)v;
            g->offsets[c] = (uint32_t)k;
            for (uint64_t j = 0; j < (uint64_t)v; j++) {
                double id;
                if ((st = vr_num(&s->r, VT_S32, &id, "CELLS")))
                    return st;
                if (!(id >= 0 && id <= 4294967295.0))
                    return err_set(s->r.e, VF_ERR_FORMAT, "cell %u: point index %.0f is negative",
                                   c, id);
                g->conn[k++] = (uint32_t)id;
            }
        }
        g->offsets[g->ncells] = (uint32_t)k;
        if (used != b)
            return err_set(s->r.e, VF_ERR_FORMAT,
                           "CELLS: size says %llu values but the cells hold %llu",
                           (unsigned long long)b, (unsigned long long)used);
        s->conn_len = k;
    }
    s->have_cells = 1;
    return VF_OK;
}

static vf_status read_types(vstate *s)
{
    char w[2][64];
    int n = vr_line_words(&s->r, w, 2);
    uint64_t nt;
    vf_status st;
    if (n < 1)
        return err_set(s->r.e, VF_ERR_FORMAT, "CELL_TYPES: expected 'CELL_TYPES n'");
    if ((st = parse_count(&s->r, w[0], VTK_MAX_CELLS, &nt, "CELL_TYPES")))
        return st;
    if (!s->have_cells)
        return err_set(s->r.e, VF_ERR_FORMAT, "CELL_TYPES: comes before CELLS");
    if (s->have_types)
        return err_set(s->r.e, VF_ERR_FORMAT, "CELL_TYPES: appears twice");
    if (nt != s->g->ncells)
        return err_set(s->r.e, VF_ERR_FORMAT, "CELL_TYPES: %llu types for %u cells",
                       (unsigned long long)nt, s->g->ncells);
    if ((st = vr_room(&s->r, VT_S32, nt, "CELL_TYPES")))
        return st;
    s->g->types = arena_push_array(s->a, nt ? nt : 1, 1, 1);
    if (!s->g->types)
        return err_set(s->r.e, VF_ERR_NOMEM, "CELL_TYPES: %s", s->a->error);
    for (uint64_t c = 0; c < nt; c++) {
        double v;
        if ((st = vr_num(&s->r, VT_S32, &v, "CELL_TYPES")))
            return st;
        if (!vtk_cell_npts((int)(v >= 0 && v < 100 ? v : 0)))
            return err_set(s->r.e, VF_ERR_UNSUPPORTED,
                           "cell %llu: type %.0f is not a 3D convex cell (tetra 10, voxel 11, "
                           "hexahedron 12, wedge 13, pyramid 14)",
                           (unsigned long long)c, v);
        s->g->types[c] = (uint8_t)v;
    }
    s->have_types = 1;
    return VF_OK;
}

/* Stores a candidate scalar array (count tuples of ncomp components) when it
 * ranks above the one kept so far; otherwise skips it. */
static vf_status read_scalar_array(vstate *s, const char *name, vtype t, uint64_t ncomp,
                                   int rank)
{
    vtk_grid *g = s->g;
    uint64_t count = s->attr_count;
    vf_status st;
    if (s->want) {
        rank = strcmp(name, s->want) == 0 ? 3 : 0;
    }
    if (rank <= s->scalar_rank)
        return vr_skip(&s->r, t, count * ncomp, name);
    if ((st = vr_room(&s->r, t, count * ncomp, name)))
        return st;
    float *v = arena_push_array(s->a, count ? count : 1, sizeof(float), 4);
    if (!v)
        return err_set(s->r.e, VF_ERR_NOMEM, "%s: %s", name, s->a->error);
    for (uint64_t i = 0; i < count; i++)
        for (uint64_t c = 0; c < ncomp; c++) {
            double d;
            if ((st = vr_num(&s->r, t, &d, name)))
                return st;
            if (c == 0) {
                if (!isfinite(d) || fabs(d) > 3.0e38)
                    return err_set(s->r.e, VF_ERR_FORMAT, "%s: value %llu is not finite", name,
                                   (unsigned long long)i);
                v[i] = (float)d;
            }
        }
    g->scalar = v;
    g->scalar_cells = s->attr_mode == 2;
    size_t nl = strlen(name);
    if (nl >= sizeof g->scalar_name)
        nl = sizeof g->scalar_name - 1;
    memcpy(g->scalar_name, name, nl);
    g->scalar_name[nl] = '\0';
    s->scalar_rank = rank;
    return VF_OK;
}

/* FIELD name n, then n arrays: name ncomp ntuples type, data. */
static vf_status read_field(vstate *s, int dataset_level)
{
    char w[3][64];
    int n = vr_line_words(&s->r, w, 3);
    uint64_t na;
    vf_status st;
    if (n < 2)
        return err_set(s->r.e, VF_ERR_FORMAT, "FIELD: expected 'FIELD name n'");
    if ((st = parse_count(&s->r, w[1], 1u << 20, &na, "FIELD")))
        return st;
    for (uint64_t i = 0; i < na; i++) {
        char aw[5][64];
        int k;
        /* VTK writes NULL_ARRAY for empty entries */
        do {
            k = vr_line_words(&s->r, aw, 5);
        } while (k == 0 && s->r.p < s->r.end);
        if (k == 1 && word_eq(aw[0], "NULL_ARRAY"))
            continue;
        if (k < 4)
            return err_set(s->r.e, VF_ERR_FORMAT, "FIELD: expected 'name ncomp ntuples type'");
        uint64_t nc, ntup;
        if ((st = parse_count(&s->r, aw[1], 1u << 16, &nc, "FIELD")) ||
            (st = parse_count(&s->r, aw[2], (uint64_t)1 << 32, &ntup, "FIELD")))
            return st;
        vtype t = vtype_parse(aw[3]);
        if (t == VT_BAD)
            return err_set(s->r.e, VF_ERR_UNSUPPORTED, "FIELD %.40s: type '%.40s' is not supported",
                           aw[0], aw[3]);
        if (!dataset_level && nc == 1 && ntup == s->attr_count)
            st = read_scalar_array(s, aw[0], t, 1, 1);
        else
            st = vr_skip(&s->r, t, nc * ntup, aw[0]);
        if (st)
            return st;
    }
    return VF_OK;
}

/* METADATA blocks (5.x) run until an empty line. */
static void skip_metadata(vr *r)
{
    vr_eol(r);
    while (r->p < r->end) {
        const uint8_t *q = r->p;
        while (q < r->end && *q != '\n' && is_space(*q))
            q++;
        if (q >= r->end || *q == '\n') {
            r->p = q < r->end ? q + 1 : q;
            return;
        }
        vr_eol(r);
    }
}

static vf_status read_attribute(vstate *s, const char *kw)
{
    char w[5][64];
    vf_status st;
    uint64_t count = s->attr_count;
    if (word_eq(kw, "SCALARS")) {
        int n = vr_line_words(&s->r, w, 3);
        if (n < 2)
            return err_set(s->r.e, VF_ERR_FORMAT, "SCALARS: expected 'SCALARS name type'");
        vtype t = vtype_parse(w[1]);
        if (t == VT_BAD)
            return err_set(s->r.e, VF_ERR_UNSUPPORTED,
                           "SCALARS %.40s: type '%.40s' is not supported", w[0], w[1]);
        uint64_t nc = 1;
        if (n >= 3 && (st = parse_count(&s->r, w[2], 4, &nc, "SCALARS")))
            return st;
        if (nc < 1)
            return err_set(s->r.e, VF_ERR_FORMAT, "SCALARS %.40s: 0 components", w[0]);
        /* optional LOOKUP_TABLE name line */
        const uint8_t *save = s->r.p;
        char lk[64];
        if (vr_word(&s->r, lk, sizeof lk) && word_eq(lk, "LOOKUP_TABLE")) {
            char tmp[2][64];
            vr_line_words(&s->r, tmp, 2);
        } else {
            s->r.p = save;
        }
        return read_scalar_array(s, w[0], t, nc, s->attr_mode == 1 ? 2 : 1);
    }
    if (word_eq(kw, "VECTORS") || word_eq(kw, "NORMALS") || word_eq(kw, "TENSORS") ||
        word_eq(kw, "GLOBAL_IDS") || word_eq(kw, "PEDIGREE_IDS")) {
        int n = vr_line_words(&s->r, w, 3);
        if (n < 2)
            return err_set(s->r.e, VF_ERR_FORMAT, "%s: expected '%s name type'", kw, kw);
        vtype t = vtype_parse(w[1]);
        if (t == VT_BAD)
            return err_set(s->r.e, VF_ERR_UNSUPPORTED, "%s: type '%.40s' is not supported", kw,
                           w[1]);
        uint64_t per = word_eq(kw, "TENSORS") ? 9 : (word_eq(kw, "GLOBAL_IDS") ||
                                                     word_eq(kw, "PEDIGREE_IDS"))
                                                        ? 1
                                                        : 3;
        return vr_skip(&s->r, t, count * per, kw);
    }
    if (word_eq(kw, "TEXTURE_COORDINATES")) {
        int n = vr_line_words(&s->r, w, 3);
        uint64_t dim;
        if (n < 3)
            return err_set(s->r.e, VF_ERR_FORMAT, "TEXTURE_COORDINATES: expected 'name dim type'");
        if ((st = parse_count(&s->r, w[1], 3, &dim, kw)))
            return st;
        vtype t = vtype_parse(w[2]);
        if (t == VT_BAD)
            return err_set(s->r.e, VF_ERR_UNSUPPORTED, "%s: type '%.40s' is not supported", kw,
                           w[2]);
        return vr_skip(&s->r, t, count * dim, kw);
    }
    if (word_eq(kw, "COLOR_SCALARS")) {
        int n = vr_line_words(&s->r, w, 2);
        uint64_t nv;
        if (n < 2)
            return err_set(s->r.e, VF_ERR_FORMAT, "COLOR_SCALARS: expected 'name n'");
        if ((st = parse_count(&s->r, w[1], 4, &nv, kw)))
            return st;
        return vr_skip(&s->r, s->r.binary ? VT_U8 : VT_F32, count * nv, kw);
    }
    if (word_eq(kw, "LOOKUP_TABLE")) {
        int n = vr_line_words(&s->r, w, 2);
        uint64_t size;
        if (n < 2)
            return err_set(s->r.e, VF_ERR_FORMAT, "LOOKUP_TABLE: expected 'name size'");
        if ((st = parse_count(&s->r, w[1], 1u << 24, &size, kw)))
            return st;
        return vr_skip(&s->r, s->r.binary ? VT_U8 : VT_F32, size * 4, kw);
    }
    if (word_eq(kw, "FIELD"))
        return read_field(s, 0);
    return err_set(s->r.e, VF_ERR_FORMAT, "unknown keyword '%.40s' in %s", kw,
                   s->attr_mode == 1 ? "POINT_DATA" : "CELL_DATA");
}

static vf_status finish(vstate *s)
{
    vtk_grid *g = s->g;
    if (!s->have_points)
        return err_set(s->r.e, VF_ERR_FORMAT, "no POINTS section");
    if (!s->have_cells)
        return err_set(s->r.e, VF_ERR_FORMAT, "no CELLS section");
    if (!s->have_types)
        return err_set(s->r.e, VF_ERR_FORMAT, "no CELL_TYPES section");
    for (uint32_t c = 0; c < g->ncells; c++) {
        int type = g->types[c];
        uint32_t n = g->offsets[c + 1] - g->offsets[c];
        if (n != (uint32_t)vtk_cell_npts(type))
            return err_set(s->r.e, VF_ERR_FORMAT, "cell %u: a %s needs %d points, it has %u", c,
                           vtk_cell_name(type), vtk_cell_npts(type), n);
        const uint32_t *v = g->conn + g->offsets[c];
        for (uint32_t i = 0; i < n; i++) {
            if (v[i] >= g->npoints)
                return err_set(s->r.e, VF_ERR_FORMAT,
                               "cell %u: point index %u out of range (%u points)", c, v[i],
                               g->npoints);
            for (uint32_t j = 0; j < i; j++)
                if (v[j] == v[i])
                    return err_set(s->r.e, VF_ERR_FORMAT,
                                   "cell %u: degenerate %s (point %u repeated)", c,
                                   vtk_cell_name(type), v[i]);
        }
        g->cell_type_count[type]++;
    }
    if (g->npoints) {
        double *b = g->bounds;
        b[0] = b[1] = g->pts[0];
        b[2] = b[3] = g->pts[1];
        b[4] = b[5] = g->pts[2];
        for (uint32_t i = 0; i < g->npoints; i++)
            for (int k = 0; k < 3; k++) {
                double v = g->pts[3 * (size_t)i + (size_t)k];
                if (v < b[2 * k])
                    b[2 * k] = v;
                if (v > b[2 * k + 1])
                    b[2 * k + 1] = v;
            }
    }
    if (g->scalar) {
        uint32_t n = g->scalar_cells ? g->ncells : g->npoints;
        g->smin = g->smax = n ? g->scalar[0] : 0;
        for (uint32_t i = 0; i < n; i++) {
            if (g->scalar[i] < g->smin)
                g->smin = g->scalar[i];
            if (g->scalar[i] > g->smax)
                g->smax = g->scalar[i];
        }
    } else if (s->want) {
        return err_set(s->r.e, VF_ERR_NOT_FOUND, "no array named '%.60s'", s->want);
    }
    return VF_OK;
}

vf_status vtk_read(const uint8_t *buf, size_t len, const char *want_scalar, arena *a,
                   vtk_grid *out, vf_err *e)
{
    memset(out, 0, sizeof *out);
    vstate s;
    memset(&s, 0, sizeof s);
    s.r.p = buf;
    s.r.end = buf + len;
    s.r.e = e;
    s.a = a;
    s.g = out;
    s.want = want_scalar;
    static const char magic[] = "# vtk DataFile Version ";
    if (len < sizeof magic - 1 || memcmp(buf, magic, sizeof magic - 1) != 0)
        return err_set(e, VF_ERR_FORMAT, "not a VTK legacy file (no '# vtk DataFile Version')");
    s.r.p += sizeof magic - 1;
    {
        char w[2][64];
        int n = vr_line_words(&s.r, w, 2);
        long maj = 0, min = 0;
        char *end = w[0];
        if (n >= 1) {
            maj = strtol(w[0], &end, 10);
            if (*end == '.')
                min = strtol(end + 1, &end, 10);
        }
        if (n < 1 || end == w[0] || maj < 1 || maj > 5)
            return err_set(e, VF_ERR_UNSUPPORTED, "VTK file version '%.20s' is not supported",
                           n ? w[0] : "");
        out->version_major = (int)maj;
        out->version_minor = (int)min;
    }
    vr_eol(&s.r); /* title line */
    char w[64];
    if (!vr_word(&s.r, w, sizeof w))
        return err_set(e, VF_ERR_FORMAT, "file ends before ASCII/BINARY");
    if (word_eq(w, "BINARY"))
        s.r.binary = out->binary = 1;
    else if (!word_eq(w, "ASCII"))
        return err_set(e, VF_ERR_FORMAT, "expected ASCII or BINARY, got '%.40s'", w);
    if (!vr_word(&s.r, w, sizeof w) || !word_eq(w, "DATASET"))
        return err_set(e, VF_ERR_FORMAT, "expected DATASET");
    if (!vr_word(&s.r, w, sizeof w) || !word_eq(w, "UNSTRUCTURED_GRID"))
        return err_set(e, VF_ERR_UNSUPPORTED, "dataset '%.40s' is not UNSTRUCTURED_GRID", w);
    vr_eol(&s.r);
    vf_status st = VF_OK;
    while (vr_word(&s.r, w, sizeof w)) {
        if (word_eq(w, "POINTS"))
            st = read_points(&s);
        else if (word_eq(w, "CELLS"))
            st = read_cells(&s);
        else if (word_eq(w, "CELL_TYPES"))
            st = read_types(&s);
        else if (word_eq(w, "METADATA"))
            skip_metadata(&s.r);
        else if (word_eq(w, "POINT_DATA") || word_eq(w, "CELL_DATA")) {
            char c[1][64];
            int pd = word_eq(w, "POINT_DATA");
            if (vr_line_words(&s.r, c, 1) < 1)
                return err_set(e, VF_ERR_FORMAT, "%s: expected a count", w);
            if ((st = parse_count(&s.r, c[0], VTK_MAX_POINTS, &s.attr_count, w)))
                return st;
            uint64_t need = pd ? out->npoints : out->ncells;
            if ((pd && !s.have_points) || (!pd && !s.have_cells))
                return err_set(e, VF_ERR_FORMAT, "%s: comes before %s", w,
                               pd ? "POINTS" : "CELLS");
            if (s.attr_count != need)
                return err_set(e, VF_ERR_FORMAT, "%s: %llu values for %llu %s", w,
                               (unsigned long long)s.attr_count, (unsigned long long)need,
                               pd ? "points" : "cells");
            s.attr_mode = pd ? 1 : 2;
        } else if (word_eq(w, "FIELD") && s.attr_mode == 0)
            st = read_field(&s, 1);
        else if (s.attr_mode)
            st = read_attribute(&s, w);
        else
            return err_set(e, VF_ERR_FORMAT, "unknown keyword '%.40s'", w);
        if (st)
            return st;
    }
    return finish(&s);
}
