//! DICOM series with `dicom-object`: a directory or a list of files, grouped by
//! SeriesInstanceUID, sorted by ImagePositionPatient along the slice normal (never by file
//! name), rescale slope and intercept applied, slice spacing from the positions, gaps and
//! mixed series reported. Native (uncompressed) pixel data; encapsulated transfer syntaxes
//! (JPEG, JPEG 2000, RLE…) are refused with their name.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use dicom_core::value::{PrimitiveValue, Value};
use dicom_dictionary_std::tags;
use dicom_object::{DefaultDicomObject, OpenFileOptions};

use crate::format::{self, Geometry, Layout, SampleType, VolumeFormat};
use crate::nrrd::has_ext;
use crate::{IoError, LoadOptions, Loaded};

pub struct Dicom;

impl VolumeFormat for Dicom {
    fn name(&self) -> &'static str {
        "DICOM"
    }
    fn detect(&self, path: &Path, head: &[u8]) -> bool {
        is_dicom_head(head) || has_ext(path, &["dcm", "dicom"])
    }
    fn load(&self, path: &Path, options: &LoadOptions) -> Result<Loaded, IoError> {
        from_files(path, &[path.to_path_buf()], options)
    }
}

pub fn is_dicom_head(head: &[u8]) -> bool {
    head.len() >= 132 && &head[128..132] == b"DICM"
}

/// One image (or multi-frame image) of a series.
pub(crate) struct Slice {
    path: PathBuf,
    series: String,
    description: String,
    rows: usize,
    cols: usize,
    frames: usize,
    ipp: Option<[f64; 3]>,
    iop: Option<[f64; 6]>,
    pixel_spacing: Option<[f64; 2]>,
    slice_step: Option<f64>,
    instance: Option<i64>,
    ty: SampleType,
    rescale: (f64, f64),
    /// Little-endian samples, `rows × cols × frames` of them.
    bytes: Vec<u8>,
}

fn derr(path: &Path, m: impl Into<String>) -> IoError {
    IoError::invalid(path, m)
}

fn text(obj: &DefaultDicomObject, tag: dicom_core::Tag) -> Option<String> {
    let e = obj.element_opt(tag).ok()??;
    e.to_str()
        .ok()
        .map(|s| s.trim().trim_end_matches('\0').to_string())
}

fn floats(obj: &DefaultDicomObject, tag: dicom_core::Tag) -> Option<Vec<f64>> {
    let e = obj.element_opt(tag).ok()??;
    e.to_multi_float64()
        .ok()
        .filter(|v| v.iter().all(|x| x.is_finite()))
}

fn int(obj: &DefaultDicomObject, tag: dicom_core::Tag) -> Option<i64> {
    let e = obj.element_opt(tag).ok()??;
    e.to_int::<i64>().ok()
}

