//! The series a run's figures show, thinned while the log streams past.
//!
//! Every series is thinned to at most [`MAX_POINTS`] points by keeping every n-th record
//! (always the last one); the error envelope takes its maximum over every record, and the
//! settling times are found over every record, so no peak or excursion between kept points is
//! lost.

use crate::record::log::{LogHeader, StepRecord};
use crate::record::sink::Tap;
use crate::spec::RunSpec;
use agents::{separation_bearing, wrap};
use ipc_types::Level;

/// Most points kept per series [points].
pub const MAX_POINTS: usize = 4000;
/// Most points kept over all pose series together, so that a large fleet stays within memory
/// (below [`MAX_POINTS`] per robot beyond 100 robots) [points].
const POINT_BUDGET: usize = 400_000;
/// Fewest points per series whatever the fleet size [points].
const MIN_POINTS: usize = 500;
/// Followers whose errors are drawn as lines; beyond, an envelope stands for the rest.
pub const ERROR_LINES: usize = 10;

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

/// One follower as the figures know it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Follower {
    pub(crate) id: usize,
    pub(crate) parent: usize,
    pub(crate) l_d: f64,
    pub(crate) phi_d: f64,
    /// Step from which it has stayed in the settling band, if it still is.
    in_band_since: Option<u64>,
    /// Whether it was ever outside the band.
    violated: bool,
    /// The step its controller stopped at (a `fail` event): no error from then on.
    pub(crate) stopped: Option<u64>,
}

/// The thinned series of a run, sample-major (`sample * robots + robot`).
#[derive(Debug)]
pub(crate) struct Traces {
    pub(crate) robots: usize,
    pub(crate) followers: Vec<Follower>,
    /// The tree as the run's events change it (slots, parents, failures).
    tree: crate::record::tree::Tree,
    /// How many of the followers' errors are kept as lines.
    pub(crate) err_lines: usize,
    dynamic: bool,
    /// Settling band `(settle_l_frac, settle_phi [rad])`, as the metrics take it.
    settle: (f64, f64),
    /// Keep one record in `stride`.
    stride: u64,
    max_points: usize,
    /// Records to pass over before the next kept one.
    skip: u64,
    /// Time of each sample [s].
    pub(crate) t: Vec<f64>,
    /// `(x [px], y [px], theta [rad])` per sample and robot.
    pub(crate) pose: Vec<[f64; 3]>,
    /// `(l - l_d [px], wrap(phi - phi_d) [rad])` per sample and drawn follower.
    pub(crate) err: Vec<[f64; 2]>,
    /// Largest `(|l - l_d|, |phi - phi_d|)` over every follower and every record from this
    /// sample to the next.
    pub(crate) env: Vec<[f64; 2]>,
    /// `(m_hat [kg], I_hat [kg px^2])` per sample and robot (NaN where a record has no command).
    pub(crate) est: Vec<[f64; 2]>,
    /// Each follower's parent at the start, by follower index.
    first_parent: Vec<usize>,
    /// Re-parentings `(t [s], follower index, new parent)`, in time order.
    reparented: Vec<(f64, usize, usize)>,
    /// Planned failures `(robot, t [s], pose (x, y, theta) at that step)`, in time order.
    pub(crate) failures: Vec<(usize, f64, [f64; 3])>,
}

/// The traces of a run gathered record by record as its log streams past: on the log sink's
/// writer thread during the run (a [`Tap`]), or from the log read back (`formation plot`). Both
/// see the same records, so both give the same figures.
#[derive(Debug)]
pub struct TraceTap {
    header: LogHeader,
    traces: Traces,
    /// The last record while it is not a kept sample, so that the series always end with it.
    pending: Option<StepRecord>,
}

impl TraceTap {
    /// An empty tap for the log `header` of a run of `spec`.
    pub fn new(header: LogHeader, spec: &RunSpec) -> Self {
        let traces = Traces::new(
            &header,
            spec.plant.level == Level::Dynamic,
            (spec.settle_l_frac, spec.settle_phi),
        );
        Self {
            header,
            traces,
            pending: None,
        }
    }

    /// Takes the next record of the log (one entry per robot of the header); hands the buffers
    /// it no longer needs to `recycle`.
    pub(crate) fn take(&mut self, rec: StepRecord, recycle: &mut dyn FnMut(StepRecord)) {
        if self.traces.add(&rec, self.header.dt) {
            if let Some(old) = self.pending.take() {
                recycle(old);
            }
            recycle(rec);
        } else if let Some(old) = self.pending.replace(rec) {
            recycle(old);
        }
    }

    /// The header and the traces, ending with the last record taken; `None` if none was.
    pub(crate) fn finish(mut self) -> Option<(LogHeader, Traces)> {
        if let Some(rec) = self.pending.take() {
            self.traces.push_sample(&rec, self.header.dt);
        }
        (!self.traces.t.is_empty()).then_some((self.header, self.traces))
    }
}

impl Tap for TraceTap {
    fn logged(&mut self, rec: StepRecord, recycle: &mut dyn FnMut(StepRecord)) {
        self.take(rec, recycle);
    }
}

