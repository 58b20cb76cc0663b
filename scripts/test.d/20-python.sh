#!/usr/bin/env bash
# The Python bindings: lint the separate python/ crate (not part of the root workspace),
# build and install the package, build the CLI the parity tests compare against, run pytest.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)
PY=${PYTHON:-python3}
if ! "$PY" -c "import maturin, numpy, pytest" 2>/dev/null; then
  echo "python suite: maturin, numpy and pytest are needed (.ci/install.d/python.sh installs them)" >&2
  exit 1
fi
# The repository's target folder unless CARGO_TARGET_DIR names another (the python crate
# resolves its own features, so its copy of the core is compiled separately from the CLI's).
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target}

echo "-- python: cargo fmt --check, clippy"
(cd python && cargo fmt --check && cargo clippy --all-targets -- -D warnings)

# The CLI the parity tests compare against: $VOLCAST_BIN if set; else the binary that
# `cargo test --workspace` (run earlier by scripts/test-all) built, when no source is
# newer than it; else a release build. Float arithmetic does not depend on the profile
# (no fast-math), so any up-to-date build gives the same pixels.
if [ -z "${VOLCAST_BIN:-}" ]; then
  DEBUG_BIN="$CARGO_TARGET_DIR/debug/volcast"
  if [ -x "$DEBUG_BIN" ] && [ -z "$(find crates Cargo.toml Cargo.lock -newer "$DEBUG_BIN" -print -quit)" ]; then
    echo "-- python: CLI $DEBUG_BIN is up to date"
    export VOLCAST_BIN="$DEBUG_BIN"
  else
    echo "-- python: cargo build -p volcast-cli --release"
    cargo build -p volcast-cli --release
    export VOLCAST_BIN="$CARGO_TARGET_DIR/release/volcast"
  fi
fi

echo "-- python: pip install ./python"
"$PY" -m pip install --quiet --no-build-isolation --force-reinstall --no-deps ./python

echo "-- python: pytest"
# Run from python/tests so that `import volcast` is the installed package.
(cd python/tests && "$PY" -m pytest -q -p no:cacheprovider .)
