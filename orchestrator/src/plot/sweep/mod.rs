//! Figures of a sweep (latency x loss x seed), each as PNG and SVG:
//!
//! * `sweep-heatmap`: latency (x) by loss (y), both categorical. Left, the mean over seeds and
//!   followers of the RMS separation error `|l - l_d|` [px]; right, the fraction of
//!   (seed, follower) pairs that stayed inside the formation band once in it (`within_band`).
//!   Each cell prints its value; a colour bar beside each panel. Bright is bad in both. The
//!   error's colour scale starts at 0 (log when the cells span more than two decades), so that a
//!   few percent between cells stays a few percent of the colours.
//! * `sweep-lines`: the RMS separation error [px] (left) and the RMS bearing error [rad]
//!   (right) against latency, one line per loss. Per seed the mean over followers; the line is
//!   the median over seeds, the shade the min-max over seeds. Log y axis when the values span
//!   more than two decades.
//! * `sweep-chain` (only when some follower sits at depth >= 3): the RMS separation error [px]
//!   against the depth in the formation tree, one line per latency at the lowest loss (left),
//!   one line per loss at the highest latency (right); median over seeds of the per-seed mean
//!   over the followers at that depth.
//!
//! A failed run (no summary) is left out and counted in the title and in its cell; so is a
//! follower whose error is not finite (a run that blew up).

mod heatmap;
mod lines;

use super::axes::Scale;
use super::draw::DrawResult;
use super::render::{Picture, render_png_svg};
use super::style::{FigureSize, PALETTE, Style, colour_map, register_bundled_font};
use crate::record::sweep_point::Point;
use lines::Series;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Errors of [`write_sweep_plots`].
#[derive(Debug, thiserror::Error)]
pub enum SweepPlotError {
    /// The output directory could not be created.
    #[error("creating {path}: {source}")]
    Io {
        /// The directory.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// The bundled font could not be registered.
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

/// Depth from which the formation counts as a chain and `sweep-chain` is drawn.
const CHAIN_DEPTH: u32 = 3;
/// Strips of a colour bar.
const STRIPS: usize = 128;

/// Draws the sweep's figures into `dir` (created if missing) and returns the files written:
/// `sweep-heatmap`, `sweep-lines` and, for a chain, `sweep-chain`, each as `.png` and `.svg`.
/// No point, no figure.
pub fn write_sweep_plots(dir: &Path, points: &[Point]) -> Result<Vec<PathBuf>, SweepPlotError> {
    write_sweep_plots_sized(dir, points, FigureSize::default())
}

/// [`write_sweep_plots`] for a printed `size`.
pub fn write_sweep_plots_sized(
    dir: &Path,
    points: &[Point],
    size: FigureSize,
) -> Result<Vec<PathBuf>, SweepPlotError> {
    if points.is_empty() {
        return Ok(Vec::new());
    }
    if !register_bundled_font() {
        return Err(SweepPlotError::Font);
    }
    std::fs::create_dir_all(dir).map_err(|source| SweepPlotError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let sweep = Sweep::new(points, size.style());
    let mut files = Vec::new();
    render(dir, "sweep-heatmap", &sweep, Kind::Heatmap, &mut files)?;
    render(dir, "sweep-lines", &sweep, Kind::Lines, &mut files)?;
    if sweep.max_depth >= CHAIN_DEPTH {
        render(dir, "sweep-chain", &sweep, Kind::Chain, &mut files)?;
    }
    Ok(files)
}

/// The mean of the finite values, `None` if there is none.
fn finite_mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in values.filter(|v| v.is_finite()) {
        sum += v;
        n += 1;
    }
    (n > 0).then(|| sum / n as f64)
}

/// Median, smallest and largest of `values`, `None` if empty.
fn spread(mut values: Vec<f64>) -> Option<Stat> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let median = if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    };
    Some(Stat {
        median,
        min: values[0],
        max: values[n - 1],
    })
}

