//! Wall-clock pacing (`formation run --realtime FACTOR`): when each step is due, and how late the
//! run was against that schedule. Pure arithmetic on durations the caller measured; nothing here
//! reads a clock or sleeps.
//!
//! With step `dt` [s] and real-time factor `F` (2 = twice as fast as real time), step k is due
//! `k dt / F` after the loop started. The schedule is absolute, so an early or late step does not
//! shift the ones after it. Step k *misses its deadline* when the loop is ready to release it
//! (the previous step integrated) only after it was due; its lateness is
//! `max(0, ready_k - k dt / F)`. Step 0 is never late.

use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The schedule of a paced run and the lateness of every step so far.
#[derive(Debug, Clone)]
pub struct Pacer {
    factor: f64,
    period_s: f64,
    /// Lateness of each observed step [ns], in step order; capacity reserved up front.
    late_ns: Vec<u64>,
}

/// How a paced run kept to its schedule (in `summary.json` as `realtime`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pacing {
    /// The requested real-time factor (simulated seconds per wall-clock second).
    pub factor: f64,
    /// Steps paced.
    pub steps: u64,
    /// Steps that were ready only after they were due.
    pub missed: u64,
    /// Median lateness over all steps [ms] (0 when fewer than half missed).
    pub lateness_p50_ms: f64,
    /// 99th percentile of the lateness over all steps [ms].
    pub lateness_p99_ms: f64,
    /// The largest lateness [ms].
    pub lateness_max_ms: f64,
    /// Wall-clock time of the paced loop [s].
    pub wall_s: f64,
    /// The factor achieved: simulated time of the paced steps over `wall_s`.
    pub achieved_factor: f64,
}

impl Pacer {
    /// A schedule for steps of `dt` [s] at `factor` times real time, with room to record
    /// `steps` steps without allocating. `factor` must be finite and positive.
    pub fn new(dt: f64, factor: f64, steps: u64) -> Self {
        assert!(
            factor.is_finite() && factor > 0.0,
            "the real-time factor is finite and positive"
        );
        Self {
            factor,
            period_s: dt / factor,
            late_ns: Vec::with_capacity(usize::try_from(steps).unwrap_or(0).saturating_add(1)),
        }
    }

    /// When step `k` is due, counted from the start of the loop: `k dt / F`.
    pub fn due(&self, k: u64) -> Duration {
        Duration::from_secs_f64(k as f64 * self.period_s)
    }

    /// Records that step `k` was ready `ready` after the start of the loop, and returns how long
    /// to wait before releasing it (zero when it is late).
    pub fn ready(&mut self, k: u64, ready: Duration) -> Duration {
        let due = self.due(k);
        let late = ready.saturating_sub(due);
        self.late_ns
            .push(u64::try_from(late.as_nanos()).unwrap_or(u64::MAX));
        due.saturating_sub(ready)
    }

    /// The report after the loop, which took `wall`; the steps observed, 0 to k, simulated
    /// `k dt`.
    pub fn report(&self, wall: Duration) -> Pacing {
        let steps = self.late_ns.len() as u64;
        let mut sorted = self.late_ns.clone();
        sorted.sort_unstable();
        let q = |f: f64| {
            sorted
                .get(((sorted.len().saturating_sub(1)) as f64 * f).round() as usize)
                .map_or(0.0, |&ns| ns as f64 / 1e6)
        };
        let simulated = steps.saturating_sub(1) as f64 * self.period_s * self.factor;
        let wall_s = wall.as_secs_f64();
        Pacing {
            factor: self.factor,
            steps,
            missed: sorted.iter().filter(|&&ns| ns > 0).count() as u64,
            lateness_p50_ms: q(0.5),
            lateness_p99_ms: q(0.99),
            lateness_max_ms: q(1.0),
            wall_s,
            achieved_factor: if wall_s > 0.0 {
                simulated / wall_s
            } else {
                0.0
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn steps_are_due_at_k_dt_over_the_factor() {
        let p = Pacer::new(0.01, 2.0, 10);
        assert_eq!(p.due(0), Duration::ZERO);
        assert_eq!(p.due(4), ms(20));
        let slow = Pacer::new(0.01, 0.5, 10);
        assert_eq!(slow.due(4), ms(80));
    }

    #[test]
    fn an_early_step_waits_until_due_and_a_late_one_does_not_wait() {
        let mut p = Pacer::new(0.01, 1.0, 10);
        assert_eq!(p.ready(0, Duration::ZERO), Duration::ZERO);
        assert_eq!(p.ready(1, ms(3)), ms(7));
        assert_eq!(p.ready(2, ms(25)), Duration::ZERO);
        // The schedule is absolute: step 3 is due at 30 ms, not 10 ms after step 2.
        assert_eq!(p.ready(3, ms(26)), ms(4));
    }

    #[test]
    fn the_report_counts_late_steps_and_their_lateness_quantiles() {
        let mut p = Pacer::new(0.01, 1.0, 100);
        for k in 0..100u64 {
            // Every tenth step is 1..10 ms late, the rest early.
            let ready = if k % 10 == 9 {
                p.due(k) + ms(k / 10 + 1)
            } else {
                p.due(k).saturating_sub(ms(1))
            };
            p.ready(k, ready);
        }
        let r = p.report(Duration::from_secs_f64(0.99));
        assert_eq!(r.steps, 100);
        assert_eq!(r.missed, 10);
        assert_eq!(r.lateness_p50_ms, 0.0);
        // 100 values: the 99th percentile is the 99th smallest, 9 ms.
        assert!((r.lateness_p99_ms - 9.0).abs() < 1e-6, "{r:?}");
        assert!((r.lateness_max_ms - 10.0).abs() < 1e-6, "{r:?}");
        // 99 steps of 10 ms simulated in 0.99 s: real time exactly.
        assert!((r.achieved_factor - 1.0).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn recording_a_whole_run_does_not_allocate_past_the_reserve() {
        let mut p = Pacer::new(0.001, 1.0, 1000);
        let cap = p.late_ns.capacity();
        for k in 0..=1000 {
            p.ready(k, p.due(k));
        }
        assert_eq!(p.late_ns.capacity(), cap);
        assert_eq!(p.report(Duration::from_secs(1)).missed, 0);
    }
}
