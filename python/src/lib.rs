//! `formation._core`: the Rust half of Python's `import formation` (the Python half is the
//! package `python/formation`). [`run`] is the command line's `formation run`, [`sim::Sim`] the
//! closed loop stepped from Python, [`run::cli_main`] the whole command line.

mod errors;
mod run;
mod sim;

use pyo3::prelude::*;

/// The extension module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run::run, m)?)?;
    m.add_function(wrap_pyfunction!(run::cli_main, m)?)?;
    m.add_class::<sim::Sim>()?;
    Ok(())
}
