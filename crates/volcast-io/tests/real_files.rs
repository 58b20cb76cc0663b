//! Every reader on the real files in /work/shared/data (skipped when absent): dims,
//! spacing, orientation and byte equality with the raw copies.

use std::path::{Path, PathBuf};

use volcast::VoxelData;
use volcast_io::{load, LoadOptions, Loaded};

fn data_dir() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    d.is_dir().then_some(d)
}

/// The path of `rel` under the shared data, or `None` (with a message) when absent.
fn real(rel: &str) -> Option<PathBuf> {
    let p = data_dir()?.join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent", p.display());
        None
    }
}

fn open(rel: &str) -> Option<Loaded> {
    let p = real(rel)?;
    Some(load(p.to_str().unwrap(), &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}")))
}

fn u8s(l: &Loaded) -> &[u8] {
    match l.volume.data() {
        VoxelData::U8(v) => v,
        other => panic!("expected uint8, got {:?}", other.voxel_type()),
    }
}

fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn nrrd_attached_equals_raw() {
    let (Some(n), Some(r)) = (
        open("formats/tooth.nrrd"),
        open("science/tooth_103x94x161_uint8.raw"),
    ) else {
        return;
    };
    assert_eq!(n.volume.dims(), [103, 94, 161]);
    assert_eq!(u8s(&n), u8s(&r));
    assert!(n.format.contains("NRRD"), "{}", n.format);
    assert!(
        n.orientation.contains("space directions"),
        "{}",
        n.orientation
    );
}

#[test]
fn nrrd_detached_equals_raw() {
    let (Some(n), Some(r)) = (
        open("formats/nucleon.nhdr"),
        open("science/nucleon_41x41x41_uint8.raw"),
    ) else {
        return;
    };
    assert_eq!(n.volume.dims(), [41, 41, 41]);
    assert_eq!(u8s(&n), u8s(&r));
}

#[test]
fn vti_zlib_appended_equals_raw() {
    let (Some(v), Some(r)) = (
        open("formats/aneurism_vtkjs.vti"),
        open("paper/aneurism_256x256x256_uint8.raw"),
    ) else {
        return;
    };
    assert_eq!(v.volume.dims(), [256, 256, 256]);
    assert_eq!(u8s(&v), u8s(&r));
    assert!(v.format.contains("zlib"), "{}", v.format);
}

#[test]
fn gzipped_raw_equals_raw() {
    let (Some(g), Some(r)) = (
        open("formats/engine_256x256x128_uint8.raw.gz"),
        open("paper/engine_256x256x128_uint8.raw"),
    ) else {
        return;
    };
    assert_eq!(g.volume.dims(), [256, 256, 128]);
    assert_eq!(u8s(&g), u8s(&r));
}

#[test]
fn nifti_ct_avm() {
    let Some(n) = open("ct/CT_AVM.nii.gz") else {
        return;
    };
    assert_eq!(n.volume.dims(), [256, 242, 154]);
    assert!(
        close(n.volume.spacing(), [0.72, 0.72, 1.0], 0.01),
        "{:?}",
        n.volume.spacing()
    );
    assert!(n.format.starts_with("NIfTI-1"), "{}", n.format);
    println!(
        "{} {} {:?} {:?}",
        n.orientation,
        n.stored_type,
        n.notes,
        n.volume.direction()
    );
}

#[test]
fn nifti_mni152() {
    let Some(n) = open("mri/mni152_t1_2009a.nii.gz") else {
        return;
    };
    assert_eq!(n.volume.dims(), [197, 233, 189]);
    assert!(
        close(n.volume.spacing(), [1.0, 1.0, 1.0], 1e-6),
        "{:?}",
        n.volume.spacing()
    );
    // MNI space is RAS with x, y, z along i, j, k: in LPS the first two axes flip.
    let d = n.volume.direction();
    assert!(
        d.cols[0].x < -0.99 && d.cols[1].y < -0.99 && d.cols[2].z > 0.99,
        "{d:?} ({})",
        n.orientation
    );
}

#[test]
fn metaimage_lidc_right_way_up() {
    let Some(m) = open("ct/LIDC2.mha") else {
        return;
    };
    assert_eq!(m.volume.dims(), [256, 256, 133]);
    assert!(
        close(m.volume.spacing(), [1.40625, 1.40625, 2.5], 1e-3),
        "{:?}",
        m.volume.spacing()
    );
    let d = m.volume.direction();
    // TransformMatrix flips y and z: index j runs anterior (-y), index k runs inferior (-z),
    // so the first slice is the top of the chest and LPS +z (up on screen) is superior.
    assert!(
        d.cols[0].x > 0.99 && d.cols[1].y < -0.99 && d.cols[2].z < -0.99,
        "{d:?}"
    );
    let top = m
        .volume
        .model_to_world(volcast::math::Vec3::new(0.0, 0.0, 0.0));
    let bottom = m
        .volume
        .model_to_world(volcast::math::Vec3::new(0.0, 0.0, 132.0 * 2.5));
    assert!(top.z > bottom.z);
}

#[test]
fn raw_ct_types() {
    if let Some(c) = open("ct/cranium_256x256x108_int16.raw") {
        assert!(matches!(c.volume.data(), VoxelData::I16(_)));
        let (lo, hi) = c.volume.value_range();
        assert!(lo <= -1000.0 && hi > 2900.0, "{lo} {hi}");
    }
}

#[test]
fn dicom_series_sorted_by_position_not_name() {
    let Some(dir) = real("formats/dicom-mr-t1-series") else {
        return;
    };
    let l = volcast_io::load(dir.to_str().unwrap(), &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(l.volume.dims(), [512, 512, 120]);
    let s = l.volume.spacing();
    assert!(
        (s[0] - 0.41).abs() < 0.01 && (s[1] - 0.41).abs() < 0.01,
        "{s:?}"
    );
    assert!((s[2] - 1.5).abs() < 0.01, "{s:?}");
    assert!(
        matches!(l.volume.data(), VoxelData::U16(_) | VoxelData::I16(_)),
        "{:?}",
        l.notes
    );
    // Renamed copies (links) in reversed name order give the same volume.
    let tmp = tempfile::tempdir().unwrap();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for (i, f) in files.iter().enumerate() {
        let link = tmp.path().join(format!("img{:03}.dcm", files.len() - i));
        std::os::unix::fs::symlink(f, link).unwrap();
    }
    let r = volcast_io::load(tmp.path().to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert_eq!(r.volume.data(), l.volume.data());
    assert_eq!(r.volume.origin(), l.volume.origin());
    // The volume's slices run along the normal: world positions increase along k's axis.
    let d = l.volume.direction();
    println!(
        "{} | {:?} | {:?} | {:?}",
        l.orientation,
        l.notes,
        d,
        l.volume.origin()
    );
}

#[test]
fn dicom_single_slice() {
    let Some(f) = real("formats/dicom-small/DICOM_KNEE.dcm") else {
        return;
    };
    let l = volcast_io::load(f.to_str().unwrap(), &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(l.volume.dims()[2], 1);
    println!("{:?} {} {:?}", l.volume.dims(), l.format, l.notes);
}

#[test]
fn zipped_dicom_stack_equals_its_members_unpacked() {
    let Some(z) = real("formats/dicom-small/DICOM_Stack__data.zip") else {
        return;
    };
    let l = load(z.to_str().unwrap(), &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let [x, y, n] = l.volume.dims();
    assert_eq!(n, 3, "three slices");
    assert!(x > 1 && y > 1);
    assert!(
        l.format.contains("DICOM") && l.format.contains("zip"),
        "{}",
        l.format
    );
    assert!(l.volume.spacing().iter().all(|s| *s > 0.0 && *s < 20.0));
    println!(
        "{} | {:?} | spacing {:?} | {:?}",
        l.format,
        l.volume.dims(),
        l.volume.spacing(),
        l.notes
    );
    // Unpack the members with the zip crate and read the folder: the same volume.
    let tmp = tempfile::tempdir().unwrap();
    let mut archive = zip::ZipArchive::new(std::fs::File::open(&z).unwrap()).unwrap();
    let mut members = 0;
    for i in 0..archive.len() {
        let mut f = archive.by_index(i).unwrap();
        if f.is_dir() {
            continue;
        }
        let name = f.name().unwrap().replace('/', "_");
        let mut out = std::fs::File::create(tmp.path().join(name)).unwrap();
        std::io::copy(&mut f, &mut out).unwrap();
        members += 1;
    }
    assert_eq!(members, 3);
    let d = load(tmp.path().to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert_eq!(l.volume.dims(), d.volume.dims());
    assert_eq!(l.volume.spacing(), d.volume.spacing());
    assert_eq!(l.volume.origin(), d.volume.origin());
    assert_eq!(l.volume.direction(), d.volume.direction());
    assert_eq!(l.volume.data(), d.volume.data());
    assert_eq!(l.stored_type, d.stored_type);
}
