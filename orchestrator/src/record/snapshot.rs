//! The latest logged step for a live viewer (`formation run --foxglove`), taken on the log
//! writer's thread without ever making it wait.
//!
//! The viewer asks for a step ([`Snapshot::request`], at its display rate); the writer, after it
//! has written a record, copies that record only when one was asked for and nobody holds the slot
//! ([`Snapshot::offer`]: one relaxed load per record otherwise). The last step of the run is
//! always offered, so the view ends where the run does. Nothing here reads a clock.

use crate::record::log::StepRecord;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

/// A one-record mailbox from the log writer to a viewer.
#[derive(Debug, Default)]
pub struct Snapshot {
    wanted: AtomicBool,
    slot: Mutex<Option<StepRecord>>,
    url: String,
}

impl Snapshot {
    /// An empty mailbox for the viewer at `url` (`ipc.json` says where), nothing asked for yet.
    pub fn new(url: &str) -> Self {
        Self {
            url: url.to_string(),
            ..Self::default()
        }
    }

    /// Where the viewer is served (`ws://HOST:PORT`).
    pub fn url(&self) -> &str {
        &self.url
    }

    /// Asks for the next logged step.
    pub fn request(&self) {
        self.wanted.store(true, Ordering::Release);
    }

    /// Copies `rec` into the slot when a step was asked for (or `last` is set), unless the
    /// viewer holds the slot this very moment; never blocks.
    #[inline]
    pub fn offer(&self, rec: &StepRecord, last: bool) {
        if !(last || self.wanted.load(Ordering::Relaxed)) {
            return;
        }
        let Ok(mut slot) = self.slot.try_lock() else {
            return;
        };
        match slot.as_mut() {
            Some(s) => {
                s.step = rec.step;
                s.entries.clone_from(&rec.entries);
            }
            None => *slot = Some(rec.clone()),
        }
        self.wanted.store(false, Ordering::Relaxed);
    }

    /// The step the writer left, if any since the last take.
    pub fn take(&self) -> Option<StepRecord> {
        self.slot.lock().ok()?.take()
    }
}

#[cfg(test)]
mod tests {
    use super::Snapshot;
    use crate::record::log::StepRecord;
    use ipc_types::LogEntry;

    fn rec(step: u64) -> StepRecord {
        StepRecord {
            step,
            entries: vec![LogEntry::default(); 2],
        }
    }

    #[test]
    fn a_step_is_copied_only_when_asked_for_or_last() {
        let s = Snapshot::new("ws://test");
        s.offer(&rec(1), false);
        assert!(s.take().is_none());
        s.request();
        s.offer(&rec(2), false);
        s.offer(&rec(3), false);
        assert_eq!(s.take().map(|r| r.step), Some(2));
        assert!(s.take().is_none());
        s.offer(&rec(9), true);
        assert_eq!(s.take().map(|r| r.step), Some(9));
    }

    #[test]
    fn a_held_slot_makes_the_writer_skip_not_wait() {
        let s = Snapshot::new("ws://test");
        s.request();
        let guard = s.slot.lock().unwrap();
        s.offer(&rec(5), true);
        drop(guard);
        assert!(s.take().is_none());
    }
}
