#!/usr/bin/env bash
# Scores hatching of the judged clouds against bun_zipper's mesh (speckle, tone, ink share;
# test/score_picture.cpp), every ribbon drawn against the default spacing, at 800 x 800. Needs a
# build (BUILD=dir if not build/), runs under xvfb-run; extra arguments go to pcd_to_ribbons.
# Clouds are made in OUT (default /tmp/pcl_ribbons_scores) and left there.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${BUILD:-build}
out=${OUT:-/tmp/pcl_ribbons_scores}
mkdir -p "$out"
make=$build/benchmark/make_clouds
[ -f "$out/random_1m.pcd" ] || "$make" random 1000000 "$out/random_1m.pcd"
[ -f "$out/random_100k.pcd" ] || "$make" random 100000 "$out/random_100k.pcd"
[ -f "$out/noisy_scan.pcd" ] || "$make" noisy_scan "$out/noisy_scan.pcd"
[ -f "$out/line_scan.pcd" ] || "$make" line_scan "$out/line_scan.pcd"
x="xvfb-run -a -s '-screen 0 1280x1024x24 -noreset'"
for cloud in random_1m random_100k noisy_scan line_scan; do
  scan=""
  case "$cloud" in *_scan) scan="--scan" ;; esac
  for spacing in 0 default; do
    flag=""
    [ "$spacing" = 0 ] && flag="--spacing 0"
    png="$out/${cloud}_spacing_$spacing.png"
    frames="$out/${cloud}_spacing_${spacing}_frames.pcd"
    eval "$x" "$build/apps/pcd_to_ribbons" "$out/$cloud.pcd" --size 800x800 -q $flag "$@" \
      --png "$png" --frames "$frames"
    eval "$x" "$build/test/score_picture" "$png" "$out/$cloud.pcd" $scan --frames "$frames"
  done
done
