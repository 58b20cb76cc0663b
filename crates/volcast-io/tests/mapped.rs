//! Memory-mapped loads: uncompressed raw (and detached NRRD / MetaImage data) is mapped
//! when that is safe, and a mapped volume loads and renders exactly as the read copy does.
//! Real files from ../shared/data are compared too, skipped when absent.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use volcast::camera::Orbit;
use volcast::presets::preset;
use volcast::{Camera, EngineKind, RenderOptions, Renderer, Scene, VoxelData};
use volcast_io::{load, LoadOptions, Loaded};

fn ld(p: &Path, no_mmap: bool) -> Loaded {
    let o = LoadOptions {
        no_mmap,
        ..LoadOptions::default()
    };
    load(p.to_str().unwrap(), &o).unwrap_or_else(|e| panic!("{e}"))
}

fn mapped(l: &Loaded) -> bool {
    l.volume.data().shared_by() == Some("memory-mapped file")
}

/// Every geometric and descriptive field, and the voxels, agree.
fn same(a: &Loaded, b: &Loaded) {
    let (va, vb) = (&a.volume, &b.volume);
    assert_eq!(va.dims(), vb.dims());
    assert_eq!(va.spacing(), vb.spacing());
    assert_eq!(va.origin(), vb.origin());
    assert_eq!(va.direction(), vb.direction());
    assert_eq!(va.value_range(), vb.value_range());
    assert_eq!(va.voxel_type(), vb.voxel_type());
    assert_eq!(va.data(), vb.data());
    assert_eq!(a.format, b.format);
    assert_eq!(a.stored_type, b.stored_type);
}

/// A small frame of each fast engine and the reference: mapped and read give equal pixels.
fn renders_the_same(a: &Loaded, b: &Loaded) {
    let (va, vb) = (Arc::new(a.volume.clone()), Arc::new(b.volume.clone()));
    let orbit = Orbit {
        azimuth_deg: 30.0,
        elevation_deg: 20.0,
        ..Orbit::default()
    };
    let cam = Camera::orbit(&va, &orbit, 48, 40).unwrap();
    let tf = preset("grayscale").unwrap();
    let mut r = Renderer::new();
    for engine in [
        EngineKind::Reference,
        EngineKind::Conventional,
        EngineKind::Streaming,
    ] {
        let opts = RenderOptions {
            engine,
            threads: Some(2),
            ..RenderOptions::default()
        };
        let fa = r
            .render(&Scene::new(va.clone(), tf.clone()), &cam, &opts)
            .unwrap()
            .0;
        let fb = r
            .render(&Scene::new(vb.clone(), tf.clone()), &cam, &opts)
            .unwrap()
            .0;
        assert_eq!(fa.pixels(), fb.pixels(), "{engine:?}");
    }
}

fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut x = seed | 1;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

#[test]
fn raw_of_every_engine_type_is_mapped_and_equals_the_read_copy() {
    let d = tempfile::tempdir().unwrap();
    let bytes = noise(20 * 12 * 9 * 4, 7);
    for (ty, size) in [("uint8", 1), ("uint16", 2), ("int16", 2), ("float32", 4)] {
        let p = d.path().join(format!("n_20x12x9_{ty}.raw"));
        let mut b = bytes[..20 * 12 * 9 * size].to_vec();
        if ty == "float32" {
            // Finite floats only, so the value range is well defined.
            for c in b.chunks_exact_mut(4) {
                let v = u32::from_le_bytes([c[0], c[1], c[2], c[3]]) % 1000;
                c.copy_from_slice(&(v as f32 * 0.25).to_le_bytes());
            }
        }
        std::fs::write(&p, &b).unwrap();
        let m = ld(&p, false);
        let r = ld(&p, true);
        if cfg!(target_endian = "little") {
            assert!(mapped(&m), "{ty} not mapped");
            assert!(
                m.notes.iter().any(|n| n.contains("memory-mapped")),
                "{:?}",
                m.notes
            );
        }
        assert!(!r.volume.data().is_shared());
        assert!(r.notes.is_empty(), "{:?}", r.notes);
        same(&m, &r);
        // The mapped samples are the file's bytes, in order.
        let back: Vec<u8> = match m.volume.data() {
            VoxelData::U8(v) => v.to_vec(),
            VoxelData::U16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            VoxelData::I16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            VoxelData::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        };
        assert_eq!(back, b, "{ty}");
        renders_the_same(&m, &r);
    }
}

