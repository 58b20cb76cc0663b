//! What every volume reader shares: the `VolumeFormat` trait, the sample types files bring,
//! their conversion to the core's voxel types, size limits and capped decompression.

use std::io::Read;
use std::path::Path;

use volcast::{Volume, VoxelData};

use crate::{IoError, LoadOptions, Loaded};

/// The most voxels a file may declare. The core refuses more than 2^36 voxels; checking the
/// header first means a lying header is refused before anything is allocated.
pub const MAX_VOXELS: u64 = 1 << 36;

/// The largest expansion a deflate stream can achieve (about 1032:1), with slack. A header
/// that asks for more decompressed bytes than this times the compressed size is lying.
pub const MAX_DEFLATE_RATIO: u64 = 1100;

/// A volume reader, one per format (as `image` has one decoder per format).
pub trait VolumeFormat: Sync {
    /// Short name, e.g. "NRRD".
    fn name(&self) -> &'static str;
    /// Whether this reader claims `path`, from its name and its first bytes.
    fn detect(&self, path: &Path, head: &[u8]) -> bool;
    /// Reads the volume.
    fn load(&self, path: &Path, options: &LoadOptions) -> Result<Loaded, IoError>;
}

/// Sample types found in files; converted to the core's four types by [`convert`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
    F64,
}

impl SampleType {
    pub fn size(self) -> usize {
        match self {
            SampleType::U8 | SampleType::I8 => 1,
            SampleType::U16 | SampleType::I16 => 2,
            SampleType::U32 | SampleType::I32 | SampleType::F32 => 4,
            SampleType::F64 => 8,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            SampleType::U8 => "uint8",
            SampleType::I8 => "int8",
            SampleType::U16 => "uint16",
            SampleType::I16 => "int16",
            SampleType::U32 => "uint32",
            SampleType::I32 => "int32",
            SampleType::F32 => "float32",
            SampleType::F64 => "float64",
        }
    }
}

/// Where voxel `(i, j, k)` lies: world = direction · (index × spacing) + origin, LPS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
    /// Columns: world directions of the index axes (`None`: identity).
    pub direction: Option<[[f64; 3]; 3]>,
}

impl Default for Geometry {
    fn default() -> Self {
        Geometry {
            spacing: [1.0; 3],
            origin: [0.0; 3],
            direction: None,
        }
    }
}

impl Geometry {
    /// From three axis vectors (spacing × direction, as NRRD's `space directions` and the
    /// columns of an affine give them) and an origin.
    pub fn from_axes(axes: [[f64; 3]; 3], origin: [f64; 3]) -> Option<Geometry> {
        let mut spacing = [0.0; 3];
        let mut dir = [[0.0; 3]; 3];
        for c in 0..3 {
            let n = (axes[c][0].powi(2) + axes[c][1].powi(2) + axes[c][2].powi(2)).sqrt();
            if !n.is_finite() || n <= 0.0 {
                return None;
            }
            spacing[c] = n;
            dir[c] = [axes[c][0] / n, axes[c][1] / n, axes[c][2] / n];
        }
        Some(Geometry {
            spacing,
            origin,
            direction: Some(dir),
        })
    }
}

/// A parsed header: what the bytes mean.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub dims: [usize; 3],
    pub ty: SampleType,
    pub big_endian: bool,
    /// value = stored × slope + intercept, when not the identity.
    pub rescale: Option<(f64, f64)>,
}

impl Layout {
    /// Bytes the voxels take, after checking the dims: no zero, at most [`MAX_VOXELS`].
    pub fn byte_len(&self, path: &Path) -> Result<u64, IoError> {
        let count = voxel_count(path, self.dims)?;
        Ok(count * self.ty.size() as u64)
    }
}

/// Checks dims (no zero, product at most [`MAX_VOXELS`]) and returns the voxel count.
pub fn voxel_count(path: &Path, dims: [usize; 3]) -> Result<u64, IoError> {
    if dims.contains(&0) {
        return Err(IoError::invalid(
            path,
            format!(
                "dimensions {}x{}x{} contain a zero",
                dims[0], dims[1], dims[2]
            ),
        ));
    }
    dims.iter()
        .try_fold(1u64, |a, &d| a.checked_mul(d as u64))
        .filter(|&c| c <= MAX_VOXELS)
        .ok_or_else(|| {
            IoError::invalid(
                path,
                format!(
                    "dimensions {}x{}x{} exceed the supported 2^36 voxels",
                    dims[0], dims[1], dims[2]
                ),
            )
        })
}

