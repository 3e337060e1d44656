//! Figures of a run: see [`plot::run`](self::plot::run). The drawing toolkit lives in
//! `plot/`, shared with the sweep figures ([`crate::sweep_plots`]).

// `plot/` is declared here, not in `lib.rs`, so that the crate root stays as it was.
#[path = "plot/mod.rs"]
pub mod plot;

pub use plot::FigureSize;
pub use plot::run::{
    ERROR_LINES, LEGEND_ROBOTS, MAX_POINTS, PlotError, write_plots, write_plots_sized,
};
