//! What one link (parent state to follower) delivered, counted online from each step's command:
//! its `link_fate` (the step the message of this step arrives, or [`agents::link::DROPPED`]) and
//! its `parent_age` (how old the parent state it acted on is) [steps].
//!
//! ```text
//! loss_rate        = dropped / sent
//! mean_delay       = sum(link_fate - step) / delivered       dt [s]
//! longest_outage   = the longest run of steps acting on one same parent state    dt [s]
//! ```
//! A run with events counts the whole run and, beside it, each phase from one event step to the
//! next ([`LinkAcc::next_phase`]).

use super::metrics::LinkSummary;

/// The running counts of one link. [`LinkAcc::push`] allocates nothing.
#[derive(Debug, Clone, Default)]
pub(crate) struct LinkAcc {
    sent: u64,
    dropped: u64,
    delay_sum: u64,
    delay_max: u64,
    last_sent_held: Option<u64>,
    since_delivery: u64,
    longest_gap: u64,
}

impl LinkAcc {
    /// Counts the command of step `step`.
    #[inline]
    pub(crate) fn push(&mut self, step: u64, cmd: &ipc_types::agents_to_plant::Command) {
        self.sent += 1;
        if cmd.link_fate == agents::link::DROPPED {
            self.dropped += 1;
        } else {
            let d = cmd.link_fate.saturating_sub(step);
            self.delay_sum += d;
            self.delay_max = self.delay_max.max(d);
        }
        let held = step - cmd.parent_age.min(step);
        if self.last_sent_held == Some(held) {
            self.since_delivery += 1;
            self.longest_gap = self.longest_gap.max(self.since_delivery);
        } else {
            self.last_sent_held = Some(held);
            self.since_delivery = 0;
        }
    }

    /// Empty counts for a phase starting now: a gap in deliveries is counted from the phase's
    /// first step, so an outage that ended is not counted again in the phase after it.
    pub(crate) fn next_phase(&self) -> Self {
        Self {
            last_sent_held: self.last_sent_held,
            ..Self::default()
        }
    }

    /// The statistics of the link from `parent` to `id`; `dt` [s].
    pub(crate) fn finish(&self, id: u32, parent: u32, dt: f64) -> LinkSummary {
        let delivered = self.sent - self.dropped;
        LinkSummary {
            follower: id,
            parent,
            sent: self.sent,
            dropped: self.dropped,
            loss_rate: if self.sent == 0 {
                0.0
            } else {
                self.dropped as f64 / self.sent as f64
            },
            mean_delay_s: if delivered == 0 {
                0.0
            } else {
                self.delay_sum as f64 / delivered as f64 * dt
            },
            max_delay_s: self.delay_max as f64 * dt,
            longest_outage_s: self.longest_gap as f64 * dt,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::agents_to_plant::Command;

    /// The command of `step` whose message arrives `delay` steps later (`None`: dropped), acting
    /// on the parent state of step `held`.
    fn cmd(step: u64, delay: Option<u64>, held: u64) -> Command {
        Command {
            link_fate: delay.map_or(agents::link::DROPPED, |d| step + d),
            parent_age: step - held,
            ..Command::default()
        }
    }

    #[test]
    fn counts_losses_delays_and_the_longest_gap() {
        let mut a = LinkAcc::default();
        // Steps 0-3 delivered with delay 2 (each acting on a newer state), 4-9 dropped (acting
        // on the state of step 3), 10 delivered.
        for s in 0..4 {
            a.push(s, &cmd(s, Some(2), s));
        }
        for s in 4..10 {
            a.push(s, &cmd(s, None, 3));
        }
        a.push(10, &cmd(10, Some(1), 8));
        let l = a.finish(3, 2, 0.5);
        assert_eq!((l.sent, l.dropped, l.follower, l.parent), (11, 6, 3, 2));
        assert!((l.loss_rate - 6.0 / 11.0).abs() < 1e-15);
        assert!((l.mean_delay_s - 9.0 / 5.0 * 0.5).abs() < 1e-15);
        assert!((l.max_delay_s - 1.0).abs() < 1e-15);
        // The state of step 3 was acted on at steps 3 ..= 9: six steps after its first.
        assert!((l.longest_outage_s - 3.0).abs() < 1e-15);
    }

    #[test]
    fn a_phase_counts_only_its_own_steps() {
        let mut whole = LinkAcc::default();
        for s in 0..5 {
            whole.push(s, &cmd(s, None, 0));
        }
        let mut phase = whole.next_phase();
        for s in 5..8 {
            let c = cmd(s, Some(1), if s == 5 { 0 } else { s - 1 });
            whole.push(s, &c);
            phase.push(s, &c);
        }
        let (w, p) = (whole.finish(1, 0, 1.0), phase.finish(1, 0, 1.0));
        assert_eq!((w.sent, w.dropped, p.sent, p.dropped), (8, 5, 3, 0));
        // Step 5 still acted on state 0: the gap goes on in the whole run, starts anew in the
        // phase.
        assert!((w.longest_outage_s - 5.0).abs() < 1e-15, "{w:?}");
        assert!((p.longest_outage_s - 1.0).abs() < 1e-15, "{p:?}");
    }
}
