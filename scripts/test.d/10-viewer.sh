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
# The test profile (optimised, see the root Cargo.toml) with the workspace's features is
# what `cargo test --workspace` just built (scripts/test-all runs this suite right after
# it), so this is a no-op there; it writes target/debug/volcast.
if [ -z "${VOLCAST_BIN:-}" ]; then
  echo "-- viewer: cargo build --profile test --workspace"
  cargo build --profile test --workspace
  export VOLCAST_BIN="$CARGO_TARGET_DIR/debug/volcast"
fi
echo "-- viewer: node --test web/e2e/"
(cd web && node --test e2e/)
