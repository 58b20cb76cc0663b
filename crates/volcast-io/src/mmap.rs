//! Memory-mapped voxel files: uncompressed samples that are already in the engines' type and
//! the host's byte order are read in place from the file's pages instead of being copied
//! into memory.
//!
//! # Safety caveat
//!
//! A mapped volume *is* the file. If another process truncates the file while it is mapped,
//! touching a voxel past the new end raises SIGBUS and kills the program; if it rewrites
//! the file, voxels change under the renderer (the value range and octree computed at load
//! no longer match the data). Nothing inside the process can prevent this. Map only files
//! that nothing is writing, or load with [`LoadOptions::no_mmap`](crate::LoadOptions) (CLI
//! `--no-mmap`) to read a private copy.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use volcast::{ByteOwner, Samples, VoxelData};

use crate::format::{Layout, SampleType};
use crate::LoadOptions;

/// The note a mapped load adds to `Loaded.notes` (what `volcast info` prints).
pub const NOTE: &str = "memory-mapped: voxels are read in place from the file (read-only; it must not be truncated or rewritten while open; --no-mmap reads a copy)";

/// A read-only map of a whole file, the owner of mapped samples.
struct MappedFile(memmap2::Mmap);

// SAFETY: a read-only map keeps its address and length until it is dropped, and this
// process never writes to it. (Other processes can; see the module's caveat.)
unsafe impl ByteOwner for MappedFile {
    fn bytes(&self) -> &[u8] {
        &self.0
    }
    fn describe(&self) -> &str {
        "memory-mapped file"
    }
}

/// Maps the `want` bytes of voxels at `offset` in `file` (`file_len` bytes long), when that
/// is safe and saves a copy: memory maps allowed by `options`, samples of a type the
/// engines read (uint8, uint16, int16, float32) in the host's byte order, no rescale,
/// `offset` a multiple of the sample size (the map starts page-aligned), and the voxels
/// inside the file. Returns `None` — read the file instead — otherwise, or when the map
/// fails (a filesystem that cannot map, say).
pub fn map_voxels(
    file: &File,
    file_len: u64,
    offset: u64,
    want: u64,
    layout: &Layout,
    options: &LoadOptions,
) -> Option<VoxelData> {
    let core_type = matches!(
        layout.ty,
        SampleType::U8 | SampleType::U16 | SampleType::I16 | SampleType::F32
    );
    if options.no_mmap || !core_type {
        return None;
    }
    if layout.big_endian != cfg!(target_endian = "big") {
        return None;
    }
    if layout.rescale.is_some_and(|(s, i)| !(s == 1.0 && i == 0.0)) {
        return None;
    }
    let size = layout.ty.size() as u64;
    let end = offset.checked_add(want)?;
    // `want` is whole samples (`Layout::byte_len`); the alignment of `offset` is checked
    // by `Samples::from_shared` on the page-aligned map.
    if want == 0 || end > file_len {
        return None;
    }
    let offset = usize::try_from(offset).ok()?;
    let count = usize::try_from(want / size).ok()?;
    // SAFETY: the map is read-only and never written by this process; the caveat about
    // other processes truncating or rewriting the file is documented above and in
    // docs/formats.md.
    let map = unsafe { memmap2::Mmap::map(file) }.ok()?;
    if (map.len() as u64) < end {
        // The file shrank between the size check and the map.
        return None;
    }
    let owner: Arc<dyn ByteOwner> = Arc::new(MappedFile(map));
    Some(match layout.ty {
        SampleType::U8 => VoxelData::U8(Samples::from_shared(owner, offset, count).ok()?),
        SampleType::U16 => VoxelData::U16(Samples::from_shared(owner, offset, count).ok()?),
        SampleType::I16 => VoxelData::I16(Samples::from_shared(owner, offset, count).ok()?),
        SampleType::F32 => VoxelData::F32(Samples::from_shared(owner, offset, count).ok()?),
        _ => return None,
    })
}

/// As [`map_voxels`] for a data file named by a header (NRRD `data file`, MetaImage
/// `ElementDataFile`): `offset` `None` means the voxels are the last `want` bytes.
pub fn map_data_file(
    path: &Path,
    offset: Option<u64>,
    want: u64,
    layout: &Layout,
    options: &LoadOptions,
) -> Option<VoxelData> {
    if options.no_mmap {
        return None;
    }
    let file = File::open(path).ok()?;
    let len = file.metadata().ok()?.len();
    let offset = match offset {
        Some(o) => o,
        None => len.checked_sub(want)?,
    };
    map_voxels(&file, len, offset, want, layout, options)
}
