//! NumPy `.npy` (format versions 1 to 3): a 2-D or 3-D array of bool, integers up to 32 bits
//! or floats, C order (shape `[z, y, x]`) or Fortran order (shape `[x, y, z]`). A small
//! parser: the header is a Python dict literal with three keys.

use std::path::Path;

use crate::format::{self, slice_exact, Geometry, Layout, SampleType, VolumeFormat};
use crate::nrrd::has_ext;
use crate::{IoError, LoadOptions, Loaded};

pub struct Npy;

impl VolumeFormat for Npy {
    fn name(&self) -> &'static str {
        "NumPy"
    }
    fn detect(&self, path: &Path, head: &[u8]) -> bool {
        head.starts_with(b"\x93NUMPY") || has_ext(path, &["npy"])
    }
    fn load(&self, path: &Path, options: &LoadOptions) -> Result<Loaded, IoError> {
        let bytes = format::read_file(path, format::MAX_FILE)?;
        from_bytes(path, &bytes, options)
    }
}

/// The value of `'key':` in the header dict, up to the next top-level comma.
fn dict_value<'a>(h: &'a str, key: &str) -> Option<&'a str> {
    let k1 = format!("'{key}'");
    let k2 = format!("\"{key}\"");
    let at = h
        .find(&k1)
        .map(|i| i + k1.len())
        .or(h.find(&k2).map(|i| i + k2.len()))?;
    let rest = h[at..].trim_start().strip_prefix(':')?.trim_start();
    if rest.starts_with('(') {
        let end = rest.find(')')?;
        return Some(&rest[..=end]);
    }
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    Some(rest[..end].trim())
}

pub fn from_bytes(path: &Path, bytes: &[u8], options: &LoadOptions) -> Result<Loaded, IoError> {
    let err = |m: String| IoError::invalid(path, m);
    if !bytes.starts_with(b"\x93NUMPY") || bytes.len() < 10 {
        return Err(err("not a NumPy .npy file (no \\x93NUMPY magic)".into()));
    }
    let major = bytes[6];
    let (hlen, start): (usize, usize) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(err(".npy header is truncated".into()));
            }
            (
                u32::from_le_bytes(bytes[8..12].try_into().expect("4")) as usize,
                12,
            )
        }
        v => return Err(err(format!(".npy format version {v} is not supported"))),
    };
    let end = start
        .checked_add(hlen)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| {
            err(format!(
                ".npy header of {hlen} bytes runs past the end of the file"
            ))
        })?;
    let header = std::str::from_utf8(&bytes[start..end])
        .map_err(|_| err(".npy header is not text".into()))?;
    let descr = dict_value(header, "descr")
        .map(|d| d.trim_matches(|c| c == '\'' || c == '"'))
        .ok_or_else(|| err(format!(".npy header has no 'descr': {header}")))?;
    let fortran = match dict_value(header, "fortran_order") {
        Some("True") => true,
        Some("False") => false,
        other => {
            return Err(err(format!(
                ".npy fortran_order {other:?} is not True or False"
            )))
        }
    };
    let shape_text =
        dict_value(header, "shape").ok_or_else(|| err(".npy header has no 'shape'".into()))?;
    let shape: Vec<i64> = shape_text
        .trim_start_matches('(')
        .trim_end_matches(')')
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.trim_end_matches('L').parse::<i64>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            err(format!(
                ".npy shape {shape_text} is not a tuple of integers"
            ))
        })?;
    if !(2..=3).contains(&shape.len()) {
        return Err(err(format!(
            ".npy array of shape {shape_text}: only 2-D and 3-D arrays are volumes"
        )));
    }
    let mut sizes = [1usize; 3];
    for (i, &s) in shape.iter().enumerate() {
        if s <= 0 || s as u64 > format::MAX_VOXELS {
            return Err(err(format!(
                ".npy shape {shape_text}: size {s} must be positive and sane"
            )));
        }
        sizes[i] = s as usize;
    }
    // x fastest: C order lists the slowest axis first.
    let dims = if fortran {
        [
            sizes[0],
            sizes[1],
            if shape.len() == 3 { sizes[2] } else { 1 },
        ]
    } else if shape.len() == 3 {
        [sizes[2], sizes[1], sizes[0]]
    } else {
        [sizes[1], sizes[0], 1]
    };
    if !descr.is_ascii() {
        return Err(err(format!(".npy dtype '{descr}' is not supported")));
    }
    let (order, kind) = descr.split_at(descr.len().min(1));
    let (big_endian, kind) = match order {
        "<" | "|" | "=" => (false, kind),
        ">" => (true, kind),
        _ => (false, descr),
    };
    let ty = match kind {
        "u1" | "b1" => SampleType::U8,
        "i1" => SampleType::I8,
        "u2" => SampleType::U16,
        "i2" => SampleType::I16,
        "u4" => SampleType::U32,
        "i4" => SampleType::I32,
        "f4" => SampleType::F32,
        "f8" => SampleType::F64,
        _ => {
            return Err(err(format!(
            ".npy dtype '{descr}' is not supported (bool, 8-32-bit integers, float32, float64 are)"
        )))
        }
    };
    let layout = Layout {
        dims,
        ty,
        big_endian,
        rescale: None,
    };
    let want = layout.byte_len(path)?;
    let voxels = slice_exact(path, bytes, end as u64, want, ".npy data")?;
    let name = if fortran {
        "NumPy .npy (Fortran order)"
    } else {
        "NumPy .npy"
    };
    format::finish(
        path,
        &layout,
        voxels,
        Geometry::default(),
        name,
        "none in the file (identity)",
        vec![],
        options,
    )
}
