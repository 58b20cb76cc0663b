//! NIfTI-1 and NIfTI-2 single files (`.nii`, `.nii.gz`), either byte order: `scl_slope` /
//! `scl_inter`, the sform (preferred) or the qform, converted from NIfTI's RAS world to LPS
//! by negating x and y. A small parser of its own: the `nifti` crate reads NIfTI-1 only.

use std::io::Read;
use std::path::Path;

use crate::format::{self, os_error, ras_to_lps, Geometry, Layout, SampleType, VolumeFormat};
use crate::{IoError, LoadOptions, Loaded};

pub struct Nifti;

impl VolumeFormat for Nifti {
    fn name(&self) -> &'static str {
        "NIfTI"
    }
    fn detect(&self, path: &Path, head: &[u8]) -> bool {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let lower = name.to_ascii_lowercase();
        lower.ends_with(".nii")
            || lower.ends_with(".nii.gz")
            || (head.len() >= 348 && (&head[344..347] == b"n+1" || &head[4..7] == b"n+2"))
    }
    fn load(&self, path: &Path, options: &LoadOptions) -> Result<Loaded, IoError> {
        let file = std::fs::File::open(path).map_err(|e| os_error(path, e))?;
        let len = file.metadata().map_err(|e| os_error(path, e))?.len();
        let mut magic = [0u8; 2];
        let mut f = std::io::BufReader::new(file);
        let n = read_up_to(&mut f, &mut magic).map_err(|e| os_error(path, e))?;
        let head = &magic[..n];
        let rest = head.chain(f);
        if head == [0x1f, 0x8b] {
            read(
                path,
                flate2::read::MultiGzDecoder::new(rest),
                len,
                true,
                options,
            )
        } else {
            read(path, rest, len, false, options)
        }
    }
}

fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// Reads a NIfTI file held in memory (plain or gzip).
pub fn from_bytes(path: &Path, bytes: &[u8], options: &LoadOptions) -> Result<Loaded, IoError> {
    if bytes.starts_with(&[0x1f, 0x8b]) {
        read(
            path,
            flate2::read::MultiGzDecoder::new(bytes),
            bytes.len() as u64,
            true,
            options,
        )
    } else {
        read(path, bytes, bytes.len() as u64, false, options)
    }
}

struct Header {
    dims: [usize; 3],
    extra: Vec<i64>,
    datatype: i32,
    pixdim: [f64; 8],
    vox_offset: u64,
    slope: f64,
    inter: f64,
    qform_code: i32,
    sform_code: i32,
    quatern: [f64; 3],
    qoffset: [f64; 3],
    srow: [[f64; 4]; 3],
    big_endian: bool,
    version: u8,
}

struct Bytes<'a> {
    b: &'a [u8],
    be: bool,
}

impl Bytes<'_> {
    fn arr<const N: usize>(&self, at: usize) -> [u8; N] {
        self.b[at..at + N]
            .try_into()
            .expect("offset inside the header")
    }
    fn i16(&self, at: usize) -> i16 {
        let a = self.arr(at);
        if self.be {
            i16::from_be_bytes(a)
        } else {
            i16::from_le_bytes(a)
        }
    }
    fn i32(&self, at: usize) -> i32 {
        let a = self.arr(at);
        if self.be {
            i32::from_be_bytes(a)
        } else {
            i32::from_le_bytes(a)
        }
    }
    fn i64(&self, at: usize) -> i64 {
        let a = self.arr(at);
        if self.be {
            i64::from_be_bytes(a)
        } else {
            i64::from_le_bytes(a)
        }
    }
    fn f32(&self, at: usize) -> f64 {
        let a = self.arr(at);
        (if self.be {
            f32::from_be_bytes(a)
        } else {
            f32::from_le_bytes(a)
        }) as f64
    }
    fn f64(&self, at: usize) -> f64 {
        let a = self.arr(at);
        if self.be {
            f64::from_be_bytes(a)
        } else {
            f64::from_le_bytes(a)
        }
    }
}

