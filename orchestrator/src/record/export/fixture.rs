//! A small log for the export tests: two robots whose every field differs.

use crate::record::log::{LogHeader, LogWriter, StepRecord};
use ipc_types::LogEntry;
use std::path::Path;

/// The header of the fixture: a leader and one follower with slot (100 px, pi/2), dt = 0.0005.
pub fn header(steps: u64) -> LogHeader {
    LogHeader {
        scenario: "fixture".into(),
        dt: 0.0005,
        steps,
        log_every: 1,
        parents: vec![None, Some(0)],
        slots: vec![None, Some((100.0, std::f64::consts::FRAC_PI_2))],
        level: "dynamic".into(),
        events: Vec::new(),
        changes: Vec::new(),
    }
}

/// The entry of robot `i` at step `k`: every field a different value.
pub fn entry(k: u64, i: u32) -> LogEntry {
    let b = k as f64 * 0.1 + f64::from(i) * 1000.0;
    let mut e = LogEntry::default();
    let s = &mut e.state;
    (s.x, s.y, s.theta) = (b + 1.1, b + 2.2, -1.0 / 3.0 + f64::from(i));
    (s.v, s.w, s.a_v, s.a_w) = (b + 4.4, b + 5.5, b + 6.6, b + 7.7);
    let c = &mut e.cmd;
    (c.step, c.robot, c.mode) = (k, i, if i == 0 { 0 } else { 3 });
    (c.v_d, c.w_d, c.r_v, c.r_w) = (b + 8.8, b + 9.9, b + 10.1, b + 11.1);
    (c.tau_l, c.tau_a, c.m_hat, c.i_hat) = (b + 12.1, b + 13.1, 1e-7 + b, 2e20 + b);
    c.parent_age = k % 3;
    c.link_fate = match (i, k % 4) {
        (0, _) => 0,
        (_, 3) => u64::MAX,
        _ => k + 2,
    };
    e
}

/// Writes `dir/log.bin` with steps `0..=upto` of a run of `steps` steps.
pub fn write_log(dir: &Path, steps: u64, upto: u64) {
    let mut w = LogWriter::create(&dir.join("log.bin"), &header(steps)).unwrap();
    for k in 0..=upto {
        let entries = vec![entry(k, 0), entry(k, 1)];
        w.write(&StepRecord { step: k, entries }).unwrap();
    }
    w.flush().unwrap();
}
