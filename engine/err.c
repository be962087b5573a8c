/* err — status names and the message-carrying vf_err. */
#include "err.h"

#include <stdarg.h>
#include <stdio.h>

static const char *const status_names[VF_STATUS_COUNT] = {
    [VF_OK] = "ok",
    [VF_ERR_NOMEM] = "out of arena memory",
    [VF_ERR_INVALID] = "invalid argument",
    [VF_ERR_FORMAT] = "malformed data",
    [VF_ERR_UNSUPPORTED] = "unsupported feature",
    [VF_ERR_IO] = "input/output error",
    [VF_ERR_RANGE] = "value out of range",
    [VF_ERR_BUSY] = "no free slot",
    [VF_ERR_NOT_FOUND] = "not found",
    [VF_ERR_SYSTEM] = "system error",
};

const char *vf_status_str(vf_status s)
{
    if ((unsigned)s >= VF_STATUS_COUNT)
        return "unknown status";
    return status_names[s];
}

vf_status err_set(vf_err *e, vf_status code, const char *fmt, ...)
{
    if (e) {
        va_list ap;
        va_start(ap, fmt);
        e->code = code;
        vsnprintf(e->msg, sizeof e->msg, fmt, ap);
        va_end(ap);
    }
    return code;
}

void err_clear(vf_err *e)
{
    if (e) {
        e->code = VF_OK;
        e->msg[0] = '\0';
    }
}
