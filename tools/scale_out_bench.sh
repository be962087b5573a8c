#!/bin/sh
# Re-measures docs/scale-out.md's rank table: `vfly pack` of a generated
# 2048^2 terrain (without and with `--ready` records) and `vfly movie` (1280x720 `reference`, 48 frames of the
# bundled flight, streamed) at 1, 2 and 3 MPI ranks of 1 thread each and at
# 1 rank of 2 threads, interleaved REPS times. Each rank's CPU time is taken
# apart (/usr/bin/time per rank), so a shared machine still gives the
# dedicated-core estimate: the job's time with a core per rank is about the
# slowest rank's CPU time. Prints one CSV line per run:
#   job,ranks,threads,rep,wall_s,cpu_total_s,cpu_max_rank_s
#   sh tools/scale_out_bench.sh [BUILD_DIR] [REPS]
b=${1:-build}; reps=${2:-3}; d=${TMPDIR:-/tmp}/vfly-scale.$$
mkdir -p "$d" || exit 1
trap 'rm -rf "$d"' EXIT
# 2048^2 16-bit PGM, 1 m posts: hills of ~100 m
python3 - "$d/t.pgm" <<'PY' || exit 1
import math, struct, sys
n = 2048
rows = []
for y in range(n):
    rows.append(struct.pack('>%dH' % n, *[int(1000 + 40 * math.sin(x / 37) * math.cos(y / 53)
                                          + 12 * math.sin(x / 7 + y / 11)) for x in range(n)]))
open(sys.argv[1], 'wb').write(b'P5\n%d %d\n65535\n' % (n, n) + b''.join(rows))
PY
# idle ranks yield instead of spinning in the closing collectives
OMPI_MCA_mpi_yield_when_idle=1; export OMPI_MCA_mpi_yield_when_idle
mpi="mpirun --allow-run-as-root --oversubscribe"
movie="movie --size 1280x720 --frames 48 --quality reference --resident off"
echo "job,ranks,threads,rep,wall_s,cpu_total_s,cpu_max_rank_s"
for r in $(seq 1 "$reps"); do
    for cfg in "1 1" "2 1" "3 1" "1 2"; do
        set -- $cfg
        np=$1; th=$2
        for job in pack pack_ready movie; do
            case $job in
            pack) args="pack $d/t.pgm --out $d/t$np.vfp" ;;
            pack_ready) args="pack $d/t.pgm --ready --out $d/r$np.vfp" ;;
            *) args="$movie --out $d/m$np.y4m" ;;
            esac
            rm -f "$d"/cpu.*
            cmd="/usr/bin/time -f '%U %S' -o $d/cpu.\${OMPI_COMM_WORLD_RANK:-0} $b/vfly $args --threads $th"
            t0=$(date +%s.%N)
            if [ "$np" = 1 ]; then sh -c "$cmd" >/dev/null 2>"$d/err"; else $mpi -np "$np" sh -c "$cmd" >/dev/null 2>"$d/err"; fi ||
                { cat "$d/err" >&2; exit 1; }
            t1=$(date +%s.%N)
            tot=$(cat "$d"/cpu.* | awk '{s += $1 + $2} END {printf "%.3f", s}')
            mx=$(cat "$d"/cpu.* | awk '{c = $1 + $2; if (c > m) m = c} END {printf "%.3f", m}')
            echo "$job,$np,$th,$r,$(echo "$t1 - $t0" | bc | sed 's/^\./0./'),$tot,$mx"
        done
    done
done
cmp -s "$d/t1.vfp" "$d/t2.vfp" && cmp -s "$d/t1.vfp" "$d/t3.vfp" && echo "# pack bytes equal at 1-3 ranks" || echo "# PACK BYTES DIFFER"
cmp -s "$d/r1.vfp" "$d/r2.vfp" && cmp -s "$d/r1.vfp" "$d/r3.vfp" && echo "# ready pack bytes equal at 1-3 ranks" || echo "# READY PACK BYTES DIFFER"
cmp -s "$d/m1.y4m" "$d/m2.y4m" && cmp -s "$d/m1.y4m" "$d/m3.y4m" && echo "# movie bytes equal at 1-3 ranks" || echo "# MOVIE BYTES DIFFER"
