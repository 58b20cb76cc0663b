//! Named transfer functions (`volcast tf list`).

use crate::transfer::{Domain, TransferFunction};
use crate::VolcastError;

struct Preset {
    name: &'static str,
    about: &'static str,
    domain: Domain,
    points: &'static [[f64; 5]],
}

const PRESETS: &[Preset] = &[
    Preset {
        name: "grayscale",
        about: "linear grey and opacity ramp over the volume's value range",
        domain: Domain::Relative,
        points: &[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0, 1.0]],
    },
    Preset {
        name: "shepp-logan",
        about: "built-in phantom: faint skull and brain, orange features",
        domain: Domain::Absolute,
        points: &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [30.0, 0.0, 0.0, 0.0, 0.0],
            [51.0, 0.4, 0.5, 0.8, 0.004],
            [60.0, 0.4, 0.5, 0.8, 0.0],
            [68.0, 1.0, 0.55, 0.2, 0.0],
            [76.0, 1.0, 0.55, 0.2, 0.4],
            [84.0, 1.0, 0.55, 0.2, 0.0],
            [180.0, 0.0, 0.0, 0.0, 0.0],
            [255.0, 0.95, 0.95, 0.9, 0.06],
        ],
    },
    Preset {
        name: "foot",
        about: "paper dataset foot: translucent skin, white bone",
        domain: Domain::Absolute,
        points: &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [18.0, 0.0, 0.0, 0.0, 0.0],
            [28.0, 0.9, 0.6, 0.5, 0.012],
            [55.0, 0.9, 0.6, 0.5, 0.012],
            [70.0, 0.95, 0.9, 0.8, 0.0],
            [85.0, 0.95, 0.92, 0.85, 0.25],
            [160.0, 1.0, 1.0, 0.95, 0.8],
            [255.0, 1.0, 1.0, 1.0, 0.95],
        ],
    },
    Preset {
        name: "aneurism",
        about: "paper dataset aneurism: contrast-filled vessels",
        domain: Domain::Absolute,
        points: &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [40.0, 0.0, 0.0, 0.0, 0.0],
            [80.0, 0.8, 0.2, 0.15, 0.2],
            [150.0, 1.0, 0.6, 0.4, 0.6],
            [255.0, 1.0, 1.0, 0.9, 0.9],
        ],
    },
    Preset {
        name: "engine",
        about: "paper dataset engine: translucent block, opaque dense parts",
        domain: Domain::Absolute,
        points: &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [60.0, 0.0, 0.0, 0.0, 0.0],
            [90.0, 0.4, 0.55, 0.8, 0.04],
            [160.0, 0.4, 0.55, 0.8, 0.04],
            [180.0, 1.0, 0.8, 0.5, 0.5],
            [255.0, 1.0, 0.9, 0.8, 0.9],
        ],
    },
    Preset {
        name: "fuel",
        about: "paper dataset fuel: the injected plume, hot core",
        domain: Domain::Absolute,
        points: &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [10.0, 0.0, 0.0, 0.0, 0.0],
            [30.0, 0.2, 0.3, 0.9, 0.05],
            [100.0, 0.9, 0.8, 0.2, 0.2],
            [255.0, 1.0, 0.3, 0.1, 0.6],
        ],
    },
    Preset {
        name: "ct-bone",
        about: "CT in Hounsfield units: bone",
        domain: Domain::Absolute,
        points: &[
            [-1024.0, 0.0, 0.0, 0.0, 0.0],
            [150.0, 0.0, 0.0, 0.0, 0.0],
            [300.0, 0.9, 0.8, 0.65, 0.15],
            [700.0, 1.0, 0.95, 0.85, 0.7],
            [3000.0, 1.0, 1.0, 1.0, 0.9],
        ],
    },
    Preset {
        name: "ct-skin-bone",
        about: "CT in Hounsfield units: translucent skin over bone",
        domain: Domain::Absolute,
        points: &[
            [-1024.0, 0.0, 0.0, 0.0, 0.0],
            [-600.0, 0.0, 0.0, 0.0, 0.0],
            [-400.0, 0.85, 0.55, 0.45, 0.04],
            [-100.0, 0.85, 0.55, 0.45, 0.04],
            [100.0, 0.85, 0.55, 0.45, 0.0],
            [250.0, 0.9, 0.85, 0.75, 0.0],
            [400.0, 0.95, 0.92, 0.85, 0.5],
            [3000.0, 1.0, 1.0, 1.0, 0.9],
        ],
    },
    Preset {
        name: "ct-angio",
        about: "CT angiography in Hounsfield units: contrast-filled vessels",
        domain: Domain::Absolute,
        points: &[
            [-1024.0, 0.0, 0.0, 0.0, 0.0],
            [120.0, 0.0, 0.0, 0.0, 0.0],
            [200.0, 0.8, 0.15, 0.1, 0.3],
            [400.0, 1.0, 0.6, 0.5, 0.7],
            [1000.0, 1.0, 0.95, 0.9, 0.9],
            [3000.0, 1.0, 1.0, 1.0, 0.9],
        ],
    },
    Preset {
        name: "ct-lung",
        about: "CT in Hounsfield units: lung parenchyma and airways",
        domain: Domain::Absolute,
        points: &[
            [-1024.0, 0.0, 0.0, 0.0, 0.0],
            [-950.0, 0.0, 0.0, 0.0, 0.0],
            [-850.0, 0.9, 0.5, 0.5, 0.03],
            [-500.0, 0.9, 0.6, 0.6, 0.03],
            [-400.0, 0.0, 0.0, 0.0, 0.0],
            [3000.0, 0.0, 0.0, 0.0, 0.0],
        ],
    },
    Preset {
        name: "mr-default",
        about: "MR (any scale): dark background hidden, tissue in soft greys",
        domain: Domain::Relative,
        points: &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.08, 0.0, 0.0, 0.0, 0.0],
            [0.25, 0.75, 0.7, 0.65, 0.02],
            [0.6, 0.95, 0.9, 0.85, 0.1],
            [1.0, 1.0, 1.0, 1.0, 0.4],
        ],
    },
];

