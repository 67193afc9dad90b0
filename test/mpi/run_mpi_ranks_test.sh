#!/usr/bin/env bash
# pcd_to_ribbons_mpi on one, two and three ranks against pcd_to_ribbons, same tiles: the same
# bytes, with the v-ribbons linked on rank 1 where there are two ranks or more (the stats' mpi
# block gives each rank's linking seconds). Arguments: the two tools, make_clouds, a scratch
# directory (mpi_test_setup.sh makes the run's work directory in it and the cloud).
set -euo pipefail
source "$(dirname "$0")/mpi_test_setup.sh"
"$tool" cloud.pcd --tile-size 0.04 -o one.ply -q
for ranks in 1 2 3; do
  mpirun --allow-run-as-root --oversubscribe -np "$ranks" "$mpi_tool" cloud.pcd --tile-size 0.04 \
    -o "mpi$ranks.ply" --stats "mpi$ranks.json" -q
  cmp one.ply "mpi$ranks.ply" || { echo "$ranks ranks wrote other bytes" >&2; exit 1; }
done
# With two ranks or more, rank 1 links (the v-ribbons) and sends what it linked to rank 0.
/usr/bin/env python3 - <<'PY' || { echo "rank 1 did not link the v-ribbons" >&2; exit 1; }
import json, sys
for ranks in (2, 3):
    r = json.load(open(f"mpi{ranks}.json"))["mpi"]["per_rank"]
    if len(r) != ranks or not all("timings_s" in x for x in r):
        sys.exit(1)
    if not (r[1]["timings_s"]["linking"] > 0 and r[0]["timings_s"]["linking"] > 0):
        sys.exit(1)
PY
