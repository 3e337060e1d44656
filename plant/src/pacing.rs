//! Wall-clock pacing (`formation run --realtime FACTOR`): when each step is due, and how late the
//! run was against that schedule. Pure arithmetic on durations the caller measured; nothing here
//! reads a clock or sleeps.
//!
//! Step 0 is the warm-up: on their first exchange the processes map each other's shared memory,
//! which took up to 100 ms here. The schedule starts when step 1 is ready: with step `dt` [s] and
//! real-time factor `F` (2 = twice as fast as real time), step k >= 1 is due `(k - 1) dt / F`
//! after that. The schedule is absolute, so an early or late step does not shift the ones after
//! it. Step k *misses its deadline* when the loop is ready to release it (the previous step
//! integrated) only after it was due; its lateness is `max(0, ready_k - due_k)`.

use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The schedule of a paced run and the lateness of every step so far.
#[derive(Debug, Clone)]
pub struct Pacer {
    factor: f64,
    period_s: f64,
    /// When step 1 was ready, on the caller's clock; `None` before.
    origin: Option<Duration>,
    /// Lateness of each paced step (1, 2, ...) [ns], in step order; capacity reserved up front.
    late_ns: Vec<u64>,
}

/// How a paced run kept to its schedule (in `summary.json` as `realtime`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pacing {
    /// The requested real-time factor (simulated seconds per wall-clock second).
    pub factor: f64,
    /// Steps paced (every step but the warm-up step 0).
    pub steps: u64,
    /// Steps that were ready only after they were due.
    pub missed: u64,
    /// Median lateness over all steps [ms] (0 when fewer than half missed).
    pub lateness_p50_ms: f64,
    /// 99th percentile of the lateness over all steps [ms].
    pub lateness_p99_ms: f64,
    /// The largest lateness [ms].
    pub lateness_max_ms: f64,
    /// Wall-clock time from step 1 to the end of the loop [s].
    pub wall_s: f64,
    /// The factor achieved: simulated time of the paced steps over `wall_s`.
    pub achieved_factor: f64,
    /// The CPU priority of the run's processes (`normal`, `nice -10`, `fifo 10`; `formation run
    /// --priority`), filled in by the orchestrator.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub priority: String,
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
            origin: None,
            late_ns: Vec::with_capacity(usize::try_from(steps).unwrap_or(0)),
        }
    }

    /// When step `k >= 1` is due, counted from when step 1 was ready: `(k - 1) dt / F`.
    pub fn due(&self, k: u64) -> Duration {
        Duration::from_secs_f64(k.saturating_sub(1) as f64 * self.period_s)
    }

    /// Records that step `k` was ready at `now` (on any clock that only moves forward, the same
    /// at every call), and returns how long to wait before releasing it: zero when it is late,
    /// and for steps 0 and 1, which set the schedule.
    pub fn ready(&mut self, k: u64, now: Duration) -> Duration {
        if k == 0 {
            return Duration::ZERO;
        }
        let origin = *self.origin.get_or_insert(now);
        let ready = now.saturating_sub(origin);
        let due = self.due(k);
        let late = ready.saturating_sub(due);
        self.late_ns
            .push(u64::try_from(late.as_nanos()).unwrap_or(u64::MAX));
        due.saturating_sub(ready)
    }

    /// The report after the loop, which ended at `end` on the clock of [`Pacer::ready`].
    pub fn report(&self, end: Duration) -> Pacing {
        let steps = self.late_ns.len() as u64;
        let mut sorted = self.late_ns.clone();
        sorted.sort_unstable();
        let q = |f: f64| {
            sorted
                .get(((sorted.len().saturating_sub(1)) as f64 * f).round() as usize)
                .map_or(0.0, |&ns| ns as f64 / 1e6)
        };
        // From step 1 to the end of the last step: `steps` steps of dt.
        let simulated = steps as f64 * self.period_s * self.factor;
        let wall_s = end.saturating_sub(self.origin.unwrap_or(end)).as_secs_f64();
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
            priority: String::new(),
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
    fn steps_are_due_k_minus_1_periods_after_step_1() {
        let p = Pacer::new(0.01, 2.0, 10);
        assert_eq!(p.due(1), Duration::ZERO);
        assert_eq!(p.due(5), ms(20));
        let slow = Pacer::new(0.01, 0.5, 10);
        assert_eq!(slow.due(5), ms(80));
    }

    #[test]
    fn an_early_step_waits_until_due_and_a_late_one_does_not_wait() {
        let mut p = Pacer::new(0.01, 1.0, 10);
        // A slow warm-up (step 0 at 0, step 1 at 100 ms) is not lateness: it sets the origin.
        assert_eq!(p.ready(0, Duration::ZERO), Duration::ZERO);
        assert_eq!(p.ready(1, ms(100)), Duration::ZERO);
        assert_eq!(p.ready(2, ms(103)), ms(7));
        assert_eq!(p.ready(3, ms(125)), Duration::ZERO);
        // The schedule is absolute: step 4 is due at 130 ms, not 10 ms after step 3.
        assert_eq!(p.ready(4, ms(126)), ms(4));
        let r = p.report(ms(140));
        assert_eq!((r.steps, r.missed), (4, 1));
        assert!((r.lateness_max_ms - 5.0).abs() < 1e-6, "{r:?}");
    }

    #[test]
    fn the_report_counts_late_steps_and_their_lateness_quantiles() {
        let mut p = Pacer::new(0.01, 1.0, 100);
        let origin = ms(50);
        p.ready(0, Duration::ZERO);
        for k in 1..=100u64 {
            // Every tenth step is 1..10 ms late, the rest early.
            let ready = if k % 10 == 0 {
                origin + p.due(k) + ms(k / 10)
            } else {
                origin + p.due(k).saturating_sub(ms(1))
            };
            p.ready(k, ready);
        }
        // 100 steps of 10 ms simulated in 1 s: real time exactly.
        let r = p.report(origin + Duration::from_secs(1));
        assert_eq!(r.steps, 100);
        assert_eq!(r.missed, 10);
        assert_eq!(r.lateness_p50_ms, 0.0);
        // 100 values: the 99th percentile is the 99th smallest, 9 ms.
        assert!((r.lateness_p99_ms - 9.0).abs() < 1e-6, "{r:?}");
        assert!((r.lateness_max_ms - 10.0).abs() < 1e-6, "{r:?}");
        assert!((r.achieved_factor - 1.0).abs() < 1e-9, "{r:?}");
        assert!((r.wall_s - 1.0).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn the_achieved_factor_is_simulated_time_over_wall_time() {
        // dt = 10 ms at twice real time: a step is due every 5 ms.
        let mut p = Pacer::new(0.01, 2.0, 50);
        p.ready(0, Duration::ZERO);
        for k in 1..=50u64 {
            p.ready(k, ms(7) + p.due(k));
        }
        // 50 steps, 0.5 s simulated, in 0.4 s of wall time from step 1: 1.25 times real time.
        let r = p.report(ms(7) + ms(400));
        assert!((r.wall_s - 0.4).abs() < 1e-12, "{r:?}");
        assert!((r.achieved_factor - 1.25).abs() < 1e-9, "{r:?}");
        assert_eq!(r.factor, 2.0);
        // A report at the origin has no wall time and claims no factor.
        assert_eq!(p.report(ms(7)).achieved_factor, 0.0);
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