/// A grayscale window for quick looks (`--window C,W`): black and transparent below
/// `center − width/2`, white with full opacity above `center + width/2`, linear between.
pub fn window(center: f64, width: f64) -> Result<TransferFunction, VolcastError> {
    if !(center.is_finite() && width.is_finite() && width > 0.0) {
        return Err(VolcastError::InvalidTransferFunction(format!(
            "window centre {center} and width {width} must be finite, the width positive"
        )));
    }
    TransferFunction::new(
        &format!("window {center},{width}"),
        Domain::Absolute,
        vec![
            [center - width / 2.0, 0.0, 0.0, 0.0, 0.0],
            [center + width / 2.0, 1.0, 1.0, 1.0, 1.0],
        ],
    )
}

/// Looks up a preset by name.
pub fn preset(name: &str) -> Result<TransferFunction, VolcastError> {
    let p = PRESETS
        .iter()
        .find(|p| p.name == name)
        .ok_or_else(|| VolcastError::UnknownPreset(name.to_string()))?;
    TransferFunction::new(p.name, p.domain, p.points.to_vec())
}

/// (name, description) of every preset.
pub fn list() -> Vec<(&'static str, &'static str)> {
    PRESETS.iter().map(|p| (p.name, p.about)).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_preset_is_valid() {
        for (name, _) in super::list() {
            super::preset(name).unwrap();
        }
        assert!(super::preset("nope").is_err());
    }

    #[test]
    fn window_ramps_from_black_to_white() {
        let tf = super::window(40.0, 400.0).unwrap();
        assert_eq!(tf.evaluate(-160.0, (0.0, 1.0)), [0.0; 4]);
        assert_eq!(tf.evaluate(40.0, (0.0, 1.0)), [0.5; 4]);
        assert_eq!(tf.evaluate(240.0, (0.0, 1.0)), [1.0; 4]);
        assert!(super::window(0.0, 0.0).is_err());
    }
}
