//! A zip archive of DICOM images (`series.zip`), read as one DICOM series without
//! unpacking it: members are decompressed one at a time into memory and go through the same
//! series code as a folder (grouped by SeriesInstanceUID, sorted by ImagePositionPatient).
//!
//! Archives lie as easily as headers, so every member is checked before it is inflated:
//! only stored and deflate members, no encryption, a compressed size within the archive, a
//! declared size that its compressed bytes could hold (deflate expands at most ~1032:1) and
//! that keeps the archive's total under [`MAX_TOTAL`]; inflation stops one byte past the declared size, and the zip
//! reader checks each member's CRC-32. Folders are skipped, and so is the debris archivers
//! leave (`__MACOSX/`, `._*` resource forks, `.DS_Store`); any other member must be a
//! DICOM file, or the archive is refused with the member named.

use std::fs::File;
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};

use zip::CompressionMethod;

use crate::dicom;
use crate::format::{self, VolumeFormat, MAX_DEFLATE_RATIO};
use crate::nrrd::has_ext;
use crate::{IoError, LoadOptions, Loaded};

/// The most uncompressed bytes read from one archive (16 GiB): far above any DICOM series
/// that fits the core's limits in practice, far below what a zip bomb claims.
pub const MAX_TOTAL: u64 = 16 << 30;

/// The most members an archive may list.
pub const MAX_MEMBERS: usize = 100_000;

pub struct Zip;

impl VolumeFormat for Zip {
    fn name(&self) -> &'static str {
        "zip (DICOM series)"
    }
    fn detect(&self, path: &Path, head: &[u8]) -> bool {
        is_zip_head(head) || has_ext(path, &["zip"])
    }
    fn load(&self, path: &Path, options: &LoadOptions) -> Result<Loaded, IoError> {
        let file = File::open(path).map_err(|e| format::os_error(path, e))?;
        let len = file.metadata().map_err(|e| IoError::os(path, e))?.len();
        from_reader(path, std::io::BufReader::new(file), len, options)
    }
}

/// A local file header or an empty archive's end record.
pub fn is_zip_head(head: &[u8]) -> bool {
    head.starts_with(b"PK\x03\x04") || head.starts_with(b"PK\x05\x06")
}

/// Reads a zip archive held in memory (`path` names it in errors).
pub fn from_bytes(path: &Path, bytes: &[u8], options: &LoadOptions) -> Result<Loaded, IoError> {
    from_reader(
        path,
        std::io::Cursor::new(bytes),
        bytes.len() as u64,
        options,
    )
}

/// Archive debris that is not part of the data: macOS resource forks and folder metadata.
fn is_debris(name: &str) -> bool {
    let base = name.rsplit('/').next().unwrap_or(name);
    name.starts_with("__MACOSX/") || base.starts_with("._") || base == ".DS_Store"
}

