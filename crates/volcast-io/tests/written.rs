//! Each reader on small files the tests write themselves, with known voxel values:
//! encodings, byte orders, geometry, type conversions.

use std::io::Write;
use std::path::Path;

use volcast::VoxelData;
use volcast_io::{load, LoadOptions, Loaded};

fn ld(p: &Path) -> Loaded {
    load(p.to_str().unwrap(), &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}
fn ld_err(p: &Path) -> String {
    match load(p.to_str().unwrap(), &LoadOptions::default()) {
        Ok(l) => panic!("{} loaded as {:?}", p.display(), l.volume.dims()),
        Err(e) => e.to_string(),
    }
}
fn gz(b: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(b).unwrap();
    e.finish().unwrap()
}
fn zl(b: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(b).unwrap();
    e.finish().unwrap()
}
fn col(l: &Loaded, c: usize) -> [f64; 3] {
    let v = l.volume.direction().cols[c];
    [v.x, v.y, v.z]
}

/// 2×3×4 int16 values 0, -1, 2, -3, … (value at linear index n is n × (-1)^n).
fn ramp() -> Vec<i16> {
    (0..24)
        .map(|n: i16| if n % 2 == 0 { n } else { -n })
        .collect()
}

#[test]
fn nrrd_encodings_endianness_and_space() {
    let d = tempfile::tempdir().unwrap();
    let be: Vec<u8> = ramp().iter().flat_map(|v| v.to_be_bytes()).collect();
    let le: Vec<u8> = ramp().iter().flat_map(|v| v.to_le_bytes()).collect();
    let head = |enc: &str, endian: &str, extra: &str| {
        format!("NRRD0005\n# comment\ntype: short\ndimension: 3\nsizes: 2 3 4\nendian: {endian}\nencoding: {enc}\n{extra}")
    };
    let geo = "space: right-anterior-superior\nspace directions: (0.5,0,0) (0,2,0) (0,0,3)\nspace origin: (10,20,30)\n";
    let mut f = head("raw", "big", geo).into_bytes();
    f.push(b'\n');
    f.extend_from_slice(&be);
    std::fs::write(d.path().join("a.nrrd"), &f).unwrap();
    let l = ld(&d.path().join("a.nrrd"));
    assert_eq!(l.volume.data(), &VoxelData::I16(ramp().into()));
    assert_eq!(l.volume.spacing(), [0.5, 2.0, 3.0]);
    // RAS → LPS: x and y negate.
    assert_eq!(l.volume.origin(), [-10.0, -20.0, 30.0]);
    assert_eq!(col(&l, 0), [-1.0, 0.0, 0.0]);
    assert_eq!(col(&l, 1), [0.0, -1.0, 0.0]);
    assert_eq!(col(&l, 2), [0.0, 0.0, 1.0]);

    let mut f = head("gzip", "little", "spacings: 1 1 2.5\n").into_bytes();
    f.push(b'\n');
    f.extend_from_slice(&gz(&le));
    std::fs::write(d.path().join("b.nrrd"), &f).unwrap();
    let l = ld(&d.path().join("b.nrrd"));
    assert_eq!(l.volume.data(), &VoxelData::I16(ramp().into()));
    assert_eq!(l.volume.spacing(), [1.0, 1.0, 2.5]);

    let text: Vec<String> = ramp().iter().map(|v| v.to_string()).collect();
    let mut f = head("ascii", "little", "").into_bytes();
    f.push(b'\n');
    f.extend_from_slice(text.join(" ").as_bytes());
    std::fs::write(d.path().join("c.nrrd"), &f).unwrap();
    assert_eq!(
        ld(&d.path().join("c.nrrd")).volume.data(),
        &VoxelData::I16(ramp().into())
    );

    // Detached header, data file relative to the header's folder.
    std::fs::create_dir(d.path().join("sub")).unwrap();
    std::fs::write(d.path().join("sub/v.raw.gz"), gz(&le)).unwrap();
    let h = head("gzip", "little", "data file: v.raw.gz\n");
    std::fs::write(d.path().join("sub/v.nhdr"), h).unwrap();
    assert_eq!(
        ld(&d.path().join("sub/v.nhdr")).volume.data(),
        &VoxelData::I16(ramp().into())
    );

    // One byte short, and a header that claims a type it does not know.
    let mut f = head("raw", "little", "").into_bytes();
    f.push(b'\n');
    f.extend_from_slice(&le[..47]);
    std::fs::write(d.path().join("short.nrrd"), &f).unwrap();
    let e = ld_err(&d.path().join("short.nrrd"));
    assert!(
        e.contains("short.nrrd") && e.contains("truncated") && e.contains("48"),
        "{e}"
    );
    std::fs::write(
        d.path().join("t.nrrd"),
        "NRRD0004\ntype: block\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n\n\0",
    )
    .unwrap();
    assert!(ld_err(&d.path().join("t.nrrd")).contains("type 'block'"));
}

fn nifti1(
    dims: [i16; 3],
    datatype: i16,
    bitpix: i16,
    slope: f32,
    inter: f32,
    data: &[u8],
) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    for (i, d) in [3i16, dims[0], dims[1], dims[2], 1, 1, 1, 1]
        .iter()
        .enumerate()
    {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&datatype.to_le_bytes());
    h[72..74].copy_from_slice(&bitpix.to_le_bytes());
    for (i, p) in [1f32, 0.5, 0.75, 2.0].iter().enumerate() {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&p.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[112..116].copy_from_slice(&slope.to_le_bytes());
    h[116..120].copy_from_slice(&inter.to_le_bytes());
    // sform: x = -0.5 i + 100 (RAS), y = 0.75 j, z = 2 k + 5.
    h[254..256].copy_from_slice(&1i16.to_le_bytes());
    let srow = [
        [-0.5f32, 0.0, 0.0, 100.0],
        [0.0, 0.75, 0.0, 0.0],
        [0.0, 0.0, 2.0, 5.0],
    ];
    for (r, row) in srow.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            let o = 280 + 16 * r + 4 * c;
            h[o..o + 4].copy_from_slice(&v.to_le_bytes());
        }
    }
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend_from_slice(data);
    h
}

