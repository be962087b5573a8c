/* testutil — allocation counter (link-time wrap) and fixture helpers. */
#include "testutil.h"

#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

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

uint8_t *test_read_file(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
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
