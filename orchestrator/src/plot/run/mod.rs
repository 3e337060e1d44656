//! Figures of a run, each as PNG and SVG, drawn from the thinned traces of its log: gathered on
//! the log sink's writer thread while the run writes the log ([`TraceTap`], so that a run reads
//! nothing back), or from the log on disk (`formation plot`), which give the same figures:
//!
//! * `trajectories`: every robot's x-y path at equal axis scale, the leader's reference path
//!   dashed grey, a hollow circle at each start, oriented triangles for the poses at a few
//!   instants (as many as fit without piling up: triangles are sized to the data's extent and
//!   instants closer than a few triangle lengths along the leader's path are dropped) and thin
//!   grey links from each follower to its parent at those instants (the formation's shape);
//! * `errors`: against time, `l - l_d` [px] and `wrap(phi - phi_d)` [rad] of every follower
//!   (left; the bearing error broken where it wraps at +-pi, its axis fixed to [-pi, pi] once
//!   it gets there) and `|l - l_d|`, `|phi - phi_d|` on log axes (right) with the settling band
//!   and each follower's settling time marked (a dot where it enters the band for good, from
//!   `summary.json` beside the log or, failing that, found from the log as the metrics find
//!   it); beyond [`ERROR_LINES`] followers only the first ones are drawn, plus a grey band for
//!   the largest |error| over all of them;
//! * `estimates` (dynamic level only): the mass and inertia estimates `m_hat` [kg], `I_hat`
//!   [kg px^2] of every robot against time, the true values dashed; beyond [`LEGEND_ROBOTS`]
//!   robots, the leader and the followers the errors figure draws, over a grey band that spans
//!   every follower's estimate at each instant.
//!
//! The three figures render on threads of their own. A fleet coloured by index is drawn in
//! 1 px lines, which the bitmap backend draws as lines where it fills wider strokes as polygons.
//!
//! Followers differ by dash as well as by colour, so that coinciding curves stay apart; every
//! legend sits above the axes. Sizes follow a [`FigureSize`] (default [`FigureSize::Screen`]).

mod errors;
mod trajectories;

#[cfg(test)]
mod tests;

use super::axes::{Axis, Scale};
use super::draw::DrawResult;
use super::render::{Picture, render_png_svg};
use super::style::{FigureSize, PALETTE, Pen, Stroke, Style, colour_map, register_bundled_font};
use crate::record::log::{LogError, LogHeader, LogReader};
use crate::record::metrics::Summary;
use crate::record::traces::Traces;
pub use crate::record::traces::{ERROR_LINES, MAX_POINTS, TraceTap};
use crate::spec::RunSpec;
use ipc_types::Level;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Robots named in a legend; beyond, a colour map by index replaces the names.
pub const LEGEND_ROBOTS: usize = 12;
/// Points of the sampled reference path.
const REFERENCE_POINTS: usize = 2000;

