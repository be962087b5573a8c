#!/bin/sh
# Runs each libFuzzer target over its seed corpus (tests/corpus/NAME/ plus the
# fixtures it lists); with SECONDS > 0 it also fuzzes for that long.
secs=$1; shift
for f in "$@"; do
    name=$(basename "$f")
    corpus=tests/corpus/${name#fuzz_}
    mkdir -p "out/fuzz/$name"
    if [ "$secs" -gt 0 ]; then
        "$f" -max_total_time="$secs" -rss_limit_mb=2048 "out/fuzz/$name" "$corpus" || exit 1
    else
        "$f" -runs=0 -rss_limit_mb=2048 "$corpus" || exit 1
    fi
done