#[test]
fn nifti1_sform_and_integral_rescale() {
    let d = tempfile::tempdir().unwrap();
    // uint16 stored values 0..24 with slope 1, intercept -1024: a CT in HU → int16.
    let raw: Vec<u8> = (0u16..24)
        .map(|v| v * 100)
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let f = nifti1([2, 3, 4], 512, 16, 1.0, -1024.0, &raw);
    std::fs::write(d.path().join("ct.nii"), &f).unwrap();
    std::fs::write(d.path().join("ct.nii.gz"), gz(&f)).unwrap();
    for name in ["ct.nii", "ct.nii.gz"] {
        let l = ld(&d.path().join(name));
        let want: Vec<i16> = (0i16..24).map(|v| v * 100 - 1024).collect();
        assert_eq!(l.volume.data(), &VoxelData::I16(want.into()), "{name}");
        assert!(l.notes.iter().any(|n| n.contains("int16")), "{:?}", l.notes);
        assert_eq!(l.volume.spacing(), [0.5, 0.75, 2.0]);
        // RAS (-0.5, 0, 0) per i is LPS (+0.5, 0, 0); y axis flips to -y; origin (-100, -0, 5).
        assert_eq!(col(&l, 0), [1.0, 0.0, 0.0]);
        assert_eq!(col(&l, 1), [0.0, -1.0, 0.0]);
        assert_eq!(l.volume.origin(), [-100.0, 0.0, 5.0]);
    }
    // A fractional slope gives float32.
    let f = nifti1([2, 3, 4], 2, 8, 0.5, 0.0, &[3u8; 24]);
    std::fs::write(d.path().join("f.nii"), &f).unwrap();
    assert_eq!(
        ld(&d.path().join("f.nii")).volume.data(),
        &VoxelData::F32(vec![1.5; 24].into())
    );
}

