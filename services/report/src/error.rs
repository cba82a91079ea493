//! The crate's error type.

use std::path::PathBuf;

/// Why a figure could not be written; always names the file.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The output's parent directory could not be created.
    #[error("cannot create the directory {dir} for {path}: {source}")]
    CreateDir {
        path: PathBuf,
        dir: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The figure could not be drawn.
    #[error("cannot draw {path}: {message}")]
    Draw { path: PathBuf, message: String },
    /// The SVG could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}
