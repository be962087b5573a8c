/* Suite: vtk — the legacy UNSTRUCTURED_GRID reader against the shared
 * fixtures (values from data/MANIFEST.json, which VTK 9.1 and meshio read),
 * hand-made ASCII and binary files with every supported cell type, and a
 * corpus of malformed files that must be refused with a reason. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "testutil.h"
#include "vtk.h"

static unsigned char *mem;
#define MEM_SIZE ((size_t)256 << 20)

static vf_status read_buf(const void *buf, size_t len, const char *want, vtk_grid *g, vf_err *e)
{
    arena a;
    arena_init(&a, mem, MEM_SIZE, "vtk");
    err_clear(e);
    return vtk_read(buf, len, want, &a, g, e);
}

static vf_status read_str(const char *s, vtk_grid *g, vf_err *e)
{
    return read_buf(s, strlen(s), NULL, g, e);
}

typedef struct fixture {
    const char *path;
    uint32_t points, cells;
    double bounds[6];
    const char *scalar; /* NULL: no point scalar */
    double smin, smax;
    double first_point[3][3];
    uint32_t first_cell[4], last_cell[4];
    double last_point[3];
    int binary, major;
} fixture;

/* From MANIFEST.json: expected_info and oracle (VTK 9.1.0's reader). */
static const fixture fixtures[] = {
    {"ugrid/diskoutref_tet_v42_binary.vtk", 8499, 44832,
     {-5.75, 5.75, -5.75, 5.75, -10.0, 10.15999984741211}, "Temp", 293.1499938964844,
     913.1500244140625,
     {{0.0, 5.75, 0.0}, {0.0, 5.361999988555908, 0.0}, {-0.9311015009880066, 5.280539035797119, 0.0}},
     {4, 6, 3, 7}, {8396, 8467, 8434, 8498}, {-1.5685043334960938, -4.309430122375488, -10.0}, 1,
     4},
    {"ugrid/blob_gmsh_v2_ascii.vtk", 2149, 9551,
     {-1.509221087971214, 1.67, -1.197733283324886, 1.194452986692112, -1.0, 1.33}, NULL, 0, 0,
     {{0.7150880355795356, -0.08182604730952449, 0.6942287802682191},
      {0.8259699157028482, -2.023042826915004e-16, -0.5637141991770563},
      {6.123233995736766e-17, -1.499759782661858e-32, -1.0}},
     {1073, 1401, 1128, 1750}, {1689, 1487, 1475, 1179},
     {-0.7705266663393502, 0.1865413445529471, -0.331588479090889}, 0, 2},
    {"ugrid/blob_density_v51_ascii.vtk", 2149, 9551,
     {-1.509221088, 1.67, -1.1977332833, 1.1944529867, -1.0, 1.33}, "density",
     0.17239999771118164, 1.0,
     {{0.71508803558, -0.08182604731, 0.69422878027},
      {0.8259699157, -2.0230428269e-16, -0.56371419918},
      {6.1232339957e-17, -1.4997597827e-32, -1.0}},
     {1073, 1401, 1128, 1750}, {1689, 1487, 1475, 1179},
     {-0.77052666634, 0.18654134455, -0.33158847909}, 0, 5},
    {"ugrid/blob_density_v51_binary.vtk", 2149, 9551,
     {-1.509221087971214, 1.67, -1.197733283324886, 1.194452986692112, -1.0, 1.33}, "density",
     0.17239953577518463, 1.0,
     {{0.7150880355795356, -0.08182604730952449, 0.6942287802682191},
      {0.8259699157028482, -2.023042826915004e-16, -0.5637141991770563},
      {6.123233995736766e-17, -1.499759782661858e-32, -1.0}},
     {1073, 1401, 1128, 1750}, {1689, 1487, 1475, 1179},
     {-0.7705266663393502, 0.1865413445529471, -0.331588479090889}, 1, 5},
};

static void close_to(double got, double want, const char *what)
{
    double tol = 1e-12 * fmax(1.0, fabs(want));
    ck_assert_msg(fabs(got - want) <= tol, "%s: got %.17g, want %.17g", what, got, want);
}

