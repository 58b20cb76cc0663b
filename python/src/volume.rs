//! `volcast.Volume`: a scalar volume made from a numpy array or loaded from a file.

use std::ffi::CString;
use std::sync::Arc;

use numpy::ndarray::ArrayView3;
use numpy::{Element, PyArray3, PyReadonlyArray3};
use pyo3::exceptions::{PyTypeError, PyUserWarning};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use volcast::{Volume, VoxelData, VoxelType};
use volcast_io::LoadOptions;

use crate::errors;

/// A scalar volume: dims, voxel type, spacing and origin (x, y, z order).
///
/// The voxels live in Rust memory (x fastest); `Volume.from_numpy` copies them once.
#[pyclass(name = "Volume", module = "volcast", frozen)]
pub struct PyVolume {
    pub inner: Arc<Volume>,
    /// The preset the CLI would pick for this volume when no transfer function is given.
    pub default_tf: String,
    /// Where it came from: a path, a `builtin:` name, or "numpy".
    pub source: String,
}

/// Which array axis holds x, y and z, from a string like "zyx" (array axis order).
fn axis_positions(axes: &str) -> PyResult<[usize; 3]> {
    let lower = axes.to_ascii_lowercase();
    let chars: Vec<char> = lower.chars().collect();
    let find = |c: char| chars.iter().position(|&a| a == c);
    match (chars.len(), find('x'), find('y'), find('z')) {
        (3, Some(x), Some(y), Some(z)) => Ok([x, y, z]),
        _ => Err(errors::value(format!(
            "axes '{axes}' must name the array's three axes with x, y and z, e.g. \"zyx\" (numpy, x fastest) or \"xyz\" (nibabel)"
        ))),
    }
}

/// Copies a view (any strides) into an x-fastest `Vec`: a straight memcpy when the
/// permuted view is already contiguous in that order, else one strided pass.
fn copy_xfastest<T: Element + Copy>(view: ArrayView3<'_, T>, pos: [usize; 3]) -> Vec<T> {
    // Logical order (z, y, x): row-major iteration then runs x fastest.
    let v = view.permuted_axes([pos[2], pos[1], pos[0]]);
    match v.as_slice() {
        Some(s) => s.to_vec(),
        None => v.iter().copied().collect(),
    }
}

fn extract_data<T: Element + volcast::Sample>(
    array: &Bound<'_, PyAny>,
    pos: [usize; 3],
    wrap: fn(volcast::Samples<T>) -> VoxelData,
) -> PyResult<([usize; 3], VoxelData)> {
    let ro: PyReadonlyArray3<'_, T> = array.extract()?;
    let view = ro.as_array();
    let shape = view.shape();
    let dims = [shape[pos[0]], shape[pos[1]], shape[pos[2]]];
    if dims.contains(&0) {
        return Err(errors::value(format!(
            "the array is empty (shape {shape:?}); a volume needs at least one voxel"
        )));
    }
    Ok((dims, wrap(copy_xfastest(view, pos).into())))
}

fn warn(py: Python<'_>, msg: &str) -> PyResult<()> {
    let c = CString::new(msg).unwrap_or_else(|_| c"volcast: array converted".to_owned());
    PyErr::warn(py, &py.get_type::<PyUserWarning>(), &c, 1)
}

/// Returns an array of one of the four voxel types volcast reads, converting (and
/// warning) when needed: integers to the narrowest type that holds their values,
/// floats to float32, booleans to uint8, non-native byte order to native.
fn normalise<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let np = py.import("numpy")?;
    let arr = np.call_method1("asarray", (obj,))?;
    let dtype = arr.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    let name: String = dtype.getattr("name")?.extract()?;
    let native: bool = dtype.getattr("isnative")?.extract()?;
    let ndim: usize = arr.getattr("ndim")?.extract()?;
    if !matches!(kind.as_str(), "b" | "i" | "u" | "f") {
        return Err(PyTypeError::new_err(format!(
            "Volume.from_numpy needs a numeric array; got dtype {name} (use uint8, uint16, int16 or float32)"
        )));
    }
    if ndim != 3 {
        let shape = arr.getattr("shape")?.repr()?.to_string();
        return Err(errors::value(format!(
            "Volume.from_numpy needs a 3-D array; got {ndim}-D with shape {shape}"
        )));
    }
    let direct = matches!(name.as_str(), "uint8" | "uint16" | "int16" | "float32");
    if direct && native {
        return Ok(arr);
    }
    let size: usize = arr.getattr("size")?.extract()?;
    let target = if direct {
        name.clone()
    } else if kind == "b" {
        "uint8".to_string()
    } else if kind == "f" {
        "float32".to_string()
    } else if name == "int8" {
        "int16".to_string()
    } else if size == 0 {
        "float32".to_string()
    } else {
        let lo: f64 = arr.call_method0("min")?.extract()?;
        let hi: f64 = arr.call_method0("max")?.extract()?;
        if lo >= 0.0 && hi <= 255.0 {
            "uint8".to_string()
        } else if lo >= 0.0 && hi <= 65535.0 {
            "uint16".to_string()
        } else if lo >= -32768.0 && hi <= 32767.0 {
            "int16".to_string()
        } else {
            "float32".to_string()
        }
    };
    let why = if direct {
        format!("volcast: converting {name} array from non-native byte order")
    } else {
        format!(
            "volcast: converting {name} array to {target} (volcast reads uint8, uint16, int16 and float32 directly){}",
            if target == "float32" && kind != "f" {
                "; integers beyond 2**24 lose precision"
            } else {
                ""
            }
        )
    };
    warn(py, &why)?;
    arr.call_method1("astype", (target,))
}

