//! Plots of a sweep (being written).
use crate::sweep::Point;
use std::path::{Path, PathBuf};

/// Writes the sweep's plots into `dir`.
pub fn write_sweep_plots(_dir: &Path, _points: &[Point]) -> Result<Vec<PathBuf>, String> {
    Ok(Vec::new())
}