START_TEST(fixtures_match_manifest)
{
    const fixture *fx = &fixtures[_i];
    size_t len;
    uint8_t *buf = test_read_file(test_data_path(fx->path), &len);
    ck_assert_msg(buf != NULL, "missing fixture %s", fx->path);
    vtk_grid g;
    vf_err e;
    ck_assert_msg(read_buf(buf, len, NULL, &g, &e) == VF_OK, "%s: %s", fx->path, e.msg);
    ck_assert_uint_eq(g.npoints, fx->points);
    ck_assert_uint_eq(g.ncells, fx->cells);
    ck_assert_int_eq(g.cell_type_count[VTK_TETRA], (int)fx->cells);
    ck_assert_int_eq(g.binary, fx->binary);
    ck_assert_int_eq(g.version_major, fx->major);
    for (int k = 0; k < 6; k++)
        close_to(g.bounds[k], fx->bounds[k], "bounds");
    if (fx->scalar) {
        ck_assert_ptr_nonnull(g.scalar);
        ck_assert_str_eq(g.scalar_name, fx->scalar);
        ck_assert_int_eq(g.scalar_cells, 0);
        /* float32 data: VTK reports the float range widened to double */
        close_to(g.smin, fx->smin, "scalar min");
        close_to(g.smax, fx->smax, "scalar max");
    } else {
        /* Gmsh writes CELL_DATA CellEntityIds (all 1) and no point scalar */
        ck_assert_ptr_nonnull(g.scalar);
        ck_assert_int_eq(g.scalar_cells, 1);
        ck_assert_str_eq(g.scalar_name, "CellEntityIds");
        ck_assert(g.smin == 1 && g.smax == 1);
    }
    for (int p = 0; p < 3; p++)
        for (int k = 0; k < 3; k++)
            close_to(g.pts[3 * p + k], fx->first_point[p][k], "first points");
    for (int k = 0; k < 3; k++)
        close_to(g.pts[3 * (size_t)(g.npoints - 1) + (size_t)k], fx->last_point[k], "last point");
    for (int k = 0; k < 4; k++) {
        ck_assert_uint_eq(g.conn[g.offsets[0] + (uint32_t)k], fx->first_cell[k]);
        ck_assert_uint_eq(g.conn[g.offsets[g.ncells - 1] + (uint32_t)k], fx->last_cell[k]);
    }
    free(buf);
}
END_TEST

START_TEST(named_scalar)
{
    size_t len;
    uint8_t *buf = test_read_file(test_data_path("ugrid/blob_density_v51_binary.vtk"), &len);
    ck_assert_ptr_nonnull(buf);
    vtk_grid g;
    vf_err e;
    ck_assert_int_eq(read_buf(buf, len, "density", &g, &e), VF_OK);
    ck_assert_str_eq(g.scalar_name, "density");
    ck_assert_int_eq(read_buf(buf, len, "Temp", &g, &e), VF_ERR_NOT_FOUND);
    ck_assert_msg(strstr(e.msg, "Temp") != NULL, "%s", e.msg);
    free(buf);
}
END_TEST

/* One cell of every type, legacy 4.2 ASCII, with CELL_DATA and extra arrays
 * the reader must skip. */
static const char mixed42[] =
    "# vtk DataFile Version 4.2\n"
    "mixed cells\n"
    "ASCII\n"
    "DATASET UNSTRUCTURED_GRID\n"
    "FIELD FieldData 1\n"
    "TIME 1 1 double\n"
    "0.5\n"
    "POINTS 14 float\n"
    "0 0 0  1 0 0  1 1 0  0 1 0  0 0 1  1 0 1  1 1 1  0 1 1\n"
    "2 0 0  3 0 0  2 1 0  2 0 1  3 0 1  2 1 1\n"
    "CELLS 5 36\n"
    "8 0 1 2 3 4 5 6 7\n"
    "4 8 9 10 11\n"
    "6 8 9 10 11 12 13\n"
    "5 0 1 2 3 4\n"
    "8 0 1 3 2 4 5 7 6\n"
    "CELL_TYPES 5\n"
    "12\n10\n13\n14\n11\n"
    "CELL_DATA 5\n"
    "SCALARS id int 1\n"
    "LOOKUP_TABLE default\n"
    "0 1 2 3 4\n"
    "POINT_DATA 14\n"
    "VECTORS v float\n"
    "0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n"
    "SCALARS temp double 2\n"
    "LOOKUP_TABLE default\n"
    "0 9 1 9 2 9 3 9 4 9 5 9 6 9 7 9 8 9 9 9 10 9 11 9 12 9 13 9\n"
    "FIELD more 1\n"
    "f 1 14 float\n"
    "0 0 0 0 0 0 0 0 0 0 0 0 0 0\n";

