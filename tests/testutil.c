/* testutil — allocation counter (link-time wrap) and fixture helpers. */
#include "testutil.h"

#include <check.h>
#include <dirent.h>
#include <math.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "path.h"
#include "plat.h"

static _Atomic uint64_t alloc_count;

void *__real_malloc(size_t n);
void *__real_calloc(size_t n, size_t s);
void *__real_realloc(void *p, size_t n);
void __real_free(void *p);
void *__wrap_malloc(size_t n);
void *__wrap_calloc(size_t n, size_t s);
void *__wrap_realloc(void *p, size_t n);
void __wrap_free(void *p);

void *__wrap_malloc(size_t n)
{
    atomic_fetch_add_explicit(&alloc_count, 1, memory_order_relaxed);
    return __real_malloc(n);
}
void *__wrap_calloc(size_t n, size_t s)
{
    atomic_fetch_add_explicit(&alloc_count, 1, memory_order_relaxed);
    return __real_calloc(n, s);
}
void *__wrap_realloc(void *p, size_t n)
{
    atomic_fetch_add_explicit(&alloc_count, 1, memory_order_relaxed);
    return __real_realloc(p, n);
}
void __wrap_free(void *p) { __real_free(p); }

uint64_t test_alloc_count(void)
{
    return atomic_load_explicit(&alloc_count, memory_order_relaxed);
}

/* Whether DIR/MANIFEST.json exists (the mark of a fixture folder). */
static int is_data_dir(const char *dir)
{
    char p[2200];
    snprintf(p, sizeof p, "%s/MANIFEST.json", dir);
    return access(p, R_OK) == 0;
}

/* The repository's tests/data, found from the working directory (the root,
 * or any folder below it) or from the test binary (BUILD/tests/NAME, any
 * depth of BUILD). Computed once; a missing folder gives "tests/data", so
 * the failing suite names the path it looked for. */
static const char *find_repo_data(void)
{
    static char found[2200];
    if (found[0])
        return found;
    char base[2048];
    for (int from = 0; from < 2 && !found[0]; from++) {
        if (from == 0) {
            if (!getcwd(base, sizeof base - 64))
                continue;
        } else {
            ssize_t n = readlink("/proc/self/exe", base, sizeof base - 64);
            if (n <= 0)
                continue;
            base[n] = 0;
            char *slash = strrchr(base, '/');
            if (!slash)
                continue;
            *slash = 0;
        }
        for (int up = 0; up < 8 && !found[0]; up++) {
            char cand[2100];
            snprintf(cand, sizeof cand, "%s/tests/data", base);
            if (is_data_dir(cand))
                snprintf(found, sizeof found, "%s", cand);
            char *slash = strrchr(base, '/');
            if (!slash || slash == base)
                break;
            *slash = 0;
        }
    }
    if (!found[0])
        snprintf(found, sizeof found, "tests/data");
    return found;
}

const char *test_data_dir(void)
{
    const char *d = getenv("VF_DATA");
    return d && *d ? d : find_repo_data();
}

const char *test_data_path(const char *rel)
{
    static char buf[4096];
    snprintf(buf, sizeof buf, "%s/%s", test_data_dir(), rel);
    return buf;
}

uint8_t *test_read_file(const char *fname, size_t *len)
{
    FILE *f = fopen(fname, "rb");
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    if (n < 0) {
        fclose(f);
        return NULL;
    }
    uint8_t *b = malloc((size_t)n + 1);
    if (b && fread(b, 1, (size_t)n, f) != (size_t)n) {
        free(b);
        b = NULL;
    }
    fclose(f);
    if (b)
        *len = (size_t)n;
    return b;
}

