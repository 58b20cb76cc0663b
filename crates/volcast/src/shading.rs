//! Blinn–Phong shading with a head light (the light sits at the eye).

use crate::math::Vec3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    pub ambient: f64,
    pub diffuse: f64,
    pub specular: f64,
    pub shininess: f64,
}

impl Default for Lighting {
    fn default() -> Lighting {
        Lighting {
            ambient: 0.3,
            diffuse: 0.7,
            specular: 0.3,
            shininess: 24.0,
        }
    }
}

/// Gradients shorter than this are treated as "no surface": the sample is lit as if it
/// faced the light, without a highlight.
pub const MIN_GRADIENT: f64 = 1e-6;

impl Lighting {
    /// Shades a straight colour given the field's gradient and the direction towards the
    /// eye (unit). Two-sided: the gradient's sign does not matter. With a head light the
    /// half vector equals the view direction.
    pub fn shade(&self, rgb: [f64; 3], gradient: Vec3, to_eye: Vec3) -> [f64; 3] {
        let len = gradient.length();
        let (diff, spec) = if len > MIN_GRADIENT {
            let c = (gradient.dot(to_eye) / len).abs();
            (c, c.powf(self.shininess))
        } else {
            (1.0, 0.0)
        };
        let k = self.ambient + self.diffuse * diff;
        let s = self.specular * spec;
        [rgb[0] * k + s, rgb[1] * k + s, rgb[2] * k + s]
    }
}