fn parse_header(path: &Path, h: &[u8]) -> Result<Header, IoError> {
    if h.len() < 348 {
        return Err(IoError::invalid(
            path,
            format!(
                "not a NIfTI file: {} bytes, shorter than a NIfTI-1 header (348)",
                h.len()
            ),
        ));
    }
    let le = i32::from_le_bytes(h[0..4].try_into().expect("4 bytes"));
    let be = i32::from_be_bytes(h[0..4].try_into().expect("4 bytes"));
    let (version, big_endian) = match (le, be) {
        (348, _) => (1, false),
        (_, 348) => (1, true),
        (540, _) => (2, false),
        (_, 540) => (2, true),
        _ => {
            return Err(IoError::invalid(
                path,
                format!("not a NIfTI file: sizeof_hdr is {le}, not 348 (NIfTI-1) or 540 (NIfTI-2)"),
            ))
        }
    };
    if version == 2 && h.len() < 540 {
        return Err(IoError::invalid(
            path,
            "NIfTI-2 header is truncated (under 540 bytes)",
        ));
    }
    let r = Bytes {
        b: h,
        be: big_endian,
    };
    let mut dim = [0i64; 8];
    let mut pixdim = [0f64; 8];
    let hdr = if version == 1 {
        let magic = &h[344..348];
        if magic != b"n+1\0" && magic != b"ni1\0" {
            return Err(IoError::invalid(
                path,
                "NIfTI-1 magic is neither 'n+1' nor 'ni1'",
            ));
        }
        if magic == b"ni1\0" {
            return Err(IoError::invalid(path, "NIfTI-1 header with a separate .img file (ni1) is not supported; use a single .nii"));
        }
        for (i, d) in dim.iter_mut().enumerate() {
            *d = r.i16(40 + 2 * i) as i64;
        }
        for (i, p) in pixdim.iter_mut().enumerate() {
            *p = r.f32(76 + 4 * i);
        }
        Header {
            dims: [0; 3],
            extra: vec![],
            datatype: r.i16(70) as i32,
            pixdim,
            vox_offset: {
                let v = r.f32(108);
                if !(0.0..1e12).contains(&v) {
                    return Err(IoError::invalid(
                        path,
                        format!("NIfTI vox_offset {v} is not a valid offset"),
                    ));
                }
                v as u64
            },
            slope: r.f32(112),
            inter: r.f32(116),
            qform_code: r.i16(252) as i32,
            sform_code: r.i16(254) as i32,
            quatern: [r.f32(256), r.f32(260), r.f32(264)],
            qoffset: [r.f32(268), r.f32(272), r.f32(276)],
            srow: [0, 1, 2].map(|row| [0, 1, 2, 3].map(|c| r.f32(280 + 16 * row + 4 * c))),
            big_endian,
            version,
        }
    } else {
        if &h[4..8] != b"n+2\0" {
            return Err(IoError::invalid(
                path,
                "NIfTI-2 magic is not 'n+2' (separate .img files are not supported)",
            ));
        }
        for (i, d) in dim.iter_mut().enumerate() {
            *d = r.i64(16 + 8 * i);
        }
        for (i, p) in pixdim.iter_mut().enumerate() {
            *p = r.f64(104 + 8 * i);
        }
        let vo = r.i64(168);
        if !(0..1 << 40).contains(&vo) {
            return Err(IoError::invalid(
                path,
                format!("NIfTI vox_offset {vo} is not a valid offset"),
            ));
        }
        Header {
            dims: [0; 3],
            extra: vec![],
            datatype: r.i16(12) as i32,
            pixdim,
            vox_offset: vo as u64,
            slope: r.f64(176),
            inter: r.f64(184),
            qform_code: r.i32(344),
            sform_code: r.i32(348),
            quatern: [r.f64(352), r.f64(360), r.f64(368)],
            qoffset: [r.f64(376), r.f64(384), r.f64(392)],
            srow: [0, 1, 2].map(|row| [0, 1, 2, 3].map(|c| r.f64(400 + 32 * row + 8 * c))),
            big_endian,
            version,
        }
    };
    let ndim = dim[0];
    if !(1..=7).contains(&ndim) {
        return Err(IoError::invalid(
            path,
            format!("NIfTI dim[0] = {ndim} is not 1 to 7"),
        ));
    }
    let mut dims = [1usize; 3];
    let mut extra = vec![];
    for a in 1..=ndim as usize {
        let d = dim[a];
        if d <= 0 {
            return Err(IoError::invalid(
                path,
                format!("NIfTI dim[{a}] = {d} must be positive"),
            ));
        }
        if d as u64 > format::MAX_VOXELS {
            return Err(IoError::invalid(
                path,
                format!("NIfTI dim[{a}] = {d} is too large"),
            ));
        }
        if a <= 3 {
            dims[a - 1] = d as usize;
        } else {
            extra.push(d);
        }
    }
    Ok(Header { dims, extra, ..hdr })
}

