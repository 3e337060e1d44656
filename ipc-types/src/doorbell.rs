//! The lockstep's wake-up path: two futex words in one anonymous shared page.
//!
//! The data of every step still travels through iceoryx2 (states, commands, log); the doorbell
//! only says *when* to look. Compared with iceoryx2's events (Unix datagram sockets: one
//! `sendto` per notified listener, a `recvfrom` and an `epoll_wait` per wake), one step costs
//!
//! * the plant one `futex(WAKE, all)` for every agent process together, after it bumped the
//!   `states` word, and
//! * the agents one `futex(WAKE, 1)` in all: each agent process increments the `commands` word
//!   after it published its commands, and only the last of the step wakes the plant.
//!
//! A waiter blocks in `futex(WAIT)` on the word's value it last saw, so a ring that lands between
//! its check and its wait is never lost (the kernel compares the word before sleeping). Every wait
//! is timed, so supervision and termination checks still run.
//!
//! The page is a `memfd` that the orchestrator creates without close-on-exec; the plant and agent
//! processes inherit the descriptor and map it. It has no name in the file system: nothing can be
//! left behind by a run, not even after `kill -9` of every process.
//!
//! # Protocol, step k (P agent processes)
//! 1. plant: publish states k on iceoryx2; `states += 1` (release); wake all.
//! 2. agent: sees `states` change (acquire), takes states k from iceoryx2, publishes its commands;
//!    `old = commands.fetch_add(1)` (acq-rel); if `old + 1 == P`, wake the plant.
//! 3. plant: waits for `commands == P` (acquire), then takes every command from iceoryx2: each one
//!    was published before its process's increment, so all are visible; `commands = 0`.
//!
//! The agent processes pinned to the plant's CPU also count themselves in a third word,
//! `beside`, before their `commands` increment. While it is short of their number the plant
//! polls yielding the CPU, which they need; once they are all done the CPU has nothing else to
//! do for the step, and the plant polls without yielding ([`Doorbell::wait_commands_hot`]), so it
//! sees the last process of the other CPUs finish at once instead of after a turn of every
//! process of its CPU (each of which only polls for the next step by then).

use rustix::fd::{AsFd, AsRawFd, FromRawFd, OwnedFd, RawFd};
use rustix::thread::futex;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// Bytes mapped: one page.
const LEN: usize = 4096;
/// Offsets of the words, a cache line apart so the plant's and the agents' writes do not share
/// a line.
const STATES: usize = 0;
const COMMANDS: usize = 64;
const TAG: usize = 128;
/// How many processes are blocked (or about to block) on each word: a ring with nobody waiting,
/// the usual case while the processes poll, costs no system call.
const STATES_WAITERS: usize = 192;
const COMMANDS_WAITERS: usize = 256;
/// How many agent processes on the plant's CPU are done with the step.
const BESIDE: usize = 320;

/// An error of creating or mapping the doorbell.
#[derive(Debug, thiserror::Error)]
pub enum DoorbellError {
    /// A system call failed.
    #[error("doorbell: {what}: {err}")]
    Sys {
        /// What was being done.
        what: &'static str,
        /// The error.
        err: rustix::io::Errno,
    },
    /// The inherited descriptor is not this run's doorbell.
    #[error(
        "doorbell: descriptor {fd} is not the doorbell of this run (tag {found:#x}, expected {expected:#x})"
    )]
    WrongTag {
        /// The descriptor.
        fd: RawFd,
        /// Tag found in the page.
        found: u32,
        /// Tag of this run.
        expected: u32,
    },
}

fn sys(what: &'static str) -> impl FnOnce(rustix::io::Errno) -> DoorbellError {
    move |err| DoorbellError::Sys { what, err }
}

/// A tag derived from the run's iceoryx2 prefix (FNV-1a), written into the page by its creator and
/// checked by every process that maps it, so a process never rings another run's doorbell.
pub fn tag_of(prefix: &str) -> u32 {
    prefix.bytes().fold(0x811c_9dc5_u32, |h, b| {
        (h ^ u32::from(b)).wrapping_mul(0x0100_0193)
    }) | 1
}

