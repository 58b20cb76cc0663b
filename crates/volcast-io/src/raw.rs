//! Headerless raw volumes: `name_XxYxZ_type.raw` (Open SciVis naming) gives dims and type;
//! flags override; `.raw.gz` is decompressed on the fly. Little-endian, x fastest.
//! An uncompressed file of uint8, uint16, int16 or float32 on a little-endian host is
//! memory-mapped rather than read (see [`crate::mmap`] for when, and its caveat).

use std::fs::File;
use std::io::Read;
use std::path::Path;

use volcast::{VoxelData, VoxelType};

use crate::format::{self, Geometry, Layout, SampleType};
use crate::mmap;
use crate::{IoError, LoadOptions, Loaded};

/// Parses the sample-type names of Open SciVis file names and of the command line.
pub fn parse_sample_type(s: &str) -> Option<SampleType> {
    Some(match s.to_ascii_lowercase().as_str() {
        "uint8" | "u8" | "uchar" => SampleType::U8,
        "int8" | "i8" | "char" => SampleType::I8,
        "uint16" | "u16" | "ushort" => SampleType::U16,
        "int16" | "i16" | "short" => SampleType::I16,
        "uint32" | "u32" | "uint" => SampleType::U32,
        "int32" | "i32" | "int" => SampleType::I32,
        "float32" | "f32" | "float" => SampleType::F32,
        "float64" | "f64" | "double" => SampleType::F64,
        _ => return None,
    })
}

/// Dims and sample type from an Open SciVis file name (any of the eight types).
pub fn parse_scivis_name_any(file_name: &str) -> Option<([usize; 3], SampleType)> {
    let stem = file_name
        .strip_suffix(".gz")
        .unwrap_or(file_name)
        .strip_suffix(".raw")?;
    let mut parts = stem.rsplitn(3, '_');
    let ty = parse_sample_type(parts.next()?)?;
    let d: Vec<usize> = parts
        .next()?
        .split('x')
        .map(|s| s.parse().ok())
        .collect::<Option<_>>()?;
    (d.len() == 3).then(|| ([d[0], d[1], d[2]], ty))
}

fn from_core(t: VoxelType) -> SampleType {
    match t {
        VoxelType::U8 => SampleType::U8,
        VoxelType::U16 => SampleType::U16,
        VoxelType::I16 => SampleType::I16,
        VoxelType::F32 => SampleType::F32,
    }
}

/// Dims and type from an Open SciVis file name, e.g. `engine_256x256x128_uint8.raw`.
pub fn parse_scivis_name(file_name: &str) -> Option<([usize; 3], VoxelType)> {
    let stem = file_name
        .strip_suffix(".gz")
        .unwrap_or(file_name)
        .strip_suffix(".raw")?;
    let mut parts = stem.rsplitn(3, '_');
    let ty = VoxelType::parse(parts.next()?)?;
    let dims_text = parts.next()?;
    let d: Vec<usize> = dims_text
        .split('x')
        .map(|s| s.parse().ok())
        .collect::<Option<_>>()?;
    (d.len() == 3).then(|| ([d[0], d[1], d[2]], ty))
}

