//! NRRD (teem): attached (`.nrrd`) and detached (`.nhdr` + `data file:`) headers, raw,
//! gzip and ascii encodings, either endianness, `space directions`/`space origin` (LPS,
//! RAS and LAS spaces) or `spacings`.

use std::path::{Path, PathBuf};

use crate::format::{
    self, inflate_exact, os_error, parse_dim, parse_numbers, ras_to_lps, slice_exact, Geometry,
    Layout, SampleType, VolumeFormat,
};
use crate::mmap;
use crate::{IoError, LoadOptions, Loaded};

pub struct Nrrd;

impl VolumeFormat for Nrrd {
    fn name(&self) -> &'static str {
        "NRRD"
    }
    fn detect(&self, path: &Path, head: &[u8]) -> bool {
        head.starts_with(b"NRRD000") || has_ext(path, &["nrrd", "nhdr"])
    }
    fn load(&self, path: &Path, options: &LoadOptions) -> Result<Loaded, IoError> {
        let bytes = format::read_file(path, format::MAX_FILE)?;
        from_bytes(path, &bytes, options)
    }
}

pub(crate) fn has_ext(path: &Path, exts: &[&str]) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| exts.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

fn sample_type(path: &Path, t: &str) -> Result<SampleType, IoError> {
    Ok(match t.trim() {
        "signed char" | "int8" | "int8_t" => SampleType::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => SampleType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            SampleType::I16
        }
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => {
            SampleType::U16
        }
        "int" | "signed int" | "int32" | "int32_t" => SampleType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => SampleType::U32,
        "float" => SampleType::F32,
        "double" => SampleType::F64,
        other => {
            return Err(IoError::invalid(
                path,
                format!("NRRD type '{other}' is not supported (8-, 16-, 32-bit integers, float, double are)"),
            ))
        }
    })
}

/// A vector like `(1,0,0)`, or `none`.
fn parse_vector(text: &str) -> Option<[f64; 3]> {
    let t = text.trim().strip_prefix('(')?.strip_suffix(')')?;
    let v = parse_numbers(t)?;
    (v.len() == 3).then(|| [v[0], v[1], v[2]])
}

fn parse_vectors(text: &str) -> Option<Vec<Option<[f64; 3]>>> {
    text.split_whitespace()
        .map(|w| {
            if w == "none" {
                Some(None)
            } else {
                parse_vector(w).map(Some)
            }
        })
        .collect()
}