/// The mapped doorbell page of a run.
pub struct Doorbell {
    fd: OwnedFd,
    base: std::ptr::NonNull<u8>,
}

// SAFETY: the page is only ever accessed through atomics.
#[allow(unsafe_code)]
unsafe impl Send for Doorbell {}
// SAFETY: as above.
#[allow(unsafe_code)]
unsafe impl Sync for Doorbell {}

impl Doorbell {
    /// Creates the doorbell of the run whose iceoryx2 prefix is `prefix` (the orchestrator does
    /// this before it starts any process). The descriptor is inherited by every child started
    /// afterwards; pass [`Doorbell::fd`] to them.
    pub fn create(prefix: &str) -> Result<Self, DoorbellError> {
        // No MFD_CLOEXEC: the plant and the agents inherit it.
        let fd = rustix::fs::memfd_create("formation-doorbell", rustix::fs::MemfdFlags::empty())
            .map_err(sys("memfd_create"))?;
        rustix::fs::ftruncate(&fd, LEN as u64).map_err(sys("size the memfd"))?;
        let bell = Self::map(fd)?;
        bell.word(TAG).store(tag_of(prefix), Ordering::Release);
        Ok(bell)
    }

    /// Maps the doorbell inherited as descriptor `fd` and checks that it belongs to the run of
    /// `prefix`.
    pub fn inherit(fd: RawFd, prefix: &str) -> Result<Self, DoorbellError> {
        // The descriptor must be open and a regular (memfd) file of our size before we take
        // ownership of it.
        let stat = rustix::fs::fstat(
            // SAFETY: a borrowed descriptor that is only used for this fstat; if the number is not
            // open, fstat fails with EBADF and nothing else happens.
            #[allow(unsafe_code)]
            unsafe {
                rustix::fd::BorrowedFd::borrow_raw(fd)
            },
        )
        .map_err(sys("fstat the inherited descriptor"))?;
        if stat.st_size < LEN as i64 {
            return Err(DoorbellError::WrongTag {
                fd,
                found: 0,
                expected: tag_of(prefix),
            });
        }
        // SAFETY: the descriptor was inherited for this purpose and is owned by nobody else in
        // this process (the job names it only for the doorbell).
        #[allow(unsafe_code)]
        let owned = unsafe { OwnedFd::from_raw_fd(fd) };
        let bell = Self::map(owned)?;
        let found = bell.word(TAG).load(Ordering::Acquire);
        if found != tag_of(prefix) {
            return Err(DoorbellError::WrongTag {
                fd,
                found,
                expected: tag_of(prefix),
            });
        }
        Ok(bell)
    }

    fn map(fd: OwnedFd) -> Result<Self, DoorbellError> {
        use rustix::mm::{MapFlags, ProtFlags};
        // SAFETY: a fresh shared mapping of LEN bytes of our own memfd; nothing else in this
        // process aliases it, and it is unmapped only in Drop.
        #[allow(unsafe_code)]
        let p = unsafe {
            rustix::mm::mmap(
                std::ptr::null_mut(),
                LEN,
                ProtFlags::READ | ProtFlags::WRITE,
                MapFlags::SHARED,
                fd.as_fd(),
                0,
            )
        }
        .map_err(sys("mmap"))?;
        Ok(Self {
            fd,
            base: std::ptr::NonNull::new(p.cast()).expect("mmap never returns null on success"),
        })
    }

    /// The descriptor number children inherit.
    pub fn fd(&self) -> RawFd {
        self.fd.as_raw_fd()
    }

    fn word(&self, offset: usize) -> &AtomicU32 {
        debug_assert!(offset + 4 <= LEN && offset.is_multiple_of(4));
        // SAFETY: the offset is inside the mapping and 4-aligned (the mapping is page-aligned);
        // the mapping lives as long as `self`, and the word is only accessed atomically, by every
        // process that maps it.
        #[allow(unsafe_code)]
        unsafe {
            AtomicU32::from_ptr(self.base.as_ptr().add(offset).cast())
        }
    }

