/* err — a status code plus a message, filled by the function that failed.
 * Callers own the vf_err; no global error state. */
#ifndef VF_ERR_H
#define VF_ERR_H

#include "vfly.h"

#define VF_ERR_MSG 256

typedef struct vf_err {
    vf_status code;
    char msg[VF_ERR_MSG];
} vf_err;

/* Records code and a printf-style message in e (e may be NULL); returns code,
 * so a failing function can `return err_set(e, VF_ERR_FORMAT, "...")`. */
vf_status err_set(vf_err *e, vf_status code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Clears e to VF_OK with an empty message. */
void err_clear(vf_err *e);

#endif