/// Parses one dimension from header text: a positive integer.
pub fn parse_dim(path: &Path, field: &str, text: &str) -> Result<usize, IoError> {
    let v: i64 = text
        .trim()
        .parse()
        .map_err(|_| IoError::invalid(path, format!("{field}: '{text}' is not an integer size")))?;
    if v <= 0 {
        return Err(IoError::invalid(
            path,
            format!("{field}: size {v} must be positive"),
        ));
    }
    usize::try_from(v)
        .ok()
        .filter(|&d| (d as u64) <= MAX_VOXELS)
        .ok_or_else(|| IoError::invalid(path, format!("{field}: size {v} is too large")))
}

/// Reads exactly `want` bytes of a deflate (zlib or gzip, told apart by the magic) stream,
/// never allocating more than the data provides: refuses `want` beyond what `compressed_len`
/// bytes could expand to, stops reading one byte past `want`, and reports a stream that ends
/// early or holds more than the header says.
pub fn inflate_exact(
    path: &Path,
    compressed: &[u8],
    want: u64,
    what: &str,
) -> Result<Vec<u8>, IoError> {
    check_ratio(path, compressed.len() as u64, want, what)?;
    let gzip = compressed.starts_with(&[0x1f, 0x8b]);
    let mut out = Vec::with_capacity(want.min(1 << 30) as usize);
    let res = if gzip {
        flate2::read::MultiGzDecoder::new(compressed)
            .take(want + 1)
            .read_to_end(&mut out)
    } else {
        flate2::read::ZlibDecoder::new(compressed)
            .take(want + 1)
            .read_to_end(&mut out)
    };
    let kind = if gzip { "gzip" } else { "zlib" };
    finish_inflate(path, res, out, want, what, kind)
}

/// As [`inflate_exact`] for a gzip stream read from `reader` (`compressed_len` bytes long).
pub fn gunzip_exact(
    path: &Path,
    reader: impl Read,
    compressed_len: u64,
    want: u64,
    what: &str,
) -> Result<Vec<u8>, IoError> {
    check_ratio(path, compressed_len, want, what)?;
    let mut out = Vec::with_capacity(want.min(1 << 30) as usize);
    let res = flate2::read::MultiGzDecoder::new(reader)
        .take(want + 1)
        .read_to_end(&mut out);
    finish_inflate(path, res, out, want, what, "gzip")
}

fn check_ratio(path: &Path, compressed_len: u64, want: u64, what: &str) -> Result<(), IoError> {
    if want > compressed_len.saturating_mul(MAX_DEFLATE_RATIO) + 4096 {
        return Err(IoError::invalid(
            path,
            format!(
                "{what}: {compressed_len} compressed bytes cannot hold the {want} bytes the header declares"
            ),
        ));
    }
    Ok(())
}

fn finish_inflate(
    path: &Path,
    res: std::io::Result<usize>,
    out: Vec<u8>,
    want: u64,
    what: &str,
    kind: &str,
) -> Result<Vec<u8>, IoError> {
    if let Err(e) = res {
        let early = e.kind() == std::io::ErrorKind::UnexpectedEof;
        return Err(IoError::invalid(
            path,
            if early {
                format!(
                    "{what}: the {kind} stream ends early (after {} of {want} bytes{})",
                    out.len(),
                    if out.len() as u64 >= want {
                        ", before its end marker"
                    } else {
                        ""
                    }
                )
            } else {
                format!(
                    "{what}: the {kind} stream is damaged after {} bytes: {e}",
                    out.len()
                )
            },
        ));
    }
    let got = out.len() as u64;
    if got < want {
        return Err(IoError::invalid(
            path,
            format!("{what}: the {kind} stream ends early: it holds {got} bytes, the header declares {want}"),
        ));
    }
    if got > want {
        return Err(IoError::invalid(
            path,
            format!(
                "{what}: the {kind} stream holds more than the {want} bytes the header declares"
            ),
        ));
    }
    Ok(out)
}

/// Reads a whole file, refusing files over `limit` bytes.
pub fn read_file(path: &Path, limit: u64) -> Result<Vec<u8>, IoError> {
    let file = std::fs::File::open(path).map_err(|e| os_error(path, e))?;
    let len = file.metadata().map_err(|e| os_error(path, e))?.len();
    if len > limit {
        return Err(IoError::invalid(
            path,
            format!("file is {len} bytes, more than the {limit} this reader accepts"),
        ));
    }
    let mut buf = Vec::with_capacity(len as usize);
    file.take(limit)
        .read_to_end(&mut buf)
        .map_err(|e| os_error(path, e))?;
    Ok(buf)
}