#[test]
fn nifti2_qform_big_endian_float64() {
    let mut h = vec![0u8; 544];
    h[0..4].copy_from_slice(&540i32.to_be_bytes());
    h[4..12].copy_from_slice(b"n+2\0\r\n\x1a\n");
    h[12..14].copy_from_slice(&64i16.to_be_bytes());
    h[14..16].copy_from_slice(&64i16.to_be_bytes());
    for (i, d) in [3i64, 2, 3, 4, 1, 1, 1, 1].iter().enumerate() {
        h[16 + 8 * i..24 + 8 * i].copy_from_slice(&d.to_be_bytes());
    }
    for (i, p) in [-1f64, 1.0, 1.0, 1.5].iter().enumerate() {
        h[104 + 8 * i..112 + 8 * i].copy_from_slice(&p.to_be_bytes());
    }
    h[168..176].copy_from_slice(&544i64.to_be_bytes());
    h[344..348].copy_from_slice(&1i32.to_be_bytes()); // qform_code
                                                      // Identity quaternion, qfac -1: the k axis points to -z (RAS) = -z (LPS).
    let vals: Vec<f64> = (0..24).map(|v| v as f64 * 0.25).collect();
    for v in &vals {
        h.extend_from_slice(&v.to_be_bytes());
    }
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("q.nii"), &h).unwrap();
    let l = ld(&d.path().join("q.nii"));
    assert_eq!(l.format, "NIfTI-2");
    assert_eq!(
        l.volume.data(),
        &VoxelData::F32(vals.iter().map(|&v| v as f32).collect())
    );
    assert_eq!(l.volume.spacing(), [1.0, 1.0, 1.5]);
    assert_eq!(col(&l, 0), [-1.0, 0.0, 0.0]);
    assert_eq!(col(&l, 2), [0.0, 0.0, -1.0]);
    assert!(l.orientation.contains("qform"));
}

#[test]
fn metaimage_local_external_compressed() {
    let d = tempfile::tempdir().unwrap();
    let le: Vec<u8> = ramp().iter().flat_map(|v| v.to_le_bytes()).collect();
    let head = "ObjectType = Image\nNDims = 3\nDimSize = 2 3 4\nElementType = MET_SHORT\nElementSpacing = 0.5 1 2\nOffset = 1 2 3\nTransformMatrix = 1 0 0 0 -1 0 0 0 -1\n";
    let mut f = format!("{head}CompressedData = True\nElementDataFile = LOCAL\n").into_bytes();
    f.extend_from_slice(&zl(&le));
    std::fs::write(d.path().join("a.mha"), &f).unwrap();
    let l = ld(&d.path().join("a.mha"));
    assert_eq!(l.volume.data(), &VoxelData::I16(ramp().into()));
    assert_eq!(l.volume.spacing(), [0.5, 1.0, 2.0]);
    assert_eq!(l.volume.origin(), [1.0, 2.0, 3.0]);
    assert_eq!(col(&l, 1), [0.0, -1.0, 0.0]);
    assert_eq!(col(&l, 2), [0.0, 0.0, -1.0]);
    std::fs::write(d.path().join("b.raw"), &le).unwrap();
    std::fs::write(
        d.path().join("b.mhd"),
        format!("{head}ElementDataFile = b.raw\n"),
    )
    .unwrap();
    assert_eq!(
        ld(&d.path().join("b.mhd")).volume.data(),
        &VoxelData::I16(ramp().into())
    );
    std::fs::write(
        d.path().join("c.mhd"),
        format!("{head}ElementDataFile = missing.raw\n"),
    )
    .unwrap();
    let e = ld_err(&d.path().join("c.mhd"));
    assert!(e.contains("c.mhd") && e.contains("missing.raw"), "{e}");
}

fn vti(header: &str, compressor: &str, array: &str, tail: &[u8]) -> Vec<u8> {
    let mut v = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"{header}\"{compressor}>\n<ImageData WholeExtent=\"0 1 0 2 0 3\" Origin=\"5 6 7\" Spacing=\"0.5 1 2\">\n<Piece Extent=\"0 1 0 2 0 3\"><PointData Scalars=\"v\">{array}</PointData></Piece></ImageData>\n"
    )
    .into_bytes();
    v.extend_from_slice(tail);
    v
}

