/* mpi_job — see mpi_job.h. */
#include "mpi_job.h"

#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "cli.h"
#include "plat.h"

#ifdef VF_HAVE_MPI
#include <mpi.h>
#endif

/* One MPI call at a time within a process (MPI_THREAD_SERIALIZED). */
static pthread_mutex_t mpi_mu = PTHREAD_MUTEX_INITIALIZER;

int mpi_job_built(void)
{
#ifdef VF_HAVE_MPI
    return 1;
#else
    return 0;
#endif
}

int mpi_job_begin(mpi_job *j, const char *cmd)
{
    memset(j, 0, sizeof *j);
    j->size = 1;
    const char *ws = getenv("OMPI_COMM_WORLD_SIZE");
    if (!ws || !*ws)
        return 0;
#ifdef VF_HAVE_MPI
    int provided = 0;
    if (MPI_Init_thread(NULL, NULL, MPI_THREAD_SERIALIZED, &provided) != MPI_SUCCESS)
        return cli_fail("%s: MPI_Init failed", cmd);
    if (provided < MPI_THREAD_SERIALIZED) {
        cli_fail("%s: this MPI does not offer MPI_THREAD_SERIALIZED", cmd);
        MPI_Abort(MPI_COMM_WORLD, 1);
    }
    MPI_Comm_rank(MPI_COMM_WORLD, &j->rank);
    MPI_Comm_size(MPI_COMM_WORLD, &j->size);
    j->active = 1;
    return 0;
#else
    if (atoi(ws) > 1)
        return cli_fail("%s: running under mpirun (%s processes) but this vfly was built "
                        "without MPI; install libopenmpi-dev and rebuild",
                        cmd, ws);
    return 0;
#endif
}

void mpi_job_end(mpi_job *j)
{
#ifdef VF_HAVE_MPI
    if (j->active) {
        MPI_Finalize();
        j->active = 0;
    }
#else
    (void)j;
#endif
}

int mpi_job_fail(mpi_job *j, const char *tmp, int rc)
{
    if (tmp && *tmp)
        unlink(tmp);
#ifdef VF_HAVE_MPI
    if (j->active) {
        fflush(stdout);
        fflush(stderr);
        MPI_Abort(MPI_COMM_WORLD, rc ? rc : 1);
    }
#else
    (void)j;
#endif
    return rc;
}

vf_status mpi_job_minmax(void *job, double *v, int nmin, int n, vf_err *e)
{
    mpi_job *j = job;
    (void)e;
#ifdef VF_HAVE_MPI
    if (j && j->active) {
        pthread_mutex_lock(&mpi_mu);
        int r = MPI_SUCCESS;
        if (nmin > 0)
            r = MPI_Allreduce(MPI_IN_PLACE, v, nmin, MPI_DOUBLE, MPI_MIN, MPI_COMM_WORLD);
        if (r == MPI_SUCCESS && n > nmin)
            r = MPI_Allreduce(MPI_IN_PLACE, v + nmin, n - nmin, MPI_DOUBLE, MPI_MAX,
                              MPI_COMM_WORLD);
        pthread_mutex_unlock(&mpi_mu);
        if (r != MPI_SUCCESS)
            return err_set(e, VF_ERR_SYSTEM, "MPI_Allreduce failed");
    }
#else
    (void)j;
    (void)v;
    (void)nmin;
    (void)n;
#endif
    return VF_OK;
}

long mpi_job_bcast_long(mpi_job *j, long v)
{
#ifdef VF_HAVE_MPI
    if (j->active) {
        pthread_mutex_lock(&mpi_mu);
        MPI_Bcast(&v, 1, MPI_LONG, 0, MPI_COMM_WORLD);
        pthread_mutex_unlock(&mpi_mu);
    }
#else
    (void)j;
#endif
    return v;
}

void mpi_job_barrier(mpi_job *j)
{
#ifdef VF_HAVE_MPI
    if (j->active) {
        pthread_mutex_lock(&mpi_mu);
        MPI_Barrier(MPI_COMM_WORLD);
        pthread_mutex_unlock(&mpi_mu);
    }
#else
    (void)j;
#endif
}

