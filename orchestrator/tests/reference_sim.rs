//! An independent reference simulation of the closed loop, written from control-laws.md
//! section 11 alone (no law, path or integrator of the `agents` or `plant` crates is called), and
//! compared with the project's in-process run.
//!
//! The reference integrates the whole formation as one continuous-time ODE with classical RK4 at
//! h = 0.5 ms. At every RK4 stage the robots are evaluated in index order: the leader with
//! Kanayama (eq 8), each follower with law U (section 8, `use_dbeta = false`) from its parent's
//! pose and *actual* (v, w) at that same stage, then the level's inner loop:
//! * kinematic, state `[x, y, theta, v~, w~]`: the robot moves with (v_d, w_d) and the derivative
//!   filter `v~' = (v_d - v~)/tau_f` runs alongside;
//! * dynamic, state `[x, y, theta, v, w, v~, w~, v_m, w_m, m^, k_l, I^, k_a]`: the torque law
//!   with MRAC and projection of section 10 drives `m v' = tau_l`, `I w' = tau_a`.
//!
//! The project instead runs a discrete controller: commands held over each step, the parent's
//! velocity and acceleration as measured at the step, controller states advanced by explicit
//! Euler. The two therefore differ by O(h); each test prints the measured difference and asserts
//! a tolerance a few times larger (run with `--nocapture` to see the figures).

use agents::Role;
use agents::reference::Path;
use ipc_types::Level;
use orchestrator::record::log::{LogReader, StepRecord};
use orchestrator::record::metrics::Summary;
use orchestrator::run::{RunOptions, run_in_process};
use orchestrator::scenario::{Overrides, resolve};
use std::f64::consts::{FRAC_PI_2, PI};

// ------------------------------------------------------------------------------------------------
// Section 12: gains and parameters
// ------------------------------------------------------------------------------------------------

/// Integration step h [s] (section 11).
const H: f64 = 0.0005;
/// Kanayama gains k1 [1/s], k2 [1/px^2], k3 [1/px].
const LK: (f64, f64, f64) = (0.5, 0.0025, 0.1);
/// Law U: c1 [1/s], c2 [1/px^2], c3 [1/s], rho [px], v_rmin [px/s].
const U_C1: f64 = 1.0;
const U_C2: f64 = 0.04;
const U_C3: f64 = 2.0;
const U_RHO: f64 = 20.0;
const U_VRMIN: f64 = 0.5;
/// True body: m [kg], I [kg px^2].
const MASS: f64 = 10.0;
const INERTIA: f64 = 2000.0;
/// MRAC: T_v = T_w [1/s], tau_f [s], gamma1..4, projection band.
const T_VW: f64 = 10.0;
const TAU_F: f64 = 0.05;
const GAMMA: [f64; 4] = [0.5, 5.0, 2e3, 2e4];
const PROJ: (f64, f64) = (0.1, 10.0);
/// Settling band of the metrics: |l - l_d| < 1 % of l_d and |phi - phi_d| < 0.01 rad.
const BAND: f64 = 0.01;
/// The trajectories are compared every 0.1 s [s].
const SAMPLE_PERIOD: f64 = 0.1;

fn wrap(a: f64) -> f64 {
    a.sin().atan2(a.cos())
}

// ------------------------------------------------------------------------------------------------
// Section 13a: the scenarios, copied from the tables (not read from the scenario files)
// ------------------------------------------------------------------------------------------------

#[derive(Debug, Clone, Copy)]
enum RefPath {
    /// From (x0, y0) with heading theta0 at speed v.
    Line { x0: f64, y0: f64, th0: f64, v: f64 },
    /// Section 4: theta_R = theta0 + w t, x_R = x0 + (v/w)(sin theta_R - sin theta0),
    /// y_R = y0 - (v/w)(cos theta_R - cos theta0).
    Circle {
        x0: f64,
        y0: f64,
        th0: f64,
        v: f64,
        w: f64,
    },
}

