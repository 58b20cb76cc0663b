//! Rust errors as Python exceptions, keeping the Rust message.
//!
//! Bad values (volumes, cameras, options, presets) raise `ValueError`; files that are
//! missing, unreadable or malformed raise `OSError` (`FileNotFoundError` when missing),
//! as Python's own readers do; wrong types raise `TypeError` (from argument parsing).

use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::PyErr;
use volcast::VolcastError;
use volcast_io::IoError;

pub fn core(e: VolcastError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

pub fn io(e: IoError) -> PyErr {
    match &e {
        IoError::NotFound(_) => PyFileNotFoundError::new_err(e.to_string()),
        _ => PyOSError::new_err(e.to_string()),
    }
}

pub fn value(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}