vf_status mpi_out_open(mpi_job *j, mpi_out *o, const char *dest, vf_err *e)
{
    memset(o, 0, sizeof *o);
    o->job = j;
    o->fd = -1;
    o->dest = dest;
    long pid = mpi_job_bcast_long(j, (long)getpid());
    snprintf(o->tmp, sizeof o->tmp, "%s.tmp.%ld", dest, pid);
    struct stat st;
    if (!j->active && stat(dest, &st) == 0 && S_ISCHR(st.st_mode)) {
        o->fd = open(dest, O_WRONLY | O_CLOEXEC);
        if (o->fd < 0)
            return err_set(e, VF_ERR_IO, "%s: %s", dest, strerror(errno));
        o->in_place = 1;
        return VF_OK;
    }
    if (j->rank == 0)
        plat_remove_stale_tmp(dest);
#ifdef VF_HAVE_MPI
    if (j->active) {
        MPI_File *fh = malloc(sizeof *fh);
        if (!fh)
            return err_set(e, VF_ERR_NOMEM, "%s: out of memory", dest);
        pthread_mutex_lock(&mpi_mu);
        int r = MPI_File_open(MPI_COMM_WORLD, o->tmp, MPI_MODE_CREATE | MPI_MODE_WRONLY,
                              MPI_INFO_NULL, fh);
        if (r == MPI_SUCCESS)
            r = MPI_File_set_size(*fh, 0); /* collective: a stale file of the same name */
        pthread_mutex_unlock(&mpi_mu);
        if (r != MPI_SUCCESS) {
            char msg[MPI_MAX_ERROR_STRING];
            int len = 0;
            MPI_Error_string(r, msg, &len);
            free(fh);
            return err_set(e, VF_ERR_IO, "%s: cannot create (MPI-IO: %.*s)", dest, len, msg);
        }
        o->fh = fh;
        return VF_OK;
    }
#endif
    o->fd = open(o->tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (o->fd < 0)
        return err_set(e, VF_ERR_IO, "%s: %s", dest, strerror(errno));
    return VF_OK;
}

vf_status mpi_out_write_at(void *out, uint64_t off, const void *buf, size_t len, vf_err *e)
{
    mpi_out *o = out;
    const uint8_t *p = buf;
#ifdef VF_HAVE_MPI
    if (o->fh) {
        while (len) {
            int n = len > (1u << 30) ? (1 << 30) : (int)len;
            MPI_Status st;
            pthread_mutex_lock(&mpi_mu);
            int r = MPI_File_write_at(*(MPI_File *)o->fh, (MPI_Offset)off, p, n, MPI_BYTE, &st);
            pthread_mutex_unlock(&mpi_mu);
            if (r != MPI_SUCCESS)
                return err_set(e, VF_ERR_IO, "%s: MPI_File_write_at failed", o->dest);
            p += n;
            len -= (size_t)n;
            off += (uint64_t)n;
        }
        return VF_OK;
    }
#endif
    while (len) {
        ssize_t n = pwrite(o->fd, p, len, (off_t)off);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0)
            return err_set(e, VF_ERR_IO, "%s: write failed: %s", o->dest,
                           n < 0 ? strerror(errno) : "disk full");
        p += n;
        len -= (size_t)n;
        off += (uint64_t)n;
    }
    return VF_OK;
}

vf_status mpi_out_close(mpi_out *o, int commit, vf_err *e)
{
    vf_status s = VF_OK;
#ifdef VF_HAVE_MPI
    if (o->fh) {
        MPI_File *fh = o->fh;
        pthread_mutex_lock(&mpi_mu);
        int r = commit ? MPI_File_sync(*fh) : MPI_SUCCESS;
        int r2 = MPI_File_close(fh);
        pthread_mutex_unlock(&mpi_mu);
        free(fh);
        o->fh = NULL;
        int ok = r == MPI_SUCCESS && r2 == MPI_SUCCESS;
        pthread_mutex_lock(&mpi_mu);
        MPI_Allreduce(MPI_IN_PLACE, &ok, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
        pthread_mutex_unlock(&mpi_mu);
        if (!ok && commit)
            s = err_set(e, VF_ERR_IO, "%s: MPI-IO sync/close failed", o->dest);
        long moved = 1;
        if (o->job->rank == 0) {
            if (commit && s == VF_OK && rename(o->tmp, o->dest) != 0) {
                s = err_set(e, VF_ERR_IO, "%s: rename: %s", o->dest, strerror(errno));
                moved = 0;
            }
            if (!commit || s != VF_OK)
                unlink(o->tmp);
        }
        moved = mpi_job_bcast_long(o->job, moved);
        if (s == VF_OK && commit && !moved)
            s = err_set(e, VF_ERR_IO, "%s: rank 0 could not rename the output", o->dest);
        return s;
    }
#endif
    if (o->fd >= 0 && o->in_place) {
        if (close(o->fd) != 0 && commit)
            s = err_set(e, VF_ERR_IO, "%s: close: %s", o->dest, strerror(errno));
        o->fd = -1;
        return s;
    }
    if (o->fd >= 0) {
        if (commit && fsync(o->fd) != 0)
            s = err_set(e, VF_ERR_IO, "%s: fsync: %s", o->dest, strerror(errno));
        if (close(o->fd) != 0 && s == VF_OK && commit)
            s = err_set(e, VF_ERR_IO, "%s: close: %s", o->dest, strerror(errno));
        o->fd = -1;
        if (commit && s == VF_OK && rename(o->tmp, o->dest) != 0)
            s = err_set(e, VF_ERR_IO, "%s: rename: %s", o->dest, strerror(errno));
        if (!commit || s != VF_OK)
            unlink(o->tmp);
    }
    return s;
}