/// The largest file any reader takes whole: 2^36 voxels of float64, plus headers.
pub const MAX_FILE: u64 = (MAX_VOXELS * 8) + (1 << 20);

pub fn os_error(path: &Path, e: std::io::Error) -> IoError {
    if e.kind() == std::io::ErrorKind::NotFound {
        IoError::NotFound(path.to_path_buf())
    } else {
        IoError::os(path, e)
    }
}

/// Takes exactly `want` bytes of `data` starting at `offset`, or says how short it is.
pub fn slice_exact<'a>(
    path: &Path,
    data: &'a [u8],
    offset: u64,
    want: u64,
    what: &str,
) -> Result<&'a [u8], IoError> {
    let avail = (data.len() as u64).saturating_sub(offset);
    if avail < want {
        return Err(IoError::invalid(
            path,
            format!(
                "{what} is truncated: the header declares {want} bytes of voxels but only {avail} follow"
            ),
        ));
    }
    Ok(&data[offset as usize..(offset + want) as usize])
}

/// Sample `i` of `bytes` as f64.
#[inline]
fn sample(bytes: &[u8], ty: SampleType, be: bool, i: usize) -> f64 {
    macro_rules! rd {
        ($t:ty, $n:expr) => {{
            let mut a = [0u8; $n];
            a.copy_from_slice(&bytes[i * $n..i * $n + $n]);
            if be {
                <$t>::from_be_bytes(a) as f64
            } else {
                <$t>::from_le_bytes(a) as f64
            }
        }};
    }
    match ty {
        SampleType::U8 => bytes[i] as f64,
        SampleType::I8 => bytes[i] as i8 as f64,
        SampleType::U16 => rd!(u16, 2),
        SampleType::I16 => rd!(i16, 2),
        SampleType::U32 => rd!(u32, 4),
        SampleType::I32 => rd!(i32, 4),
        SampleType::F32 => rd!(f32, 4),
        SampleType::F64 => rd!(f64, 8),
    }
}

fn decode_direct<T, const N: usize>(
    bytes: &[u8],
    be: bool,
    f: fn([u8; N]) -> T,
    g: fn([u8; N]) -> T,
) -> Vec<T> {
    bytes
        .chunks_exact(N)
        .map(|c| {
            let a: [u8; N] = c.try_into().expect("chunk of N bytes");
            if be {
                g(a)
            } else {
                f(a)
            }
        })
        .collect()
}

