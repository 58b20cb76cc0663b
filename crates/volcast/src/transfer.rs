//! Transfer functions: piecewise-linear RGBA over the data value, baked to a table.
//!
//! JSON form (see the README):
//! `{"name": "...", "domain": "absolute" | "relative", "points": [[value, r, g, b, a], ...]}`.
//! With `"relative"`, values run from 0 to 1 over the volume's value range. Opacity `a` is
//! per unit step (one smallest voxel spacing); engines correct it for their step.

use serde::{Deserialize, Serialize};

use crate::VolcastError;

/// Entries of the baked table: fine enough that the table, linearly interpolated, follows
/// control points a sixteenth of a grey level apart on 8-bit data.
pub const LUT_SIZE: usize = 4096;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Domain {
    /// Control-point values are data values.
    #[default]
    Absolute,
    /// Control-point values run from 0 to 1 over the volume's value range.
    Relative,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransferFunction {
    #[serde(default)]
    pub name: String,
    #[serde(default)]
    pub domain: Domain,
    /// `[value, r, g, b, a]`, sorted by value; colours and opacity in [0, 1].
    pub points: Vec<[f64; 5]>,
}

/// A transfer function sampled at `LUT_SIZE` evenly spaced values over `[lo, hi]`.
#[derive(Debug, Clone, PartialEq)]
pub struct BakedLut {
    pub lo: f64,
    pub hi: f64,
    /// Straight (not premultiplied) RGBA.
    pub entries: Vec<[f64; 4]>,
}

impl TransferFunction {
    /// Builds and validates a transfer function from control points.
    pub fn new(
        name: &str,
        domain: Domain,
        points: Vec<[f64; 5]>,
    ) -> Result<TransferFunction, VolcastError> {
        let tf = TransferFunction {
            name: name.to_string(),
            domain,
            points,
        };
        tf.validate()?;
        Ok(tf)
    }

    /// Parses the JSON form and validates it.
    pub fn from_json(text: &str) -> Result<TransferFunction, VolcastError> {
        let tf: TransferFunction = serde_json::from_str(text)
            .map_err(|e| VolcastError::InvalidTransferFunction(e.to_string()))?;
        tf.validate()?;
        Ok(tf)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a transfer function always serialises")
    }

    fn validate(&self) -> Result<(), VolcastError> {
        let bad = |m: String| Err(VolcastError::InvalidTransferFunction(m));
        if self.points.is_empty() {
            return bad("it has no control points".into());
        }
        for (i, p) in self.points.iter().enumerate() {
            if p.iter().any(|v| !v.is_finite()) {
                return bad(format!("control point {i} has a non-finite number"));
            }
            if p[1..].iter().any(|v| !(0.0..=1.0).contains(v)) {
                return bad(format!(
                    "control point {i}: colour and opacity must lie in [0, 1]"
                ));
            }
            if i > 0 && p[0] < self.points[i - 1][0] {
                return bad(format!(
                    "control point {i}: values must not decrease ({} after {})",
                    p[0],
                    self.points[i - 1][0]
                ));
            }
        }
        Ok(())
    }

    /// The control points in data values for a volume whose values span `range`.
    fn absolute_points(&self, range: (f64, f64)) -> Vec<[f64; 5]> {
        match self.domain {
            Domain::Absolute => self.points.clone(),
            Domain::Relative => {
                let span = range.1 - range.0;
                self.points
                    .iter()
                    .map(|p| [range.0 + p[0] * span, p[1], p[2], p[3], p[4]])
                    .collect()
            }
        }
    }

    /// Evaluates the piecewise-linear function at `value` (constant beyond the ends).
    pub fn evaluate(&self, value: f64, range: (f64, f64)) -> [f64; 4] {
        evaluate_points(&self.absolute_points(range), value)
    }

    /// Bakes the function over the volume's value range.
    pub fn bake(&self, range: (f64, f64)) -> BakedLut {
        let pts = self.absolute_points(range);
        let lo = range.0;
        let hi = if range.1 > range.0 {
            range.1
        } else {
            range.0 + 1.0
        };
        let entries = (0..LUT_SIZE)
            .map(|i| {
                let v = lo + (hi - lo) * i as f64 / (LUT_SIZE - 1) as f64;
                evaluate_points(&pts, v)
            })
            .collect();
        BakedLut { lo, hi, entries }
    }
}

fn evaluate_points(pts: &[[f64; 5]], v: f64) -> [f64; 4] {
    let rgba = |p: &[f64; 5]| [p[1], p[2], p[3], p[4]];
    let first = &pts[0];
    let last = &pts[pts.len() - 1];
    if v <= first[0] {
        return rgba(first);
    }
    if v >= last[0] {
        return rgba(last);
    }
    // First point strictly above v; its predecessor is at or below.
    let i = pts.partition_point(|p| p[0] <= v);
    let (a, b) = (&pts[i - 1], &pts[i]);
    let w = (v - a[0]) / (b[0] - a[0]);
    let mut out = [0.0; 4];
    for c in 0..4 {
        out[c] = a[c + 1] + (b[c + 1] - a[c + 1]) * w;
    }
    out
}

impl BakedLut {
    /// Continuous table position of a data value, clamped to the table.
    #[inline]
    pub fn position(&self, value: f64) -> f64 {
        let x = (value - self.lo) * ((LUT_SIZE - 1) as f64 / (self.hi - self.lo));
        x.clamp(0.0, (LUT_SIZE - 1) as f64)
    }

    /// Linear interpolation of the table at a data value.
    pub fn lookup(&self, value: f64) -> [f64; 4] {
        lerp_entries(&self.entries, self.position(value))
    }
}

/// Linear interpolation between table entries at a continuous position.
#[inline]
pub fn lerp_entries(entries: &[[f64; 4]], x: f64) -> [f64; 4] {
    // `as usize` saturates below 0, so truncating gives floor's index for every x (NaN
    // too), without the libm call `floor` is on the baseline x86-64 target.
    let i = (x as usize).min(entries.len() - 1);
    let j = (i + 1).min(entries.len() - 1);
    let w = x - i as f64;
    let (a, b) = (entries[i], entries[j]);
    [
        a[0] + (b[0] - a[0]) * w,
        a[1] + (b[1] - a[1]) * w,
        a[2] + (b[2] - a[2]) * w,
        a[3] + (b[3] - a[3]) * w,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluates_between_and_beyond_points() {
        let tf = TransferFunction::new(
            "t",
            Domain::Absolute,
            vec![[10.0, 0.0, 0.0, 0.0, 0.0], [20.0, 1.0, 0.5, 0.0, 1.0]],
        )
        .unwrap();
        assert_eq!(tf.evaluate(0.0, (0.0, 255.0)), [0.0; 4]);
        assert_eq!(tf.evaluate(15.0, (0.0, 255.0)), [0.5, 0.25, 0.0, 0.5]);
        assert_eq!(tf.evaluate(99.0, (0.0, 255.0)), [1.0, 0.5, 0.0, 1.0]);
    }

    #[test]
    fn relative_domain_follows_the_value_range() {
        let tf = TransferFunction::new(
            "ramp",
            Domain::Relative,
            vec![[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0, 1.0]],
        )
        .unwrap();
        let v = tf.evaluate(-500.0, (-1000.0, 1000.0));
        assert!((v[3] - 0.25).abs() < 1e-12);
    }

    #[test]
    fn json_round_trips_and_rejects_nonsense() {
        let tf =
            TransferFunction::from_json(r#"{"name":"x","points":[[0,0,0,0,0],[255,1,1,1,0.5]]}"#)
                .unwrap();
        assert_eq!(TransferFunction::from_json(&tf.to_json()).unwrap(), tf);
        assert!(TransferFunction::from_json(r#"{"points":[]}"#).is_err());
        assert!(TransferFunction::from_json(r#"{"points":[[0,2,0,0,0]]}"#).is_err());
        assert!(TransferFunction::from_json(r#"{"points":[[5,0,0,0,0],[1,0,0,0,0]]}"#).is_err());
        assert!(TransferFunction::from_json("not json").is_err());
    }

    #[test]
    fn baked_table_matches_the_function_at_its_samples() {
        let tf = TransferFunction::new(
            "t",
            Domain::Absolute,
            vec![[0.0, 0.0, 0.0, 0.0, 0.0], [100.0, 1.0, 1.0, 1.0, 1.0]],
        )
        .unwrap();
        let lut = tf.bake((0.0, 255.0));
        for v in [0.0, 17.3, 99.0, 200.0] {
            let a = lut.lookup(v)[3];
            let b = tf.evaluate(v, (0.0, 255.0))[3];
            assert!((a - b).abs() < 1e-3, "{v}: {a} vs {b}");
        }
    }
}