fn slice_from_object(path: &Path, obj: DefaultDicomObject) -> Result<Slice, IoError> {
    let ts = obj
        .meta()
        .transfer_syntax()
        .trim_end_matches('\0')
        .to_string();
    let need = |tag, name: &str| {
        int(&obj, tag).ok_or_else(|| derr(path, format!("DICOM image has no {name}")))
    };
    if obj.element_opt(tags::PIXEL_DATA).ok().flatten().is_none() {
        return Err(derr(path, "DICOM file holds no image (no PixelData)"));
    }
    let rows = need(tags::ROWS, "Rows")?;
    let cols = need(tags::COLUMNS, "Columns")?;
    let bits = need(tags::BITS_ALLOCATED, "BitsAllocated")?;
    let stored = int(&obj, tags::BITS_STORED).unwrap_or(bits);
    let signed = int(&obj, tags::PIXEL_REPRESENTATION).unwrap_or(0) == 1;
    let spp = int(&obj, tags::SAMPLES_PER_PIXEL).unwrap_or(1);
    let frames = text(&obj, tags::NUMBER_OF_FRAMES)
        .and_then(|s| s.parse::<i64>().ok())
        .unwrap_or(1);
    if spp != 1 {
        return Err(derr(
            path,
            format!("DICOM image has {spp} samples per pixel; only greyscale is supported"),
        ));
    }
    for (v, n) in [
        (rows, "Rows"),
        (cols, "Columns"),
        (frames, "NumberOfFrames"),
    ] {
        if v <= 0 || v > 1 << 20 {
            return Err(derr(path, format!("DICOM {n} = {v} is not a valid size")));
        }
    }
    let ty = match (bits, signed) {
        (8, false) => SampleType::U8,
        (8, true) => SampleType::I8,
        (16, false) => SampleType::U16,
        (16, true) => SampleType::I16,
        (32, false) => SampleType::U32,
        (32, true) => SampleType::I32,
        _ => {
            return Err(derr(
                path,
                format!("DICOM BitsAllocated = {bits} is not supported (8, 16, 32 are)"),
            ))
        }
    };
    if !(1..=bits).contains(&stored) {
        return Err(derr(
            path,
            format!("DICOM BitsStored = {stored} does not fit BitsAllocated = {bits}"),
        ));
    }
    let (rows, cols, frames) = (rows as usize, cols as usize, frames as usize);
    let n = rows * cols * frames;
    let want = n * ty.size();
    let pixel = obj
        .element(tags::PIXEL_DATA)
        .map_err(|e| derr(path, format!("DICOM PixelData: {e}")))?;
    let big_endian_ts = ts == "1.2.840.10008.1.2.2";
    let mut bytes: Vec<u8> = match pixel.value() {
        Value::Primitive(p) => match p {
            PrimitiveValue::U8(v) => {
                let mut b = v.to_vec();
                if big_endian_ts && ty.size() > 1 {
                    for c in b.chunks_exact_mut(ty.size()) {
                        c.reverse();
                    }
                }
                b
            }
            PrimitiveValue::U16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            PrimitiveValue::I16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            PrimitiveValue::U32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            PrimitiveValue::I32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            other => return Err(derr(path, format!("DICOM PixelData has unexpected values ({})", other.to_str().chars().take(20).collect::<String>()))),
        },
        Value::PixelSequence(_) => {
            return Err(derr(
                path,
                format!("DICOM pixel data is compressed (transfer syntax {ts}); only uncompressed data is read: convert it first (e.g. gdcmconv --raw or dcmdjpeg)"),
            ))
        }
        _ => return Err(derr(path, "DICOM PixelData is a sequence, not pixels")),
    };
    if bytes.len() < want {
        return Err(derr(
            path,
            format!(
                "DICOM PixelData is truncated: {} bytes, {rows}x{cols}x{frames} of {} need {want}",
                bytes.len(),
                ty.name()
            ),
        ));
    }
    bytes.truncate(want);
    if stored < bits && ty.size() == 2 {
        let mask: u16 = ((1u32 << stored) - 1) as u16;
        let sign = 1u16 << (stored - 1);
        for c in bytes.chunks_exact_mut(2) {
            let mut v = u16::from_le_bytes([c[0], c[1]]) & mask;
            if signed && v & sign != 0 {
                v |= !mask;
            }
            c.copy_from_slice(&v.to_le_bytes());
        }
    }
    let v3 = |tag| {
        floats(&obj, tag)
            .filter(|v| v.len() >= 3)
            .map(|v| [v[0], v[1], v[2]])
    };
    let slope = floats(&obj, tags::RESCALE_SLOPE)
        .and_then(|v| v.first().copied())
        .unwrap_or(1.0);
    let inter = floats(&obj, tags::RESCALE_INTERCEPT)
        .and_then(|v| v.first().copied())
        .unwrap_or(0.0);
    Ok(Slice {
        path: path.to_path_buf(),
        series: text(&obj, tags::SERIES_INSTANCE_UID).unwrap_or_default(),
        description: text(&obj, tags::SERIES_DESCRIPTION).unwrap_or_default(),
        rows,
        cols,
        frames,
        ipp: v3(tags::IMAGE_POSITION_PATIENT),
        iop: floats(&obj, tags::IMAGE_ORIENTATION_PATIENT)
            .filter(|v| v.len() >= 6)
            .map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]]),
        pixel_spacing: floats(&obj, tags::PIXEL_SPACING)
            .filter(|v| v.len() >= 2 && v[0] > 0.0 && v[1] > 0.0)
            .map(|v| [v[0], v[1]]),
        slice_step: floats(&obj, tags::SPACING_BETWEEN_SLICES)
            .or(floats(&obj, tags::SLICE_THICKNESS))
            .and_then(|v| v.first().copied())
            .filter(|s| *s > 0.0),
        instance: int(&obj, tags::INSTANCE_NUMBER),
        ty,
        rescale: (if slope == 0.0 { 1.0 } else { slope }, inter),
        bytes,
    })
}

