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
}

impl Mode {
    pub fn parse(s: &str) -> Option<Mode> {
        match s.to_ascii_lowercase().as_str() {
            "dvr" | "composite" => Some(Mode::Dvr),
            "mip" => Some(Mode::Mip),
            _ => None,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Scene {
    pub volume: Arc<Volume>,
    pub tf: TransferFunction,
    pub mode: Mode,
    /// Distance between samples in units of the smallest voxel spacing.
    pub step_voxels: f64,
    /// Gradient shading; `None` renders unshaded.
    pub lighting: Option<Lighting>,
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
        if self.step_voxels > 1e3 {
            return Err(VolcastError::InvalidOption(format!(
                "step {} voxels is absurdly large",
                self.step_voxels
            )));
        }
        Ok(())
    }
}
