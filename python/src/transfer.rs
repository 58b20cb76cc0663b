//! `volcast.TransferFunction`: piecewise-linear RGBA over the data value.

use std::path::Path;

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use volcast::transfer::Domain;
use volcast::{presets as core_presets, TransferFunction};

use crate::errors;

/// A transfer function: control points `(value, r, g, b, a)`, colours and opacity in
/// [0, 1], opacity per unit step (one smallest voxel spacing).
#[pyclass(name = "TransferFunction", module = "volcast", frozen)]
#[derive(Clone)]
pub struct PyTransferFunction {
    pub inner: TransferFunction,
}

fn parse_domain(domain: &str) -> PyResult<Domain> {
    match domain.to_ascii_lowercase().as_str() {
        "absolute" => Ok(Domain::Absolute),
        "relative" => Ok(Domain::Relative),
        _ => Err(errors::value(format!(
            "domain '{domain}' must be \"absolute\" (data values) or \"relative\" (0..1 over the volume's range)"
        ))),
    }
}

/// Whether a transfer-function string names a file rather than a preset (as volcast-io
/// decides it).
fn looks_like_file(spec: &str) -> bool {
    spec.ends_with(".json") || spec.contains('/') || Path::new(spec).exists()
}

/// A preset name or a JSON file path, as `volcast render --tf` takes it.
pub fn from_spec(spec: &str) -> PyResult<TransferFunction> {
    if looks_like_file(spec) {
        volcast_io::load_transfer_function(spec).map_err(errors::io)
    } else {
        core_presets::preset(spec).map_err(errors::core)
    }
}

/// What `render(tf=...)` accepts: None, a TransferFunction, or a preset name / JSON path.
pub fn resolve(tf: Option<&Bound<'_, PyAny>>, default_name: &str) -> PyResult<TransferFunction> {
    match tf {
        None => core_presets::preset(default_name).map_err(errors::core),
        Some(obj) if obj.is_none() => core_presets::preset(default_name).map_err(errors::core),
        Some(obj) => {
            if let Ok(t) = obj.cast::<PyTransferFunction>() {
                Ok(t.get().inner.clone())
            } else if let Ok(s) = obj.extract::<String>() {
                from_spec(&s)
            } else {
                Err(PyTypeError::new_err(format!(
                    "tf must be a TransferFunction, a preset name or a JSON path; got {}",
                    obj.get_type().name()?
                )))
            }
        }
    }
}

#[pymethods]
impl PyTransferFunction {
    /// A named preset (see `volcast.presets()`).
    #[staticmethod]
    fn preset(name: &str) -> PyResult<PyTransferFunction> {
        Ok(PyTransferFunction {
            inner: core_presets::preset(name).map_err(|e| {
                let names: Vec<&str> = core_presets::list().iter().map(|p| p.0).collect();
                errors::value(format!("{e}; presets: {}", names.join(", ")))
            })?,
        })
    }

    /// From control points `[(value, r, g, b, a), ...]` (a list or an N×5 array).
    #[staticmethod]
    #[pyo3(signature = (points, domain = "absolute", name = ""))]
    fn from_points(
        points: &Bound<'_, PyAny>,
        domain: &str,
        name: &str,
    ) -> PyResult<PyTransferFunction> {
        let domain = parse_domain(domain)?;
        let rows: Vec<Vec<f64>> = points.extract().map_err(|_| {
            PyTypeError::new_err("points must be a sequence of (value, r, g, b, a) rows of numbers")
        })?;
        let mut pts = Vec::with_capacity(rows.len());
        for (i, r) in rows.iter().enumerate() {
            if r.len() != 5 {
                return Err(errors::value(format!(
                    "control point {i} has {} numbers; each needs 5: (value, r, g, b, a)",
                    r.len()
                )));
            }
            pts.push([r[0], r[1], r[2], r[3], r[4]]);
        }
        Ok(PyTransferFunction {
            inner: TransferFunction::new(name, domain, pts).map_err(errors::core)?,
        })
    }

    /// Parses volcast's JSON form `{"name", "domain", "points": [[v, r, g, b, a], ...]}`.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<PyTransferFunction> {
        Ok(PyTransferFunction {
            inner: TransferFunction::from_json(text).map_err(errors::core)?,
        })
    }

    /// A preset name or a path to a JSON file, as `volcast render --tf` takes it.
    #[staticmethod]
    fn load(spec: &str) -> PyResult<PyTransferFunction> {
        Ok(PyTransferFunction {
            inner: from_spec(spec)?,
        })
    }

    /// A ParaView colour map / transfer function export (JSON with `RGBPoints` and
    /// opacity `Points`), as `volcast render --tf file.json` reads it.
    #[staticmethod]
    fn from_paraview(path: std::path::PathBuf) -> PyResult<PyTransferFunction> {
        let spec = path.to_string_lossy().into_owned();
        Ok(PyTransferFunction {
            inner: volcast_io::load_transfer_function(&spec).map_err(errors::io)?,
        })
    }

    /// The JSON form (what `from_json` and `volcast render --tf file.json` read).
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }
    /// "absolute" or "relative".
    #[getter]
    fn domain(&self) -> &'static str {
        match self.inner.domain {
            Domain::Absolute => "absolute",
            Domain::Relative => "relative",
        }
    }
    /// The control points as a list of (value, r, g, b, a).
    #[getter]
    fn points(&self) -> Vec<(f64, f64, f64, f64, f64)> {
        self.inner
            .points
            .iter()
            .map(|p| (p[0], p[1], p[2], p[3], p[4]))
            .collect()
    }

    /// Straight RGBA at a data value (for a volume whose values span `value_range`).
    #[pyo3(signature = (value, value_range = (0.0, 1.0)))]
    fn evaluate(&self, value: f64, value_range: (f64, f64)) -> (f64, f64, f64, f64) {
        let c = self.inner.evaluate(value, value_range);
        (c[0], c[1], c[2], c[3])
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyTransferFunction>()
            .map(|o| o.get().inner == self.inner)
            .unwrap_or(false)
    }

    fn __repr__(&self) -> String {
        format!(
            "TransferFunction(name={:?}, domain={:?}, points={})",
            self.inner.name,
            self.domain(),
            self.inner.points.len()
        )
    }
}

/// The preset names and what each is for: `[(name, description), ...]`.
#[pyfunction]
pub fn presets() -> Vec<(&'static str, &'static str)> {
    core_presets::list()
}
