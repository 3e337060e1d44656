//! Figures of a sweep, drawn from its tidy table (`sweep.parquet`) alone, over any axes, each
//! as PNG and SVG. The x axis is the first axis column with more than one value (or `--x`),
//! the y axis the next one (or `--y`), the metric `rms_err_l` (or `--metric`: any numeric
//! follower column). Per (x, y, seed) the metric is the mean over followers; a line is the
//! median over seeds, its shade the min-max over seeds. An axis of numbers is a numeric x axis
//! of the line figures; text (`stale = hold, predict`, `scheme`) is categorical.
//!
//! * `sweep-heatmap` (with a y axis): x by y, both categorical. Left, the mean over seeds and
//!   followers of the metric; right, the fraction of (seed, follower) pairs that stayed inside
//!   the formation band once in it (`within_band`). Each cell prints its value; a colour bar
//!   beside each panel. Bright is bad in both. The metric's colour scale starts at 0 (log when
//!   the cells span more than two decades), so that a few percent between cells stays a few
//!   percent of the colours.
//! * `sweep-lines`: the metric against x, one line per y value (one line without a y axis),
//!   and beside it its companion: the RMS bearing error [rad] beside the RMS separation error
//!   [px] (the default), `max_err_phi` beside `peak_err_l`, `final_err_phi` beside
//!   `final_err_l`. Log y axis when the values span more than two decades.
//! * `sweep-chain` (only when some follower sits at depth >= 3): the metric against the depth
//!   in the formation tree, one line per x value at the first y value (left), one line per y
//!   value at the last x value (right; no right panel without a y axis); median over seeds of
//!   the per-seed mean over the followers at that depth.
//!
//! With no axis of more than one value (only seeds varied) nothing is drawn. A run whose status
//! is not `ok` (failed, diverged) is left out and counted in the title and in its cell; so is a
//! follower whose value is not finite (a run that blew up) or missing (never settled).
//!
//! Layout: `pick` (the columns chosen), `grid` (the table reduced to cells), `names` (labels
//! and units), `heatmap`, `lines` and `chain` (the figures).

mod chain;
mod grid;
mod heatmap;
mod lines;
mod names;
mod pick;

pub use pick::DEFAULT_METRIC;

use super::axes::Scale;
use super::draw::DrawResult;
use super::render::{Picture, render_png_svg};
use super::style::{FigureSize, PALETTE, Style, colour_map, register_bundled_font};
use crate::sweep::Table;
use grid::Grid;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Errors of [`write_sweep_plots`].
#[derive(Debug, thiserror::Error)]
pub enum SweepPlotError {
    /// The table lacks a column every sweep table has.
    #[error("not a sweep table: it has no `{0}` column")]
    NotASweep(&'static str),
    /// `--x` or `--y` names no axis of the table.
    #[error(
        "{flag} {name}: not an axis of the table; {}",
        one_of("its axes", axes)
    )]
    UnknownAxis {
        /// `--x` or `--y`.
        flag: &'static str,
        /// The name given.
        name: String,
        /// The table's axis columns.
        axes: Vec<String>,
    },
    /// `--x` and `--y` name the same axis.
    #[error("--x and --y both name {0}: give two axes")]
    SameAxis(String),
    /// `--metric` names no numeric follower column.
    #[error(
        "--metric {name}: not a numeric follower column of the table; {}",
        one_of("one of", metrics)
    )]
    UnknownMetric {
        /// The name given.
        name: String,
        /// The metric columns of the table.
        metrics: Vec<String>,
    },
    /// The output directory could not be created.
    #[error("creating {path}: {source}")]
    Io {
        /// The directory.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// The bundled font could not be loaded.
    #[error("the bundled font could not be loaded")]
    Font,
    /// A figure could not be drawn or written.
    #[error("drawing {path}: {message}")]
    Draw {
        /// The figure file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

impl SweepPlotError {
    /// Whether the error is one of the input (exit 2) rather than of writing (exit 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            Self::NotASweep(_)
                | Self::UnknownAxis { .. }
                | Self::SameAxis(_)
                | Self::UnknownMetric { .. }
        )
    }
}

/// `its axes: a, b` or `it has none`.
fn one_of(what: &str, names: &[String]) -> String {
    if names.is_empty() {
        format!("{what}: none")
    } else {
        format!("{what}: {}", names.join(", "))
    }
}

/// What the figures show and at what size; `None` leaves it to the table (see the module).
#[derive(Debug, Clone, Default)]
pub struct Choice {
    /// The x axis: an axis column (`latency_ms`, or `latency`; `formation.followers`).
    pub x: Option<String>,
    /// The series of the lines and the rows of the heat map: another axis column.
    pub y: Option<String>,
    /// The metric: a numeric follower column [default: [`DEFAULT_METRIC`]].
    pub metric: Option<String>,
    /// The printed size.
    pub size: FigureSize,
}

/// Depth from which the formation counts as a chain and `sweep-chain` is drawn.
const CHAIN_DEPTH: u32 = 3;
/// Strips of a colour bar.
const STRIPS: usize = 128;

