//! The paper's four datasets (shared/data/paper/) and trilinear upsampling, by which the
//! paper enlarged fuel from 64³ to 256³ and by which `bench scale` grows real data.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use volcast::{Volume, VoxelData};

/// One dataset of a benchmark run.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetSpec {
    /// Name in reports ("foot", "fuel-256", …).
    pub name: String,
    /// Transfer-function preset.
    pub preset: String,
    /// File-name prefix in the data folder (`foot` matches `foot-lossy_256x256x256_uint8.raw`).
    pub file_prefix: String,
    /// Trilinear upsampling to these dimensions, if any.
    pub upsample_to: Option<[usize; 3]>,
}

impl DatasetSpec {
    fn new(name: &str, preset: &str, upsample_to: Option<[usize; 3]>) -> DatasetSpec {
        DatasetSpec {
            name: name.into(),
            preset: preset.into(),
            file_prefix: preset.into(),
            upsample_to,
        }
    }
}

/// The paper's datasets: foot, aneurism, engine and fuel enlarged to 256³ (Table 1);
/// with `with_original_fuel`, also fuel at its own 64³.
pub fn paper_datasets(with_original_fuel: bool) -> Vec<DatasetSpec> {
    let mut v = vec![
        DatasetSpec::new("foot", "foot", None),
        DatasetSpec::new("aneurism", "aneurism", None),
        DatasetSpec::new("engine", "engine", None),
        DatasetSpec::new("fuel-256", "fuel", Some([256, 256, 256])),
    ];
    if with_original_fuel {
        v.push(DatasetSpec::new("fuel-64", "fuel", None));
    }
    v
}

/// The data folder: `explicit`, else `shared/data/paper` found from the working directory
/// or from this crate's source folder.
pub fn find_data_dir(explicit: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = explicit {
        if !p.is_dir() {
            bail!("--data {}: not a folder", p.display());
        }
        return Ok(p.to_path_buf());
    }
    let mut candidates = vec![];
    if let Ok(cwd) = std::env::current_dir() {
        for up in cwd.ancestors().take(4) {
            candidates.push(up.join("shared/data/paper"));
            candidates.push(up.join("../shared/data/paper"));
        }
    }
    candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/paper"));
    candidates.into_iter().find(|p| p.is_dir()).ok_or_else(|| {
        anyhow::anyhow!(
            "cannot find the paper's datasets (shared/data/paper); pass --data DIR, a folder \
                 with files named like foot_256x256x256_uint8.raw"
        )
    })
}

/// The file in `dir` whose name starts with `prefix` followed by `_` or `-` and ends in
/// `.raw` (Open SciVis naming).
pub fn find_file(dir: &Path, prefix: &str) -> Result<PathBuf> {
    let mut hits: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            name.ends_with(".raw")
                && name.starts_with(prefix)
                && matches!(name.as_bytes().get(prefix.len()), Some(b'_') | Some(b'-'))
        })
        .collect();
    hits.sort();
    hits.into_iter().next().ok_or_else(|| {
        anyhow::anyhow!(
            "no file {prefix}_<X>x<Y>x<Z>_<type>.raw in {} (the paper's datasets are in \
             shared/data/paper)",
            dir.display()
        )
    })
}

/// A loaded dataset and where it came from.
#[derive(Debug, Clone)]
pub struct LoadedDataset {
    pub spec: DatasetSpec,
    pub file: PathBuf,
    pub volume: Volume,
    /// Dimensions of the file when the volume was upsampled from it.
    pub upsampled_from: Option<[usize; 3]>,
}

/// Loads a dataset (and upsamples it when the spec says so).
pub fn load(dir: &Path, spec: &DatasetSpec) -> Result<LoadedDataset> {
    let file = find_file(dir, &spec.file_prefix)?;
    let volume = read_raw_u8(&file)?;
    match spec.upsample_to {
        Some(to) if to != volume.dims() => {
            let from = volume.dims();
            // The enlarged grid keeps the file's spacing per voxel, as the paper's
            // "256³ fuel" does: a step of one voxel is one voxel of the new grid.
            let up = upsample_trilinear(&volume, to)?.with_spacing(volume.spacing())?;
            Ok(LoadedDataset {
                spec: spec.clone(),
                file,
                volume: up,
                upsampled_from: Some(from),
            })
        }
        _ => Ok(LoadedDataset {
            spec: spec.clone(),
            file,
            volume,
            upsampled_from: None,
        }),
    }
}

