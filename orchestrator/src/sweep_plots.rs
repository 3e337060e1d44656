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

use crate::plots::{
    DARK, DrawResult, FONT, GREY, LIGHT, MARGIN, MID, PALETTE, Picture, TITLE_SIZE, X_LABEL_AREA,
    Y_LABEL_AREA, colour_map, decimals_for, emptiest_corner, nice_step, register_bundled_font,
    render_png_svg,
};
use crate::sweep::Point;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::fmt::Write as _;
use std::ops::Range;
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
/// A y axis turns logarithmic when its largest value exceeds its smallest by this factor.
const LOG_RATIO: f64 = 100.0;

/// Draws the sweep's figures into `dir` (created if missing) and returns the files written:
/// `sweep-heatmap`, `sweep-lines` and, for a chain, `sweep-chain`, each as `.png` and `.svg`.
/// No point, no figure.
pub fn write_sweep_plots(dir: &Path, points: &[Point]) -> Result<Vec<PathBuf>, SweepPlotError> {
    if points.is_empty() {
        return Ok(Vec::new());
    }
    register_bundled_font().map_err(|_| SweepPlotError::Font)?;
    std::fs::create_dir_all(dir).map_err(|source| SweepPlotError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let sweep = Sweep::new(points);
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
    fn new(points: &[Point]) -> Self {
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
    fn size(self, s: &Sweep) -> (u32, u32) {
        match self {
            Kind::Heatmap => {
                let w = 2 * (260 + 110 * s.lat.len() as u32);
                let h = 200 + 90 * s.loss.len() as u32;
                (w.clamp(1400, 2600), h.clamp(520, 1200))
            }
            Kind::Lines | Kind::Chain => (1600, 720),
        }
    }
}

/// A value range with its mapping to [0, 1], linear or logarithmic.
#[derive(Debug, Clone, Copy)]
struct Scale {
    lo: f64,
    hi: f64,
    log: bool,
}

impl Scale {
    /// The range of the finite `values`: logarithmic when they are positive and span more than
    /// [`LOG_RATIO`]. On a linear scale, non-negative values take in 0 when the smallest is at
    /// most `zero_within` times the largest (1: always). `pad` widens the range by 6 % (a
    /// fraction of its decades on a log scale), never below 0 for non-negative values.
    fn fit(values: impl Iterator<Item = f64>, pad: bool, zero_within: f64) -> Self {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            return Self {
                lo: 0.0,
                hi: 1.0,
                log: false,
            };
        }
        if lo > 0.0 && hi / lo > LOG_RATIO {
            if !pad {
                return Self { lo, hi, log: true };
            }
            let f = (hi / lo).powf(0.04);
            // Out to a 1-2-5 value when it is near, so that both ends carry a tick.
            let snap = |v: f64, down: bool| {
                let k = v.log10().floor();
                let near = [1.0, 2.0, 5.0, 10.0]
                    .into_iter()
                    .map(|m| m * 10f64.powf(k))
                    .filter(|t| if down { *t <= v } else { *t >= v })
                    .min_by(|a, b| (a / v).ln().abs().total_cmp(&(b / v).ln().abs()));
                near.filter(|t| (t / v).ln().abs() < 1.5f64.ln())
                    .unwrap_or(v)
            };
            return Self {
                lo: snap(lo / f, true),
                hi: snap(hi * f, false),
                log: true,
            };
        }
        if lo >= 0.0 && lo <= zero_within * hi {
            lo = 0.0;
        }
        let span = hi - lo;
        if span <= 1e-9 * hi.abs().max(lo.abs()).max(1e-12) {
            let d = 0.5 * hi.abs().max(1e-3);
            let lo = if lo >= 0.0 && lo - d < 0.0 {
                0.0
            } else {
                lo - d
            };
            return Self {
                lo,
                hi: hi + d,
                log: false,
            };
        }
        let p = if pad { 0.06 * span } else { 0.0 };
        Self {
            lo: if lo >= 0.0 && lo - p < 0.0 {
                0.0
            } else {
                lo - p
            },
            hi: hi + p,
            log: false,
        }
    }

    /// Position of `v` in the range, 0 at `lo`, 1 at `hi`.
    fn u(&self, v: f64) -> f64 {
        if self.log {
            (v.max(self.lo).ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        }
    }

    /// Labelled ticks and light mesh points inside the range.
    fn ticks(&self) -> (Vec<(f64, String)>, Vec<f64>) {
        let inside = |v: &f64| *v >= self.lo * (1.0 - 1e-9) && *v <= self.hi * (1.0 + 1e-9);
        if self.log {
            let (k0, k1) = (
                self.lo.log10().floor() as i32,
                self.hi.log10().ceil() as i32,
            );
            let decade = |ms: &[f64]| -> Vec<f64> {
                (k0..=k1)
                    .flat_map(|k| ms.iter().map(move |m| m * 10f64.powi(k)))
                    .filter(inside)
                    .collect()
            };
            let mut bold = decade(&[1.0, 2.0, 5.0]);
            if bold.len() > 10 {
                bold = decade(&[1.0]);
            } else if bold.len() < 2 {
                bold = decade(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
            }
            let light = decade(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
            let labelled = bold.into_iter().map(|v| (v, log_label(v))).collect();
            (labelled, light)
        } else {
            let step = nice_step((self.hi - self.lo) / 6.0);
            let d = decimals_for(step);
            let first = (self.lo / step).ceil() as i64;
            let last = (self.hi / step).floor() as i64;
            let bold = (first..=last)
                .map(|k| {
                    let v = k as f64 * step;
                    (v, format!("{:.*}", d, v + 0.0))
                })
                .collect();
            let light = (2 * first - 1..=2 * last + 1)
                .map(|k| (k as f64 + 0.0) * 0.5 * step)
                .filter(inside)
                .collect();
            (bold, light)
        }
    }
}

/// `v` to 4 significant digits (at most 4 decimals): `13.28`, `0.8123`, `1234`.
fn cell_text(v: f64) -> String {
    let d = (3.0 - v.abs().max(1e-12).log10().floor()).clamp(0.0, 4.0);
    format!("{:.*}", d as usize, v + 0.0)
}

/// An axis over a [`Scale`] with the ticks (bold, labelled) and mesh lines (light) we choose:
/// one type for linear and log axes, so that one function draws either.
struct Axis {
    scale: Scale,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl Axis {
    fn new(scale: Scale, bold: Vec<f64>, light: Vec<f64>) -> Self {
        Self { scale, bold, light }
    }

    /// A linear axis over `lo..hi` with ticks at `bold`.
    fn linear(lo: f64, hi: f64, bold: Vec<f64>) -> Self {
        Self::new(Scale { lo, hi, log: false }, bold, Vec::new())
    }
}

impl Ranged for Axis {
    type ValueType = f64;
    type FormatOption = DefaultFormatting;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let u = self.scale.u(*v);
        let len = f64::from(limit.1 - limit.0);
        if !u.is_finite() {
            return limit.0;
        }
        limit.0 + (len * u + 1e-3 * len.signum()).floor() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.scale.lo..self.scale.hi
    }
}

/// A tick on a log axis: `0.05`, `2`, `100`, `2e5`.
fn log_label(v: f64) -> String {
    if v >= 1e5 {
        format!("{v:.0e}")
    } else if v >= 1.0 {
        format!("{v:.0}")
    } else {
        format!("{:.*}", (-v.log10()).ceil() as usize, v)
    }
}

/// The label of the tick nearest to `v`.
fn tick_label(ticks: &[(f64, String)], v: f64) -> String {
    ticks
        .iter()
        .min_by(|a, b| (a.0 - v).abs().total_cmp(&(b.0 - v).abs()))
        .map(|t| t.1.clone())
        .unwrap_or_default()
}

/// Black or white, whichever reads better on `c`.
fn text_on(c: RGBColor) -> RGBColor {
    let lum = 0.299 * f64::from(c.0) + 0.587 * f64::from(c.1) + 0.114 * f64::from(c.2);
    if lum < 140.0 { WHITE } else { BLACK }
}

/// One panel of the heat map.
struct HeatPanel {
    caption: String,
    /// Per cell (`loss * lat + lat`): the colour position in [0, 1] and two lines of text.
    cells: Vec<Option<(f64, String, String)>>,
    /// Colour of a position in [0, 1].
    colour: fn(f64) -> RGBColor,
    /// Colour bar ticks at positions in [0, 1].
    bar_ticks: Vec<(f64, String)>,
}

/// One line of a line panel: a median and a min-max band over seeds at each x.
struct Series {
    label: String,
    colour: RGBColor,
    points: Vec<(f64, Option<Stat>)>,
}

/// A panel of lines against a numeric x with ticks at the given values.
struct LinePanel {
    caption: String,
    x_desc: String,
    y_desc: String,
    x_ticks: Vec<(f64, String)>,
    series: Vec<Series>,
    /// Draw the min-max band and name it so in the legend.
    band: Option<String>,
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

    fn draw_heatmap<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let per = if self.followers > 0 {
            format!(" × {} followers", self.followers)
        } else {
            String::new()
        };
        let area = root.titled(
            &format!(
                "{}: latency × loss, over {}{per}{}",
                self.scenario,
                self.seeds_text(),
                self.left_out()
            ),
            (FONT, TITLE_SIZE),
        )?;
        let note = |c: &Cell| {
            if c.failed > 0 {
                format!("{}/{} runs failed", c.failed, c.runs)
            } else if c.diverged > 0 {
                format!("{} diverged, left out", c.diverged)
            } else {
                String::new()
            }
        };
        // From 0, so that a few percent between cells does not look like the whole range.
        let rms = Scale::fit(self.cells.iter().filter_map(Cell::mean_l), false, 1.0);
        let (ticks, _) = rms.ticks();
        let rms_panel = HeatPanel {
            caption: if rms.log {
                "mean RMS |l − l_d| [px], log colour scale".to_owned()
            } else {
                "mean RMS |l − l_d| [px]".to_owned()
            },
            cells: self
                .cells
                .iter()
                .map(|c| c.mean_l().map(|v| (rms.u(v), cell_text(v), note(c))))
                .collect(),
            colour: colour_map,
            bar_ticks: ticks.into_iter().map(|(v, s)| (rms.u(v), s)).collect(),
        };
        let band_panel = HeatPanel {
            caption: "stayed within the formation band [% of (seed, follower)]".to_owned(),
            cells: self
                .cells
                .iter()
                .map(|c| {
                    c.band_fraction().map(|f| {
                        // A diverged follower counts here (it left the band), so no note on it.
                        let note = if c.failed > 0 {
                            format!("{}/{} runs failed", c.failed, c.runs)
                        } else {
                            format!("{} of {}", c.in_band, c.pairs)
                        };
                        (f, format!("{:.0} %", 100.0 * f), note)
                    })
                })
                .collect(),
            colour: |u| colour_map(1.0 - u),
            bar_ticks: (0..=4)
                .map(|k| (f64::from(k) / 4.0, format!("{}", 25 * k)))
                .collect(),
        };
        let panels = area.split_evenly((1, 2));
        self.heat_panel(&panels[0], &rms_panel)?;
        self.heat_panel(&panels[1], &band_panel)?;
        Ok(())
    }

    fn heat_panel<DB: DrawingBackend>(
        &self,
        panel: &DrawingArea<DB, Shift>,
        hp: &HeatPanel,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let (nx, ny) = (self.lat.len(), self.loss.len());
        let area = panel.titled(&hp.caption, (FONT, 20))?;
        let (w, _) = area.dim_in_pixel();
        let (main, bar) = area.split_horizontally(w.saturating_sub(120));
        let keys = |n: usize| (0..n).map(|i| i as f64).collect::<Vec<_>>();
        let mut chart = ChartBuilder::on(&main)
            .margin(MARGIN)
            .x_label_area_size(X_LABEL_AREA)
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(
                Axis::linear(-0.5, nx as f64 - 0.5, keys(nx)),
                Axis::linear(-0.5, ny as f64 - 0.5, keys(ny)),
            )?;
        let lat_label = |v: &f64| number(self.lat[v.round().clamp(0.0, (nx - 1) as f64) as usize]);
        let loss_label =
            |v: &f64| number(self.loss[v.round().clamp(0.0, (ny - 1) as f64) as usize]);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("latency [ms]")
            .y_desc("Bernoulli loss probability")
            .x_label_formatter(&lat_label)
            .y_label_formatter(&loss_label)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .draw()?;
        let (pw, ph) = chart.plotting_area().dim_in_pixel();
        let (cw, ch) = (f64::from(pw) / nx as f64, f64::from(ph) / ny as f64);
        let size = (0.24 * ch).min(0.2 * cw).min(26.0);
        // A note fits its cell's width (a DejaVu character is about 0.55 em wide).
        let small_for = |note: &str| {
            (0.7 * size)
                .max(11.0)
                .min(0.85 * cw / (0.55 * note.chars().count().max(1) as f64))
        };
        for j in 0..ny {
            for i in 0..nx {
                let (x, y) = (i as f64, j as f64);
                let rect = [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)];
                let cell = &hp.cells[j * nx + i];
                let fill = cell.as_ref().map_or(LIGHT, |c| (hp.colour)(c.0));
                chart.draw_series([
                    Rectangle::new(rect, fill.filled()),
                    Rectangle::new(rect, WHITE.stroke_width(2)),
                ])?;
                if size < 9.0 {
                    continue;
                }
                let ink = text_on(fill);
                let centred = Pos::new(HPos::Center, VPos::Center);
                let (main_text, note) = if let Some((_, v, n)) = cell {
                    (v.clone(), n.clone())
                } else {
                    let c = self.cell(i, j);
                    let why = if c.runs == 0 {
                        "no run".to_owned()
                    } else if c.failed == c.runs {
                        format!("{}/{} runs failed", c.failed, c.runs)
                    } else {
                        "no finite value".to_owned()
                    };
                    ("—".to_owned(), why)
                };
                let big = (FONT, size).into_font().color(&ink).pos(centred);
                let small = small_for(&note);
                let little = (FONT, small).into_font().color(&ink).pos(centred);
                let off = if note.is_empty() {
                    0
                } else {
                    (0.35 * size) as i32
                };
                chart.draw_series(std::iter::once(
                    EmptyElement::at((x, y)) + Text::new(main_text, (0, -off), big),
                ))?;
                if !note.is_empty() && small >= 9.0 {
                    let below = (0.45 * size + 0.5 * small) as i32;
                    chart.draw_series(std::iter::once(
                        EmptyElement::at((x, y)) + Text::new(note, (0, below), little),
                    ))?;
                }
            }
        }

        if hp.cells.iter().all(Option::is_none) {
            return Ok(()); // nothing to read off a colour bar
        }
        // The colour bar, level with the cells; its ticks drawn by hand, because the mesh's
        // tick marks beside a label read as minus signs.
        let mut cb = ChartBuilder::on(&bar)
            .margin(MARGIN)
            .margin_left(10)
            .margin_right(70)
            .x_label_area_size(X_LABEL_AREA)
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
        cb.draw_series((0..STRIPS).map(|k| {
            let (u0, u1) = (k as f64 / STRIPS as f64, (k + 1) as f64 / STRIPS as f64);
            Rectangle::new(
                [(0.0, u0), (1.0, u1)],
                (hp.colour)(0.5 * (u0 + u1)).filled(),
            )
        }))?;
        cb.draw_series(std::iter::once(Rectangle::new(
            [(0.0, 0.0), (1.0, 1.0)],
            DARK.stroke_width(1),
        )))?;
        let left = Pos::new(HPos::Left, VPos::Center);
        cb.draw_series(hp.bar_ticks.iter().map(|(u, label)| {
            EmptyElement::at((1.0, *u))
                + PathElement::new(vec![(0, 0), (6, 0)], DARK.stroke_width(1))
                + Text::new(
                    label.clone(),
                    (10, 0),
                    (FONT, 15).into_font().color(&BLACK).pos(left),
                )
        }))?;
        Ok(())
    }

    fn draw_lines<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let per = if self.followers > 1 {
            format!(" of the mean over {} followers", self.followers)
        } else {
            String::new()
        };
        let area = root.titled(
            &format!(
                "{}: error against latency, {}{per}{}",
                self.scenario,
                self.over_seeds(),
                self.left_out()
            ),
            (FONT, TITLE_SIZE),
        )?;
        let x_ticks: Vec<(f64, String)> = self.lat.iter().map(|l| (*l, number(*l))).collect();
        let band = (self.seeds > 1).then(|| format!("min–max over {}", self.seeds_text()));
        let panels = area.split_evenly((1, 2));
        let make = |caption: &str, y_desc: &str, value: fn(&Run) -> Option<f64>| LinePanel {
            caption: caption.to_owned(),
            x_desc: "latency [ms]".to_owned(),
            y_desc: y_desc.to_owned(),
            x_ticks: x_ticks.clone(),
            series: self.lines_by_loss(value),
            band: band.clone(),
        };
        line_panel(
            &panels[0],
            &make("separation error", "RMS |l − l_d| [px]", |r| r.rms_l),
            joined,
        )?;
        line_panel(
            &panels[1],
            &make("bearing error", "RMS |φ − φ_d| [rad]", |r| r.rms_phi),
            joined,
        )?;
        Ok(())
    }

    fn draw_chain<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let area = root.titled(
            &format!(
                "{}: RMS separation error along the chain, {}{}",
                self.scenario,
                self.over_seeds(),
                self.left_out()
            ),
            (FONT, TITLE_SIZE),
        )?;
        let x_ticks: Vec<(f64, String)> = (1..=self.max_depth)
            .map(|d| (f64::from(d), d.to_string()))
            .collect();
        let (nx, ny) = (self.lat.len(), self.loss.len());
        let by_latency = LinePanel {
            caption: format!("loss {}, one line per latency", number(self.loss[0])),
            x_desc: "depth in the formation tree (1 = follows the leader)".to_owned(),
            y_desc: "RMS |l − l_d| [px]".to_owned(),
            x_ticks: x_ticks.clone(),
            series: (0..nx)
                .map(|i| Series {
                    label: format!("{} ms", number(self.lat[i])),
                    colour: Self::line_colour(i, nx),
                    points: self.chain_points(i, 0),
                })
                .collect(),
            band: None,
        };
        let by_loss = LinePanel {
            caption: format!("latency {} ms, one line per loss", number(self.lat[nx - 1])),
            x_desc: by_latency.x_desc.clone(),
            y_desc: by_latency.y_desc.clone(),
            x_ticks,
            series: (0..ny)
                .map(|j| Series {
                    label: format!("loss {}", number(self.loss[j])),
                    colour: Self::line_colour(j, ny),
                    points: self.chain_points(nx - 1, j),
                })
                .collect(),
            band: None,
        };
        let panels = area.split_evenly((1, 2));
        line_panel(&panels[0], &by_latency, joined)?;
        line_panel(&panels[1], &by_loss, joined)?;
        Ok(())
    }
}

