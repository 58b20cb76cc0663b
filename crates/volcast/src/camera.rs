//! Pinhole and orthographic cameras, in world space, with an image size.
//!
//! Pixel (0, 0) is the top-left pixel; rays pass through pixel centres.

use crate::math::Vec3;
use crate::volume::Volume;
use crate::VolcastError;

/// Largest image side accepted, a guard against absurd requests.
pub const MAX_IMAGE_SIDE: u32 = 16384;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Projection {
    /// Vertical field of view in degrees.
    Perspective { fov_y_deg: f64 },
    /// Height of the view in world units.
    Orthographic { view_height: f64 },
}

/// A ray with an origin and a unit direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    projection: Projection,
    width: u32,
    height: u32,
}

/// Where to look from, relative to a volume: angles in degrees, `zoom` 1 fits the volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orbit {
    pub azimuth_deg: f64,
    pub elevation_deg: f64,
    pub zoom: f64,
    pub orthographic: bool,
    pub fov_y_deg: f64,
    /// Shift of the view centre in units of the view height (x right, y up).
    pub pan: [f64; 2],
}

impl Default for Orbit {
    fn default() -> Orbit {
        Orbit {
            azimuth_deg: 0.0,
            elevation_deg: 0.0,
            zoom: 1.0,
            orthographic: false,
            fov_y_deg: 30.0,
            pan: [0.0, 0.0],
        }
    }
}

fn check_size(width: u32, height: u32) -> Result<(), VolcastError> {
    if width == 0 || height == 0 || width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(VolcastError::InvalidCamera(format!(
            "image size {width}x{height} must be between 1 and {MAX_IMAGE_SIDE} on each side"
        )));
    }
    Ok(())
}

impl Camera {
    /// A camera at `eye` looking at `target`, with `up` giving the screen's vertical.
    pub fn look_at(
        eye: Vec3,
        target: Vec3,
        up: Vec3,
        projection: Projection,
        width: u32,
        height: u32,
    ) -> Result<Camera, VolcastError> {
        check_size(width, height)?;
        if !eye.is_finite() || !target.is_finite() || !up.is_finite() {
            return Err(VolcastError::InvalidCamera(
                "eye, target and up must be finite".into(),
            ));
        }
        match projection {
            Projection::Perspective { fov_y_deg } => {
                if !(fov_y_deg.is_finite() && fov_y_deg > 0.0 && fov_y_deg < 179.0) {
                    return Err(VolcastError::InvalidCamera(format!(
                        "field of view {fov_y_deg} must be between 0 and 179 degrees"
                    )));
                }
            }
            Projection::Orthographic { view_height } => {
                if !(view_height.is_finite() && view_height > 0.0) {
                    return Err(VolcastError::InvalidCamera(format!(
                        "orthographic view height {view_height} must be finite and positive"
                    )));
                }
            }
        }
        let f = target - eye;
        if f.length() < 1e-12 {
            return Err(VolcastError::InvalidCamera(
                "eye and target coincide".into(),
            ));
        }
        let forward = f.normalized();
        let r = forward.cross(up);
        if r.length() < 1e-9 {
            return Err(VolcastError::InvalidCamera(
                "up is parallel to the viewing direction".into(),
            ));
        }
        let right = r.normalized();
        let up = right.cross(forward);
        Ok(Camera {
            eye,
            forward,
            right,
            up,
            projection,
            width,
            height,
        })
    }

    /// A camera orbiting the volume's centre. Azimuth 0, elevation 0 looks from −y towards
    /// +y with +z up (an anterior view of an LPS-oriented patient); azimuth turns about z,
    /// elevation raises the eye towards +z. Zoom 1 fits the volume's bounding sphere.
    pub fn orbit(
        volume: &Volume,
        orbit: &Orbit,
        width: u32,
        height: u32,
    ) -> Result<Camera, VolcastError> {
        let Orbit {
            azimuth_deg,
            elevation_deg,
            zoom,
            orthographic,
            fov_y_deg,
            pan,
        } = *orbit;
        for (name, v) in [
            ("azimuth", azimuth_deg),
            ("elevation", elevation_deg),
            ("zoom", zoom),
            ("fov", fov_y_deg),
            ("pan x", pan[0]),
            ("pan y", pan[1]),
        ] {
            if !v.is_finite() {
                return Err(VolcastError::InvalidCamera(format!("{name} is {v}")));
            }
        }
        if zoom <= 0.0 || zoom > 1e6 {
            return Err(VolcastError::InvalidCamera(format!(
                "zoom {zoom} must be positive and at most 1e6"
            )));
        }
        let (az, el) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
        let out = Vec3::new(az.sin() * el.cos(), -az.cos() * el.cos(), el.sin());
        let up = Vec3::new(-az.sin() * el.sin(), az.cos() * el.sin(), el.cos());
        let radius = volume.bounding_radius().max(1e-9);
        let center = volume.world_center();
        let (distance, projection, view_height) = if orthographic {
            let h = 2.0 * radius / zoom;
            (3.0 * radius, Projection::Orthographic { view_height: h }, h)
        } else {
            let half = (fov_y_deg.clamp(1e-3, 178.0) * 0.5).to_radians();
            let d = radius / half.sin() / zoom;
            (
                d,
                Projection::Perspective { fov_y_deg },
                2.0 * d * half.tan(),
            )
        };
        let right = out.cross(up) * -1.0;
        let target = center + right * (pan[0] * view_height) + up * (pan[1] * view_height);
        Camera::look_at(
            target + out * distance,
            target,
            up,
            projection,
            width,
            height,
        )
    }