impl PyVolume {
    pub fn new(volume: Volume, default_tf: &str, source: &str) -> PyVolume {
        PyVolume {
            inner: Arc::new(volume),
            default_tf: default_tf.to_string(),
            source: source.to_string(),
        }
    }
}

fn triple(name: &str, v: &Bound<'_, PyAny>) -> PyResult<[f64; 3]> {
    let t: Vec<f64> = v
        .extract()
        .map_err(|_| PyTypeError::new_err(format!("{name} must be a sequence of three numbers")))?;
    if t.len() != 3 {
        return Err(errors::value(format!(
            "{name} needs three values (x, y, z); got {}",
            t.len()
        )));
    }
    Ok([t[0], t[1], t[2]])
}

/// A 3×3 matrix given as rows (numpy's `m[row][col]`); returns its columns, the world
/// directions of the x, y and z index axes.
fn direction_columns(m: &Bound<'_, PyAny>) -> PyResult<[[f64; 3]; 3]> {
    let rows: Vec<Vec<f64>> = m
        .extract()
        .map_err(|_| PyTypeError::new_err("direction must be a 3x3 matrix of numbers"))?;
    if rows.len() != 3 || rows.iter().any(|r| r.len() != 3) {
        return Err(errors::value("direction must be a 3x3 matrix"));
    }
    let mut cols = [[0.0; 3]; 3];
    for (r, row) in rows.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            cols[c][r] = *v;
        }
    }
    Ok(cols)
}

#[pymethods]
impl PyVolume {
    /// Makes a volume from a 3-D numpy array (see the stub for the full contract).
    #[staticmethod]
    #[pyo3(signature = (array, spacing = None, origin = None, axes = "zyx", direction = None))]
    fn from_numpy(
        py: Python<'_>,
        array: &Bound<'_, PyAny>,
        spacing: Option<&Bound<'_, PyAny>>,
        origin: Option<&Bound<'_, PyAny>>,
        axes: &str,
        direction: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyVolume> {
        let pos = axis_positions(axes)?;
        let spacing = spacing.map(|s| triple("spacing", s)).transpose()?;
        let origin = origin.map(|s| triple("origin", s)).transpose()?;
        let direction = direction.map(direction_columns).transpose()?;
        let arr = normalise(py, array)?;
        let name: String = arr.getattr("dtype")?.getattr("name")?.extract()?;
        let (dims, data) = match name.as_str() {
            "uint8" => extract_data::<u8>(&arr, pos, VoxelData::U8)?,
            "uint16" => extract_data::<u16>(&arr, pos, VoxelData::U16)?,
            "int16" => extract_data::<i16>(&arr, pos, VoxelData::I16)?,
            "float32" => extract_data::<f32>(&arr, pos, VoxelData::F32)?,
            other => return Err(PyTypeError::new_err(format!("unsupported dtype {other}"))),
        };
        let mut v = Volume::new(dims, data).map_err(errors::core)?;
        if let Some(s) = spacing {
            v = v.with_spacing(s).map_err(errors::core)?;
        }
        if let Some(o) = origin {
            v = v.with_origin(o).map_err(errors::core)?;
        }
        if let Some(d) = direction {
            v = v.with_direction(d).map_err(errors::core)?;
        }
        Ok(PyVolume::new(v, "grayscale", "numpy"))
    }

    /// Returns the voxels as a new array indexed [z, y, x] (C order, x fastest).
    fn to_numpy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let [nx, ny, nz] = self.inner.dims();
        let shape = (nz, ny, nx);
        fn build<'py, T: Element + Copy>(
            py: Python<'py>,
            v: &[T],
            shape: (usize, usize, usize),
        ) -> PyResult<Bound<'py, PyAny>> {
            let a = numpy::ndarray::Array3::from_shape_vec(shape, v.to_vec())
                .map_err(|e| errors::value(e.to_string()))?;
            Ok(PyArray3::from_owned_array(py, a).into_any())
        }
        // Row order whatever the storage (a borrow when it already is).
        let linear = self.inner.to_linear();
        match linear.data() {
            VoxelData::U8(v) => build(py, v, shape),
            VoxelData::U16(v) => build(py, v, shape),
            VoxelData::I16(v) => build(py, v, shape),
            VoxelData::F32(v) => build(py, v, shape),
        }
    }

    /// (x, y, z) voxel counts.
    #[getter]
    fn dims(&self) -> (usize, usize, usize) {
        let d = self.inner.dims();
        (d[0], d[1], d[2])
    }
    /// numpy shape of `to_numpy()`: (z, y, x).
    #[getter]
    fn shape(&self) -> (usize, usize, usize) {
        let d = self.inner.dims();
        (d[2], d[1], d[0])
    }
    /// Distance between voxel centres along x, y, z.
    #[getter]
    fn spacing(&self) -> (f64, f64, f64) {
        let s = self.inner.spacing();
        (s[0], s[1], s[2])
    }
    /// World position of voxel (0, 0, 0).
    #[getter]
    fn origin(&self) -> (f64, f64, f64) {
        let s = self.inner.origin();
        (s[0], s[1], s[2])
    }
    /// 3×3 rows; column c is the world direction of index axis c (x, y, z).
    #[getter]
    fn direction(&self) -> [[f64; 3]; 3] {
        let c = self.inner.direction().cols;
        [
            [c[0].x, c[1].x, c[2].x],
            [c[0].y, c[1].y, c[2].y],
            [c[0].z, c[1].z, c[2].z],
        ]
    }
    /// numpy name of the voxel type: uint8, uint16, int16 or float32.
    #[getter]
    fn dtype(&self) -> &'static str {
        self.inner.voxel_type().name()
    }
    /// (min, max) over the finite voxel values.
    #[getter]
    fn value_range(&self) -> (f64, f64) {
        self.inner.value_range()
    }
    #[getter]
    fn nbytes(&self) -> usize {
        self.inner.size_bytes()
    }
    /// The transfer-function preset used when `render` gets none.
    #[getter]
    fn default_tf(&self) -> &str {
        &self.default_tf
    }
    #[getter]
    fn source(&self) -> &str {
        &self.source
    }

    /// The same volume stored in bricks of `size` cells (see the stub).
    #[pyo3(signature = (size = volcast::bricks::DEFAULT_BRICK))]
    fn bricked(&self, size: usize) -> PyResult<PyVolume> {
        let b = (*self.inner)
            .clone()
            .into_bricked(size)
            .map_err(errors::core)?;
        Ok(PyVolume::new(b, &self.default_tf, &self.source))
    }

    /// Brick side in cells when the voxels are stored in bricks, else None.
    #[getter]
    fn bricks(&self) -> Option<usize> {
        self.inner.bricks().map(|b| b.size)
    }

    fn __repr__(&self) -> String {
        let d = self.inner.dims();
        let s = self.inner.spacing();
        format!(
            "Volume(dims=({}, {}, {}), dtype={}, spacing=({}, {}, {}), source={:?})",
            d[0],
            d[1],
            d[2],
            self.inner.voxel_type().name(),
            s[0],
            s[1],
            s[2],
            self.source
        )
    }
}

