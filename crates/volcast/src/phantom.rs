//! Built-in volumes, so volcast renders something with no data file:
//! `builtin:shepp-logan[:N]` and `builtin:marschner-lobb[:N]`.

use crate::volume::{Volume, VoxelData};
use crate::VolcastError;

/// Largest side a built-in volume may be generated at.
pub const MAX_BUILTIN_SIZE: usize = 1024;

/// One ellipsoid of the 3-D Shepp–Logan phantom: additive density, centre, semi-axes,
/// rotation about z in degrees.
struct Ellipsoid {
    density: f64,
    center: [f64; 3],
    axes: [f64; 3],
    phi_deg: f64,
}

/// The "modified" (higher contrast) 3-D Shepp–Logan table of Toft / Kak & Slaney,
/// with the rotation about z only.
const SHEPP_LOGAN: [Ellipsoid; 10] = [
    Ellipsoid {
        density: 1.0,
        center: [0.0, 0.0, 0.0],
        axes: [0.69, 0.92, 0.81],
        phi_deg: 0.0,
    },
    Ellipsoid {
        density: -0.8,
        center: [0.0, -0.0184, 0.0],
        axes: [0.6624, 0.874, 0.78],
        phi_deg: 0.0,
    },
    Ellipsoid {
        density: -0.2,
        center: [0.22, 0.0, 0.0],
        axes: [0.11, 0.31, 0.22],
        phi_deg: -18.0,
    },
    Ellipsoid {
        density: -0.2,
        center: [-0.22, 0.0, 0.0],
        axes: [0.16, 0.41, 0.28],
        phi_deg: 18.0,
    },
    Ellipsoid {
        density: 0.1,
        center: [0.0, 0.35, -0.15],
        axes: [0.21, 0.25, 0.41],
        phi_deg: 0.0,
    },
    Ellipsoid {
        density: 0.1,
        center: [0.0, 0.1, 0.25],
        axes: [0.046, 0.046, 0.05],
        phi_deg: 0.0,
    },
    Ellipsoid {
        density: 0.1,
        center: [0.0, -0.1, 0.25],
        axes: [0.046, 0.046, 0.05],
        phi_deg: 0.0,
    },
    Ellipsoid {
        density: 0.1,
        center: [-0.08, -0.605, 0.0],
        axes: [0.046, 0.023, 0.05],
        phi_deg: 0.0,
    },
    Ellipsoid {
        density: 0.1,
        center: [0.0, -0.606, 0.0],
        axes: [0.023, 0.023, 0.02],
        phi_deg: 0.0,
    },
    Ellipsoid {
        density: 0.1,
        center: [0.06, -0.605, 0.0],
        axes: [0.023, 0.046, 0.02],
        phi_deg: 0.0,
    },
];

/// Coordinate in [-1, 1] of voxel centre `i` of `n`.
fn unit_coord(i: usize, n: usize) -> f64 {
    (2 * i + 1) as f64 / n as f64 - 1.0
}

/// Density of the phantom at a point of the unit cube.
fn shepp_logan_density(p: [f64; 3]) -> f64 {
    let mut d = 0.0;
    for e in &SHEPP_LOGAN {
        let (s, c) = e.phi_deg.to_radians().sin_cos();
        let x = p[0] - e.center[0];
        let y = p[1] - e.center[1];
        let z = p[2] - e.center[2];
        let (xr, yr) = (c * x + s * y, -s * x + c * y);
        let q = (xr / e.axes[0]).powi(2) + (yr / e.axes[1]).powi(2) + (z / e.axes[2]).powi(2);
        if q <= 1.0 {
            d += e.density;
        }
    }
    d
}

