/* plat_thread — thread priority and placement hints (see plat_thread.h).
 * Linux only; elsewhere each call is a no-op that reports failure. */
#if defined(__linux__)
#define _GNU_SOURCE
#endif
#include "plat_thread.h"

#if defined(__linux__)
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

int plat_thread_background(void)
{
    struct sched_param sp = {0};
    if (pthread_setschedparam(pthread_self(), SCHED_IDLE, &sp) == 0)
        return 0;
    /* the nice value is per thread on Linux: setpriority on the thread id */
    pid_t tid = (pid_t)syscall(SYS_gettid);
    return setpriority(PRIO_PROCESS, (id_t)tid, 19) == 0 ? 0 : -1;
}

int plat_thread_pin(pthread_t th, unsigned slot)
{
    cpu_set_t allowed, one;
    if (sched_getaffinity(0, sizeof allowed, &allowed) != 0)
        return -1;
    int n = CPU_COUNT(&allowed);
    if (n < 1)
        return -1;
    unsigned want = slot % (unsigned)n;
    CPU_ZERO(&one);
    for (int c = 0, k = 0; c < CPU_SETSIZE; c++) {
        if (!CPU_ISSET(c, &allowed))
            continue;
        if ((unsigned)k++ == want) {
            CPU_SET(c, &one);
            break;
        }
    }
    return pthread_setaffinity_np(th, sizeof one, &one) == 0 ? 0 : -1;
}
#else
int plat_thread_background(void)
{
    return -1;
}

int plat_thread_pin(pthread_t th, unsigned slot)
{
    (void)th;
    (void)slot;
    return -1;
}
#endif

int plat_thread_pin_self(unsigned slot) { return plat_thread_pin(pthread_self(), slot); }