    /// The `states` word: how many states samples the plant has announced (wrapping).
    #[inline]
    pub fn states(&self) -> u32 {
        self.word(STATES).load(Ordering::Acquire)
    }

    /// Plant: announces a newly published states sample and wakes every waiting agent process.
    #[inline]
    pub fn ring_states(&self) {
        self.bump(STATES);
        // The kernel reads the count as a signed int: i32::MAX means all (u32::MAX would be -1
        // and wake only one).
        self.wake(STATES, STATES_WAITERS, i32::MAX as u32);
    }

    /// Agent: waits until the `states` word differs from `seen`, first polling for up to
    /// `spin_us` [us] (yielding between polls), then blocking for at most `timeout`. Returns
    /// whether it changed.
    #[inline]
    pub fn wait_states(&self, seen: u32, spin_us: u64, timeout: Duration) -> bool {
        self.wait_until(STATES, STATES_WAITERS, spin_us, timeout, |v| v != seen)
    }

    /// Agent process: says its commands of the current step are published; the last of `processes`
    /// wakes the plant.
    #[inline]
    pub fn commands_done(&self, processes: u32) {
        if self.bump(COMMANDS) == processes {
            self.wake(COMMANDS, COMMANDS_WAITERS, 1);
        }
    }

    /// Agent process pinned to the plant's CPU: counts itself among the plant's neighbours that
    /// are done, then as [`Doorbell::commands_done`].
    #[inline]
    pub fn commands_done_beside(&self, processes: u32) {
        self.bump(BESIDE);
        self.commands_done(processes);
    }

    /// Plant: waits until `processes` agent processes are done, as [`Doorbell::wait_commands`],
    /// except that once the `beside` agent processes on its own CPU are done it polls without
    /// yielding for up to `hot_us` [us]. It polls yielding for up to `spin_us` [us] until they
    /// are; if they are not by then, or the unyielding poll runs out, it waits as
    /// [`Doorbell::wait_commands`] with the same `spin_us` (so up to twice `spin_us` of yielding
    /// before it blocks).
    pub fn wait_commands_hot(
        &self,
        processes: u32,
        beside: u32,
        hot_us: u64,
        spin_us: u64,
        timeout: Duration,
    ) -> bool {
        let done = || self.commands() >= processes;
        let neighbours_done = crate::iox::spin_until(spin_us, || {
            done() || self.word(BESIDE).load(Ordering::Acquire) >= beside
        });
        if done() || (neighbours_done && crate::iox::spin_hot(hot_us, done)) {
            return true;
        }
        self.wait_commands(processes, spin_us, timeout)
    }

    /// Plant: how many agent processes have said they are done this step.
    #[inline]
    pub fn commands(&self) -> u32 {
        self.word(COMMANDS).load(Ordering::Acquire)
    }

    /// Plant: waits until `processes` agent processes are done with the step, first polling for
    /// up to `spin_us` [us], then blocking for at most `timeout`. Returns whether they are.
    #[inline]
    pub fn wait_commands(&self, processes: u32, spin_us: u64, timeout: Duration) -> bool {
        self.wait_until(COMMANDS, COMMANDS_WAITERS, spin_us, timeout, |v| {
            v >= processes
        })
    }

    /// Plant, once it has taken every command of the step and before it rings the next states:
    /// starts the count of the next step.
    #[inline]
    pub fn reset_commands(&self) {
        self.word(BESIDE).store(0, Ordering::Relaxed);
        self.word(COMMANDS).store(0, Ordering::Relaxed);
    }

    /// Adds one to the word at `offset`; returns its new value.
    #[inline]
    fn bump(&self, offset: usize) -> u32 {
        self.word(offset)
            .fetch_add(1, Ordering::SeqCst)
            .wrapping_add(1)
    }

    /// Wakes up to `n` waiters of the word at `offset`, if its count at `waiters` says there are
    /// any.
    ///
    /// The bump before it and the waiter count are both sequentially consistent, as are the
    /// waiter's increment of the count and its check of the word: either the ringer sees the
    /// waiter, or the waiter sees the new value and does not sleep.
    #[inline]
    fn wake(&self, offset: usize, waiters: usize, n: u32) {
        if self.word(waiters).load(Ordering::SeqCst) > 0 {
            let _ = futex::wake(self.word(offset), futex::Flags::empty(), n);
        }
    }

