//! The `formation` command as a library: scenarios, runs (in-process and multi-process),
//! supervision, logging, metrics and plots. `main.rs` only parses the arguments and calls
//! [`cli::main`].

pub mod bench;
pub mod cli;
pub mod live_view;
pub mod manual;
pub mod plot;
pub mod process;
pub mod record;
pub mod run;
pub mod scenario;
pub mod spec;
pub mod sweep;