/// Reads the DICOM images in a zip archive `len` bytes long as one series.
pub fn from_reader<R: Read + Seek>(
    path: &Path,
    reader: R,
    len: u64,
    options: &LoadOptions,
) -> Result<Loaded, IoError> {
    let bad = |m: String| IoError::invalid(path, m);
    let mut archive = zip::ZipArchive::new(reader)
        .map_err(|e| bad(format!("not a readable zip archive ({len} bytes): {e}")))?;
    let count = archive.len();
    if count > MAX_MEMBERS {
        return Err(bad(format!(
            "zip archive lists {count} members, more than the {MAX_MEMBERS} volcast reads"
        )));
    }
    let mut slices = Vec::new();
    let (mut skipped, mut folders, mut debris) = (0usize, 0usize, 0usize);
    let mut total = 0u64;
    for i in 0..count {
        // Look at the member's record before inflating anything.
        let (name, size) = {
            let entry = archive
                .by_index_raw(i)
                .map_err(|e| bad(format!("zip member {}: {e}", i + 1)))?;
            let name = entry
                .name()
                .map(|n| n.into_owned())
                .unwrap_or_else(|_| format!("#{}", i + 1));
            if entry.is_dir() {
                folders += 1;
                continue;
            }
            if is_debris(&name) {
                debris += 1;
                continue;
            }
            let member = member_path(path, &name);
            let refuse = |m: String| IoError::invalid(&member, m);
            if entry.encrypted() {
                return Err(refuse(
                    "zip member is encrypted; only unencrypted archives are read".into(),
                ));
            }
            let (size, packed) = (entry.size(), entry.compressed_size());
            if packed > len {
                return Err(refuse(format!(
                    "zip member declares {packed} compressed bytes but the archive is only {len} bytes long"
                )));
            }
            match entry.compression() {
                CompressionMethod::Stored if size != packed => {
                    return Err(refuse(format!(
                        "zip member is stored uncompressed but declares {size} bytes in {packed}"
                    )))
                }
                CompressionMethod::Stored => {}
                CompressionMethod::Deflated => {
                    if size > packed.saturating_mul(MAX_DEFLATE_RATIO) + 4096 {
                        return Err(refuse(format!(
                            "zip member declares {size} bytes, which its {packed} deflated bytes cannot hold"
                        )));
                    }
                }
                other => {
                    return Err(refuse(format!(
                        "zip member is compressed with {other}; only stored and deflate members are read"
                    )))
                }
            }
            total = total.saturating_add(size);
            if total > MAX_TOTAL {
                return Err(bad(format!(
                    "zip archive's members declare more than {MAX_TOTAL} bytes in all; refusing to inflate them"
                )));
            }
            (name, size)
        };
        let member = member_path(path, &name);
        let refuse = |m: String| IoError::invalid(&member, m);
        let mut entry = archive
            .by_index(i)
            .map_err(|e| refuse(format!("zip member cannot be read: {e}")))?;
        // The declared size is checked above but may still lie: reserve little up front.
        let mut bytes = Vec::with_capacity(size.min(1 << 26) as usize);
        (&mut entry)
            .take(size + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| {
                refuse(format!(
                    "zip member is damaged after {} of {size} bytes: {e}",
                    bytes.len()
                ))
            })?;
        drop(entry);
        if bytes.len() as u64 > size {
            return Err(refuse(format!(
                "zip member inflates to more than the {size} bytes its header declares"
            )));
        }
        if (bytes.len() as u64) < size {
            return Err(refuse(format!(
                "zip member ends early: {} of the {size} bytes its header declares",
                bytes.len()
            )));
        }
        if !dicom::is_dicom_head(&bytes) {
            return Err(refuse(
                "zip member is not a DICOM file (no DICM marker at byte 128); a zip archive is read as one DICOM series".into(),
            ));
        }
        match dicom::parse_image(&member, &bytes) {
            Ok(s) => slices.push(s),
            // A DICOMDIR or another non-image object among the images is skipped.
            Err(e) if dicom::is_not_an_image(&e) => skipped += 1,
            Err(e) => return Err(e),
        }
    }
    if slices.is_empty() {
        return Err(bad(format!(
            "zip archive holds no DICOM images ({} members, {folders} of them folders{})",
            count,
            if debris > 0 {
                format!(", {debris} archiver debris")
            } else {
                String::new()
            }
        )));
    }
    let mut notes = vec![format!(
        "read from a zip archive: {} DICOM images inflated in memory ({total} bytes)",
        slices.len() + skipped
    )];
    if debris > 0 {
        notes.push(format!(
            "{debris} archiver debris members skipped (__MACOSX/, ._*, .DS_Store)"
        ));
    }
    let mut loaded = dicom::assemble(path, slices, skipped, notes, options)?;
    loaded.format = format!("{} from a zip archive", loaded.format);
    Ok(loaded)
}

/// `archive.zip/member/name`, the name a member goes by in errors and notes.
fn member_path(archive: &Path, name: &str) -> PathBuf {
    PathBuf::from(format!(
        "{}/{}",
        archive.display(),
        name.trim_start_matches('/')
    ))
}
