#!/bin/sh
# Runs each Check suite; prints its summary; ends with one closing line.
# usage: run_tests.sh BUILD_DIR SUITE...
build=$1; shift
# suites that run other built programs (tests/test_fly.c: the example
# simulator loop) or write scratch files find this build's folder here
VF_BUILD=$build; export VF_BUILD
passed=0; failed=0; bad=""
for t in "$@"; do
    name=$(basename "$t")
    log="$build/tests/$name.log"
    t0=$(date +%s)
    if "$t" >"$log" 2>&1; then
        status=ok
    else
        status=FAIL; bad="$bad $name"
    fi
    # Check's own summary line, e.g. "100%: Checks: 12, Failures: 0, Errors: 0"
    summary=$(grep -E '^[0-9]+%: Checks: ' "$log" | tail -n 1)
    echo "$name: $summary ($(( $(date +%s) - t0 )) s)"
    n=$(echo "$summary" | sed -n 's/.*Checks: \([0-9]*\), Failures: \([0-9]*\), Errors: \([0-9]*\).*/\1 \2 \3/p')
    if [ -n "$n" ]; then
        set -- $n "$@"
        c=$1; f=$2; e=$3; shift 3
        passed=$((passed + c - f - e)); failed=$((failed + f + e))
    fi
    if [ $status = FAIL ]; then
        [ -n "$n" ] || failed=$((failed + 1))
        grep -v -E '^[0-9]+%: Checks: |^Running suite' "$log" | tail -n 40
    fi
done
echo "$passed passed, $failed failed"
[ -z "$bad" ] || {
    # CI keeps only the end of the output: the failing checks again, last
    for name in $bad; do
        echo "--- $name: its failing checks and last lines ($build/tests/$name.log)"
        grep -E ':[FE]:' "$build/tests/$name.log" | tail -n 10
        tail -n 8 "$build/tests/$name.log"
    done
    echo "failing suites:$bad"
    exit 1
}
exit 0