/// Draws `lp` on `panel`, with a log y axis when its values span more than two decades.
fn line_panel<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    lp: &LinePanel,
    joined: bool,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let stats = lp
        .series
        .iter()
        .flat_map(|s| s.points.iter().filter_map(|p| p.1));
    let values = stats.flat_map(|s| [s.median, s.min, s.max]);
    let scale = Scale::fit(values, true, 0.5);
    let (ticks, light) = scale.ticks();
    let y = Axis::new(scale, ticks.iter().map(|t| t.0).collect(), light);
    line_panel_on(panel, lp, y, &ticks, joined)
}

fn line_panel_on<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    lp: &LinePanel,
    y: Axis,
    y_ticks: &[(f64, String)],
    joined: bool,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let scale = y.scale;
    let xs: Vec<f64> = lp.x_ticks.iter().map(|t| t.0).collect();
    let (x0, x1) = match (xs.first(), xs.last()) {
        (Some(a), Some(b)) if b > a => (a - 0.05 * (b - a), b + 0.05 * (b - a)),
        (Some(a), _) => (a - a.abs().max(1.0), a + a.abs().max(1.0)),
        _ => (0.0, 1.0),
    };
    let mut chart = ChartBuilder::on(panel)
        .caption(&lp.caption, (FONT, 20))
        .margin(MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(Axis::linear(x0, x1, xs), y)?;
    let x_label = |v: &f64| tick_label(&lp.x_ticks, *v);
    let y_label = |v: &f64| tick_label(y_ticks, *v);
    let y_desc = if scale.log {
        format!("{} (log scale)", lp.y_desc)
    } else {
        lp.y_desc.clone()
    };
    chart
        .configure_mesh()
        .x_desc(lp.x_desc.as_str())
        .y_desc(y_desc)
        .x_label_formatter(&x_label)
        .y_label_formatter(&y_label)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .bold_line_style(MID)
        .light_line_style(LIGHT)
        .draw()?;
    // A log axis cannot show a value at or below 0: such points sit on its floor.
    let clamp = |v: f64| if scale.log { v.max(scale.lo) } else { v };

    // Bands first, so that no line is hidden under another series' band.
    if lp.band.is_some() {
        for s in &lp.series {
            for run in runs(&s.points) {
                if run.len() < 2 {
                    continue;
                }
                let upper = run.iter().map(|(x, st)| (*x, clamp(st.max)));
                let lower = run.iter().rev().map(|(x, st)| (*x, clamp(st.min)));
                let poly: Vec<(f64, f64)> = upper.chain(lower).collect();
                chart.draw_series(std::iter::once(Polygon::new(
                    poly,
                    s.colour.mix(0.18).filled(),
                )))?;
            }
        }
    }
    for s in &lp.series {
        let col = s.colour;
        let style = col.stroke_width(2);
        for run in runs(&s.points) {
            let pts: Vec<(f64, f64)> = run.iter().map(|(x, st)| (*x, clamp(st.median))).collect();
            if joined {
                chart.draw_series(LineSeries::new(pts.clone(), style))?;
            } else {
                chart.draw_series(
                    pts.windows(2)
                        .map(|w| PathElement::new(vec![w[0], w[1]], style)),
                )?;
            }
            // A lone point has no band: its spread is a whisker, when longer than its marker.
            let tall = |x: f64, st: Stat| {
                let (lo, hi) = (
                    chart.backend_coord(&(x, clamp(st.min))),
                    chart.backend_coord(&(x, clamp(st.max))),
                );
                (lo.1 - hi.1).abs() > 16
            };
            if lp.band.is_some() && run.len() == 1 && tall(run[0].0, run[0].1) {
                let (x, st) = run[0];
                let whisker = col.mix(0.6).stroke_width(2);
                let cap = |v: f64| {
                    EmptyElement::at((x, clamp(v)))
                        + PathElement::new(vec![(-6, 0), (6, 0)], whisker)
                };
                chart.draw_series([PathElement::new(
                    vec![(x, clamp(st.min)), (x, clamp(st.max))],
                    whisker,
                )])?;
                chart.draw_series([cap(st.min), cap(st.max)])?;
            }
        }
    }
    // Markers after every line, so that none hides under a later line.
    for (k, s) in lp.series.iter().enumerate() {
        let col = s.colour;
        let (shape, filled) = marker(k);
        let fill = if filled {
            col.filled()
        } else {
            TRANSPARENT.filled()
        };
        let outline: Vec<(i32, i32)> = shape.iter().chain(shape.first()).copied().collect();
        let pen = col.stroke_width(2);
        let at = |p: (f64, f64)| {
            EmptyElement::at(p)
                + Polygon::new(shape.clone(), fill)
                + PathElement::new(outline.clone(), pen)
        };
        let shift = |v: &[(i32, i32)]| v.iter().map(|(x, y)| (x + 11, *y)).collect::<Vec<_>>();
        let (shape_l, outline_l) = (shift(&shape), shift(&outline));
        chart
            .draw_series(
                s.points
                    .iter()
                    .filter_map(|(x, st)| st.map(|st| at((*x, clamp(st.median))))),
            )?
            .label(s.label.as_str())
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (22, 0)], pen)
                    + Polygon::new(shape_l.clone(), fill)
                    + PathElement::new(outline_l.clone(), pen)
            });
    }
    if let Some(b) = &lp.band {
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(b.as_str())
            .legend(|(x, y)| {
                Rectangle::new([(x, y - 6), (x + 22, y + 6)], GREY.mix(0.35).filled())
            });
    }
    let drawn = lp
        .series
        .iter()
        .any(|s| s.points.iter().any(|p| p.1.is_some()));
    if drawn {
        // The legend's corner in the axes' own (log where log) units.
        let t = |v: f64| if scale.log { v.ln() } else { v };
        let pts = lp.series.iter().flat_map(|s| {
            s.points
                .iter()
                .filter_map(|(x, st)| st.map(|st| (*x, t(clamp(st.median)))))
        });
        chart
            .configure_series_labels()
            .position(emptiest_corner(pts, (x0, x1), (t(scale.lo), t(scale.hi))))
            .margin(10)
            .label_font((FONT, 15))
            .background_style(WHITE.mix(0.85))
            .border_style(MID)
            .draw()?;
    } else {
        let centred = Pos::new(HPos::Center, VPos::Center);
        chart.draw_series(std::iter::once(Text::new(
            "no successful run",
            (0.5 * (x0 + x1), scale_mid(scale)),
            (FONT, 20).into_font().color(&DARK).pos(centred),
        )))?;
    }
    Ok(())
}

