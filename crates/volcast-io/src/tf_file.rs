//! Transfer functions from the command line: a preset name or a JSON file.

use std::path::Path;

use volcast::{presets, TransferFunction};

use crate::IoError;

/// `spec` is a preset name (see `volcast tf list`) or a path to a `.json` file.
pub fn load_transfer_function(spec: &str) -> Result<TransferFunction, IoError> {
    let path = Path::new(spec);
    let looks_like_file = spec.ends_with(".json") || spec.contains('/') || path.exists();
    if !looks_like_file {
        return presets::preset(spec).map_err(|e| IoError::invalid(spec, e.to_string()));
    }
    let meta = std::fs::metadata(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => IoError::NotFound(path.to_path_buf()),
        _ => IoError::os(path, e),
    })?;
    if meta.len() > 16 << 20 {
        return Err(IoError::invalid(
            path,
            "transfer-function file is larger than 16 MiB",
        ));
    }
    let text = std::fs::read_to_string(path).map_err(|e| IoError::os(path, e))?;
    TransferFunction::from_json(&text).map_err(|e| IoError::invalid(path, e.to_string()))
}
