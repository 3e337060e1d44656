//! A sweep spread over many machines: `--plan` lists the grid's runs, `--only` runs some of
//! them (one task of a driver such as Dask: `python -m formation.distributed`), `--collect`
//! writes the tables of what the tasks finished. Every task writes into the same sweep folder
//! (a shared file system), each run complete-or-absent under `runs/`, so a killed task is only
//! run again, and a finished run is never run twice.

use super::jobs::Job;
use super::plan::Settings;
use super::{SweepArgs, execute, folder, write_outputs};
use crate::record::sweep_point::Point;
use std::process::ExitCode;

/// `--plan`: one JSON object per run on stdout (index, name, hash, done), nothing run.
pub fn print_plan(s: &Settings, jobs: &[Job]) -> ExitCode {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    for (i, j) in jobs.iter().enumerate() {
        let line = serde_json::json!({
            "index": i,
            "name": j.name,
            "hash": j.hash,
            "done": folder::finished(&s.out, j).is_some(),
        });
        if writeln!(stdout, "{line}").is_err() {
            // A reader that stopped early (`| head`) is not an error of the plan.
            break;
        }
    }
    ExitCode::SUCCESS
}

/// `--only I,J,...`: runs those grid points unless already finished; writes no table (other
/// tasks write into the same folder). Exit 0, 1 when a run failed, 2 for an index outside the
/// grid, 128 + n when signal n stopped it.
pub fn run_only(s: &Settings, jobs: &[Job], only: &[usize]) -> ExitCode {
    if let Some(bad) = only.iter().find(|&&i| i >= jobs.len()) {
        eprintln!(
            "error: --only {bad}: the grid has runs 0 to {} (formation sweep ... --plan lists them)",
            jobs.len().saturating_sub(1)
        );
        return ExitCode::from(2);
    }
    let sub: Vec<Job> = only.iter().map(|&i| jobs[i].clone()).collect();
    let done: Vec<Option<Point>> = sub.iter().map(|j| folder::finished(&s.out, j)).collect();
    let points = execute::run_all(s, &sub, done, &|_| {});
    if let Some(sig) = crate::run::signals::stop_signal() {
        return ExitCode::from(128 + sig as u8);
    }
    if points.len() < sub.len() || points.iter().any(|p| p.status == "failed") {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

/// `--collect`: the tables and figures of every finished run in the folder; exit 1 (after
/// writing them) while some runs are missing, naming how many.
pub fn collect(a: &SweepArgs, s: &Settings, columns: &[String], jobs: &[Job]) -> ExitCode {
    let points: Vec<Point> = jobs
        .iter()
        .filter_map(|j| folder::finished(&s.out, j))
        .collect();
    if let Err(e) = write_outputs(a, s, columns, &points) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    let missing = jobs.len() - points.len();
    if missing > 0 {
        eprintln!(
            "{missing} of {} runs are not finished in {}; sweep.csv holds the other {}",
            jobs.len(),
            s.out.display(),
            points.len()
        );
        return ExitCode::FAILURE;
    }
    ExitCode::SUCCESS
}
