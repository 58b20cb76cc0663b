#!/usr/bin/env bash
# Side-by-side timing of several builds of the streaming engine: runs the `engine_bench`
# example binaries BIN1 BIN2 … in turn (BIN1 BIN2 … BIN1 BIN2 …), REPS rounds of VIEWS
# seeded views each, and prints for every binary the median over the rounds of the
# per-round ratio to BIN1, per dataset, with its median milliseconds. As
# bench/alternate.sh, for more than two builds. Environment: `THREADS` (default 2),
# `CFG` (an engine_bench configuration, default streaming), and what engine_bench reads
# itself: `SETTING=b` (512², step 0.5, shaded), `DATASETS=foot,engine` (a subset).
#
# usage: bench/alternate-many.sh VIEWS REPS BIN1 BIN2 [BIN…]
set -euo pipefail
views=$1 reps=$2
shift 2
cfg=${CFG:-streaming} threads=${THREADS:-2}
out=$(mktemp)
trap 'rm -f "$out"' EXIT
for _ in $(seq "$reps"); do
  for bin in "$@"; do
    printf '%s ' "$bin" >>"$out"
    "$bin" "$views" "$threads" "$cfg" 2>&1 | grep "^$cfg " >>"$out"
  done
done
python3 - "$out" "$@" <<'PY'
import os, re, statistics, sys
rows = {b: [] for b in sys.argv[2:]}
for line in open(sys.argv[1]):
    b = line.split()[0]
    rows[b].append([float(m) for m in re.findall(r"(\d+\.\d+)/", line)])
bins = sys.argv[2:]
n = min(len(v) for v in rows.values())
cols = len(rows[bins[0]][0])
names = (os.environ.get("DATASETS") or "foot,aneurism,engine,fuel").split(",")[:cols]
print(f"median of {n} rounds; ratio to {bins[0]} (median ms)")
for b in bins:
    cells = []
    for j, name in enumerate(names):
        ratio = statistics.median(rows[b][i][j] / rows[bins[0]][i][j] for i in range(n))
        ms = statistics.median(rows[b][i][j] for i in range(n))
        cells.append(f"{name} {ratio:.3f} ({ms:.1f})")
    print(f"{b:28}", "  ".join(cells))
PY
