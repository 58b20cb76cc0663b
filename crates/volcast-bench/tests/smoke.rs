//! Smoke tests of the protocols on the real paper datasets (skipped when
//! shared/data/paper is absent): they run, and their reports have the promised shape.
//! No timing is asserted.

use std::path::PathBuf;

use volcast_bench::{paper, scale};

fn data_dir() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/paper");
    if d.is_dir() {
        Some(d)
    } else {
        eprintln!("skipping: {} not found", d.display());
        None
    }
}

#[test]
fn quick_paper_protocol_writes_its_report() {
    let Some(data) = data_dir() else { return };
    let out = tempfile::tempdir().unwrap();
    let mut c = paper::PaperConfig::quick(out.path().to_path_buf());
    c.data_dir = Some(data);
    c.size = 32;
    let report = paper::run(&c, &mut |_| {}).unwrap();
    assert_eq!(
        report
            .datasets
            .iter()
            .map(|d| d.name.as_str())
            .collect::<Vec<_>>(),
        ["foot", "aneurism", "engine", "fuel-256"]
    );
    let fuel = &report.datasets[3];
    assert_eq!(fuel.dims, [256, 256, 256]);
    assert_eq!(fuel.upsampled_from, Some([64, 64, 64]));

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("paper.json")).unwrap())
            .unwrap();
    for key in ["machine", "config", "datasets", "paper", "notes", "command"] {
        assert!(json.get(key).is_some(), "paper.json lacks {key}");
    }
    let keys: Vec<&str> = json["datasets"][0]["variants"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["key"].as_str().unwrap())
        .collect();
    for k in [
        "streaming",
        "no-prefetch",
        "local",
        "no-et",
        "k1",
        "approx",
        "default",
        "conventional",
        "reference",
    ] {
        assert!(keys.contains(&k), "variant {k} missing: {keys:?}");
    }
    assert_eq!(json["paper"]["with_prefetch_ms"][0], 113.0);
    for d in &report.datasets {
        let reference = d.variant("reference").unwrap();
        assert!(reference.available, "{}: {:?}", d.name, reference.error);
        // Frames of every view were rendered.
        assert_eq!(reference.per_view_ms.len(), c.views);
        for v in &d.variants {
            if v.available {
                assert_eq!(v.per_view_ms.len(), c.views, "{} {}", d.name, v.key);
                assert!(v.median_ms.unwrap() > 0.0);
            }
        }
        // Without early termination a fast engine evaluates the reference's samples:
        // its image is the reference's to rounding.
        if let Some(no_et) = d.variant("no-et").filter(|v| v.available) {
            assert!(
                no_et.psnr_min_db.unwrap() > 40.0,
                "{}: {:?}",
                d.name,
                no_et.psnr_min_db
            );
        }
    }
    let md = std::fs::read_to_string(out.path().join("paper.md")).unwrap();
    for s in [
        "Table 2",
        "Figure 9",
        "Figure 10",
        "Figure 11",
        "113 / 99 / 72 / 38",
    ] {
        assert!(md.contains(s), "paper.md lacks {s}");
    }
    if volcast_bench::charts::ensure_font().is_ok() {
        for f in ["table2.png", "fig9.png", "fig10.png", "fig11.png"] {
            assert!(out.path().join(f).is_file(), "{f}");
        }
    }
}

#[test]
fn quick_scale_protocol_writes_its_report() {
    let Some(data) = data_dir() else { return };
    let out = tempfile::tempdir().unwrap();
    let mut c = scale::ScaleConfig::quick(out.path().to_path_buf());
    c.data_dir = Some(data);
    c.dataset = "fuel".into();
    let r = scale::run(&c, &mut |_| {}).unwrap();
    assert_eq!(r.image_sweep.len(), c.images.len() * c.engines.len());
    assert_eq!(r.volume_sweep.len(), c.volumes.len() * c.engines.len());
    for p in &r.volume_sweep {
        assert_eq!(p.voxels, (p.side * p.side * p.side) as u64);
        assert_eq!(p.volume_bytes, p.voxels);
        // The octree stores one (min, max) pair per leaf: small next to the volume.
        assert!(p.octree_bytes > 0 && p.octree_pct_of_volume < 100.0);
    }
    // 64³ is the file itself, 96³ is upsampled from it.
    assert_eq!(r.volume_sweep[0].upsampled_from, None);
    assert_eq!(
        r.volume_sweep.last().unwrap().upsampled_from,
        Some([64, 64, 64])
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("scale.json")).unwrap())
            .unwrap();
    assert!(json["image_sweep"].is_array() && json["volume_sweep"].is_array());
    assert!(out.path().join("scale.md").is_file());
}
