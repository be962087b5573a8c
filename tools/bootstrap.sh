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
# Open MPI for `mpirun -np N vfly movie|pack` (optional at build; docs/scale-out.md)
have_pc ompi-c || need="$need libopenmpi-dev"
have_cmd mpirun || need="$need openmpi-bin"

if [ -z "$need" ]; then
    [ $quiet -eq 1 ] || echo "bootstrap: everything is installed"
    exit 0
fi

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
