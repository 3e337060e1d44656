//! The `formation` command as a library: scenarios, runs (in-process and multi-process),
//! supervision, logging, metrics and plots. `main.rs` only parses the arguments and calls
//! [`cli::main`].

pub mod export;
pub mod log;
pub mod metrics;
pub mod plots;
pub mod scenario;
pub mod spec;
