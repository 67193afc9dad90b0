#!/usr/bin/env bash
# pcd_to_ribbons_mpi on one, two and three ranks against pcd_to_ribbons, same tiles: the same
# bytes, with the v-ribbons linked on rank 1 where there are two ranks or more (the stats' mpi
# block gives each rank's linking seconds), each rank reading its share of the rows, and rank 0
# writing on the threads of the ranks on its machine once they are done; and the same of a
# binary_compressed PCD and of a binary PLY. Arguments: the two tools, make_clouds, a scratch
# directory (mpi_test_setup.sh makes the run's work directory in it and the cloud), the
# compressed PCD.
set -euo pipefail
compressed=$5
source "$(dirname "$0")/mpi_test_setup.sh"
"$tool" cloud.pcd --tile-size 0.04 -o one.ply -q
for ranks in 1 2 3; do
  mpirun --allow-run-as-root --oversubscribe -np "$ranks" "$mpi_tool" cloud.pcd --tile-size 0.04 \
    -o "mpi$ranks.ply" --stats "mpi$ranks.json" -q
  cmp one.ply "mpi$ranks.ply" || { echo "$ranks ranks wrote other bytes" >&2; exit 1; }
done
# Two ranks of one thread, not bound to a core: once rank 1 is done, rank 0 writes on both ranks'
# threads (as many as the machine has), and the bytes stay one process's.
mpirun --allow-run-as-root --oversubscribe -np 2 --bind-to none "$mpi_tool" cloud.pcd \
  --tile-size 0.04 --threads 1 -o tail.ply --stats tail.json -q
cmp one.ply tail.ply || { echo "rank 0 on its machine's threads wrote other bytes" >&2; exit 1; }
/usr/bin/env python3 - "$(nproc)" <<'PY' || { echo "rank 0 did not take the machine's threads" >&2; exit 1; }
import json, sys
got = json.load(open("tail.json"))["mpi"]["writing_threads"]
want = min(2, int(sys.argv[1]))
if got != want:
    print("writing_threads", got, "where", want, "were expected", file=sys.stderr)
    sys.exit(1)
PY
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
# Each rank reads its own rows in every pass: of all that the ranks read, one rank's share is its
# share of the rows, and together they read what one rank does.
/usr/bin/env python3 - <<'PY' || { echo "the ranks did not each read their own rows" >&2; exit 1; }
import json, sys
alone = json.load(open("mpi1.json"))["mpi"]["per_rank"][0]["bytes_read"]
for ranks in (2, 3):
    read = [x["bytes_read"] for x in json.load(open(f"mpi{ranks}.json"))["mpi"]["per_rank"]]
    if abs(sum(read) - alone) > 1e-6 * alone or max(read) > (1.0 / ranks + 0.01) * alone:
        print(ranks, "ranks read", read, "of", alone, file=sys.stderr)
        sys.exit(1)
PY
# A binary_compressed PCD (each rank decodes it whole, then bins its own rows), in 32 tiles.
"$tool" "$compressed" --tile-size 0.25 -o packed_one.ply -q
mpirun --allow-run-as-root --oversubscribe -np 2 "$mpi_tool" "$compressed" --tile-size 0.25 \
  -o packed_mpi.ply -q
cmp packed_one.ply packed_mpi.ply || { echo "two ranks wrote other bytes of $compressed" >&2; exit 1; }
# A binary PLY (the ribbons' own, whose vertices come first): the ranks seek to their rows in it.
"$tool" one.ply --tile-size 0.04 -o ply_one.ply -q
mpirun --allow-run-as-root --oversubscribe -np 2 "$mpi_tool" one.ply --tile-size 0.04 -o ply_mpi.ply -q
cmp ply_one.ply ply_mpi.ply || { echo "two ranks wrote other bytes of a binary PLY" >&2; exit 1; }
