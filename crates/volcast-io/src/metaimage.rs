//! MetaImage (ITK): `.mha` with the data after the header (`ElementDataFile = LOCAL`) and
//! `.mhd` with a separate data file; `CompressedData` (zlib), `ElementSpacing`, `Offset`,
//! `TransformMatrix` (each group of three numbers is the world direction of one index axis,
//! in ITK's LPS world), byte order.

use std::path::{Path, PathBuf};

use crate::format::{
    self, inflate_exact, os_error, parse_dim, parse_numbers, slice_exact, Geometry, Layout,
    SampleType, VolumeFormat,
};
use crate::mmap;
use crate::nrrd::has_ext;
use crate::{IoError, LoadOptions, Loaded};

pub struct MetaImage;

impl VolumeFormat for MetaImage {
    fn name(&self) -> &'static str {
        "MetaImage"
    }
    fn detect(&self, path: &Path, head: &[u8]) -> bool {
        has_ext(path, &["mha", "mhd"])
            || head.starts_with(b"ObjectType") && head.windows(5).any(|w| w == b"Image")
            || head.starts_with(b"NDims")
    }
    fn load(&self, path: &Path, options: &LoadOptions) -> Result<Loaded, IoError> {
        let bytes = format::read_file(path, format::MAX_FILE)?;
        from_bytes(path, &bytes, options)
    }
}

fn element_type(path: &Path, t: &str) -> Result<SampleType, IoError> {
    Ok(match t {
        "MET_UCHAR" => SampleType::U8,
        "MET_CHAR" => SampleType::I8,
        "MET_USHORT" => SampleType::U16,
        "MET_SHORT" => SampleType::I16,
        "MET_UINT" => SampleType::U32,
        "MET_INT" => SampleType::I32,
        "MET_FLOAT" => SampleType::F32,
        "MET_DOUBLE" => SampleType::F64,
        other => {
            return Err(IoError::invalid(
                path,
                format!("MetaImage ElementType '{other}' is not supported"),
            ))
        }
    })
}

