//! `volcast.Image`: a rendered frame with its statistics.

use std::path::PathBuf;

use numpy::ndarray::Array3;
use numpy::PyArray3;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use volcast::{Frame, Stats};

use crate::errors;

/// A rendered image: premultiplied RGBA kept in float, the background it was rendered
/// for, and the frame's statistics.
#[pyclass(name = "Image", module = "volcast", frozen)]
pub struct PyImage {
    pub frame: Frame,
    pub stats: Stats,
    pub background: Option<[f32; 3]>,
}

/// A background colour as `volcast render --background` takes it: a name (black, white,
/// gray), `#rrggbb`, an (r, g, b) sequence in 0..1, or None / "transparent" / "none".
pub fn parse_background(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<[f32; 3]>> {
    let Some(obj) = obj else { return Ok(None) };
    if obj.is_none() {
        return Ok(None);
    }
    if let Ok(s) = obj.extract::<String>() {
        if let Some(c) = volcast::frame::parse_color_name(&s) {
            return Ok(c);
        }
        return Err(errors::value(format!(
            "background '{s}' must be black, white, gray, transparent, #rrggbb or (r, g, b) in 0..1"
        )));
    }
    let t: Vec<f32> = obj.extract().map_err(|_| {
        PyTypeError::new_err("background must be a colour name, '#rrggbb', (r, g, b) or None")
    })?;
    if t.len() != 3 || t.iter().any(|v| !(0.0..=1.0).contains(v)) {
        return Err(errors::value(format!(
            "background {t:?} must be three numbers (r, g, b) in 0..1"
        )));
    }
    Ok(Some([t[0], t[1], t[2]]))
}

/// A `background=` argument: `None` means transparent.
#[derive(Clone, Copy)]
pub struct Background(pub Option<[f32; 3]>);

impl Background {
    /// `volcast render`'s default.
    pub const BLACK: Background = Background(Some([0.0, 0.0, 0.0]));
}

impl<'a, 'py> FromPyObject<'a, 'py> for Background {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        Ok(Background(parse_background(Some(&obj.to_owned()))?))
    }
}

impl PyImage {
    /// The background chosen by a `background=` keyword when given, else the render's.
    fn pick_background(&self, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Option<[f32; 3]>> {
        let Some(kw) = kwargs else {
            return Ok(self.background);
        };
        let mut out = self.background;
        for (k, v) in kw.iter() {
            let k: String = k.extract()?;
            if k == "background" {
                out = parse_background(Some(&v))?;
            } else {
                return Err(PyTypeError::new_err(format!(
                    "unexpected keyword argument '{k}' (only 'background' is accepted)"
                )));
            }
        }
        Ok(out)
    }

    fn rgba8(&self, background: Option<[f32; 3]>) -> Vec<u8> {
        self.frame.to_rgba8(background)
    }

    pub fn png_bytes(&self, background: Option<[f32; 3]>) -> PyResult<Vec<u8>> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.frame.width(), self.frame.height());
            enc.set_color(png::ColorType::Rgba);
            enc.set_depth(png::BitDepth::Eight);
            enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
            let mut w = enc
                .write_header()
                .map_err(|e| errors::value(format!("cannot encode PNG: {e}")))?;
            w.write_image_data(&self.rgba8(background))
                .map_err(|e| errors::value(format!("cannot encode PNG: {e}")))?;
        }
        Ok(out)
    }
}

#[pymethods]
impl PyImage {
    /// H×W×4 uint8 RGBA. Over the render's background (alpha 255) unless
    /// `background=` says otherwise; with a transparent background, straight colour
    /// with the frame's opacity. The same pixels `save` writes.
    #[pyo3(signature = (**kwargs))]
    fn to_numpy<'py>(
        &self,
        py: Python<'py>,
        kwargs: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let bg = self.pick_background(kwargs)?;
        let (w, h) = (self.frame.width() as usize, self.frame.height() as usize);
        let a = Array3::from_shape_vec((h, w, 4), self.rgba8(bg))
            .map_err(|e| errors::value(e.to_string()))?;
        Ok(PyArray3::from_owned_array(py, a))
    }

    /// H×W×4 float32, premultiplied RGBA exactly as the engine produced it.
    fn to_float<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let (w, h) = (self.frame.width() as usize, self.frame.height() as usize);
        let flat: Vec<f32> = self.frame.pixels().iter().flatten().copied().collect();
        let a =
            Array3::from_shape_vec((h, w, 4), flat).map_err(|e| errors::value(e.to_string()))?;
        Ok(PyArray3::from_owned_array(py, a))
    }

    /// numpy's array protocol: `np.asarray(image)` is `image.to_numpy()`.
    #[pyo3(signature = (dtype = None, copy = None))]
    fn __array__<'py>(
        &self,
        py: Python<'py>,
        dtype: Option<&Bound<'py, PyAny>>,
        copy: Option<bool>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let _ = copy;
        let a = self.to_numpy(py, None)?.into_any();
        match dtype {
            Some(d) if !d.is_none() => a.call_method1("astype", (d,)),
            _ => Ok(a),
        }
    }

    /// Writes a PNG (the same file `volcast render -o` writes for this view).
    #[pyo3(signature = (path, **kwargs))]
    fn save(
        &self,
        py: Python<'_>,
        path: PathBuf,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        let bg = self.pick_background(kwargs)?;
        py.detach(|| volcast_io::write_png(&path, &self.frame, bg))
            .map_err(errors::io)
    }

    /// PNG bytes, so Jupyter shows the image.
    fn _repr_png_<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        Ok(PyBytes::new(py, &self.png_bytes(self.background)?))
    }

    /// The frame's statistics (timings in ms, counters): the CLI's `--json` output.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = serde_json::to_string(&self.stats).map_err(|e| errors::value(e.to_string()))?;
        py.import("json")?.call_method1("loads", (text,))
    }

    #[getter]
    fn width(&self) -> u32 {
        self.frame.width()
    }
    #[getter]
    fn height(&self) -> u32 {
        self.frame.height()
    }
    /// (width, height).
    #[getter]
    fn size(&self) -> (u32, u32) {
        (self.frame.width(), self.frame.height())
    }
    /// (r, g, b) in 0..1, or None for a transparent background.
    #[getter]
    fn background(&self) -> Option<(f32, f32, f32)> {
        self.background.map(|b| (b[0], b[1], b[2]))
    }

    fn __repr__(&self) -> String {
        format!(
            "Image({}x{}, engine={}, {:.1} ms)",
            self.frame.width(),
            self.frame.height(),
            self.stats.engine,
            self.stats.frame_ms
        )
    }
}
