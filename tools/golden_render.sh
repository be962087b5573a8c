#!/bin/sh
# Regenerates the renderer's golden images (tests/golden/*.ppm) from the
# current build. Run from the repository root, then review the images in
# the diff before committing them.
set -e
make build/tests/test_render_golden
mkdir -p tests/golden
VF_GOLDEN_UPDATE=1 ./build/tests/test_render_golden
ls -l tests/golden
