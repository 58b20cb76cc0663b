//! The one error type of the core library; every message says what is wrong and with what.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum VolcastError {
    #[error("invalid volume: {0}")]
    InvalidVolume(String),
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    #[error("invalid transfer function: {0}")]
    InvalidTransferFunction(String),
    #[error("invalid option: {0}")]
    InvalidOption(String),
    #[error("unknown preset '{0}' (see `volcast tf list`)")]
    UnknownPreset(String),
    #[error(
        "unknown built-in volume '{0}' (try builtin:shepp-logan or builtin:marschner-lobb:128)"
    )]
    UnknownBuiltin(String),
    /// The render was stopped through [`crate::Renderer::set_cancel`] before it finished.
    #[error("render cancelled")]
    Cancelled,
}