START_TEST(mixed_cells_ascii)
{
    vtk_grid g;
    vf_err e;
    ck_assert_msg(read_str(mixed42, &g, &e) == VF_OK, "%s", e.msg);
    ck_assert_uint_eq(g.npoints, 14);
    ck_assert_uint_eq(g.ncells, 5);
    ck_assert_int_eq(g.types[0], VTK_HEXAHEDRON);
    ck_assert_int_eq(g.types[4], VTK_VOXEL);
    ck_assert_int_eq(g.cell_type_count[VTK_WEDGE], 1);
    ck_assert_int_eq(g.cell_type_count[VTK_PYRAMID], 1);
    ck_assert_uint_eq(g.offsets[5], 31);
    ck_assert_uint_eq(g.conn[g.offsets[2] + 5], 13);
    /* point SCALARS outrank CELL_DATA; component 0 of 2 */
    ck_assert_str_eq(g.scalar_name, "temp");
    ck_assert_int_eq(g.scalar_cells, 0);
    ck_assert(g.scalar[13] == 13 && g.smin == 0 && g.smax == 13);
    ck_assert(g.bounds[1] == 3 && g.bounds[5] == 1);
}
END_TEST

/* Big-endian writers for building binary files in memory. */
typedef struct bw {
    uint8_t *p;
    size_t n;
} bw;
static void bw_str(bw *b, const char *s)
{
    size_t l = strlen(s);
    memcpy(b->p + b->n, s, l);
    b->n += l;
}
static void bw_u32(bw *b, uint32_t v)
{
    for (int k = 3; k >= 0; k--)
        b->p[b->n++] = (uint8_t)(v >> (8 * k));
}
static void bw_u64(bw *b, uint64_t v)
{
    for (int k = 7; k >= 0; k--)
        b->p[b->n++] = (uint8_t)(v >> (8 * k));
}
static void bw_f32(bw *b, float f)
{
    uint32_t u;
    memcpy(&u, &f, 4);
    bw_u32(b, u);
}
static void bw_f64(bw *b, double f)
{
    uint64_t u;
    memcpy(&u, &f, 8);
    bw_u64(b, u);
}

/* Two tets sharing a face, in the 5.1 binary layout (with a METADATA block
 * as VTK 9 writes it) or the 4.2 binary layout. */
static size_t make_binary(uint8_t *out, int v51)
{
    static const double P[5][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}};
    bw b = {out, 0};
    bw_str(&b, v51 ? "# vtk DataFile Version 5.1\n" : "# vtk DataFile Version 4.2\n");
    bw_str(&b, "two tets\nBINARY\nDATASET UNSTRUCTURED_GRID\n");
    bw_str(&b, v51 ? "POINTS 5 double\n" : "POINTS 5 float\n");
    for (int i = 0; i < 5; i++)
        for (int k = 0; k < 3; k++) {
            if (v51)
                bw_f64(&b, P[i][k]);
            else
                bw_f32(&b, (float)P[i][k]);
        }
    bw_str(&b, "\n");
    if (v51) {
        bw_str(&b, "METADATA\nINFORMATION 0\n\n");
        bw_str(&b, "CELLS 3 8\nOFFSETS vtktypeint64\n");
        bw_u64(&b, 0);
        bw_u64(&b, 4);
        bw_u64(&b, 8);
        bw_str(&b, "\nCONNECTIVITY vtktypeint64\n");
        static const uint64_t c[8] = {0, 1, 2, 3, 1, 2, 3, 4};
        for (int i = 0; i < 8; i++)
            bw_u64(&b, c[i]);
    } else {
        bw_str(&b, "CELLS 2 10\n");
        static const uint32_t c[10] = {4, 0, 1, 2, 3, 4, 1, 2, 3, 4};
        for (int i = 0; i < 10; i++)
            bw_u32(&b, c[i]);
    }
    bw_str(&b, "\nCELL_TYPES 2\n");
    bw_u32(&b, 10);
    bw_u32(&b, 10);
    bw_str(&b, "\nPOINT_DATA 5\nSCALARS rho float 1\nLOOKUP_TABLE default\n");
    for (int i = 0; i < 5; i++)
        bw_f32(&b, (float)i * 0.25f);
    bw_str(&b, "\n");
    return b.n;
}