impl Traces {
    pub(crate) fn new(h: &LogHeader, dynamic: bool, settle: (f64, f64)) -> Self {
        let robots = h.parents.len();
        let followers: Vec<_> = h
            .parents
            .iter()
            .zip(&h.slots)
            .enumerate()
            .filter_map(|(i, (p, s))| match (p, s) {
                // A parent outside the fleet (a corrupt header) is left out, not indexed.
                (Some(p), Some((l_d, phi_d))) if (*p as usize) < robots => Some(Follower {
                    id: i,
                    parent: *p as usize,
                    l_d: *l_d,
                    phi_d: *phi_d,
                    in_band_since: None,
                    violated: false,
                    stopped: None,
                }),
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
            tree: crate::record::tree::Tree::new(
                h.parents.clone(),
                h.slots.clone(),
                h.changes.clone(),
            ),
            err_lines: followers.len().min(ERROR_LINES),
            followers,
            dynamic,
            settle,
            stride: records.div_ceil(max_points as u64).max(1),
            max_points,
            skip: 0,
            t: Vec::new(),
            pose: Vec::new(),
            err: Vec::new(),
            env: Vec::new(),
            est: Vec::new(),
            first_parent: Vec::new(),
            reparented: Vec::new(),
            failures: Vec::new(),
        }
        .with_first_parents()
    }

    fn with_first_parents(mut self) -> Self {
        self.first_parent = self.followers.iter().map(|f| f.parent).collect();
        self
    }

    /// Follower `j`'s parent at time `t` [s].
    pub(crate) fn parent_at(&self, j: usize, t: f64) -> usize {
        self.reparented
            .iter()
            .rev()
            .find(|&&(tc, jc, _)| jc == j && tc <= t)
            .map_or(self.first_parent[j], |c| c.2)
    }

    /// True when follower `j`'s controller has stopped by time `t` [s].
    pub(crate) fn stopped_at(&self, j: usize, t: f64) -> bool {
        let id = self.followers[j].id;
        self.failures.iter().any(|&(r, tf, _)| r == id && tf <= t)
    }

    pub(crate) fn samples(&self) -> usize {
        self.t.len()
    }

    /// Takes one record; returns whether it was kept as a sample.
    pub(crate) fn add(&mut self, rec: &StepRecord, dt: f64) -> bool {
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
            let env = self.errors(rec, false, dt);
            if let Some(last) = self.env.last_mut() {
                *last = [max_nan(last[0], env[0]), max_nan(last[1], env[1])];
            }
        }
        keep
    }

    /// Keeps `rec` as a sample (the last record always is).
    pub(crate) fn push_sample(&mut self, rec: &StepRecord, dt: f64) {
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
        let env = self.errors(rec, true, dt);
        self.env.push(env);
    }

    /// The envelope of the followers' errors at `rec`, pushing the drawn lines' errors if `keep`;
    /// follows each follower in and out of its settling band.
    fn errors(&mut self, rec: &StepRecord, keep: bool, dt: f64) -> [f64; 2] {
        if rec.step >= self.tree.next_step {
            self.tree_changes(rec, dt);
        }
        let mut env = [0.0_f64; 2];
        let (frac, band_phi) = self.settle;
        for (j, f) in self.followers.iter_mut().enumerate() {
            if f.stopped.is_some() {
                if keep && j < self.err_lines {
                    self.err.push([f64::NAN; 2]);
                }
                continue;
            }
            let (l, phi) =
                separation_bearing(&rec.entries[f.id].state, &rec.entries[f.parent].state);
            let e = [l - f.l_d, wrap(phi - f.phi_d)];
            env = [max_nan(env[0], e[0].abs()), max_nan(env[1], e[1].abs())];
            if keep && j < self.err_lines {
                self.err.push(e);
            }
            // As the metrics do: a NaN error counts as outside the band.
            if e[0].abs() < frac * f.l_d && e[1].abs() < band_phi {
                f.in_band_since.get_or_insert(rec.step);
            } else {
                f.violated = true;
                f.in_band_since = None;
            }
        }
        env
    }

    /// Takes the tree changes due at `rec`'s step into the followers.
    #[cold]
    fn tree_changes(&mut self, rec: &StepRecord, dt: f64) {
        let t = rec.step as f64 * dt;
        for r in self.tree.advance(rec.step, |i| rec.entries[i].state) {
            let r = r as usize;
            let Some(j) = self.followers.iter().position(|f| f.id == r) else {
                continue;
            };
            let f = &mut self.followers[j];
            if f.stopped.is_none() && self.tree.stopped[r].is_some() {
                f.stopped = self.tree.stopped[r];
                let s = rec.entries[r].state;
                self.failures.push((r, t, [s.x, s.y, s.theta]));
            }
            if let (Some(p), Some((l_d, phi_d))) = (self.tree.parent[r], self.tree.slot[r]) {
                if p as usize != f.parent {
                    self.reparented.push((t, j, p as usize));
                }
                (f.parent, f.l_d, f.phi_d) = (p as usize, l_d, phi_d);
            }
        }
    }

    /// Time from which follower `j` stays in its settling band to the end [s] (0 if it never
    /// left), `None` if it is outside at the end.
    pub(crate) fn settling_time(&self, j: usize, dt: f64) -> Option<f64> {
        let f = &self.followers[j];
        if f.violated {
            f.in_band_since.map(|k| k as f64 * dt)
        } else {
            Some(0.0)
        }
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

    pub(crate) fn pose(&self, sample: usize, robot: usize) -> [f64; 3] {
        self.pose[sample * self.robots + robot]
    }

    /// Follower `j`'s drawn error `c` (0: separation, 1: bearing) at every sample.
    pub(crate) fn error_series(&self, j: usize, c: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        (0..self.samples()).map(move |k| (self.t[k], self.err[k * self.err_lines + j][c]))
    }
}
