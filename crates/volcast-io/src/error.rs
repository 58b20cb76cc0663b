//! I/O errors: each names the file and says what is wrong.

use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum IoError {
    #[error("{}: no such file or directory", .0.display())]
    NotFound(PathBuf),
    #[error("{}: {source}", path.display())]
    Os {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {reason}", path.display())]
    Invalid { path: PathBuf, reason: String },
}

impl IoError {
    pub fn invalid(path: impl Into<PathBuf>, reason: impl Into<String>) -> IoError {
        IoError::Invalid {
            path: path.into(),
            reason: reason.into(),
        }
    }
    pub fn os(path: impl Into<PathBuf>, source: std::io::Error) -> IoError {
        IoError::Os {
            path: path.into(),
            source,
        }
    }
}