/// Dimensions from an Open SciVis file name `<name>_<X>x<Y>x<Z>_uint8.raw`.
pub fn parse_dims(file_name: &str) -> Option<[usize; 3]> {
    let stem = file_name.strip_suffix(".raw")?;
    let mut parts = stem.rsplit('_');
    if parts.next()? != "uint8" {
        return None;
    }
    let dims: Vec<usize> = parts
        .next()?
        .split('x')
        .map(|d| d.parse().ok())
        .collect::<Option<Vec<_>>>()?;
    match dims[..] {
        [x, y, z] if x > 0 && y > 0 && z > 0 => Some([x, y, z]),
        _ => None,
    }
}

/// Reads a headerless 8-bit raw file named `<name>_<X>x<Y>x<Z>_uint8.raw` (x fastest).
pub fn read_raw_u8(path: &Path) -> Result<Volume> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let dims = parse_dims(name).ok_or_else(|| {
        anyhow::anyhow!(
            "{}: the name must look like <name>_<X>x<Y>x<Z>_uint8.raw",
            path.display()
        )
    })?;
    let want = dims
        .iter()
        .try_fold(1u64, |a, &d| a.checked_mul(d as u64))
        .filter(|&n| n <= 1 << 34)
        .ok_or_else(|| anyhow::anyhow!("{}: dimensions {dims:?} are too large", path.display()))?;
    let len = std::fs::metadata(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .len();
    if len != want {
        bail!(
            "{}: {len} bytes, but {}x{}x{} uint8 needs {want}",
            path.display(),
            dims[0],
            dims[1],
            dims[2]
        );
    }
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(Volume::new(dims, VoxelData::U8(bytes.into()))?)
}

/// Largest volume `upsample_trilinear` makes (2^31 voxels, 2 GiB of u8).
pub const MAX_UPSAMPLED_VOXELS: usize = 1 << 31;