    fn wait_until(
        &self,
        offset: usize,
        waiters: usize,
        spin_us: u64,
        timeout: Duration,
        ready: impl Fn(u32) -> bool,
    ) -> bool {
        let w = self.word(offset);
        if ready(w.load(Ordering::Acquire)) {
            return true;
        }
        if spin_us > 0 && crate::iox::spin_until(spin_us, || ready(w.load(Ordering::Acquire))) {
            return true;
        }
        let count = self.word(waiters);
        count.fetch_add(1, Ordering::SeqCst);
        // The clock is read only after a wait ended early (a spurious wake, a signal, or the
        // word moving on without satisfying `ready`): the whole wait lasts at most about twice
        // `timeout`.
        let mut deadline: Option<Instant> = None;
        let ok = loop {
            let v = w.load(Ordering::SeqCst);
            if ready(v) {
                break true;
            }
            let left = match deadline {
                None => timeout,
                Some(d) => d.saturating_duration_since(Instant::now()),
            };
            if left.is_zero() {
                break false;
            }
            let ts = rustix::thread::futex::Timespec {
                tv_sec: left.as_secs() as i64,
                tv_nsec: i64::from(left.subsec_nanos()),
            };
            if futex::wait(w, futex::Flags::empty(), v, Some(&ts))
                == Err(rustix::io::Errno::TIMEDOUT)
            {
                break ready(w.load(Ordering::SeqCst));
            }
            deadline.get_or_insert_with(|| Instant::now() + timeout);
        };
        count.fetch_sub(1, Ordering::SeqCst);
        ok
    }
}

impl Drop for Doorbell {
    fn drop(&mut self) {
        // SAFETY: the mapping was created in `map` with this length and is not used after drop.
        #[allow(unsafe_code)]
        unsafe {
            let _ = rustix::mm::munmap(self.base.as_ptr().cast(), LEN);
        }
    }
}

