//! `formation._core.Sim`: the in-process closed loop ([`Stepper`]) stepped from Python, with
//! some robots driven by Python instead of their shipped controllers.

use crate::errors;
use crate::run::parse_run;
use ipc_types::agents_to_plant::Command;
use ipc_types::plant_to_agents::RobotState;
use ipc_types::{Level, LogEntry};
use orchestrator::cli::run::{draw, prepare};
use orchestrator::plot::FigureSize;
use orchestrator::record::log::{LogWriter, StepRecord};
use orchestrator::run::{RunOptions, Stepper, close_run, log_header};
use orchestrator::scenario::Loaded;
use pyo3::exceptions::{PyIndexError, PyRuntimeError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::time::{Duration, Instant};

/// A run in this process, one step at a time (see the stub `formation/_core.pyi`).
#[pyclass(unsendable, module = "formation._core")]
pub struct Sim {
    loaded: Loaded,
    opts: RunOptions,
    stepper: Option<Stepper>,
    /// The logged records so far, as log.bin holds them (for `log_bytes`).
    mirror: LogWriter<Vec<u8>>,
    record: StepRecord,
    /// Robots driven from Python in the current `step` call: (robot, a, b).
    driven: Vec<(usize, f64, f64)>,
    half_tracks: Vec<f64>,
    wall: Duration,
}

/// The command Python gives robot `robot` at step `k`: `(v_d, w_d)` at the kinematic level,
/// `(tau_l, tau_a)` at the dynamic one; the rest as an outside controller sends it
/// (docs/protocol.md): zero, with the link taken as fresh.
fn python_command(level: Level, k: u64, robot: usize, a: f64, b: f64) -> Command {
    let mut c = Command {
        step: k,
        robot: robot as u32,
        link_fate: k,
        ..Command::default()
    };
    match level {
        Level::Kinematic => (c.v_d, c.w_d) = (a, b),
        Level::Dynamic => (c.tau_l, c.tau_a) = (a, b),
    }
    c
}

/// Copies the step the stepper just recorded into the in-memory log when log.bin keeps it:
/// every `every`-th step, the last one, and a step that diverged.
fn mirror(
    log: &mut LogWriter<Vec<u8>>,
    record: &mut StepRecord,
    s: &Stepper,
    every: u64,
    last: u64,
) {
    let Some(k) = s.recorded() else { return };
    if k % every == 0 || k == last || s.diverged().is_some() {
        record.step = k;
        record.entries.clear();
        record.entries.extend_from_slice(s.entries());
        let _ = log.write(record);
    }
}

fn state_tuple(s: &RobotState) -> [f64; 5] {
    [s.x, s.y, s.theta, s.v, s.w]
}

impl Sim {
    fn stepper(&self) -> PyResult<&Stepper> {
        self.stepper
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("the simulation has been finished"))
    }

    fn robot_index(&self, robot: i64) -> PyResult<usize> {
        let n = self.loaded.spec.robots();
        usize::try_from(robot)
            .ok()
            .filter(|&r| r < n)
            .ok_or_else(|| {
                PyIndexError::new_err(format!("robot {robot}: the run has robots 0 to {}", n - 1))
            })
    }

    fn parse_commands(&mut self, commands: Option<&Bound<'_, PyDict>>) -> PyResult<()> {
        self.driven.clear();
        let Some(d) = commands else { return Ok(()) };
        for (key, value) in d.iter() {
            let robot = self.robot_index(key.extract()?)?;
            let (a, b): (f64, f64) = value.extract()?;
            self.driven.push((robot, a, b));
        }
        Ok(())
    }

    /// One step: Python's commands in place of the controllers', then the stepper's advance,
    /// and the record mirrored when the log keeps it.
    fn one_step(&mut self) -> PyResult<bool> {
        let level = self.loaded.spec.plant.level;
        let every = self.opts.log_every.max(1);
        let last = self.loaded.spec.steps;
        let s = self.stepper.as_mut().expect("checked by the caller");
        let k = s.k();
        if k < last {
            let cmds = s.commands_mut();
            for &(r, a, b) in &self.driven {
                cmds[r] = python_command(level, k, r, a, b);
            }
        }
        let out = &self.opts.out;
        let advance = |s: &mut Stepper| {
            s.advance()
                .map_err(|e| Python::attach(|py| errors::run(py, &e, Some(out))))
        };
        let mut goes_on = advance(s)?;
        mirror(&mut self.mirror, &mut self.record, s, every, last);
        if goes_on && s.k() == last {
            // The last step has nothing left to command: it is recorded at once, and the run
            // is done once its last integration is.
            goes_on = advance(s)?;
            mirror(&mut self.mirror, &mut self.record, s, every, last);
        }
        Ok(goes_on)
    }
}

