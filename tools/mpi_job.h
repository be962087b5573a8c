/* mpi_job — the multi-process side of `vfly movie` and `vfly pack` (Open MPI).
 *
 * Compiled with MPI where the Makefile finds it (VF_HAVE_MPI; tools/ only,
 * never the engine). A job is a one-process job unless the binary was built
 * with MPI and runs under mpirun (OMPI_COMM_WORLD_SIZE in the environment):
 * only then is MPI initialised, so plain runs stay MPI-free. Without MPI
 * every call below is the one-process equivalent (rank 0 of 1, POSIX
 * positioned writes).
 *
 * Output: every rank writes its parts of one file at their offsets
 * (MPI_File_write_at, serialised within a rank so threads may call it);
 * the file lives under a temporary name that is the same on every rank
 * (rank 0's pid) and rank 0 renames it into place after a barrier.
 * Failure: the failing rank prints its `vfly:` line, removes the temporary
 * file and calls MPI_Abort, which ends every rank; nothing is left at the
 * destination. */
#ifndef VF_MPI_JOB_H
#define VF_MPI_JOB_H

#include <stddef.h>
#include <stdint.h>

#include "err.h"

typedef struct mpi_job {
    int rank, size;
    int active; /* 1: MPI initialised (under mpirun) */
} mpi_job;

/* 1 when this binary was built with MPI. */
int mpi_job_built(void);

/* Starts the job (MPI_Init_thread under mpirun). Returns 0, or prints a
 * `vfly:` line and returns 1 (mpirun without MPI in the build). */
int mpi_job_begin(mpi_job *j, const char *cmd);

/* MPI_Finalize when active. */
void mpi_job_end(mpi_job *j);

/* After the failing rank printed its line: removes tmp (may be NULL) and,
 * when active, aborts the whole job (does not return). Returns rc otherwise. */
int mpi_job_fail(mpi_job *j, const char *tmp, int rc);

/* Combines v[0..n) over the ranks in place: the first nmin by minimum, the
 * rest by maximum. A no-op for one process. */
vf_status mpi_job_minmax(void *job, double *v, int nmin, int n, vf_err *e);

/* Rank 0's value of v on every rank. */
long mpi_job_bcast_long(mpi_job *j, long v);

/* Waits for every rank. */
void mpi_job_barrier(mpi_job *j);

/* One output file written by every rank at its offsets. */
typedef struct mpi_out {
    mpi_job *job;
    int fd;    /* one process */
    void *fh;  /* MPI_File (heap, owned) */
    char tmp[4200];
    const char *dest;
    int in_place; /* one process writing a device (/dev/null) directly: no
                     temporary, no rename (tmp is then never created) */
} mpi_out;

/* Collective: creates dest's temporary file (dest.tmp.PID, truncated),
 * after removing the temporaries of killed earlier runs to dest. One
 * process writes a character device (/dev/null) in place instead. */
vf_status mpi_out_open(mpi_job *j, mpi_out *o, const char *dest, vf_err *e);

/* Writes len bytes at off (any rank; thread safe). A packer_write_fn. */
vf_status mpi_out_write_at(void *out, uint64_t off, const void *buf, size_t len, vf_err *e);

/* Collective: syncs and closes; commit = 1 renames the file into place on
 * rank 0 (after every rank closed), 0 removes it. */
vf_status mpi_out_close(mpi_out *o, int commit, vf_err *e);

#endif
