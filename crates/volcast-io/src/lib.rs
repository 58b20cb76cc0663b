//! Readers and writers of files for volcast: volumes, images, transfer functions.
//! Every error names the file and what is wrong with it.

pub mod dicom;
pub mod error;
pub mod fetch;
pub mod format;
pub mod metaimage;
pub mod mmap;
pub mod nifti;
pub mod npy;
pub mod nrrd;
pub mod png_out;
pub mod raw;
pub mod tf_file;
pub mod tiff_stack;
pub mod vti;
pub mod zipped;

use std::path::{Path, PathBuf};

pub use error::IoError;
pub use png_out::{read_png_rgba8, write_png};
pub use tf_file::load_transfer_function;

use format::VolumeFormat as _;
use volcast::{Volume, VoxelType};

/// Overrides for headerless files (and for files whose header the user corrects).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadOptions {
    pub dims: Option<[usize; 3]>,
    pub voxel_type: Option<VoxelType>,
    pub spacing: Option<[f64; 3]>,
    /// Which DICOM series to read from a folder holding several (1-based number or UID).
    pub series: Option<String>,
    /// Read uncompressed voxels into memory instead of memory-mapping the file (see
    /// [`mmap`] for when files are mapped, and why a mapped file must not change).
    pub no_mmap: bool,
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
    /// The sample type in the file (e.g. "int8", "float64"), before any conversion.
    pub stored_type: String,
    /// Where the orientation came from, e.g. "sform (code 1), RAS converted to LPS".
    pub orientation: String,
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
            stored_type: String::new(),
            orientation: "built-in (identity)".into(),
        });
    }
    load_path(Path::new(spec), options)
}

/// Every volume reader, in the order they are asked whether they claim a file.
pub fn formats() -> [&'static dyn format::VolumeFormat; 8] {
    [
        &nifti::Nifti,
        &nrrd::Nrrd,
        &metaimage::MetaImage,
        &vti::Vti,
        &npy::Npy,
        &dicom::Dicom,
        &tiff_stack::Tiff,
        &zipped::Zip,
    ]
}

/// Loads a file or a folder (a DICOM series or a stack of TIFF slices).
pub fn load_path(path: &Path, options: &LoadOptions) -> Result<Loaded, IoError> {
    let meta = std::fs::metadata(path).map_err(|e| format::os_error(path, e))?;
    if meta.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| IoError::os(path, e))?
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.is_file())
            .collect();
        files.sort();
        return load_files_as(path, &files, options);
    }
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let lower = name.to_ascii_lowercase();
    let is_raw = lower.ends_with(".raw") || lower.ends_with(".raw.gz");
    let mut head = vec![0u8; 1024];
    let n = {
        use std::io::Read;
        let mut f = std::fs::File::open(path).map_err(|e| format::os_error(path, e))?;
        let mut n = 0;
        while n < head.len() {
            match f.read(&mut head[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) => return Err(IoError::os(path, e)),
            }
        }
        n
    };
    head.truncate(n);
    if !is_raw {
        for f in formats() {
            if f.detect(path, &head) {
                return f.load(path, options);
            }
        }
    }
    if is_raw || options.dims.is_some() {
        return raw::load_raw(path, options);
    }
    Err(IoError::invalid(
        path,
        "unknown volume format: expected .raw (with dims in the name or --dims), .nrrd/.nhdr, .nii/.nii.gz, .mha/.mhd, .vti, .npy, .tif, .dcm, a .zip of DICOM images or a folder of DICOM or TIFF slices",
    ))
}

/// Loads a list of files as one volume: DICOM images of one series, or TIFF slices.
pub fn load_files(files: &[PathBuf], options: &LoadOptions) -> Result<Loaded, IoError> {
    let label = files
        .first()
        .and_then(|f| f.parent())
        .map(Path::to_path_buf)
        .unwrap_or_default();
    load_files_as(&label, files, options)
}

fn load_files_as(
    label: &Path,
    files: &[PathBuf],
    options: &LoadOptions,
) -> Result<Loaded, IoError> {
    if files.is_empty() {
        return Err(IoError::invalid(label, "holds no files"));
    }
    let mut any_dicom = false;
    let mut tiffs = Vec::new();
    for f in files {
        let mut head = [0u8; 132];
        let ok = std::fs::File::open(f)
            .and_then(|mut h| std::io::Read::read_exact(&mut h, &mut head))
            .is_ok();
        if ok && dicom::is_dicom_head(&head) {
            any_dicom = true;
        } else if tiff_stack::Tiff.detect(f, if ok { &head[..] } else { &[] }) {
            tiffs.push(f.clone());
        }
    }
    if any_dicom {
        return dicom::from_files(label, files, options);
    }
    if !tiffs.is_empty() {
        tiffs.sort_by(|a, b| {
            let n = |p: &PathBuf| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .unwrap_or("")
                    .to_string()
            };
            tiff_stack::natural_cmp(&n(a), &n(b))
        });
        return tiff_stack::from_files(label, &tiffs, options);
    }
    Err(IoError::invalid(
        label,
        format!(
            "holds no DICOM images and no TIFF slices ({} files)",
            files.len()
        ),
    ))
}
