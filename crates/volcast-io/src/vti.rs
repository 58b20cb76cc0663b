//! VTK XML ImageData (`.vti`): one piece, one scalar point-data array, stored as ascii,
//! inline base64 (`format="binary"`) or appended (raw or base64), uncompressed or with
//! `vtkZLibDataCompressor`; UInt32 or UInt64 headers; either byte order. The XML before
//! `<AppendedData>` is parsed with `roxmltree`; the binary part by offsets, each checked.

use std::path::Path;

use base64::Engine;

use crate::format::{self, parse_numbers, Geometry, Layout, SampleType, VolumeFormat};
use crate::nrrd::has_ext;
use crate::{IoError, LoadOptions, Loaded};

pub struct Vti;

impl VolumeFormat for Vti {
    fn name(&self) -> &'static str {
        "VTK ImageData"
    }
    fn detect(&self, path: &Path, head: &[u8]) -> bool {
        has_ext(path, &["vti"])
            || find(head, b"<VTKFile").is_some() && find(head, b"type=\"ImageData\"").is_some()
    }
    fn load(&self, path: &Path, options: &LoadOptions) -> Result<Loaded, IoError> {
        let bytes = format::read_file(path, format::MAX_FILE)?;
        from_bytes(path, &bytes, options)
    }
}

fn data_type(path: &Path, t: &str) -> Result<SampleType, IoError> {
    Ok(match t {
        "Int8" | "Char" => SampleType::I8,
        "UInt8" | "UnsignedChar" => SampleType::U8,
        "Int16" | "Short" => SampleType::I16,
        "UInt16" | "UnsignedShort" => SampleType::U16,
        "Int32" | "Int" => SampleType::I32,
        "UInt32" | "UnsignedInt" => SampleType::U32,
        "Float32" | "Float" => SampleType::F32,
        "Float64" | "Double" => SampleType::F64,
        other => {
            return Err(IoError::invalid(
                path,
                format!("VTK DataArray type '{other}' is not supported"),
            ))
        }
    })
}

struct Ctx<'a> {
    path: &'a Path,
    be: bool,
    hsize: usize,
    zlib: bool,
}

impl Ctx<'_> {
    fn word(&self, b: &[u8]) -> u64 {
        match (self.hsize, self.be) {
            (4, false) => u32::from_le_bytes(b[..4].try_into().expect("4")) as u64,
            (4, true) => u32::from_be_bytes(b[..4].try_into().expect("4")) as u64,
            (_, false) => u64::from_le_bytes(b[..8].try_into().expect("8")),
            (_, true) => u64::from_be_bytes(b[..8].try_into().expect("8")),
        }
    }
    fn err(&self, m: impl Into<String>) -> IoError {
        IoError::invalid(self.path, m)
    }

    /// Decodes one array's binary block (header + data) that starts at `b`, for `want`
    /// bytes of voxels. Returns the voxels.
    fn block(&self, b: &[u8], want: u64) -> Result<Vec<u8>, IoError> {
        let h = self.hsize;
        if !self.zlib {
            if b.len() < h {
                return Err(self.err("VTK data is truncated: no room for the size header"));
            }
            let n = self.word(b);
            if n != want {
                return Err(self.err(format!(
                    "VTK data block holds {n} bytes, the extents need {want}"
                )));
            }
            return Ok(format::slice_exact(self.path, b, h as u64, want, "VTK data")?.to_vec());
        }
        if b.len() < 3 * h {
            return Err(self.err("VTK compressed data is truncated: no room for the block header"));
        }
        let nblocks = self.word(b);
        let bsize = self.word(&b[h..]);
        let last = self.word(&b[2 * h..]);
        if nblocks > (b.len() / h) as u64 {
            return Err(self.err(format!(
                "VTK compressed header claims {nblocks} blocks, more than the data could hold"
            )));
        }
        let nb = nblocks as usize;
        let hdr = (3 + nb) * h;
        if b.len() < hdr {
            return Err(self.err("VTK compressed data is truncated in the block sizes"));
        }
        let total = if nb == 0 {
            0
        } else {
            let last_size = if last == 0 { bsize } else { last };
            (nblocks - 1)
                .checked_mul(bsize)
                .and_then(|x| x.checked_add(last_size))
                .ok_or_else(|| self.err("VTK compressed block sizes overflow"))?
        };
        if total != want {
            return Err(self.err(format!(
                "VTK compressed blocks hold {total} bytes, the extents need {want}"
            )));
        }
        let mut out = Vec::with_capacity(want.min(1 << 30) as usize);
        let mut pos = hdr;
        for i in 0..nb {
            let csize = self.word(&b[(3 + i) * h..]);
            let usize_ = if i + 1 == nb && last != 0 {
                last
            } else {
                bsize
            };
            let end = (pos as u64)
                .checked_add(csize)
                .filter(|&e| e <= b.len() as u64)
                .ok_or_else(|| {
                    self.err(format!(
                        "VTK compressed data is truncated in block {} of {nb}",
                        i + 1
                    ))
                })?;
            let chunk = &b[pos..end as usize];
            let what = format!("VTK compressed block {} of {nb}", i + 1);
            let d = format::inflate_exact(self.path, chunk, usize_, &what)?;
            out.extend_from_slice(&d);
            pos = end as usize;
        }
        Ok(out)
    }
}