#[pymethods]
impl Sim {
    /// A simulation of `formation run ARGS...` in this process, at step 0.
    #[new]
    #[pyo3(signature = (args, scenario_text=None))]
    // PyO3 hands Python arguments over as owned values.
    #[allow(clippy::needless_pass_by_value)]
    fn new(py: Python<'_>, args: Vec<String>, scenario_text: Option<String>) -> PyResult<Self> {
        let a = parse_run(py, &args)?;
        let p = prepare(&a, scenario_text.as_deref()).map_err(|f| errors::failure(py, &f, None))?;
        let (loaded, mut opts) = (p.loaded, p.opts);
        // Python asks for the summary when it wants it (`summary_json`, `finish`).
        opts.quiet = true;
        let stepper =
            Stepper::start(&loaded, &opts).map_err(|e| errors::run(py, &e, Some(&opts.out)))?;
        let header = log_header(&loaded.spec, opts.log_every);
        let mirror = LogWriter::new(Vec::new(), &header)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let n = loaded.spec.robots();
        Ok(Self {
            half_tracks: loaded
                .spec
                .plant
                .bodies
                .iter()
                .map(|b| b.half_track)
                .collect(),
            loaded,
            opts,
            stepper: Some(stepper),
            mirror,
            record: StepRecord {
                step: 0,
                entries: Vec::<LogEntry>::with_capacity(n),
            },
            driven: Vec::new(),
            wall: Duration::ZERO,
        })
    }

    /// Number of robots N.
    #[getter]
    fn robots(&self) -> usize {
        self.loaded.spec.robots()
    }

    /// The run's last step (steps 0 to `steps` are recorded).
    #[getter]
    fn steps(&self) -> u64 {
        self.loaded.spec.steps
    }

    /// The step dt [s].
    #[getter]
    fn dt(&self) -> f64 {
        self.loaded.spec.dt
    }

