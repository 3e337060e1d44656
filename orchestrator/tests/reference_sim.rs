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

use ipc_types::Level;
use orchestrator::log::LogReader;
use orchestrator::metrics::Summary;
use orchestrator::run::{RunOptions, run_in_process};
use orchestrator::scenario::{Loaded, Overrides, resolve};
use std::f64::consts::{FRAC_PI_2, PI};
use std::path::PathBuf;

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
/// Log every 0.1 s: the trajectory is compared at these steps.
const LOG_EVERY: u64 = 200;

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
    Circle { x0: f64, y0: f64, th0: f64, v: f64, w: f64 },
}

impl RefPath {
    /// `(x_R, y_R, theta_R, v_R, w_R)` at time t.
    fn at(self, t: f64) -> (f64, f64, f64, f64, f64) {
        match self {
            RefPath::Line { x0, y0, th0, v } => (x0 + v * t * th0.cos(), y0 + v * t * th0.sin(), th0, v, 0.0),
            RefPath::Circle { x0, y0, th0, v, w } => {
                let th = th0 + w * t;
                let r = v / w;
                (x0 + r * (th.sin() - th0.sin()), y0 - r * (th.cos() - th0.cos()), th, v, w)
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
    (vr * the.cos() + LK.0 * xe, wr + LK.1 * vr * ye + LK.2 * vr * the.sin())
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
fn law_u(d: &RobotDef, p: &Seen, x: f64, y: f64, th: f64, beta: &mut f64, refresh: bool) -> (f64, f64) {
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
    (vr * psi.cos() + U_C1 * g * pp, p.w + U_C2 * vr * g * q - U_C3 * psi.sin())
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

struct RefSim {
    sc: Scenario,
    level: Level,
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
    fn new(sc: Scenario, level: Level) -> Self {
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
                    law_u(&d, &parent, x, y, th, &mut self.beta[i], stage == Stage::First)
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
                    self.seen[i] = Seen { x, y, th, v: v_d, w: w_d };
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
        let mut s = std::mem::take(&mut self.state);
        let Work { tmp, k: [k1, k2, k3, k4] } = ws;
        let at = |tmp: &mut Vec<f64>, s: &[f64], a: f64, k: &[f64]| {
            for ((x, s), k) in tmp.iter_mut().zip(s).zip(k) {
                *x = s + a * k;
            }
        };
        tmp.copy_from_slice(&s);
        self.deriv(t, tmp, k1, Stage::First);
        at(tmp, &s, H / 2.0, k1);
        self.deriv(t + H / 2.0, tmp, k2, Stage::Later);
        at(tmp, &s, H / 2.0, k2);
        self.deriv(t + H / 2.0, tmp, k3, Stage::Later);
        at(tmp, &s, H, k3);
        self.deriv(t + H, tmp, k4, Stage::Later);
        for (e, x) in s.iter_mut().enumerate() {
            *x += H / 6.0 * (k1[e] + 2.0 * k2[e] + 2.0 * k3[e] + k4[e]);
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

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    Init,
    First,
    Later,
}

struct Work {
    tmp: Vec<f64>,
    k: [Vec<f64>; 4],
}

/// What the reference run leaves: poses (and estimates) every `LOG_EVERY` steps, settling times.
struct RefRun {
    /// `(step, poses, estimates)` at every logged step.
    samples: Vec<(u64, Vec<[f64; 3]>, Vec<(f64, f64)>)>,
    final_poses: Vec<[f64; 3]>,
    /// Per robot (`None` for the leader, and for a follower outside the band at the end).
    settling: Vec<Option<f64>>,
}

fn run_reference(sc: Scenario, level: Level) -> RefRun {
    let steps = (sc.duration / H).round() as u64;
    let n = sc.robots.len();
    let mut sim = RefSim::new(sc, level);
    let m = sim.state.len();
    let mut ws = Work {
        tmp: vec![0.0; m],
        k: [vec![0.0; m], vec![0.0; m], vec![0.0; m], vec![0.0; m]],
    };
    let mut samples = Vec::new();
    // Last step at which each follower was outside the band.
    let mut last_out: Vec<Option<u64>> = vec![None; n];
    for k in 0..=steps {
        if k > 0 {
            sim.step((k - 1) as f64 * H, &mut ws);
        }
        for (i, lo) in last_out.iter_mut().enumerate().skip(1) {
            if !sim.in_band(i) {
                *lo = Some(k);
            }
        }
        if k % LOG_EVERY == 0 || k == steps {
            let poses = (0..n).map(|i| sim.pose(i)).collect();
            let est = match level {
                Level::Dynamic => (0..n).map(|i| sim.estimates(i)).collect(),
                Level::Kinematic => Vec::new(),
            };
            samples.push((k, poses, est));
        }
    }
    let settling = (0..n)
        .map(|i| match last_out[i] {
            _ if i == 0 => None,
            None => Some(0.0),
            Some(k) if k == steps => None,
            Some(k) => Some((k + 1) as f64 * H),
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

/// A run folder under the system's temporary directory, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let p = std::env::temp_dir().join(format!("formation-refsim-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        Self(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

struct ProjectRun {
    summary: Summary,
    /// `(step, entries)` of every logged step.
    records: Vec<orchestrator::log::StepRecord>,
}

fn run_project(name: &str, level: Level) -> (Loaded, ProjectRun) {
    let loaded = resolve(
        name,
        &Overrides {
            level: Some(level),
            ..Overrides::default()
        },
    )
    .expect("a shipped scenario");
    let dir = TempDir::new(&format!("{name}-{level:?}"));
    let report = run_in_process(
        &loaded,
        &RunOptions {
            out: dir.0.clone(),
            log_every: LOG_EVERY,
            quiet: true,
            plots: false,
        },
        &|| false,
    )
    .expect("the run completes");
    let records = LogReader::open(&dir.0.join("log.bin"))
        .expect("the log opens")
        .records()
        .expect("the log reads");
    (
        loaded,
        ProjectRun {
            summary: report.summary,
            records,
        },
    )
}

/// The differences between the two runs.
#[derive(Debug)]
struct Diff {
    /// Largest position difference at the final step [px].
    final_pos: f64,
    /// Largest heading difference at the final step [rad].
    final_theta: f64,
    /// Largest position difference over every logged step [px].
    traj_pos: f64,
    /// Largest settling-time difference [s].
    settling: f64,
    /// Largest relative difference of m^ and I^ at the last commanded logged step.
    estimates: f64,
}

fn compare(sc: &Scenario, level: Level) -> Diff {
    let (loaded, proj) = run_project(sc.name, level);
    check_spec_matches(&loaded, sc);
    let reference = run_reference(sc.clone(), level);
    let n = sc.robots.len();
    let mut d = Diff {
        final_pos: 0.0,
        final_theta: 0.0,
        traj_pos: 0.0,
        settling: 0.0,
        estimates: 0.0,
    };
    for (i, (pp, rp)) in proj.summary.robots.iter().zip(&reference.final_poses).enumerate() {
        let pos = (pp.final_pose.x - rp[0]).hypot(pp.final_pose.y - rp[1]);
        let th = wrap(pp.final_pose.theta - rp[2]).abs();
        eprintln!(
            "{} {level:?} robot {i}: final pose project ({:.4}, {:.4}, {:.6}) reference ({:.4}, {:.4}, {:.6}): {pos:.3e} px, {th:.3e} rad",
            sc.name,
            pp.final_pose.x,
            pp.final_pose.y,
            pp.final_pose.theta,
            rp[0],
            rp[1],
            wrap(rp[2])
        );
        d.final_pos = d.final_pos.max(pos);
        d.final_theta = d.final_theta.max(th);
    }
    assert_eq!(proj.records.len(), reference.samples.len(), "same logged steps");
    let last_cmd_step = proj.summary.steps - LOG_EVERY;
    for (rec, (k, poses, est)) in proj.records.iter().zip(&reference.samples) {
        assert_eq!(rec.step, *k);
        for (e, p) in rec.entries.iter().zip(poses) {
            d.traj_pos = d.traj_pos.max((e.state.x - p[0]).hypot(e.state.y - p[1]));
        }
        if level == Level::Dynamic && *k == last_cmd_step {
            for (i, (e, (m, j))) in rec.entries.iter().zip(est).enumerate() {
                // The logged estimate is the one after the controller's Euler update of this
                // step, one step (0.5 ms) ahead of the state: well below the tolerance.
                let rel = ((e.cmd.m_hat - m) / m).abs().max(((e.cmd.i_hat - j) / j).abs());
                eprintln!(
                    "{} robot {i} at {:.1} s: m^ project {:.6} reference {m:.6}, I^ project {:.3} reference {j:.3}",
                    sc.name,
                    *k as f64 * H,
                    e.cmd.m_hat,
                    e.cmd.i_hat
                );
                d.estimates = d.estimates.max(rel);
            }
        }
    }
    for f in &proj.summary.followers {
        let r = reference.settling[f.id as usize];
        eprintln!("{} {level:?} F{}: settling project {:?} reference {r:?}", sc.name, f.id, f.settling_time_s);
        let (p, r) = (
            f.settling_time_s.expect("the project's follower settles"),
            r.expect("the reference follower settles"),
        );
        d.settling = d.settling.max((p - r).abs());
    }
    let _ = n;
    eprintln!("{} {level:?}: {d:?}", sc.name);
    d
}

/// The shipped scenario file says what the table of section 13a says.
fn check_spec_matches(loaded: &Loaded, sc: &Scenario) {
    let spec = &loaded.spec;
    assert_eq!(spec.dt, H);
    assert_eq!(spec.steps, (sc.duration / H).round() as u64);
    assert_eq!(spec.settle_l_frac, BAND);
    assert_eq!(spec.settle_phi, BAND);
    assert_eq!(spec.robots(), sc.robots.len());
    for (i, (pose, r)) in spec.plant.initial.iter().zip(&sc.robots).enumerate() {
        assert!(
            (pose.x - r.pose[0]).abs() < 1e-9
                && (pose.y - r.pose[1]).abs() < 1e-9
                && wrap(pose.theta - r.pose[2]).abs() < 1e-12,
            "{} robot {i}: pose {pose:?} vs table {:?}",
            sc.name,
            r.pose
        );
    }
    for (i, (slot, r)) in spec.slots().iter().zip(&sc.robots).enumerate() {
        if let Some((l_d, phi_d)) = slot {
            assert!(
                (l_d - r.l_d).abs() < 1e-9 && wrap(phi_d - r.phi_d).abs() < 1e-12,
                "{} robot {i}: slot ({l_d}, {phi_d}) vs table ({}, {})",
                sc.name,
                r.l_d,
                r.phi_d
            );
        }
    }
    assert_eq!(spec.parents(), sc.robots.iter().map(|r| r.parent.map(|p| p as u32)).collect::<Vec<_>>());
    for (i, a) in spec.agents.iter().enumerate() {
        let f = if i % 2 == 0 { 1.5 } else { 0.5 };
        assert_eq!((a.m_hat0, a.i_hat0), (f * MASS, f * INERTIA), "robot {i}: initial estimates");
        assert_eq!((a.saturation.v_max, a.saturation.w_max), (None, None), "robot {i}: saturation");
    }
}

// ------------------------------------------------------------------------------------------------
// Tests
// ------------------------------------------------------------------------------------------------

#[test]
fn explore() {
    for sc in [paper_line(), paper_triangle(), circle_line()] {
        for level in [Level::Kinematic, Level::Dynamic] {
            compare(&sc, level);
        }
    }
}