/// Decodes a base64 block with a compressed header: the header is encoded on its own.
fn b64_block(ctx: &Ctx, text: &[u8], want: u64) -> Result<Vec<u8>, IoError> {
    let clean: Vec<u8> = text
        .iter()
        .copied()
        .filter(|c| !c.is_ascii_whitespace())
        .collect();
    let h = ctx.hsize;
    let dec = |t: &[u8]| {
        base64::engine::general_purpose::STANDARD
            .decode(t)
            .map_err(|e| ctx.err(format!("VTK base64 data is damaged: {e}")))
    };
    if !ctx.zlib {
        return ctx.block(&dec(&clean)?, want);
    }
    let first = h.div_ceil(3) * 4;
    if clean.len() < first {
        return Err(ctx.err("VTK base64 data is truncated"));
    }
    let head = dec(&clean[..first])?;
    if head.len() < h {
        return Err(ctx.err("VTK base64 block header is damaged"));
    }
    let nb = ctx.word(&head);
    if nb > clean.len() as u64 {
        return Err(ctx.err(format!(
            "VTK compressed header claims {nb} blocks, more than the data could hold"
        )));
    }
    let hdr_chars = ((3 + nb as usize) * h).div_ceil(3) * 4;
    if clean.len() < hdr_chars {
        return Err(ctx.err("VTK base64 data is truncated in the block header"));
    }
    let mut all = dec(&clean[..hdr_chars])?;
    all.truncate((3 + nb as usize) * h);
    all.extend_from_slice(&dec(&clean[hdr_chars..])?);
    ctx.block(&all, want)
}