/// Reads a raw volume.
pub fn load_raw(path: &Path, options: &LoadOptions) -> Result<Loaded, IoError> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let inferred = parse_scivis_name_any(name);
    let dims = options.dims.or(inferred.map(|i| i.0)).ok_or_else(|| {
        IoError::invalid(
            path,
            "cannot tell the dimensions: name the file like name_256x256x128_uint8.raw or pass --dims X,Y,Z",
        )
    })?;
    let ty = options
        .voxel_type
        .map(from_core)
        .or(inferred.map(|i| i.1))
        .ok_or_else(|| {
            IoError::invalid(
                path,
                "cannot tell the voxel type: pass --type uint8|uint16|int16|float32",
            )
        })?;
    let layout = Layout {
        dims,
        ty,
        big_endian: false,
        rescale: None,
    };
    let want = layout.byte_len(path)?;
    let gz = name.ends_with(".gz");
    let orientation = "none in the file (identity)";
    let fmt = match (gz, inferred.is_some() && options.dims.is_none()) {
        (true, true) => "raw (gzip, Open SciVis name)",
        (true, false) => "raw (gzip)",
        (false, true) => "raw (Open SciVis name)",
        (false, false) => "raw",
    };
    let file = File::open(path).map_err(|e| format::os_error(path, e))?;
    let len = file.metadata().map_err(|e| IoError::os(path, e))?.len();
    let bytes = if gz {
        format::gunzip_exact(
            path,
            std::io::BufReader::new(file),
            len,
            want,
            "raw gzip data",
        )?
    } else {
        if len != want {
            return Err(size_mismatch(path, dims, ty.name(), want, len));
        }
        // Uncompressed, in the engines' type and little-endian on a little-endian host: the
        // file's pages are the voxels (see `mmap` for the caveat).
        if let Some(data) = mmap::map_voxels(&file, len, 0, want, &layout, options) {
            return format::build_volume(
                path,
                dims,
                data,
                Geometry::default(),
                fmt,
                orientation,
                ty.name(),
                vec![mmap::NOTE.to_string()],
                options,
            );
        }
        let mut buf = Vec::with_capacity(want as usize);
        file.take(want)
            .read_to_end(&mut buf)
            .map_err(|e| IoError::os(path, e))?;
        if buf.len() as u64 != want {
            return Err(size_mismatch(path, dims, ty.name(), want, buf.len() as u64));
        }
        buf
    };
    format::finish(
        path,
        &layout,
        &bytes,
        Geometry::default(),
        fmt,
        orientation,
        vec![],
        options,
    )
}

fn size_mismatch(path: &Path, dims: [usize; 3], ty: &str, want: u64, got: u64) -> IoError {
    IoError::invalid(
        path,
        format!(
            "holds {got} bytes but {}x{}x{} {} needs {want}; check --dims and --type",
            dims[0], dims[1], dims[2], ty
        ),
    )
}

/// Little-endian bytes to voxel data.
pub fn decode_le(bytes: &[u8], ty: VoxelType) -> VoxelData {
    match ty {
        VoxelType::U8 => VoxelData::U8(bytes.to_vec().into()),
        VoxelType::U16 => VoxelData::U16(
            bytes
                .chunks_exact(2)
                .map(|c| u16::from_le_bytes([c[0], c[1]]))
                .collect(),
        ),
        VoxelType::I16 => VoxelData::I16(
            bytes
                .chunks_exact(2)
                .map(|c| i16::from_le_bytes([c[0], c[1]]))
                .collect(),
        ),
        VoxelType::F32 => VoxelData::F32(
            bytes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_open_scivis_names() {
        assert_eq!(
            parse_scivis_name("engine_256x256x128_uint8.raw"),
            Some(([256, 256, 128], VoxelType::U8))
        );
        assert_eq!(
            parse_scivis_name("foot-lossy_256x256x256_uint8.raw.gz"),
            Some(([256, 256, 256], VoxelType::U8))
        );
        assert_eq!(
            parse_scivis_name("cranium_256x256x108_int16.raw"),
            Some(([256, 256, 108], VoxelType::I16))
        );
        assert_eq!(parse_scivis_name("volume.raw"), None);
        assert_eq!(parse_scivis_name("a_1x2_uint8.raw"), None);
    }

    #[test]
    fn reads_little_endian_and_checks_the_size() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t_2x1x1_int16.raw");
        std::fs::write(&p, [0x01, 0x00, 0xff, 0xff]).unwrap();
        let v = load_raw(&p, &LoadOptions::default()).unwrap().volume;
        assert_eq!(v.data(), &VoxelData::I16(vec![1, -1].into()));
        let short = dir.path().join("t_3x1x1_int16.raw");
        std::fs::write(&short, [0u8; 4]).unwrap();
        let e = load_raw(&short, &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t_3x1x1_int16.raw") && e.contains("needs 6"),
            "{e}"
        );
    }
}