START_TEST(binary_layouts)
{
    uint8_t buf[1024];
    for (int v51 = 0; v51 <= 1; v51++) {
        size_t n = make_binary(buf, v51);
        vtk_grid g;
        vf_err e;
        ck_assert_msg(read_buf(buf, n, NULL, &g, &e) == VF_OK, "v51=%d: %s", v51, e.msg);
        ck_assert_uint_eq(g.npoints, 5);
        ck_assert_uint_eq(g.ncells, 2);
        ck_assert_uint_eq(g.conn[7], 4);
        ck_assert(g.pts[12] == 1 && g.pts[14] == 1);
        ck_assert(g.scalar[4] == 1.0f);
        ck_assert_str_eq(g.scalar_name, "rho");
    }
}
END_TEST

/* Every prefix of a valid file either parses or is refused: never a crash
 * (ASan runs this too), and never a success that reads past the end. */
START_TEST(every_prefix)
{
    uint8_t buf[1024];
    for (int v51 = 0; v51 <= 1; v51++) {
        size_t n = make_binary(buf, v51);
        for (size_t k = 0; k < n; k++) {
            uint8_t *copy = malloc(k ? k : 1);
            memcpy(copy, buf, k);
            vtk_grid g;
            vf_err e;
            vf_status s = read_buf(copy, k, NULL, &g, &e);
            if (s == VF_OK) /* only a cut at a section boundary before the scalars */
                ck_assert_msg(k >= n - 1 || (g.scalar == NULL && g.ncells == 2),
                              "prefix %zu of %zu accepted", k, n);
            else
                ck_assert_msg(e.msg[0] != '\0', "prefix %zu: empty message", k);
            free(copy);
        }
    }
    size_t n = strlen(mixed42);
    for (size_t k = 0; k < n; k++) {
        vtk_grid g;
        vf_err e;
        char *copy = malloc(k ? k : 1);
        memcpy(copy, mixed42, k);
        vf_status s = read_buf(copy, k, NULL, &g, &e);
        ck_assert(s == VF_OK || e.msg[0]);
        free(copy);
    }
}
END_TEST

static const char head[] = "# vtk DataFile Version 4.2\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                           "POINTS 4 float\n0 0 0 1 0 0 0 1 0 0 0 1\n";

typedef struct bad {
    const char *body; /* appended to head (or the whole file when it starts with '#') */
    vf_status code;
    const char *msg;  /* substring the message must contain */
} bad;

