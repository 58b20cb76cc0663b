//! DICOM series written by the test with dicom-object: order by position (file names
//! shuffled), rescale, spacing from positions, gaps, mixed series, mixed sizes, no images;
//! the same series zipped, and zips that lie or hold what is not DICOM.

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

/// Writes a zip of `members` (name, bytes), deflated unless `stored`.
fn zip_of(path: &Path, members: &[(&str, Vec<u8>)], stored: bool) {
    use std::io::Write;
    let method = if stored {
        zip::CompressionMethod::Stored
    } else {
        zip::CompressionMethod::Deflated
    };
    let opts = zip::write::SimpleFileOptions::default().compression_method(method);
    let mut w = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    for (name, bytes) in members {
        if name.ends_with('/') {
            w.add_directory(*name, opts).unwrap();
        } else {
            w.start_file(*name, opts).unwrap();
            w.write_all(bytes).unwrap();
        }
    }
    w.finish().unwrap();
}

/// Three slices of one series in a folder, named against their order: (folder, members).
fn three_slices(d: &Path) -> Vec<(String, Vec<u8>)> {
    let dir = d.join("slices");
    std::fs::create_dir_all(&dir).unwrap();
    let mut members = Vec::new();
    for (i, z) in [3.0, 1.5, 0.0].iter().enumerate() {
        let f = dir.join(format!("a{i}.dcm"));
        slice(&f, "1.2.9", *z, (*z * 100.0) as i16, 3);
        members.push((format!("series/a{i}.dcm"), std::fs::read(&f).unwrap()));
    }
    members
}

#[test]
fn zipped_series_equals_the_folder() {
    let d = tempfile::tempdir().unwrap();
    let members = three_slices(d.path());
    let folder = load(
        d.path().join("slices").to_str().unwrap(),
        &LoadOptions::default(),
    )
    .unwrap();
    for stored in [false, true] {
        let z = d.path().join(format!("series-{stored}.zip"));
        let mut list: Vec<(&str, Vec<u8>)> = vec![("series/", vec![])];
        list.extend(members.iter().map(|(n, b)| (n.as_str(), b.clone())));
        list.push(("__MACOSX/series/._a0.dcm", b"resource fork".to_vec()));
        zip_of(&z, &list, stored);
        let l = load(z.to_str().unwrap(), &LoadOptions::default()).unwrap();
        assert_eq!(l.volume.dims(), [3, 2, 3]);
        assert_eq!(l.volume.data(), folder.volume.data());
        assert_eq!(l.volume.spacing(), folder.volume.spacing());
        assert_eq!(l.volume.origin(), folder.volume.origin());
        assert_eq!(l.volume.direction(), folder.volume.direction());
        assert!(l.format.contains("zip"), "{}", l.format);
        assert!(
            l.notes.iter().any(|n| n.contains("zip archive"))
                && l.notes.iter().any(|n| n.contains("debris")),
            "{:?}",
            l.notes
        );
    }
    // The name does not matter: the PK signature is recognised.
    let z = d.path().join("series-false.zip");
    let renamed = d.path().join("series.bin");
    std::fs::copy(&z, &renamed).unwrap();
    assert_eq!(
        load(renamed.to_str().unwrap(), &LoadOptions::default())
            .unwrap()
            .volume
            .dims(),
        [3, 2, 3]
    );
}

