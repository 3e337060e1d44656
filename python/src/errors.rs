//! The project's errors as the Python exceptions of `formation.errors`, with their facts as
//! attributes (file, line, column, field; robot, step, quantity; the run folder).

use orchestrator::cli::run::Failure;
use orchestrator::record::diverge::Divergence;
use orchestrator::run::RunError;
use orchestrator::scenario::ScenarioError;
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use std::path::Path;

/// An instance of `formation.errors.<class>` built with `args`, as a Python error.
fn raise<'py, A>(py: Python<'py>, class: &str, args: A) -> PyErr
where
    A: pyo3::call::PyCallArgs<'py>,
{
    let made = py
        .import("formation.errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call1(args));
    match made {
        Ok(e) => PyErr::from_value(e),
        Err(e) => e,
    }
}

/// `formation.errors.ScenarioError(message, file, line, column, field)`.
pub fn scenario(py: Python<'_>, e: &ScenarioError) -> PyErr {
    let (file, line, col, field) = match e {
        ScenarioError::Syntax {
            file, line, col, ..
        }
        | ScenarioError::NotUtf8 {
            file, line, col, ..
        } => (Some(file.clone()), Some(*line), Some(*col), None),
        ScenarioError::Invalid {
            file,
            line,
            col,
            field,
            ..
        } => (
            Some(file.clone()),
            Some(*line),
            Some(*col),
            Some(field.clone()),
        ),
        ScenarioError::Missing { file, field, .. } => {
            (Some(file.clone()), None, None, Some(field.clone()))
        }
        ScenarioError::Toml { file, .. } => (Some(file.clone()), None, None, None),
        ScenarioError::Io { path, .. } => (Some(path.display().to_string()), None, None, None),
        ScenarioError::Override { flag, .. } => (None, None, None, Some(format!("--{flag}"))),
        ScenarioError::NotFound { .. } => (None, None, None, None),
    };
    raise(py, "ScenarioError", (e.to_string(), file, line, col, field))
}

/// `formation.errors.UsageError(message)`: options the command line refuses.
pub fn usage(py: Python<'_>, message: String) -> PyErr {
    raise(py, "UsageError", (message,))
}

/// `formation.errors.RunError(message, folder)`, or KeyboardInterrupt for a run stopped by
/// Ctrl-C (the log then holds every finished step).
pub fn run(py: Python<'_>, e: &RunError, folder: Option<&Path>) -> PyErr {
    if let RunError::Interrupted { .. } = e {
        return PyKeyboardInterrupt::new_err(e.to_string());
    }
    let folder = folder.map(|p| p.display().to_string());
    raise(py, "RunError", (e.to_string(), folder))
}

/// `formation.errors.RunError` for figures that could not be drawn (the run itself finished:
/// its log and summary.json are in `folder`).
pub fn plots(py: Python<'_>, what: &str, folder: &Path) -> PyErr {
    raise(
        py,
        "RunError",
        (format!("plots: {what}"), Some(folder.display().to_string())),
    )
}

/// `formation.errors.Diverged(message, robot, step, quantity, folder)`.
pub fn diverged(py: Python<'_>, d: &Divergence, folder: &Path) -> PyErr {
    let message = format!(
        "diverged: {d}; the run stopped there (the log holds steps 0 to {}) in {}",
        d.step,
        folder.display()
    );
    raise(
        py,
        "Diverged",
        (
            message,
            d.robot,
            d.step,
            d.field.clone(),
            folder.display().to_string(),
        ),
    )
}

/// The Python error of a run that did not start or did not finish.
pub fn failure(py: Python<'_>, f: &Failure, folder: Option<&Path>) -> PyErr {
    match f {
        Failure::Scenario(e) => scenario(py, e),
        Failure::Refused(m) => usage(py, m.clone()),
        Failure::Run(e) => run(py, e, folder),
    }
}
