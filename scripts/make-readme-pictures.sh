#!/usr/bin/env bash
# Renders the pictures of README.md into docs/images (needs a build, BUILD=dir if not build/;
# runs under xvfb-run).
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p docs/images
build=${BUILD:-build}
tool=$build/apps/pcd_to_ribbons
# The tool (or another program) under a virtual screen.
x() { xvfb-run -a -s "-screen 0 1280x1024x24 -noreset" "$@"; }
for style in hatching cross silhouette shaded; do
  x "$tool" test/data/bun_zipper.ply --style "$style" --size 500x500 -q \
    --png "docs/images/bunny_$style.png"
done
x "$tool" test/data/bun_zipper.ply --style hatching --azimuth 60 --elevation 20 \
  --size 500x500 -q --png docs/images/bunny_hatching_az60.png
for lod in 1 2; do
  x "$tool" test/data/bun_zipper.ply --style hatching --lod "$lod" --size 500x500 -q \
    --png "docs/images/bunny_hatching_lod$lod.png"
done
# The raw range scan: its outline (the scan's own edges included) and its hatching.
for style in silhouette hatching; do
  x "$tool" test/data/bun000.ply --style "$style" --size 500x500 -q \
    --png "docs/images/bun000_$style.png"
done
# Dense and noisy clouds from the bunny's faces: hatching by default and with every ribbon.
clouds=$(mktemp -d)
trap 'rm -rf "$clouds"' EXIT
"$build/benchmark/make_clouds" random 1000000 "$clouds/random1m.pcd" >/dev/null
"$build/benchmark/make_clouds" noisy_scan "$clouds/noisy_scan.pcd" >/dev/null
for cloud in random1m noisy_scan; do
  x "$tool" "$clouds/$cloud.pcd" --size 500x500 -q \
    --png "docs/images/${cloud}_hatching.png"
  x "$tool" "$clouds/$cloud.pcd" --size 500x500 -q --spacing 0 \
    --png "docs/images/${cloud}_hatching_spacing0.png"
done
# A line scan (lines six spacings apart): hatching by default. (docs/images/*_before.png are
# kept for docs/benchmarks.md; this script does not make them.)
"$build/benchmark/make_clouds" line_scan "$clouds/line_scan.pcd" >/dev/null
x "$tool" "$clouds/line_scan.pcd" --size 500x500 -q --png docs/images/line_scan_hatching.png
# Depth in steps of three spacings (a Kinect at range): hatching by default (mended) and with
# --keep-depth-steps (the terraces as they are).
"$build/benchmark/make_clouds" quantised_scan "$clouds/quantised_scan.pcd" >/dev/null
x "$tool" "$clouds/quantised_scan.pcd" --size 500x500 -q --png docs/images/quantised_scan_hatching.png
x "$tool" "$clouds/quantised_scan.pcd" --size 500x500 -q --keep-depth-steps \
  --png docs/images/quantised_scan_hatching_kept.png
# Strays: 100,000 random points and 1,000 strays in their box, by default and with --keep-strays.
"$build/benchmark/make_clouds" dust 100000 "$clouds/dust.pcd" >/dev/null
x "$tool" "$clouds/dust.pcd" --size 500x500 -q --png docs/images/dust_hatching.png
x "$tool" "$clouds/dust.pcd" --size 500x500 -q --keep-strays \
  --png docs/images/dust_hatching_keep_strays.png
# The same in 46 tiles of 5 cm, the ribbons file drawn as it is.
"$tool" "$clouds/dust.pcd" --tile-size 0.05 -q -o "$clouds/dust_tiled.ply"
x "$tool" --ribbons-input "$clouds/dust_tiled.ply" --size 500x500 -q \
  --png docs/images/dust_tiled_hatching.png
# Tiles: 300,000 random points in one piece and in 79 tiles (a ribbons file drawn as it is).
"$build/benchmark/make_clouds" random 300000 "$clouds/random300k.pcd" >/dev/null
x "$tool" "$clouds/random300k.pcd" --style cross --size 500x500 -q \
  --png docs/images/random300k_cross_one_piece.png
"$tool" "$clouds/random300k.pcd" --tile-size 0.03 -q -o "$clouds/tiled.ply"
x "$tool" "$clouds/tiled.ply" --ribbons-input --style cross --size 500x500 -q \
  --png docs/images/random300k_cross_79_tiles.png
# The curvature field of a dense cloud, measured on a sample (FieldParams::max_points).
x "$tool" "$clouds/random1m.pcd" --field curvature --size 500x500 -q \
  --png docs/images/random1m_field_curvature.png
# Real scans: the milk carton, and the stereo table scene as its sensor saw it.
for style in hatching shaded; do
  x "$tool" test/data/milk.pcd --style "$style" --size 500x500 -q \
    --png "docs/images/milk_$style.png"
done
x "$tool" test/data/table_scene_mug_stereo_textured.pcd \
  --size 500x500 -q --png docs/images/table_sensor_hatching.png
x "$tool" test/data/table_scene_mug_stereo_textured.pcd \
  --size 500x500 -q --spacing 0 --png docs/images/table_sensor_hatching_spacing0.png
# PCL's Kinect scene, drawn with defaults (from its sensor), and lit from the upper right.
x "$tool" test/data/milk_cartoon_all_small_clorox.pcd \
  --size 500x500 -q --png docs/images/kinect_scene_hatching.png
x "$tool" test/data/milk_cartoon_all_small_clorox.pcd \
  --size 500x500 -q --light 40,30 --png docs/images/kinect_scene_light.png
x "$tool" test/data/milk_cartoon_all_small_clorox.pcd \
  --size 500x500 -q --style silhouette --png docs/images/kinect_scene_contours.png
# Direction fields: the paper's aligned frames against the principal curvature directions.
for cloud in bun_zipper.ply bun000.ply chef.pcd; do
  for field in paper curvature; do
    x "$tool" "test/data/$cloud" --field "$field" --size 500x500 -q \
      --png "docs/images/${cloud%.*}_field_$field.png"
  done
done
x "$build/apps/ribbons_viewer" test/data/bun_zipper.ply --size 700x560 --overlay \
  --screenshot docs/images/viewer.png --exit >/dev/null
