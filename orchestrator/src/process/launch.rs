//! Finding the plant and agent binaries, starting the processes of a run, and stopping them.

use super::ProcessOptions;
use super::cleanup::remove_files_with_prefix;
use crate::run::{BinaryError, ProcessError, RunError};
use ipc_types::iox;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};

/// Hidden first argument that makes `formation` act as the plant process (used when the `plant`
/// binary is not next to it, as after a bare `cargo run`).
pub const PLANT_SUBCOMMAND: &str = "__plant";
/// Hidden first argument that makes `formation` act as an agent process.
pub const AGENT_SUBCOMMAND: &str = "__agent";

/// A process of the run and what it is.
pub(super) struct Proc {
    pub(super) child: Child,
    pub(super) what: String,
    /// It has exited with success: an agent does so after the last step's states, which may be
    /// seen before the last log record is read.
    pub(super) done: bool,
}

pub(super) fn describe_exit(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("was killed by signal {s} ({})", signal_name(s)),
        _ => "ended".into(),
    }
}

fn signal_name(s: i32) -> &'static str {
    use signal_hook::consts::signal;
    match s {
        signal::SIGKILL => "SIGKILL",
        signal::SIGTERM => "SIGTERM",
        signal::SIGSEGV => "SIGSEGV",
        signal::SIGABRT => "SIGABRT",
        signal::SIGINT => "SIGINT",
        signal::SIGBUS => "SIGBUS",
        signal::SIGFPE => "SIGFPE",
        _ => "signal",
    }
}

pub(super) fn bin_dir(opts: &ProcessOptions) -> Result<PathBuf, RunError> {
    if let Some(d) = &opts.bin_dir {
        return Ok(d.clone());
    }
    let exe = std::env::current_exe().map_err(|e| ProcessError::from(BinaryError::SelfPath(e)))?;
    Ok(exe
        .parent()
        .map(std::path::Path::to_path_buf)
        .unwrap_or_default())
}

/// How to start one kind of process: its own binary, or (when that binary is missing, as after a
/// bare `cargo run`) the `formation` binary itself with a hidden subcommand.
#[derive(Debug, Clone)]
pub(super) struct Launcher {
    program: PathBuf,
    /// Arguments before `arg`: `-m formation` when `formation` is Python's (see [`SELF_PYTHON`]).
    prefix: Vec<String>,
    arg: Option<&'static str>,
}

/// When set, the Python interpreter whose `formation` package (the wheel of `python/`) runs
/// this orchestrator: the plant and agent processes are then started as `$FORMATION_PYTHON -m
/// formation __plant` (and `__agent`), since the running program is Python, not `formation`.
/// The package sets it; nothing else should.
pub const SELF_PYTHON: &str = "FORMATION_PYTHON";

/// How to start this program again: the `formation` binary, or Python's `formation` package.
fn this_program() -> Result<(PathBuf, Vec<String>), RunError> {
    if let Some(py) = std::env::var_os(SELF_PYTHON) {
        return Ok((py.into(), vec!["-m".into(), "formation".into()]));
    }
    let exe = std::env::current_exe().map_err(|e| ProcessError::from(BinaryError::SelfPath(e)))?;
    Ok((exe, Vec::new()))
}

impl Launcher {
    /// The running `formation` binary itself, with the hidden first argument `arg`.
    pub(super) fn this_binary(arg: &'static str) -> Result<Self, RunError> {
        let (program, prefix) = this_program()?;
        Ok(Self {
            program,
            prefix,
            arg: Some(arg),
        })
    }

    pub(super) fn find(
        dir: &std::path::Path,
        name: &'static str,
        fallback: bool,
    ) -> Result<Self, RunError> {
        let own = dir.join(name);
        // Under Python the running program's folder is Python's, whatever it holds.
        if own.exists() && std::env::var_os(SELF_PYTHON).is_none() {
            return Ok(Self {
                program: own,
                prefix: Vec::new(),
                arg: None,
            });
        }
        let exe = this_program().ok().filter(|_| fallback);
        match exe {
            Some((program, prefix)) => Ok(Self {
                program,
                prefix,
                arg: Some(if name == "plant" {
                    PLANT_SUBCOMMAND
                } else {
                    AGENT_SUBCOMMAND
                }),
            }),
            None => Err(ProcessError::from(BinaryError::Missing { path: own }).into()),
        }
    }
}

