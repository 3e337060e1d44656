//! Figures of a run, drawn from its log on disk, each as PNG and SVG:
//!
//! * `trajectories`: every robot's x-y path at equal axis scale, the leader's reference path
//!   dashed grey, a circle at each start, oriented triangles for the poses at a few instants and
//!   thin grey links from each follower to its parent at those instants (the formation's shape);
//! * `errors`: `l - l_d` [px] and `wrap(phi - phi_d)` [rad] of every follower against time, with
//!   the settling band; beyond [`ERROR_LINES`] followers only the first ones are drawn, plus a grey
//!   band for the largest |error| over all of them;
//! * `estimates` (dynamic level only): the mass and inertia estimates `m_hat` [kg], `I_hat`
//!   [kg px^2] of every robot against time, the true values dashed.
//!
//! The log is streamed record by record and every series is thinned to at most [`MAX_POINTS`]
//! points by keeping every n-th record (always the last one); the error envelope takes its
//! maximum over every record, so no peak between kept points is lost. When drawn, a line keeps
//! only points at least 2 px apart.
//!
//! Text is rendered with the bundled DejaVu Sans (`assets/`), so no system font is needed.

use crate::log::{LogError, LogHeader, LogReader, StepRecord};
use crate::spec::RunSpec;
use agents::{Role, separation_bearing, wrap};
use ipc_types::Level;
use plotters::chart::SeriesAnno;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use std::error::Error;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Most points kept per series [points].
pub const MAX_POINTS: usize = 4000;
/// Most points kept over all pose series together, so that a large fleet stays within memory
/// (below [`MAX_POINTS`] per robot beyond 100 robots) [points].
const POINT_BUDGET: usize = 400_000;
/// Fewest points per series whatever the fleet size [points].
const MIN_POINTS: usize = 500;
/// Followers whose errors are drawn as lines; beyond, an envelope stands for the rest.
pub const ERROR_LINES: usize = 10;
/// Robots named in a legend; beyond, a colour map by index replaces the names.
pub const LEGEND_ROBOTS: usize = 12;
/// Instants at which the poses are drawn as triangles (first and last step included).
const POSE_INSTANTS: usize = 6;
/// Points of the sampled reference path.
const REFERENCE_POINTS: usize = 2000;

pub(crate) const FONT: &str = "sans-serif";
const FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

pub(crate) const MARGIN: u32 = 15;
pub(crate) const X_LABEL_AREA: u32 = 55;
pub(crate) const Y_LABEL_AREA: u32 = 80;
pub(crate) const TITLE_SIZE: u32 = 26;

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
    /// The log holds a header but no step.
    #[error("the log holds no step")]
    Empty,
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

pub(crate) type DrawResult = Result<(), Box<dyn Error + Send + Sync>>;

/// Draws the figures of the run of `spec` logged in `log` into `dir` (created if missing) and
/// returns the files written: `trajectories`, `errors` and, at the dynamic level, `estimates`,
/// each as `.png` and `.svg`.
pub fn write_plots(dir: &Path, log: &Path, spec: &RunSpec) -> Result<Vec<PathBuf>, PlotError> {
    register_bundled_font()?;
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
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
    let dynamic = spec.plant.level == Level::Dynamic;
    let mut traces = Traces::new(&reader.header, dynamic);
    let dt = reader.header.dt;
    // The last record, while it is not a kept sample, so that the series always end with it.
    let mut pending: Option<StepRecord> = None;
    while let Some(rec) = reader.next_record().map_err(log_err)? {
        if rec.entries.len() != spec.robots() {
            return Err(PlotError::RobotCount {
                log: rec.entries.len(),
                spec: spec.robots(),
            });
        }
        if traces.add(&rec, dt) {
            pending = None;
        } else {
            pending = Some(rec);
        }
    }
    if let Some(rec) = pending {
        traces.push_sample(&rec, dt);
    }
    if traces.t.is_empty() {
        return Err(PlotError::Empty);
    }

    let fig = Figure::new(spec, &reader.header, traces);
    let mut files = Vec::new();
    render(
        dir,
        "trajectories",
        fig.trajectory_size(),
        &fig,
        Kind::Trajectories,
        &mut files,
    )?;
    render(dir, "errors", (1200, 900), &fig, Kind::Errors, &mut files)?;
    if dynamic {
        render(
            dir,
            "estimates",
            (1200, 900),
            &fig,
            Kind::Estimates,
            &mut files,
        )?;
    }
    Ok(files)
}

