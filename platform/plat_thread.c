/* plat_thread — thread priority hints (see plat_thread.h). On Linux the nice
 * value is per thread (setpriority on the thread id), so this lowers only the
 * calling thread; elsewhere it is a no-op that reports failure. */
#include "plat_thread.h"

#if defined(__linux__)
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

int plat_thread_background(void)
{
    pid_t tid = (pid_t)syscall(SYS_gettid);
    return setpriority(PRIO_PROCESS, (id_t)tid, 19) == 0 ? 0 : -1;
}
#else
int plat_thread_background(void)
{
    return -1;
}
#endif
