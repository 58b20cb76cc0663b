#!/bin/sh
# Builds (unless NO_BUILD=1) and runs every fuzz target for SECONDS each (default 25) on its
# corpus, printing the executions. Run `python3 make-corpus.py` first. Crashing inputs land
# in artifacts/<target>/; copy them to tests/malformed/ once fixed.
set -u
secs=${1:-25}
cd "$(dirname "$0")"
[ "${NO_BUILD:-0}" = 1 ] || cargo +nightly fuzz build -O || exit 1
bin=${CARGO_TARGET_DIR:-target}/x86_64-unknown-linux-gnu/release
for t in nrrd nifti metaimage vti npy dicom tiff inflate transfer_function zip; do
  mkdir -p corpus/$t artifacts/$t
  "$bin/$t" "corpus/$t" -max_total_time="$secs" -max_len=16384 \
    -rss_limit_mb=2048 -malloc_limit_mb=1024 -print_final_stats=1 \
    -artifact_prefix="artifacts/$t/" > "artifacts/$t.log" 2>&1
  rc=$?
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "artifacts/$t.log" | grep -o '[0-9]*$')
  echo "$t: exit $rc, ${execs:-?} executions, $(ls artifacts/$t | wc -l) artifacts"
done
