# Sourced by the MPI test scripts: takes their arguments (the two tools, make_clouds, a scratch
# directory), makes a fresh work directory inside the scratch directory, removed when the script
# ends (and the scratch directory with it, if nothing else is there), enters it and writes
# cloud.pcd, 200,000 random points on the bunny's faces.
set -euo pipefail
tool=$1 mpi_tool=$2 make_clouds=$3 dir=$4
mkdir -p "$dir"
work=$(mktemp -d "$dir/run.XXXXXX")
cleanup() {
  cd /
  rm -rf "$work"
  rmdir "$dir" 2>/dev/null || true
}
trap cleanup EXIT
cd "$work"
"$make_clouds" random 200000 cloud.pcd >/dev/null
