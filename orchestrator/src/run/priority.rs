//! The CPU priority of a run's processes (`formation run --priority`). It is set on the
//! orchestrator before the plant and agents start, and they inherit it: fork and exec keep the
//! nice value and the scheduling policy.
//!
//! A paced run (`--realtime`) shares the CPUs with whatever else runs, and a step is late as
//! soon as any of its processes waits for a CPU. Beside two unpaced chain-10 runs on this
//! project's 2-core VM (`scripts/contend`), a paced chain-10 missed 5.4-7.6 % of its steps at
//! the normal priority, 1.0-2.9 % at nice -10 and 0.2-0.7 % under `SCHED_FIFO`.

use std::io;

/// The nice value a paced run asks for by default.
pub const PACED_NICE: i32 = -10;

/// The `SCHED_FIFO` priority of `--priority fifo` (1 ..= 99; the kernel's own threads sit at
/// 50 and above).
pub const FIFO_PRIORITY: i32 = 10;

/// What `--priority` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Priority {
    /// A paced run at nice -10 where that is allowed (root or `CAP_SYS_NICE`; otherwise
    /// unchanged, with a warning); a run that is not paced unchanged.
    #[default]
    Auto,
    /// The priority `formation` was started with.
    Normal,
    /// Every process of a paced run under `SCHED_FIFO` at priority 10, ahead of every normal
    /// process (root or `CAP_SYS_NICE`). Only with `--realtime`: an unpaced run would keep the
    /// CPUs from everything else.
    Fifo,
}

/// Why a priority could not be set.
#[derive(Debug, thiserror::Error)]
pub enum PriorityError {
    /// `fifo` without `--realtime`.
    #[error(
        "--priority fifo: only for a paced run (--realtime), which leaves the CPUs idle between its steps"
    )]
    Unpaced,
    /// The kernel refused.
    #[error("--priority {what}: {source} (needs root or CAP_SYS_NICE)")]
    Refused {
        /// What was asked.
        what: &'static str,
        /// The kernel's answer.
        source: io::Error,
    },
}

/// Sets the priority `p` asks for on this process, for a run that is `paced` or not, and says
/// what was set, as summary.json reports it: `normal`, `nice -10` or `fifo 10`. With `auto` a
/// refusal is no error: the second value is the warning to print.
pub fn apply(p: Priority, paced: bool) -> Result<(&'static str, Option<String>), PriorityError> {
    match (p, paced) {
        (Priority::Normal, _) | (Priority::Auto, false) => Ok(("normal", None)),
        (Priority::Fifo, false) => Err(PriorityError::Unpaced),
        (Priority::Auto, true) => match rustix::process::setpriority_process(None, PACED_NICE) {
            Ok(()) => Ok(("nice -10", None)),
            Err(e) => Ok((
                "normal",
                Some(format!(
                    "the paced run keeps the normal priority ({e}); steps are late more often \
                     when other work shares the CPUs (nice -10 needs root or CAP_SYS_NICE)"
                )),
            )),
        },
        (Priority::Fifo, true) => {
            set_fifo()
                .map(|()| ("fifo 10", None))
                .map_err(|source| PriorityError::Refused {
                    what: "fifo",
                    source,
                })
        }
    }
}

/// `sched_setscheduler(0, SCHED_FIFO, 10)` for this process.
fn set_fifo() -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: FIFO_PRIORITY,
    };
    // SAFETY: `param` is a valid `sched_param` that outlives the call, which only reads it;
    // pid 0 is this process.
    #[allow(unsafe_code)]
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &raw const param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unpaced_run_keeps_its_priority_and_is_refused_fifo() {
        assert_eq!(apply(Priority::Auto, false).unwrap(), ("normal", None));
        assert_eq!(apply(Priority::Normal, true).unwrap(), ("normal", None));
        assert!(matches!(
            apply(Priority::Fifo, false),
            Err(PriorityError::Unpaced)
        ));
    }
}
