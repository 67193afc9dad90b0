#!/usr/bin/env bash
# Five runs of ribbons_benchmark (speed only) at the given size, the figures of each run side by
# side: usage scripts/run-benchmarks.sh [POINTS] [THREADS] [BUILD_DIR]. Builds first.
# Where Open3D is installed (Debian's python3-open3d), also five runs each of pcd_to_ribbons
# (its stats' estimation + linking) and of Open3D's estimate_normals(KDTreeSearchParamKNN(30))
# on the same generated file with the same threads (OMP_NUM_THREADS), and their ratio.
set -euo pipefail
cd "$(dirname "$0")/.."
points=${1:-1000000}
threads=${2:-2}
build=${3:-build}
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j"$(nproc)" --target ribbons_benchmark pcd_to_ribbons make_clouds >/dev/null
for run in 1 2 3 4 5; do
  echo "== run $run"
  "$build/benchmark/ribbons_benchmark" --points "$points" --threads "$threads" --speed-only 2>/dev/null |
    grep -E "_s |ratio|fingerprint"
done

if ! /usr/bin/python3 -c "import open3d" 2>/dev/null; then
  echo "== Open3D: not installed (apt-get install python3-open3d), its line skipped"
  exit 0
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$build/benchmark/make_clouds" random "$points" "$work/cloud.pcd" >/dev/null
ours=() peer=()
for run in 1 2 3 4 5; do
  "$build/apps/pcd_to_ribbons" "$work/cloud.pcd" -q --threads "$threads" --stats "$work/s.json"
  ours+=("$(/usr/bin/python3 -c "import json, sys; t = json.load(open(sys.argv[1]))['timings_s']
print('%.3f' % (t['estimation'] + t['linking']))" "$work/s.json")")
  peer+=("$(OMP_NUM_THREADS=$threads /usr/bin/python3 scripts/open3d_normals.py "$work/cloud.pcd")")
done
/usr/bin/python3 - "${ours[*]}" "${peer[*]}" <<'PY'
import statistics, sys
ours = [float(x) for x in sys.argv[1].split()]
peer = [float(x) for x in sys.argv[2].split()]
print("== pcd_to_ribbons estimation + linking, s:", " ".join("%.2f" % x for x in ours))
print("== Open3D estimate_normals KNN 30, s:     ", " ".join("%.2f" % x for x in peer))
print("== ratio of the medians: %.3f" % (statistics.median(ours) / statistics.median(peer)))
PY