/// The 3-D Shepp–Logan head phantom at `n³`, densities scaled to 0–255 (skull 255,
/// brain 51, small features 76). Each voxel averages 2×2×2 point samples, so edges carry
/// partial-volume values as a scanner's would, instead of aliasing stair steps.
pub fn shepp_logan(n: usize) -> Volume {
    let h = 0.5 / n as f64; // a quarter voxel in unit coordinates
    let mut data = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = [unit_coord(i, n), unit_coord(j, n), unit_coord(k, n)];
                let mut sum = 0.0;
                for o in 0..8 {
                    let off = |bit: usize| if o & bit != 0 { h } else { -h };
                    sum += shepp_logan_density([p[0] + off(1), p[1] + off(2), p[2] + off(4)])
                        .clamp(0.0, 1.0);
                }
                data.push((sum / 8.0 * 255.0).round() as u8);
            }
        }
    }
    Volume::new([n, n, n], VoxelData::U8(data.into())).expect("dims match data")
}

/// The Marschner–Lobb test signal (fM = 6, α = 0.25) at `n³` in float, values in [0, 1].
pub fn marschner_lobb(n: usize) -> Volume {
    use std::f64::consts::PI;
    let (fm, alpha) = (6.0, 0.25);
    let mut data = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let (x, y, z) = (unit_coord(i, n), unit_coord(j, n), unit_coord(k, n));
                let r = (x * x + y * y).sqrt();
                let rho_r = (2.0 * PI * fm * (PI * r / 2.0).cos()).cos();
                let v =
                    (1.0 - (PI * z / 2.0).sin() + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha));
                data.push(v as f32);
            }
        }
    }
    Volume::new([n, n, n], VoxelData::F32(data.into())).expect("dims match data")
}

/// Resolves `builtin:NAME[:SIZE]`.
pub fn builtin(spec: &str) -> Result<Volume, VolcastError> {
    let rest = spec
        .strip_prefix("builtin:")
        .ok_or_else(|| VolcastError::UnknownBuiltin(spec.to_string()))?;
    let mut parts = rest.splitn(2, ':');
    let name = parts.next().unwrap_or("");
    let size = match parts.next() {
        None => 128,
        Some(s) => s
            .parse::<usize>()
            .ok()
            .filter(|n| (2..=MAX_BUILTIN_SIZE).contains(n))
            .ok_or_else(|| {
                VolcastError::UnknownBuiltin(format!(
                    "{spec}: size must be a number from 2 to {MAX_BUILTIN_SIZE}"
                ))
            })?,
    };
    match name {
        "shepp-logan" => Ok(shepp_logan(size)),
        "marschner-lobb" => Ok(marschner_lobb(size)),
        _ => Err(VolcastError::UnknownBuiltin(spec.to_string())),
    }
}

/// Names of the built-in volumes, for help texts.
pub const BUILTIN_NAMES: [&str; 2] = ["builtin:shepp-logan", "builtin:marschner-lobb"];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shepp_logan_has_skull_brain_and_air() {
        let v = shepp_logan(64);
        assert_eq!(v.dims(), [64, 64, 64]);
        // Centre lies in brain matter between the ventricles (1 - 0.8 = 0.2 → 51).
        assert_eq!(v.value(32, 22, 32), 51.0);
        // Corner is air, and the skull (1.0) exists on the outer shell.
        assert_eq!(v.value(0, 0, 0), 0.0);
        assert_eq!(v.value(53, 32, 32), 255.0);
    }

    #[test]
    fn marschner_lobb_matches_its_formula() {
        let v = marschner_lobb(41);
        // Centre voxel: x = y = z = 0 → (1 - 0 + 0.25 (1 + cos(12π))) / 2.5 = 0.6.
        assert!((v.value(20, 20, 20) - 0.6).abs() < 1e-6);
        let (lo, hi) = v.value_range();
        assert!(lo >= 0.0 && hi <= 1.0);
    }

    #[test]
    fn builtin_names_parse() {
        assert_eq!(builtin("builtin:shepp-logan:16").unwrap().dims(), [16; 3]);
        assert_eq!(builtin("builtin:marschner-lobb").unwrap().dims(), [128; 3]);
        assert!(builtin("builtin:nope").is_err());
        assert!(builtin("builtin:shepp-logan:0").is_err());
        assert!(builtin("builtin:shepp-logan:99999").is_err());
    }
}