#[test]
fn zips_that_are_not_a_readable_dicom_series_are_refused_with_the_member_named() {
    let d = tempfile::tempdir().unwrap();
    let members = three_slices(d.path());
    let good = |i: usize| (members[i].0.as_str(), members[i].1.clone());

    let z = d.path().join("readme.zip");
    zip_of(&z, &[good(0), ("README.txt", b"hello".to_vec())], false);
    let e = err(&z);
    assert!(
        e.contains("readme.zip/README.txt") && e.contains("not a DICOM file"),
        "{e}"
    );

    let z = d.path().join("empty.zip");
    zip_of(&z, &[("only/", vec![])], false);
    let e = err(&z);
    assert!(
        e.contains("empty.zip") && e.contains("no DICOM images"),
        "{e}"
    );

    // A DICOM member cut short: the DICOM reader's error, naming the member.
    let z = d.path().join("cut.zip");
    let mut cut = members[1].1.clone();
    cut.truncate(cut.len() - 5);
    zip_of(&z, &[good(0), ("series/cut.dcm", cut)], false);
    let e = err(&z);
    assert!(e.contains("cut.zip/series/cut.dcm"), "{e}");

    // Two series in one zip: the folder's error and --series choice.
    let other = d.path().join("other.dcm");
    slice(&other, "1.2.77", 0.0, 0, 3);
    let z = d.path().join("two.zip");
    zip_of(
        &z,
        &[good(0), good(1), ("b.dcm", std::fs::read(&other).unwrap())],
        false,
    );
    assert!(err(&z).contains("2 DICOM series"));
    let opts = LoadOptions {
        series: Some("1.2.77".into()),
        ..LoadOptions::default()
    };
    assert_eq!(
        load(z.to_str().unwrap(), &opts).unwrap().volume.dims(),
        [3, 2, 1]
    );

    // Truncated archive: no central directory.
    let full = d.path().join("full.zip");
    zip_of(&full, &[good(0), good(1), good(2)], false);
    let bytes = std::fs::read(&full).unwrap();
    let z = d.path().join("truncated.zip");
    std::fs::write(&z, &bytes[..bytes.len() / 2]).unwrap();
    let e = err(&z);
    assert!(
        e.contains("truncated.zip") && e.contains("not a readable zip"),
        "{e}"
    );
}

/// Offsets of the central directory records ("PK\x01\x02") of a small zip.
fn central_records(b: &[u8]) -> Vec<usize> {
    (0..b.len().saturating_sub(4))
        .filter(|&i| &b[i..i + 4] == b"PK\x01\x02")
        .collect()
}

#[test]
fn zips_with_lying_headers_are_refused_before_inflating() {
    let d = tempfile::tempdir().unwrap();
    let members = three_slices(d.path());
    let full = d.path().join("full.zip");
    zip_of(
        &full,
        &[(members[0].0.as_str(), members[0].1.clone())],
        false,
    );
    let bytes = std::fs::read(&full).unwrap();
    let cd = central_records(&bytes);
    assert_eq!(cd.len(), 1);
    let patch = |name: &str, f: &dyn Fn(&mut Vec<u8>)| {
        let mut b = bytes.clone();
        f(&mut b);
        let p = d.path().join(name);
        std::fs::write(&p, b).unwrap();
        err(&p)
    };
    // Uncompressed size (central record offset 24) far beyond what deflate can expand to.
    let e = patch("bomb.zip", &|b| {
        b[cd[0] + 24..cd[0] + 28].copy_from_slice(&0x7fff_0000u32.to_le_bytes())
    });
    assert!(
        e.contains("bomb.zip/series/a0.dcm") && e.contains("cannot hold"),
        "{e}"
    );
    // Declares fewer bytes than the member inflates to.
    let e = patch("small.zip", &|b| {
        b[cd[0] + 24..cd[0] + 28].copy_from_slice(&100u32.to_le_bytes())
    });
    assert!(
        e.contains("small.zip/series/a0.dcm") && e.contains("declare"),
        "{e}"
    );
    // The encryption flag (bit 0 of the flags at offset 8) in both headers.
    let e = patch("locked.zip", &|b| {
        b[cd[0] + 8] |= 1;
        b[6] |= 1;
    });
    assert!(
        e.contains("locked.zip/series/a0.dcm") && e.contains("encrypted"),
        "{e}"
    );
    // A flipped byte in the deflated data: the CRC (or the inflater) catches it.
    let e = patch("flipped.zip", &|b| {
        let at = 30 + "series/a0.dcm".len() + 40;
        b[at] ^= 0x55;
    });
    assert!(e.contains("flipped.zip/series/a0.dcm"), "{e}");
}