/// Converts stored samples to the core's voxel types without losing range:
/// uint8, uint16, int16 and float32 stay; int8 widens to int16; uint32, int32 and float64
/// become uint16 or int16 when every value is an integer that fits, float32 otherwise; a
/// rescale with integral slope and intercept whose results fit stays integer, any other
/// rescale gives float32. Each change is recorded in `notes`.
pub fn convert(
    bytes: &[u8],
    ty: SampleType,
    big_endian: bool,
    rescale: Option<(f64, f64)>,
    notes: &mut Vec<String>,
) -> VoxelData {
    let n = bytes.len() / ty.size();
    let rescale = rescale.filter(|&(s, i)| !(s == 1.0 && i == 0.0));
    if rescale.is_none() {
        match ty {
            SampleType::U8 => return VoxelData::U8(bytes[..n].to_vec().into()),
            SampleType::U16 => {
                return VoxelData::U16(
                    decode_direct(bytes, big_endian, u16::from_le_bytes, u16::from_be_bytes).into(),
                )
            }
            SampleType::I16 => {
                return VoxelData::I16(
                    decode_direct(bytes, big_endian, i16::from_le_bytes, i16::from_be_bytes).into(),
                )
            }
            SampleType::F32 => {
                return VoxelData::F32(
                    decode_direct(bytes, big_endian, f32::from_le_bytes, f32::from_be_bytes).into(),
                )
            }
            SampleType::I8 => {
                notes.push("int8 samples widened to int16".into());
                return VoxelData::I16(bytes[..n].iter().map(|&b| b as i8 as i16).collect());
            }
            _ => {}
        }
    }
    let (slope, inter) = rescale.unwrap_or((1.0, 0.0));
    let value = |i: usize| sample(bytes, ty, big_endian, i) * slope + inter;
    // One pass to learn whether every value is an integer and what range they span.
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let mut integral = true;
    for i in 0..n {
        let v = value(i);
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
            integral &= v.fract() == 0.0;
        } else {
            integral = false;
        }
    }
    if lo > hi {
        (lo, hi) = (0.0, 0.0);
    }
    let how = match rescale {
        Some((s, i)) => format!("{} samples rescaled (× {s} + {i})", ty.name()),
        None => format!("{} samples", ty.name()),
    };
    if integral {
        let signed = matches!(ty, SampleType::I8 | SampleType::I16 | SampleType::I32);
        let fits_i16 = lo >= -32768.0 && hi <= 32767.0;
        if ty == SampleType::U8 && lo >= 0.0 && hi <= 255.0 {
            notes.push(format!("{how} stored as uint8 (values {lo}…{hi} fit)"));
            return VoxelData::U8((0..n).map(|i| value(i) as u8).collect());
        }
        if lo >= 0.0 && hi <= 65535.0 && !(signed && fits_i16) {
            notes.push(format!("{how} stored as uint16 (values {lo}…{hi} fit)"));
            return VoxelData::U16((0..n).map(|i| value(i) as u16).collect());
        }
        if fits_i16 {
            notes.push(format!("{how} stored as int16 (values {lo}…{hi} fit)"));
            return VoxelData::I16((0..n).map(|i| value(i) as i16).collect());
        }
    }
    let exact = (integral && lo >= -16777216.0 && hi <= 16777216.0)
        || ty == SampleType::F32 && rescale.is_none();
    notes.push(format!(
        "{how} stored as float32 (values {lo}…{hi}{})",
        if exact {
            ""
        } else {
            "; rounded to float32 precision"
        }
    ));
    VoxelData::F32((0..n).map(|i| value(i) as f32).collect())
}

/// Builds the `Loaded` result: converts the samples, applies the geometry (the options'
/// spacing wins over the file's) and fills in the description.
#[allow(clippy::too_many_arguments)]
pub fn finish(
    path: &Path,
    layout: &Layout,
    bytes: &[u8],
    geometry: Geometry,
    format: &str,
    orientation: &str,
    mut notes: Vec<String>,
    options: &LoadOptions,
) -> Result<Loaded, IoError> {
    let want = layout.byte_len(path)?;
    if bytes.len() as u64 != want {
        return Err(IoError::invalid(
            path,
            format!(
                "holds {} bytes of voxels, the header declares {want}",
                bytes.len()
            ),
        ));
    }
    let data = convert(
        bytes,
        layout.ty,
        layout.big_endian,
        layout.rescale,
        &mut notes,
    );
    build_volume(
        path,
        layout.dims,
        data,
        geometry,
        format,
        orientation,
        layout.ty.name(),
        notes,
        options,
    )
}

/// As [`finish`] for data that is already converted.
#[allow(clippy::too_many_arguments)]
pub fn build_volume(
    path: &Path,
    dims: [usize; 3],
    data: VoxelData,
    geometry: Geometry,
    format: &str,
    orientation: &str,
    stored_type: &str,
    notes: Vec<String>,
    options: &LoadOptions,
) -> Result<Loaded, IoError> {
    let bad = |e: volcast::VolcastError| IoError::invalid(path, e.to_string());
    let mut volume = Volume::new(dims, data).map_err(bad)?;
    let spacing = options.spacing.unwrap_or(geometry.spacing);
    volume = volume.with_spacing(spacing).map_err(bad)?;
    volume = volume.with_origin(geometry.origin).map_err(bad)?;
    if let Some(d) = geometry.direction {
        volume = volume.with_direction(d).map_err(bad)?;
    }
    Ok(Loaded {
        volume,
        format: format.to_string(),
        notes,
        source: Some(path.to_path_buf()),
        stored_type: stored_type.to_string(),
        orientation: orientation.to_string(),
    })
}

/// Parses whitespace- or comma-separated numbers.
pub fn parse_numbers(text: &str) -> Option<Vec<f64>> {
    text.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<f64>().ok())
        .collect()
}

/// Axis vectors from world axes in RAS to LPS (negate x and y).
pub fn ras_to_lps(v: [f64; 3]) -> [f64; 3] {
    [-v[0], -v[1], v[2]]
}