fn sample_type(path: &Path, code: i32) -> Result<SampleType, IoError> {
    Ok(match code {
        2 => SampleType::U8,
        4 => SampleType::I16,
        8 => SampleType::I32,
        16 => SampleType::F32,
        64 => SampleType::F64,
        256 => SampleType::I8,
        512 => SampleType::U16,
        768 => SampleType::U32,
        other => {
            let name = match other {
                1 => "binary",
                32 => "complex64",
                128 => "RGB24",
                1024 => "int64",
                1280 => "uint64",
                1536 => "float128",
                1792 => "complex128",
                2048 => "complex256",
                2304 => "RGBA32",
                _ => "unknown",
            };
            return Err(IoError::invalid(
                path,
                format!("NIfTI datatype {other} ({name}) is not supported"),
            ));
        }
    })
}

fn read(
    path: &Path,
    mut r: impl Read,
    file_len: u64,
    gz: bool,
    options: &LoadOptions,
) -> Result<Loaded, IoError> {
    let what = if gz {
        "NIfTI gzip stream"
    } else {
        "NIfTI file"
    };
    let mut head = vec![0u8; 540];
    let n = read_up_to(&mut r, &mut head)
        .map_err(|e| IoError::invalid(path, format!("{what} is damaged in the header: {e}")))?;
    head.truncate(n);
    let h = parse_header(path, &head)?;
    let ty = sample_type(path, h.datatype)?;
    let mut notes = Vec::new();
    if !h.extra.is_empty() {
        notes.push(format!(
            "NIfTI has {} dimensions ({:?} beyond x, y, z): the first volume is read",
            3 + h.extra.len(),
            h.extra
        ));
    }
    let rescale = (h.slope.is_finite() && h.slope != 0.0 && h.inter.is_finite())
        .then_some((h.slope, h.inter))
        .filter(|&(s, i)| !(s == 1.0 && i == 0.0));
    let layout = Layout {
        dims: h.dims,
        ty,
        big_endian: h.big_endian,
        rescale,
    };
    let want = layout.byte_len(path)?;
    let hdr_len = if h.version == 1 { 348 } else { 540 };
    if h.vox_offset < hdr_len {
        return Err(IoError::invalid(
            path,
            format!("NIfTI vox_offset {} lies inside the header", h.vox_offset),
        ));
    }
    let end = h.vox_offset + want;
    let total = if gz {
        // The decompressed stream must hold vox_offset + the voxels.
        let rest = gunzip_exact_from(path, r, file_len, end - n as u64, what)?;
        let mut all = head;
        all.extend_from_slice(&rest);
        all
    } else {
        if file_len < end {
            return Err(IoError::invalid(
                path,
                format!("{what} is truncated: the header declares {want} bytes of voxels at offset {}, the file has {file_len} bytes", h.vox_offset),
            ));
        }
        let mut all = head;
        all.reserve((end as usize).saturating_sub(all.len()));
        r.take(end.saturating_sub(n as u64))
            .read_to_end(&mut all)
            .map_err(|e| os_error(path, e))?;
        if (all.len() as u64) < end {
            return Err(IoError::invalid(
                path,
                format!("{what} is truncated: {} of {end} bytes", all.len()),
            ));
        }
        all
    };
    if (total.len() as u64) < end {
        return Err(IoError::invalid(
            path,
            format!("{what} is truncated: {} of {end} bytes", total.len()),
        ));
    }
    let voxels = &total[h.vox_offset as usize..end as usize];

    // Geometry, RAS → LPS.
    let mut orientation;
    let geometry = if h.sform_code > 0 {
        let s = &h.srow;
        let axes = [0, 1, 2].map(|c| ras_to_lps([s[0][c], s[1][c], s[2][c]]));
        orientation = format!("sform (code {}), RAS converted to LPS", h.sform_code);
        Geometry::from_axes(axes, ras_to_lps([s[0][3], s[1][3], s[2][3]]))
    } else if h.qform_code > 0 {
        orientation = format!("qform (code {}), RAS converted to LPS", h.qform_code);
        qform_geometry(&h)
    } else {
        orientation = "no qform or sform: pixdim only, RAS axes converted to LPS".into();
        let sp = [h.pixdim[1], h.pixdim[2], h.pixdim[3]].map(|p| {
            if p.is_finite() && p > 0.0 {
                p
            } else {
                1.0
            }
        });
        Some(Geometry {
            spacing: sp,
            origin: [0.0; 3],
            direction: Some([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]),
        })
    }
    .ok_or_else(|| {
        IoError::invalid(
            path,
            "NIfTI qform/sform is degenerate (a zero or non-finite axis)",
        )
    })?;
    if h.dims[2] == 1 && h.dims[1] == 1 {
        orientation.push_str(" (1-D)");
    }
    let fmt = match (h.version, gz) {
        (1, false) => "NIfTI-1",
        (1, true) => "NIfTI-1 (gzip)",
        (_, false) => "NIfTI-2",
        (_, true) => "NIfTI-2 (gzip)",
    };
    format::finish(
        path,
        &layout,
        voxels,
        geometry,
        fmt,
        &orientation,
        notes,
        options,
    )
}

