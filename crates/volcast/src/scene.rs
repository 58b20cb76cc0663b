//! What to render: a volume, how to classify it, and how to integrate along rays.

use std::sync::Arc;

use crate::shading::Lighting;
use crate::transfer::TransferFunction;
use crate::volume::Volume;
use crate::VolcastError;

/// How samples along a ray become a pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Direct volume rendering: front-to-back compositing of classified samples.
    Dvr,
    /// Maximum intensity projection: the largest value along the ray, classified.
    Mip,
    /// Minimum intensity projection: the smallest value along the ray, classified.
    MinIp,
    /// Average intensity projection (a simulated radiograph): the mean value, classified.
    Average,
    /// The first surface where the value reaches `value`, refined by bisection, coloured
    /// by the transfer function at `value` and gradient-shaded.
    Isosurface { value: f64 },
}

impl Mode {
    /// Parses `dvr`, `mip`, `minip`, `average`, or `iso:VALUE`.
    pub fn parse(s: &str) -> Option<Mode> {
        let s = s.to_ascii_lowercase();
        if let Some(v) = s
            .strip_prefix("iso:")
            .or_else(|| s.strip_prefix("isosurface:"))
        {
            return v
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .map(|value| Mode::Isosurface { value });
        }
        match s.as_str() {
            "dvr" | "composite" => Some(Mode::Dvr),
            "mip" => Some(Mode::Mip),
            "minip" => Some(Mode::MinIp),
            "average" | "avg" | "aip" => Some(Mode::Average),
            _ => None,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Mode::Dvr => "dvr",
            Mode::Mip => "mip",
            Mode::MinIp => "minip",
            Mode::Average => "average",
            Mode::Isosurface { .. } => "isosurface",
        }
    }
}

/// Which part of the volume is drawn: an axis-aligned crop box and a clipping plane.
/// Samples outside are left out, as if the volume ended there; the sample grid itself
/// does not move, so cropping never shifts a sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Clip {
    /// Inclusive voxel index ranges `[lo, hi]` per axis (may be fractional).
    pub crop: Option<[[f64; 2]; 3]>,
    /// Keeps the world points `p` with `normal · (p − point) ≤ 0`: the normal points at
    /// the part cut away.
    pub plane: Option<ClipPlane>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClipPlane {
    pub point: [f64; 3],
    pub normal: [f64; 3],
}

impl Clip {
    pub fn is_none(&self) -> bool {
        self.crop.is_none() && self.plane.is_none()
    }

    pub fn validate(&self) -> Result<(), VolcastError> {
        if let Some(c) = &self.crop {
            for (axis, r) in c.iter().enumerate() {
                if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
                    return Err(VolcastError::InvalidOption(format!(
                        "crop range {:?} on axis {axis} must be finite with lo <= hi",
                        r
                    )));
                }
            }
        }
        if let Some(p) = &self.plane {
            let n = p.normal;
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if p.point.iter().any(|v| !v.is_finite()) || !len.is_finite() || len < 1e-12 {
                return Err(VolcastError::InvalidOption(
                    "clip plane needs a finite point and a non-zero normal".into(),
                ));
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
pub struct Scene {
    pub volume: Arc<Volume>,
    pub tf: TransferFunction,
    pub mode: Mode,
    /// Distance between samples in units of the smallest voxel spacing.
    pub step_voxels: f64,
    /// Gradient shading; `None` renders unshaded (isosurfaces are always shaded).
    pub lighting: Option<Lighting>,
    /// Crop box and clipping plane.
    pub clip: Clip,
}

/// Smallest step accepted, in voxels: below it a ray through 1024 voxels would take
/// more than a million samples.
pub const MIN_STEP_VOXELS: f64 = 1e-3;

impl Scene {
    pub fn new(volume: Arc<Volume>, tf: TransferFunction) -> Scene {
        Scene {
            volume,
            tf,
            mode: Mode::Dvr,
            step_voxels: 1.0,
            lighting: None,
            clip: Clip::default(),
        }
    }

    /// The step in model units.
    pub fn step(&self) -> f64 {
        self.step_voxels * self.volume.unit_step()
    }

    pub fn validate(&self) -> Result<(), VolcastError> {
        if !(self.step_voxels.is_finite() && self.step_voxels >= MIN_STEP_VOXELS) {
            return Err(VolcastError::InvalidOption(format!(
                "step {} must be a number of voxels of at least {MIN_STEP_VOXELS}",
                self.step_voxels
            )));
        }
        if let Mode::Isosurface { value } = self.mode {
            if !value.is_finite() {
                return Err(VolcastError::InvalidOption(format!(
                    "isosurface value {value} must be finite"
                )));
            }
        }
        self.clip.validate()?;
        if self.step_voxels > 1e3 {
            return Err(VolcastError::InvalidOption(format!(
                "step {} voxels is absurdly large",
                self.step_voxels
            )));
        }
        Ok(())
    }
}