/// The sorted distinct values.
fn distinct(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// A grid value as a label: `20`, `0.25`, `12.5`.
fn number(v: f64) -> String {
    format!("{}", v + 0.0)
}

/// One successful run, reduced to what the figures show.
#[derive(Debug, Clone)]
struct Run {
    /// Mean over the followers of the RMS separation error [px].
    rms_l: Option<f64>,
    /// Mean over the followers of the RMS bearing error [rad].
    rms_phi: Option<f64>,
    /// Mean RMS separation error of the followers at depth `d + 1` [px].
    by_depth: Vec<Option<f64>>,
}

/// Everything at one (latency, loss) of the grid.
#[derive(Debug, Clone, Default)]
struct Cell {
    /// Runs at this point (one per seed), failed ones included.
    runs: usize,
    /// Runs without a summary.
    failed: usize,
    /// The other runs.
    ok: Vec<Run>,
    /// (seed, follower) pairs of the successful runs.
    pairs: usize,
    /// Pairs whose RMS separation error is not finite.
    diverged: usize,
    /// Pairs that stayed inside the formation band.
    in_band: usize,
    /// Sum of the finite RMS separation errors [px].
    sum_l: f64,
}

impl Cell {
    /// Mean over seeds and followers of the RMS separation error [px].
    fn mean_l(&self) -> Option<f64> {
        let n = self.pairs - self.diverged;
        (n > 0).then(|| self.sum_l / n as f64)
    }

    /// Fraction of the pairs that stayed inside the formation band.
    fn band_fraction(&self) -> Option<f64> {
        (self.pairs > 0).then(|| self.in_band as f64 / self.pairs as f64)
    }
}

/// Median and range over seeds.
#[derive(Debug, Clone, Copy)]
struct Stat {
    median: f64,
    min: f64,
    max: f64,
}

/// The grid of a sweep.
struct Sweep {
    /// Text and line sizes.
    st: Style,
    /// Scenario name (`sweep` if no run succeeded).
    scenario: String,
    /// Distinct latencies [ms] and losses, ascending.
    lat: Vec<f64>,
    loss: Vec<f64>,
    /// Distinct seeds.
    seeds: usize,
    /// Followers of the largest successful run.
    followers: usize,
    /// Deepest follower in the formation tree.
    max_depth: u32,
    /// Runs, failed ones, and followers with a non-finite error, over the grid.
    runs: usize,
    failed: usize,
    diverged: usize,
    /// `cells[loss * lat.len() + lat]`.
    cells: Vec<Cell>,
}

impl Sweep {
    fn new(points: &[Point], st: Style) -> Self {
        let lat = distinct(points.iter().map(|p| p.latency_ms));
        let loss = distinct(points.iter().map(|p| p.loss));
        let seeds = {
            let mut s: Vec<u64> = points.iter().map(|p| p.seed).collect();
            s.sort_unstable();
            s.dedup();
            s.len()
        };
        let max_depth = points
            .iter()
            .flat_map(|p| p.depth.iter().copied())
            .max()
            .unwrap_or(0);
        let mut cells = vec![Cell::default(); lat.len() * loss.len()];
        for p in points {
            let i = lat.partition_point(|l| *l < p.latency_ms);
            let j = loss.partition_point(|l| *l < p.loss);
            let cell = &mut cells[j * lat.len() + i];
            cell.runs += 1;
            let Some(s) = &p.summary else {
                cell.failed += 1;
                continue;
            };
            let fs = &s.followers;
            cell.pairs += fs.len();
            cell.in_band += fs.iter().filter(|f| f.within_band).count();
            for f in fs {
                if f.rms_err_l.is_finite() {
                    cell.sum_l += f.rms_err_l;
                } else {
                    cell.diverged += 1;
                }
            }
            let by_depth = (1..=max_depth)
                .map(|d| {
                    finite_mean(
                        fs.iter()
                            .zip(&p.depth)
                            .filter(|(_, dd)| **dd == d)
                            .map(|(f, _)| f.rms_err_l),
                    )
                })
                .collect();
            cell.ok.push(Run {
                rms_l: finite_mean(fs.iter().map(|f| f.rms_err_l)),
                rms_phi: finite_mean(fs.iter().map(|f| f.rms_err_phi)),
                by_depth,
            });
        }
        let ok = points.iter().filter_map(|p| p.summary.as_ref());
        Self {
            st,
            scenario: ok
                .clone()
                .next()
                .map_or_else(|| "sweep".to_owned(), |s| s.scenario.clone()),
            followers: ok.map(|s| s.followers.len()).max().unwrap_or(0),
            seeds,
            max_depth,
            runs: points.len(),
            failed: cells.iter().map(|c| c.failed).sum(),
            diverged: cells.iter().map(|c| c.diverged).sum(),
            lat,
            loss,
            cells,
        }
    }

    /// `root` less a title (when the size carries one).
    fn titled<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        what: &str,
    ) -> Result<DrawingArea<DB, Shift>, Box<dyn std::error::Error + Send + Sync>>
    where
        DB::ErrorType: 'static,
    {
        if self.st.titled() {
            let title = format!("{}: {what}", self.scenario);
            Ok(root.titled(&title, (super::style::FONT, self.st.title()))?)
        } else {
            Ok(root.clone())
        }
    }

    /// How a figure's two panels sit: side by side, or stacked in a column.
    fn panels(&self) -> (usize, usize) {
        match self.st.size {
            FigureSize::Screen => (1, 2),
            FigureSize::Column => (2, 1),
        }
    }

    fn cell(&self, i_lat: usize, i_loss: usize) -> &Cell {
        &self.cells[i_loss * self.lat.len() + i_lat]
    }

    /// What was left out, for a title: `, 1 of 8 runs failed`.
    fn left_out(&self) -> String {
        let mut s = String::new();
        if self.failed > 0 {
            let _ = write!(s, ", {} of {} runs failed", self.failed, self.runs);
        }
        if self.diverged > 0 {
            let plural = if self.diverged == 1 { "" } else { "s" };
            let _ = write!(s, ", {} diverged follower{plural} left out", self.diverged);
        }
        s
    }

    /// How the seeds were reduced, for a title: `median over 3 seeds`, `1 seed`.
    fn over_seeds(&self) -> String {
        if self.seeds == 1 {
            "1 seed".to_owned()
        } else {
            format!("median over {} seeds", self.seeds)
        }
    }

    fn seeds_text(&self) -> String {
        if self.seeds == 1 {
            "1 seed".to_owned()
        } else {
            format!("{} seeds", self.seeds)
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

    /// `value` of the runs against latency, one series per loss.
    fn lines_by_loss(&self, value: fn(&Run) -> Option<f64>) -> Vec<Series> {
        self.loss
            .iter()
            .enumerate()
            .map(|(j, p)| Series {
                label: format!("loss {}", number(*p)),
                colour: Self::line_colour(j, self.loss.len()),
                points: (0..self.lat.len())
                    .map(|i| {
                        let c = self.cell(i, j);
                        (self.lat[i], spread(c.ok.iter().filter_map(value).collect()))
                    })
                    .collect(),
            })
            .collect()
    }

    /// The RMS separation error against depth at the cell `(i_lat, i_loss)`.
    fn chain_points(&self, i_lat: usize, i_loss: usize) -> Vec<(f64, Option<Stat>)> {
        let c = self.cell(i_lat, i_loss);
        (0..self.max_depth as usize)
            .map(|d| {
                let v = c.ok.iter().filter_map(|r| r.by_depth[d]).collect();
                ((d + 1) as f64, spread(v))
            })
            .collect()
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
    /// Image size [px]: the printed width, a height for the grid or the panels.
    fn size(self, s: &Sweep) -> (u32, u32) {
        let w = s.st.size.width_px();
        let wf = f64::from(w);
        let stacked = s.panels() == (2, 1);
        let h = match self {
            Kind::Heatmap => {
                let rows = s.loss.len() as f64;
                let per = if stacked { 2.0 } else { 1.0 };
                (per * (0.22 + 0.06 * rows) * wf).clamp(0.4 * wf, 1.5 * wf)
            }
            Kind::Lines | Kind::Chain if stacked => 1.25 * wf,
            Kind::Lines | Kind::Chain => 0.5 * wf,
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
