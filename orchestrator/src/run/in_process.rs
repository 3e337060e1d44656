//! The whole closed loop in one process: the reference every multi-process run reproduces.

use super::{Progress, RunError, RunOptions, RunReport, Stepper, close_run};
use crate::scenario::Loaded;
use std::time::{Duration, Instant};

/// Runs the whole closed loop in this process (the reference for the multi-process run).
///
/// `stop` is polled every few hundred steps; when it returns true the run ends with
/// [`RunError::Interrupted`] after the log has been flushed.
pub fn run_in_process(
    loaded: &Loaded,
    opts: &RunOptions,
    stop: &dyn Fn() -> bool,
) -> Result<RunReport, RunError> {
    let spec = &loaded.spec;
    let mut stepper = Stepper::start(loaded, opts)?;
    let mut progress = Progress::new(spec.steps, spec.dt, opts.quiet);
    let mut pacer = opts
        .realtime
        .map(|f| plant::pacing::Pacer::new(spec.dt, f, spec.steps));
    // A paced run may spend seconds on a step: it then looks for a stop request every step.
    let poll_every = if pacer.is_some() { 1 } else { 512 };
    let start = Instant::now();
    let mut interrupted = None;
    loop {
        let k = stepper.k();
        if let Some(p) = &mut pacer {
            sleep_unless_stopped(p.ready(k, start.elapsed()), stop);
        }
        if !stepper.advance()? {
            break;
        }
        if k % 512 == 0 {
            // The bar formats its message: not on every step, even of a paced run.
            progress.update(k);
        }
        if k % poll_every == 0 && stop() {
            interrupted = Some(k + 1);
            break;
        }
    }
    progress.finish();
    let wall = start.elapsed();
    let mut done = stepper.finish()?;
    done.summary.realtime = pacer.map(|p| plant::pacing::Pacing {
        priority: opts.priority.into(),
        ..p.report(wall)
    });
    if let Some(step) = interrupted {
        return Err(RunError::Interrupted {
            step,
            signal: crate::run::signals::stop_signal(),
        });
    }
    close_run(loaded, opts, done.summary, done.diverged, done.tap, wall)
}

/// Sleeps for `d` in slices of at most 50 ms, returning early once `stop` says so (a slow paced
/// run still ends promptly on Ctrl-C).
pub fn sleep_unless_stopped(d: Duration, stop: &dyn Fn() -> bool) {
    let slice = Duration::from_millis(50);
    let end = Instant::now() + d;
    loop {
        let left = end.saturating_duration_since(Instant::now());
        if left.is_zero() || (left > slice && stop()) {
            return;
        }
        std::thread::sleep(left.min(slice));
    }
}
