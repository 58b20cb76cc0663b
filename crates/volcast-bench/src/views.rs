//! Seeded random viewpoints (the paper averages over 24 of them) and their export, so a
//! peer renderer can place its camera exactly where volcast's is.

use serde::{Deserialize, Serialize};
use volcast::camera::{Camera, Orbit, Projection};
use volcast::{VolcastError, Volume};

/// SplitMix64: a tiny, well-mixed generator whose output is fixed by its seed on every
/// platform, which is all a benchmark's viewpoints need.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// One viewpoint: an orbit around the volume's centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct View {
    pub azimuth_deg: f64,
    pub elevation_deg: f64,
    pub zoom: f64,
    pub fov_y_deg: f64,
}

impl View {
    pub fn orbit(&self) -> Orbit {
        Orbit {
            azimuth_deg: self.azimuth_deg,
            elevation_deg: self.elevation_deg,
            zoom: self.zoom,
            orthographic: false,
            fov_y_deg: self.fov_y_deg,
            pan: [0.0, 0.0],
        }
    }

    pub fn camera(&self, volume: &Volume, width: u32, height: u32) -> Result<Camera, VolcastError> {
        Camera::orbit(volume, &self.orbit(), width, height)
    }
}

/// `n` viewpoints drawn uniformly over the sphere of directions from `seed`, at zoom 1
/// (the volume's bounding sphere fills the view) with the default 30° field of view.
/// The same seed gives the same views everywhere.
pub fn random_views(seed: u64, n: usize) -> Vec<View> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            let azimuth_deg = 360.0 * rng.next_f64();
            // Uniform on the sphere: sin(elevation) uniform in [-1, 1].
            let elevation_deg = (2.0 * rng.next_f64() - 1.0).asin().to_degrees();
            View {
                azimuth_deg,
                elevation_deg,
                zoom: 1.0,
                fov_y_deg: 30.0,
            }
        })
        .collect()
}

/// A camera in world coordinates, as other renderers take it (VTK's `vtkCamera`:
/// position, focal point, view up, vertical view angle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraExport {
    pub eye: [f64; 3],
    /// A point on the optical axis: the volume's centre projected onto it.
    pub target: [f64; 3],
    pub up: [f64; 3],
    /// Vertical field of view in degrees.
    pub fov_y_deg: f64,
    pub width: u32,
    pub height: u32,
}

/// The world-space camera volcast uses for `view`.
pub fn export_camera(
    volume: &Volume,
    view: &View,
    width: u32,
    height: u32,
) -> Result<CameraExport, VolcastError> {
    let cam = view.camera(volume, width, height)?;
    let fov_y_deg = match cam.projection() {
        Projection::Perspective { fov_y_deg } => fov_y_deg,
        Projection::Orthographic { .. } => {
            return Err(VolcastError::InvalidCamera(
                "benchmark views are perspective".into(),
            ))
        }
    };
    let to_c = volume.world_center() - cam.eye();
    let target = cam.eye() + cam.forward() * to_c.dot(cam.forward());
    Ok(CameraExport {
        eye: cam.eye().to_array(),
        target: target.to_array(),
        up: cam.up().to_array(),
        fov_y_deg,
        width,
        height,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use volcast::VoxelData;

    #[test]
    fn views_are_reproducible_from_the_seed() {
        let a = random_views(42, 24);
        let b = random_views(42, 24);
        assert_eq!(a, b);
        assert_eq!(a.len(), 24);
        assert_ne!(random_views(43, 24), a);
        // A prefix of a longer run is the shorter run.
        assert_eq!(random_views(42, 5), a[..5].to_vec());
        for v in &a {
            assert!((0.0..360.0).contains(&v.azimuth_deg));
            assert!((-90.0..=90.0).contains(&v.elevation_deg));
        }
    }

    #[test]
    fn splitmix_matches_its_published_sequence() {
        // First outputs of SplitMix64 seeded with 0 (Vigna's reference implementation).
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xe220_a839_7b1d_cdaf);
        assert_eq!(r.next_u64(), 0x6e78_9e6a_a1b9_65f4);
    }

    #[test]
    fn exported_camera_sees_the_centre_along_its_axis() {
        let v = Volume::new([8, 6, 4], VoxelData::U8(vec![0; 192].into())).unwrap();
        let view = random_views(7, 1)[0];
        let e = export_camera(&v, &view, 32, 32).unwrap();
        let cam = view.camera(&v, 32, 32).unwrap();
        // The target lies on the camera's forward axis...
        let d = [
            e.target[0] - e.eye[0],
            e.target[1] - e.eye[1],
            e.target[2] - e.eye[2],
        ];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let f = cam.forward().to_array();
        for i in 0..3 {
            assert!((d[i] / len - f[i]).abs() < 1e-12);
        }
        // ...and, for a centred orbit, is the volume's centre.
        let c = v.world_center().to_array();
        for (t, c) in e.target.iter().zip(c) {
            assert!((t - c).abs() < 1e-9);
        }
        let json = serde_json::to_value(&e).unwrap();
        for key in ["eye", "target", "up", "fov_y_deg", "width", "height"] {
            assert!(json.get(key).is_some(), "{key}");
        }
    }
}
