/* sysinfo — the one fact the engine asks of the machine at start: how many
 * cores it has, to size the default pool. Called only from vf_engine_create. */
#include <unistd.h>

#include "engine_internal.h"

int engine_default_threads(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    if (n < 2)
        return 0;
    return n > 257 ? 256 : (int)n - 1;
}
