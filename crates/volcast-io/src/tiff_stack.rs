//! TIFF stacks with the `tiff` crate: a multi-page TIFF (each page a slice) or a directory
//! of single-page slices (sorted by the numbers in their names). Greyscale only; pages must
//! share one size and sample type.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use tiff::decoder::{Decoder, DecodingResult};
use tiff::ColorType;

use crate::format::{self, Geometry, Layout, SampleType, VolumeFormat};
use crate::nrrd::has_ext;
use crate::{IoError, LoadOptions, Loaded};

pub struct Tiff;

impl VolumeFormat for Tiff {
    fn name(&self) -> &'static str {
        "TIFF"
    }
    fn detect(&self, path: &Path, head: &[u8]) -> bool {
        head.starts_with(b"II*\0")
            || head.starts_with(b"MM\0*")
            || head.starts_with(b"II+\0")
            || head.starts_with(b"MM\0+")
            || has_ext(path, &["tif", "tiff"])
    }
    fn load(&self, path: &Path, options: &LoadOptions) -> Result<Loaded, IoError> {
        let bytes = format::read_file(path, format::MAX_FILE)?;
        from_bytes(path, &bytes, options)
    }
}

/// One decoded page: width, height, sample type, little-endian bytes.
struct Page {
    w: usize,
    h: usize,
    ty: SampleType,
    bytes: Vec<u8>,
}

fn le<T: Copy, const N: usize>(v: &[T], f: fn(T) -> [u8; N]) -> Vec<u8> {
    let mut out = Vec::with_capacity(v.len() * N);
    for &x in v {
        out.extend_from_slice(&f(x));
    }
    out
}

fn pages(path: &Path, bytes: &[u8], out: &mut Vec<Page>, total: &mut u64) -> Result<(), IoError> {
    let terr =
        |e: tiff::TiffError| IoError::invalid(path, format!("TIFF is damaged or unsupported: {e}"));
    let mut dec = Decoder::new(Cursor::new(bytes)).map_err(terr)?;
    loop {
        let (w, h) = dec.dimensions().map_err(terr)?;
        match dec.colortype().map_err(terr)? {
            ColorType::Gray(_) => {}
            other => {
                return Err(IoError::invalid(
                    path,
                    format!(
                        "TIFF page {} is {other:?}; only greyscale slices are volumes",
                        out.len() + 1
                    ),
                ))
            }
        }
        let (ty, data) = match dec.read_image().map_err(terr)? {
            DecodingResult::U8(v) => (SampleType::U8, v),
            DecodingResult::I8(v) => (SampleType::I8, v.iter().map(|&x| x as u8).collect()),
            DecodingResult::U16(v) => (SampleType::U16, le(&v, u16::to_le_bytes)),
            DecodingResult::I16(v) => (SampleType::I16, le(&v, i16::to_le_bytes)),
            DecodingResult::U32(v) => (SampleType::U32, le(&v, u32::to_le_bytes)),
            DecodingResult::I32(v) => (SampleType::I32, le(&v, i32::to_le_bytes)),
            DecodingResult::F32(v) => (SampleType::F32, le(&v, f32::to_le_bytes)),
            DecodingResult::F64(v) => (SampleType::F64, le(&v, f64::to_le_bytes)),
            _ => {
                return Err(IoError::invalid(
                    path,
                    "TIFF sample type (64-bit integer or float16) is not supported",
                ))
            }
        };
        *total += data.len() as u64;
        if *total > format::MAX_VOXELS {
            return Err(IoError::invalid(
                path,
                "TIFF stack exceeds the supported 2^36 voxels",
            ));
        }
        out.push(Page {
            w: w as usize,
            h: h as usize,
            ty,
            bytes: data,
        });
        if !dec.more_images() {
            break;
        }
        dec.next_image().map_err(terr)?;
    }
    Ok(())
}

fn assemble(
    path: &Path,
    pages: Vec<Page>,
    names: &[PathBuf],
    format: &str,
    options: &LoadOptions,
) -> Result<Loaded, IoError> {
    let first = pages
        .first()
        .ok_or_else(|| IoError::invalid(path, "TIFF stack has no pages"))?;
    let (w, h, ty) = (first.w, first.h, first.ty);
    let mut bytes = Vec::with_capacity(pages.iter().map(|p| p.bytes.len()).sum());
    for (i, p) in pages.iter().enumerate() {
        let which = names
            .get(i)
            .map_or_else(|| format!("page {}", i + 1), |n| n.display().to_string());
        if (p.w, p.h) != (w, h) {
            return Err(IoError::invalid(
                path,
                format!(
                    "TIFF slices differ in size: {which} is {}x{}, the first is {w}x{h}",
                    p.w, p.h
                ),
            ));
        }
        if p.ty != ty {
            return Err(IoError::invalid(
                path,
                format!(
                    "TIFF slices differ in type: {which} is {}, the first is {}",
                    p.ty.name(),
                    ty.name()
                ),
            ));
        }
        bytes.extend_from_slice(&p.bytes);
    }
    let layout = Layout {
        dims: [w, h, pages.len()],
        ty,
        big_endian: false,
        rescale: None,
    };
    format::finish(
        path,
        &layout,
        &bytes,
        Geometry::default(),
        format,
        "none in the file (identity)",
        vec![],
        options,
    )
}

/// Reads a (multi-page) TIFF held in memory.
pub fn from_bytes(path: &Path, bytes: &[u8], options: &LoadOptions) -> Result<Loaded, IoError> {
    let mut out = Vec::new();
    pages(path, bytes, &mut out, &mut 0)?;
    let name = if out.len() > 1 {
        "TIFF (multi-page)"
    } else {
        "TIFF"
    };
    assemble(path, out, &[], name, options)
}

/// Reads slices from several TIFF files, in the order given.
pub fn from_files(dir: &Path, files: &[PathBuf], options: &LoadOptions) -> Result<Loaded, IoError> {
    let mut out = Vec::new();
    let mut names = Vec::new();
    let mut total = 0;
    for f in files {
        let bytes = format::read_file(f, format::MAX_FILE)?;
        let before = out.len();
        pages(f, &bytes, &mut out, &mut total)?;
        names.extend(std::iter::repeat_n(f.clone(), out.len() - before));
    }
    let mut l = assemble(dir, out, &names, "TIFF slices", options)?;
    l.notes.push(format!(
        "{} TIFF files stacked in name order (numbers compared by value)",
        files.len()
    ));
    Ok(l)
}

/// Orders file names as a person would: `s2.tif` before `s10.tif`.
pub fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    fn chunks(s: &str) -> Vec<(bool, &str)> {
        let mut v = Vec::new();
        let mut start = 0;
        let b = s.as_bytes();
        for i in 1..=b.len() {
            if i == b.len() || b[i].is_ascii_digit() != b[start].is_ascii_digit() {
                v.push((b[start].is_ascii_digit(), &s[start..i]));
                start = i;
            }
        }
        v
    }
    let (ca, cb) = (chunks(a), chunks(b));
    for (x, y) in ca.iter().zip(cb.iter()) {
        let o = if x.0 && y.0 {
            let (tx, ty) = (x.1.trim_start_matches('0'), y.1.trim_start_matches('0'));
            tx.len().cmp(&ty.len()).then(tx.cmp(ty))
        } else {
            x.1.cmp(y.1)
        };
        if o != std::cmp::Ordering::Equal {
            return o;
        }
    }
    ca.len().cmp(&cb.len()).then(a.cmp(b))
}
