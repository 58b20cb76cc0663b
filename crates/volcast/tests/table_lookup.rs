//! `TableLookup::Nearest` classifies a sample by the table entry nearest its value's table
//! position. Inside a volume of one value every sample holds that value exactly, so its
//! frame must be the interpolating frame of the same volume holding that entry's own value
//! instead — on every SIMD level and both ways the AVX2 path fetches table entries.

use std::sync::Arc;

use volcast::camera::Orbit;
use volcast::kernel::{available_levels, SimdLevel};
use volcast::options::{Gathers, SimdChoice, TableLookup};
use volcast::transfer::Domain;
use volcast::{Camera, Frame, RenderOptions, Renderer, Scene, TransferFunction, Volume};

const N: usize = 16;
/// Table entries over the value range [0, 1] (`transfer::LUT_SIZE` − 1 steps).
const STEPS: f32 = 4095.0;

/// `value` everywhere but two corner voxels, 0 and 1, which fix the value range to [0, 1]
/// (the table's span); the rays below stay more than a cell away from both.
fn volume(value: f32) -> Arc<Volume> {
    let mut v = vec![value; N * N * N];
    v[0] = 0.0;
    v[N * N * N - 1] = 1.0;
    Arc::new(Volume::new([N, N, N], volcast::VoxelData::F32(v.into())).unwrap())
}

/// Opacity climbs from 0 to 0.6 over a fiftieth of the range: neighbouring entries differ
/// by about 0.003 in opacity near the values below, colour by about as much.
fn ramp() -> TransferFunction {
    let points = vec![
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [0.48, 0.2, 0.4, 0.9, 0.0],
        [0.5, 0.9, 0.5, 0.1, 0.6],
        [1.0, 0.9, 0.5, 0.1, 0.6],
    ];
    TransferFunction::new("ramp", Domain::Absolute, points).unwrap()
}

fn choice(level: SimdLevel) -> SimdChoice {
    match level {
        SimdLevel::Scalar => SimdChoice::Scalar,
        SimdLevel::Avx2 => SimdChoice::Avx2,
        SimdLevel::Avx512 => SimdChoice::Avx512,
    }
}

fn render(value: f32, lookup: TableLookup, level: SimdLevel, gathers: Gathers) -> Frame {
    let v = volume(value);
    // The middle half of the volume, looked at along an oblique axis.
    let orbit = Orbit {
        azimuth_deg: 20.0,
        elevation_deg: 15.0,
        zoom: 3.0,
        orthographic: true,
        ..Orbit::default()
    };
    let cam = Camera::orbit(&v, &orbit, 12, 12).unwrap();
    let options = RenderOptions {
        simd: choice(level),
        gathers,
        table_lookup: lookup,
        early_termination: None,
        threads: Some(1),
        ..RenderOptions::default()
    };
    let scene = Scene::new(v, ramp());
    Renderer::new().render(&scene, &cam, &options).unwrap().0
}

fn largest_difference(a: &Frame, b: &Frame) -> f32 {
    a.pixels()
        .iter()
        .zip(b.pixels())
        .flat_map(|(p, q)| (0..4).map(move |c| (p[c] - q[c]).abs()))
        .fold(0.0, f32::max)
}

#[test]
fn nearest_lookup_classifies_by_the_nearest_entry() {
    // Positions 0.3 and 0.7 of an entry past 1990 (values near 0.486): rounded down
    // and up. Exact entry positions, then, for the interpolating frames to match.
    for (position, nearest) in [(1990.3f32, 1990.0f32), (1990.7, 1991.0)] {
        for level in available_levels() {
            for gathers in [Gathers::Loads, Gathers::Instructions] {
                let what = format!("{} {gathers:?} at {position}", level.name());
                let got = render(position / STEPS, TableLookup::Nearest, level, gathers);
                let want = render(nearest / STEPS, TableLookup::Linear, level, gathers);
                let interpolated = render(position / STEPS, TableLookup::Linear, level, gathers);
                let opaque = got.pixels().iter().filter(|p| p[3] > 0.5).count();
                assert!(opaque > 40, "{what}: the rays cross the volume ({opaque})");
                // The same samples and the same entry: rounding only (f32 positions
                // may land a hair off the entry).
                let same = largest_difference(&got, &want);
                assert!(
                    same <= 2e-5,
                    "{what}: {same} from the nearest entry's frame"
                );
                // And that is not what interpolating gives: the test can tell them apart.
                let apart = largest_difference(&got, &interpolated);
                assert!(apart >= 5e-4, "{what}: only {apart} from interpolating");
            }
        }
    }
}

/// The default lookup is the nearest entry, and interpolation stays one option away.
#[test]
fn nearest_is_the_default_and_linear_is_the_references_lookup() {
    assert_eq!(RenderOptions::default().table_lookup, TableLookup::Nearest);
    assert_eq!(TableLookup::parse("linear"), Some(TableLookup::Linear));
    assert_eq!(TableLookup::parse("nearest"), Some(TableLookup::Nearest));
    assert_eq!(TableLookup::parse("cubic"), None);
}
