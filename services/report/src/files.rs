//! Writing output files: the parent directory is made first, and a failure names the file.

use std::path::Path;

use crate::error::ReportError;

/// Creates the directory `path` goes in (nothing to do for a bare file name).
pub(crate) fn create_parent(path: &Path) -> Result<(), ReportError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|error| ReportError::CreateDir {
            path: path.to_path_buf(),
            dir: dir.to_path_buf(),
            error,
        })?;
    }
    Ok(())
}

/// Writes `contents` to `path`, creating its directory.
pub(crate) fn write(path: &Path, contents: impl AsRef<[u8]>) -> Result<(), ReportError> {
    create_parent(path)?;
    std::fs::write(path, contents).map_err(|error| ReportError::Write { path: path.to_path_buf(), error })
}