static const bad bads[] = {
    {"CELLS 1 5\n4 0 1 2 9\nCELL_TYPES 1\n10\n", VF_ERR_FORMAT, "cell 0: point index 9 out of range"},
    {"CELLS 1 6\n4 0 1 2 3\nCELL_TYPES 1\n10\n", VF_ERR_FORMAT, "CELLS"},
    {"CELLS 2 5\n4 0 1 2 3\nCELL_TYPES 1\n10\n", VF_ERR_FORMAT, "CELLS"},
    {"CELLS 1 5\n4 0 1 2 3\nCELL_TYPES 2\n10 10\n", VF_ERR_FORMAT, "CELL_TYPES: 2 types for 1"},
    {"CELLS 1 5\n4 0 1 2 3\nCELL_TYPES 1\n5\n", VF_ERR_UNSUPPORTED, "cell 0: type 5"},
    {"CELLS 1 5\n4 0 1 2 2\nCELL_TYPES 1\n10\n", VF_ERR_FORMAT, "cell 0: degenerate tetra"},
    {"CELLS 1 4\n3 0 1 2\nCELL_TYPES 1\n10\n", VF_ERR_FORMAT, "cell 0: a tetra needs 4"},
    {"CELLS 1 5\n4 0 1 2 -3\nCELL_TYPES 1\n10\n", VF_ERR_FORMAT, "cell 0"},
    {"CELLS 1 5\n4 0 1 2 3\n", VF_ERR_FORMAT, "no CELL_TYPES"},
    {"CELL_TYPES 1\n10\n", VF_ERR_FORMAT, "before CELLS"},
    {"CELLS 1 5\n4 0 1 2 3\nCELL_TYPES 1\n10\nPOINT_DATA 3\n", VF_ERR_FORMAT, "POINT_DATA: 3 values for 4"},
    {"CELLS 1 5\n4 0 1 2 3\nCELL_TYPES 1\n10\nPOINT_DATA 4\nSCALARS s float\n1 2 3\n", VF_ERR_FORMAT, "ends inside"},
    {"CELLS 1 5\n4 0 1 2 3\nCELL_TYPES 1\n10\nPOINT_DATA 4\nSCALARS s float\n1 2 nan 4\n", VF_ERR_FORMAT, "not finite"},
    {"CELLS 1 5\n4 0 1 2 3\nCELL_TYPES 1\n10\nPOINT_DATA 4\nSCALARS s float\n1 2 x 4\n", VF_ERR_FORMAT, "not a number"},
    {"CELLS 1 5\n4 0 1 2 3\nCELL_TYPES 1\n10\nBOGUS 1\n", VF_ERR_FORMAT, "unknown keyword"},
    {"CELLS 4000000000 5\n", VF_ERR_RANGE, "CELLS"},
    {"CELLS 100000 100000000\n4 0 1 2 3\n", VF_ERR_FORMAT, "CELLS"},
    {"# vtk DataFile Version 4.2\nx\nASCII\nDATASET STRUCTURED_POINTS\n", VF_ERR_UNSUPPORTED, "UNSTRUCTURED_GRID"},
    {"# vtk DataFile Version 9.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n", VF_ERR_UNSUPPORTED, "version"},
    {"# vtk DataFile Version 4.2\nx\nTEXT\n", VF_ERR_FORMAT, "ASCII or BINARY"},
    {"# not vtk\n", VF_ERR_FORMAT, "not a VTK"},
    {"# vtk DataFile Version 4.2\nx\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 1 float\n0 inf 0\n", VF_ERR_FORMAT, "point 0: coordinate is not finite"},
    {"# vtk DataFile Version 4.2\nx\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 2 bit\n", VF_ERR_UNSUPPORTED, "bit"},
    {"# vtk DataFile Version 4.2\nx\nBINARY\nDATASET UNSTRUCTURED_GRID\nPOINTS 1000000 float\n\1\2\3", VF_ERR_FORMAT, "only"},
};

START_TEST(bad_files_refused)
{
    const bad *b = &bads[_i];
    char text[1024];
    if (b->body[0] == '#')
        snprintf(text, sizeof text, "%s", b->body);
    else
        snprintf(text, sizeof text, "%s%s", head, b->body);
    vtk_grid g;
    vf_err e;
    vf_status s = read_str(text, &g, &e);
    ck_assert_msg(s == b->code, "case %d: status %d (%s), want %d", _i, s, e.msg, b->code);
    ck_assert_msg(strstr(e.msg, b->msg) != NULL, "case %d: '%s' lacks '%s'", _i, e.msg, b->msg);
}
END_TEST

START_TEST(arena_too_small_is_refused)
{
    size_t len;
    uint8_t *buf = test_read_file(test_data_path("ugrid/diskoutref_tet_v42_binary.vtk"), &len);
    ck_assert_ptr_nonnull(buf);
    static unsigned char small[64 << 10];
    arena a;
    arena_init(&a, small, sizeof small, "small");
    vtk_grid g;
    vf_err e;
    ck_assert_int_eq(vtk_read(buf, len, NULL, &a, &g, &e), VF_ERR_NOMEM);
    ck_assert_msg(strstr(e.msg, "POINTS") != NULL, "%s", e.msg);
    free(buf);
}
END_TEST

int main(void)
{
    mem = malloc(MEM_SIZE);
    Suite *s = suite_create("vtk");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_loop_test(tc, fixtures_match_manifest, 0, (int)(sizeof fixtures / sizeof fixtures[0]));
    tcase_add_test(tc, named_scalar);
    tcase_add_test(tc, mixed_cells_ascii);
    tcase_add_test(tc, binary_layouts);
    tcase_add_test(tc, every_prefix);
    tcase_add_loop_test(tc, bad_files_refused, 0, (int)(sizeof bads / sizeof bads[0]));
    tcase_add_test(tc, arena_too_small_is_refused);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    free(mem);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