/// Reads an NRRD from memory; a detached data file is looked up beside `path`.
pub fn from_bytes(path: &Path, bytes: &[u8], options: &LoadOptions) -> Result<Loaded, IoError> {
    if !bytes.starts_with(b"NRRD000") {
        return Err(IoError::invalid(
            path,
            "not an NRRD file (no NRRD000x magic)",
        ));
    }
    // The header ends at the first empty line (attached data follows) or at the end.
    let mut pos = 0usize;
    let mut lines = Vec::new();
    let mut data_start = None;
    while pos < bytes.len() {
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|e| pos + e)
            .unwrap_or(bytes.len());
        let mut line = &bytes[pos..end];
        if line.ends_with(b"\r") {
            line = &line[..line.len() - 1];
        }
        pos = end + 1;
        if line.is_empty() {
            data_start = Some(pos.min(bytes.len()));
            break;
        }
        let line = std::str::from_utf8(line)
            .map_err(|_| IoError::invalid(path, "NRRD header line is not text"))?;
        lines.push(line);
        if lines.len() > 10_000 {
            return Err(IoError::invalid(path, "NRRD header has over 10000 lines"));
        }
    }
    let mut fields: Vec<(String, &str)> = Vec::new();
    for line in &lines[1..] {
        if line.starts_with('#') {
            continue;
        }
        if line.contains(":=") {
            continue; // key/value pair, not a field
        }
        let Some((k, v)) = line.split_once(": ") else {
            return Err(IoError::invalid(
                path,
                format!("NRRD header line '{line}' is not 'field: value'"),
            ));
        };
        fields.push((k.trim().to_ascii_lowercase(), v.trim()));
    }
    let get = |k: &str| fields.iter().find(|(f, _)| f == k).map(|(_, v)| *v);
    let need = |k: &str| {
        get(k).ok_or_else(|| IoError::invalid(path, format!("NRRD header has no '{k}' field")))
    };
    let ty = sample_type(path, need("type")?)?;
    let dimension = need("dimension")?;
    let sizes: Vec<&str> = need("sizes")?.split_whitespace().collect();
    let ndim: usize = dimension.parse().map_err(|_| {
        IoError::invalid(
            path,
            format!("NRRD dimension '{dimension}' is not a number"),
        )
    })?;
    if ndim != sizes.len() {
        return Err(IoError::invalid(
            path,
            format!("NRRD dimension {ndim} but {} sizes", sizes.len()),
        ));
    }
    if !(2..=3).contains(&ndim) {
        return Err(IoError::invalid(
            path,
            format!("NRRD with {ndim} axes: only 2-D and 3-D scalar volumes are supported"),
        ));
    }
    let mut dims = [1usize; 3];
    for (a, s) in sizes.iter().enumerate() {
        dims[a] = parse_dim(path, "NRRD sizes", s)?;
    }
    if let Some(kinds) = get("kinds") {
        for k in kinds.split_whitespace() {
            if !matches!(k, "domain" | "space" | "time" | "???" | "none") {
                return Err(IoError::invalid(
                    path,
                    format!(
                        "NRRD axis kind '{k}': only scalar volumes (domain axes) are supported"
                    ),
                ));
            }
        }
    }
    let big_endian = match get("endian") {
        Some("big") => true,
        Some("little") | None => false,
        Some(other) => {
            return Err(IoError::invalid(
                path,
                format!("NRRD endian '{other}' is neither little nor big"),
            ))
        }
    };
    let encoding = need("encoding")?;
    let layout = Layout {
        dims,
        ty,
        big_endian,
        rescale: None,
    };
    let want = layout.byte_len(path)?;
    let mut notes = Vec::new();

    // Geometry.
    let mut geometry = Geometry::default();
    let mut orientation = "none in the file (identity)".to_string();
    let space = get("space").map(|s| s.to_ascii_lowercase());
    if let Some(dirs) = get("space directions") {
        let v = parse_vectors(dirs).ok_or_else(|| {
            IoError::invalid(
                path,
                format!("NRRD space directions '{dirs}' are not vectors"),
            )
        })?;
        let axes: Vec<[f64; 3]> = v.into_iter().flatten().collect();
        if axes.len() != ndim && !(ndim == 2 && axes.len() == 2) {
            return Err(IoError::invalid(
                path,
                format!(
                    "NRRD space directions give {} vectors for {ndim} axes",
                    axes.len()
                ),
            ));
        }
        let mut ax = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        ax[..axes.len()].copy_from_slice(&axes);
        if ndim == 2 {
            let c = cross(ax[0], ax[1]);
            let n = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            ax[2] = if n > 0.0 {
                [c[0] / n, c[1] / n, c[2] / n]
            } else {
                [0.0, 0.0, 1.0]
            };
        }
        let origin = match get("space origin") {
            Some(o) => parse_vector(o).ok_or_else(|| {
                IoError::invalid(path, format!("NRRD space origin '{o}' is not a vector"))
            })?,
            None => [0.0; 3],
        };
        type Conv = fn([f64; 3]) -> [f64; 3];
        let (conv, name): (Conv, &str) = match space.as_deref() {
            Some("left-posterior-superior" | "lps") => (|v| v, "LPS"),
            Some("right-anterior-superior" | "ras") => (ras_to_lps, "RAS, converted to LPS"),
            Some("left-anterior-superior" | "las") => {
                (|v| [v[0], -v[1], v[2]], "LAS, converted to LPS")
            }
            Some(other) => {
                notes.push(format!("NRRD space '{other}' taken as LPS"));
                (|v| v, "taken as LPS")
            }
            None => (|v| v, "no space field, taken as LPS"),
        };
        let axes_lps = [conv(ax[0]), conv(ax[1]), conv(ax[2])];
        geometry = Geometry::from_axes(axes_lps, conv(origin)).ok_or_else(|| {
            IoError::invalid(
                path,
                format!("NRRD space directions '{dirs}' contain a zero or non-finite vector"),
            )
        })?;
        orientation = format!("space directions ({name})");
    } else if let Some(sp) = get("spacings") {
        let v: Vec<f64> = sp
            .split_whitespace()
            .map(|s| s.parse::<f64>().unwrap_or(f64::NAN))
            .collect();
        for (a, s) in v.iter().take(3).enumerate() {
            if s.is_finite() && *s > 0.0 {
                geometry.spacing[a] = *s;
            } else if !s.is_nan() {
                return Err(IoError::invalid(
                    path,
                    format!("NRRD spacings '{sp}': spacing must be positive"),
                ));
            }
        }
        orientation = "spacings only (identity)".into();
    }

    // Data: attached after the blank line, or in a detached file.
    let detached = get("data file").or(get("datafile"));
    let owned;
    let (data, data_path): (&[u8], PathBuf) = match detached {
        Some(f) => {
            if f.starts_with("LIST") || f.split_whitespace().count() > 1 {
                return Err(IoError::invalid(
                    path,
                    format!(
                        "NRRD data file '{f}': lists and patterns of data files are not supported"
                    ),
                ));
            }
            let dp = path.parent().unwrap_or(Path::new(".")).join(f);
            let meta = std::fs::metadata(&dp).map_err(|e| {
                IoError::invalid(
                    path,
                    format!("data file {}: {}", dp.display(), os_error(&dp, e)),
                )
            })?;
            if meta.len() > format::MAX_FILE {
                return Err(IoError::invalid(&dp, "NRRD data file is too large"));
            }
            // Raw samples in the engines' type and the host's byte order: map the data file
            // (falls through to reading it, and to its size checks, when that is not safe).
            if encoding == "raw" && get("line skip").is_none() {
                let offset = match get("byte skip").map(str::parse::<i64>) {
                    None => Some(Some(0)),
                    Some(Ok(-1)) => Some(None),
                    Some(Ok(s)) if s >= 0 => Some(Some(s as u64)),
                    Some(_) => None,
                };
                if let Some(data) =
                    offset.and_then(|o| mmap::map_data_file(&dp, o, want, &layout, options))
                {
                    notes.push(mmap::NOTE.to_string());
                    return format::build_volume(
                        path,
                        layout.dims,
                        data,
                        geometry,
                        "NRRD (raw)",
                        &orientation,
                        ty.name(),
                        notes,
                        options,
                    );
                }
            }
            owned = std::fs::read(&dp).map_err(|e| os_error(&dp, e))?;
            (&owned[..], dp)
        }
        None => {
            let start = data_start.ok_or_else(|| {
                IoError::invalid(
                    path,
                    "NRRD header has neither attached data (after an empty line) nor a data file",
                )
            })?;
            (&bytes[start..], path.to_path_buf())
        }
    };
    let data = skip_lines(&data_path, data, get("line skip"))?;
    let byte_skip: i64 = get("byte skip").map_or(Ok(0), |s| {
        s.parse()
            .map_err(|_| IoError::invalid(path, format!("NRRD byte skip '{s}' is not an integer")))
    })?;
    let what = if detached.is_some() {
        "NRRD data file"
    } else {
        "NRRD attached data"
    };
    let (voxels, fmt): (std::borrow::Cow<[u8]>, &str) = match encoding {
        "raw" => {
            let off = if byte_skip == -1 {
                (data.len() as u64).checked_sub(want).ok_or_else(|| {
                    IoError::invalid(
                        &data_path,
                        format!("{what} is truncated: {} bytes, {want} needed", data.len()),
                    )
                })?
            } else if byte_skip >= 0 {
                byte_skip as u64
            } else {
                return Err(IoError::invalid(
                    path,
                    format!("NRRD byte skip {byte_skip} is negative"),
                ));
            };
            let s = slice_exact(&data_path, data, off, want, what)?;
            if off + want < data.len() as u64 && detached.is_none() {
                notes.push(format!(
                    "{} bytes after the voxels ignored",
                    data.len() as u64 - off - want
                ));
            }
            (s.into(), "NRRD (raw)")
        }
        "gzip" | "gz" => {
            let off = byte_skip.max(0) as usize;
            if off > data.len() {
                return Err(IoError::invalid(
                    &data_path,
                    format!("{what}: byte skip {off} is past the end"),
                ));
            }
            (
                inflate_exact(&data_path, &data[off..], want, what)?.into(),
                "NRRD (gzip)",
            )
        }
        "ascii" | "text" | "txt" => {
            let text = std::str::from_utf8(data).map_err(|_| {
                IoError::invalid(&data_path, format!("{what}: ascii data is not text"))
            })?;
            let count = (want / ty.size() as u64) as usize;
            let mut out = Vec::with_capacity(count.min(data.len()) * 8);
            let mut n = 0usize;
            for w in text
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|w| !w.is_empty())
            {
                let v: f64 = w.parse().map_err(|_| {
                    IoError::invalid(&data_path, format!("{what}: '{w}' is not a number"))
                })?;
                if n == count {
                    return Err(IoError::invalid(
                        &data_path,
                        format!("{what} holds more than {count} values"),
                    ));
                }
                out.extend_from_slice(&v.to_le_bytes());
                n += 1;
            }
            if n != count {
                return Err(IoError::invalid(
                    &data_path,
                    format!("{what} is truncated: {n} of {count} values"),
                ));
            }
            let l2 = Layout {
                ty: SampleType::F64,
                big_endian: false,
                ..layout.clone()
            };
            let mut loaded = format::finish(
                path,
                &l2,
                &out,
                geometry,
                "NRRD (ascii)",
                &orientation,
                notes,
                options,
            )?;
            // Integer types written as text come back as integers.
            loaded.stored_type = ty.name().into();
            return Ok(loaded);
        }
        other => {
            return Err(IoError::invalid(
                path,
                format!("NRRD encoding '{other}' is not supported (raw, gzip and ascii are)"),
            ))
        }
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

fn skip_lines<'a>(path: &Path, data: &'a [u8], n: Option<&str>) -> Result<&'a [u8], IoError> {
    let Some(n) = n else { return Ok(data) };
    let n: usize = n
        .parse()
        .map_err(|_| IoError::invalid(path, format!("NRRD line skip '{n}' is not a count")))?;
    let mut d = data;
    for _ in 0..n {
        let e = d.iter().position(|&b| b == b'\n').ok_or_else(|| {
            IoError::invalid(path, "NRRD line skip goes past the end of the data")
        })?;
        d = &d[e + 1..];
    }
    Ok(d)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
