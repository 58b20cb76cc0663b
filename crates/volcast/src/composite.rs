//! Front-to-back compositing of premultiplied samples.

/// The accumulated colour (premultiplied) and opacity of a ray.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Accumulator {
    pub rgb: [f64; 3],
    pub alpha: f64,
}

impl Accumulator {
    /// Adds a sample of straight colour `rgb` and opacity `alpha` behind what is there.
    #[inline]
    pub fn add(&mut self, rgb: [f64; 3], alpha: f64) {
        let w = (1.0 - self.alpha) * alpha;
        self.rgb[0] += w * rgb[0];
        self.rgb[1] += w * rgb[1];
        self.rgb[2] += w * rgb[2];
        self.alpha += w;
    }

    pub fn to_rgba(self) -> [f32; 4] {
        [
            self.rgb[0] as f32,
            self.rgb[1] as f32,
            self.rgb[2] as f32,
            self.alpha as f32,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_known_layers() {
        // Red at 50% in front of blue at 50%: red 0.5, blue 0.25, opacity 0.75.
        let mut acc = Accumulator::default();
        acc.add([1.0, 0.0, 0.0], 0.5);
        acc.add([0.0, 0.0, 1.0], 0.5);
        assert_eq!(acc.rgb, [0.5, 0.0, 0.25]);
        assert_eq!(acc.alpha, 0.75);
        // An opaque layer hides everything behind it.
        let mut acc = Accumulator::default();
        acc.add([0.2, 0.4, 0.6], 1.0);
        acc.add([1.0, 1.0, 1.0], 1.0);
        assert_eq!(acc.rgb, [0.2, 0.4, 0.6]);
        assert_eq!(acc.alpha, 1.0);
    }
}