/// Draws the figures of the sweep table `table` of the scenario `scenario` (for the titles)
/// into `dir` (created if missing) and returns the files written: `sweep-heatmap` (with a y
/// axis), `sweep-lines` and, for a chain, `sweep-chain`, each as `.png` and `.svg`. No varied
/// axis, no figure. A `choice` the table cannot meet is refused before anything is written.
pub fn write_sweep_plots(
    dir: &Path,
    table: &Table,
    scenario: &str,
    choice: &Choice,
) -> Result<Vec<PathBuf>, SweepPlotError> {
    let Some(grid) = Grid::new(table, choice)? else {
        return Ok(Vec::new());
    };
    if !register_bundled_font() {
        return Err(SweepPlotError::Font);
    }
    std::fs::create_dir_all(dir).map_err(|source| SweepPlotError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let sweep = Sweep {
        st: choice.size.style(),
        scenario: scenario.to_owned(),
        g: grid,
    };
    let mut files = Vec::new();
    if sweep.g.y.is_some() {
        render(dir, "sweep-heatmap", &sweep, Kind::Heatmap, &mut files)?;
    }
    render(dir, "sweep-lines", &sweep, Kind::Lines, &mut files)?;
    if sweep.g.max_depth >= CHAIN_DEPTH {
        render(dir, "sweep-chain", &sweep, Kind::Chain, &mut files)?;
    }
    Ok(files)
}

/// A sweep's grid with what drawing it needs.
struct Sweep {
    /// Text and line sizes.
    st: Style,
    /// Scenario name, for the titles.
    scenario: String,
    /// The grid.
    g: Grid,
}

impl Sweep {
    /// `root` less a title (when the size carries one): [`crate::plot::draw::titled`].
    fn titled<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        what: &str,
    ) -> Result<DrawingArea<DB, Shift>, Box<dyn std::error::Error + Send + Sync>>
    where
        DB::ErrorType: 'static,
    {
        crate::plot::draw::titled(&self.st, root, &self.scenario, what)
    }

    /// How `n` panels sit: side by side, or stacked in a column.
    fn panels(&self, n: usize) -> (usize, usize) {
        match (n, self.st.size) {
            (1, _) => (1, 1),
            (_, FigureSize::Screen) => (1, n),
            (_, FigureSize::Column) => (n, 1),
        }
    }

    /// What was left out, for a title: `, 1 of 8 runs failed`.
    fn left_out(&self) -> String {
        let g = &self.g;
        let mut s = String::new();
        for (status, n) in &g.left {
            let _ = write!(s, ", {n} of {} runs {status}", g.runs);
        }
        let plural = |n: usize| if n == 1 { "" } else { "s" };
        if g.diverged > 0 {
            let n = g.diverged;
            let _ = write!(s, ", {n} diverged follower{} left out", plural(n));
        }
        if g.missing > 0 {
            let n = g.missing;
            let _ = write!(s, ", {n} follower{} without a value left out", plural(n));
        }
        s
    }

    /// How the seeds were reduced, for a title: `median over 3 seeds`, `1 seed`.
    fn over_seeds(&self) -> String {
        if self.g.seeds == 1 {
            self.seeds_text()
        } else {
            format!("median over {}", self.seeds_text())
        }
    }

    /// `1 seed`, `3 seeds`.
    fn seeds_text(&self) -> String {
        if self.g.seeds == 1 {
            "1 seed".to_owned()
        } else {
            format!("{} seeds", self.g.seeds)
        }
    }

    /// The followers per run: `9`, `5–20`; `None` without a run kept.
    fn followers_text(&self) -> Option<String> {
        match self.g.followers {
            (_, 0) => None,
            (lo, hi) if lo == hi => Some(lo.to_string()),
            (lo, hi) => Some(format!("{lo}–{hi}")),
        }
    }

    /// Colour of the `j`-th of `n` lines.
    fn line_colour(j: usize, n: usize) -> RGBColor {
        if n < PALETTE.len() {
            PALETTE[1 + j]
        } else {
            colour_map(0.9 * j as f64 / (n - 1).max(1) as f64)
        }
    }
}

/// Which figure to draw.
#[derive(Debug, Clone, Copy)]
enum Kind {
    Heatmap,
    Lines,
    Chain,
}

impl Kind {
    /// Panels of the figure.
    fn count(self, s: &Sweep) -> usize {
        match self {
            Kind::Heatmap => 2,
            Kind::Lines => 1 + usize::from(s.g.companion.is_some()),
            Kind::Chain => 1 + usize::from(s.g.y.is_some()),
        }
    }

    /// Image size [px]: the printed width, a height for the grid or the panels.
    fn size(self, s: &Sweep) -> (u32, u32) {
        let w = s.st.size.width_px();
        let wf = f64::from(w);
        let n = self.count(s);
        let stacked = s.panels(n) == (n, 1) && n > 1;
        let h = match self {
            Kind::Heatmap => {
                let rows = s.g.ny() as f64;
                let per = if stacked { 2.0 } else { 1.0 };
                (per * (0.22 + 0.06 * rows) * wf).clamp(0.4 * wf, 1.5 * wf)
            }
            _ if stacked => 1.25 * wf,
            _ if n == 1 && s.st.size == FigureSize::Column => 0.75 * wf,
            _ => 0.5 * wf,
        };
        (w, h.round() as u32)
    }
}

impl Sweep {
    fn draw<DB: DrawingBackend>(
        &self,
        kind: Kind,
        root: &DrawingArea<DB, Shift>,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        match kind {
            Kind::Heatmap => self.draw_heatmap(root),
            Kind::Lines => self.draw_lines(root, joined),
            Kind::Chain => self.draw_chain(root, joined),
        }
    }
}

/// One kind of sweep plot.
struct Shown<'a>(&'a Sweep, Kind);

impl Picture for Shown<'_> {
    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, joined: bool) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        self.0.draw(self.1, root, joined)
    }
}

/// Draws `kind` as `dir/stem.png` and `dir/stem.svg`, pushing both paths to `files`.
fn render(
    dir: &Path,
    stem: &str,
    sweep: &Sweep,
    kind: Kind,
    files: &mut Vec<PathBuf>,
) -> Result<(), SweepPlotError> {
    let px = kind.size(sweep);
    render_png_svg(dir, stem, px, sweep.st.size, &Shown(sweep, kind), files)
        .map_err(|(path, message)| SweepPlotError::Draw { path, message })
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_axes;
