//! Python bindings of volcast: `import volcast`.
//!
//! The native module is `volcast._volcast`; the package `volcast/__init__.py` re-exports
//! it. Every class wraps the core type of the same name; rendering releases the GIL.

mod camera;
mod errors;
mod image;
mod render;
mod transfer;
mod volume;

use pyo3::prelude::*;

/// Volume ray casting (Kim & JaJa's streaming model) from Python.
#[pymodule]
fn _volcast(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<volume::PyVolume>()?;
    m.add_class::<transfer::PyTransferFunction>()?;
    m.add_class::<camera::PyCamera>()?;
    m.add_class::<render::PyRenderer>()?;
    m.add_class::<image::PyImage>()?;
    m.add_function(wrap_pyfunction!(volume::load, m)?)?;
    m.add_function(wrap_pyfunction!(render::render, m)?)?;
    m.add_function(wrap_pyfunction!(transfer::presets, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DEFAULT_ENGINE", render::default_engine().name())?;
    Ok(())
}
