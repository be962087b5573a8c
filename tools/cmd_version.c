/* cmd_version — `vfly version`: prints the version. */
#include <stdio.h>

#include "cli.h"

int cmd_version(int argc, char **argv);

#define USAGE "usage: vfly version"

int cmd_version(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    if (argc > 1)
        return cli_usage_error(USAGE, "version: unexpected argument '%s'", argv[1]);
    puts("vfly 0.1");
    return 0;
}
