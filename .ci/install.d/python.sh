#!/usr/bin/env bash
# Python bindings (python/): the build backend and what the tests import.
set -euo pipefail
python3 -m pip install --quiet "maturin>=1.5,<2" numpy pytest nibabel tqdm
