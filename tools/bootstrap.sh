#!/bin/sh
# Installs what the build needs, once. Quiet when everything is present.
# As root it uses apt-get; otherwise it names the exact command to run.
#   sh tools/bootstrap.sh [--quiet]
quiet=0
[ "$1" = "--quiet" ] && quiet=1

# package:probe pairs; the probe is a pkg-config module or a command.
need=""
have_pc() { pkg-config --exists "$1" 2>/dev/null; }
have_cmd() { command -v "$1" >/dev/null 2>&1; }

have_cmd pkg-config || need="$need pkg-config"
have_cmd cc || need="$need gcc"
have_cmd clang || need="$need clang"
have_pc check || need="$need check"
have_pc sdl2 || need="$need libsdl2-dev"
have_pc libpng || need="$need libpng-dev"
# libFuzzer and the sanitizer runtimes for clang (make fuzz, TSan build)
[ -n "$(ls /usr/lib/llvm-*/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a 2>/dev/null)" ] ||
    need="$need libclang-rt-14-dev"
have_cmd Xvfb || need="$need xvfb"
# Optional: GDAL input (GeoTIFF, COG, VRT, ...) and the GDAL tools that
# tests/test_gdal.c runs; Open MPI for `mpirun -np N vfly movie|pack`
# (docs/scale-out.md). Installed as root; without them vfly builds with its
# native readers and without MPI.
opt=""
have_pc gdal || opt="$opt libgdal-dev"
have_cmd gdal_translate || opt="$opt gdal-bin"
have_pc ompi-c || opt="$opt libopenmpi-dev"
have_cmd mpirun || opt="$opt openmpi-bin"

if [ -z "$need$opt" ]; then
    [ $quiet -eq 1 ] || echo "bootstrap: everything is installed"
    exit 0
fi
if [ -z "$need" ] && ! { [ "$(id -u)" = "0" ] && have_cmd apt-get; }; then
    [ $quiet -eq 1 ] || echo "bootstrap: optional, for GDAL input and MPI: sudo apt-get install$opt"
    exit 0
fi
need="$need$opt"

if [ "$(id -u)" = "0" ] && have_cmd apt-get; then
    echo "bootstrap: installing$need"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null 2>&1 || true
    # shellcheck disable=SC2086
    if ! apt-get install -y -qq --no-install-recommends $need >/tmp/vfly-bootstrap.log 2>&1; then
        echo "bootstrap: apt-get install failed; see /tmp/vfly-bootstrap.log" >&2
        tail -n 20 /tmp/vfly-bootstrap.log >&2
        exit 1
    fi
    exit 0
fi

echo "bootstrap: missing packages:$need" >&2
echo "bootstrap: install them with: sudo apt-get install$need" >&2
exit 1
