/* vfly — the command-line front end: one binary, one subcommand per task.
 * Each subcommand lives in tools/cmd_NAME.c and is registered in the table
 * in tools/cli.c (see cli.h), where the tests can reach it too. */
#include "cli.h"

int main(int argc, char **argv)
{
    return cli_main(argc, argv);
}