#[test]
fn a_mapped_volume_outlives_its_loader_and_clones_share_the_map() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("k_8x8x8_uint8.raw");
    std::fs::write(&p, noise(512, 3)).unwrap();
    let v = ld(&p, false).volume;
    let c = v.clone();
    drop(v);
    assert!(c.data().is_shared() || cfg!(target_endian = "big"));
    assert_eq!(c.data(), ld(&p, true).volume.data());
    // Writing to a copy of the samples never reaches the file.
    let VoxelData::U8(mut s) = c.data().clone() else {
        unreachable!()
    };
    s[0] = s[0].wrapping_add(1);
    assert!(!s.is_shared());
    assert_eq!(std::fs::read(&p).unwrap()[0], s[0].wrapping_sub(1));
}

#[test]
fn types_the_engines_do_not_read_and_spacing_overrides_still_work() {
    let d = tempfile::tempdir().unwrap();
    // int8 is widened to int16: read, not mapped.
    let p = d.path().join("s_4x2x2_int8.raw");
    std::fs::write(
        &p,
        [0x80u8, 0xff, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 0x7f],
    )
    .unwrap();
    let l = ld(&p, false);
    assert!(!l.volume.data().is_shared());
    assert_eq!(l.volume.value_range(), (-128.0, 127.0));
    // --spacing and --dims/--type apply to a mapped file as to a read one.
    let q = d.path().join("plain.bin.raw");
    std::fs::write(&q, noise(6 * 5 * 4 * 2, 9)).unwrap();
    let o = |no_mmap| LoadOptions {
        dims: Some([6, 5, 4]),
        voxel_type: Some(volcast::VoxelType::U16),
        spacing: Some([0.5, 0.75, 2.0]),
        no_mmap,
        ..LoadOptions::default()
    };
    let m = load(q.to_str().unwrap(), &o(false)).unwrap();
    let r = load(q.to_str().unwrap(), &o(true)).unwrap();
    assert_eq!(m.volume.spacing(), [0.5, 0.75, 2.0]);
    assert!(mapped(&m) || cfg!(target_endian = "big"));
    same(&m, &r);
}

#[test]
fn a_wrongly_sized_raw_file_gives_the_same_error_mapped_or_not() {
    let d = tempfile::tempdir().unwrap();
    for (len, what) in [(100usize, "short"), (130, "long")] {
        let p = d.path().join(format!("w{len}_4x4x4_uint16.raw"));
        std::fs::write(&p, vec![0u8; len]).unwrap();
        let e = |no_mmap| {
            load(
                p.to_str().unwrap(),
                &LoadOptions {
                    no_mmap,
                    ..LoadOptions::default()
                },
            )
            .unwrap_err()
            .to_string()
        };
        let (a, b) = (e(false), e(true));
        assert_eq!(a, b, "{what}");
        assert!(
            a.contains(&format!("holds {len} bytes")) && a.contains("needs 128"),
            "{a}"
        );
    }
}

#[test]
fn gzipped_raw_is_decompressed_not_mapped() {
    use std::io::Write;
    let d = tempfile::tempdir().unwrap();
    let bytes = noise(10 * 6 * 3 * 2, 5);
    let plain = d.path().join("g_10x6x3_int16.raw");
    std::fs::write(&plain, &bytes).unwrap();
    let gz = d.path().join("g_10x6x3_int16.raw.gz");
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(&bytes).unwrap();
    std::fs::write(&gz, e.finish().unwrap()).unwrap();
    let g = ld(&gz, false);
    assert!(!g.volume.data().is_shared());
    assert!(g.format.contains("gzip"), "{}", g.format);
    assert_eq!(g.volume.data(), ld(&plain, false).volume.data());
}

/// Writes `header` beside a data file `data.raw` holding `skip` junk bytes then `voxels`.
fn detached(dir: &Path, name: &str, header: String, skip: usize, voxels: &[u8]) -> PathBuf {
    let mut data = vec![0xAB; skip];
    data.extend_from_slice(voxels);
    std::fs::write(dir.join(format!("{name}.raw")), data).unwrap();
    let h = dir.join(name);
    std::fs::write(&h, header).unwrap();
    h
}

