#!/bin/sh
# same_bytes.sh [VFLY [OUTDIR]]: hash the outputs of every render path (sweep, volume,
# surface; fast, balanced, reference), scene and DEM renders, a resident flight, a streamed and
# a resident movie, the media flight, voxelize and pack. Run it from the checkout root before and
# after a change that must keep the bytes (a refactor) and diff the two lists.
set -e
V=${1:-build/vfly}; O=${2:-/tmp/sb.$$}; mkdir -p "$O"
E=assets/jacksboro_elev_403x344_s16le.raw; C=assets/jacksboro_color_403x344_rgb_planar.raw
D=tests/data
for p in sweep volume surface; do for q in fast balanced reference; do
  $V render $E --color $C --size 320x180 --path $p --quality $q --threads 2 --out $O/r_${p}_$q.ppm >/dev/null 2>&1 || echo "fail $p $q"
done; done
$V render assets/clouds/clouds.scene --size 320x180 --threads 2 --out $O/r_clouds.ppm >/dev/null 2>&1 || echo fail clouds
$V render assets/clouds/clouds.scene --size 320x180 --quality reference --threads 2 --out $O/r_clouds_ref.ppm >/dev/null 2>&1 || echo fail clouds_ref
for f in $D/dted/N49E005_luxembourg_voids_l0.dt0 $D/dted/N40W105_fractal_l1.dt1 $D/raw/olinda_elev_111x111_f32le.raw $D/sgi/volcano_elev_gray16_netpbm_rle.sgi; do b=$(basename $f)
  $V render $f --size 256x144 --threads 2 --out $O/r_$b.ppm >/dev/null 2>&1 || echo "fail $b"
done
$V movie $E --color $C --size 320x180 --frames 24 --threads 2 --resident off --quality balanced --out $O/f_stream.y4m >/dev/null 2>&1 || echo fail movie_stream
$V fly $E --color $C --size 320x180 --frames 24 --threads 2 --resident auto --budget-ms 100000 --dump $O/f_res.y4m >/dev/null 2>&1 || echo fail fly_res
$V fly --size 320x180 --frames 24 --threads 2 --budget-ms 100000 --dump $O/f_media.y4m >/dev/null 2>&1 || echo fail fly_media
$V movie $E --color $C --size 320x180 --frames 12 --threads 2 --out $O/m.y4m >/dev/null 2>&1 || echo fail movie
$V voxelize --elev $E --color $C --tiles 2x2 --lod 1 --threads 2 --out $O/vox >/dev/null 2>&1 || echo fail vox
$V pack $E --color $C --threads 2 --out $O/p.vfp >/dev/null 2>&1 || echo fail pack
cd $O && find . -type f ! -name '*.tmp*' | sort | xargs sha256sum
