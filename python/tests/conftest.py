import os
import shutil
import subprocess
from pathlib import Path

import pytest

# python/tests -> repository root -> ../shared/data (the team's shared data, absent
# outside this workplace: the tests that need it skip).
REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / "shared" / "data"


def find_cli():
    """The `volcast` binary: $VOLCAST_BIN, else a release build in $CARGO_TARGET_DIR or
    the repository's target/."""
    env = os.environ.get("VOLCAST_BIN")
    if env:
        return Path(env)
    candidates = []
    if os.environ.get("CARGO_TARGET_DIR"):
        candidates.append(Path(os.environ["CARGO_TARGET_DIR"]) / "release" / "volcast")
    candidates.append(REPO / "target" / "release" / "volcast")
    for c in candidates:
        if c.is_file():
            return c
    found = shutil.which("volcast")
    return Path(found) if found else None


@pytest.fixture(scope="session")
def cli():
    path = find_cli()
    if path is None or not path.is_file():
        pytest.skip(
            "the volcast CLI is not built (cargo build -p volcast-cli --release, or set VOLCAST_BIN)"
        )

    def run(*args, check=True):
        p = subprocess.run([str(path), *map(str, args)], capture_output=True, text=True)
        if check and p.returncode != 0:
            raise AssertionError(f"volcast {' '.join(map(str, args))} failed: {p.stderr}")
        return p

    return run


@pytest.fixture(scope="session")
def data():
    if not DATA.is_dir():
        pytest.skip(f"shared data folder {DATA} is absent")
    return DATA
