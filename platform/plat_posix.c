/* plat_posix — files, memory, clock and CPU count on POSIX systems.
 *
 * Files are mapped read-only; callers parse from the mapping with explicit
 * bounds. Writes go to a temporary file beside the target and are renamed
 * into place, so a failure never leaves a half-written file. */
#include "plat.h"

#include <dirent.h>
#include <errno.h>
#include <stdatomic.h>
#include <fcntl.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

uint64_t plat_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

double plat_process_age_s(void)
{
    /* field 22 of /proc/self/stat (after the ')' closing the name): the
     * start in clock ticks after boot, on CLOCK_BOOTTIME's scale */
    char buf[1024];
    int fd = open("/proc/self/stat", O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return -1;
    ssize_t n = read(fd, buf, sizeof buf - 1);
    close(fd);
    if (n <= 0)
        return -1;
    buf[n] = 0;
    const char *p = strrchr(buf, ')');
    for (int f = 2; p && f < 22; f++) /* p at the space before field f + 1 */
        p = strchr(p + 1, ' ');
    long tck = sysconf(_SC_CLK_TCK);
    struct timespec ts;
    if (!p || tck <= 0 || clock_gettime(CLOCK_BOOTTIME, &ts) != 0)
        return -1;
    char *end;
    unsigned long long start = strtoull(p + 1, &end, 10);
    if (end == p + 1)
        return -1;
    double age = (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec - (double)start / (double)tck;
    return age >= 0 ? age : -1;
}

double plat_thread_cpu_s(void)
{
    struct timespec ts;
    if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0)
        return 0;
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void plat_sleep_until(uint64_t t_ns)
{
    uint64_t now = plat_now_ns();
    if (t_ns <= now)
        return;
    struct timespec ts = {(time_t)((t_ns - now) / 1000000000u), (long)((t_ns - now) % 1000000000u)};
    nanosleep(&ts, NULL);
}

/* The file-fault countdown (plat_fault_arm). Process-wide, as the files
 * are; relaxed atomics: the count is exact only when one thread does I/O,
 * which is how the fault loops run. */
static _Atomic long fault_left, fault_fired;

void plat_fault_arm(long n)
{
    atomic_store_explicit(&fault_fired, 0, memory_order_relaxed);
    atomic_store_explicit(&fault_left, n > 0 ? n : 0, memory_order_relaxed);
}

long plat_fault_fired(void) { return atomic_load_explicit(&fault_fired, memory_order_relaxed); }

static int fault_fires(void)
{
    if (atomic_load_explicit(&fault_left, memory_order_relaxed) <= 0)
        return 0;
    if (atomic_fetch_sub_explicit(&fault_left, 1, memory_order_relaxed) != 1)
        return 0;
    atomic_fetch_add_explicit(&fault_fired, 1, memory_order_relaxed);
    return 1;
}

vf_status plat_file_map(const char *path, plat_file *f, vf_err *e)
{
    memset(f, 0, sizeof *f);
    if (fault_fires())
        return err_set(e, VF_ERR_IO, "%s: injected fault", path);
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return err_set(e, VF_ERR_IO, "%s: %s", path, strerror(errno));
    struct stat st;
    if (fstat(fd, &st) != 0) {
        int en = errno;
        close(fd);
        return err_set(e, VF_ERR_IO, "%s: %s", path, strerror(en));
    }
    if (!S_ISREG(st.st_mode)) {
        close(fd);
        return err_set(e, VF_ERR_IO, "%s: not a regular file", path);
    }
    if (st.st_size == 0) {
        close(fd);
        static const uint8_t empty[1];
        f->data = empty;
        f->size = 0;
        return VF_OK;
    }
    void *m = mmap(NULL, (size_t)st.st_size, PROT_READ, MAP_PRIVATE, fd, 0);
    int en = errno;
    close(fd);
    if (m == MAP_FAILED)
        return err_set(e, VF_ERR_IO, "%s: %s", path, strerror(en));
    f->data = m;
    f->size = (size_t)st.st_size;
    f->priv_map = m;
    f->priv_len = (size_t)st.st_size;
    return VF_OK;
}

void plat_file_unmap(plat_file *f)
{
    if (f->priv_map)
        munmap(f->priv_map, f->priv_len);
    memset(f, 0, sizeof *f);
}

/* Writes all of buf to fd (EINTR retried); 0, or an errno value. */
static int write_fd_all(int fd, const uint8_t *p, size_t left)
{
    while (left > 0) {
        ssize_t w = write(fd, p, left);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0)
            return w < 0 ? errno : EIO;
        p += w;
        left -= (size_t)w;
    }
    return 0;
}

/* Removes PATH.tmp.PID files left by writers that were killed (their PID
 * no longer runs), so a rerun to the same output cleans up after them. */
void plat_remove_stale_tmp(const char *path)
{
    char dir[PATH_MAX];
    const char *slash = strrchr(path, '/');
    const char *base = slash ? slash + 1 : path;
    if (slash) {
        size_t n = (size_t)(slash - path);
        if (n >= sizeof dir)
            return;
        memcpy(dir, path, n);
        dir[n ? n : 1] = '\0';
        if (!n)
            dir[0] = '/';
    } else {
        dir[0] = '.';
        dir[1] = '\0';
    }
    size_t bl = strlen(base);
    DIR *d = opendir(dir);
    if (!d)
        return;
    struct dirent *de;
    while ((de = readdir(d)) != NULL) {
        const char *nm = de->d_name;
        if (strncmp(nm, base, bl) != 0 || strncmp(nm + bl, ".tmp.", 5) != 0)
            continue;
        char *end;
        errno = 0;
        long pid = strtol(nm + bl + 5, &end, 10);
        if (errno || *end || end == nm + bl + 5 || pid <= 0 || pid == (long)getpid())
            continue;
        if (kill((pid_t)pid, 0) == 0 || errno != ESRCH)
            continue; /* still running (or not ours to judge) */
        char full[PATH_MAX];
        if (snprintf(full, sizeof full, "%s/%s", dir, nm) < (int)sizeof full)
            unlink(full);
    }
    closedir(d);
}

vf_status plat_write_atomic(const char *path, const void *buf, size_t len, vf_err *e)
{
    if (fault_fires())
        return err_set(e, VF_ERR_IO, "%s: injected fault", path);
    /* "-" is standard output; a device or a pipe (/dev/null, a FIFO) is
     * written in place: there is no file to replace. */
    struct stat st;
    int is_stdout = !strcmp(path, "-");
    if (is_stdout || (stat(path, &st) == 0 && !S_ISREG(st.st_mode) && !S_ISDIR(st.st_mode))) {
        int fd = is_stdout ? STDOUT_FILENO : open(path, O_WRONLY | O_CLOEXEC);
        if (fd < 0)
            return err_set(e, VF_ERR_IO, "%s: %s", path, strerror(errno));
        int en = write_fd_all(fd, buf, len);
        if (!is_stdout && close(fd) != 0 && !en)
            en = errno;
        if (en)
            return err_set(e, VF_ERR_IO, "%s: %s", is_stdout ? "stdout" : path, strerror(en));
        return VF_OK;
    }
    plat_remove_stale_tmp(path);
    char tmp[PATH_MAX];
    int n = snprintf(tmp, sizeof tmp, "%s.tmp.%ld", path, (long)getpid());
    if (n < 0 || (size_t)n >= sizeof tmp)
        return err_set(e, VF_ERR_INVALID, "%s: path too long", path);
    int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0)
        return err_set(e, VF_ERR_IO, "%s: %s", path, strerror(errno));
    const uint8_t *p = buf;
    size_t left = len;
    while (left > 0) {
        ssize_t w = write(fd, p, left);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0) {
            int en = w < 0 ? errno : EIO;
            close(fd);
            unlink(tmp);
            return err_set(e, VF_ERR_IO, "%s: %s", path, strerror(en));
        }
        p += w;
        left -= (size_t)w;
    }
    if (fsync(fd) != 0 && errno != EINVAL) {
        int en = errno;
        close(fd);
        unlink(tmp);
        return err_set(e, VF_ERR_IO, "%s: %s", path, strerror(en));
    }
    if (close(fd) != 0) {
        int en = errno;
        unlink(tmp);
        return err_set(e, VF_ERR_IO, "%s: %s", path, strerror(en));
    }
    if (rename(tmp, path) != 0) {
        int en = errno;
        unlink(tmp);
        return err_set(e, VF_ERR_IO, "%s: %s", path, strerror(en));
    }
    return VF_OK;
}

