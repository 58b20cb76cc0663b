#!/usr/bin/env bash
# The viewer's end-to-end test: `volcast view` driven by headless Chromium (web/e2e/).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)
if [ ! -x /usr/bin/chromium ] || [ ! -d web/node_modules/playwright-core ]; then
  echo "viewer suite: needs /usr/bin/chromium and web/node_modules (.ci/install.d/viewer.sh installs them)" >&2
  exit 1
fi
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target}
# The CLI: $VOLCAST_BIN if set; else the test-profile binary that `cargo test --workspace`
# (run just before by scripts/test-all) built, when no source is newer than it; else a
# test-profile build. (A `cargo build` after `cargo test` rebuilds the core: without the
# dev-dependencies, its dependencies' features differ — 2 min of CI.)
if [ -z "${VOLCAST_BIN:-}" ]; then
  BIN="$CARGO_TARGET_DIR/debug/volcast"
  if [ -x "$BIN" ] && [ -z "$(find crates Cargo.toml Cargo.lock -newer "$BIN" -print -quit)" ]; then
    echo "-- viewer: CLI $BIN is up to date"
  else
    echo "-- viewer: cargo build --profile test -p volcast-cli"
    cargo build --profile test -p volcast-cli
  fi
  export VOLCAST_BIN="$BIN"
fi
echo "-- viewer: node --test web/e2e/"
(cd web && node --test e2e/)