impl RefPath {
    /// `(x_R, y_R, theta_R, v_R, w_R)` at time t.
    fn at(self, t: f64) -> (f64, f64, f64, f64, f64) {
        match self {
            RefPath::Line { x0, y0, th0, v } => {
                (x0 + v * t * th0.cos(), y0 + v * t * th0.sin(), th0, v, 0.0)
            }
            RefPath::Circle { x0, y0, th0, v, w } => {
                let th = th0 + w * t;
                let r = v / w;
                (
                    x0 + r * (th.sin() - th0.sin()),
                    y0 - r * (th.cos() - th0.cos()),
                    th,
                    v,
                    w,
                )
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct RobotDef {
    parent: Option<usize>,
    l_d: f64,
    phi_d: f64,
    pose: [f64; 3],
}

#[derive(Debug, Clone)]
struct Scenario {
    name: &'static str,
    duration: f64,
    path: RefPath,
    robots: Vec<RobotDef>,
}

const fn leader(pose: [f64; 3]) -> RobotDef {
    RobotDef {
        parent: None,
        l_d: 0.0,
        phi_d: 0.0,
        pose,
    }
}

const fn follower(l_d: f64, phi_d: f64, pose: [f64; 3]) -> RobotDef {
    RobotDef {
        parent: Some(0),
        l_d,
        phi_d,
        pose,
    }
}

const NORTH_LINE: RefPath = RefPath::Line {
    x0: 400.0,
    y0: 300.0,
    th0: FRAC_PI_2,
    v: 5.0,
};

fn paper_line() -> Scenario {
    Scenario {
        name: "paper-line",
        duration: 100.0,
        path: NORTH_LINE,
        robots: vec![
            leader([400.0, 300.0, FRAC_PI_2]),
            follower(100.0, FRAC_PI_2, [100.0, 0.0, FRAC_PI_2]),
            follower(100.0, 3.0 * FRAC_PI_2, [700.0, 0.0, FRAC_PI_2]),
        ],
    }
}

fn paper_triangle() -> Scenario {
    let l = 300.0 * 2f64.sqrt();
    Scenario {
        name: "paper-triangle",
        duration: 100.0,
        path: NORTH_LINE,
        robots: vec![
            leader([400.0, 300.0, FRAC_PI_2]),
            follower(l, 3.0 * PI / 4.0, [100.0, 0.0, FRAC_PI_2]),
            follower(l, -3.0 * PI / 4.0, [700.0, 0.0, FRAC_PI_2]),
        ],
    }
}

fn circle_line() -> Scenario {
    Scenario {
        name: "circle-line",
        duration: 200.0,
        path: RefPath::Circle {
            x0: 400.0,
            y0: 300.0,
            th0: FRAC_PI_2,
            v: 5.0,
            w: 0.025,
        },
        robots: vec![
            leader([390.0, 290.0, FRAC_PI_2 - 0.1]),
            follower(100.0, FRAC_PI_2, [280.0, 270.0, FRAC_PI_2 - 0.2]),
            follower(100.0, -FRAC_PI_2, [530.0, 280.0, FRAC_PI_2 + 0.2]),
        ],
    }
}

// ------------------------------------------------------------------------------------------------
// The laws (sections 2-4, 8, 10), written out again
// ------------------------------------------------------------------------------------------------

/// Eq 8: the Kanayama command for a robot at `(x, y, th)` tracking the reference at time t.
fn kanayama(path: RefPath, t: f64, x: f64, y: f64, th: f64) -> (f64, f64) {
    let (xr, yr, thr, vr, wr) = path.at(t);
    let (s, c) = th.sin_cos();
    let (dx, dy) = (xr - x, yr - y);
    let xe = c * dx + s * dy;
    let ye = -s * dx + c * dy;
    let the = wrap(thr - th);
    (
        vr * the.cos() + LK.0 * xe,
        wr + LK.1 * vr * ye + LK.2 * vr * the.sin(),
    )
}

/// What a robot's children see of it at one stage: pose and actual velocities.
#[derive(Debug, Clone, Copy, Default)]
struct Seen {
    x: f64,
    y: f64,
    th: f64,
    v: f64,
    w: f64,
}

/// Relative position of `(x, y)` in the parent's body frame (eq 1): `(L_x, L_y)`.
fn body_frame(p: &Seen, x: f64, y: f64) -> (f64, f64) {
    let (s, c) = p.th.sin_cos();
    let (dx, dy) = (x - p.x, y - p.y);
    (dx * c + dy * s, -dx * s + dy * c)
}

/// Law U with w_r = w_L. `beta` is the held slot-velocity direction: it is used while
/// v_r < v_rmin (a parent nearly at rest, the first milliseconds at the dynamic level) and
/// refreshed when `refresh` (the first RK4 stage of a step) and v_r >= v_rmin.
fn law_u(
    d: &RobotDef,
    p: &Seen,
    x: f64,
    y: f64,
    th: f64,
    beta: &mut f64,
    refresh: bool,
) -> (f64, f64) {
    let (lx, ly) = body_frame(p, x, y);
    let (lxd, lyd) = (d.l_d * d.phi_d.cos(), d.l_d * d.phi_d.sin());
    let (xe, ye) = (lxd - lx, lyd - ly);
    let the = wrap(th - p.th);
    let (f1, f2) = (p.v - p.w * lyd, p.w * lxd);
    let vr = f1.hypot(f2);
    let b = if vr >= U_VRMIN {
        let b = f2.atan2(f1);
        if refresh {
            *beta = b;
        }
        b
    } else {
        *beta
    };
    let psi = wrap(the - b);
    let (s, c) = the.sin_cos();
    let pp = xe * c + ye * s;
    let q = -xe * s + ye * c;
    let g = 1.0 / (1.0 + (xe * xe + ye * ye) / (U_RHO * U_RHO)).sqrt();
    (
        vr * psi.cos() + U_C1 * g * pp,
        p.w + U_C2 * vr * g * q - U_C3 * psi.sin(),
    )
}

/// Section 10 projection: no derivative that pushes a parameter further past its band.
fn project(p: f64, dp: f64, p0: f64) -> f64 {
    if (p <= PROJ.0 * p0 && dp < 0.0) || (p >= PROJ.1 * p0 && dp > 0.0) {
        0.0
    } else {
        dp
    }
}

// ------------------------------------------------------------------------------------------------
// The closed loop as one ODE
// ------------------------------------------------------------------------------------------------

/// Index of each quantity in a robot's dynamic-level state.
mod dyn_ix {
    pub const V: usize = 3;
    pub const W: usize = 4;
    pub const VF: usize = 5;
    pub const WF: usize = 6;
    pub const VM: usize = 7;
    pub const WM: usize = 8;
    pub const MH: usize = 9;
    pub const KL: usize = 10;
    pub const IH: usize = 11;
    pub const KA: usize = 12;
}

/// The reference closed loop: every robot's state in one vector, index order.
struct RefSim {
    sc: Scenario,
    level: Level,
    /// RK4 step [s].
    h: f64,
    /// Numbers per robot: 5 (kinematic) or 13 (dynamic).
    stride: usize,
    state: Vec<f64>,
    /// Initial (m^, k_l, I^, k_a) per robot, for the projection.
    init: Vec<[f64; 4]>,
    beta: Vec<f64>,
    seen: Vec<Seen>,
}

impl RefSim {
    /// Section 11 initialisation: robots at their poses (at rest at the dynamic level, with
    /// m^0 = f_i m, I^0 = f_i I, f = 1.5, 0.5, ...), then the t = 0 commands evaluated in index
    /// order with the filter states set to them.
    fn new(sc: Scenario, level: Level, h: f64) -> Self {
        let n = sc.robots.len();
        let stride = match level {
            Level::Kinematic => 5,
            Level::Dynamic => 13,
        };
        let mut state = vec![0.0; n * stride];
        let mut init = vec![[0.0; 4]; n];
        for (i, r) in sc.robots.iter().enumerate() {
            state[i * stride..i * stride + 3].copy_from_slice(&r.pose);
            if level == Level::Dynamic {
                let f = if i % 2 == 0 { 1.5 } else { 0.5 };
                let p = [f * MASS, T_VW * f * MASS, f * INERTIA, T_VW * f * INERTIA];
                state[i * stride + dyn_ix::MH..i * stride + dyn_ix::MH + 4].copy_from_slice(&p);
                init[i] = p;
            }
        }
        let mut sim = Self {
            sc,
            level,
            h,
            stride,
            state,
            init,
            beta: vec![0.0; n],
            seen: vec![Seen::default(); n],
        };
        let mut s = std::mem::take(&mut sim.state);
        let mut ds = vec![0.0; s.len()];
        sim.deriv(0.0, &mut s, &mut ds, Stage::Init);
        sim.state = s;
        sim
    }

    /// The whole right-hand side at time t, robots in index order. `Stage::Init` also sets the
    /// filter states to the commands (and beta to its first value).
    fn deriv(&mut self, t: f64, s: &mut [f64], ds: &mut [f64], stage: Stage) {
        let n = self.sc.robots.len();
        let k = self.stride;
        for i in 0..n {
            let d = self.sc.robots[i];
            let q = &mut s[i * k..(i + 1) * k];
            let (x, y, th) = (q[0], q[1], q[2]);
            let (v_d, w_d) = match d.parent {
                None => kanayama(self.sc.path, t, x, y, th),
                Some(p) => {
                    let parent = self.seen[p];
                    if stage == Stage::Init {
                        let (lxd, lyd) = (d.l_d * d.phi_d.cos(), d.l_d * d.phi_d.sin());
                        self.beta[i] = (parent.w * lxd).atan2(parent.v - parent.w * lyd);
                    }
                    law_u(
                        &d,
                        &parent,
                        x,
                        y,
                        th,
                        &mut self.beta[i],
                        stage == Stage::First,
                    )
                }
            };
            // No saturation in the compared scenarios (section 13a: "saturation none").
            let dq = &mut ds[i * k..(i + 1) * k];
            match self.level {
                Level::Kinematic => {
                    if stage == Stage::Init {
                        q[3] = v_d;
                        q[4] = w_d;
                    }
                    let (r_v, r_w) = ((v_d - q[3]) / TAU_F, (w_d - q[4]) / TAU_F);
                    self.seen[i] = Seen {
                        x,
                        y,
                        th,
                        v: v_d,
                        w: w_d,
                    };
                    dq.copy_from_slice(&[v_d * th.cos(), v_d * th.sin(), w_d, r_v, r_w]);
                }
                Level::Dynamic => {
                    use dyn_ix::*;
                    if stage == Stage::Init {
                        q[VF] = v_d;
                        q[WF] = w_d;
                    }
                    let (v, w) = (q[V], q[W]);
                    let r_v = (v_d - q[VF]) / TAU_F;
                    let r_w = (w_d - q[WF]) / TAU_F;
                    let tau_l = q[MH] * r_v + q[KL] * (v_d - v);
                    let tau_a = q[IH] * r_w + q[KA] * (w_d - w);
                    let (e_v, e_w) = (v - q[VM], w - q[WM]);
                    let p0 = self.init[i];
                    self.seen[i] = Seen { x, y, th, v, w };
                    dq[0] = v * th.cos();
                    dq[1] = v * th.sin();
                    dq[2] = w;
                    dq[V] = tau_l / MASS;
                    dq[W] = tau_a / INERTIA;
                    dq[VF] = r_v;
                    dq[WF] = r_w;
                    dq[VM] = r_v + T_VW * (v_d - q[VM]);
                    dq[WM] = r_w + T_VW * (w_d - q[WM]);
                    dq[MH] = project(q[MH], -GAMMA[0] * e_v * r_v, p0[0]);
                    dq[KL] = project(q[KL], -GAMMA[1] * e_v * (v_d - v), p0[1]);
                    dq[IH] = project(q[IH], -GAMMA[2] * e_w * r_w, p0[2]);
                    dq[KA] = project(q[KA], -GAMMA[3] * e_w * (w_d - w), p0[3]);
                }
            }
        }
    }

    /// One classical RK4 step of the whole state from t to t + h. The stage states are
    /// scratch copies, so `deriv` never touches the state itself here.
    fn step(&mut self, t: f64, ws: &mut Work) {
        let h = self.h;
        let mut s = std::mem::take(&mut self.state);
        let Work {
            tmp,
            k: [k1, k2, k3, k4],
        } = ws;
        let at = |tmp: &mut Vec<f64>, s: &[f64], a: f64, k: &[f64]| {
            for ((x, s), k) in tmp.iter_mut().zip(s).zip(k) {
                *x = s + a * k;
            }
        };
        tmp.copy_from_slice(&s);
        self.deriv(t, tmp, k1, Stage::First);
        at(tmp, &s, h / 2.0, k1);
        self.deriv(t + h / 2.0, tmp, k2, Stage::Later);
        at(tmp, &s, h / 2.0, k2);
        self.deriv(t + h / 2.0, tmp, k3, Stage::Later);
        at(tmp, &s, h, k3);
        self.deriv(t + h, tmp, k4, Stage::Later);
        for (e, x) in s.iter_mut().enumerate() {
            *x += h / 6.0 * (k1[e] + 2.0 * k2[e] + 2.0 * k3[e] + k4[e]);
        }
        self.state = s;
    }

    fn pose(&self, i: usize) -> [f64; 3] {
        let q = &self.state[i * self.stride..];
        [q[0], q[1], q[2]]
    }

    /// `(m^, I^)` of robot i (dynamic level).
    fn estimates(&self, i: usize) -> (f64, f64) {
        let q = &self.state[i * self.stride..];
        (q[dyn_ix::MH], q[dyn_ix::IH])
    }

    /// Whether follower i is inside the settling band now.
    fn in_band(&self, i: usize) -> bool {
        let d = self.sc.robots[i];
        let p = self.pose(d.parent.expect("a follower"));
        let [x, y, _] = self.pose(i);
        let parent = Seen {
            x: p[0],
            y: p[1],
            th: p[2],
            ..Seen::default()
        };
        let (lx, ly) = body_frame(&parent, x, y);
        (lx.hypot(ly) - d.l_d).abs() < BAND * d.l_d && wrap(ly.atan2(lx) - d.phi_d).abs() < BAND
    }
}

/// Which evaluation of the right-hand side this is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    /// t = 0, before the first step: also sets the filter states and beta (section 11).
    Init,
    /// The first RK4 stage of a step: the only one that may refresh the held beta, as the mode
    /// logic of section 7 runs only in the first stage.
    First,
    /// Stages 2 to 4.
    Later,
}

/// Scratch space of one RK4 step: the stage state and the four slopes.
struct Work {
    tmp: Vec<f64>,
    k: [Vec<f64>; 4],
}

/// Steps between two compared samples: every 0.1 s.
fn log_every(dt: f64) -> u64 {
    (SAMPLE_PERIOD / dt).round() as u64
}

/// One sample of a reference run: time [s], every robot's pose and (dynamic level) (m^, I^).
type Sample = (f64, Vec<[f64; 3]>, Vec<(f64, f64)>);

/// What a reference run leaves: poses (and estimates) every 0.1 s, settling times.
struct RefRun {
    /// `(time [s], poses, estimates (m^, I^))` every 0.1 s and at the end.
    samples: Vec<Sample>,
    final_poses: Vec<[f64; 3]>,
    /// Per robot: `None` for the leader and for a follower outside the band at the end.
    settling: Vec<Option<f64>>,
}

fn run_reference(sc: Scenario, level: Level, h: f64) -> RefRun {
    let steps = (sc.duration / h).round() as u64;
    let every = log_every(h);
    let n = sc.robots.len();
    let mut sim = RefSim::new(sc, level, h);
    let m = sim.state.len();
    let mut ws = Work {
        tmp: vec![0.0; m],
        k: [vec![0.0; m], vec![0.0; m], vec![0.0; m], vec![0.0; m]],
    };
    let mut samples = Vec::new();
    // The last step at which each follower was outside the band, as the metrics define it.
    let mut last_out: Vec<Option<u64>> = vec![None; n];
    for k in 0..=steps {
        if k > 0 {
            sim.step((k - 1) as f64 * h, &mut ws);
        }
        for (i, lo) in last_out.iter_mut().enumerate().skip(1) {
            if !sim.in_band(i) {
                *lo = Some(k);
            }
        }
        if k % every == 0 || k == steps {
            let poses = (0..n).map(|i| sim.pose(i)).collect();
            let est = match level {
                Level::Dynamic => (0..n).map(|i| sim.estimates(i)).collect(),
                Level::Kinematic => Vec::new(),
            };
            samples.push((k as f64 * h, poses, est));
        }
    }
    let settling = (0..n)
        .map(|i| match last_out[i] {
            _ if i == 0 => None,
            None => Some(0.0),
            Some(k) if k == steps => None,
            Some(k) => Some((k + 1) as f64 * h),
        })
        .collect();
    RefRun {
        final_poses: (0..n).map(|i| sim.pose(i)).collect(),
        samples,
        settling,
    }
}

// ------------------------------------------------------------------------------------------------
// The project's run
// ------------------------------------------------------------------------------------------------

/// A fresh folder for one test, removed when the guard drops (also when the test fails).
fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("formation-refsim-{tag}-"))
        .tempdir()
        .expect("a temporary folder")
}

/// What the project's run leaves for the comparison.
struct ProjectRun {
    /// The project's step [s].
    dt: f64,
    summary: Summary,
    /// Every logged step (every 0.1 s and the last).
    records: Vec<StepRecord>,
}

/// The shipped scenario `name` at `level` with step `dt`, run in process.
fn run_project(name: &str, level: Level, dt: f64) -> ProjectRun {
    let loaded = resolve(
        name,
        &Overrides {
            level: Some(level),
            dt: Some(dt),
            ..Overrides::default()
        },
    )
    .expect("a shipped scenario");
    let dir = temp_dir(&format!("{name}-{level:?}-{dt}"));
    let report = run_in_process(
        &loaded,
        &RunOptions {
            out: dir.path().to_path_buf(),
            log_every: log_every(dt),
            quiet: true,
            plots: false,
            realtime: None,
            view: None,
            priority: "normal",
        },
        &|| false,
    )
    .expect("the run completes");
    let records = LogReader::open(&dir.path().join("log.bin"))
        .expect("the log opens")
        .records()
        .expect("the log reads");
    ProjectRun {
        dt,
        summary: report.summary,
        records,
    }
}

/// How far the project's run is from the reference.
#[derive(Debug, Clone, Copy)]
struct Diff {
    /// Largest position difference at the final step, over the robots [px].
    final_pos: f64,
    /// Largest heading difference at the final step [rad].
    final_theta: f64,
    /// Largest position difference over every 0.1 s sample and robot [px].
    traj_pos: f64,
    /// Time of that largest difference [s].
    traj_at: f64,
    /// Largest settling-time difference over the followers [s].
    settling: f64,
    /// Largest relative difference of m^ or I^, 0.1 s before the end (dynamic level).
    estimates: f64,
}

fn compare(name: &str, proj: &ProjectRun, reference: &RefRun) -> Diff {
    let mut d = Diff {
        final_pos: 0.0,
        final_theta: 0.0,
        traj_pos: 0.0,
        traj_at: 0.0,
        settling: 0.0,
        estimates: 0.0,
    };
    for (pp, rp) in proj.summary.robots.iter().zip(&reference.final_poses) {
        d.final_pos = d
            .final_pos
            .max((pp.final_pose.x - rp[0]).hypot(pp.final_pose.y - rp[1]));
        d.final_theta = d.final_theta.max(wrap(pp.final_pose.theta - rp[2]).abs());
    }
    assert_eq!(
        proj.records.len(),
        reference.samples.len(),
        "{name}: samples every 0.1 s"
    );
    let n = proj.records.len();
    for (j, (rec, (t, poses, est))) in proj.records.iter().zip(&reference.samples).enumerate() {
        assert!(
            (rec.step as f64 * proj.dt - t).abs() < 1e-9,
            "{name}: sample times"
        );
        for (e, p) in rec.entries.iter().zip(poses) {
            let dp = (e.state.x - p[0]).hypot(e.state.y - p[1]);
            if dp > d.traj_pos {
                (d.traj_pos, d.traj_at) = (dp, *t);
            }
        }
        // The final record carries no command (its estimates are 0): compare the one before.
        // The logged estimate is the value after that step's Euler update, half a millisecond
        // ahead of the state: far below the differences measured.
        if j + 2 == n {
            for (e, (m, i)) in rec.entries.iter().zip(est) {
                d.estimates = d.estimates.max(
                    ((e.cmd.m_hat - m) / m)
                        .abs()
                        .max(((e.cmd.i_hat - i) / i).abs()),
                );
            }
        }
    }
    for f in &proj.summary.followers {
        let p = f.settling_time_s.expect("the project's follower settles");
        let r = reference.settling[f.id as usize].expect("the reference follower settles");
        eprintln!(
            "{name}: F{} settles at {p:.4} s (project), {r:.4} s (reference)",
            f.id
        );
        d.settling = d.settling.max((p - r).abs());
    }
    eprintln!("{name}: {d:?}");
    d
}

/// Runs the project and the reference on one scenario at one level, both at h = 0.5 ms.
fn project_vs_reference(sc: Scenario, level: Level) -> Diff {
    let name = format!("{} {level:?}", sc.name);
    let proj = run_project(sc.name, level, H);
    let reference = run_reference(sc, level, H);
    compare(&name, &proj, &reference)
}

/// The tolerances of one comparison, each a few times the measured difference.
struct Tol {
    /// On the largest position difference over the run [px].
    traj_pos: f64,
    /// On the largest relative difference of m^ or I^ (0 at the kinematic level, which has none).
    estimates: f64,
}

fn assert_close(d: &Diff, tol: &Tol) {
    // Both runs end exactly in formation behind a leader exactly on its reference, so the final
    // poses agree to round-off (measured <= 7.8e-12 px and 8.2e-14 rad over the six runs); the
    // transient is what `traj_pos` checks.
    assert!(
        d.final_pos < 1e-9,
        "final position differs by {} px",
        d.final_pos
    );
    assert!(
        d.final_theta < 1e-10,
        "final heading differs by {} rad",
        d.final_theta
    );
    assert!(
        d.traj_pos < tol.traj_pos,
        "trajectories differ by {} px at {} s (tolerance {} px)",
        d.traj_pos,
        d.traj_at,
        tol.traj_pos
    );
    // Measured <= 1.5 ms (three steps) over the six runs; the band crossings are transversal.
    assert!(
        d.settling < 0.01,
        "settling times differ by {} s",
        d.settling
    );
    assert!(
        d.estimates <= tol.estimates,
        "m^ or I^ differ by {} (relative)",
        d.estimates
    );
}

/// The shipped scenario file says what the table of section 13a says.
fn assert_spec_matches_table(sc: &Scenario) {
    let loaded = resolve(sc.name, &Overrides::default()).expect("a shipped scenario");
    let spec = &loaded.spec;
    assert_eq!(spec.dt, H);
    assert_eq!(spec.steps, (sc.duration / H).round() as u64);
    assert_eq!((spec.settle_l_frac, spec.settle_phi), (BAND, BAND));
    assert_eq!(spec.robots(), sc.robots.len());
    for (i, (pose, r)) in spec.plant.initial.iter().zip(&sc.robots).enumerate() {
        assert!(
            (pose.x - r.pose[0]).abs() < 1e-9
                && (pose.y - r.pose[1]).abs() < 1e-9
                && wrap(pose.theta - r.pose[2]).abs() < 1e-12,
            "{} robot {i}: pose {pose:?}, table {:?}",
            sc.name,
            r.pose
        );
    }
    for (i, (slot, r)) in spec.slots().iter().zip(&sc.robots).enumerate() {
        if let Some((l_d, phi_d)) = slot {
            assert!(
                (l_d - r.l_d).abs() < 1e-9 && wrap(phi_d - r.phi_d).abs() < 1e-12,
                "{} robot {i}: slot ({l_d}, {phi_d}), table ({}, {})",
                sc.name,
                r.l_d,
                r.phi_d
            );
        }
    }
    let parents: Vec<_> = sc
        .robots
        .iter()
        .map(|r| r.parent.map(|p| p as u32))
        .collect();
    assert_eq!(spec.parents(), parents);
    for (i, a) in spec.agents.iter().enumerate() {
        let f = if i % 2 == 0 { 1.5 } else { 0.5 };
        assert_eq!(
            (a.m_hat0, a.i_hat0),
            (f * MASS, f * INERTIA),
            "robot {i}: initial estimates"
        );
        assert_eq!(
            (a.saturation.v_max, a.saturation.w_max),
            (None, None),
            "robot {i}: saturation"
        );
    }
    for (i, b) in spec.plant.bodies.iter().enumerate() {
        assert_eq!((b.mass, b.inertia), (MASS, INERTIA), "robot {i}: body");
    }
    let (x0, y0, th0, v, w) = sc.path.at(0.0);
    match (&spec.agents[0].role, sc.path) {
        (
            Role::Leader {
                path:
                    Path::Line {
                        x0: a,
                        y0: b,
                        theta0: c,
                        v: d,
                    },
                ..
            },
            RefPath::Line { .. },
        ) => {
            assert_eq!((*a, *b, *d), (x0, y0, v));
            assert!(wrap(c - th0).abs() < 1e-12);
        }
        (
            Role::Leader {
                path:
                    Path::Circle {
                        x0: a,
                        y0: b,
                        theta0: c,
                        v: d,
                        w: e,
                    },
                ..
            },
            RefPath::Circle { .. },
        ) => {
            assert_eq!((*a, *b, *d, *e), (x0, y0, v, w));
            assert!(wrap(c - th0).abs() < 1e-12);
        }
        (other, _) => panic!("{}: leader {other:?}, table path {:?}", sc.name, sc.path),
    }
}

// ------------------------------------------------------------------------------------------------
// Tests
// ------------------------------------------------------------------------------------------------

#[test]
fn shipped_scenarios_match_the_tables_of_section_13a() {
    for sc in [paper_line(), paper_triangle(), circle_line()] {
        assert_spec_matches_table(&sc);
    }
}

#[test]
fn paper_line_matches_the_reference_at_the_kinematic_level() {
    // Measured: 4.6e-3 px (largest over the trajectory), settling 22.079 s in both.
    let d = project_vs_reference(paper_line(), Level::Kinematic);
    assert_close(
        &d,
        &Tol {
            traj_pos: 0.015,
            estimates: 0.0,
        },
    );
}

#[test]
fn paper_triangle_matches_the_reference_at_the_kinematic_level() {
    // Measured: 2.3e-3 px; both followers start in formation and never leave the band.
    let d = project_vs_reference(paper_triangle(), Level::Kinematic);
    assert_close(
        &d,
        &Tol {
            traj_pos: 0.007,
            estimates: 0.0,
        },
    );
}

#[test]
fn circle_line_matches_the_reference_at_the_kinematic_level() {
    // Measured: 8.8e-3 px; settling F1 3.9200 / 3.9215 s, F2 4.1085 s in both.
    let d = project_vs_reference(circle_line(), Level::Kinematic);
    assert_close(
        &d,
        &Tol {
            traj_pos: 0.03,
            estimates: 0.0,
        },
    );
}

#[test]
fn paper_line_matches_the_reference_at_the_dynamic_level() {
    // Measured: 5.7e-3 px; settling F1 22.2785 / 22.2780 s, F2 22.1100 / 22.1105 s; m^, I^
    // within 0.29 % (F1 m^ 13.342 vs 13.315).
    let d = project_vs_reference(paper_line(), Level::Dynamic);
    assert_close(
        &d,
        &Tol {
            traj_pos: 0.02,
            estimates: 0.01,
        },
    );
}

#[test]
fn paper_triangle_matches_the_reference_at_the_dynamic_level() {
    // Measured: 1.4e-3 px; m^ within 0.08 %, I^ identical (the followers never turn).
    let d = project_vs_reference(paper_triangle(), Level::Dynamic);
    assert_close(
        &d,
        &Tol {
            traj_pos: 0.005,
            estimates: 0.003,
        },
    );
}

#[test]
fn circle_line_matches_the_reference_at_the_dynamic_level() {
    // Measured: 9.6e-3 px; settling within 1.5 ms; m^, I^ within 0.38 %.
    let d = project_vs_reference(circle_line(), Level::Dynamic);
    assert_close(
        &d,
        &Tol {
            traj_pos: 0.03,
            estimates: 0.012,
        },
    );
}

#[test]
fn the_project_converges_to_the_reference_at_first_order_in_dt() {
    // The discrete controller (held commands, parent seen as measured at the step, Euler
    // controller states) is a first-order method: halving the project's step halves its distance
    // to the reference. Measured on circle-line at the dynamic level: 9.63e-3 px at 0.5 ms,
    // 4.81e-3 px at 0.25 ms (ratio 2.00); m^, I^ 3.8e-3 and 1.9e-3 (ratio 2.0).
    let reference = run_reference(circle_line(), Level::Dynamic, H);
    let coarse = compare(
        "circle-line dt",
        &run_project("circle-line", Level::Dynamic, H),
        &reference,
    );
    let fine = compare(
        "circle-line dt/2",
        &run_project("circle-line", Level::Dynamic, H / 2.0),
        &reference,
    );
    let ratio = coarse.traj_pos / fine.traj_pos;
    assert!((1.8..2.2).contains(&ratio), "position ratio {ratio}");
    let ratio = coarse.estimates / fine.estimates;
    assert!((1.7..2.3).contains(&ratio), "estimate ratio {ratio}");
}

#[test]
fn the_reference_is_converged_in_its_own_step() {
    // Section 11 says h and h/2 agree to < 5e-7 px. Measured here on circle-line at the dynamic
    // level: 3.0e-10 px and 8.6e-10 (relative) on m^, I^; so the differences measured against
    // the project (1e-3 px and more) are the project's discretisation, not the reference's.
    let a = run_reference(circle_line(), Level::Dynamic, H);
    let b = run_reference(circle_line(), Level::Dynamic, H / 2.0);
    let mut worst: f64 = 0.0;
    let mut worst_est: f64 = 0.0;
    for ((ta, pa, ea), (tb, pb, eb)) in a.samples.iter().zip(&b.samples) {
        assert!((ta - tb).abs() < 1e-9);
        for (p, q) in pa.iter().zip(pb) {
            worst = worst.max((p[0] - q[0]).hypot(p[1] - q[1]));
        }
        for (p, q) in ea.iter().zip(eb) {
            worst_est = worst_est.max(((p.0 - q.0) / p.0).abs().max(((p.1 - q.1) / p.1).abs()));
        }
    }
    eprintln!("reference h vs h/2: {worst:.3e} px, estimates {worst_est:.3e}");
    assert!(worst < 3e-9, "{worst} px");
    assert!(worst_est < 1e-8, "{worst_est}");
}