/// The marker of the `k`-th series, as a pixel outline around 0 and whether it is filled: shapes
/// and fills differ, so that series whose lines coincide still show each one.
fn marker(k: usize) -> (Vec<(i32, i32)>, bool) {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, TAU};
    let polygon = |n: usize, r: f64, turn: f64| -> Vec<(i32, i32)> {
        (0..n)
            .map(|i| {
                let a = turn + TAU * i as f64 / n as f64;
                ((r * a.cos()).round() as i32, (-r * a.sin()).round() as i32)
            })
            .collect()
    };
    match k % 6 {
        0 => (polygon(16, 4.5, 0.0), true),
        1 => (polygon(4, 8.0, FRAC_PI_4), false),
        2 => (polygon(3, 6.5, FRAC_PI_2), true),
        3 => (polygon(4, 8.0, 0.0), false),
        4 => (polygon(16, 7.0, 0.0), false),
        _ => (polygon(4, 6.0, FRAC_PI_4), true),
    }
}

/// The middle of the range, geometric on a log scale.
fn scale_mid(s: Scale) -> f64 {
    if s.log {
        (s.lo * s.hi).sqrt()
    } else {
        0.5 * (s.lo + s.hi)
    }
}

/// The stretches of consecutive points that have a value.
fn runs(points: &[(f64, Option<Stat>)]) -> Vec<Vec<(f64, Stat)>> {
    let mut out: Vec<Vec<(f64, Stat)>> = Vec::new();
    let mut open = false;
    for (x, st) in points {
        match st {
            Some(st) if open => out.last_mut().expect("open").push((*x, *st)),
            Some(st) => {
                out.push(vec![(*x, *st)]);
                open = true;
            }
            None => open = false,
        }
    }
    out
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
    render_png_svg(dir, stem, kind.size(sweep), &Shown(sweep, kind), files)
        .map_err(|(path, message)| SweepPlotError::Draw { path, message })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::{FollowerSummary, LeaderSummary, LinkSummary, Summary};
    use approx::assert_relative_eq;

    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!(
            "formation-sweep-plots-{name}-{}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// A summary of `n` followers in a chain whose RMS errors grow with latency (over more
    /// than two decades at 100 ms), loss and depth, and a little with the seed.
    fn summary(lat: f64, loss: f64, seed: u64, n: u32) -> Summary {
        let followers = (1..=n)
            .map(|id| {
                let e = (1.0 + lat) * (1.0 + 3.0 * loss) * f64::from(id) + 0.1 * seed as f64;
                FollowerSummary {
                    id,
                    parent: id - 1,
                    final_err_l: 0.1 * e,
                    final_err_phi: 0.01 * e,
                    peak_err_l: 4.0 * e,
                    rms_err_l: e,
                    rms_err_phi: 0.02 * e,
                    max_err_phi: 0.1 * e,
                    settling_time_s: Some(e),
                    within_band: e < 5.0,
                    time_in_band: 0.5,
                }
            })
            .collect();
        let links = (1..=n)
            .map(|id| LinkSummary {
                follower: id,
                parent: id - 1,
                sent: 100,
                dropped: (100.0 * loss) as u64,
                loss_rate: loss,
                mean_delay_s: lat * 1e-3,
                max_delay_s: lat * 1e-3,
                longest_outage_s: 0.0,
            })
            .collect();
        Summary {
            scenario: "synthetic".into(),
            dt: 0.01,
            steps: 100,
            robots: Vec::new(),
            followers,
            leader: LeaderSummary {
                final_tracking_err: 0.0,
                max_tracking_err: 0.0,
            },
            links,
            processes: None,
        }
    }

    fn grid(lat: &[f64], loss: &[f64], seeds: u64, n: u32) -> Vec<Point> {
        let mut v = Vec::new();
        for &l in lat {
            for &p in loss {
                for seed in 0..seeds {
                    v.push(Point {
                        latency_ms: l,
                        loss: p,
                        seed,
                        summary: Some(summary(l, p, seed, n)),
                        status: "ok",
                        reason: String::new(),
                        depth: (1..=n).collect(),
                    });
                }
            }
        }
        v
    }

    fn assert_figures(files: &[PathBuf], stems: &[&str]) {
        assert_eq!(files.len(), 2 * stems.len(), "{files:?}");
        for stem in stems {
            let find = |ext: &str| {
                files
                    .iter()
                    .find(|f| f.ends_with(format!("{stem}.{ext}")))
                    .unwrap_or_else(|| panic!("no {stem}.{ext} in {files:?}"))
            };
            let png = std::fs::read(find("png")).unwrap();
            assert!(png.len() > 1000, "{stem}.png is {} bytes", png.len());
            assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
            let svg = std::fs::read_to_string(find("svg")).unwrap();
            assert!(svg.contains("<svg") && svg.len() > 1000, "{stem}.svg");
        }
    }

    #[test]
    fn a_three_by_three_grid_of_a_chain_gets_all_three_figures() {
        let dir = temp_dir("3x3");
        let points = grid(&[0.0, 20.0, 100.0], &[0.0, 0.1, 0.3], 2, 4);
        let files = write_sweep_plots(&dir, &points).unwrap();
        assert_figures(&files, &["sweep-heatmap", "sweep-lines", "sweep-chain"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_single_point_without_a_chain_gets_a_heatmap_and_lines_only() {
        let dir = temp_dir("1x1");
        let points = grid(&[50.0], &[0.2], 1, 2);
        let files = write_sweep_plots(&dir, &points).unwrap();
        assert_figures(&files, &["sweep-heatmap", "sweep-lines"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn failed_and_diverged_runs_are_left_out_and_counted() {
        let dir = temp_dir("failed");
        let mut points = grid(&[0.0, 10.0], &[0.0, 0.5], 2, 3);
        // Every run of one cell fails, one run of another blows up.
        for p in &mut points {
            if p.latency_ms == 10.0 && p.loss == 0.5 {
                p.summary = None;
            }
        }
        points[0].summary.as_mut().unwrap().followers[2].rms_err_l = f64::NAN;
        let sweep = Sweep::new(&points);
        assert_eq!((sweep.failed, sweep.diverged, sweep.runs), (2, 1, 8));
        assert!(sweep.cell(1, 1).mean_l().is_none());
        // Cell (0 ms, loss 0): seeds 0 and 1, followers 1..3 (one of seed 0 NaN).
        let c = sweep.cell(0, 0);
        assert_relative_eq!(
            c.mean_l().unwrap(),
            (1.0 + 2.0 + 1.1 + 2.1 + 3.1) / 5.0,
            epsilon = 1e-12
        );
        let files = write_sweep_plots(&dir, &points).unwrap();
        assert_figures(&files, &["sweep-heatmap", "sweep-lines", "sweep-chain"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_sweep_whose_every_run_failed_still_draws_its_grid() {
        let dir = temp_dir("all-failed");
        let mut points = grid(&[0.0, 10.0], &[0.1], 1, 1);
        for p in &mut points {
            p.summary = None;
        }
        let files = write_sweep_plots(&dir, &points).unwrap();
        assert_figures(&files, &["sweep-heatmap", "sweep-lines"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn no_point_no_figure() {
        assert!(
            write_sweep_plots(&temp_dir("empty"), &[])
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        let s = spread(vec![4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_relative_eq!(s.median, 2.5, epsilon = 1e-12);
        assert_eq!((s.min, s.max), (1.0, 4.0));
        assert!(spread(Vec::new()).is_none());
    }

    #[test]
    fn values_spanning_more_than_two_decades_get_a_log_scale() {
        assert!(Scale::fit([0.5, 80.0].into_iter(), true, 0.5).log);
        assert!(!Scale::fit([1.0, 80.0].into_iter(), true, 0.5).log);
        let s = Scale::fit([0.01, 30.0].into_iter(), true, 0.5);
        let (ticks, _) = s.ticks();
        let labels: Vec<&str> = ticks.iter().map(|t| t.1.as_str()).collect();
        assert!(
            labels.contains(&"0.01") && labels.contains(&"10"),
            "{labels:?}"
        );
    }
}
