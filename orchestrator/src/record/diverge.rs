//! Divergence: a state or command that is not finite, or has run away, stops the run at its step.
//!
//! A value diverges when it is NaN or infinite, or when `|value| > RUNAWAY` (1e12: a position of
//! 10^12 px, a velocity of 10^12 px/s or a torque of 10^12 kg px/s^2 is no physical run). Every
//! state field and every command field the controller computes is checked, in log order; the
//! first diverging one is reported.

use ipc_types::LogEntry;
use serde::{Deserialize, Serialize};

/// Largest magnitude a logged quantity may take before the run counts as diverged.
pub const RUNAWAY: f64 = 1e12;

/// Where a run diverged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Divergence {
    /// The robot whose state or command diverged.
    pub robot: u32,
    /// The step [steps].
    pub step: u64,
    /// The time of the step, step * dt [s].
    pub t: f64,
    /// The quantity (log field name, e.g. `v`, `tau_l`).
    pub field: String,
    /// Its value (JSON `null` when not finite; the message shows it).
    pub value: Option<f64>,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self
            .value
            .map_or("not finite".to_string(), |v| format!("{v:e}"));
        write!(
            f,
            "robot {} diverged at step {} (t = {} s): {} = {v}",
            self.robot, self.step, self.t, self.field
        )
    }
}

fn fields(e: &LogEntry) -> [(&'static str, f64); 15] {
    let (s, c) = (&e.state, &e.cmd);
    [
        ("x", s.x),
        ("y", s.y),
        ("theta", s.theta),
        ("v", s.v),
        ("w", s.w),
        ("a_v", s.a_v),
        ("a_w", s.a_w),
        ("v_d", c.v_d),
        ("w_d", c.w_d),
        ("r_v", c.r_v),
        ("r_w", c.r_w),
        ("tau_l", c.tau_l),
        ("tau_a", c.tau_a),
        ("m_hat", c.m_hat),
        ("i_hat", c.i_hat),
    ]
}

/// Whether every field of `e` is a number of magnitude at most [`RUNAWAY`] (NaN compares false),
/// without a branch per field, so the loop over a step's entries vectorises.
#[inline]
fn sane(e: &LogEntry) -> bool {
    fields(e)
        .iter()
        .fold(true, |ok, (_, v)| ok & (v.abs() <= RUNAWAY))
}

/// The first diverging quantity of step `step`, if any. Allocates only when it finds one.
#[inline]
pub fn check(step: u64, dt: f64, entries: &[LogEntry]) -> Option<Divergence> {
    // The common case, every value sane, in one pass without early exits; the search below only
    // runs for a step that diverged.
    if entries.iter().fold(true, |ok, e| ok & sane(e)) {
        return None;
    }
    for (i, e) in entries.iter().enumerate() {
        for (field, v) in fields(e) {
            if v.is_nan() || v.abs() > RUNAWAY {
                let text = crate::record::clock::Clock::new(dt).seconds(step);
                return Some(Divergence {
                    robot: i as u32,
                    step,
                    t: text,
                    field: field.into(),
                    value: v.is_finite().then_some(v),
                });
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_finite_bounded_step_does_not_diverge() {
        let mut e = vec![LogEntry::default(); 3];
        e[2].state.x = -RUNAWAY;
        e[1].cmd.tau_a = 1e11;
        assert_eq!(check(5, 0.1, &e), None);
    }

    #[test]
    fn the_first_non_finite_or_runaway_value_is_named_with_robot_step_and_time() {
        let mut e = vec![LogEntry::default(); 3];
        e[2].state.v = f64::INFINITY;
        e[2].cmd.tau_l = f64::NAN;
        let d = check(41, 0.1, &e).unwrap();
        assert_eq!(
            (d.robot, d.step, d.field.as_str(), d.value),
            (2, 41, "v", None)
        );
        assert_eq!(
            d.to_string(),
            "robot 2 diverged at step 41 (t = 4.1 s): v = not finite"
        );
        e[2].state.v = 0.0;
        e[1].cmd.m_hat = -2e12;
        let d = check(41, 0.1, &e).unwrap();
        assert_eq!(
            (d.robot, d.field.as_str(), d.value),
            (1, "m_hat", Some(-2e12))
        );
        e[1].cmd.m_hat = 0.0;
        assert_eq!(check(41, 0.1, &e).unwrap().field, "tau_l");
    }

    #[test]
    fn every_field_of_every_robot_is_checked() {
        let n = 5;
        for robot in 0..n {
            for field in 0..15 {
                for bad in [f64::NAN, f64::NEG_INFINITY, 1.5 * RUNAWAY] {
                    let mut e = vec![LogEntry::default(); n];
                    let (name, _) = fields(&e[robot])[field];
                    set(&mut e[robot], field, bad);
                    let d = check(7, 0.5, &e).expect("a diverged value");
                    assert_eq!((d.robot as usize, d.field.as_str()), (robot, name));
                }
            }
        }
    }

    /// Field `i` of `e`, in the order of `fields`.
    fn set(e: &mut LogEntry, i: usize, v: f64) {
        let (s, c) = (&mut e.state, &mut e.cmd);
        let f = [
            &mut s.x,
            &mut s.y,
            &mut s.theta,
            &mut s.v,
            &mut s.w,
            &mut s.a_v,
            &mut s.a_w,
            &mut c.v_d,
            &mut c.w_d,
            &mut c.r_v,
            &mut c.r_w,
            &mut c.tau_l,
            &mut c.tau_a,
            &mut c.m_hat,
            &mut c.i_hat,
        ];
        *f.into_iter().nth(i).unwrap() = v;
    }
}