impl std::fmt::Debug for Doorbell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Doorbell")
            .field("fd", &self.fd())
            .field("states", &self.states())
            .field("commands", &self.commands())
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// The timed wait of the tests below. A ring ends a wait at once; only a lost wake-up lets
    /// it run out. A wait that lasted the whole timeout is therefore a lost wake-up, whatever it
    /// returned: after its timeout the wait still reports a word that moved on, so its result
    /// alone cannot tell a ring from the timeout. Two seconds is far beyond any scheduling delay
    /// of a woken thread, even on a loaded machine, and a lost wake-up fails the test after it.
    const WATCHDOG: Duration = Duration::from_secs(2);

    /// Runs `wait` (a timed wait of [`WATCHDOG`]) and fails if it timed out rather than being
    /// woken, or if the word never got ready.
    fn woken(what: &str, wait: impl FnOnce(Duration) -> bool) {
        let t = Instant::now();
        let ok = wait(WATCHDOG);
        let took = t.elapsed();
        assert!(
            took < WATCHDOG,
            "{what}: lost wake-up (the wait ran out its {WATCHDOG:?} timeout)"
        );
        assert!(ok, "{what}: woken but the word is not ready");
    }

    /// Spins until `n` threads are counted as blocked (or about to block) on the word whose
    /// waiter count is at `waiters`.
    fn until_waiting(bell: &Doorbell, waiters: usize, n: u32) {
        while bell.word(waiters).load(Ordering::SeqCst) < n {
            std::thread::yield_now();
        }
    }

    #[test]
    fn a_ring_wakes_a_blocked_waiter_and_none_is_lost() {
        let bell = Arc::new(Doorbell::create("fm_test_").unwrap());
        let b = bell.clone();
        let waiter = std::thread::spawn(move || {
            let mut seen = 0;
            for _ in 0..2000 {
                woken("agent", |t| b.wait_states(seen, 0, t));
                seen = b.states();
                b.commands_done(1);
            }
            seen
        });
        for _ in 0..2000 {
            bell.ring_states();
            woken("plant", |t| bell.wait_commands(1, 0, t));
            bell.reset_commands();
        }
        assert_eq!(waiter.join().unwrap(), 2000);
    }

    #[test]
    fn a_waiter_blocked_in_the_kernel_is_woken_by_the_ring_not_by_its_timeout() {
        // The ring comes only once the waiter has counted itself as waiting, so the wake-up
        // path (not the check before blocking) is what ends each wait.
        let bell = Arc::new(Doorbell::create("fm_test4_").unwrap());
        for round in 0..20u32 {
            let b = bell.clone();
            let agent = std::thread::spawn(move || woken("agent", |t| b.wait_states(round, 0, t)));
            until_waiting(&bell, STATES_WAITERS, 1);
            bell.ring_states();
            agent.join().unwrap();

            let b = bell.clone();
            let plant = std::thread::spawn(move || woken("plant", |t| b.wait_commands(2, 0, t)));
            until_waiting(&bell, COMMANDS_WAITERS, 1);
            bell.commands_done(2);
            bell.commands_done(2);
            plant.join().unwrap();
            bell.reset_commands();
        }
    }

    #[test]
    fn the_plant_polls_without_yielding_only_once_its_neighbours_are_done() {
        // Two agent processes, one of them beside the plant; an unyielding poll of up to 1 s.
        let bell = Arc::new(Doorbell::create("fm_test5_").unwrap());
        let hot = |b: &Doorbell| {
            let t = Instant::now();
            let ok = b.wait_commands_hot(2, 1, 1_000_000, 0, Duration::from_millis(20));
            (ok, t.elapsed())
        };
        // Its neighbour not done: no unyielding poll, the wait blocks and times out.
        let (ok, took) = hot(&bell);
        assert!(
            !ok && took < Duration::from_millis(900),
            "{ok} after {took:?}"
        );
        // Its neighbour done, the other process not: the whole unyielding poll, then the wait.
        bell.commands_done_beside(2);
        let (ok, took) = hot(&bell);
        assert!(!ok && took >= Duration::from_secs(1), "{ok} after {took:?}");
        // The other process finishing ends the unyielding poll.
        let b = bell.clone();
        let plant = std::thread::spawn(move || {
            woken("plant", |t| {
                b.wait_commands_hot(2, 1, t.as_micros() as u64, 0, t)
            });
        });
        std::thread::sleep(Duration::from_millis(10));
        bell.commands_done(2);
        plant.join().unwrap();
        // The next step starts with no neighbour done.
        bell.reset_commands();
        let (ok, took) = hot(&bell);
        assert!(
            !ok && took < Duration::from_millis(900),
            "{ok} after {took:?}"
        );
    }

    #[test]
    fn only_the_last_process_completes_the_step() {
        let bell = Doorbell::create("fm_test2_").unwrap();
        bell.commands_done(3);
        bell.commands_done(3);
        assert!(!bell.wait_commands(3, 0, Duration::from_millis(5)));
        bell.commands_done(3);
        assert!(bell.wait_commands(3, 0, Duration::from_millis(5)));
        bell.reset_commands();
        assert_eq!(bell.commands(), 0);
    }

    #[test]
    fn a_wait_times_out_when_nobody_rings() {
        let bell = Doorbell::create("fm_test3_").unwrap();
        let t = Instant::now();
        assert!(!bell.wait_states(0, 0, Duration::from_millis(20)));
        assert!(t.elapsed() >= Duration::from_millis(20));
    }

    #[test]
    fn another_runs_descriptor_is_refused() {
        let bell = Doorbell::create("fm_a_").unwrap();
        let dup = rustix::io::dup(&bell.fd).unwrap();
        let raw = dup.as_raw_fd();
        std::mem::forget(dup);
        let e = Doorbell::inherit(raw, "fm_b_").unwrap_err();
        assert!(matches!(e, DoorbellError::WrongTag { .. }), "{e}");
        assert_ne!(tag_of("fm_a_"), tag_of("fm_b_"));
    }
}
