//! Readers and writers of files for volcast: volumes, images, transfer functions.
//! Every error names the file and what is wrong with it.

pub mod error;
pub mod png_out;
pub mod raw;
pub mod tf_file;

use std::path::{Path, PathBuf};

pub use error::IoError;
pub use png_out::{read_png_rgba8, write_png};
pub use tf_file::load_transfer_function;

use volcast::{Volume, VoxelType};

/// Overrides for headerless files (and for files whose header the user corrects).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadOptions {
    pub dims: Option<[usize; 3]>,
    pub voxel_type: Option<VoxelType>,
    pub spacing: Option<[f64; 3]>,
}

/// A loaded volume and what was learnt on the way.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub volume: Volume,
    /// Human-readable format name, e.g. "raw (Open SciVis name)".
    pub format: String,
    /// Conversions and corrections applied, for `volcast info`.
    pub notes: Vec<String>,
    /// The file it came from (`None` for built-ins).
    pub source: Option<PathBuf>,
}

/// Loads `spec`: a `builtin:` name or a path.
pub fn load(spec: &str, options: &LoadOptions) -> Result<Loaded, IoError> {
    if spec.starts_with("builtin:") {
        let volume = volcast::phantom::builtin(spec).map_err(|e| IoError::Invalid {
            path: PathBuf::from(spec),
            reason: e.to_string(),
        })?;
        let volume = match options.spacing {
            Some(s) => volume.with_spacing(s).map_err(|e| IoError::Invalid {
                path: PathBuf::from(spec),
                reason: e.to_string(),
            })?,
            None => volume,
        };
        return Ok(Loaded {
            volume,
            format: "built-in".into(),
            notes: vec![],
            source: None,
        });
    }
    let path = Path::new(spec);
    if !path.exists() {
        return Err(IoError::NotFound(path.to_path_buf()));
    }
    raw::load_raw(path, options)
}