pub(super) fn spawn(bin: &Launcher, what: String, cpu: Option<usize>) -> Result<Proc, RunError> {
    let mut cmd = Command::new(&bin.program);
    cmd.args(&bin.prefix).args(bin.arg);
    if let Some(c) = cpu {
        cmd.env(iox::CPU_ENV, c.to_string());
    }
    let tunables = std::env::var("GLIBC_TUNABLES").ok();
    cmd.env("GLIBC_TUNABLES", glibc_tunables(tunables.as_deref()));
    let child = cmd
        .env(iox::PARENT_PID_ENV, std::process::id().to_string())
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        // Its own process group: a Ctrl-C in the terminal reaches only the orchestrator, which
        // then stops the run in order and keeps the log.
        .process_group(0)
        .spawn()
        .map_err(|source| ProcessError::Spawn {
            program: bin.program.display().to_string(),
            what: what.clone(),
            source,
        })?;
    Ok(Proc {
        child,
        what,
        done: false,
    })
}

/// The glibc tunables of a plant or agent process: the orchestrator's own, with restartable
/// sequences (rseq) turned off unless they say otherwise.
///
/// A process that registered an rseq area has it rewritten by the kernel on its way back to user
/// space after every context switch (`__rseq_handle_notify_resume`). A lockstep of one process per
/// robot switches about 70 times a step at N = 50, and that rewrite measured as 3-4 % of all the
/// run's CPU time; these processes never use rseq (glibc itself only uses it to speed up
/// `sched_getcpu`). `GLIBC_TUNABLES=glibc.pthread.rseq=1` in the orchestrator's environment keeps
/// it on.
fn glibc_tunables(inherited: Option<&str>) -> String {
    const OFF: &str = "glibc.pthread.rseq=0";
    match inherited {
        Some(t) if t.contains("glibc.pthread.rseq=") => t.to_string(),
        Some(t) if !t.is_empty() => format!("{t}:{OFF}"),
        _ => OFF.to_string(),
    }
}

/// Everything the orchestrator holds while a multi-process run is on; dropping it kills and reaps
/// every child and removes the run's iceoryx2 files, whatever happened.
pub(super) struct Running {
    pub(super) procs: Vec<Proc>,
    pub(super) plant_stdin: Option<ChildStdin>,
    pub(super) prefix: String,
}

impl Running {
    pub(super) fn kill_all(&mut self) {
        for p in &mut self.procs {
            let _ = p.child.kill();
        }
        for p in &mut self.procs {
            let _ = p.child.wait();
        }
        self.procs.clear();
    }

    /// Kills child `i` as planned (a `fail` event ended every robot it hosts) and reaps it; it is
    /// done, and its end is no failure of the run.
    pub(super) fn kill_planned(&mut self, i: usize) -> String {
        let p = &mut self.procs[i];
        let _ = p.child.kill();
        let how = p.child.wait().map_or_else(|e| e.to_string(), describe_exit);
        p.done = true;
        how
    }

    /// The first child that has failed (exited without success), without waiting. A child that
    /// exited with success is marked done and not reported.
    pub(super) fn failed(&mut self) -> Option<(usize, std::process::ExitStatus)> {
        for (i, p) in self.procs.iter_mut().enumerate().filter(|(_, p)| !p.done) {
            if let Ok(Some(s)) = p.child.try_wait() {
                if !s.success() {
                    return Some((i, s));
                }
                p.done = true;
            }
        }
        None
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.plant_stdin = None;
        self.kill_all();
        remove_files_with_prefix(&self.prefix);
    }
}

#[cfg(test)]
mod tests {
    use super::glibc_tunables;

    #[test]
    fn child_processes_run_without_rseq_unless_the_user_chose() {
        assert_eq!(glibc_tunables(None), "glibc.pthread.rseq=0");
        assert_eq!(glibc_tunables(Some("")), "glibc.pthread.rseq=0");
        assert_eq!(
            glibc_tunables(Some("glibc.malloc.arena_max=2")),
            "glibc.malloc.arena_max=2:glibc.pthread.rseq=0"
        );
        assert_eq!(
            glibc_tunables(Some("glibc.pthread.rseq=1")),
            "glibc.pthread.rseq=1"
        );
    }
}