fn read_slice(path: &Path) -> Result<Slice, IoError> {
    let bytes = format::read_file(path, format::MAX_FILE)?;
    let body = if is_dicom_head(&bytes) {
        &bytes[128..]
    } else {
        &bytes[..]
    };
    parse(path, body)
}

/// Parses a DICOM stream that starts at the `DICM` marker, after checking that no element
/// declares more bytes than the stream holds (the parser allocates by declared length).
fn parse(path: &Path, body: &[u8]) -> Result<Slice, IoError> {
    check_lengths(body).map_err(|m| derr(path, format!("not a readable DICOM file: {m}")))?;
    let obj = OpenFileOptions::new()
        .read_preamble(dicom_object::file::ReadPreamble::Never)
        .from_reader(body)
        .map_err(|e| derr(path, format!("not a readable DICOM file: {e}")))?;
    slice_from_object(path, obj)
}

fn rd16(b: &[u8], i: usize, be: bool) -> u16 {
    if be {
        u16::from_be_bytes([b[i], b[i + 1]])
    } else {
        u16::from_le_bytes([b[i], b[i + 1]])
    }
}

fn rd32(b: &[u8], i: usize, be: bool) -> u32 {
    let a = [b[i], b[i + 1], b[i + 2], b[i + 3]];
    if be {
        u32::from_be_bytes(a)
    } else {
        u32::from_le_bytes(a)
    }
}