    /// "kinematic" or "dynamic".
    #[getter]
    fn level(&self) -> &'static str {
        match self.loaded.spec.plant.level {
            Level::Kinematic => "kinematic",
            Level::Dynamic => "dynamic",
        }
    }

    /// The current step k: the states are those of step k, not yet stepped.
    #[getter]
    fn k(&self) -> u64 {
        self.stepper
            .as_ref()
            .map_or(self.loaded.spec.steps, Stepper::k)
    }

    /// Whether the run has ended (its last step recorded, or it diverged).
    #[getter]
    fn done(&self) -> bool {
        self.stepper.as_ref().is_none_or(Stepper::ended)
    }

    /// The run folder.
    #[getter]
    fn folder(&self) -> String {
        self.opts.out.display().to_string()
    }

    /// Each robot's parent (-1 for the leader).
    #[getter]
    fn parents(&self) -> Vec<i64> {
        let p = self.loaded.spec.parents();
        p.iter().map(|p| p.map_or(-1, i64::from)).collect()
    }

    /// Each robot's current slot (l_d [px], phi_d [rad]); (0, 0) for the leader.
    #[getter]
    fn slots(&self) -> PyResult<Vec<(f64, f64)>> {
        let s = self.stepper()?;
        Ok((0..self.robots())
            .map(|i| s.agent(i).slot().unwrap_or((0.0, 0.0)))
            .collect())
    }

    /// Each robot's half wheel track, the radius of its body [px].
    #[getter]
    fn half_tracks(&self) -> Vec<f64> {
        self.half_tracks.clone()
    }

    /// The velocity bound |v| <= v_max [px/s] (None: unbounded).
    #[getter]
    fn v_max(&self) -> Option<f64> {
        self.loaded
            .spec
            .agents
            .first()
            .and_then(|a| a.saturation.v_max)
    }

    /// The turn-rate bound |w| <= w_max [rad/s] (None: unbounded).
    #[getter]
    fn w_max(&self) -> Option<f64> {
        self.loaded
            .spec
            .agents
            .first()
            .and_then(|a| a.saturation.w_max)
    }

    /// Each robot's true mass [kg].
    #[getter]
    fn masses(&self) -> Vec<f64> {
        self.loaded
            .spec
            .plant
            .bodies
            .iter()
            .map(|b| b.mass)
            .collect()
    }

    /// Each robot's true moment of inertia [kg px^2].
    #[getter]
    fn inertias(&self) -> Vec<f64> {
        self.loaded
            .spec
            .plant
            .bodies
            .iter()
            .map(|b| b.inertia)
            .collect()
    }

    /// Every robot's state at step k: N records of 7 little-endian f64 (x, y [px], theta [rad],
    /// v [px/s], w [rad/s], a_v [px/s^2], a_w [rad/s^2]).
    fn states_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let s = self.stepper()?;
        let mut out = Vec::with_capacity(s.states().len() * 56);
        for r in s.states() {
            for f in [r.x, r.y, r.theta, r.v, r.w, r.a_v, r.a_w] {
                out.extend_from_slice(&f.to_le_bytes());
            }
        }
        Ok(PyBytes::new(py, &out))
    }

    /// What robot `robot`'s controller sees at step k: (x, y, theta, v, w) of its own state,
    /// (x, y, theta, v, w) of its parent as received over its link, that message's age
    /// [steps], the errors e_l = l_d - l [px] and e_phi = wrap(phi_d - phi) [rad] from that
    /// received state, and the slot (l_d, phi_d). The leader's parent fields are 0.
    fn observation(&self, robot: i64) -> PyResult<[f64; 15]> {
        let i = self.robot_index(robot)?;
        let s = self.stepper()?;
        let own = s.states()[i];
        let a = s.agent(i);
        let mut o = [0.0; 15];
        o[..5].copy_from_slice(&state_tuple(&own));
        if let (Some((p, age)), Some((l_d, phi_d))) = (a.seen(), a.slot()) {
            let (l, phi) = agents::follower::separation_bearing(&own, &p);
            o[5..10].copy_from_slice(&state_tuple(&p));
            o[10] = age as f64;
            o[11] = l_d - l;
            o[12] = ipc_types::wrap(phi_d - phi);
            o[13] = l_d;
            o[14] = phi_d;
        }
        Ok(o)
    }

    /// Advances `steps` steps; the robots in `commands` ({robot: (a, b)}) are driven by that
    /// pair at each of them: (v [px/s], w [rad/s]) at the kinematic level, (tau_l, tau_a) at the
    /// dynamic level. Returns whether the run goes on.
    #[pyo3(signature = (commands=None, steps=1))]
    fn step(&mut self, commands: Option<&Bound<'_, PyDict>>, steps: u64) -> PyResult<bool> {
        if self.done() {
            return Err(PyRuntimeError::new_err(format!(
                "the run has ended at step {}; start a new Sim",
                self.k()
            )));
        }
        self.parse_commands(commands)?;
        let t0 = Instant::now();
        let mut goes_on = true;
        for _ in 0..steps {
            goes_on = self.one_step()?;
            if !goes_on {
                break;
            }
        }
        self.wall += t0.elapsed();
        Ok(goes_on)
    }

    /// The smallest gap between two robots' bodies at step k: the distance of their centres
    /// less their half tracks [px] (negative when they overlap), and the two robots.
    fn min_distance(&self) -> PyResult<(f64, usize, usize)> {
        let st = self.stepper()?.states();
        let mut best = (f64::INFINITY, 0, 0);
        for i in 0..st.len() {
            for j in i + 1..st.len() {
                let d = (st[i].x - st[j].x).hypot(st[i].y - st[j].y)
                    - self.half_tracks[i]
                    - self.half_tracks[j];
                if d < best.0 {
                    best = (d, i, j);
                }
            }
        }
        Ok(best)
    }

    /// (robot, step, quantity) where the run diverged, if it did.
    fn diverged(&self) -> Option<(u32, u64, String)> {
        let d = self.stepper.as_ref()?.diverged()?;
        Some((d.robot, d.step, d.field.clone()))
    }

    /// The records logged so far, with the header, as log.bin's bytes.
    fn log_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, self.mirror.get_ref())
    }

    /// The metrics of the steps so far, as summary.json's `summary` says them (JSON).
    fn summary_json(&self) -> PyResult<String> {
        let s = self.stepper()?.summary_so_far();
        serde_json::to_string(&s).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Ends the run: flushes log.bin, writes summary.json and the figures; returns the folder.
    /// Idempotent.
    fn finish(&mut self, py: Python<'_>) -> PyResult<String> {
        if let Some(s) = self.stepper.take() {
            let done = s
                .finish()
                .map_err(|e| errors::run(py, &e, Some(&self.opts.out)))?;
            let mut report = close_run(
                &self.loaded,
                &self.opts,
                done.summary,
                done.diverged,
                done.tap,
                self.wall,
            )
            .map_err(|e| errors::run(py, &e, Some(&self.opts.out)))?;
            draw(&mut report, &self.loaded.spec, FigureSize::default())
                .map_err(|e| errors::plots(py, &e.to_string(), &self.opts.out))?;
        }
        Ok(self.folder())
    }
}
