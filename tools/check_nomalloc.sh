#!/bin/sh
# Fails when any engine object references the C heap: the engine allocates
# only from its arena (docs/architecture.md). usage: check_nomalloc.sh OBJ...
bad=0
for o in "$@"; do
    syms=$(nm -u "$o" 2>/dev/null | awk '{print $NF}' |
        grep -E '^(malloc|calloc|realloc|free|aligned_alloc|posix_memalign|strdup|strndup|reallocarray)$')
    if [ -n "$syms" ]; then
        echo "engine heap use: $o:" $syms
        bad=1
    fi
done
[ $bad -eq 0 ] && echo "engine: no heap allocation in $# objects"
exit $bad
