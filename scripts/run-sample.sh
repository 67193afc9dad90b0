#!/usr/bin/env bash
# The main job: sets up (Debian packages), builds, and turns the bundled Stanford bunny
# (test/data/bun_zipper.ply) into ribbons, a hatched picture (PNG and SVG) and statistics in out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-debian.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)" --target pcd_to_ribbons ribbons_viewer
mkdir -p out
run=(build/apps/pcd_to_ribbons test/data/bun_zipper.ply
     -o out/bunny_ribbons.ply --frames out/bunny_frames.pcd
     --png out/bunny_hatching.png --svg out/bunny_hatching.svg --stats out/bunny_stats.json)
if [ -n "${DISPLAY:-}" ]; then
  "${run[@]}"
else
  xvfb-run -a -s "-screen 0 1280x1024x24 -noreset" "${run[@]}"
fi