/// The preset the CLI picks for an input (mirrors `volcast-cli`'s `default_tf_for`).
pub fn default_tf_for(input: &str) -> &'static str {
    if input.starts_with("builtin:shepp-logan") {
        return "shepp-logan";
    }
    let name = std::path::Path::new(input)
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    for p in ["foot", "aneurism", "engine", "fuel"] {
        if name.starts_with(p) {
            return p;
        }
    }
    "grayscale"
}

/// Loads a volume file (or a `builtin:` name) with volcast-io, as `volcast render` does.
#[pyfunction]
#[pyo3(signature = (path, dims = None, dtype = None, spacing = None))]
pub fn load(
    py: Python<'_>,
    path: &Bound<'_, PyAny>,
    dims: Option<(usize, usize, usize)>,
    dtype: Option<&str>,
    spacing: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyVolume> {
    // Accept str and os.PathLike.
    let spec: String = if let Ok(s) = path.extract::<String>() {
        s
    } else {
        let os = py.import("os")?;
        os.call_method1("fspath", PyTuple::new(py, [path])?)?
            .extract()
            .map_err(|_| PyTypeError::new_err("path must be a str or os.PathLike"))?
    };
    let voxel_type = dtype
        .map(|t| {
            VoxelType::parse(t).ok_or_else(|| {
                errors::value(format!(
                    "dtype '{t}' is unknown; use uint8, uint16, int16 or float32"
                ))
            })
        })
        .transpose()?;
    let spacing = spacing.map(|s| triple("spacing", s)).transpose()?;
    if let Some(s) = spacing {
        if s.iter().any(|v| !v.is_finite() || *v <= 0.0) {
            return Err(errors::value(format!(
                "spacing {s:?} must be finite and positive"
            )));
        }
    }
    // Kept working if volcast-io grows more options.
    #[allow(clippy::needless_update)]
    let options = LoadOptions {
        dims: dims.map(|d| [d.0, d.1, d.2]),
        voxel_type,
        spacing,
        ..LoadOptions::default()
    };
    let is_builtin = spec.starts_with("builtin:");
    let loaded = py
        .detach(|| volcast_io::load(&spec, &options))
        .map_err(|e| {
            if is_builtin {
                errors::value(e.to_string())
            } else {
                errors::io(e)
            }
        })?;
    Ok(PyVolume::new(loaded.volume, default_tf_for(&spec), &spec))
}