vf_status plat_read_at(int fd, uint64_t offset, void *buf, size_t len, vf_err *e)
{
    if (fault_fires())
        return err_set(e, VF_ERR_IO, "read at %llu: injected fault", (unsigned long long)offset);
    uint8_t *p = buf;
    while (len > 0) {
        ssize_t r = pread(fd, p, len, (off_t)offset);
        if (r < 0 && errno == EINTR)
            continue;
        if (r < 0)
            return err_set(e, VF_ERR_IO, "read at %llu: %s", (unsigned long long)offset,
                           strerror(errno));
        if (r == 0)
            return err_set(e, VF_ERR_IO, "short read at %llu: %zu bytes missing",
                           (unsigned long long)offset, len);
        p += r;
        len -= (size_t)r;
        offset += (uint64_t)r;
    }
    return VF_OK;
}

void *plat_mem_reserve(size_t size)
{
    void *p = mmap(NULL, size, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE,
                   -1, 0);
    return p == MAP_FAILED ? NULL : p;
}

void plat_mem_release(void *p, size_t size)
{
    if (p)
        munmap(p, size);
}

int plat_cpu_count(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : (int)n;
}

int plat_exe_dir(char *buf, size_t cap)
{
    if (cap < 2)
        return -1;
    ssize_t n = readlink("/proc/self/exe", buf, cap - 1);
    if (n <= 0 || (size_t)n >= cap - 1)
        return -1;
    buf[n] = '\0';
    char *slash = strrchr(buf, '/');
    if (!slash)
        return -1;
    if (slash == buf)
        slash[1] = '\0';
    else
        *slash = '\0';
    return 0;
}

vf_status plat_mkdir_p(const char *path, vf_err *e)
{
    char buf[PATH_MAX];
    size_t n = strlen(path);
    if (n == 0 || n >= sizeof buf)
        return err_set(e, VF_ERR_INVALID, "%s: bad directory name", path);
    memcpy(buf, path, n + 1);
    for (size_t i = 1; i <= n; i++) {
        if (buf[i] == '/' || buf[i] == '\0') {
            char c = buf[i];
            buf[i] = '\0';
            if (mkdir(buf, 0755) != 0 && errno != EEXIST)
                return err_set(e, VF_ERR_IO, "%s: %s", buf, strerror(errno));
            buf[i] = c;
        }
    }
    struct stat st;
    if (stat(path, &st) != 0 || !S_ISDIR(st.st_mode))
        return err_set(e, VF_ERR_IO, "%s: not a directory", path);
    return VF_OK;
}
