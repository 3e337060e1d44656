//! Figures of a sweep: see [`crate::plots::plot::sweep`].

pub use crate::plots::plot::sweep::{SweepPlotError, write_sweep_plots, write_sweep_plots_sized};
