//! The table every export writes: one row per (logged step, robot), the logged fields plus the
//! columns an analysis plots first.
//!
//! Derived columns, for a follower with parent P and slot `(l_d, phi_d)` at the step (control-laws.md
//! eq 1; events may change both, `crate::record::tree`; empty for the leader and for a robot whose
//! controller has stopped):
//! ```text
//! (l, phi)      = separation_bearing(follower, P)      [px], [rad]
//! err_l         = l - l_d                              [px]
//! err_phi       = wrap(phi - phi_d)                    [rad]
//! link_dropped  = 1 if the parent state sent at this step is lost, else 0
//! link_delay    = delivery step - step, empty when dropped       [steps]
//! ```
//! `t` is `step * dt` computed in decimal, so it prints without float noise (`0.0045`, not
//! `0.0045000000000000005`) and parses to the double nearest that decimal.

use crate::record::tree::Tree;
use agents::{separation_bearing, wrap};
use ipc_types::LogEntry;

/// Names of every column, in order; CSV header, Parquet schema and the Python reader use them.
pub const COLUMNS: [&str; 27] = [
    "step",
    "t",
    "robot",
    "parent",
    "x",
    "y",
    "theta",
    "v",
    "w",
    "a_v",
    "a_w",
    "mode",
    "v_d",
    "w_d",
    "r_v",
    "r_w",
    "tau_l",
    "tau_a",
    "m_hat",
    "i_hat",
    "parent_age",
    "link_dropped",
    "link_delay",
    "l",
    "phi",
    "err_l",
    "err_phi",
];

/// The derived columns of one follower at one step (`None` for the leader).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derived {
    /// Parent robot id.
    pub parent: u32,
    /// 1 when the parent state sent at this step is lost.
    pub link_dropped: u8,
    /// Delivery step minus step [steps], `None` when dropped.
    pub link_delay: Option<u64>,
    /// Separation l [px].
    pub l: f64,
    /// Bearing phi [rad].
    pub phi: f64,
    /// l - l_d [px].
    pub err_l: f64,
    /// wrap(phi - phi_d) [rad].
    pub err_phi: f64,
}

/// Derived columns of robot `robot` in the entries of step `step`, against its parent and slot
/// in `tree` (advanced to `step`); `None` for the leader and for a robot whose controller has
/// stopped (a `fail` event).
pub fn derived(tree: &Tree, step: u64, robot: usize, entries: &[LogEntry]) -> Option<Derived> {
    if tree.stopped[robot].is_some() {
        return None;
    }
    let parent = tree.parent[robot]?;
    let (l_d, phi_d) = tree.slot[robot]?;
    let own = &entries[robot];
    let (l, phi) = separation_bearing(&own.state, &entries[parent as usize].state);
    let fate = own.cmd.link_fate;
    Some(Derived {
        parent,
        link_dropped: u8::from(fate == u64::MAX),
        link_delay: (fate != u64::MAX).then(|| fate.saturating_sub(step)),
        l,
        phi,
        err_l: l - l_d,
        err_phi: wrap(phi - phi_d),
    })
}

pub use crate::record::clock::Clock;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::log::LogHeader;

    #[test]
    fn time_is_printed_as_the_exact_decimal() {
        let c = Clock::new(0.0005);
        assert_eq!(c.text(9), "0.0045");
        assert_eq!(c.text(0), "0");
        assert_eq!(c.text(2000), "1");
        assert_eq!(c.text(2001), "1.0005");
        assert_eq!(c.seconds(9), 0.0045);
        assert_eq!(c.nanos(3), 1_500_000);
        assert_eq!(Clock::new(0.1).text(3), "0.3");
        assert_eq!(Clock::new(2.0).text(3), "6");
        assert_eq!(Clock::new(1e-12).text(3), format!("{}", 3.0 * 1e-12));
    }

    #[test]
    fn derived_columns_follow_the_parent_and_the_link_fate() {
        let h = LogHeader {
            scenario: "d".into(),
            dt: 0.1,
            steps: 10,
            log_every: 1,
            parents: vec![None, Some(0)],
            slots: vec![None, Some((100.0, std::f64::consts::FRAC_PI_2))],
            level: "dynamic".into(),
            events: Vec::new(),
            changes: Vec::new(),
        };
        let mut e = vec![LogEntry::default(); 2];
        e[0].state.theta = std::f64::consts::FRAC_PI_2; // leader faces +y
        e[1].state.x = -90.0; // 90 px to the leader's left
        e[1].cmd.link_fate = 7;
        assert_eq!(
            derived(&crate::record::tree::Tree::of_header(&h), 5, 0, &e),
            None
        );
        let d = derived(&crate::record::tree::Tree::of_header(&h), 5, 1, &e).unwrap();
        assert_eq!(d.parent, 0);
        assert!((d.l - 90.0).abs() < 1e-12);
        assert!((d.err_l + 10.0).abs() < 1e-12);
        assert!(d.err_phi.abs() < 1e-12);
        assert_eq!((d.link_dropped, d.link_delay), (0, Some(2)));
        e[1].cmd.link_fate = u64::MAX;
        let d = derived(&crate::record::tree::Tree::of_header(&h), 5, 1, &e).unwrap();
        assert_eq!((d.link_dropped, d.link_delay), (1, None));
    }
}
