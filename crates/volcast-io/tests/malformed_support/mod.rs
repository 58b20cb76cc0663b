//! The files of `tests/malformed/` (shared by the test binaries that load them all).

use std::path::{Path, PathBuf};

use volcast_io::{load, LoadOptions};

/// The folder of malformed files.
pub fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/malformed")
}

/// Every malformed file (not its notes), sorted; at least twenty of them.
pub fn files() -> Vec<PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|e| e != "md"))
        .collect();
    files.sort();
    assert!(files.len() >= 20, "only {} malformed files", files.len());
    files
}

/// The error loading malformed file `name` gives (it must not load).
#[allow(dead_code)] // not every test binary that shares this module asks for errors
pub fn error_of(name: &str) -> String {
    match load(dir().join(name).to_str().unwrap(), &LoadOptions::default()) {
        Ok(l) => panic!("{name} loaded as {:?}", l.volume.dims()),
        Err(e) => e.to_string(),
    }
}
