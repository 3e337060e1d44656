//! The progress bar of a long run.

use indicatif::{ProgressBar, ProgressStyle};
use std::time::{Duration, Instant};

/// A progress bar that appears once a run has taken longer than a second; it shows the
/// real-time factor achieved so far (simulated time over wall-clock time).
pub struct Progress {
    bar: Option<ProgressBar>,
    quiet: bool,
    total: u64,
    dt: f64,
    start: Instant,
}

impl Progress {
    /// A progress display for `total` steps of `dt` [s].
    pub fn new(total: u64, dt: f64, quiet: bool) -> Self {
        Self {
            bar: None,
            quiet,
            total,
            dt,
            start: Instant::now(),
        }
    }

    /// Reports that `step` steps are done; cheap enough to call every few hundred steps.
    pub fn update(&mut self, step: u64) {
        if self.quiet {
            return;
        }
        if self.bar.is_none() && self.start.elapsed() > Duration::from_secs(1) {
            let bar = ProgressBar::new(self.total);
            bar.set_style(
                ProgressStyle::with_template(
                    "{bar:40.cyan/blue} {pos}/{len} steps  {per_sec}  ETA {eta}  {msg}",
                )
                .expect("a valid template"),
            );
            self.bar = Some(bar);
        }
        if let Some(b) = &self.bar {
            b.set_position(step);
            let wall = self.start.elapsed().as_secs_f64();
            b.set_message(format!("{:.2}x real time", step as f64 * self.dt / wall));
        }
    }

    /// Removes the bar.
    pub fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}
