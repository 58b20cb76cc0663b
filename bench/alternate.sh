#!/usr/bin/env bash
# Side-by-side timing of two builds of the streaming engine: runs the `engine_bench`
# example binaries OLD and NEW alternately (OLD NEW OLD NEW …), REPS times each over VIEWS
# seeded views of the four paper datasets, and prints the median over the rounds of the
# per-round ratio NEW ÷ OLD for each dataset. Build each binary with
#   cargo build --release -p volcast --examples && cp target/release/examples/engine_bench OLD
# `CFG=stream-avx2` (any configuration name of engine_bench) picks another configuration;
# `SETTING=b` renders the peers' setting (b) (512², step 0.5, shaded).
#
# usage: bench/alternate.sh OLD NEW [VIEWS=6] [REPS=4]
set -euo pipefail
old=$1 new=$2 views=${3:-6} reps=${4:-4} cfg=${CFG:-streaming}
out=$(mktemp)
trap 'rm -f "$out"' EXIT
for _ in $(seq "$reps"); do
  for which in OLD NEW; do
    bin=$old
    [ "$which" = NEW ] && bin=$new
    "$bin" "$views" 2 "$cfg" 2>&1 | grep "^$cfg " | sed "s/^$cfg/$which/" | tee -a "$out"
  done
done
python3 - "$out" <<'PY'
import re, statistics, sys
rows = {"OLD": [], "NEW": []}
for line in open(sys.argv[1]):
    rows[line.split()[0]].append([float(m) for m in re.findall(r"(\d+\.\d+)/", line)])
n = min(len(rows["OLD"]), len(rows["NEW"]))
names = ["foot", "aneurism", "engine", "fuel"]
ratios = [statistics.median(rows["NEW"][i][j] / rows["OLD"][i][j] for i in range(n)) for j in range(4)]
print("NEW / OLD, median of", n, "rounds:", "  ".join(f"{a} {r:.3f}" for a, r in zip(names, ratios)))
PY