#[test]
fn vti_base64_zlib_appended_ascii() {
    use base64::Engine;
    let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
    let d = tempfile::tempdir().unwrap();
    let le: Vec<u8> = ramp().iter().flat_map(|v| v.to_le_bytes()).collect();
    let want = VoxelData::I16(ramp().into());
    // Inline base64, uncompressed: UInt32 byte count + data in one base64 run.
    let mut blk = (le.len() as u32).to_le_bytes().to_vec();
    blk.extend_from_slice(&le);
    let arr = format!(
        "<DataArray type=\"Int16\" Name=\"v\" format=\"binary\">{}</DataArray>",
        b64(&blk)
    );
    std::fs::write(
        d.path().join("a.vti"),
        vti("UInt32", "", &arr, b"</VTKFile>\n"),
    )
    .unwrap();
    let l = ld(&d.path().join("a.vti"));
    assert_eq!(l.volume.data(), &want);
    assert_eq!(l.volume.spacing(), [0.5, 1.0, 2.0]);
    assert_eq!(l.volume.origin(), [5.0, 6.0, 7.0]);
    // Inline base64, zlib, two blocks (32 + 16 bytes): header encoded on its own.
    let (b1, b2) = (zl(&le[..32]), zl(&le[32..]));
    let mut hdr = Vec::new();
    for w in [2u64, 32, 16, b1.len() as u64, b2.len() as u64] {
        hdr.extend_from_slice(&w.to_le_bytes());
    }
    let mut body = b1.clone();
    body.extend_from_slice(&b2);
    let arr = format!(
        "<DataArray type=\"Int16\" Name=\"v\" format=\"binary\">{}{}</DataArray>",
        b64(&hdr),
        b64(&body)
    );
    let comp = " compressor=\"vtkZLibDataCompressor\"";
    std::fs::write(
        d.path().join("b.vti"),
        vti("UInt64", comp, &arr, b"</VTKFile>\n"),
    )
    .unwrap();
    assert_eq!(ld(&d.path().join("b.vti")).volume.data(), &want);
    // Appended raw, zlib, with a second (unused) array in front.
    let mut app = b"<AppendedData encoding=\"raw\">\n_".to_vec();
    app.extend_from_slice(&[9u8; 5]);
    app.extend_from_slice(&hdr);
    app.extend_from_slice(&body);
    app.extend_from_slice(b"\n</AppendedData>\n</VTKFile>\n");
    let arr = "<DataArray type=\"Int16\" Name=\"v\" format=\"appended\" offset=\"5\"/>";
    std::fs::write(d.path().join("c.vti"), vti("UInt64", comp, arr, &app)).unwrap();
    assert_eq!(ld(&d.path().join("c.vti")).volume.data(), &want);
    // ASCII.
    let text: Vec<String> = ramp().iter().map(|v| v.to_string()).collect();
    let arr = format!(
        "<DataArray type=\"Int16\" Name=\"v\" format=\"ascii\">{}</DataArray>",
        text.join(" ")
    );
    std::fs::write(
        d.path().join("d.vti"),
        vti("UInt32", "", &arr, b"</VTKFile>\n"),
    )
    .unwrap();
    assert_eq!(ld(&d.path().join("d.vti")).volume.data(), &want);
    // A zlib block whose declared size is wrong.
    let mut bad = hdr.clone();
    bad[8..16].copy_from_slice(&40u64.to_le_bytes());
    let arr = format!(
        "<DataArray type=\"Int16\" Name=\"v\" format=\"binary\">{}{}</DataArray>",
        b64(&bad),
        b64(&body)
    );
    std::fs::write(
        d.path().join("e.vti"),
        vti("UInt64", comp, &arr, b"</VTKFile>\n"),
    )
    .unwrap();
    let e = ld_err(&d.path().join("e.vti"));
    assert!(e.contains("e.vti"), "{e}");
}

fn npy(descr: &str, fortran: bool, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut h = format!(
        "{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}",
        if fortran { "True" } else { "False" }
    );
    while (h.len() + 11) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut v = b"\x93NUMPY\x01\x00".to_vec();
    v.extend_from_slice(&(h.len() as u16).to_le_bytes());
    v.extend_from_slice(h.as_bytes());
    v.extend_from_slice(data);
    v
}

