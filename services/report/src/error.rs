//! The crate's error type.

use std::path::PathBuf;

/// Why a figure, a table or the report could not be made; names the file, the table, the
/// policy or the episode.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The output's parent directory could not be created.
    // `error`, not a `#[source]`: the message holds it, and an error chain would print it twice.
    #[error("cannot create the directory {dir} for {path}: {error}")]
    CreateDir { path: PathBuf, dir: PathBuf, error: std::io::Error },
    /// The figure could not be drawn.
    #[error("cannot draw {path}: {message}")]
    Draw { path: PathBuf, message: String },
    /// The SVG could not be written.
    #[error("cannot write {path}: {error}")]
    Write { path: PathBuf, error: std::io::Error },
    /// A table could not be written as CSV.
    #[error("table {table}: {message}")]
    Table { table: String, message: String },
    /// A training log could not be read.
    #[error("training log {path}: {message}")]
    TrainLog { path: PathBuf, message: String },
    /// A policy could not be built.
    #[error("policy `{policy}`: {message}")]
    Policy { policy: String, message: String },
    /// A scenario could not be loaded or an environment built.
    #[error("scenario `{scenario}`: {message}")]
    Scenario { scenario: String, message: String },
    /// An episode failed.
    #[error("{policy} on {scenario}, seed {seed}: {message}")]
    Episode { policy: String, scenario: String, seed: u64, message: String },
    /// The report's settings are out of range.
    #[error("{0}")]
    Invalid(String),
}
