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
echo "-- viewer: cargo build -p volcast-cli --release"
cargo build -p volcast-cli --release
export VOLCAST_BIN="$CARGO_TARGET_DIR/release/volcast"
echo "-- viewer: node --test web/e2e/"
(cd web && node --test e2e/)
