//! Huge pages behind the bricked copy (`RenderOptions::huge_pages`): where the system
//! grants them, the copy the kernel reads sits on them, and frames are the same with and
//! without them.

use std::sync::Arc;

use volcast::camera::Orbit;
use volcast::kernel::VolumeLayout;
use volcast::{presets, Camera, RenderOptions, Renderer, Scene, Volume, VoxelData};

/// A 256³ u8 volume (16 MB: eight 2 MB pages) with structure at every scale.
fn volume() -> Arc<Volume> {
    let n = 256usize;
    let data: Vec<u8> = (0..n * n * n)
        .map(|i| {
            let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
            ((x * 7 + y * 13 + z * 29) % 256) as u8
        })
        .collect();
    Arc::new(Volume::new([n, n, n], VoxelData::U8(data.into())).unwrap())
}

/// THP's mode from sysfs: "always", "madvise" or "never" (`None` off Linux).
fn thp_mode() -> Option<String> {
    let s = std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled").ok()?;
    let start = s.find('[')?;
    let end = s[start..].find(']')? + start;
    Some(s[start + 1..end].to_string())
}

/// THP's mode when it may grant huge pages; `None` (with a note why the test skips) when
/// sysfs has none or THP is off.
fn thp_enabled() -> Option<String> {
    match thp_mode() {
        None => eprintln!("skip: no transparent_hugepage in sysfs"),
        Some(m) if m == "never" => eprintln!("skip: THP is off (never)"),
        Some(m) => return Some(m),
    }
    None
}

fn options(bricked: bool, huge: bool) -> RenderOptions {
    RenderOptions {
        bricked,
        huge_pages: huge,
        ..RenderOptions::default()
    }
}

#[test]
fn a_volume_stored_in_bricks_lands_on_huge_pages_where_the_system_grants_them() {
    let Some(mode) = thp_enabled() else {
        return;
    };
    let v = Arc::new((*volume()).clone().into_bricked(64).unwrap());
    let layout = VolumeLayout::from_options(&v, &RenderOptions::default()).unwrap();
    assert!(layout.is_bricked() && layout.huge_pages());
    let got = layout.huge_page_bytes().expect("smaps readable on Linux");
    // 17.6 MB of bricks: at least 14 MB of 2 MB-aligned interior; ask for half.
    assert!(got >= 8 << 20, "{got} bytes on huge pages (THP {mode})");
}

#[test]
fn a_bricked_copy_lands_on_huge_pages_where_the_system_grants_them() {
    let Some(mode) = thp_enabled() else {
        return;
    };
    let v = volume();
    let on = VolumeLayout::from_options(&v, &options(true, true)).unwrap();
    assert!(on.huge_pages());
    let got = on.huge_page_bytes().expect("smaps readable on Linux");
    // The 2 MB-aligned interior of the 17.6 MB copy is at least 14 MB; allow for a
    // system short of free 2 MB pages by asking for half.
    assert!(got >= 8 << 20, "{got} bytes on huge pages (THP {mode})");
    if mode == "madvise" {
        // Not advised: the copy is filled on 4 KB pages.
        let off = VolumeLayout::from_options(&v, &options(true, false)).unwrap();
        assert!(!off.huge_pages());
        let small = off.huge_page_bytes().unwrap();
        assert!(
            small < 2 << 20,
            "unadvised copy: {small} bytes on huge pages"
        );
    }
    // The linear layout leaves the volume's own pages alone.
    assert!(!VolumeLayout::from_options(&v, &options(false, true))
        .unwrap()
        .huge_pages());
}

#[test]
fn frames_are_the_same_on_either_page_size() {
    let v = volume();
    let scene = Scene::new(v.clone(), presets::preset("grayscale").unwrap());
    let cam = Camera::orbit(&v, &Orbit::default(), 48, 40).unwrap();
    for bricked in [false, true] {
        let frames: Vec<_> = [false, true]
            .map(|huge| {
                let mut r = Renderer::new();
                r.render(&scene, &cam, &options(bricked, huge)).unwrap().0
            })
            .into();
        assert_eq!(
            frames[0].pixels(),
            frames[1].pixels(),
            "bricked {bricked}: huge pages changed the frame"
        );
    }
}
