#!/usr/bin/env bash
# pcd_to_ribbons_mpi on two ranks against pcd_to_ribbons, same tiles: the same bytes, with
# --remove-outliers too; a rank that fails while it bins, or is killed in the last round, leaves
# no output and nothing in the temporary directory, and says so. Arguments: the two tools,
# make_clouds, a scratch directory (mpi_test_setup.sh makes the run's work directory in it and the
# cloud).
set -euo pipefail
source "$(dirname "$0")/mpi_test_setup.sh"
mpirun=(mpirun --allow-run-as-root --oversubscribe -np 2)
"$tool" cloud.pcd --tile-size 0.04 -o one.ply -q
"${mpirun[@]}" "$mpi_tool" cloud.pcd --tile-size 0.04 -o mpi.ply --stats mpi.json -q
cmp one.ply mpi.ply
# --remove-outliers: the ranks share the outlier pass's tiles and exchange its sums and outliers.
"$tool" cloud.pcd --tile-size 0.04 --remove-outliers 2 -o one_out.ply -q
"${mpirun[@]}" "$mpi_tool" cloud.pcd --tile-size 0.04 --remove-outliers 2 -o mpi_out.ply -q
cmp one_out.ply mpi_out.ply
cmp -s one.ply one_out.ply && { echo "--remove-outliers took nothing out" >&2; exit 1; }
grep -q '"tiles"' mpi.json
/usr/bin/env python3 -c "import json,sys; m=json.load(open(\"mpi.json\"))[\"mpi\"]; r=m[\"per_rank\"]; sys.exit(0 if m[\"ranks\"]==2 and len(r)==2 and all(x[\"bytes_read\"]>0 and x[\"bytes_sent\"]>0 and 0<=x[\"exchange_share\"]<=1 for x in r) else 1)" || { echo "the stats lack a report per rank" >&2; exit 1; }
# Automatic tiles on two ranks: at least 32 x 2^2 tiles, as far as 10,000 points a tile allow
# (20 here), and the same bytes as one process given the tile size they chose.
"${mpirun[@]}" "$mpi_tool" cloud.pcd --tile-size 0 -o auto.ply --stats auto.json -q
read -r tiles size < <(/usr/bin/env python3 -c "import json; j=json.load(open('auto.json')); print(j['tiles']['tiles'], repr(j['parameters']['tile_size']))")
if [ "$tiles" -lt 20 ]; then echo "two ranks made $tiles automatic tiles, fewer than 20" >&2; exit 1; fi
"$tool" cloud.pcd --tile-size "$size" -o auto_one.ply -q
cmp auto.ply auto_one.ply
set +e
PCL_RIBBONS_MPI_TEST_FAIL_RANK=1 "${mpirun[@]}" "$mpi_tool" cloud.pcd --tile-size 0.04 \
  -o dead.ply -q 2>err.txt
code=$?
set -e
if [ "$code" -eq 0 ]; then echo "a dying rank did not fail the run" >&2; exit 1; fi
if ls dead.ply .dead.ply.* >/dev/null 2>&1; then echo "a dying rank left a file" >&2; exit 1; fi
grep -q "rank 1" err.txt || { echo "no error names the rank:" >&2; cat err.txt >&2; exit 1; }

# A rank killed half-way (SIGKILL, as the out-of-memory killer does), at its exchange before the
# last (the last round's; the fault above came while it binned): mpirun ends the others; no
# output, nothing left in --temp-dir, and the error names the rank and the signal.
late=$(/usr/bin/env python3 -c "import json; print(int(json.load(open('mpi.json'))['mpi']['per_rank'][1]['exchanges']) - 1)")
if [ "$late" -lt 4 ]; then echo "rank 1 made only $((late + 1)) exchanges" >&2; exit 1; fi
mkdir tmp
set +e
PCL_RIBBONS_MPI_TEST_KILL_RANK=1:$late "${mpirun[@]}" "$mpi_tool" cloud.pcd --tile-size 0.04 \
  -o killed.ply --frames killed.pcd --stats killed.json --svg killed.svg --temp-dir tmp -q \
  2>err.txt
code=$?
set -e
if [ "$code" -eq 0 ]; then echo "a killed rank did not fail the run" >&2; exit 1; fi
if ls killed.* .killed.* >/dev/null 2>&1; then echo "a killed rank left a file" >&2; exit 1; fi
if [ -n "$(ls -A tmp)" ]; then echo "a killed rank left temporaries:" >&2; ls -A tmp >&2; exit 1; fi
grep -q "rank 1" err.txt || { echo "no error names the rank:" >&2; cat err.txt >&2; exit 1; }
grep -qi "signal 9\|killed" err.txt || { echo "no error names the signal:" >&2; cat err.txt >&2; exit 1; }
