//! The `info` message the page receives on connecting: the volume, its histogram, the
//! presets, the engines that work, the limits and which features the core lacks.

use serde_json::json;
use volcast::camera::Orbit;
use volcast::{presets, Camera, EngineKind, Renderer, Scene, Volume, VoxelData};

use crate::ViewConfig;

/// Bins of the histogram shown under the transfer-function editor.
pub const HISTOGRAM_BINS: usize = 128;

/// Counts of voxel values in `bins` equal bins over the value range (non-finite values
/// are not counted).
pub fn histogram(volume: &Volume, bins: usize) -> (f64, f64, Vec<u64>) {
    let (lo, hi) = volume.value_range();
    let mut counts = vec![0u64; bins];
    let span = if hi > lo { hi - lo } else { 1.0 };
    let scale = bins as f64 / span;
    let mut add = |v: f64| {
        if v.is_finite() {
            let b = (((v - lo) * scale) as usize).min(bins - 1);
            counts[b] += 1;
        }
    };
    // Voxel by voxel through the address: a bricked volume's aprons are not counted.
    let a = volume.address();
    match volume.data() {
        VoxelData::U8(d) => a.voxels(d).for_each(|v| add(v as f64)),
        VoxelData::U16(d) => a.voxels(d).for_each(|v| add(v as f64)),
        VoxelData::I16(d) => a.voxels(d).for_each(|v| add(v as f64)),
        VoxelData::F32(d) => a.voxels(d).for_each(|v| add(v as f64)),
    }
    (lo, hi, counts)
}

/// Renders a 4×4 image with each engine: those that fail are offered disabled.
fn probe_engines(
    volume: &Volume,
    renderer: &mut Renderer,
    config: &ViewConfig,
) -> Vec<serde_json::Value> {
    let scene = Scene::new(
        std::sync::Arc::new(volume.clone()),
        presets::preset("grayscale").expect("built-in preset"),
    );
    let camera = Camera::orbit(volume, &Orbit::default(), 4, 4);
    [
        EngineKind::Reference,
        EngineKind::Conventional,
        EngineKind::Streaming,
    ]
    .iter()
    .map(|&kind| {
        let options = volcast::RenderOptions {
            engine: kind,
            ..config.options.clone()
        };
        let result = match &camera {
            Ok(c) => renderer.render(&scene, c, &options).map(|_| ()),
            Err(e) => Err(volcast::VolcastError::InvalidCamera(e.to_string())),
        };
        json!({
            "name": kind.name(),
            "available": result.is_ok(),
            "note": result.err().map(|e| e.to_string()),
        })
    })
    .collect()
}

/// The `info` message as JSON text.
pub fn info_json(config: &ViewConfig, renderer: &mut Renderer) -> String {
    let v = &*config.volume;
    let (lo, hi, counts) = histogram(v, HISTOGRAM_BINS);
    let extra = config.extra_presets.iter().map(|tf| {
        json!({"name": tf.name, "about": "given on the command line", "domain": tf.domain, "points": tf.points})
    });
    let builtin = presets::list()
        .into_iter()
        .filter(|(name, _)| !config.extra_presets.iter().any(|t| t.name == *name))
        .filter_map(|(name, about)| {
            let tf = presets::preset(name).ok()?;
            Some(json!({"name": name, "about": about, "domain": tf.domain, "points": tf.points}))
        });
    let presets: Vec<_> = extra.chain(builtin).collect();
    // The probe needs a volume it may share; the clone is avoided for large volumes by
    // probing on a small stand-in with the same value type and range.
    let probe_volume = probe_stand_in(v);
    let engines = probe_engines(&probe_volume, renderer, config);
    let l = &config.limits;
    json!({
        "type": "info",
        "version": env!("CARGO_PKG_VERSION"),
        "volume": {
            "name": config.name,
            "dims": v.dims(),
            "spacing": v.spacing(),
            "voxel_type": v.voxel_type().name(),
            "value_range": [lo, hi],
        },
        "histogram": {"lo": lo, "hi": hi, "counts": counts},
        "presets": presets,
        "default_preset": config.default_preset,
        "engines": engines,
        "default_engine": config.options.engine.name(),
        "budget_ms": config.budget_ms,
        "limits": {
            "max_side": l.max_side,
            "max_pixels": l.max_pixels,
            "max_tf_points": l.max_tf_points,
            "min_step": l.min_step,
            "max_step": l.max_step,
        },
        "features": {"iso": true, "crop": true},
    })
    .to_string()
}

/// A 4³ volume of the same voxel type spanning the same values, for probing engines.
fn probe_stand_in(v: &Volume) -> Volume {
    let (lo, hi) = v.value_range();
    let n = 64;
    let t = |i: usize| lo + (hi - lo) * i as f64 / (n - 1) as f64;
    let data = match v.data() {
        VoxelData::U8(_) => VoxelData::U8((0..n).map(|i| t(i) as u8).collect()),
        VoxelData::U16(_) => VoxelData::U16((0..n).map(|i| t(i) as u16).collect()),
        VoxelData::I16(_) => VoxelData::I16((0..n).map(|i| t(i) as i16).collect()),
        VoxelData::F32(_) => VoxelData::F32((0..n).map(|i| t(i) as f32).collect()),
    };
    Volume::new([4, 4, 4], data).expect("64 values for 4x4x4")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_counts_every_voxel_in_its_bin() {
        let v = Volume::new([4, 1, 1], VoxelData::U8(vec![0, 10, 10, 20].into())).unwrap();
        let (lo, hi, c) = histogram(&v, 4);
        assert_eq!((lo, hi), (0.0, 20.0));
        // Bins of width 5: 0 → bin 0, 10 → bin 2, 20 → last bin.
        assert_eq!(c, vec![1, 0, 2, 1]);
    }

    #[test]
    fn a_bricked_volume_counts_each_voxel_once() {
        let d: Vec<u8> = (0..9 * 7 * 6).map(|i| (i * 37 % 256) as u8).collect();
        let v = Volume::new([9, 7, 6], VoxelData::U8(d.into())).unwrap();
        let b = v.clone().into_bricked(4).unwrap();
        assert!(b.data().len() > v.data().len());
        let h = histogram(&v, 16);
        assert_eq!(histogram(&b, 16), h);
        assert_eq!(h.2.iter().sum::<u64>(), 9 * 7 * 6);
    }
}
