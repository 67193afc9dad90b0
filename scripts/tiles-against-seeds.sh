#!/usr/bin/env bash
# Tiled ribbons against the spread of seeds on one piece (issue 34 item 4): the u + v
# length-weighted mean length of one piece and of a tiled run, each over eight seeds.
# Usage: scripts/tiles-against-seeds.sh [BUILD_DIR] [POINTS] [TILE_SIZE]
# (defaults: build, 2000000, 0.03; SEEDS="1 2 ... 8"). The cloud is generated in a temporary
# directory, never kept.
set -euo pipefail
build=${1:-build}
points=${2:-2000000}
tile=${3:-0.03}
tool="$build/apps/pcd_to_ribbons"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$build/benchmark/make_clouds" random "$points" "$work/cloud.pcd" >/dev/null
seeds=${SEEDS:-"1 2 3 4 5 6 7 8"}
for s in $seeds; do
  "$tool" "$work/cloud.pcd" -q --seed "$s" --stats "$work/one_$s.json"
  "$tool" "$work/cloud.pcd" -q --seed "$s" --tile-size "$tile" --stats "$work/tiles_$s.json"
done
/usr/bin/env python3 - "$work" "$seeds" "$points" "$tile" <<'PY'
import json, sys, statistics
work, seeds, points, tile = sys.argv[1], sys.argv[2].split(), sys.argv[3], sys.argv[4]
def length(path):
    j = json.load(open(path))
    return 0.5 * (j["u"]["weighted_mean_length"] + j["v"]["weighted_mean_length"])
one = [length(f"{work}/one_{s}.json") for s in seeds]
tiles = [length(f"{work}/tiles_{s}.json") for s in seeds]
t = json.load(open(f"{work}/tiles_{seeds[0]}.json"))["tiles"]["tiles"]
print(f"{points} points, tiles of {tile} ({t} tiles), u + v weighted mean length over {len(seeds)} seeds")
print("one piece: " + " ".join(f"{x:.1f}" for x in one))
print("tiles:     " + " ".join(f"{x:.1f}" for x in tiles))
mo, mt = statistics.mean(one), statistics.mean(tiles)
print(f"one piece mean {mo:.1f} (min {min(one):.1f}, max {max(one):.1f}, spread {100*(max(one)-min(one))/mo:.1f}%)")
print(f"tiles mean {mt:.1f} (min {min(tiles):.1f}, max {max(tiles):.1f}): {100*(mt-mo)/mo:+.1f}% of one piece")
inside = sum(min(one) <= x <= max(one) for x in tiles)
print(f"tiled runs inside the one piece's range of seeds: {inside} of {len(tiles)}")
PY
