/* vfly — the command-line front end: one binary, one subcommand per task.
 * Each subcommand lives in tools/cmd_NAME.c (see cli.h). */
#include <stdio.h>
#include <string.h>

#include "cli.h"

/* Subcommands: add one line per tools/cmd_NAME.c. */
int cmd_version(int argc, char **argv);
int cmd_info(int argc, char **argv);
int cmd_probe(int argc, char **argv);
int cmd_format(int argc, char **argv);
int cmd_model(int argc, char **argv);
int cmd_bench(int argc, char **argv);
int cmd_voxelize_grid(int argc, char **argv);
int cmd_voxelize(int argc, char **argv);
int cmd_render(int argc, char **argv);
int cmd_pack(int argc, char **argv);
int cmd_fly(int argc, char **argv);

static const struct {
    const char *name;
    cli_cmd_fn fn;
    const char *help;
} commands[] = {
    {"version", cmd_version, "print the version"},
    {"pack", cmd_pack, "build a streamable terrain pack (.vfp): tiles at every LOD + index"},
    {"fly", cmd_fly, "fixed-rate flythrough: streaming, frame budget, window or --dump"},
    {"info", cmd_info, "describe a terrain file: size, type, statistics, georeference"},
    {"probe", cmd_probe, "print samples at COL ROW points of a terrain file"},
    {"format", cmd_format, "split terrain into elev/r/g/b SGI RGB components"},
    {"model", cmd_model, "fit Green/Tom/Amdahl/Gustafson models to a bench CSV"},
    {"bench", cmd_bench, "re-measure the report's Tables 2.1-2.3 (VTM, VTR, CVA vs threads)"},
    {"voxelize", cmd_voxelize, "voxelize terrain (+ colour) into SLC/TEX tiles and a scene (vtm)"},
    {"voxelize-grid", cmd_voxelize_grid, "voxelize a VTK unstructured grid into an SLC (cva)"},
    {"render", cmd_render, "render one frame of a terrain or scene file (vtr)"},
};

int cmd_version(int argc, char **argv)
{
    (void)argc;
    (void)argv;
    puts("vfly 0.1");
    return 0;
}

static int usage(FILE *to)
{
    fputs("usage: vfly COMMAND [ARGS]\n\ncommands:\n", to);
    for (size_t i = 0; i < sizeof commands / sizeof commands[0]; i++)
        fprintf(to, "  %-14s %s\n", commands[i].name, commands[i].help);
    fputs("\nEvery command that computes takes --threads N; see docs/.\n", to);
    return to == stderr ? 2 : 0;
}

int main(int argc, char **argv)
{
    if (argc < 2)
        return usage(stderr);
    if (!strcmp(argv[1], "-h") || !strcmp(argv[1], "--help") || !strcmp(argv[1], "help"))
        return usage(stdout);
    for (size_t i = 0; i < sizeof commands / sizeof commands[0]; i++)
        if (!strcmp(argv[1], commands[i].name))
            return commands[i].fn(argc - 1, argv + 1);
    cli_fail("unknown command '%s' (try 'vfly help')", argv[1]);
    return 2;
}