/// Reads a MetaImage from memory; an external data file is looked up beside `path`.
pub fn from_bytes(path: &Path, bytes: &[u8], options: &LoadOptions) -> Result<Loaded, IoError> {
    let mut fields: Vec<(String, String)> = Vec::new();
    let mut pos = 0usize;
    let mut data_start = None;
    while pos < bytes.len() {
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|e| pos + e)
            .unwrap_or(bytes.len());
        let line = std::str::from_utf8(&bytes[pos..end])
            .map_err(|_| IoError::invalid(path, "MetaImage header line is not text"))?
            .trim();
        pos = (end + 1).min(bytes.len());
        if line.is_empty() {
            continue;
        }
        let (k, v) = line.split_once('=').ok_or_else(|| {
            IoError::invalid(
                path,
                format!("MetaImage header line '{line}' is not 'Key = Value'"),
            )
        })?;
        let k = k.trim().to_string();
        let last = k.eq_ignore_ascii_case("ElementDataFile");
        fields.push((k, v.trim().to_string()));
        if last {
            data_start = Some(pos);
            break;
        }
        if fields.len() > 1000 {
            return Err(IoError::invalid(
                path,
                "MetaImage header has over 1000 lines",
            ));
        }
    }
    let get = |k: &str| {
        fields
            .iter()
            .find(|(f, _)| f.eq_ignore_ascii_case(k))
            .map(|(_, v)| v.as_str())
    };
    let need = |k: &str| {
        get(k).ok_or_else(|| IoError::invalid(path, format!("MetaImage header has no {k}")))
    };
    let truthy = |k: &str| get(k).is_some_and(|v| v.eq_ignore_ascii_case("true") || v == "1");
    let ndims: usize = need("NDims")?
        .parse()
        .map_err(|_| IoError::invalid(path, "MetaImage NDims is not a number"))?;
    if !(2..=3).contains(&ndims) {
        return Err(IoError::invalid(
            path,
            format!("MetaImage with NDims = {ndims}: only 2-D and 3-D images are supported"),
        ));
    }
    let sizes: Vec<&str> = need("DimSize")?.split_whitespace().collect();
    if sizes.len() != ndims {
        return Err(IoError::invalid(
            path,
            format!(
                "MetaImage DimSize has {} numbers for NDims = {ndims}",
                sizes.len()
            ),
        ));
    }
    let mut dims = [1usize; 3];
    for (a, s) in sizes.iter().enumerate() {
        dims[a] = parse_dim(path, "MetaImage DimSize", s)?;
    }
    if let Some(c) = get("ElementNumberOfChannels") {
        if c.trim() != "1" {
            return Err(IoError::invalid(
                path,
                format!("MetaImage with {c} channels: only scalar images are supported"),
            ));
        }
    }
    let ty = element_type(path, need("ElementType")?)?;
    let big_endian = truthy("BinaryDataByteOrderMSB") || truthy("ElementByteOrderMSB");
    if get("BinaryData").is_some_and(|v| v.eq_ignore_ascii_case("false")) {
        return Err(IoError::invalid(
            path,
            "MetaImage with ASCII data (BinaryData = False) is not supported",
        ));
    }
    let layout = Layout {
        dims,
        ty,
        big_endian,
        rescale: None,
    };
    let want = layout.byte_len(path)?;

    let nums = |k: &str, n: usize| -> Result<Option<Vec<f64>>, IoError> {
        match get(k) {
            None => Ok(None),
            Some(v) => {
                let x = parse_numbers(v)
                    .filter(|x| x.len() == n && x.iter().all(|f| f.is_finite()))
                    .ok_or_else(|| {
                        IoError::invalid(path, format!("MetaImage {k} '{v}' is not {n} numbers"))
                    })?;
                Ok(Some(x))
            }
        }
    };
    let mut geometry = Geometry::default();
    if let Some(s) = nums("ElementSpacing", ndims)?.or(nums("ElementSize", ndims)?) {
        for (a, v) in s.iter().enumerate() {
            if *v <= 0.0 {
                return Err(IoError::invalid(
                    path,
                    format!("MetaImage ElementSpacing {v} must be positive"),
                ));
            }
            geometry.spacing[a] = *v;
        }
    }
    if let Some(o) = nums("Offset", ndims)?
        .or(nums("Position", ndims)?)
        .or(nums("Origin", ndims)?)
    {
        geometry.origin[..ndims].copy_from_slice(&o);
    }
    let mut orientation = "none in the file (identity)".to_string();
    let tm = nums("TransformMatrix", ndims * ndims)?
        .or(nums("Rotation", ndims * ndims)?)
        .or(nums("Orientation", ndims * ndims)?);
    if let Some(m) = tm {
        let mut cols = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        for (c, col) in cols.iter_mut().enumerate().take(ndims) {
            for r in 0..ndims {
                col[r] = m[c * ndims + r];
            }
            if ndims == 2 {
                col[2] = 0.0;
            }
        }
        let identity = cols == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        geometry.direction = Some(cols);
        orientation = if identity {
            "TransformMatrix (identity, LPS)".into()
        } else {
            "TransformMatrix (LPS)".into()
        };
    }
    let mut notes = Vec::new();
    if let Some(ao) = get("AnatomicalOrientation") {
        notes.push(format!(
            "AnatomicalOrientation = {ao} is informational; the TransformMatrix is used (as ITK does)"
        ));
    }
    let compressed = truthy("CompressedData");
    let file = need("ElementDataFile")?;
    let header_size: i64 = match get("HeaderSize") {
        Some(h) => h.parse().map_err(|_| {
            IoError::invalid(
                path,
                format!("MetaImage HeaderSize '{h}' is not an integer"),
            )
        })?,
        None => 0,
    };
    let owned;
    let (data, data_path, what): (&[u8], PathBuf, &str) = if file.eq_ignore_ascii_case("LOCAL") {
        (
            &bytes[data_start.unwrap_or(bytes.len())..],
            path.to_path_buf(),
            "MetaImage local data",
        )
    } else {
        if file.eq_ignore_ascii_case("LIST")
            || file.contains('%')
            || file.split_whitespace().count() > 1
        {
            return Err(IoError::invalid(
                path,
                format!("MetaImage ElementDataFile '{file}': lists and patterns of files are not supported"),
            ));
        }
        let dp = path.parent().unwrap_or(Path::new(".")).join(file);
        let meta = std::fs::metadata(&dp).map_err(|e| {
            IoError::invalid(
                path,
                format!("data file {}: {}", dp.display(), os_error(&dp, e)),
            )
        })?;
        if meta.len() > format::MAX_FILE {
            return Err(IoError::invalid(&dp, "MetaImage data file is too large"));
        }
        // Uncompressed samples in the engines' type and the host's byte order: map the data
        // file (falls through to reading it, and to its size checks, when that is not safe).
        if !compressed && header_size >= -1 {
            let offset = (header_size >= 0).then_some(header_size as u64);
            if let Some(data) = mmap::map_data_file(&dp, offset, want, &layout, options) {
                notes.push(mmap::NOTE.to_string());
                return format::build_volume(
                    path,
                    layout.dims,
                    data,
                    geometry,
                    "MetaImage (.mhd + data file)",
                    &orientation,
                    ty.name(),
                    notes,
                    options,
                );
            }
        }
        owned = std::fs::read(&dp).map_err(|e| os_error(&dp, e))?;
        (&owned[..], dp, "MetaImage data file")
    };
    let voxels: std::borrow::Cow<[u8]> = if compressed {
        let mut d = data;
        if let Some(cs) = get("CompressedDataSize") {
            let cs: u64 = cs.parse().map_err(|_| {
                IoError::invalid(
                    path,
                    format!("MetaImage CompressedDataSize '{cs}' is not a size"),
                )
            })?;
            if cs > d.len() as u64 {
                return Err(IoError::invalid(
                    &data_path,
                    format!(
                        "{what} is truncated: CompressedDataSize is {cs} but {} bytes follow",
                        d.len()
                    ),
                ));
            }
            d = &d[..cs as usize];
        }
        inflate_exact(&data_path, d, want, what)?.into()
    } else {
        let off = if header_size == -1 {
            (data.len() as u64).checked_sub(want).ok_or_else(|| {
                IoError::invalid(
                    &data_path,
                    format!("{what} is truncated: {} bytes, {want} needed", data.len()),
                )
            })?
        } else if header_size >= 0 {
            header_size as u64
        } else {
            return Err(IoError::invalid(
                path,
                format!("MetaImage HeaderSize {header_size} is negative"),
            ));
        };
        slice_exact(&data_path, data, off, want, what)?.into()
    };
    let fmt = match (file.eq_ignore_ascii_case("LOCAL"), compressed) {
        (true, true) => "MetaImage (.mha, zlib)",
        (true, false) => "MetaImage (.mha)",
        (false, true) => "MetaImage (.mhd + data file, zlib)",
        (false, false) => "MetaImage (.mhd + data file)",
    };
    format::finish(
        path,
        &layout,
        &voxels,
        geometry,
        fmt,
        &orientation,
        notes,
        options,
    )
}