#[test]
fn detached_nrrd_and_metaimage_data_are_mapped_when_aligned_and_native() {
    let d = tempfile::tempdir().unwrap();
    let vals: Vec<u16> = (0..5 * 4 * 3).map(|i| (i * 1000 + 7) as u16).collect();
    let le: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
    let be: Vec<u8> = vals.iter().flat_map(|v| v.to_be_bytes()).collect();
    let want = VoxelData::U16(vals.clone().into());
    let nrrd = |name: &str, endian: &str, skip: &str| {
        format!(
            "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 5 4 3\nendian: {endian}\nencoding: raw\n{skip}data file: {name}.raw\n"
        )
    };
    let mhd = |name: &str, msb: &str, hs: &str| {
        format!(
            "ObjectType = Image\nNDims = 3\nDimSize = 5 4 3\nElementType = MET_USHORT\nBinaryDataByteOrderMSB = {msb}\n{hs}ElementDataFile = {name}.raw\n"
        )
    };
    let native = cfg!(target_endian = "little");
    // (header, junk before the voxels, voxel bytes, mapped?)
    let cases: Vec<(PathBuf, bool)> = vec![
        (
            detached(d.path(), "a.nhdr", nrrd("a.nhdr", "little", ""), 0, &le),
            native,
        ),
        (
            detached(
                d.path(),
                "b.nhdr",
                nrrd("b.nhdr", "little", "byte skip: 6\n"),
                6,
                &le,
            ),
            native,
        ),
        (
            detached(
                d.path(),
                "c.nhdr",
                nrrd("c.nhdr", "little", "byte skip: -1\n"),
                9,
                &le,
            ),
            false, // the voxels start at byte 9: misaligned for uint16
        ),
        (
            detached(d.path(), "e.nhdr", nrrd("e.nhdr", "big", ""), 0, &be),
            !native,
        ),
        (
            detached(
                d.path(),
                "f.nhdr",
                nrrd("f.nhdr", "little", "line skip: 1\n"),
                0,
                &{
                    let mut v = b"junk\n".to_vec();
                    v.extend_from_slice(&le);
                    v
                },
            ),
            false, // line skip: read, not mapped
        ),
        (
            detached(d.path(), "g.mhd", mhd("g.mhd", "False", ""), 0, &le),
            native,
        ),
        (
            detached(
                d.path(),
                "h.mhd",
                mhd("h.mhd", "False", "HeaderSize = -1\n"),
                4,
                &le,
            ),
            native,
        ),
        (
            detached(
                d.path(),
                "i.mhd",
                mhd("i.mhd", "False", "HeaderSize = 3\n"),
                3,
                &le,
            ),
            false,
        ),
        (
            detached(d.path(), "j.mhd", mhd("j.mhd", "True", ""), 0, &be),
            !native,
        ),
    ];
    for (h, map) in cases {
        let m = ld(&h, false);
        let r = ld(&h, true);
        let name = h.file_name().unwrap().to_string_lossy().to_string();
        assert_eq!(mapped(&m), map, "{name}: {:?}", m.notes);
        assert_eq!(
            m.notes.iter().any(|n| n.contains("memory-mapped")),
            map,
            "{name}"
        );
        assert!(!r.volume.data().is_shared(), "{name}");
        assert_eq!(m.volume.data(), &want, "{name}");
        same(&m, &r);
    }
    // A detached data file too short for the header is still the reader's error.
    let short = detached(
        d.path(),
        "s.nhdr",
        nrrd("s.nhdr", "little", ""),
        0,
        &le[..20],
    );
    let e = load(short.to_str().unwrap(), &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("truncated"), "{e}");
}

fn shared(rel: &str) -> Option<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    let p = root.join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent", p.display());
        None
    }
}

#[test]
fn real_raw_files_map_byte_identical_to_the_read_path() {
    for rel in [
        "paper/engine_256x256x128_uint8.raw",
        "paper/aneurism_256x256x256_uint8.raw",
        "paper/fuel_64x64x64_uint8.raw",
        "paper/foot-lossy_256x256x256_uint8.raw",
        "ct/cranium_256x256x108_int16.raw",
        "ct/cthead_256x256x113_uint16.raw",
    ] {
        let Some(p) = shared(rel) else { continue };
        let m = ld(&p, false);
        let r = ld(&p, true);
        assert!(mapped(&m) || cfg!(target_endian = "big"), "{rel}");
        same(&m, &r);
        assert_eq!(m.volume.data(), r.volume.data(), "{rel}");
        if rel.contains("fuel") {
            renders_the_same(&m, &r);
        }
    }
    if let Some(p) = shared("formats/nucleon.nhdr") {
        let m = ld(&p, false);
        assert!(mapped(&m) || cfg!(target_endian = "big"), "{:?}", m.notes);
        same(&m, &ld(&p, true));
    }
}
