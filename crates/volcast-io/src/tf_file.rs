//! Transfer functions from the command line: a preset name or a JSON file.

use std::path::Path;

use volcast::{presets, TransferFunction};

use crate::IoError;

/// `spec` is a preset name (see `volcast tf list`) or a path to a `.json` file.
pub fn load_transfer_function(spec: &str) -> Result<TransferFunction, IoError> {
    let path = Path::new(spec);
    let looks_like_file = spec.ends_with(".json") || spec.contains('/') || path.exists();
    if !looks_like_file {
        return presets::preset(spec).map_err(|e| IoError::invalid(spec, e.to_string()));
    }
    let meta = std::fs::metadata(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => IoError::NotFound(path.to_path_buf()),
        _ => IoError::os(path, e),
    })?;
    if meta.len() > 16 << 20 {
        return Err(IoError::invalid(
            path,
            "transfer-function file is larger than 16 MiB",
        ));
    }
    let text = std::fs::read_to_string(path).map_err(|e| IoError::os(path, e))?;
    parse_transfer_function(path, &text)
}

/// Parses volcast's own JSON form or a ParaView colour map / transfer function export.
pub fn parse_transfer_function(path: &Path, text: &str) -> Result<TransferFunction, IoError> {
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| IoError::invalid(path, format!("not valid JSON: {e}")))?;
    let paraview = value.is_array() || value.get("RGBPoints").is_some();
    if paraview {
        from_paraview(path, &value)
    } else {
        TransferFunction::from_json(text).map_err(|e| IoError::invalid(path, e.to_string()))
    }
}

fn numbers(path: &Path, v: &serde_json::Value, key: &str) -> Result<Option<Vec<f64>>, IoError> {
    match v.get(key) {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(serde_json::Value::Array(a)) => a
            .iter()
            .map(|x| x.as_f64())
            .collect::<Option<Vec<f64>>>()
            .map(Some)
            .ok_or_else(|| {
                IoError::invalid(
                    path,
                    format!("ParaView {key} holds something other than numbers"),
                )
            }),
        Some(_) => Err(IoError::invalid(
            path,
            format!("ParaView {key} is not an array"),
        )),
    }
}

/// Piecewise-linear interpolation in sorted `(x, y...)` nodes; constant beyond the ends.
fn interp<const N: usize>(nodes: &[(f64, [f64; N])], x: f64) -> [f64; N] {
    if x <= nodes[0].0 {
        return nodes[0].1;
    }
    for w in nodes.windows(2) {
        let ((x0, a), (x1, b)) = (w[0], w[1]);
        if x <= x1 {
            let t = if x1 > x0 { (x - x0) / (x1 - x0) } else { 1.0 };
            let mut out = [0.0; N];
            for i in 0..N {
                out[i] = a[i] + t * (b[i] - a[i]);
            }
            return out;
        }
    }
    nodes[nodes.len() - 1].1
}

