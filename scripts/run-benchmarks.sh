#!/usr/bin/env bash
# Five runs of ribbons_benchmark (speed only) at the given size, the figures of each run side by
# side: usage scripts/run-benchmarks.sh [POINTS] [THREADS] [BUILD_DIR]. Builds first.
set -euo pipefail
cd "$(dirname "$0")/.."
points=${1:-1000000}
threads=${2:-2}
build=${3:-build}
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j"$(nproc)" --target ribbons_benchmark >/dev/null
for run in 1 2 3 4 5; do
  echo "== run $run"
  "$build/benchmark/ribbons_benchmark" --points "$points" --threads "$threads" --speed-only 2>/dev/null |
    grep -E "_s |ratio|fingerprint"
done