    pub fn eye(&self) -> Vec3 {
        self.eye
    }
    pub fn forward(&self) -> Vec3 {
        self.forward
    }
    pub fn right(&self) -> Vec3 {
        self.right
    }
    pub fn up(&self) -> Vec3 {
        self.up
    }
    pub fn projection(&self) -> Projection {
        self.projection
    }
    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The same camera with another image size (the view itself unchanged).
    pub fn with_size(&self, width: u32, height: u32) -> Result<Camera, VolcastError> {
        check_size(width, height)?;
        Ok(Camera {
            width,
            height,
            ..self.clone()
        })
    }

    /// The ray through continuous image coordinates (x right, y down, in pixels);
    /// pixel (i, j) has its centre at (i + 0.5, j + 0.5).
    pub fn ray_at(&self, x: f64, y: f64) -> Ray {
        let (w, h) = (self.width as f64, self.height as f64);
        let aspect = w / h;
        let sx = 2.0 * x / w - 1.0;
        let sy = 1.0 - 2.0 * y / h;
        match self.projection {
            Projection::Perspective { fov_y_deg } => {
                let t = (fov_y_deg * 0.5).to_radians().tan();
                let d = self.forward + self.right * (sx * t * aspect) + self.up * (sy * t);
                Ray {
                    origin: self.eye,
                    dir: d.normalized(),
                }
            }
            Projection::Orthographic { view_height } => {
                let half = view_height * 0.5;
                Ray {
                    origin: self.eye + self.right * (sx * half * aspect) + self.up * (sy * half),
                    dir: self.forward,
                }
            }
        }
    }

    /// The ray through the centre of pixel (px, py).
    pub fn pixel_ray(&self, px: u32, py: u32) -> Ray {
        self.ray_at(px as f64 + 0.5, py as f64 + 0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::{Volume, VoxelData};

    fn cube() -> Volume {
        Volume::new([8, 8, 8], VoxelData::U8(vec![0; 512].into())).unwrap()
    }

    #[test]
    fn centre_pixel_ray_hits_the_target() {
        let v = cube();
        for ortho in [false, true] {
            let orbit = Orbit {
                azimuth_deg: 30.0,
                elevation_deg: 20.0,
                orthographic: ortho,
                ..Orbit::default()
            };
            // Odd size: the middle pixel's centre is the image centre.
            let cam = Camera::orbit(&v, &orbit, 33, 21).unwrap();
            let ray = cam.pixel_ray(16, 10);
            let c = v.world_center();
            let to_c = c - ray.origin;
            let off = to_c - ray.dir * to_c.dot(ray.dir);
            assert!(off.length() < 1e-9, "{ortho}: {off:?}");
        }
    }

    #[test]
    fn pixel_rays_cross_the_image_plane_at_pixel_centres() {
        let cam = Camera::look_at(
            Vec3::new(0.0, -10.0, 0.0),
            Vec3::ZERO,
            Vec3::new(0.0, 0.0, 1.0),
            Projection::Perspective { fov_y_deg: 90.0 },
            4,
            2,
        )
        .unwrap();
        // Image plane at distance 1: it spans x in [-2, 2] (aspect 2) and z in [-1, 1].
        // Pixel (0, 0) centre is at x = -1.5, z = +0.5; pixel (3, 1) at x = 1.5, z = -0.5.
        for (px, py, x, z) in [(0, 0, -1.5, 0.5), (3, 1, 1.5, -0.5), (1, 0, -0.5, 0.5)] {
            let r = cam.pixel_ray(px, py);
            let p = r.origin + r.dir * (1.0 / r.dir.y);
            assert!((p.x - x).abs() < 1e-12 && (p.z - z).abs() < 1e-12, "{p:?}");
        }
        let ortho = Camera::look_at(
            Vec3::new(0.0, -10.0, 0.0),
            Vec3::ZERO,
            Vec3::new(0.0, 0.0, 1.0),
            Projection::Orthographic { view_height: 2.0 },
            4,
            2,
        )
        .unwrap();
        let r = ortho.pixel_ray(3, 1);
        assert!((r.origin.x - 1.5).abs() < 1e-12 && (r.origin.z + 0.5).abs() < 1e-12);
        assert_eq!(r.dir, Vec3::new(0.0, 1.0, 0.0));
    }

    #[test]
    fn bad_parameters_are_refused() {
        let v = cube();
        let nan = Orbit {
            azimuth_deg: f64::NAN,
            ..Orbit::default()
        };
        assert!(Camera::orbit(&v, &nan, 10, 10).is_err());
        assert!(Camera::orbit(&v, &Orbit::default(), 0, 10).is_err());
        assert!(Camera::orbit(&v, &Orbit::default(), 100_000, 10).is_err());
        let z = Orbit {
            zoom: 0.0,
            ..Orbit::default()
        };
        assert!(Camera::orbit(&v, &z, 10, 10).is_err());
    }
}
