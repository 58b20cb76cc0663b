//! DICOM series written by the test with dicom-object: order by position (file names
//! shuffled), rescale, spacing from positions, gaps, mixed series, mixed sizes, no images.

use std::path::Path;

use dicom_core::value::PrimitiveValue;
use dicom_core::{DataElement, VR};
use dicom_dictionary_std::tags;
use dicom_object::meta::FileMetaTableBuilder;
use dicom_object::InMemDicomObject;
use volcast::VoxelData;
use volcast_io::{load, LoadOptions};

/// Writes one 3×2 int16 slice at height `z` of series `series`, pixel values `base + i`,
/// rescale intercept -1000.
fn slice(path: &Path, series: &str, z: f64, base: i16, cols: u16) {
    let mut o = InMemDicomObject::new_empty();
    let put = |o: &mut InMemDicomObject, tag, vr, v: PrimitiveValue| {
        o.put(DataElement::new(tag, vr, v));
    };
    put(
        &mut o,
        tags::SOP_CLASS_UID,
        VR::UI,
        "1.2.840.10008.5.1.4.1.1.2".into(),
    );
    put(
        &mut o,
        tags::SOP_INSTANCE_UID,
        VR::UI,
        format!("1.2.3.{}", (z * 10.0) as i64 + 100).into(),
    );
    put(&mut o, tags::SERIES_INSTANCE_UID, VR::UI, series.into());
    put(&mut o, tags::MODALITY, VR::CS, "CT".into());
    put(
        &mut o,
        tags::IMAGE_POSITION_PATIENT,
        VR::DS,
        format!("-10\\-20\\{z}").into(),
    );
    put(
        &mut o,
        tags::IMAGE_ORIENTATION_PATIENT,
        VR::DS,
        "1\\0\\0\\0\\1\\0".into(),
    );
    put(&mut o, tags::PIXEL_SPACING, VR::DS, "0.5\\0.25".into());
    put(
        &mut o,
        tags::SAMPLES_PER_PIXEL,
        VR::US,
        PrimitiveValue::from(1u16),
    );
    put(
        &mut o,
        tags::PHOTOMETRIC_INTERPRETATION,
        VR::CS,
        "MONOCHROME2".into(),
    );
    put(&mut o, tags::ROWS, VR::US, PrimitiveValue::from(2u16));
    put(&mut o, tags::COLUMNS, VR::US, PrimitiveValue::from(cols));
    put(
        &mut o,
        tags::BITS_ALLOCATED,
        VR::US,
        PrimitiveValue::from(16u16),
    );
    put(
        &mut o,
        tags::BITS_STORED,
        VR::US,
        PrimitiveValue::from(16u16),
    );
    put(&mut o, tags::HIGH_BIT, VR::US, PrimitiveValue::from(15u16));
    put(
        &mut o,
        tags::PIXEL_REPRESENTATION,
        VR::US,
        PrimitiveValue::from(1u16),
    );
    put(&mut o, tags::RESCALE_INTERCEPT, VR::DS, "-1000".into());
    put(&mut o, tags::RESCALE_SLOPE, VR::DS, "1".into());
    let px: Vec<i16> = (0..2 * cols as i16).map(|i| base + i).collect();
    put(
        &mut o,
        tags::PIXEL_DATA,
        VR::OW,
        PrimitiveValue::U16(px.iter().map(|&v| v as u16).collect()),
    );
    let f = o
        .with_meta(
            FileMetaTableBuilder::new()
                .media_storage_sop_class_uid("1.2.840.10008.5.1.4.1.1.2")
                .media_storage_sop_instance_uid(format!("1.2.3.{}", (z * 10.0) as i64 + 100))
                .transfer_syntax("1.2.840.10008.1.2.1"),
        )
        .unwrap();
    f.write_to_file(path).unwrap();
}

fn err(p: &Path) -> String {
    match load(p.to_str().unwrap(), &LoadOptions::default()) {
        Ok(l) => panic!("loaded {:?}", l.volume.dims()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn series_sorted_by_position_with_rescale() {
    let d = tempfile::tempdir().unwrap();
    // File names in the opposite order of the positions.
    for (i, z) in [3.0, 1.5, 0.0].iter().enumerate() {
        slice(
            &d.path().join(format!("a{i}.dcm")),
            "1.2.9",
            *z,
            (*z * 100.0) as i16,
            3,
        );
    }
    std::fs::write(d.path().join("notes.txt"), "not dicom").unwrap();
    let l = load(d.path().to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert_eq!(l.volume.dims(), [3, 2, 3]);
    // Slice k = 0 is z = 0 (base 0), k = 1 is z = 1.5 (base 150), k = 2 is z = 3 (base 300).
    let want: Vec<i16> = [0i16, 150, 300]
        .iter()
        .flat_map(|b| (0..6).map(move |i| b + i - 1000))
        .collect();
    assert_eq!(l.volume.data(), &VoxelData::I16(want.into()));
    assert_eq!(l.volume.spacing(), [0.25, 0.5, 1.5]);
    assert_eq!(l.volume.origin(), [-10.0, -20.0, 0.0]);
    assert!(
        l.notes.iter().any(|n| n.contains("skipped")),
        "{:?}",
        l.notes
    );
    // A gap (a missing slice) is reported.
    slice(&d.path().join("a3.dcm"), "1.2.9", 6.0, 600, 3);
    let l = load(d.path().to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert!(
        l.notes
            .iter()
            .any(|n| n.contains("uneven slice spacing") && n.contains("3.000 mm")),
        "{:?}",
        l.notes
    );
}

#[test]
fn mixed_series_sizes_and_empty_folders() {
    let d = tempfile::tempdir().unwrap();
    slice(&d.path().join("a.dcm"), "1.2.1", 0.0, 0, 3);
    slice(&d.path().join("b.dcm"), "1.2.1", 1.0, 0, 3);
    slice(&d.path().join("c.dcm"), "1.2.2", 0.0, 0, 3);
    let e = err(d.path());
    assert!(
        e.contains("2 DICOM series") && e.contains("1.2.1") && e.contains("--series"),
        "{e}"
    );
    let opts = LoadOptions {
        series: Some("1.2.1".into()),
        ..LoadOptions::default()
    };
    assert_eq!(
        load(d.path().to_str().unwrap(), &opts)
            .unwrap()
            .volume
            .dims(),
        [3, 2, 2]
    );
    let opts = LoadOptions {
        series: Some("2".into()),
        ..LoadOptions::default()
    };
    assert_eq!(
        load(d.path().to_str().unwrap(), &opts)
            .unwrap()
            .volume
            .dims(),
        [3, 2, 1]
    );

    let s = tempfile::tempdir().unwrap();
    slice(&s.path().join("a.dcm"), "1.2.1", 0.0, 0, 3);
    slice(&s.path().join("b.dcm"), "1.2.1", 1.0, 0, 4);
    let e = err(s.path());
    assert!(e.contains("differ in size") && e.contains("b.dcm"), "{e}");

    let t = tempfile::tempdir().unwrap();
    slice(&t.path().join("a.dcm"), "1.2.1", 0.0, 0, 3);
    slice(&t.path().join("b.dcm"), "1.2.1", 0.0, 5, 3);
    let e = err(t.path());
    assert!(e.contains("same position"), "{e}");

    let n = tempfile::tempdir().unwrap();
    std::fs::write(n.path().join("x.dcm"), [0u8; 200]).unwrap();
    std::fs::write(n.path().join("y.dcm"), [0u8; 10]).unwrap();
    let e = err(n.path());
    assert!(e.contains("no DICOM images"), "{e}");
}