/// ParaView's JSON export (`File > Export` of a colour map or "Save as preset"): an array of
/// presets (the first is used) or one object, with `RGBPoints` `[x, r, g, b, ...]` and
/// optionally `Points` `[x, opacity, midpoint, sharpness, ...]`. Colour and opacity nodes
/// are merged at the union of their positions (Domain::Absolute); colours interpolate
/// linearly in RGB. Without `Points` the opacity ramps linearly from 0 to 1 over the
/// colour range. Midpoint/sharpness other than 0.5/0 are not modelled.
pub fn from_paraview(path: &Path, value: &serde_json::Value) -> Result<TransferFunction, IoError> {
    let preset = match value {
        serde_json::Value::Array(a) => {
            a.iter()
                .find(|p| p.get("RGBPoints").is_some())
                .ok_or_else(|| {
                    IoError::invalid(path, "ParaView preset list has no entry with RGBPoints")
                })?
        }
        v => v,
    };
    let rgb = numbers(path, preset, "RGBPoints")?
        .ok_or_else(|| IoError::invalid(path, "ParaView preset has no RGBPoints"))?;
    if rgb.is_empty() || rgb.len() % 4 != 0 {
        return Err(IoError::invalid(
            path,
            format!(
                "ParaView RGBPoints has {} numbers, not a positive multiple of 4",
                rgb.len()
            ),
        ));
    }
    let mut colours: Vec<(f64, [f64; 3])> = rgb
        .chunks_exact(4)
        .map(|c| (c[0], [c[1], c[2], c[3]]))
        .collect();
    colours.sort_by(|a, b| a.0.total_cmp(&b.0));
    let opacity: Vec<(f64, [f64; 1])> = match numbers(path, preset, "Points")? {
        Some(p) => {
            if p.is_empty() || p.len() % 4 != 0 {
                return Err(IoError::invalid(
                    path,
                    format!("ParaView Points has {} numbers, not a positive multiple of 4 (x, opacity, midpoint, sharpness)", p.len()),
                ));
            }
            let mut o: Vec<(f64, [f64; 1])> = p.chunks_exact(4).map(|c| (c[0], [c[1]])).collect();
            o.sort_by(|a, b| a.0.total_cmp(&b.0));
            o
        }
        None => {
            let (lo, hi) = (colours[0].0, colours[colours.len() - 1].0);
            vec![(lo, [0.0]), (hi, [1.0])]
        }
    };
    let mut xs: Vec<f64> = colours
        .iter()
        .map(|c| c.0)
        .chain(opacity.iter().map(|o| o.0))
        .collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let points: Vec<[f64; 5]> = xs
        .iter()
        .map(|&x| {
            let c = interp(&colours, x);
            let a = interp(&opacity, x)[0];
            [x, c[0], c[1], c[2], a]
        })
        .collect();
    let name = preset
        .get("Name")
        .and_then(|n| n.as_str())
        .unwrap_or("ParaView");
    TransferFunction::new(name, volcast::transfer::Domain::Absolute, points)
        .map_err(|e| IoError::invalid(path, format!("ParaView transfer function: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-written ParaView export ("Export" of a colour map with its opacity).
    const PARAVIEW: &str = r#"[
      {
        "ColorSpace" : "RGB",
        "Name" : "CT bone",
        "NanColor" : [1, 1, 0],
        "Points" : [ 0, 0, 0.5, 0, 100, 0.2, 0.5, 0, 200, 1, 0.5, 0 ],
        "RGBPoints" : [ 0, 0, 0, 0,  50, 1, 0, 0,  200, 1, 1, 1 ]
      }
    ]"#;

    #[test]
    fn paraview_colour_and_opacity_nodes_merge() {
        let tf = parse_transfer_function(Path::new("bone.json"), PARAVIEW).unwrap();
        assert_eq!(tf.name, "CT bone");
        assert_eq!(tf.domain, volcast::transfer::Domain::Absolute);
        let want = [
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [50.0, 1.0, 0.0, 0.0, 0.1],
            [100.0, 1.0, 1.0 / 3.0, 1.0 / 3.0, 0.2],
            [200.0, 1.0, 1.0, 1.0, 1.0],
        ];
        assert_eq!(tf.points.len(), want.len());
        for (p, w) in tf.points.iter().zip(want.iter()) {
            for (a, b) in p.iter().zip(w.iter()) {
                assert!((a - b).abs() < 1e-12, "{p:?} vs {w:?}");
            }
        }
        // Evaluates like the merged nodes.
        let c = tf.evaluate(150.0, (0.0, 255.0));
        assert!((c[3] - 0.6).abs() < 1e-9, "{c:?}");
    }

    #[test]
    fn paraview_without_opacity_ramps_and_bad_points_are_named() {
        let tf = parse_transfer_function(
            Path::new("c.json"),
            r#"{"RGBPoints": [10, 0, 0, 1, 20, 1, 0, 0]}"#,
        )
        .unwrap();
        assert_eq!(
            tf.points,
            vec![[10.0, 0.0, 0.0, 1.0, 0.0], [20.0, 1.0, 0.0, 0.0, 1.0]]
        );
        let e = parse_transfer_function(Path::new("bad.json"), r#"{"RGBPoints": [1, 2, 3]}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.json") && e.contains("multiple of 4"), "{e}");
        let e = parse_transfer_function(Path::new("bad.json"), "[{\"Name\": 1}]")
            .unwrap_err()
            .to_string();
        assert!(e.contains("RGBPoints"), "{e}");
        // volcast's own form still parses.
        let own =
            r#"{"name": "x", "domain": "relative", "points": [[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]]}"#;
        assert_eq!(
            parse_transfer_function(Path::new("o.json"), own)
                .unwrap()
                .name,
            "x"
        );
    }
}
