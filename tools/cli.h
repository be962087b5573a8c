/* cli — the vfly subcommands and the helpers they share.
 *
 * Each subcommand is `int cmd_NAME(int argc, char **argv)` in
 * tools/cmd_NAME.c, where argv[0] is the subcommand's name. It returns the
 * process exit status (0 ok, 1 failure, 2 usage). Failures print exactly one
 * line `vfly: FILE: what is wrong` (or `vfly: what is wrong`) on stderr, via
 * cli_fail. Register new commands in the table in tools/cli.c. */
#ifndef VF_CLI_H
#define VF_CLI_H

#include <stddef.h>

#include "err.h"

typedef int (*cli_cmd_fn)(int argc, char **argv);

/* One registered subcommand: its name, its function, and the line
 * `vfly help` prints beside it. */
typedef struct cli_command {
    const char *name;
    cli_cmd_fn fn;
    const char *summary;
} cli_command;

/* The subcommands in `vfly help` order, ended by an entry whose name is NULL. */
extern const cli_command cli_commands[];

/* The command called name, or NULL. */
const cli_command *cli_find_command(const char *name);

/* vfly's main: argv[0] is the program, argv[1] the subcommand. `vfly help`,
 * `--help` or `-h` print the command list on stdout (exit 0); `vfly help
 * NAME` (or --help/-h NAME) prints NAME's --help; an unknown NAME exits 2. */
int cli_main(int argc, char **argv);

/* A command's --help. Every command starts with
 *     if (cli_help(argc, argv, USAGE))
 *         return 0;
 * before it parses anything, where USAGE is its one usage string
 * ("usage: vfly NAME ...", a synopsis of every option on one line), the same
 * string its usage errors print. When any of argv[1..argc-1] is exactly
 * "--help" or "-h", wherever it stands (first, after other options, even in
 * an option's value position), it prints usage and the command's summary
 * from cli_commands on stdout and returns 1; else it returns 0. Only whole
 * arguments count: "--help=x" or "-hx" are not help; a file named -h is
 * given as ./-h. `vfly help NAME` runs the command with argv {NAME, "--help"}. */
int cli_help(int argc, char **argv, const char *usage);

/* Prints "vfly: MSG" (printf-style) on stderr; returns 1. */
int cli_fail(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

/* Prints "vfly: " + e->msg; returns 1. */
int cli_fail_err(const vf_err *e);

/* The usage-error exit: prints "vfly: MSG" (printf-style) and then usage
 * (when not NULL) on stderr; returns 2. */
int cli_usage_error(const char *usage, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* --threads N counts threads in all, the calling thread included (as make
 * -j, ffmpeg -threads and OpenMP do): N in 1..256, or "auto" = every CPU.
 * cli_parse_threads returns N, or -1 when s is malformed (prints nothing). */
int cli_parse_threads(const char *s);

/* Parses command cmd's --threads value into the engine's count of workers
 * besides the caller (N - 1). Returns 0, or a usage error (2, printed). */
int cli_threads_opt(const char *cmd, const char *usage, const char *s, int *workers);

/* The default: every CPU in all, i.e. plat_cpu_count() - 1 workers. */
int cli_default_workers(void);

/* Checks a --raw / --color-raw layout SPEC at parse time; 0, or a usage
 * error (2, printed as "vfly: CMD: OPT: reason" plus the usage). */
int cli_raw_opt(const char *cmd, const char *usage, const char *opt, const char *spec);

/* Parses a pack's --tile for command cmd: the whole string, a power of two
 * in PACK_MIN_TILE..PACK_MAX_TILE (8..1024). Returns 0, or prints
 * "vfly: CMD: --tile expects ..." and returns 2 (a usage error). */
int cli_parse_tile(const char *cmd, const char *s, unsigned *out);

/* Parses "WxH" (both in [1, max]); returns 0 on success. */
int cli_parse_size(const char *s, int max, int *w, int *h);

/* Parses "X,Y,Z" into three doubles; returns 0 on success (finite only). */
int cli_parse_vec3(const char *s, double out[3]);

/* Finds a bundled file or folder by its path in the source tree (e.g.
 * "assets/default.path", "tests/data"), wherever vfly runs from: beside the
 * executable's folder (build/vfly in a checkout), in PREFIX/share/vfly for
 * "assets/..." (an installed vfly: PREFIX/bin/vfly, then the datadir it was
 * built for), then in the working directory. Writes the path found to buf
 * and returns buf, or NULL when no candidate is readable. */
const char *cli_find_resource(const char *rel, char *buf, size_t cap);

/* The bundled file rel (an "assets/..." path) wherever it is installed, in
 * buf (PATH_MAX bytes); rel itself when none is found, so the error names it. */
const char *cli_bundled(const char *rel, char *buf);

/* Starts a tool arena of `bytes` (reserved lazily by the platform: pages
 * are only committed when touched, so generous sizes cost nothing).
 * Returns 0, or prints "vfly: cannot reserve ..." and returns 1. */
struct arena;
int cli_arena_init(struct arena *a, size_t bytes, const char *name);

/* Tests only: every tool arena cli_arena_init starts from now on shares the
 * countdown f (arena_fault_arm), so a fault loop reaches the commands' own
 * arenas and the sub-arenas carved from them; NULL turns it off. */
struct arena_fault;
void cli_arena_fault(struct arena_fault *f);
void cli_arena_release(struct arena *a);

/* Tool arena sizing. A command plans its arena from its input before it
 * reserves it: CLI_ARENA_BASE, plus per_post bytes for each post of its
 * inputs (cli_input_posts; CLI_ARENA_PER_POST to read them, more when it
 * voxelizes them), plus what its own output needs (extra: an image's
 * pixels, a volume, a pack's tile scratch). $VF_TOOL_ARENA_MB replaces the
 * plan. When the plan cannot be reserved, cli_arena_init prints "vfly:
 * NAME: needs N MiB of memory, could reserve M MiB"; when an arena runs out
 * mid-way, cli_fail adds what the command had in all. With
 * $VF_ARENA_REPORT set, cli_arena_release prints "memory: NAME planned N
 * MiB, used K KiB" on stderr. */
#define CLI_ARENA_BASE ((size_t)64 << 20)
#define CLI_ARENA_PER_POST ((size_t)64)   /* read and convert a raster */
#define CLI_ARENA_VOXEL_POST ((size_t)160) /* ... and voxelize it (render, voxelize) */
#define CLI_ARENA_PER_PIXEL ((size_t)64)  /* an output image's pixel: buffers, sweep */
#define CLI_ARENA_PACK_PER_POST ((size_t)128) /* a pack worker's scratch per tile post */

/* An upper bound on the posts (samples, all bands) of the raster at path:
 * its size on disk, or its header's width x height x bands when larger
 * (PNG, or anything GDAL reads); 0 when path is not a readable file or is
 * a pack (streamed by tiles in the engine's arena, never read whole). */
size_t cli_input_posts(const char *path);

/* The plan for a command reading the n rasters paths (NULL entries and
 * missing files count nothing) at per_post bytes a post, plus extra. */
size_t cli_arena_plan(const char *const *paths, int n, size_t per_post, size_t extra);

/* The pack builder's scratch for threads workers on tiles of side tile. */
size_t cli_pack_scratch_bytes(unsigned tile, int threads);

#endif