pub(crate) fn register_bundled_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    if *REGISTERED.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()) {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// The largest of `m` and `x`, where a NaN `x` sticks.
fn max_nan(m: f64, x: f64) -> f64 {
    if x.is_nan() || x > m { x } else { m }
}

/// Keeps the chunks of `chunk` values at even positions of `v`.
fn keep_even_chunks<T: Copy>(v: &mut Vec<T>, chunk: usize) {
    if chunk == 0 {
        return;
    }
    let kept = (v.len() / chunk).div_ceil(2);
    for j in 0..kept {
        v.copy_within(2 * j * chunk..(2 * j + 1) * chunk, j * chunk);
    }
    v.truncate(kept * chunk);
}

/// The thinned series of a run, sample-major (`sample * robots + robot`).
struct Traces {
    robots: usize,
    /// `(robot, parent, l_d, phi_d)` of every follower.
    followers: Vec<(usize, usize, f64, f64)>,
    /// How many of the followers' errors are kept as lines.
    err_lines: usize,
    dynamic: bool,
    /// Keep one record in `stride`.
    stride: u64,
    max_points: usize,
    /// Records to pass over before the next kept one.
    skip: u64,
    /// Time of each sample [s].
    t: Vec<f64>,
    /// `(x [px], y [px], theta [rad])` per sample and robot.
    pose: Vec<[f64; 3]>,
    /// `(l - l_d [px], phi - phi_d [rad])` per sample and drawn follower.
    err: Vec<[f64; 2]>,
    /// Largest `(|l - l_d|, |phi - phi_d|)` over every follower and every record from this
    /// sample to the next.
    env: Vec<[f64; 2]>,
    /// `(m_hat [kg], I_hat [kg px^2])` per sample and robot (NaN where a record has no command).
    est: Vec<[f64; 2]>,
}

impl Traces {
    fn new(h: &LogHeader, dynamic: bool) -> Self {
        let robots = h.parents.len();
        let followers: Vec<_> = h
            .parents
            .iter()
            .zip(&h.slots)
            .enumerate()
            .filter_map(|(i, (p, s))| match (p, s) {
                // A parent outside the fleet (a corrupt header) is left out, not indexed.
                (Some(p), Some((l_d, phi_d))) if (*p as usize) < robots => {
                    Some((i, *p as usize, *l_d, *phi_d))
                }
                _ => None,
            })
            .collect();
        let every = h.log_every.max(1);
        // Steps 0, every, 2 every, ... and the last one.
        let records = h.steps.div_ceil(every) + 1;
        // Even, so that halving keeps the newest sample (see `add`).
        let max_points = (POINT_BUDGET / robots.max(1)).clamp(MIN_POINTS, MAX_POINTS) & !1;
        Self {
            robots,
            err_lines: followers.len().min(ERROR_LINES),
            followers,
            dynamic,
            stride: records.div_ceil(max_points as u64).max(1),
            max_points,
            skip: 0,
            t: Vec::new(),
            pose: Vec::new(),
            err: Vec::new(),
            env: Vec::new(),
            est: Vec::new(),
        }
    }

    fn samples(&self) -> usize {
        self.t.len()
    }

    /// Takes one record; returns whether it was kept as a sample.
    fn add(&mut self, rec: &StepRecord, dt: f64) -> bool {
        let keep = self.skip == 0;
        if keep {
            self.push_sample(rec, dt);
            if self.samples() > self.max_points {
                // The header promised fewer records: halve the density. `max_points` is even, so
                // the sample just pushed sits at an even position and stays.
                self.halve();
            }
            self.skip = self.stride - 1;
        } else {
            self.skip -= 1;
            let env = self.errors(rec, false);
            if let Some(last) = self.env.last_mut() {
                *last = [max_nan(last[0], env[0]), max_nan(last[1], env[1])];
            }
        }
        keep
    }

    fn push_sample(&mut self, rec: &StepRecord, dt: f64) {
        self.t.push(rec.step as f64 * dt);
        for e in &rec.entries {
            self.pose.push([e.state.x, e.state.y, e.state.theta]);
            if self.dynamic {
                let none = e.cmd.m_hat == 0.0 && e.cmd.i_hat == 0.0; // the last step has no command
                self.est.push(if none {
                    [f64::NAN; 2]
                } else {
                    [e.cmd.m_hat, e.cmd.i_hat]
                });
            }
        }
        let env = self.errors(rec, true);
        self.env.push(env);
    }

    /// The envelope of the followers' errors at `rec`, pushing the drawn lines' errors if `keep`.
    fn errors(&mut self, rec: &StepRecord, keep: bool) -> [f64; 2] {
        let mut env = [0.0_f64; 2];
        for (j, &(id, parent, l_d, phi_d)) in self.followers.iter().enumerate() {
            let (l, phi) = separation_bearing(&rec.entries[id].state, &rec.entries[parent].state);
            let e = [l - l_d, wrap(phi - phi_d)];
            env = [max_nan(env[0], e[0].abs()), max_nan(env[1], e[1].abs())];
            if keep && j < self.err_lines {
                self.err.push(e);
            }
        }
        env
    }

    fn halve(&mut self) {
        keep_even_chunks(&mut self.t, 1);
        keep_even_chunks(&mut self.pose, self.robots);
        keep_even_chunks(&mut self.err, self.err_lines);
        if self.dynamic {
            keep_even_chunks(&mut self.est, self.robots);
        }
        let merged: Vec<[f64; 2]> = self
            .env
            .chunks(2)
            .map(|c| {
                c.iter().fold([0.0, 0.0], |m, e| {
                    [max_nan(m[0], e[0]), max_nan(m[1], e[1])]
                })
            })
            .collect();
        self.env = merged;
        self.stride *= 2;
    }

    fn pose(&self, sample: usize, robot: usize) -> [f64; 3] {
        self.pose[sample * self.robots + robot]
    }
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
    traces: Traces,
    colours: Vec<RGBColor>,
    /// The leader's reference path over the run, `(x, y)` [px].
    reference: Vec<(f64, f64)>,
    /// The true `(m [kg], I [kg px^2])` of every robot.
    truth: Vec<(f64, f64)>,
    /// Settling band on |l - l_d| [px] if every follower has the same, and on |phi - phi_d| [rad].
    band_l: Option<f64>,
    band_phi: f64,
    /// Smallest desired separation l_d [px], to size the pose triangles.
    min_l_d: Option<f64>,
}

/// Colours of the first robots: the leader black, then a qualitative palette.
pub(crate) const PALETTE: [RGBColor; LEGEND_ROBOTS] = [
    RGBColor(0, 0, 0),
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
    RGBColor(57, 59, 121),
    RGBColor(173, 73, 74),
];

/// A viridis-like colour map, `u` in [0, 1].
pub(crate) fn colour_map(u: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let x = u.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

pub(crate) const GREY: RGBColor = RGBColor(150, 150, 150);
pub(crate) const DARK: RGBColor = RGBColor(90, 90, 90);
pub(crate) const LIGHT: RGBColor = RGBColor(238, 238, 238);
pub(crate) const MID: RGBColor = RGBColor(210, 210, 210);

type Chart2d<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws a line through `points`, thinned to points at least 2 px apart (the last one always
/// kept). `joined`: one polyline (SVG renders its joins); else one element per segment, because
/// the bitmap backend fills a wide polyline as one polygon whose joins spike at sharp turns.
fn polyline<'a, 'b, DB: DrawingBackend + 'a>(
    chart: &'b mut Chart2d<'a, DB>,
    points: impl IntoIterator<Item = (f64, f64)>,
    style: ShapeStyle,
    joined: bool,
) -> Result<&'b mut SeriesAnno<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let mut kept = Vec::new();
    let mut last_px: Option<(i32, i32)> = None;
    let mut tail = None;
    for p in points
        .into_iter()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
    {
        let q = chart.backend_coord(&p);
        let near = last_px.is_some_and(|l| {
            let (dx, dy) = (i64::from(q.0 - l.0), i64::from(q.1 - l.1));
            dx * dx + dy * dy < 4
        });
        if near {
            tail = Some(p);
        } else {
            kept.push(p);
            last_px = Some(q);
            tail = None;
        }
    }
    kept.extend(tail);
    if joined {
        chart.draw_series(LineSeries::new(kept, style))
    } else {
        chart.draw_series(
            kept.windows(2)
                .map(|w| PathElement::new(vec![w[0], w[1]], style)),
        )
    }
}

/// A legend line of `width` px in `colour`.
fn legend_line<'a, DB: DrawingBackend + 'a>(
    anno: &mut SeriesAnno<'a, DB>,
    colour: RGBColor,
    width: u32,
) {
    anno.legend(move |(x, y)| {
        PathElement::new(vec![(x, y), (x + 22, y)], colour.stroke_width(width))
    });
}

/// A dashed legend line.
fn legend_dashed<'a, DB: DrawingBackend + 'a>(
    anno: &mut SeriesAnno<'a, DB>,
    colour: RGBColor,
    width: u32,
) {
    anno.legend(move |(x, y)| {
        EmptyElement::at((x, y))
            + PathElement::new(vec![(0, 0), (8, 0)], colour.stroke_width(width))
            + PathElement::new(vec![(14, 0), (22, 0)], colour.stroke_width(width))
    });
}

/// A legend strip of the colour map.
fn legend_colour_map<'a, DB: DrawingBackend + 'a>(anno: &mut SeriesAnno<'a, DB>) {
    let c: Vec<RGBColor> = (0..4).map(|j| colour_map(f64::from(j) / 3.0)).collect();
    anno.legend(move |(x, y)| {
        EmptyElement::at((x, y))
            + PathElement::new(vec![(0, 0), (6, 0)], c[0].stroke_width(5))
            + PathElement::new(vec![(5, 0), (12, 0)], c[1].stroke_width(5))
            + PathElement::new(vec![(11, 0), (18, 0)], c[2].stroke_width(5))
            + PathElement::new(vec![(17, 0), (22, 0)], c[3].stroke_width(5))
    });
}

/// The smallest "nice" step (1, 2, 2.5 or 5 times a power of ten) at least `x`.
pub(crate) fn nice_step(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(x.log10().floor());
    [1.0, 2.0, 2.5, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|s| *s >= x * (1.0 - 1e-9))
        .unwrap_or(10.0 * p)
}

/// Decimals needed to print multiples of `step`.
pub(crate) fn decimals_for(step: f64) -> usize {
    (0..6)
        .find(|&d| {
            let s = step * 10f64.powi(d as i32);
            (s - s.round()).abs() < 1e-6 * s.max(1.0)
        })
        .unwrap_or(6)
}

/// A tick label formatter with as many decimals as an axis spanning `span` needs.
fn tick_format(span: f64) -> impl Fn(&f64) -> String {
    let d = (2.0 - span.abs().max(1e-300).log10())
        .floor()
        .clamp(0.0, 8.0) as usize;
    move |v: &f64| format!("{:.*}", d, *v + 0.0)
}

/// The corner of `[x0, x1] x [y0, y1]` with the fewest `points`, for a legend.
pub(crate) fn emptiest_corner(
    points: impl Iterator<Item = (f64, f64)>,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> SeriesLabelPosition {
    let (fx, fy) = (0.4 * (x1 - x0), 0.4 * (y1 - y0));
    let mut counts = [0usize; 4]; // upper right, upper left, lower right, lower left
    for (x, y) in points {
        let (left, right) = (x < x0 + fx, x > x1 - fx);
        let (up, low) = (y > y1 - fy, y < y0 + fy);
        counts[0] += usize::from(up && right);
        counts[1] += usize::from(up && left);
        counts[2] += usize::from(low && right);
        counts[3] += usize::from(low && left);
    }
    match (0..4).min_by_key(|&i| counts[i]) {
        Some(1) => SeriesLabelPosition::UpperLeft,
        Some(2) => SeriesLabelPosition::LowerRight,
        Some(3) => SeriesLabelPosition::LowerLeft,
        _ => SeriesLabelPosition::UpperRight,
    }
}

/// The samples nearest to round times from the first to the last sample (both included).
fn pose_instants(t: &[f64]) -> (Vec<usize>, f64) {
    let n = t.len();
    let (t0, t1) = (t[0], t[n - 1]);
    if n == 1 || t1 <= t0 {
        return (vec![0], 1.0);
    }
    let step = nice_step((t1 - t0) / (POSE_INSTANTS - 1) as f64);
    let mut out = Vec::new();
    let mut target = t0;
    let mut j = 0;
    while target < t1 - 0.3 * step {
        while j + 1 < n && (t[j + 1] - target).abs() <= (t[j] - target).abs() {
            j += 1;
        }
        out.push(j);
        target = t0 + out.len() as f64 * step;
    }
    out.push(n - 1);
    out.dedup();
    (out, step)
}

/// A y range holding every finite value (and 0 if `zero`), padded by 5 % [unit of the values].
fn value_range(values: impl Iterator<Item = f64>, zero: bool) -> (f64, f64) {
    let (mut lo, mut hi) = if zero {
        (0.0, 0.0)
    } else {
        (f64::INFINITY, f64::NEG_INFINITY)
    };
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-9 * hi.abs().max(lo.abs()).max(1e-12) {
        let d = 0.5 * hi.abs().max(lo.abs()).max(1e-3);
        return (lo - d, hi + d);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

impl Figure {
    fn new(spec: &RunSpec, header: &LogHeader, traces: Traces) -> Self {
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
            .find_map(|a| match &a.role {
                Role::Leader { path, .. } => path.sampler().ok(),
                Role::Follower { .. } => None,
            })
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
        let l_ds: Vec<f64> = header.slots.iter().flatten().map(|(l_d, _)| *l_d).collect();
        let band_l = l_ds
            .first()
            .filter(|first| l_ds.iter().all(|l| l == *first))
            .map(|l| spec.settle_l_frac * l);
        Self {
            scenario: header.scenario.clone(),
            traces,
            colours,
            reference,
            truth,
            band_l,
            band_phi: spec.settle_phi,
            min_l_d: l_ds.iter().copied().filter(|l| *l > 0.0).reduce(f64::min),
        }
    }

    fn label(i: usize) -> String {
        if i == 0 {
            "leader".to_owned()
        } else {
            format!("F{i}")
        }
    }

    /// Colour of the `j`-th drawn error line: the robot's own, or a distinct one when the robot
    /// colours are a continuous map.
    fn error_colour(&self, j: usize) -> RGBColor {
        if self.traces.robots <= LEGEND_ROBOTS {
            self.colours[self.traces.followers[j].0]
        } else {
            PALETTE[1 + j % (LEGEND_ROBOTS - 1)]
        }
    }

    /// The x-y extent of everything the trajectory figure shows [px].
    fn extent(&self) -> (f64, f64, f64, f64) {
        let mut b = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        let points = self
            .traces
            .pose
            .iter()
            .map(|p| (p[0], p[1]))
            .chain(self.reference.iter().copied());
        for (x, y) in points.filter(|(x, y)| x.is_finite() && y.is_finite()) {
            b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
        }
        if !b.0.is_finite() {
            return (-1.0, 1.0, -1.0, 1.0);
        }
        b
    }

    /// Image size of the trajectory figure [px]: a plotting area of about 900 px on the data's
    /// long side, the other side from the data's aspect within bounds.
    fn trajectory_size(&self) -> (u32, u32) {
        let (x0, x1, y0, y1) = self.extent();
        let aspect = (y1 - y0).max(1.0) / (x1 - x0).max(1.0);
        let (pw, ph) = if aspect >= 1.0 {
            let ph = (900.0 * aspect).min(1250.0);
            ((ph / aspect).max(520.0), ph)
        } else {
            let pw = (900.0 / aspect).min(1300.0);
            (pw, (pw * aspect).max(450.0))
        };
        (
            pw as u32 + 2 * MARGIN + Y_LABEL_AREA,
            ph as u32 + 2 * MARGIN + X_LABEL_AREA + TITLE_SIZE + 20,
        )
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

    fn draw_trajectories<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let tr = &self.traces;
        let area = root.titled(
            &format!("{}: trajectories", self.scenario),
            (FONT, TITLE_SIZE),
        )?;
        // Equal axis scale: widen the data range of one axis to the plotting area's aspect.
        let (aw, ah) = area.dim_in_pixel();
        let pw = f64::from(aw.saturating_sub(2 * MARGIN + Y_LABEL_AREA).max(1));
        let ph = f64::from(ah.saturating_sub(2 * MARGIN + X_LABEL_AREA).max(1));
        let (x0, x1, y0, y1) = self.extent();
        let pad = 0.06 * (x1 - x0).max(y1 - y0).max(1.0);
        let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        let per_px = ((x1 - x0 + 2.0 * pad) / pw).max((y1 - y0 + 2.0 * pad) / ph);
        let (hx, hy) = (0.5 * per_px * pw, 0.5 * per_px * ph);
        let mut chart = ChartBuilder::on(&area)
            .margin(MARGIN)
            .x_label_area_size(X_LABEL_AREA)
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(cx - hx..cx + hx, cy - hy..cy + hy)?;
        let (fx, fy) = (tick_format(2.0 * hx), tick_format(2.0 * hy));
        chart
            .configure_mesh()
            .x_desc("x [px]")
            .y_desc("y [px]")
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .bold_line_style(MID)
            .light_line_style(LIGHT)
            .max_light_lines(4)
            .draw()?;

        if !self.reference.is_empty() {
            let s = chart.draw_series(DashedLineSeries::new(
                self.reference.iter().copied(),
                10,
                6,
                GREY.stroke_width(2),
            ))?;
            s.label("reference");
            legend_dashed(s, GREY, 2);
        }

        let n = tr.samples();
        let (instants, step) = pose_instants(&tr.t);
        // Formation links at the pose instants.
        for &k in &instants {
            chart.draw_series(tr.followers.iter().map(|&(id, parent, _, _)| {
                let (a, b) = (tr.pose(k, id), tr.pose(k, parent));
                PathElement::new(vec![(a[0], a[1]), (b[0], b[1])], MID.stroke_width(1))
            }))?;
        }

        for i in 0..tr.robots {
            let c = self.colours[i];
            let width = if i == 0 { 3 } else { 2 };
            let points = (0..n).map(|k| tr.pose(k, i)).map(|p| (p[0], p[1]));
            let s = polyline(&mut chart, points, c.stroke_width(width), joined)?;
            if tr.robots <= LEGEND_ROBOTS || i == 0 {
                s.label(Self::label(i));
                legend_line(s, c, width);
            } else if i == 1 {
                s.label(format!("F1 to F{}, colour by index", tr.robots - 1));
                legend_colour_map(s);
            }
        }

        // Start markers.
        chart.draw_series((0..tr.robots).map(|i| {
            let p = tr.pose(0, i);
            Circle::new((p[0], p[1]), 7, self.colours[i].stroke_width(2))
        }))?;
        // Poses: triangles pointing along the heading, sized in data units so that the equal
        // scale keeps their shape; small beside the formation's spacing, never below 5 px.
        let size = (0.02 * 2.0 * hx.max(hy))
            .min(self.min_l_d.map_or(f64::INFINITY, |l| 0.3 * l))
            .max(5.0 * per_px);
        let triangle = |p: [f64; 3]| {
            let (s, c) = p[2].sin_cos();
            let at =
                |f: f64, l: f64| (p[0] + size * (f * c - l * s), p[1] + size * (f * s + l * c));
            vec![at(1.0, 0.0), at(-0.6, 0.55), at(-0.6, -0.55)]
        };
        for &k in &instants {
            chart.draw_series((0..tr.robots).filter_map(|i| {
                let p = tr.pose(k, i);
                p.iter()
                    .all(|v| v.is_finite())
                    .then(|| Polygon::new(triangle(p), self.colours[i].filled()))
            }))?;
        }
        let d = decimals_for(step);
        let times: Vec<String> = instants
            .iter()
            .map(|&k| format!("{:.*}", d, tr.t[k]))
            .collect();
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(format!("poses at t = {} s", times.join(", ")))
            .legend(|(x, y)| {
                Polygon::new(
                    vec![(x + 18, y), (x + 4, y - 6), (x + 4, y + 6)],
                    DARK.filled(),
                )
            });

        let points = tr
            .pose
            .iter()
            .map(|p| (p[0], p[1]))
            .chain(self.reference.iter().copied());
        chart
            .configure_series_labels()
            .position(emptiest_corner(
                points,
                (cx - hx, cx + hx),
                (cy - hy, cy + hy),
            ))
            .margin(12)
            .label_font((FONT, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(MID)
            .draw()?;
        Ok(())
    }

    fn draw_errors<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let tr = &self.traces;
        let nf = tr.followers.len();
        let envelope = nf > tr.err_lines;
        let title = if envelope {
            format!(
                "{}: formation errors (lines F1 to F{}, grey band all {nf} followers)",
                self.scenario, tr.err_lines
            )
        } else {
            format!("{}: formation errors", self.scenario)
        };
        let area = root.titled(&title, (FONT, TITLE_SIZE))?;
        let panels = area.split_evenly((2, 1));
        let units = [
            ("l − l_d [px]", self.band_l),
            ("φ − φ_d [rad]", Some(self.band_phi)),
        ];
        for (c, (panel, (desc, band))) in panels.iter().zip(units).enumerate() {
            let line_points = || {
                (0..tr.samples()).flat_map(move |k| {
                    (0..tr.err_lines).map(move |j| (tr.t[k], tr.err[k * tr.err_lines + j][c]))
                })
            };
            let env_points = || {
                tr.t.iter()
                    .zip(&tr.env)
                    .filter(move |_| envelope)
                    .flat_map(move |(&t, e)| [(t, e[c]), (t, -e[c])])
            };
            // The band does not widen the range: errors well inside it must stay readable.
            let range = value_range(line_points().chain(env_points()).map(|p| p.1), true);
            let corner =
                emptiest_corner(line_points().chain(env_points()), self.time_span(), range);
            self.time_panel(panel, desc, range, c == 1, corner, |chart| {
                if envelope {
                    let upper = tr.t.iter().zip(&tr.env).map(|(&t, e)| (t, e[c]));
                    let lower = tr.t.iter().zip(&tr.env).rev().map(|(&t, e)| (t, -e[c]));
                    let area: Vec<(f64, f64)> =
                        upper.chain(lower).filter(|p| p.1.is_finite()).collect();
                    let s = chart.draw_series(std::iter::once(Polygon::new(area, MID.filled())))?;
                    if c == 0 {
                        s.label(format!("max |error| over {nf} followers"))
                            .legend(|(x, y)| {
                                Rectangle::new([(x, y - 6), (x + 22, y + 6)], MID.filled())
                            });
                    }
                }
                if let Some(b) = band {
                    let (t0, t1) = self.time_span();
                    let mut labelled = c != 0;
                    // Only the edges inside the range: plotters does not clip lines.
                    for v in [b, -b]
                        .into_iter()
                        .filter(|v| (range.0..=range.1).contains(v))
                    {
                        let s = chart.draw_series(DashedLineSeries::new(
                            [(t0, v), (t1, v)],
                            6,
                            5,
                            DARK.stroke_width(1),
                        ))?;
                        if !labelled {
                            s.label("settling band");
                            legend_dashed(s, DARK, 1);
                            labelled = true;
                        }
                    }
                }
                for j in 0..tr.err_lines {
                    let col = self.error_colour(j);
                    let points =
                        (0..tr.samples()).map(|k| (tr.t[k], tr.err[k * tr.err_lines + j][c]));
                    let s = polyline(chart, points, col.stroke_width(2), joined)?;
                    if c == 0 {
                        s.label(Self::label(tr.followers[j].0));
                        legend_line(s, col, 2);
                    }
                }
                Ok(c == 0 && nf > 0)
            })?;
        }
        Ok(())
    }

    fn draw_estimates<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        joined: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let tr = &self.traces;
        let area = root.titled(
            &format!("{}: mass and inertia estimates", self.scenario),
            (FONT, TITLE_SIZE),
        )?;
        let panels = area.split_evenly((2, 1));
        let units = ["m_hat [kg]", "I_hat [kg px²]"];
        for (c, (panel, desc)) in panels.iter().zip(units).enumerate() {
            let truth = |i: usize| {
                if c == 0 {
                    self.truth[i].0
                } else {
                    self.truth[i].1
                }
            };
            let one_truth = (1..tr.robots).all(|i| truth(i) == truth(0));
            let points = || {
                (0..tr.samples()).flat_map(move |k| {
                    (0..tr.robots).map(move |i| (tr.t[k], tr.est[k * tr.robots + i][c]))
                })
            };
            let range = value_range(
                points().map(|p| p.1).chain((0..tr.robots).map(truth)),
                false,
            );
            let corner = emptiest_corner(points(), self.time_span(), range);
            self.time_panel(panel, desc, range, c == 1, corner, |chart| {
                for i in 0..tr.robots {
                    let col = self.colours[i];
                    let points = (0..tr.samples()).map(|k| (tr.t[k], tr.est[k * tr.robots + i][c]));
                    let s = polyline(chart, points, col.stroke_width(2), joined)?;
                    if c == 0 && (tr.robots <= LEGEND_ROBOTS || i == 0) {
                        s.label(Self::label(i));
                        legend_line(s, col, 2);
                    } else if c == 0 && i == 1 {
                        s.label(format!("F1 to F{}, colour by index", tr.robots - 1));
                        legend_colour_map(s);
                    }
                }
                let (t0, t1) = self.time_span();
                for i in 0..if one_truth { 1 } else { tr.robots } {
                    let col = if one_truth { DARK } else { self.colours[i] };
                    let s = chart.draw_series(DashedLineSeries::new(
                        [(t0, truth(i)), (t1, truth(i))],
                        8,
                        6,
                        col.stroke_width(2),
                    ))?;
                    if i == 0 && c == 0 {
                        s.label(if one_truth {
                            "true value"
                        } else {
                            "true values (dashed)"
                        });
                        legend_dashed(s, col, 2);
                    }
                }
                Ok(c == 0)
            })?;
        }
        Ok(())
    }

    /// First and last time of the series [s], never an empty interval.
    fn time_span(&self) -> (f64, f64) {
        let t = &self.traces.t;
        let (t0, t1) = (t[0], t[t.len() - 1]);
        (t0, if t1 > t0 { t1 } else { t0 + 1.0 })
    }

    /// One panel against time: axes, then `series` (which returns whether to draw a legend),
    /// then the legend at `corner`.
    fn time_panel<'a, DB: DrawingBackend + 'a, F>(
        &self,
        panel: &'a DrawingArea<DB, Shift>,
        y_desc: &str,
        (lo, hi): (f64, f64),
        x_desc: bool,
        corner: SeriesLabelPosition,
        series: F,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
        F: FnOnce(&mut Chart2d<'a, DB>) -> Result<bool, Box<dyn Error + Send + Sync>>,
    {
        let (t0, t1) = self.time_span();
        let mut chart = ChartBuilder::on(panel)
            .margin(MARGIN)
            .x_label_area_size(if x_desc { X_LABEL_AREA } else { 35 })
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(t0..t1, lo..hi)?;
        let (fx, fy) = (tick_format(t1 - t0), tick_format(hi - lo));
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(y_desc)
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .bold_line_style(MID)
            .light_line_style(LIGHT)
            .max_light_lines(4);
        if x_desc {
            mesh.x_desc("t [s]");
        }
        mesh.draw()?;
        if series(&mut chart)? {
            chart
                .configure_series_labels()
                .position(corner)
                .margin(10)
                .label_font((FONT, 15))
                .background_style(WHITE.mix(0.85))
                .border_style(MID)
                .draw()?;
        }
        Ok(())
    }
}

/// A picture that can draw itself on any plotters backend (`joined`: the SVG backend, which
/// takes long polylines whole).
pub(crate) trait Picture {
    /// Draws the picture on `root`.
    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, joined: bool) -> DrawResult
    where
        DB::ErrorType: 'static;
}

/// Draws `pic` as `dir/stem.png` and `dir/stem.svg`, pushing both paths to `files`. On failure,
/// the file that failed and the message.
pub(crate) fn render_png_svg(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    pic: &impl Picture,
    files: &mut Vec<PathBuf>,
) -> Result<(), (PathBuf, String)> {
    let png = dir.join(format!("{stem}.png"));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        pic.paint(&root, false)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| (png.clone(), e.to_string()))?;
    }
    files.push(png);
    let svg = dir.join(format!("{stem}.svg"));
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        pic.paint(&root, true)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| (svg.clone(), e.to_string()))?;
    }
    files.push(svg);
    Ok(())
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

/// Draws `kind` as `dir/stem.png` and `dir/stem.svg`, pushing both paths to `files`.
fn render(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    fig: &Figure,
    kind: Kind,
    files: &mut Vec<PathBuf>,
) -> Result<(), PlotError> {
    render_png_svg(dir, stem, size, &Shown(fig, kind), files)
        .map_err(|(path, message)| PlotError::Draw { path, message })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::LogWriter;
    use crate::metrics::tests::{entries, two_robot_spec};
    use ipc_types::agents_to_plant::Command;

    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("formation-plots-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Writes a log of `spec` where F1 starts 40 px off its slot and closes in; the leader
    /// drifts off its line and back.
    fn write_log(path: &Path, spec: &RunSpec, log_every: u64) {
        let header = LogHeader {
            scenario: spec.name.clone(),
            dt: spec.dt,
            steps: spec.steps,
            log_every,
            parents: spec.parents(),
            slots: spec.slots(),
            level: if spec.plant.level == Level::Dynamic {
                "dynamic"
            } else {
                "kinematic"
            }
            .into(),
        };
        let mut w = LogWriter::create(path, &header).unwrap();
        for k in (0..=spec.steps).filter(|k| k % log_every == 0 || *k == spec.steps) {
            let t = k as f64 * spec.dt;
            let mut e = entries(k, spec.dt, 40.0 * (-t / 10.0).exp());
            e[0].state.x += 10.0 * (t / 5.0).sin();
            e[1].state.theta += 0.3 * (-t / 8.0).exp();
            e[0].cmd.m_hat = 15.0 - 5.0 * (1.0 - (-t / 20.0).exp());
            e[0].cmd.i_hat = 3000.0 - 1000.0 * (1.0 - (-t / 20.0).exp());
            if k == spec.steps {
                for e in &mut e {
                    e.cmd = Command::default();
                }
            }
            w.write(&StepRecord {
                step: k,
                entries: e,
            })
            .unwrap();
        }
        w.flush().unwrap();
    }

    fn assert_figures(files: &[PathBuf], stems: &[&str]) {
        assert_eq!(files.len(), 2 * stems.len(), "{files:?}");
        for stem in stems {
            let png = std::fs::read(
                files
                    .iter()
                    .find(|f| f.ends_with(format!("{stem}.png")))
                    .unwrap(),
            )
            .unwrap();
            assert!(png.len() > 1000, "{stem}.png is {} bytes", png.len());
            assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
            let svg = std::fs::read_to_string(
                files
                    .iter()
                    .find(|f| f.ends_with(format!("{stem}.svg")))
                    .unwrap(),
            )
            .unwrap();
            assert!(svg.contains("<svg"), "{stem}.svg");
        }
    }

    #[test]
    fn plots_of_a_dynamic_run_are_written_as_png_and_svg() {
        let dir = temp_dir("dynamic");
        let spec = two_robot_spec(600, Level::Dynamic);
        write_log(&dir.join("log.bin"), &spec, 1);
        let files = write_plots(&dir.join("plots"), &dir.join("log.bin"), &spec).unwrap();
        assert_figures(&files, &["trajectories", "errors", "estimates"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_kinematic_run_has_no_estimates_figure() {
        let dir = temp_dir("kinematic");
        let spec = two_robot_spec(300, Level::Kinematic);
        write_log(&dir.join("log.bin"), &spec, 7);
        let files = write_plots(&dir, &dir.join("log.bin"), &spec).unwrap();
        assert_figures(&files, &["trajectories", "errors"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_log_of_another_scenario_is_refused() {
        let dir = temp_dir("mismatch");
        let spec = two_robot_spec(10, Level::Kinematic);
        write_log(&dir.join("log.bin"), &spec, 1);
        let mut other = spec.clone();
        other.agents.push(other.agents[1].clone());
        let err = write_plots(&dir, &dir.join("log.bin"), &other).unwrap_err();
        assert!(
            matches!(err, PlotError::RobotCount { log: 2, spec: 3 }),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn long_logs_are_thinned_to_at_most_max_points_and_keep_the_last_step() {
        let spec = two_robot_spec(25_003, Level::Dynamic);
        let header = LogHeader {
            scenario: "long".into(),
            dt: spec.dt,
            // Understated, so that the halving path runs too.
            steps: 5_000,
            log_every: 1,
            parents: spec.parents(),
            slots: spec.slots(),
            level: "dynamic".into(),
        };
        let mut tr = Traces::new(&header, true);
        let mut pending = None;
        for k in 0..=spec.steps {
            // A spike at one unkept step must still show in the envelope.
            let off = if k == 12_345 { 50.0 } else { 0.0 };
            let rec = StepRecord {
                step: k,
                entries: entries(k, spec.dt, off),
            };
            pending = if tr.add(&rec, spec.dt) {
                None
            } else {
                Some(rec)
            };
        }
        if let Some(rec) = pending {
            tr.push_sample(&rec, spec.dt);
        }
        assert!(tr.samples() <= MAX_POINTS + 1, "{} samples", tr.samples());
        assert!(tr.samples() >= MAX_POINTS / 4, "{} samples", tr.samples());
        assert_eq!(tr.pose.len(), tr.samples() * 2);
        assert_eq!(tr.err.len(), tr.samples());
        assert_eq!(tr.env.len(), tr.samples());
        assert_eq!(tr.est.len(), tr.samples() * 2);
        assert_eq!(*tr.t.last().unwrap(), spec.steps as f64 * spec.dt);
        assert!(tr.t.windows(2).all(|w| w[0] < w[1]));
        let peak = tr.env.iter().map(|e| e[0]).fold(0.0, f64::max);
        assert!((peak - 50.0).abs() < 1e-9, "envelope peak {peak}");
    }

    #[test]
    fn many_followers_get_lines_for_the_first_ten_and_an_envelope() {
        let dir = temp_dir("many");
        let mut spec = two_robot_spec(200, Level::Kinematic);
        let n = 15;
        for i in 2..n {
            let mut a = spec.agents[1].clone();
            a.robot = i as u32;
            if let Role::Follower { parent, phi_d, .. } = &mut a.role {
                *parent = i as u32 - 1;
                *phi_d = std::f64::consts::PI;
            }
            spec.agents.push(a);
            spec.plant.bodies.push(plant::BodyParams::default());
            spec.plant.initial.push(plant::Pose::default());
        }
        let header = LogHeader {
            scenario: "many".into(),
            dt: spec.dt,
            steps: spec.steps,
            log_every: 1,
            parents: spec.parents(),
            slots: spec.slots(),
            level: "kinematic".into(),
        };
        let mut w = LogWriter::create(&dir.join("log.bin"), &header).unwrap();
        for k in 0..=spec.steps {
            let mut e = entries(k, spec.dt, 20.0 * (-(k as f64) / 50.0).exp());
            for i in 2..n {
                let mut r = e[i - 1];
                r.state.y -= 100.0 + i as f64 * (-(k as f64) / 80.0).exp();
                r.state.x += 3.0 * ((k + i as u64) as f64 / 20.0).sin();
                e.push(r);
            }
            w.write(&StepRecord {
                step: k,
                entries: e,
            })
            .unwrap();
        }
        w.flush().unwrap();
        let files = write_plots(&dir, &dir.join("log.bin"), &spec).unwrap();
        assert_figures(&files, &["trajectories", "errors"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
