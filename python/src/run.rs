//! `formation._core.run` and `cli_main`: the command line's run and the whole command line.

use crate::errors;
use clap::Parser;
use orchestrator::cli::run::{Failure, draw, execute, prepare};
use orchestrator::cli::{Cli, Cmd, RunArgs};
use pyo3::prelude::*;
use std::process::ExitCode;

/// `formation run ARGS...` parsed as the command line parses it.
pub fn parse_run(py: Python<'_>, args: &[String]) -> PyResult<RunArgs> {
    let argv = ["formation", "run"]
        .into_iter()
        .map(str::to_owned)
        .chain(args.iter().cloned());
    match Cli::try_parse_from(argv) {
        Ok(Cli {
            command: Cmd::Run(a),
        }) => Ok(*a),
        Ok(_) => Err(errors::usage(py, "not a run".into())),
        Err(e) => Err(errors::usage(
            py,
            e.render().to_string().trim_end().to_owned(),
        )),
    }
}

/// Whether Python has a pending KeyboardInterrupt (Ctrl-C in a notebook or a terminal): the
/// run's stop request. Python's own SIGINT handler stays in place.
pub fn python_interrupted() -> bool {
    Python::attach(|py| py.check_signals().is_err())
}

/// Runs `formation run ARGS...` (the arguments after `run`), with the scenario's TOML in
/// `scenario_text` when given (`args[0]` is then its label in messages); returns the run folder.
///
/// The interpreter's lock is released while the run steps. Raises `formation.errors`'
/// ScenarioError, UsageError, RunError or Diverged, or KeyboardInterrupt after a clean stop.
#[pyfunction]
#[pyo3(signature = (args, scenario_text=None))]
// PyO3 hands Python arguments over as owned values.
#[allow(clippy::needless_pass_by_value)]
pub fn run(py: Python<'_>, args: Vec<String>, scenario_text: Option<String>) -> PyResult<String> {
    let a = parse_run(py, &args)?;
    let p = prepare(&a, scenario_text.as_deref()).map_err(|f| errors::failure(py, &f, None))?;
    let out = p.opts.out.clone();
    let spec = p.loaded.spec.clone();
    let result = py.detach(|| {
        execute(&a, p, &python_interrupted).map(|mut r| {
            let drawn = draw(&mut r, &spec, a.figure_size);
            (r, drawn)
        })
    });
    match result {
        Ok((_, Err(e))) => Err(errors::plots(py, &e.to_string(), &out)),
        Ok((r, Ok(()))) => match &r.diverged {
            Some(d) => Err(errors::diverged(py, d, &r.out)),
            None => Ok(r.out.display().to_string()),
        },
        Err(e) => Err(errors::failure(py, &Failure::Run(e), Some(&out))),
    }
}

/// The whole `formation` command line (`argv[0]` is the program's name); returns its exit code.
#[pyfunction]
pub fn cli_main(py: Python<'_>, argv: Vec<String>) -> i32 {
    let args = argv.into_iter().map(Into::into).collect();
    let code = py.detach(|| orchestrator::cli::main_with(args));
    // ExitCode keeps its number to itself; it compares equal to the one it was made from.
    (0..=u8::MAX)
        .find(|&i| ExitCode::from(i) == code)
        .map_or(1, i32::from)
}