/// Resamples an 8-bit volume onto a grid of `to` voxels with trilinear interpolation,
/// corners aligned: output voxel `i` samples input coordinate `i·(n−1)/(m−1)`, so the
/// first and last voxels of every axis keep their values, and every output voxel that
/// falls on an input grid point equals that input voxel exactly. Values are rounded to
/// the nearest integer. Spacing is scaled so the object keeps its physical size.
pub fn upsample_trilinear(volume: &Volume, to: [usize; 3]) -> Result<Volume> {
    let VoxelData::U8(src) = volume.data() else {
        bail!(
            "upsampling is implemented for uint8 volumes, this one is {}",
            volume.voxel_type().name()
        );
    };
    if to.contains(&0) {
        bail!("upsampling to {to:?}: a dimension is zero");
    }
    let count = to
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .filter(|&c| c <= MAX_UPSAMPLED_VOXELS)
        .ok_or_else(|| {
            anyhow::anyhow!("upsampling to {to:?} exceeds {MAX_UPSAMPLED_VOXELS} voxels")
        })?;
    let from = volume.dims();
    // Input coordinate of each output index, per axis, as (lower index, weight).
    let axis = |a: usize| -> Vec<(usize, usize, f32)> {
        let (n, m) = (from[a], to[a]);
        (0..m)
            .map(|i| {
                if n == 1 || m == 1 {
                    return (0, 0, 0.0);
                }
                // Exact rational position i·(n−1)/(m−1): integer part and remainder.
                let num = i * (n - 1);
                let (q, r) = (num / (m - 1), num % (m - 1));
                let q1 = (q + 1).min(n - 1);
                (q, q1, r as f32 / (m - 1) as f32)
            })
            .collect()
    };
    let (ax, ay, az) = (axis(0), axis(1), axis(2));
    let (nx, ny) = (from[0], from[1]);
    let mut out = vec![0u8; count];
    let slice = to[0] * to[1];
    out.par_chunks_mut(slice)
        .enumerate()
        .for_each(|(z, plane)| {
            let (z0, z1, wz) = az[z];
            for (y, row) in plane.chunks_mut(to[0]).enumerate() {
                let (y0, y1, wy) = ay[y];
                let at = |x: usize, y: usize, z: usize| src[x + nx * (y + ny * z)] as f32;
                for (x, o) in row.iter_mut().enumerate() {
                    let (x0, x1, wx) = ax[x];
                    let l = |a: f32, b: f32, w: f32| a + (b - a) * w;
                    let c00 = l(at(x0, y0, z0), at(x1, y0, z0), wx);
                    let c10 = l(at(x0, y1, z0), at(x1, y1, z0), wx);
                    let c01 = l(at(x0, y0, z1), at(x1, y0, z1), wx);
                    let c11 = l(at(x0, y1, z1), at(x1, y1, z1), wx);
                    let v = l(l(c00, c10, wy), l(c01, c11, wy), wz);
                    *o = v.round().clamp(0.0, 255.0) as u8;
                }
            }
        });
    let sp = volume.spacing();
    let spacing = [0, 1, 2].map(|a| {
        if to[a] > 1 && from[a] > 1 {
            sp[a] * (from[a] - 1) as f64 / (to[a] - 1) as f64
        } else {
            sp[a]
        }
    });
    Ok(Volume::new(to, VoxelData::U8(out.into()))?
        .with_spacing(spacing)?
        .with_origin(volume.origin())?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(dims: [usize; 3]) -> Volume {
        let n = dims[0] * dims[1] * dims[2];
        let data = (0..n).map(|i| ((i * 37) % 251) as u8).collect();
        Volume::new(dims, VoxelData::U8(data)).unwrap()
    }

    #[test]
    fn upsampling_is_exact_at_grid_points() {
        // 5 → 13: output i lies on input grid point i/3 when 3 divides i.
        let v = ramp([5, 4, 3]);
        let up = upsample_trilinear(&v, [13, 10, 5]).unwrap();
        for (k, kk) in [(0usize, 0usize), (2, 1), (4, 2)] {
            for (j, jj) in [(0usize, 0usize), (3, 1), (6, 2), (9, 3)] {
                for (i, ii) in [(0usize, 0usize), (3, 1), (6, 2), (9, 3), (12, 4)] {
                    assert_eq!(up.value(i, j, k), v.value(ii, jj, kk), "({i},{j},{k})");
                }
            }
        }
        assert_eq!(up.dims(), [13, 10, 5]);
    }

    #[test]
    fn upsampling_interpolates_linear_fields_between_points() {
        // v = 10·x on 4 voxels; upsampled to 7, x = i/2: values 0,5,10,…,30.
        let data: Vec<u8> = (0..4 * 2 * 2).map(|i| (10 * (i % 4)) as u8).collect();
        let v = Volume::new([4, 2, 2], VoxelData::U8(data.into())).unwrap();
        let up = upsample_trilinear(&v, [7, 2, 2]).unwrap();
        for i in 0..7 {
            assert_eq!(up.value(i, 1, 1), 5.0 * i as f64);
        }
        // Physical size kept: 3 spacings of 1 become 6 of 0.5.
        assert_eq!(up.spacing(), [0.5, 1.0, 1.0]);
    }

    #[test]
    fn upsampling_refuses_other_types_and_absurd_sizes() {
        let f = Volume::new([2, 2, 2], VoxelData::F32(vec![0.0; 8].into())).unwrap();
        assert!(upsample_trilinear(&f, [4, 4, 4]).is_err());
        let v = ramp([2, 2, 2]);
        assert!(upsample_trilinear(&v, [0, 4, 4]).is_err());
        assert!(upsample_trilinear(&v, [1 << 12, 1 << 12, 1 << 12]).is_err());
    }

    #[test]
    fn finds_files_by_prefix() {
        let dir = tempfile::tempdir().unwrap();
        for n in [
            "foot-lossy_4x4x4_uint8.raw",
            "footnote_4x4x4_uint8.raw",
            "fuel_2x2x2_uint8.raw",
        ] {
            std::fs::write(dir.path().join(n), [0u8; 8]).unwrap();
        }
        let f = find_file(dir.path(), "foot").unwrap();
        assert!(f.ends_with("foot-lossy_4x4x4_uint8.raw"));
        let fuel = find_file(dir.path(), "fuel").unwrap();
        let v = read_raw_u8(&fuel).unwrap();
        assert_eq!(v.dims(), [2, 2, 2]);
        // A size that does not match the name is refused with the file named.
        let bad = dir.path().join("bad_2x2x3_uint8.raw");
        std::fs::write(&bad, [0u8; 8]).unwrap();
        let e = read_raw_u8(&bad).unwrap_err().to_string();
        assert!(e.contains("bad_2x2x3_uint8.raw") && e.contains("12"), "{e}");
        assert_eq!(parse_dims("a_1x2x3_uint8.raw"), Some([1, 2, 3]));
        assert_eq!(parse_dims("a_1x2_uint8.raw"), None);
        assert_eq!(parse_dims("a_1x2x3_uint16.raw"), None);
        let e = find_file(dir.path(), "engine").unwrap_err().to_string();
        assert!(e.contains("engine"), "{e}");
    }
}