/// Reads a `.vti` held in memory.
pub fn from_bytes(path: &Path, bytes: &[u8], options: &LoadOptions) -> Result<Loaded, IoError> {
    let err = |m: String| IoError::invalid(path, m);
    let app = find(bytes, b"<AppendedData");
    let xml_part = &bytes[..app.unwrap_or(bytes.len())];
    let mut xml = std::str::from_utf8(xml_part)
        .map_err(|_| err("VTK XML header is not UTF-8 text".into()))?
        .to_string();
    if app.is_some() {
        xml.push_str("</VTKFile>");
    }
    let doc =
        roxmltree::Document::parse(&xml).map_err(|e| err(format!("VTK XML is malformed: {e}")))?;
    let root = doc.root_element();
    if root.tag_name().name() != "VTKFile" || root.attribute("type") != Some("ImageData") {
        return Err(err(
            "not a VTK XML ImageData file (VTKFile type=\"ImageData\")".into(),
        ));
    }
    let be = root.attribute("byte_order") == Some("BigEndian");
    let hsize = match root.attribute("header_type") {
        None | Some("UInt32") => 4,
        Some("UInt64") => 8,
        Some(o) => {
            return Err(err(format!(
                "VTK header_type '{o}' is not UInt32 or UInt64"
            )))
        }
    };
    let zlib = match root.attribute("compressor") {
        None | Some("") => false,
        Some("vtkZLibDataCompressor") => true,
        Some(o) => {
            return Err(err(format!(
                "VTK compressor '{o}' is not supported (zlib is)"
            )))
        }
    };
    let ctx = Ctx {
        path,
        be,
        hsize,
        zlib,
    };
    let image = root
        .children()
        .find(|n| n.has_tag_name("ImageData"))
        .ok_or_else(|| err("VTK file has no ImageData element".into()))?;
    let ext = image
        .attribute("WholeExtent")
        .and_then(parse_numbers)
        .filter(|e| e.len() == 6 && e.iter().all(|v| v.fract() == 0.0 && v.abs() < 1e15))
        .ok_or_else(|| err("VTK ImageData WholeExtent is not six integers".into()))?;
    let mut dims = [0usize; 3];
    for a in 0..3 {
        let n = ext[2 * a + 1] - ext[2 * a] + 1.0;
        if n < 1.0 {
            return Err(err(format!(
                "VTK WholeExtent {:?} gives a non-positive size on axis {a}",
                ext
            )));
        }
        dims[a] = n as usize;
    }
    let three = |name: &str, n: usize| -> Result<Option<Vec<f64>>, IoError> {
        match image.attribute(name) {
            None => Ok(None),
            Some(t) => parse_numbers(t)
                .filter(|v| v.len() == n && v.iter().all(|x| x.is_finite()))
                .map(Some)
                .ok_or_else(|| err(format!("VTK {name} '{t}' is not {n} numbers"))),
        }
    };
    let mut geometry = Geometry::default();
    if let Some(s) = three("Spacing", 3)? {
        let s: Vec<f64> = s.iter().map(|v| v.abs()).collect();
        if s.contains(&0.0) {
            return Err(err("VTK Spacing contains a zero".into()));
        }
        geometry.spacing = [s[0], s[1], s[2]];
    }
    if let Some(o) = three("Origin", 3)? {
        geometry.origin = [
            o[0] + ext[0] * geometry.spacing[0],
            o[1] + ext[2] * geometry.spacing[1],
            o[2] + ext[4] * geometry.spacing[2],
        ];
    }
    let mut orientation = "none in the file (identity)".to_string();
    if let Some(d) = three("Direction", 9)? {
        // Row-major matrix whose columns are the index axes.
        geometry.direction = Some([0, 1, 2].map(|c| [d[c], d[3 + c], d[6 + c]]));
        orientation = "Direction (world taken as LPS)".into();
    }
    let pieces: Vec<_> = image
        .children()
        .filter(|n| n.has_tag_name("Piece"))
        .collect();
    if pieces.len() != 1 {
        return Err(err(format!(
            "VTK ImageData has {} pieces; only single-piece files are supported",
            pieces.len()
        )));
    }
    let pd = pieces[0]
        .children()
        .find(|n| n.has_tag_name("PointData"))
        .ok_or_else(|| err("VTK piece has no PointData (only point data is read)".into()))?;
    let arrays: Vec<_> = pd
        .children()
        .filter(|n| n.has_tag_name("DataArray"))
        .collect();
    let array = pd
        .attribute("Scalars")
        .and_then(|s| arrays.iter().find(|a| a.attribute("Name") == Some(s)))
        .or(arrays.first())
        .ok_or_else(|| err("VTK PointData has no DataArray".into()))?;
    let mut notes = Vec::new();
    if arrays.len() > 1 {
        notes.push(format!(
            "VTK PointData has {} arrays; read '{}'",
            arrays.len(),
            array.attribute("Name").unwrap_or("")
        ));
    }
    let ty = data_type(path, array.attribute("type").unwrap_or(""))?;
    if let Some(c) = array.attribute("NumberOfComponents") {
        if c != "1" {
            return Err(err(format!(
                "VTK DataArray has {c} components; only scalars are supported"
            )));
        }
    }
    let layout = Layout {
        dims,
        ty,
        big_endian: be,
        rescale: None,
    };
    let want = layout.byte_len(path)?;
    let fmt = array.attribute("format").unwrap_or("ascii");
    let voxels: Vec<u8> = match fmt {
        "appended" => {
            let app = app.ok_or_else(|| {
                err("VTK array is appended but the file has no AppendedData".into())
            })?;
            let rest = &bytes[app..];
            let tag_end =
                find(rest, b">").ok_or_else(|| err("VTK AppendedData tag is not closed".into()))?;
            let tag = std::str::from_utf8(&rest[..tag_end]).unwrap_or("");
            let raw = !tag.contains("encoding=\"base64\"");
            let us = find(&rest[tag_end..], b"_")
                .ok_or_else(|| err("VTK AppendedData has no '_' marker".into()))?;
            let data = &rest[tag_end + us + 1..];
            let off: u64 = array
                .attribute("offset")
                .unwrap_or("0")
                .trim()
                .parse()
                .map_err(|_| err("VTK DataArray offset is not an integer".into()))?;
            if off > data.len() as u64 {
                return Err(err(format!(
                    "VTK DataArray offset {off} is past the end of the appended data"
                )));
            }
            let block = &data[off as usize..];
            if raw {
                ctx.block(block, want)?
            } else {
                let end = find(block, b"<").unwrap_or(block.len());
                b64_block(&ctx, &block[..end], want)?
            }
        }
        "binary" => {
            let text = array.text().unwrap_or("");
            b64_block(&ctx, text.as_bytes(), want)?
        }
        "ascii" => {
            let text = array.text().unwrap_or("");
            let count = (want / ty.size() as u64) as usize;
            let mut out = Vec::with_capacity(count.min(text.len()) * 8);
            let mut n = 0;
            for w in text.split_whitespace() {
                let v: f64 = w
                    .parse()
                    .map_err(|_| err(format!("VTK ascii value '{w}' is not a number")))?;
                n += 1;
                if n > count {
                    return Err(err(format!(
                        "VTK ascii data holds more than {count} values"
                    )));
                }
                out.extend_from_slice(&v.to_le_bytes());
            }
            if n != count {
                return Err(err(format!(
                    "VTK ascii data is truncated: {n} of {count} values"
                )));
            }
            let l2 = Layout {
                ty: SampleType::F64,
                big_endian: false,
                ..layout
            };
            let mut l = format::finish(
                path,
                &l2,
                &out,
                geometry,
                "VTK ImageData (ascii)",
                &orientation,
                notes,
                options,
            )?;
            l.stored_type = ty.name().into();
            return Ok(l);
        }
        other => {
            return Err(err(format!(
                "VTK DataArray format '{other}' is not supported"
            )))
        }
    };
    let name = format!(
        "VTK ImageData ({}{})",
        if fmt == "appended" {
            "appended"
        } else {
            "base64"
        },
        if zlib { ", zlib" } else { "" }
    );
    format::finish(
        path,
        &layout,
        &voxels,
        geometry,
        &name,
        &orientation,
        notes,
        options,
    )
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}