fn gunzip_exact_from(
    path: &Path,
    r: impl Read,
    file_len: u64,
    want: u64,
    what: &str,
) -> Result<Vec<u8>, IoError> {
    // `r` is already a decoder; cap it the same way as a fresh one.
    struct Passthrough<R>(R);
    impl<R: Read> Read for Passthrough<R> {
        fn read(&mut self, b: &mut [u8]) -> std::io::Result<usize> {
            self.0.read(b)
        }
    }
    if want > file_len.saturating_mul(format::MAX_DEFLATE_RATIO) + 4096 {
        return Err(IoError::invalid(
            path,
            format!("{what}: {file_len} compressed bytes cannot hold the {want} bytes the header declares"),
        ));
    }
    let mut out = Vec::with_capacity(want.min(1 << 30) as usize);
    let res = Passthrough(r).take(want).read_to_end(&mut out);
    match res {
        Err(e) => Err(IoError::invalid(
            path,
            format!(
                "{what} is damaged or ends early (after {} of {want} bytes): {e}",
                out.len()
            ),
        )),
        Ok(_) if (out.len() as u64) < want => Err(IoError::invalid(
            path,
            format!(
                "{what} ends early: {} of the {want} bytes after the header",
                out.len()
            ),
        )),
        Ok(_) => Ok(out),
    }
}

/// The qform: quaternion (b, c, d), qfac in pixdim[0], spacing pixdim[1..4], qoffset.
fn qform_geometry(h: &Header) -> Option<Geometry> {
    let [b, c, d] = h.quatern;
    let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
    let r = [
        [
            a * a + b * b - c * c - d * d,
            2.0 * (b * c - a * d),
            2.0 * (b * d + a * c),
        ],
        [
            2.0 * (b * c + a * d),
            a * a + c * c - b * b - d * d,
            2.0 * (c * d - a * b),
        ],
        [
            2.0 * (b * d - a * c),
            2.0 * (c * d + a * b),
            a * a + d * d - c * c - b * b,
        ],
    ];
    let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
    let sp = [h.pixdim[1], h.pixdim[2], h.pixdim[3]].map(|p| p.abs());
    let sp = sp.map(|p| if p.is_finite() && p > 0.0 { p } else { 1.0 });
    let axes = [0, 1, 2].map(|col| {
        let f = sp[col] * if col == 2 { qfac } else { 1.0 };
        ras_to_lps([r[0][col] * f, r[1][col] * f, r[2][col] * f])
    });
    Geometry::from_axes(axes, ras_to_lps(h.qoffset))
}
