//! What a signal to the orchestrator does.
//!
//! | signal | effect | exit code |
//! |---|---|---|
//! | SIGINT (Ctrl-C), SIGTERM, SIGHUP (terminal closed) | the run stops cleanly: every child killed and reaped, the log flushed up to the last finished step, the run's shared memory removed | 128 + n: 130, 143, 129 |
//! | SIGTSTP (Ctrl-Z) | the whole run is suspended (every child stopped, then the orchestrator); `fg` / SIGCONT resumes it with the lockstep intact, and the time suspended does not count against the step deadline | — |
//! | SIGCONT, SIGUSR1, SIGUSR2, SIGURG, SIGPROF, SIGQUIT, SIGWINCH | nothing | — |
//!
//! The handlers only set flags ([`signal_hook::flag`]); the run's loop polls them.

use signal_hook::consts::signal::{
    SIGCONT, SIGHUP, SIGINT, SIGPROF, SIGQUIT, SIGTERM, SIGTSTP, SIGURG, SIGUSR1, SIGUSR2, SIGWINCH,
};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// The flags the handlers set.
struct Flags {
    /// The stopping signal's number, 0 while none came.
    stop: Arc<AtomicUsize>,
    /// A SIGTSTP waits to be acted on.
    suspend: Arc<AtomicBool>,
    /// Set by every harmless signal; read by nobody.
    ignored: Arc<AtomicBool>,
    /// How many times the run was suspended and resumed.
    resumed: AtomicU64,
    /// The child processes to stop and continue with the orchestrator.
    children: Mutex<Vec<i32>>,
}

fn flags() -> &'static Flags {
    static FLAGS: OnceLock<Flags> = OnceLock::new();
    FLAGS.get_or_init(|| Flags {
        stop: Arc::new(AtomicUsize::new(0)),
        suspend: Arc::new(AtomicBool::new(false)),
        ignored: Arc::new(AtomicBool::new(false)),
        resumed: AtomicU64::new(0),
        children: Mutex::new(Vec::new()),
    })
}

/// Installs the handlers of the table above (once; later calls do nothing).
pub fn install() -> std::io::Result<()> {
    static DONE: OnceLock<()> = OnceLock::new();
    if DONE.get().is_some() {
        return Ok(());
    }
    let f = flags();
    for s in [SIGINT, SIGTERM, SIGHUP] {
        signal_hook::flag::register_usize(s, f.stop.clone(), s as usize)?;
    }
    signal_hook::flag::register(SIGTSTP, f.suspend.clone())?;
    for s in [
        SIGCONT, SIGUSR1, SIGUSR2, SIGURG, SIGPROF, SIGQUIT, SIGWINCH,
    ] {
        signal_hook::flag::register(s, f.ignored.clone())?;
    }
    let _ = DONE.set(());
    Ok(())
}

/// The signal that asked the run to stop, if one came.
pub fn stop_signal() -> Option<i32> {
    match flags().stop.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s as i32),
    }
}

/// Asks the run to stop as if `signal` had come (for tests and callers without a terminal).
pub fn request_stop(signal: i32) {
    flags().stop.store(signal as usize, Ordering::SeqCst);
}

/// The conventional name of a stopping signal.
pub fn name(signal: i32) -> &'static str {
    match signal {
        SIGINT => "SIGINT",
        SIGTERM => "SIGTERM",
        SIGHUP => "SIGHUP",
        _ => "a signal",
    }
}

/// Sets the processes that are stopped and continued with the run (their pids).
pub fn set_children(pids: Vec<i32>) {
    *flags().children.lock().expect("not poisoned") = pids;
}

/// How many times the run has been suspended and resumed so far; a change means the time since
/// the last look includes a suspension.
pub fn resumed_count() -> u64 {
    flags().resumed.load(Ordering::SeqCst)
}

/// Acts on a pending SIGTSTP: stops every child, stops this process, and once continued
/// continues the children. Returns true if the run was suspended. Cheap when nothing is pending.
pub fn suspend_if_asked() -> bool {
    use rustix::process::{Pid, Signal, getpid, kill_process};
    let f = flags();
    if !f.suspend.swap(false, Ordering::SeqCst) {
        return false;
    }
    let children = f.children.lock().expect("not poisoned").clone();
    let pids = || children.iter().filter_map(|&p| Pid::from_raw(p));
    for p in pids() {
        let _ = kill_process(p, Signal::STOP);
    }
    // Returns once someone sends SIGCONT (the shell's `fg` or `bg`).
    let _ = kill_process(getpid(), Signal::STOP);
    for p in pids() {
        let _ = kill_process(p, Signal::CONT);
    }
    f.resumed.fetch_add(1, Ordering::SeqCst);
    true
}
