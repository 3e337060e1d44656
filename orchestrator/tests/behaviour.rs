//! Behaviour of the shipped scenarios, run in process through the public API: who settles, when,
//! and how the paper's and the corrected laws fail or succeed (control-laws.md sections 5-8, 10
//! and 13).
//!
//! Every run is the scenario as shipped (dynamic level, dt = 0.5 ms, ±50 % wrong m^0 and I^0)
//! unless a test overrides the follower scheme. The settling band is the scenarios' default:
//! |l - l_d| < 1 % of l_d and |phi - phi_d| < 0.01 rad. Figures quoted in comments were measured
//! on these runs; the tolerances are stated next to each assertion.

use agents::Scheme;
use ipc_types::agents_to_plant::Mode;
use ipc_types::{Level, LogEntry};
use orchestrator::record::log::LogReader;
use orchestrator::record::metrics::{FollowerSummary, Summary};
use orchestrator::run::{RunOptions, run_in_process};
use orchestrator::scenario::{Loaded, Overrides, resolve};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, SQRT_2};

/// A fresh folder for one test, removed when the guard drops (also when the test fails).
fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("formation-behaviour-{tag}-"))
        .tempdir()
        .expect("a temporary folder")
}

/// What a finished run leaves for the assertions.
struct Run {
    loaded: Loaded,
    summary: Summary,
    /// Every robot's log entry at the last step that has a command (the final step's command is
    /// the idle one, all zeros).
    last_cmd: Vec<LogEntry>,
}

impl Run {
    fn follower(&self, id: u32) -> &FollowerSummary {
        self.summary
            .followers
            .iter()
            .find(|f| f.id == id)
            .expect("a follower with this id")
    }

    fn settling(&self, id: u32) -> Option<f64> {
        self.follower(id).settling_time_s
    }
}

/// Runs a shipped scenario in process with the scheme overridden (or as shipped).
fn run(name: &str, scheme: Option<Scheme>) -> Run {
    let loaded = resolve(
        name,
        &Overrides {
            scheme,
            ..Overrides::default()
        },
    )
    .expect("a shipped scenario");
    run_loaded(name, loaded)
}