uint64_t test_rand(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

int test_under_tsan(void)
{
    const char *t = getenv("VF_TSAN");
    return t && *t && *t != '0';
}

/* Runs cmd with stdout on fd_out and stderr on fd_err (-1: left alone;
 * fd_out: merged in order). */
static int run_redirected(int (*cmd)(int, char **), int argc, char **argv, int fd_out, int fd_err)
{
    fflush(stdout);
    fflush(stderr);
    int so = dup(1), se = fd_err >= 0 ? dup(2) : -1;
    dup2(fd_out, 1);
    if (fd_err >= 0)
        dup2(fd_err, 2);
    int rc = cmd(argc, argv);
    fflush(stdout);
    fflush(stderr);
    dup2(so, 1);
    close(so);
    if (se >= 0) {
        dup2(se, 2);
        close(se);
    }
    return rc;
}

/* A scratch file, already unlinked; -1 on failure. */
static int scratch_fd(void)
{
    char tmpl[] = "/tmp/vfly_test_XXXXXX";
    int fd = mkstemp(tmpl);
    if (fd >= 0)
        unlink(tmpl);
    return fd;
}

/* What fd holds from offset 0 into buf (NUL-terminated); closes fd. */
static void read_back(int fd, char *buf, size_t cap)
{
    ssize_t n = pread(fd, buf, cap - 1, 0);
    buf[n > 0 ? n : 0] = 0;
    close(fd);
}

int test_run_captured(int (*cmd)(int, char **), int argc, char **argv, int with_stderr, char *out,
                      size_t cap)
{
    int fd = cap >= 1 ? scratch_fd() : -1;
    if (fd < 0)
        return -1;
    int rc = run_redirected(cmd, argc, argv, fd, with_stderr ? fd : -1);
    read_back(fd, out, cap);
    return rc;
}

int test_run_split(int (*cmd)(int, char **), int argc, char **argv, char *out, char *err,
                   size_t cap)
{
    int fo = cap >= 1 ? scratch_fd() : -1, fe = fo >= 0 ? scratch_fd() : -1;
    if (fe < 0) {
        if (fo >= 0)
            close(fo);
        return -1;
    }
    int rc = run_redirected(cmd, argc, argv, fo, fe);
    read_back(fo, out, cap);
    read_back(fe, err, cap);
    return rc;
}

uint64_t test_hang_deadline(void) { return plat_now_ns() + 60000000000ull; }

const char *test_build_dir(void)
{
    const char *b = getenv("VF_BUILD");
    return b && *b ? b : "build";
}

int test_no_file_like(const char *dir, const char *prefix)
{
    DIR *d = opendir(dir);
    if (!d)
        return 1;
    struct dirent *de;
    int none = 1;
    size_t n = strlen(prefix);
    while ((de = readdir(d)))
        if (!strncmp(de->d_name, prefix, n))
            none = 0;
    closedir(d);
    return none;
}

int test_same_file(const char *a, const char *b)
{
    size_t na, nb;
    uint8_t *da = test_read_file(a, &na), *db = test_read_file(b, &nb);
    int same = da && db && na == nb && !memcmp(da, db, na);
    free(da);
    free(db);
    return same;
}

int test_write_hills_pgm(const char *fname, double ripple)
{
    FILE *f = fopen(fname, "wb");
    if (!f)
        return -1;
    fprintf(f, "P5\n256 256\n65535\n");
    for (int y = 0; y < 256; y++)
        for (int x = 0; x < 256; x++) {
            unsigned v = (unsigned)(1000 + 20 * sin(x / 17.0) * cos(y / 23.0) + x / 10.0 +
                                    ripple * sin(x / 3.0 + y / 5.0));
            fputc((int)(v >> 8), f);
            fputc((int)(v & 255), f);
        }
    return fclose(f) ? -1 : 0;
}

int test_write_steep_pgm(const char *fname, int side, int grid)
{
    FILE *f = fopen(fname, "wb");
    if (!f || side < 1 || grid < side)
        return f ? (fclose(f), -1) : -1;
    fprintf(f, "P5\n%d %d\n65535\n", side, side);
    uint8_t *row = malloc((size_t)side * 2);
    int bad = !row;
    for (int r = 0; r < side && !bad; r++) {
        double y = ((double)(side - 1 - r) + 0.5) / grid; /* row 0 north */
        for (int i = 0; i < side; i++) {
            double x = ((double)i + 0.5) / grid;
            double z = 2000 + 800 * sin(37 * x) * cos(23 * y) + 300 * sin(211 * x + 97 * y);
            unsigned v = (unsigned)lround(z);
            row[2 * i] = (uint8_t)(v >> 8);
            row[2 * i + 1] = (uint8_t)(v & 255);
        }
        bad = fwrite(row, 2, (size_t)side, f) != (size_t)side;
    }
    free(row);
    return fclose(f) || bad ? -1 : 0;
}

int test_corrupt_fine_levels(const char *fname)
{
    size_t n;
    uint8_t *d = test_read_file(fname, &n);
    if (!d)
        return -1;
    pack_info pi;
    vf_err e;
    if (pack_read_header(d, n, n, &pi, &e) != VF_OK) {
        free(d);
        return -1;
    }
    uint64_t end = pi.data_offset + (uint64_t)pi.first[pi.levels - 1] * pi.record_bytes;
    for (uint64_t o = pi.data_offset; o < end; o += 7)
        d[o] ^= 0x5a;
    FILE *f = fopen(fname, "wb");
    int bad = !f || fwrite(d, 1, n, f) != n;
    if (f && fclose(f))
        bad = 1;
    free(d);
    return bad ? -1 : 0;
}

void test_rolling_tile(void *user, const pack_info *p, unsigned l, uint32_t tx, uint32_t ty,
                       float *h, uint8_t *rgb)
{
    (void)user;
    uint32_t S = p->side;
    for (uint32_t r = 0; r < S; r++)
        for (uint32_t c = 0; c < S; c++) {
            int64_t i, js;
            size_t o = (size_t)r * S + c;
            if (!pack_rec_post(p, l, tx, ty, r, c, &i, &js)) {
                h[o] = NAN;
                memset(rgb + 3 * o, 0, 3);
                continue;
            }
            double x = ((double)i + 0.5) * (1 << l) * 10, y = ((double)js + 0.5) * (1 << l) * 10;
            double z = 400 + 300 * sin(x * 1.1e-4) * cos(y * 0.9e-4) +
                       120 * sin(x * 7e-4 + 1) * sin(y * 6e-4) + 30 * cos(x * 3e-3) * sin(y * 2.7e-3);
            h[o] = (float)z;
            double g = (z - 100) / 700;
            rgb[3 * o] = (uint8_t)(70 + 120 * g);
            rgb[3 * o + 1] = (uint8_t)(110 + 60 * g);
            rgb[3 * o + 2] = (uint8_t)(50 + 90 * g);
        }
}

int test_cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

double test_median(double *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, test_cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double test_quantile(double *v, int n, double q)
{
    qsort(v, (size_t)n, sizeof *v, test_cmp_double);
    return v[(int)((n - 1) * q)];
}

double test_load_avg(void)
{
    double l = -1;
    FILE *f = fopen("/proc/loadavg", "r");
    if (f) {
        if (fscanf(f, "%lf", &l) != 1)
            l = -1;
        fclose(f);
    }
    return l;
}

vf_status test_default_path(arena *a, double width_m, double height_m, double hmax,
                            struct path *p, vf_err *e)
{
    plat_file pf;
    vf_status s = plat_file_map("assets/default.path", &pf, e);
    if (s != VF_OK)
        return s;
    s = path_parse(a, (const char *)pf.data, pf.size, p, e);
    if (s == VF_OK)
        s = path_resolve(a, p, width_m, height_m, hmax, e);
    plat_file_unmap(&pf);
    return s;
}

int test_run_suite(struct Suite *s)
{
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? 1 : 0;
}

void test_print_file(const char *fname)
{
    FILE *in = fopen(fname, "r");
    char line[1024];
    while (in && fgets(line, sizeof line, in))
        fputs(line, stdout);
    if (in)
        fclose(in);
}

void test_luma_stats(const uint8_t *y, size_t n, double *mean, double *var)
{
    double sum = 0, sum2 = 0;
    for (size_t i = 0; i < n; i++) {
        sum += y[i];
        sum2 += (double)y[i] * y[i];
    }
    *mean = sum / (double)n;
    *var = sum2 / (double)n - *mean * *mean;
}