/// Errors of [`write_plots`].
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The log could not be read.
    #[error("reading {path}: {source}")]
    Log {
        /// The log file.
        path: PathBuf,
        /// What went wrong.
        source: LogError,
    },
    /// The output directory could not be created.
    #[error("creating {path}: {source}")]
    Io {
        /// The directory.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// The log does not belong to this scenario: its robot count differs.
    #[error("the log has {log} robots per step but the scenario has {spec}")]
    RobotCount {
        /// Robots in the log (header or a record).
        log: usize,
        /// Robots in the scenario.
        spec: usize,
    },
    /// The run folder's scenario cannot be loaded.
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// The log holds a header but no step.
    #[error("the log holds no step")]
    Empty,
    /// The bundled font could not be registered.
    #[error("the bundled font could not be loaded")]
    Font,
    /// The thread drawing a figure panicked.
    #[error("a figure's drawing thread panicked")]
    Panicked,
    /// A figure could not be drawn or written.
    #[error("drawing {path}: {message}")]
    Draw {
        /// The figure file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// Draws the figures of the run folder `dir` again, from its `scenario.toml` and `log.bin`, for
/// a printed `size` (`formation plot DIR`): after a run made with `--no-plots`, or for a paper.
pub fn redraw(dir: &Path, size: FigureSize) -> Result<Vec<PathBuf>, PlotError> {
    let loaded = crate::scenario::load_file(
        &dir.join("scenario.toml"),
        &crate::scenario::Overrides::default(),
    )?;
    write_plots_sized(dir, &dir.join("log.bin"), &loaded.spec, size)
}

/// [`write_plots_sized`] at the default [`FigureSize::Screen`].
pub fn write_plots(dir: &Path, log: &Path, spec: &RunSpec) -> Result<Vec<PathBuf>, PlotError> {
    write_plots_sized(dir, log, spec, FigureSize::default())
}

/// Draws the figures of the run of `spec` logged in `log` into `dir` (created if missing) for a
/// printed `size`, and returns the files written: `trajectories`, `errors` and, at the dynamic
/// level, `estimates`, each as `.png` and `.svg`. The settling times come from the
/// `summary.json` beside the log, if it is this run's.
pub fn write_plots_sized(
    dir: &Path,
    log: &Path,
    spec: &RunSpec,
    size: FigureSize,
) -> Result<Vec<PathBuf>, PlotError> {
    let tap = read_traces(log, spec)?;
    let summary = log.parent().and_then(|d| {
        let text = std::fs::read_to_string(d.join("summary.json")).ok()?;
        serde_json::from_str::<Summary>(&text).ok()
    });
    draw_plots(dir, spec, tap, summary.as_ref(), size)
}

/// Draws the figures of a run of `spec` from the traces `tap` gathered and the run's `summary`
/// into `dir`, as [`write_plots_sized`] does from the log on disk (the same figures: the tap saw
/// the same records). What a run does when its log is written, with no log to read back.
pub fn draw_plots(
    dir: &Path,
    spec: &RunSpec,
    tap: TraceTap,
    summary: Option<&Summary>,
    size: FigureSize,
) -> Result<Vec<PathBuf>, PlotError> {
    if !register_bundled_font() {
        return Err(PlotError::Font);
    }
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let (header, traces) = tap.finish().ok_or(PlotError::Empty)?;
    let fig = Figure::new(spec, &header, traces, summary, size);
    let mut kinds = vec![
        ("trajectories", Kind::Trajectories),
        ("errors", Kind::Errors),
    ];
    if spec.plant.level == Level::Dynamic {
        kinds.push(("estimates", Kind::Estimates));
    }
    render_all(dir, &fig, &kinds)
}

/// Renders the figures `kinds` of `fig` into `dir`, each on a thread of its own (they share
/// only the read-only traces), and returns the files in the order of `kinds`.
fn render_all(dir: &Path, fig: &Figure, kinds: &[(&str, Kind)]) -> Result<Vec<PathBuf>, PlotError> {
    let size = fig.st.size;
    let rendered: Vec<Result<Vec<PathBuf>, PlotError>> = std::thread::scope(|scope| {
        let jobs: Vec<_> = kinds
            .iter()
            .map(|&(stem, kind)| {
                scope.spawn(move || {
                    let mut files = Vec::new();
                    render_png_svg(
                        dir,
                        stem,
                        fig.size_px(kind),
                        size,
                        &Shown(fig, kind),
                        &mut files,
                    )
                    .map_err(|(path, message)| PlotError::Draw { path, message })?;
                    Ok(files)
                })
            })
            .collect();
        jobs.into_iter()
            .map(|j| j.join().unwrap_or(Err(PlotError::Panicked)))
            .collect()
    });
    let mut files = Vec::new();
    for r in rendered {
        files.extend(r?);
    }
    Ok(files)
}

/// Streams `log` into thinned traces.
fn read_traces(log: &Path, spec: &RunSpec) -> Result<TraceTap, PlotError> {
    let log_err = |source| PlotError::Log {
        path: log.to_path_buf(),
        source,
    };
    let mut reader = LogReader::open(log).map_err(log_err)?;
    if reader.header.parents.len() != spec.robots() || reader.header.slots.len() != spec.robots() {
        return Err(PlotError::RobotCount {
            log: reader.header.parents.len(),
            spec: spec.robots(),
        });
    }
    let mut tap = TraceTap::new(reader.header.clone(), spec);
    while let Some(rec) = reader.next_record().map_err(log_err)? {
        if rec.entries.len() != spec.robots() {
            return Err(PlotError::RobotCount {
                log: rec.entries.len(),
                spec: spec.robots(),
            });
        }
        tap.take(rec, &mut drop);
    }
    Ok(tap)
}

/// `what` with every number of more than four decimals rounded to four: `phi_d=2.6180`.
fn short_numbers(what: &str) -> String {
    what.split(' ')
        .map(|word| match word.split_once('=') {
            Some((k, v)) if v.split_once('.').is_some_and(|(_, d)| d.len() > 4) => v
                .parse::<f64>()
                .map_or_else(|_| word.to_owned(), |x| format!("{k}={x:.4}")),
            _ => word.to_owned(),
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// Which figure to draw.
#[derive(Debug, Clone, Copy)]
enum Kind {
    Trajectories,
    Errors,
    Estimates,
}

/// Everything the figures show.
struct Figure {
    scenario: String,
    st: Style,
    traces: Traces,
    colours: Vec<RGBColor>,
    /// The leader's reference path over the run, `(x, y)` [px].
    reference: Vec<(f64, f64)>,
    /// The true `(m [kg], I [kg px^2])` of every robot.
    truth: Vec<(f64, f64)>,
    /// Settling band: fraction of l_d on |l - l_d|, and |phi - phi_d| [rad].
    settle_l_frac: f64,
    band_phi: f64,
    /// Settling time of each follower [s] (`None`: not settled at the end).
    settling: Vec<Option<f64>>,
    /// Smallest desired separation l_d [px], to size the pose triangles.
    min_l_d: Option<f64>,
    /// The run's planned events: `(t [s], what)`, marked on the errors figure.
    events: Vec<(f64, String)>,
    /// Where each contact of the run began [px] (at most [`CONTACT_MARKS`]) and how many
    /// contacts there were: marked on the trajectories figure.
    contacts: (Vec<[f64; 2]>, u64),
}

/// Most contacts marked on the trajectories figure (the first ones).
const CONTACT_MARKS: usize = 200;

impl Figure {
    fn new(
        spec: &RunSpec,
        header: &LogHeader,
        traces: Traces,
        summary: Option<&Summary>,
        size: FigureSize,
    ) -> Self {
        let n = traces.robots;
        let colours = (0..n)
            .map(|i| {
                if n <= LEGEND_ROBOTS {
                    PALETTE[i]
                } else if i == 0 {
                    PALETTE[0]
                } else {
                    colour_map((i - 1) as f64 / (n - 2).max(1) as f64)
                }
            })
            .collect();
        let t_end = traces.t.last().copied().unwrap_or(0.0);
        let reference = spec
            .agents
            .iter()
            .find_map(|a| a.plan().and_then(Result::ok))
            .map(|s| {
                (0..=REFERENCE_POINTS)
                    .map(|k| {
                        let r = s.at(t_end * k as f64 / REFERENCE_POINTS as f64);
                        (r.x, r.y)
                    })
                    .collect()
            })
            .unwrap_or_default();
        let truth = (0..n)
            .map(|i| {
                spec.plant
                    .bodies
                    .get(i)
                    .map_or((f64::NAN, f64::NAN), |b| (b.mass, b.inertia))
            })
            .collect();
        // The summary's settling times when it is this run's (same followers), else the log's.
        let from_summary = summary.filter(|s| {
            s.followers.len() == traces.followers.len()
                && s.followers
                    .iter()
                    .zip(&traces.followers)
                    .all(|(a, b)| a.id as usize == b.id)
        });
        let settling = (0..traces.followers.len())
            .map(|j| match from_summary {
                Some(s) => s.followers[j].settling_time_s,
                None => traces.settling_time(j, header.dt),
            })
            .collect();
        let contacts = from_summary
            .and_then(|s| s.contacts.as_ref())
            .map(|c| {
                let at = c.contacts.iter().take(CONTACT_MARKS).map(|c| c.at);
                (at.collect(), c.contacts.len() as u64 + c.unlisted)
            })
            .unwrap_or_default();
        let min_l_d = traces
            .followers
            .iter()
            .map(|f| f.l_d)
            .filter(|l| *l > 0.0)
            .reduce(f64::min);
        Self {
            scenario: header.scenario.clone(),
            st: size.style(),
            traces,
            colours,
            reference,
            truth,
            settle_l_frac: spec.settle_l_frac,
            band_phi: spec.settle_phi,
            settling,
            min_l_d,
            events: header
                .events
                .iter()
                .map(|e| (e.t, short_numbers(&e.what)))
                .collect(),
            contacts,
        }
    }

    fn label(i: usize) -> String {
        if i == 0 {
            "leader".to_owned()
        } else {
            format!("F{i}")
        }
    }

    /// The pen of robot `i`: the leader solid and heavier, followers cycling through the dashes.
    fn robot_pen(&self, i: usize) -> Pen {
        let w = self.st.line();
        if i == 0 {
            Pen::new(self.colours[0], w + w / 2 + 1, Stroke::Solid)
        } else if self.traces.robots <= LEGEND_ROBOTS {
            Pen::new(
                self.colours[i],
                w,
                Stroke::CYCLE[(i - 1) % Stroke::CYCLE.len()],
            )
        } else {
            // A fleet drawn by colour map: hairlines, which show a thousand robots apart better
            // than thick strokes (and the bitmap draws them as lines, not filled polygons: at
            // N = 1,000 the wide strokes were most of the plotting time).
            Pen::new(self.colours[i], 1, Stroke::Solid)
        }
    }

    /// The pen of the `j`-th drawn error line: the robot's own, or a distinct one when the robot
    /// colours are a continuous map.
    fn error_pen(&self, j: usize) -> Pen {
        if self.traces.robots <= LEGEND_ROBOTS {
            self.robot_pen(self.traces.followers[j].id)
        } else {
            Pen::new(
                PALETTE[1 + j % (PALETTE.len() - 1)],
                self.st.line(),
                Stroke::CYCLE[j % Stroke::CYCLE.len()],
            )
        }
    }

    /// First and last time of the series [s], never an empty interval.
    fn time_span(&self) -> (f64, f64) {
        let t = &self.traces.t;
        let (t0, t1) = (t[0], t[t.len() - 1]);
        (t0, if t1 > t0 { t1 } else { t0 + 1.0 })
    }

    /// The time axis.
    fn time_axis(&self) -> Axis {
        let (t0, t1) = self.time_span();
        Axis::auto(Scale::linear(t0, t1), self.st.time_ticks())
    }

    /// Image size of `kind` [px].
    fn size_px(&self, kind: Kind) -> (u32, u32) {
        let w = self.st.size.width_px();
        let h = match (kind, self.st.size) {
            (Kind::Trajectories, _) => self.trajectory_height(w),
            (Kind::Errors, FigureSize::Screen) => 0.68 * f64::from(w),
            (Kind::Errors, FigureSize::Column) => 1.0 * f64::from(w),
            (Kind::Estimates, FigureSize::Screen) => 0.6 * f64::from(w),
            (Kind::Estimates, FigureSize::Column) => 0.9 * f64::from(w),
        };
        (w, h.round() as u32)
    }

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
            Kind::Trajectories => self.draw_trajectories(root, joined),
            Kind::Errors => self.draw_errors(root, joined),
            Kind::Estimates => self.draw_estimates(root, joined),
        }
    }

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
}

/// One kind of run plot of a figure.
struct Shown<'a>(&'a Figure, Kind);

impl Picture for Shown<'_> {
    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, joined: bool) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        self.0.draw(self.1, root, joined)
    }
}