/// Runs a resolved scenario in process, in a fresh folder named after `tag`.
fn run_loaded(tag: &str, loaded: Loaded) -> Run {
    let dir = temp_dir(tag);
    // Logging every (steps - 1)-th step keeps steps 0, steps - 1 (the last command) and steps.
    let steps = loaded.spec.steps;
    let report = run_in_process(
        &loaded,
        &RunOptions {
            out: dir.path().to_path_buf(),
            log_every: (steps - 1).max(1),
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
    let last_cmd = records
        .into_iter()
        .find(|r| r.step == steps - 1)
        .expect("the last commanded step is logged")
        .entries;
    eprintln!(
        "{tag}: {}",
        orchestrator::record::table::summary_table(&report.summary)
    );
    Run {
        loaded,
        summary: report.summary,
        last_cmd,
    }
}

/// Every follower ends in its slot: |l - l_d| and |phi - phi_d| below `tol` (px, rad).
fn assert_final_errors_below(r: &Run, tol: f64) {
    for f in &r.summary.followers {
        assert!(
            f.final_err_l.abs() < tol && f.final_err_phi.abs() < tol,
            "{}: F{} ends with e_l {} px, e_phi {} rad (tolerance {tol})",
            r.summary.scenario,
            f.id,
            f.final_err_l,
            f.final_err_phi
        );
    }
}

#[test]
fn unified_followers_on_paper_line_settle_at_about_22_s() {
    let r = run("paper-line", None);
    // The reference says about 22 s; measured F1 22.2785 s, F2 22.1100 s.
    for id in [1, 2] {
        let t = r.settling(id).expect("settles");
        assert!((21.5..23.0).contains(&t), "F{id} settles at {t} s");
    }
    // Measured final errors <= 1e-10 px and 1.3e-15 rad; a tolerance of 1e-6 says "exact".
    assert_final_errors_below(&r, 1e-6);
    assert!(r.summary.leader.final_tracking_err < 1e-6);
}

#[test]
fn a_chain_of_ten_settles_robot_by_robot_along_the_chain() {
    let r = run("chain-10", None);
    let times: Vec<f64> = (1..=9)
        .map(|id| {
            r.settling(id)
                .unwrap_or_else(|| panic!("F{id} never settles"))
        })
        .collect();
    // Measured [s]: 6.74, 8.76, 14.21, 14.92, 23.11, 25.49, 32.93, 35.06, 42.45. A follower
    // holds a slot of a parent that is itself still moving to its own, so it cannot settle much
    // before it: the times grow along the chain, strictly here, but in near pairs (the smallest
    // step is 0.71 s, F3 to F4). Allow 0.25 s of non-monotonicity, so that a small change of
    // the transient does not fail the test while a reordering of the chain does.
    for (i, w) in times.windows(2).enumerate() {
        assert!(
            w[1] >= w[0] - 0.25,
            "F{} settles at {} s, before F{} at {} s",
            i + 2,
            w[1],
            i + 1,
            w[0]
        );
    }
    // The cascade is real: the tail settles long after the head (measured 6.3 times later), and
    // the whole chain well within the 150 s run.
    assert!(times[8] > 4.0 * times[0], "{times:?}");
    assert!(times[8] < 60.0, "{times:?}");
    // Measured final errors <= 1.2e-10 px and 1.9e-12 rad.
    assert_final_errors_below(&r, 1e-6);
    // The 40 px start errors are passed down the chain but not blown up: no follower's separation
    // error reaches the 60 px spacing (measured peak 52.05 px, F9; 40 to 46 px for F2-F7).
    for f in &r.summary.followers {
        assert!(
            f.peak_err_l < 60.0,
            "F{} peak |e_l| {} px",
            f.id,
            f.peak_err_l
        );
    }
}

#[test]
fn the_paper_scheme_never_corrects_the_200_px_lateral_offset_on_paper_line() {
    // Section 6, problem 4: eq 14 has no y_e term in w_F, and with theta_e(0) = 0 on a straight
    // leader the follower never turns. F1 starts at x = 100 px, 300 px left of the leader, for a
    // slot 100 px to its left; it keeps x = 100 px for ever and ends 200 px out of its slot.
    let r = run("paper-line", Some(Scheme::Paper));
    let f1 = r.summary.robots[1].final_pose;
    let f2 = r.summary.robots[2].final_pose;
    // Measured: x exactly 100 and 700 px, theta exactly pi/2 (w_F is identically 0).
    assert!((f1.x - 100.0).abs() < 1e-6, "F1 final x {}", f1.x);
    assert!((f2.x - 700.0).abs() < 1e-6, "F2 final x {}", f2.x);
    assert!((f1.theta - FRAC_PI_2).abs() < 1e-9 && (f2.theta - FRAC_PI_2).abs() < 1e-9);
    for id in [1, 2] {
        let f = r.follower(id);
        // Measured 200.000 px: l = 300 px for l_d = 100 px.
        assert!(
            (f.final_err_l - 200.0).abs() < 1.0,
            "F{id} final e_l {}",
            f.final_err_l
        );
        assert_eq!(f.settling_time_s, None, "F{id}");
    }
}

#[test]
fn the_paper_scheme_drifts_off_its_slots_on_circle_line() {
    // Eq 12 as printed (section 5) carries a constant -k1 k2 / w_L in v_F (a y_e is missing):
    // with the leader turning at 0.025 rad/s that is a 1 px/s bias, and the followers drift.
    // Measured: final e_l 29.69 px (F1) and 63.06 px (F2), each the largest of its run (still
    // growing at the end), never settled; both end in the turning case.
    let r = run("circle-line", Some(Scheme::Paper));
    for id in [1, 2] {
        let f = r.follower(id);
        assert_eq!(f.settling_time_s, None, "F{id}");
        assert!(f.final_err_l > 10.0, "F{id} final e_l {}", f.final_err_l);
        assert_eq!(
            r.last_cmd[id as usize].cmd.mode,
            Mode::Turning.code(),
            "F{id}"
        );
    }
}

#[test]
fn the_corrected_scheme_settles_on_paper_line() {
    // C2 has the lateral steering term that eq 14 lacks. Measured: F1 16.77 s, F2 16.46 s
    // (faster than the unified law's 22 s), final errors <= 5e-11 px, and the followers stay in
    // the straight case (the leader never turns).
    let r = run("paper-line", Some(Scheme::Corrected));
    for id in [1, 2] {
        let t = r.settling(id).expect("settles");
        assert!(t < 25.0, "F{id} settles at {t} s");
        assert_eq!(
            r.last_cmd[id as usize].cmd.mode,
            Mode::Straight.code(),
            "F{id}"
        );
    }
    assert_final_errors_below(&r, 1e-6);
}

#[test]
fn the_corrected_scheme_settles_on_circle_line_where_cos_phi_d_is_zero() {
    // Section 5: corrected eq 12 drives L_x to 0, which is the slot exactly when phi_d = +-pi/2
    // (circle-line). The followers start in the straight case (their parent at rest), enter the
    // turning case after the 2 s dwell and settle. Measured: F1 4.15 s, F2 4.01 s; final errors
    // 1.6e-5 px and 3.4e-7 rad (y_e decays at only k1 = 0.05 /s, so not to round-off).
    let r = run("circle-line", Some(Scheme::Corrected));
    for id in [1, 2] {
        let t = r.settling(id).expect("settles");
        assert!(t < 10.0, "F{id} settles at {t} s");
        assert_eq!(
            r.last_cmd[id as usize].cmd.mode,
            Mode::Turning.code(),
            "F{id}"
        );
    }
    assert_final_errors_below(&r, 1e-3);
}

#[test]
fn the_corrected_scheme_on_circle_triangle_ends_abeam_of_the_leader_as_section_5_predicts() {
    // Section 5's structural limitation: at the case-1 equilibrium L_x = 0, L_y = L_yd, so a
    // follower meant to sit 100 sqrt 2 px behind at phi_d = +-3 pi/4 ends abeam the leader at
    // l = |L_yd| = 100 px, phi = +-pi/2. Measured: e_l = -41.4207 / -41.4209 px,
    // e_phi = -0.78541 / +0.78539 rad, never settled.
    let r = run("circle-triangle", Some(Scheme::Corrected));
    for (id, sign) in [(1, -1.0), (2, 1.0)] {
        let f = r.follower(id);
        assert!(
            (f.final_err_l - (100.0 - 100.0 * SQRT_2)).abs() < 0.01,
            "F{id} e_l {}",
            f.final_err_l
        );
        assert!(
            (f.final_err_phi - sign * FRAC_PI_4).abs() < 1e-3,
            "F{id} e_phi {}",
            f.final_err_phi
        );
        assert_eq!(f.settling_time_s, None, "F{id}");
    }
}

#[test]
fn mrac_with_fifty_percent_wrong_mass_and_inertia_still_tracks() {
    // Every shipped scenario but chain-100, as shipped: dynamic level, m^0 = 1.5 m, I^0 = 1.5 I
    // for even robots and 0.5 m, 0.5 I for odd ones. The tolerance bounds the leader's final
    // distance to its reference [px] and every follower's final |e_l| [px] and |e_phi| [rad].
    // Measured on the lines, circles, polyline and chain: <= 1.3e-9 px and 1.9e-12 rad, so 1e-6
    // means "exact". On the figure-eight (w_R never constant, and law U without beta' is exact
    // only for a parent at constant (v, w), section 8) the leader ends 0.013 px off and the
    // followers 0.029 px and 2.4e-4 rad off their slots: tolerance 0.1.
    for (name, tol) in [
        ("paper-line", 1e-6),
        ("paper-triangle", 1e-6),
        ("triangle-h0", 1e-6),
        ("circle-line", 1e-6),
        ("circle-triangle", 1e-6),
        ("chain-10", 1e-6),
        ("polyline", 1e-6),
        ("figure-eight", 0.1),
    ] {
        let r = run(name, None);
        let spec = &r.loaded.spec;
        assert_eq!(spec.plant.level, Level::Dynamic, "{name}");
        assert!(
            r.summary.leader.final_tracking_err < tol,
            "{name}: leader ends {} px from its reference",
            r.summary.leader.final_tracking_err
        );
        // Measured 0.29 px on the lines (the leader starts at rest on its reference and lags while
        // it accelerates), 14.2 px on the circles (it starts 10 sqrt 2 px off), 0.88 px on the
        // figure-eight.
        assert!(
            r.summary.leader.max_tracking_err < 20.0,
            "{name}: leader strays {} px",
            r.summary.leader.max_tracking_err
        );
        assert_final_errors_below(&r, tol);
        for (i, (a, e)) in spec.agents.iter().zip(&r.last_cmd).enumerate() {
            let body = spec.plant.bodies[i];
            let f = if i % 2 == 0 { 1.5 } else { 0.5 };
            assert_eq!(
                (a.m_hat0, a.i_hat0),
                (f * body.mass, f * body.inertia),
                "{name} robot {i}"
            );
            let (m, j) = (e.cmd.m_hat, e.cmd.i_hat);
            // Projection band of section 10: [0.1, 10] times the initial estimate.
            assert!(
                m.is_finite() && (0.1 * a.m_hat0..=10.0 * a.m_hat0).contains(&m),
                "{name} robot {i}: m^ = {m} (m^0 = {})",
                a.m_hat0
            );
            assert!(
                j.is_finite() && (0.1 * a.i_hat0..=10.0 * a.i_hat0).contains(&j),
                "{name} robot {i}: I^ = {j} (I^0 = {})",
                a.i_hat0
            );
            // The adaptation works: every follower's estimates end at least 10 % closer to the
            // true mass and inertia than they started (measured, error left of the initial one:
            // m^ 0-84 %, I^ 4-82 %). Not held to it: a leader (on a line or circle it is not
            // excited enough to learn both), and I^ on paper-triangle, whose followers drive
            // straight beside the leader and never turn (their I^ stays at I^0).
            let turns = name != "paper-triangle";
            if matches!(a.role, agents::Role::Follower { .. }) {
                let inertia = turns.then_some(("I^", j, a.i_hat0, body.inertia));
                for (what, est, est0, truth) in
                    std::iter::once(("m^", m, a.m_hat0, body.mass)).chain(inertia)
                {
                    assert!(
                        (est - truth).abs() < 0.9 * (est0 - truth).abs(),
                        "{name} robot {i}: {what} = {est} from {est0}, true {truth}"
                    );
                }
            }
        }
    }
}

#[test]
fn triangle_h0_followers_turn_to_the_leader_heading_without_leaving_their_slots() {
    // The followers start in their slots facing +x instead of +y: law U turns them through
    // 90 degrees while they stay inside the band (measured peak |e_l| 1.09 and 2.49 px against a
    // band of 4.24 px, peak |e_phi| 0.0062 rad), so they count as settled from t = 0.
    let r = run("triangle-h0", None);
    for id in [1, 2] {
        assert_eq!(r.settling(id), Some(0.0), "F{id}");
        let theta = r.summary.robots[id as usize].final_pose.theta;
        // Measured within 1e-11 rad of pi/2.
        assert!(
            (theta - FRAC_PI_2).abs() < 1e-6,
            "F{id} ends heading {theta}"
        );
    }
    assert_final_errors_below(&r, 1e-6);
}

#[test]
fn circle_triangle_settles_with_the_unified_law() {
    // Law U reaches a slot behind a turning leader, which corrected eq 12 cannot (see
    // the_corrected_scheme_on_circle_triangle_ends_abeam...). Measured: F1 2.99 s, F2 4.03 s.
    let r = run("circle-triangle", None);
    for id in [1, 2] {
        let t = r.settling(id).expect("settles");
        assert!(t < 10.0, "F{id} settles at {t} s");
    }
    assert_final_errors_below(&r, 1e-6);
}

#[test]
fn use_dbeta_makes_the_unified_followers_settle_early_on_the_figure_eight() {
    // README: without the beta' term the figure-eight's followers count as settled only at
    // 170-230 s (their error leaves the 1 % band now and then, as w_L never stays constant);
    // with `use_dbeta = true` at 3.3-3.6 s.
    let without = run("figure-eight", None);
    let tmp = temp_dir("dbeta-file");
    let file = tmp.path().join("figure-eight-dbeta.toml");
    let base = orchestrator::scenario::builtin()
        .iter()
        .find(|(n, ..)| *n == "figure-eight")
        .expect("figure-eight is shipped")
        .2;
    assert!(!base.contains("[gains"), "figure-eight sets gains itself");
    std::fs::write(
        &file,
        format!("{base}\n[gains.unified]\nuse_dbeta = true\n"),
    )
    .unwrap();
    let loaded = resolve(file.to_str().unwrap(), &Overrides::default()).expect("a valid file");
    let with = run_loaded("figure-eight-dbeta", loaded);
    for id in [1, 2] {
        let t = with.settling(id).expect("settles with use_dbeta");
        assert!(
            (3.0..4.0).contains(&t),
            "F{id} settles at {t} s with use_dbeta"
        );
        let t0 = without.settling(id);
        assert!(
            t0.is_none_or(|t| t > 100.0),
            "F{id} settles at {t0:?} s without use_dbeta"
        );
    }
    // Measured final errors: 0.0103 px, 1.3e-4 rad (the slot moves along the figure-eight).
    assert_final_errors_below(&with, 0.05);
}

#[test]
fn a_multi_process_run_without_the_plant_and_agent_binaries_says_how_to_build_them() {
    use orchestrator::process::{ProcessOptions, run_multi_process};
    let loaded = resolve(
        "paper-line",
        &Overrides {
            duration: Some(0.01),
            ..Overrides::default()
        },
    )
    .expect("a shipped scenario");
    let empty = temp_dir("no-binaries");
    let out = temp_dir("no-binaries-run");
    let err = run_multi_process(
        &loaded,
        &RunOptions {
            out: out.path().join("run"),
            log_every: 1,
            quiet: true,
            plots: false,
            realtime: None,
            view: None,
            priority: "normal",
        },
        &ProcessOptions {
            bin_dir: Some(empty.path().to_path_buf()),
            ..ProcessOptions::default()
        },
        &|| false,
    )
    .expect_err("no binaries, no run");
    let msg = err.to_string();
    let plant = empty.path().join("plant");
    assert!(
        msg.contains(&format!("{} not found", plant.display())) && msg.contains("cargo build"),
        "{msg}"
    );
}
