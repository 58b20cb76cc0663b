//! The paper's Proposition 1: when may the producer traverse only every k-th ray?
//!
//! Orthographic: rays stay k pixels apart, so a leaf cannot slip between two traversed
//! rays while `k` is below the leaf's projected extent in pixels. Perspective: rays k
//! apart on the image plane diverge to at most 2k inside the volume as long as the eye is
//! farther from the image plane than the image plane from the far end of the volume, so
//! `k` must be at most half the projected extent. The image plane here is the plane
//! through the volume's centre perpendicular to the view (where zoom 1 fits the volume);
//! the leaf's extent is its side (the narrowest its projection can be).

use crate::camera::{Camera, Projection};
use crate::volume::Volume;

/// The k a frame may use, and whether the requested one had to be reduced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KChoice {
    pub k: u32,
    pub fallback: bool,
    /// Whether the condition holds for the requested k (whatever the policy did).
    pub holds: bool,
    /// The leaf's projected extent in pixels on the image plane.
    pub leaf_pixels: f64,
    /// Perspective only: eye-to-image-plane over image-plane-to-far-volume distance
    /// (the condition needs it above 1); infinite for orthographic views.
    pub distance_ratio: f64,
}

/// Largest `k ≤ requested` the condition allows (1 = per-ray traversal).
pub fn choose_k(volume: &Volume, camera: &Camera, leaf_size: usize, requested: u32) -> KChoice {
    let side = leaf_size as f64
        * volume
            .spacing()
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
    let h = camera.height() as f64;
    let (leaf_pixels, ratio, limit) = match camera.projection() {
        Projection::Orthographic { view_height } => {
            let px = side / (view_height / h);
            // k < extent.
            let lim = if px.fract() == 0.0 {
                px - 1.0
            } else {
                px.floor()
            };
            (px, f64::INFINITY, lim)
        }
        Projection::Perspective { fov_y_deg } => {
            let centre = volume.world_center();
            let f = camera.forward();
            let dist_e = (centre - camera.eye()).dot(f);
            let (lo, hi) = volume.model_bounds();
            let mut dist_v = f64::NEG_INFINITY;
            for c in 0..8 {
                let m = crate::math::Vec3::new(
                    if c & 1 == 0 { lo.x } else { hi.x },
                    if c & 2 == 0 { lo.y } else { hi.y },
                    if c & 4 == 0 { lo.z } else { hi.z },
                );
                dist_v = dist_v.max((volume.model_to_world(m) - centre).dot(f));
            }
            let ratio = if dist_v > 0.0 {
                dist_e / dist_v
            } else {
                f64::INFINITY
            };
            if dist_e <= 0.0 {
                (0.0, ratio, 1.0)
            } else {
                let pixel = 2.0 * dist_e * (fov_y_deg * 0.5).to_radians().tan() / h;
                let px = side / pixel;
                let lim = if ratio > 1.0 { (px * 0.5).floor() } else { 1.0 };
                (px, ratio, lim)
            }
        }
    };
    let lim = if limit.is_finite() {
        limit.max(1.0)
    } else {
        1.0
    };
    let mut k = requested.min(lim.min(u32::MAX as f64) as u32).max(1);
    if k < 2 {
        k = 1;
    }
    KChoice {
        k,
        fallback: k < requested,
        holds: k >= requested,
        leaf_pixels,
        distance_ratio: ratio,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Orbit;
    use crate::volume::VoxelData;

    #[test]
    fn orthographic_limit_follows_the_pixel_size() {
        let v = Volume::new([64, 64, 64], VoxelData::U8(vec![0; 64 * 64 * 64].into())).unwrap();
        // View height 2r/zoom; r = sqrt(3)·32. At 256 px and zoom 2: pixel = r/256.
        let o = Orbit {
            orthographic: true,
            zoom: 2.0,
            ..Orbit::default()
        };
        let cam = Camera::orbit(&v, &o, 256, 256).unwrap();
        let c = choose_k(&v, &cam, 8, 8);
        let r = 3f64.sqrt() * 32.0;
        assert!((c.leaf_pixels - 8.0 / (r / 256.0)).abs() < 1e-9);
        assert_eq!(c.k, 8);
        assert!(!c.fallback);
        // Zoomed far out: falls back.
        let far = Camera::orbit(&v, &Orbit { zoom: 0.1, ..o }, 256, 256).unwrap();
        let c = choose_k(&v, &far, 8, 8);
        assert!(c.fallback && c.k < 8);
    }

    #[test]
    fn perspective_close_up_falls_back_to_per_ray() {
        let v = Volume::new([64, 64, 64], VoxelData::U8(vec![0; 64 * 64 * 64].into())).unwrap();
        let near = Camera::orbit(
            &v,
            &Orbit {
                zoom: 8.0,
                ..Orbit::default()
            },
            64,
            64,
        )
        .unwrap();
        let c = choose_k(&v, &near, 8, 8);
        assert!(c.distance_ratio <= 1.0, "{c:?}");
        assert_eq!(c.k, 1);
        assert!(c.fallback);
    }
}
