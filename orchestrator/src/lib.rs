//! The `formation` command as a library: scenarios, runs (in-process and multi-process),
//! supervision, logging, metrics and plots. `main.rs` only parses the arguments and calls
//! [`cli::main`].

pub mod bench;
pub mod cli;
pub mod clock;
pub mod diverge;
pub mod export;
pub mod limits;
pub mod live;
pub mod log;
pub mod metrics;
pub mod multi;
pub mod plot;
pub mod provenance;
pub mod remote;
pub mod run;
pub mod scenario;
pub mod signals;
pub mod sink;
pub mod spec;
pub mod summarize;
pub mod sweep;