/// Walks the element headers of a DICOM stream (from `DICM`): every defined length must
/// fit in what is left of its container. Sequences and items are entered; the fragments of
/// encapsulated pixel data are skipped by their (checked) lengths.
fn check_lengths(b: &[u8]) -> Result<(), String> {
    if !b.starts_with(b"DICM") {
        return Err("no DICM marker".into());
    }
    // File meta group, explicit VR little endian, walked as the parser walks it: its group
    // length comes first, and elements are read, whatever their group, until that many
    // bytes have gone by (so the data set starts where the parser will start it).
    let (tag, len, hdr) = header(b, 4, true, false)?;
    if tag != (0x0002, 0x0000) || len != 4 {
        return Err("the file meta group does not start with its group length (0002,0000)".into());
    }
    let mut pos = checked_end(4 + hdr, len, b.len(), tag)?;
    let group_length = rd32(b, pos - 4, false);
    let mut ts = String::new();
    let mut read = 0u32;
    while read < group_length {
        let (tag, len, hdr) = if pos + 8 <= b.len() && rd16(b, pos, false) == 0xFFFE {
            // The parser reads an item tag here as anywhere: no VR, a 4-byte length.
            (
                (0xFFFE, rd16(b, pos + 2, false)),
                rd32(b, pos + 4, false),
                8,
            )
        } else {
            header(b, pos, true, false)?
        };
        if len == u32::MAX {
            return Err(format!(
                "file meta element ({:04X},{:04X}) has an undefined length",
                tag.0, tag.1
            ));
        }
        let start = pos + hdr;
        let end = checked_end(start, len, b.len(), tag)?;
        if tag == (0x0002, 0x0010) {
            // Trimmed as the parser trims it (any trailing whitespace and NULs), so
            // that both read the data set in the same transfer syntax.
            ts = String::from_utf8_lossy(&b[start..end])
                .trim_end_matches(|c: char| c.is_whitespace() || c == '\0')
                .to_string();
        }
        read = read.saturating_add(hdr as u32).saturating_add(len);
        pos = end;
    }
    let (explicit, be) = match ts.as_str() {
        "1.2.840.10008.1.2" => (false, false),
        "1.2.840.10008.1.2.2" => (true, true),
        "1.2.840.10008.1.2.1.99" => {
            return Err("the deflated transfer syntax is not supported".into())
        }
        _ => (true, false),
    };
    // Containers: (end, inside encapsulated pixel data).
    let mut stack: Vec<(usize, bool)> = vec![(b.len(), false)];
    while let Some(&(end, in_pixels)) = stack.last() {
        if pos >= end {
            stack.pop();
            continue;
        }
        if pos + 8 > end {
            return Err(format!("element header truncated at byte {}", pos + 128));
        }
        let group = rd16(b, pos, be);
        if group == 0xFFFE {
            // Item, item delimiter, sequence delimiter: tag + 4-byte length, no VR.
            let el = rd16(b, pos + 2, be);
            let len = rd32(b, pos + 4, be);
            pos += 8;
            // A delimiter carries no value. The parser skips none after it where it
            // expects an item, but reads one of the declared length where it expects an
            // element, so with a length the two walks could part: refuse it.
            if matches!(el, 0xE00D | 0xE0DD) && len != 0 && len != u32::MAX {
                return Err(format!(
                    "delimiter ({group:04X},{el:04X}) declares {len} bytes; delimiters carry none"
                ));
            }
            match el {
                0xE000 if len != u32::MAX => {
                    let e = checked_end(pos, len, end, (group, el))?;
                    if in_pixels {
                        pos = e;
                    } else {
                        stack.push((e, false));
                    }
                }
                0xE0DD if in_pixels => {
                    stack.pop();
                }
                0xE000 => {}
                _ if len != u32::MAX => {
                    // Delimiters carry 0 (checked above); any other length must fit too.
                    pos = checked_end(pos, len, end, (group, el))?;
                }
                _ => {}
            }
            continue;
        }
        let (tag, len, hdr) = header(b, pos, explicit, be)?;
        let vr_sq = if explicit {
            &b[pos + 4..pos + 6] == b"SQ"
        } else {
            implicit_is_sequence(tag)
        };
        pos += hdr;
        if len == u32::MAX {
            // Undefined length: a sequence (walked in place) or encapsulated pixel data.
            if tag == (0x7FE0, 0x0010) {
                stack.push((end, true));
            }
            continue;
        }
        let e = checked_end(pos, len, end, tag)?;
        if vr_sq {
            stack.push((e, false));
        } else {
            // The parser reads binary numbers in whole units and moves on by the bytes it
            // read, so a length that is not a multiple of the unit shifts what follows.
            let vr = if explicit {
                [b[pos - hdr + 4], b[pos - hdr + 5]]
            } else {
                implicit_vr(tag)
            };
            let unit = match &vr {
                b"US" | b"OW" | b"SS" => 2,
                b"AT" | b"FL" | b"OF" | b"SL" | b"OL" | b"UL" => 4,
                b"FD" | b"OD" | b"SV" | b"OV" | b"UV" => 8,
                _ => 1,
            };
            pos += len as usize - len as usize % unit;
            debug_assert!(pos <= e);
        }
    }
    Ok(())
}

/// In implicit VR the dictionary tells which elements are sequences.
fn implicit_is_sequence(tag: (u16, u16)) -> bool {
    &implicit_vr(tag) == b"SQ"
}

/// The dictionary's VR of `tag` (`UN` when unknown or context-dependent).
fn implicit_vr(tag: (u16, u16)) -> [u8; 2] {
    use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry, VirtualVr};
    match dicom_dictionary_std::StandardDataDictionary
        .by_tag(dicom_core::Tag(tag.0, tag.1))
        .map(|e| e.vr())
    {
        Some(VirtualVr::Exact(vr)) => {
            let s = vr.to_string().as_bytes();
            [s[0], s[1]]
        }
        _ => *b"UN",
    }
}

fn checked_end(start: usize, len: u32, limit: usize, tag: (u16, u16)) -> Result<usize, String> {
    let e = start as u64 + len as u64;
    if e > limit as u64 {
        return Err(format!(
            "element ({:04X},{:04X}) declares {len} bytes but only {} remain",
            tag.0,
            tag.1,
            limit.saturating_sub(start)
        ));
    }
    Ok(e as usize)
}