#[test]
fn npy_orders_and_conversions() {
    let d = tempfile::tempdir().unwrap();
    // C order, shape (z, y, x) = (4, 3, 2): x fastest as in the file.
    let le: Vec<u8> = ramp().iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(d.path().join("c.npy"), npy("<i2", false, "(4, 3, 2)", &le)).unwrap();
    let l = ld(&d.path().join("c.npy"));
    assert_eq!(l.volume.dims(), [2, 3, 4]);
    assert_eq!(l.volume.data(), &VoxelData::I16(ramp().into()));
    // Fortran order, shape (x, y, z).
    std::fs::write(d.path().join("f.npy"), npy("<i2", true, "(2, 3, 4)", &le)).unwrap();
    assert_eq!(ld(&d.path().join("f.npy")).volume.dims(), [2, 3, 4]);
    // int8 widens to int16.
    let i8s: Vec<u8> = (0..24).map(|v: i8| (v - 12) as u8).collect();
    std::fs::write(
        d.path().join("i8.npy"),
        npy("|i1", false, "(4, 3, 2)", &i8s),
    )
    .unwrap();
    let l = ld(&d.path().join("i8.npy"));
    assert_eq!(
        l.volume.data(),
        &VoxelData::I16((0..24).map(|v| v - 12).collect())
    );
    assert!(l.notes.iter().any(|n| n.contains("int8")));
    // uint32 that fits uint16 → uint16; big-endian int32 beyond int16 → float32.
    let u32s: Vec<u8> = (0u32..24)
        .map(|v| v * 2000)
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(
        d.path().join("u32.npy"),
        npy("<u4", false, "(4, 3, 2)", &u32s),
    )
    .unwrap();
    assert_eq!(
        ld(&d.path().join("u32.npy")).volume.data(),
        &VoxelData::U16((0u16..24).map(|v| v * 2000).collect())
    );
    let i32s: Vec<u8> = (0i32..24)
        .map(|v| v * -100_000)
        .flat_map(|v| v.to_be_bytes())
        .collect();
    std::fs::write(
        d.path().join("i32.npy"),
        npy(">i4", false, "(4, 3, 2)", &i32s),
    )
    .unwrap();
    assert_eq!(
        ld(&d.path().join("i32.npy")).volume.data(),
        &VoxelData::F32((0i32..24).map(|v| (v * -100_000) as f32).collect())
    );
    // float64 integers that fit int16 → int16.
    let f64s: Vec<u8> = (0..24)
        .map(|v| v as f64 - 5.0)
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(
        d.path().join("f64.npy"),
        npy("<f8", false, "(4, 3, 2)", &f64s),
    )
    .unwrap();
    assert_eq!(
        ld(&d.path().join("f64.npy")).volume.data(),
        &VoxelData::I16((0..24).map(|v| v - 5).collect())
    );
}

#[test]
fn tiff_multipage_and_folder_of_slices() {
    use tiff::encoder::{colortype, TiffEncoder};
    let d = tempfile::tempdir().unwrap();
    let slice = |z: u16| -> Vec<u16> { (0..6).map(|i| z * 100 + i).collect() };
    {
        let f = std::fs::File::create(d.path().join("stack.tif")).unwrap();
        let mut enc = TiffEncoder::new(f).unwrap();
        for z in 0..4 {
            enc.write_image::<colortype::Gray16>(2, 3, &slice(z))
                .unwrap();
        }
    }
    let want: Vec<u16> = (0..4).flat_map(slice).collect();
    let l = ld(&d.path().join("stack.tif"));
    assert_eq!(l.volume.dims(), [2, 3, 4]);
    assert_eq!(l.volume.data(), &VoxelData::U16(want.clone().into()));
    // A folder of slices named 1…10 is stacked 1, 2, …, 10 (not 1, 10, 2).
    let dir = d.path().join("slices");
    std::fs::create_dir(&dir).unwrap();
    for z in 0..10u16 {
        let f = std::fs::File::create(dir.join(format!("s{}.tif", z + 1))).unwrap();
        TiffEncoder::new(f)
            .unwrap()
            .write_image::<colortype::Gray16>(2, 3, &slice(z))
            .unwrap();
    }
    let l = ld(&dir);
    assert_eq!(l.volume.dims(), [2, 3, 10]);
    assert_eq!(
        l.volume.data(),
        &VoxelData::U16((0..10).flat_map(slice).collect())
    );
    // A slice of another size is named.
    let f = std::fs::File::create(dir.join("s11.tif")).unwrap();
    TiffEncoder::new(f)
        .unwrap()
        .write_image::<colortype::Gray16>(3, 3, &[0u16; 9])
        .unwrap();
    let e = ld_err(&dir);
    assert!(e.contains("s11.tif") && e.contains("differ in size"), "{e}");
}

#[test]
fn empty_and_unknown_folders_are_errors() {
    let d = tempfile::tempdir().unwrap();
    let e = ld_err(d.path());
    assert!(e.contains("holds no files"), "{e}");
    std::fs::write(d.path().join("readme.txt"), "hello").unwrap();
    let e = ld_err(d.path());
    assert!(e.contains("no DICOM images"), "{e}");
}
