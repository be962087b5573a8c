/* cmd_version — `vfly version`: prints the version. */
#include <stdio.h>

#include "cli.h"

int cmd_version(int argc, char **argv);

int cmd_version(int argc, char **argv)
{
    (void)argc;
    (void)argv;
    puts("vfly 0.1");
    return 0;
}