/// (tag, length, header size) of the element at `pos`.
fn header(
    b: &[u8],
    pos: usize,
    explicit: bool,
    be: bool,
) -> Result<((u16, u16), u32, usize), String> {
    if pos + 8 > b.len() {
        return Err(format!("element header truncated at byte {}", pos + 128));
    }
    let tag = (rd16(b, pos, be), rd16(b, pos + 2, be));
    if !explicit {
        return Ok((tag, rd32(b, pos + 4, be), 8));
    }
    // Only these VRs have a 2-byte length; any other (an unknown one too) is read with the
    // 4-byte form, as the parser does.
    let long = !matches!(
        &b[pos + 4..pos + 6],
        b"AE"
            | b"AS"
            | b"AT"
            | b"CS"
            | b"DA"
            | b"DS"
            | b"DT"
            | b"FL"
            | b"FD"
            | b"IS"
            | b"LO"
            | b"LT"
            | b"PN"
            | b"SH"
            | b"SL"
            | b"SS"
            | b"ST"
            | b"TM"
            | b"UI"
            | b"UL"
            | b"US"
    );
    if !long {
        return Ok((tag, rd16(b, pos + 6, be) as u32, 8));
    }
    if pos + 12 > b.len() {
        return Err(format!("element header truncated at byte {}", pos + 128));
    }
    Ok((tag, rd32(b, pos + 8, be), 12))
}

/// Reads one DICOM file held in memory (with or without the 128-byte preamble).
pub fn from_bytes(path: &Path, bytes: &[u8], options: &LoadOptions) -> Result<Loaded, IoError> {
    let s = parse_image(path, bytes)?;
    assemble(path, vec![s], 0, vec![], options)
}

/// Parses one DICOM image held in memory (with or without the 128-byte preamble); `path`
/// names it in errors. [`assemble`] stacks such images into a series.
pub(crate) fn parse_image(path: &Path, bytes: &[u8]) -> Result<Slice, IoError> {
    let body = if is_dicom_head(bytes) {
        &bytes[128..]
    } else {
        bytes
    };
    parse(path, body)
}

/// Whether a parse error says the object holds no image (a DICOMDIR, a report): such
/// objects are skipped among the images of a series.
pub(crate) fn is_not_an_image(e: &IoError) -> bool {
    e.to_string().contains("no PixelData")
}

