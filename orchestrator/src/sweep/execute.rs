//! Running the jobs of a sweep, `--jobs` at a time, each into its folder under `runs/`.

use super::jobs::{Job, point_of};
use super::plan::Settings;
use crate::process::{Placement, ProcessOptions, run_multi_process};
use crate::record::sweep_point::Point;
use crate::run::{RunOptions, run_in_process};
use indicatif::{ProgressBar, ProgressStyle};
use std::sync::Mutex;
use std::time::Duration;

/// Whether a signal asked the sweep to stop (acting on a pending Ctrl-Z first).
pub fn stopping() -> bool {
    crate::run::signals::suspend_if_asked();
    crate::run::signals::stop_signal().is_some()
}

/// Runs one job into its folder under `a.out/runs`, written aside and renamed once complete;
/// says on `bar` when it diverged or failed. `None` when a signal stopped it (its folder stays
/// under `runs/.partial/`, its log readable to its last step).
fn run_job(a: &Settings, job: &Job, bar: &ProgressBar) -> Option<Point> {
    if let Err(e) = super::folder::clear_partial(&a.out, job) {
        return Some(point_of(job, "failed", format!("clearing its folder: {e}")));
    }
    let opts = RunOptions {
        out: super::folder::partial_dir(&a.out, job),
        log_every: a.log_every,
        quiet: true,
        plots: false,
        realtime: None,
        view: None,
        priority: "normal",
    };
    let r = if a.in_process {
        run_in_process(&job.loaded, &opts, &stopping)
    } else {
        let popts = ProcessOptions {
            step_deadline: Duration::from_secs(5),
            agents_per_process: job.hosting,
            // Runs at once would pin their plants to the same CPU.
            placement: if a.jobs > 1 {
                Placement::Os
            } else {
                Placement::default()
            },
            ..ProcessOptions::default()
        };
        run_multi_process(&job.loaded, &opts, &popts, &stopping)
    };
    let mut point = match r {
        Ok(r) => {
            let mut p = match &r.diverged {
                None => point_of(job, "ok", String::new()),
                Some(d) => {
                    let why = d.to_string();
                    bar.println(format!("run {}: {why}", job.name));
                    point_of(job, "diverged", why)
                }
            };
            p.summary = Some(r.summary);
            p
        }
        // A child killed by the terminal's Ctrl-C is the stop too, not a failure of the run.
        Err(crate::run::RunError::Interrupted { .. }) => return None,
        Err(_) if stopping() => return None,
        Err(e) => {
            bar.println(format!("run {} failed: {e}", job.name));
            point_of(job, "failed", e.to_string())
        }
    };
    if let Err(e) = super::folder::complete(&a.out, job, &point) {
        point.status = "failed";
        point.reason = format!("moving its folder into runs/: {e}");
    }
    Some(point)
}

/// Runs every job without a point in `done`, `a.jobs` at a time, until a signal stops the
/// sweep; `on_finish` sees the points so far after every run. The finished points, in grid
/// order.
pub fn run_all(
    a: &Settings,
    jobs: &[Job],
    done: Vec<Option<Point>>,
    on_finish: &(dyn Fn(&[Option<Point>]) + Sync),
) -> Vec<Point> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(jobs.len() as u64);
        b.set_position(done.iter().flatten().count() as u64);
        b.set_style(
            ProgressStyle::with_template("{bar:40.cyan/blue} {pos}/{len} runs  ETA {eta}  {msg}")
                .expect("a valid template"),
        );
        b
    };
    let todo: Vec<usize> = (0..jobs.len()).filter(|&i| done[i].is_none()).collect();
    let results: Mutex<Vec<Option<Point>>> = Mutex::new(done);
    let next = AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..a.jobs.max(1) {
            s.spawn(|| {
                loop {
                    let n = next.fetch_add(1, Ordering::Relaxed);
                    if n >= todo.len() || stopping() {
                        break;
                    }
                    let i = todo[n];
                    let Some(point) = run_job(a, &jobs[i], &bar) else {
                        break;
                    };
                    let mut r = results.lock().expect("no panics while held");
                    r[i] = Some(point);
                    on_finish(&r);
                    drop(r);
                    bar.inc(1);
                }
            });
        }
    });
    bar.finish_and_clear();
    results
        .into_inner()
        .expect("no panics while held")
        .into_iter()
        .flatten()
        .collect()
}
