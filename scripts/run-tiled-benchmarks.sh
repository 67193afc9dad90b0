#!/usr/bin/env bash
# Tiles against one piece (docs/design.md, "Tiles"): points per second and peak memory per point
# of `pcd_to_ribbons -o out.ply --stats s.json`, in one piece, tiled in one process, and over MPI
# on 1 and 2 ranks, for clouds of the given sizes (default 1M 10M 20M; generated once in
# $CLOUDS, default /tmp/pcl_ribbons_clouds). Tiled runs get --memory of 120 bytes a point
# (--tile-size 0); tiled also with -o .vtp, --lod 1 and --svg. With a DISPLAY (xvfb-run -a), also
# one piece and tiled with --png. Run after a Release build in build/.
set -euo pipefail
cd "$(dirname "$0")/.."
sizes=("$@")
if [ ${#sizes[@]} -eq 0 ]; then sizes=(1000000 10000000 20000000); fi
clouds=${CLOUDS:-/tmp/pcl_ribbons_clouds}
mkdir -p "$clouds"
tool=build/apps/pcd_to_ribbons
mpi_tool=build/apps/pcd_to_ribbons_mpi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
mpirun=(mpirun --allow-run-as-root --oversubscribe)

# Runs a command whose processes wrap themselves in `timed`; prints "seconds peak_kb" (the
# slowest process's time and the largest peak of any rank).
measure() {
  "$@" 2>"$out/err.txt" >/dev/null || { cat "$out/err.txt" >&2; return 1; }
  grep -h '^peak' "$out"/peak.* | awk '{ if ($3 > kb) kb = $3; if ($2 > s) s = $2 } END { print s, kb }'
  rm -f "$out"/peak.*
}
timed() { /usr/bin/time -f "peak %e %M" -o "$out/peak.$$.$RANDOM" "$@"; }
export -f timed
export out

printf "%-10s %-22s %10s %12s %12s\n" points run seconds points/s bytes/point
for n in "${sizes[@]}"; do
  cloud=$clouds/random_$n.pcd
  [ -f "$cloud" ] || build/benchmark/make_clouds random "$n" "$cloud" >/dev/null
  memory=$(awk -v n="$n" 'BEGIN { printf "%.3f", 120 * n / 1e9 }')
  report() {
    read -r s kb <<<"$2"
    awk -v n="$n" -v name="$1" -v s="$s" -v kb="$kb" \
      'BEGIN { printf "%-10d %-22s %10.1f %12.0f %12.0f\n", n, name, s, n / s, kb * 1024 / n }'
  }
  report "one piece" "$(measure bash -c "timed $tool $cloud -o $out/a.ply --stats $out/a.json -q")"
  report "tiled" "$(measure bash -c "timed $tool $cloud --tile-size 0 --memory $memory -o $out/b.ply --stats $out/b.json -q")"
  # What tiles write beside the PLY: the VTP, the level of detail, the SVG.
  report "tiled, .vtp" "$(measure bash -c "timed $tool $cloud --tile-size 0 --memory $memory -o $out/e.vtp -q")"
  report "tiled, --lod 1" "$(measure bash -c "timed $tool $cloud --tile-size 0 --memory $memory -o $out/f.ply --lod 1 -q")"
  report "tiled, --svg" "$(measure bash -c "timed $tool $cloud --tile-size 0 --memory $memory -o $out/g.ply --svg $out/g.svg -q")"
  if [ -n "${DISPLAY:-}" ]; then
    report "one piece, --png" "$(measure bash -c "timed $tool $cloud -o $out/a.ply --png $out/a.png -q")"
    report "tiled, --png" "$(measure bash -c "timed $tool $cloud --tile-size 0 --memory $memory -o $out/d.ply --png $out/d.png -q")"
  fi
  if [ -x "$mpi_tool" ]; then
    for ranks in 1 2; do
      report "mpi, $ranks rank(s)" "$(measure "${mpirun[@]}" -np "$ranks" bash -c "timed $mpi_tool $cloud --tile-size 0 --memory $memory -o $out/c.ply --stats $out/c.json -q")"
    done
    cmp -s "$out/b.ply" "$out/c.ply" && echo "           (MPI wrote the same bytes as the tiled run)"
  fi
done