/// Reads the DICOM files among `files` as one series (`label` names it in errors).
pub fn from_files(
    label: &Path,
    files: &[PathBuf],
    options: &LoadOptions,
) -> Result<Loaded, IoError> {
    let mut slices = Vec::new();
    let mut skipped = 0;
    for f in files {
        let mut head = [0u8; 132];
        let is_dicom = std::fs::File::open(f)
            .and_then(|mut h| std::io::Read::read_exact(&mut h, &mut head))
            .is_ok()
            && is_dicom_head(&head);
        if !is_dicom && files.len() > 1 {
            skipped += 1;
            continue;
        }
        if !is_dicom && !has_ext(f, &["dcm", "dicom"]) {
            return Err(derr(f, "not a DICOM file (no DICM marker at byte 128)"));
        }
        match read_slice(f) {
            Ok(s) => slices.push(s),
            // A non-image object (a DICOMDIR, a report) among the images is skipped.
            Err(e) if files.len() > 1 && is_not_an_image(&e) => skipped += 1,
            Err(e) => return Err(e),
        }
    }
    if slices.is_empty() {
        return Err(derr(
            label,
            format!("holds no DICOM images ({} files looked at)", files.len()),
        ));
    }
    assemble(label, slices, skipped, vec![], options)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Groups, sorts and stacks parsed images into one volume (see the module doc); `label`
/// names the folder, list or archive in errors, `notes` start the volume's notes.
pub(crate) fn assemble(
    label: &Path,
    slices: Vec<Slice>,
    skipped: usize,
    mut notes: Vec<String>,
    options: &LoadOptions,
) -> Result<Loaded, IoError> {
    if skipped > 0 {
        notes.push(format!(
            "{skipped} files that are not DICOM images were skipped"
        ));
    }
    // Group by series.
    let mut groups: BTreeMap<String, Vec<Slice>> = BTreeMap::new();
    for s in slices {
        groups.entry(s.series.clone()).or_default().push(s);
    }
    let mut slices = if groups.len() == 1 {
        groups.into_values().next().expect("one group")
    } else {
        let list: Vec<String> = groups
            .iter()
            .enumerate()
            .map(|(i, (uid, v))| {
                format!(
                    "{}: {uid} '{}' ({} images)",
                    i + 1,
                    v[0].description,
                    v.len()
                )
            })
            .collect();
        let chosen = options.series.as_deref().and_then(|want| {
            let by_index = want
                .parse::<usize>()
                .ok()
                .filter(|&i| i >= 1 && i <= groups.len());
            groups
                .keys()
                .enumerate()
                .find(|(i, k)| Some(i + 1) == by_index || k.as_str() == want)
                .map(|(_, k)| k.clone())
        });
        match chosen {
            Some(k) => {
                notes.push(format!("series {k} chosen of {}", groups.len()));
                groups.remove(&k).expect("chosen key exists")
            }
            None => {
                return Err(derr(
                    label,
                    format!(
                        "holds {} DICOM series; choose one with --series (number or UID): {}",
                        groups.len(),
                        list.join("; ")
                    ),
                ))
            }
        }
    };
    let first = &slices[0];
    let (rows, cols, ty) = (first.rows, first.cols, first.ty);
    let (first_path, first_iop, first_ps, first_step) = (
        first.path.clone(),
        first.iop,
        first.pixel_spacing,
        first.slice_step,
    );
    for s in &slices[1..] {
        if (s.rows, s.cols) != (rows, cols) {
            return Err(derr(
                label,
                format!(
                    "DICOM slices differ in size: {} is {}x{}, {} is {cols}x{rows}",
                    s.path.display(),
                    s.cols,
                    s.rows,
                    first.path.display()
                ),
            ));
        }
        if s.ty != ty {
            return Err(derr(
                label,
                format!(
                    "DICOM slices differ in pixel type: {} is {}, {} is {}",
                    s.path.display(),
                    s.ty.name(),
                    first.path.display(),
                    ty.name()
                ),
            ));
        }
    }
    if slices.len() > 1 && slices.iter().any(|s| s.frames != 1) {
        return Err(derr(
            label,
            "DICOM series mixes multi-frame images with other images",
        ));
    }
    let frames = slices[0].frames;
    let depth = slices.len() * frames;
    let first_path = &first_path;
    let mut geometry = Geometry::default();
    if let Some(ps) = first_ps {
        geometry.spacing[0] = ps[1];
        geometry.spacing[1] = ps[0];
    } else {
        notes.push("no PixelSpacing: 1 mm assumed".into());
    }
    let orientation: String;
    let all_pos = slices.iter().all(|s| s.ipp.is_some() && s.iop.is_some());
    if all_pos {
        let iop = first_iop.expect("checked");
        let (r, c) = ([iop[0], iop[1], iop[2]], [iop[3], iop[4], iop[5]]);
        let normal = cross(r, c);
        let nl = dot(normal, normal).sqrt();
        if nl.is_nan() || nl <= 1e-6 {
            return Err(derr(
                label,
                format!(
                    "DICOM ImageOrientationPatient {iop:?} of {} is degenerate",
                    first_path.display()
                ),
            ));
        }
        let normal = normal.map(|x| x / nl);
        for s in &slices[1..] {
            let o = s.iop.expect("checked");
            if o.iter().zip(iop.iter()).any(|(a, b)| (a - b).abs() > 1e-3) {
                return Err(derr(
                    label,
                    format!("DICOM slices are not parallel: {} and {} have different ImageOrientationPatient", s.path.display(), first_path.display()),
                ));
            }
        }
        slices.sort_by(|a, b| {
            dot(a.ipp.expect("checked"), normal).total_cmp(&dot(b.ipp.expect("checked"), normal))
        });
        let pos: Vec<f64> = slices
            .iter()
            .map(|s| dot(s.ipp.expect("checked"), normal))
            .collect();
        let steps: Vec<f64> = pos.windows(2).map(|w| w[1] - w[0]).collect();
        for (i, st) in steps.iter().enumerate() {
            if *st < 1e-4 {
                return Err(derr(
                    label,
                    format!(
                        "two DICOM slices at the same position {:.3} mm: {} and {} (mixed acquisitions in one series?)",
                        pos[i], slices[i].path.display(), slices[i + 1].path.display()
                    ),
                ));
            }
        }
        if !steps.is_empty() {
            let mut sorted = steps.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[sorted.len() / 2];
            geometry.spacing[2] = median;
            let tol = 0.01 * median + 1e-3;
            let odd: Vec<String> = steps
                .iter()
                .enumerate()
                .filter(|(_, s)| (*s - median).abs() > tol)
                .map(|(i, s)| format!("{:.3} mm between slices {} and {}", s, i + 1, i + 2))
                .collect();
            if !odd.is_empty() {
                notes.push(format!(
                    "warning: uneven slice spacing (gaps or overlaps), {} mm used throughout: {}",
                    median,
                    odd.iter().take(5).cloned().collect::<Vec<_>>().join(", ")
                ));
            }
            // In-plane offsets of the positions (a tilted gantry) are not modelled.
            let p0 = first_ipp(&slices);
            let pl = slices.last().and_then(|s| s.ipp).expect("checked");
            let d = [pl[0] - p0[0], pl[1] - p0[1], pl[2] - p0[2]];
            let along = dot(d, normal);
            let off = (dot(d, d) - along * along).max(0.0).sqrt();
            if off > 0.01 * along.abs() + 1e-3 {
                notes.push(format!("warning: slice positions drift {off:.3} mm sideways (gantry tilt); not corrected"));
            }
        } else if let Some(st) = first_step {
            geometry.spacing[2] = st;
        }
        geometry.origin = first_ipp(&slices);
        geometry.direction = Some([r, c, normal]);
        orientation =
            "ImageOrientationPatient; slices sorted by ImagePositionPatient along the normal (LPS)"
                .into();
    } else if slices.iter().all(|s| s.instance.is_some()) {
        slices.sort_by_key(|s| s.instance);
        notes.push("warning: no ImagePositionPatient/ImageOrientationPatient: slices sorted by InstanceNumber, orientation unknown".into());
        geometry.spacing[2] = first_step.unwrap_or(1.0);
        orientation = "unknown (identity)".into();
    } else if slices.len() == 1 {
        geometry.spacing[2] = first_step.unwrap_or(1.0);
        orientation = "unknown (identity)".into();
    } else {
        return Err(derr(label, "DICOM slices have neither ImagePositionPatient nor InstanceNumber: their order is unknown"));
    }
    if frames > 1 {
        notes.push(format!("multi-frame DICOM: {frames} frames stacked, spacing from SpacingBetweenSlices/SliceThickness"));
        geometry.spacing[2] = first_step.unwrap_or(1.0);
    }
    let count = rows.checked_mul(cols).and_then(|x| x.checked_mul(depth));
    format::voxel_count(label, [cols, rows, depth])?;
    let _ = count;
    let rescale = slices[0].rescale;
    let same_rescale = slices.iter().all(|s| s.rescale == rescale);
    let n_slices = slices.len();
    let fmt = if n_slices > 1 {
        format!("DICOM series ({n_slices} images)")
    } else {
        "DICOM".to_string()
    };
    if same_rescale {
        let mut bytes = Vec::with_capacity(rows * cols * depth * ty.size());
        for s in &slices {
            bytes.extend_from_slice(&s.bytes);
        }
        drop(slices);
        let layout = Layout {
            dims: [cols, rows, depth],
            ty,
            big_endian: false,
            rescale: Some(rescale),
        };
        return format::finish(
            label,
            &layout,
            &bytes,
            geometry,
            &fmt,
            &orientation,
            notes,
            options,
        );
    }
    // Different rescales per slice: apply each, store float32.
    let mut vals = Vec::with_capacity(rows * cols * depth);
    for s in &slices {
        let mut n = Vec::new();
        match format::convert(&s.bytes, ty, false, Some(s.rescale), &mut n) {
            volcast::VoxelData::U8(v) => vals.extend(v.iter().map(|&x| x as f32)),
            volcast::VoxelData::U16(v) => vals.extend(v.iter().map(|&x| x as f32)),
            volcast::VoxelData::I16(v) => vals.extend(v.iter().map(|&x| x as f32)),
            volcast::VoxelData::F32(v) => vals.extend(v),
        }
    }
    notes.push(
        "rescale slope/intercept differ between slices: each applied, stored as float32".into(),
    );
    format::build_volume(
        label,
        [cols, rows, depth],
        volcast::VoxelData::F32(vals.into()),
        geometry,
        &fmt,
        &orientation,
        ty.name(),
        notes,
        options,
    )
}

fn first_ipp(slices: &[Slice]) -> [f64; 3] {
    slices[0].ipp.unwrap_or([0.0; 3])
}
