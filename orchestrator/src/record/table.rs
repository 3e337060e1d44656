//! The summary of a run as a short table for the terminal.
//!
//! A team of up to [`FULL_TABLE_MAX`] followers gets one row each. A larger one gets the first
//! [`HEAD_ROWS`] followers, the [`WORST_ROWS`] with the largest rms separation error, and two
//! lines over all of them (how many settled, medians and maxima), so that a 1,000-robot run prints
//! a screenful, not a thousand rows. Every follower's row is in `summary.json` (`followers`).

use crate::record::metrics::{FollowerSummary, Summary};
use std::fmt::Write as _;

/// Teams with more followers than this get an abridged table.
pub const FULL_TABLE_MAX: usize = 24;
/// Followers shown first in an abridged table, in robot order.
pub const HEAD_ROWS: usize = 8;
/// Followers with the largest rms e_l shown after them, largest first (a NaN counts as largest).
pub const WORST_ROWS: usize = 8;

/// A short aligned table of `s`: the run, the leader's tracking, and the followers' errors.
pub fn summary_table(s: &Summary) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{}: {} robots, {} steps of {} s ({:.3} s)",
        s.scenario,
        s.robots.len(),
        s.steps,
        s.dt,
        s.steps as f64 * s.dt
    );
    let _ = writeln!(
        out,
        "leader tracking error [px]: final {:.3}, max {:.3}",
        s.leader.final_tracking_err, s.leader.max_tracking_err
    );
    if let Some(c) = &s.contacts {
        contacts_line(&mut out, c);
    }
    if s.followers.is_empty() {
        return out;
    }
    let events = !s.events.is_empty();
    heading(&mut out, events);
    let row = |out: &mut String, f: &FollowerSummary| row(out, f, events.then(|| recovery(s, f)));
    let n = s.followers.len();
    if n <= FULL_TABLE_MAX {
        s.followers.iter().for_each(|f| row(&mut out, f));
        events_lines(&mut out, s);
        return out;
    }
    s.followers[..HEAD_ROWS]
        .iter()
        .for_each(|f| row(&mut out, f));
    let _ = writeln!(
        out,
        "... {} more; the {WORST_ROWS} with the largest rms e_l:",
        n - HEAD_ROWS
    );
    let mut worst: Vec<&FollowerSummary> = s.followers.iter().collect();
    worst.sort_by(|a, b| larger_first(a.rms_err_l, b.rms_err_l).then(a.id.cmp(&b.id)));
    worst[..WORST_ROWS].iter().for_each(|f| row(&mut out, f));
    overview(&mut out, &s.followers);
    events_lines(&mut out, s);
    out
}

/// The closest approach and the contacts: `closest approach 52.310 px (robots 2 and 3 at
/// 4.20 s); contacts: none`.
fn contacts_line(out: &mut String, c: &crate::record::contacts::ContactSummary) {
    let _ = match c.closest {
        Some(a) => write!(
            out,
            "closest approach {:.3} px (robots {} and {} at {:.2} s)",
            a.distance_px, a.a, a.b, a.t
        ),
        None => write!(out, "no two robots closer than {} px", c.watch_px),
    };
    let total = c.contacts.len() as u64 + c.unlisted;
    let _ = match c.contacts.first() {
        None => writeln!(out, "; contacts: none"),
        Some(f) => writeln!(
            out,
            "; contacts: {total}, the first robots {} and {} at {:.2} s for {:.2} s",
            f.a, f.b, f.t, f.duration_s
        ),
    };
}

/// Follower `id`'s slowest recovery over the run's events [s], `never` if it did not recover
/// from one of them.
fn recovery(s: &Summary, f: &FollowerSummary) -> String {
    if f.failed_s.is_some() {
        return "failed".to_owned();
    }
    let id = f.id;
    let mut worst = Some(0.0f64);
    for e in &s.events {
        let r = e.recovery.iter().find(|r| r.follower == id);
        worst = match (worst, r.and_then(|r| r.recovery_s)) {
            (Some(w), Some(t)) => Some(w.max(t)),
            _ => None,
        };
    }
    worst.map_or_else(|| "never".to_owned(), |t| format!("{t:.2}"))
}

/// One line per event (up to 8): its step, time and what it set.
fn events_lines(out: &mut String, s: &Summary) {
    const MAX_LINES: usize = 8;
    if s.events.is_empty() {
        return;
    }
    let _ = writeln!(
        out,
        "events ({}; recover = slowest return into the settling band for good, per follower):",
        s.events.len()
    );
    for e in s.events.iter().take(MAX_LINES) {
        let _ = writeln!(out, "  t = {:.3} s (step {}): {}", e.t, e.step, e.what);
    }
    if s.events.len() > MAX_LINES {
        let _ = writeln!(
            out,
            "  ... {} more in summary.json",
            s.events.len() - MAX_LINES
        );
    }
}

/// Orders larger values first, NaN before every number.
fn larger_first(a: f64, b: f64) -> std::cmp::Ordering {
    match (a.is_nan(), b.is_nan()) {
        (true, true) => std::cmp::Ordering::Equal,
        (true, false) => std::cmp::Ordering::Less,
        (false, true) => std::cmp::Ordering::Greater,
        (false, false) => b.total_cmp(&a),
    }
}

fn heading(out: &mut String, events: bool) {
    let _ = write!(
        out,
        "{:<6} {:>6} {:>11} {:>10} {:>10} {:>13} {:>12} {:>12} {:>10}",
        "robot",
        "parent",
        "final e_l",
        "peak |e_l|",
        "rms e_l",
        "final e_phi",
        "max |e_phi|",
        "rms e_phi",
        "settled"
    );
    let _ = writeln!(
        out,
        "{}",
        if events {
            format!(" {:>10}", "recover")
        } else {
            String::new()
        }
    );
    let _ = write!(
        out,
        "{:<6} {:>6} {:>11} {:>10} {:>10} {:>13} {:>12} {:>12} {:>10}",
        "", "", "[px]", "[px]", "[px]", "[rad]", "[rad]", "[rad]", "[s]"
    );
    let _ = writeln!(
        out,
        "{}",
        if events {
            format!(" {:>10}", "[s]")
        } else {
            String::new()
        }
    );
}

fn row(out: &mut String, f: &FollowerSummary, recover: Option<String>) {
    let settled = f
        .settling_time_s
        .map_or_else(|| "never".to_owned(), |t| format!("{t:.2}"));
    let _ = write!(
        out,
        "{:<6} {:>6} {:>11.3} {:>10.3} {:>10.3} {:>13.4} {:>12.4} {:>12.4} {:>10}",
        format!("F{}", f.id),
        f.parent,
        f.final_err_l,
        f.peak_err_l,
        f.rms_err_l,
        f.final_err_phi,
        f.max_err_phi,
        f.rms_err_phi,
        settled
    );
    let _ = writeln!(
        out,
        "{}",
        recover.map_or_else(String::new, |r| format!(" {r:>10}"))
    );
}

/// The middle value of `v` in f64's total order (the upper one of an even count).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Two lines over every follower: how many settled, and the medians and maxima of the rms
/// errors (with the follower of each maximum).
fn overview(out: &mut String, fs: &[FollowerSummary]) {
    let settled = fs.iter().filter(|f| f.settling_time_s.is_some()).count();
    let stat = |get: fn(&FollowerSummary) -> f64| {
        let max = fs
            .iter()
            .min_by(|a, b| larger_first(get(a), get(b)).then(a.id.cmp(&b.id)))
            .map_or((f64::NAN, 0), |f| (get(f), f.id));
        (median(fs.iter().map(get).collect()), max)
    };
    let (l_med, (l_max, l_at)) = stat(|f| f.rms_err_l);
    let (p_med, (p_max, p_at)) = stat(|f| f.rms_err_phi);
    let _ = writeln!(
        out,
        "all {} followers: {settled} settled, {} never (every row is in summary.json)",
        fs.len(),
        fs.len() - settled
    );
    let _ = writeln!(
        out,
        "  rms e_l median {l_med:.3} px, max {l_max:.3} px (F{l_at}); \
         rms e_phi median {p_med:.4} rad, max {p_max:.4} rad (F{p_at})"
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::metrics::{LeaderSummary, Summary};

    fn follower(id: u32, rms_err_l: f64, settled: bool) -> FollowerSummary {
        FollowerSummary {
            id,
            parent: id - 1,
            failed_s: None,
            final_err_l: 0.5,
            final_err_phi: 0.01,
            peak_err_l: 2.0 * rms_err_l,
            rms_err_l,
            rms_err_phi: 0.001 * f64::from(id),
            max_err_phi: 0.02,
            settling_time_s: settled.then_some(1.5),
            within_band: settled,
            time_in_band: 0.5,
        }
    }

    fn summary(followers: Vec<FollowerSummary>) -> Summary {
        Summary {
            scenario: "unit".into(),
            dt: 0.01,
            steps: 10,
            robots: Vec::new(),
            followers,
            leader: LeaderSummary {
                final_tracking_err: 0.0,
                max_tracking_err: 0.0,
            },
            links: Vec::new(),
            events: Vec::new(),
            contacts: None,
            processes: None,
            realtime: None,
        }
    }

    fn rows(t: &str) -> Vec<&str> {
        t.lines().filter(|l| l.starts_with('F')).collect()
    }

    #[test]
    fn a_small_team_gets_a_row_per_follower() {
        let fs = (1..=FULL_TABLE_MAX as u32)
            .map(|i| follower(i, 1.0, i % 2 == 0))
            .collect();
        let t = summary_table(&summary(fs));
        assert_eq!(rows(&t).len(), FULL_TABLE_MAX, "{t}");
        assert!(rows(&t)[0].ends_with("never"), "{t}");
        assert!(rows(&t)[1].ends_with("1.50"), "{t}");
        assert!(!t.contains("all "), "{t}");
    }

    #[test]
    fn a_large_team_gets_its_first_rows_its_worst_and_one_line_over_all() {
        // Follower 500 is the worst (NaN), then 900, 899, ... by rms e_l.
        let mut fs: Vec<_> = (1..=999u32)
            .map(|i| follower(i, f64::from(i) / 100.0, i <= 10))
            .collect();
        fs[499].rms_err_l = f64::NAN;
        let t = summary_table(&summary(fs));
        let r = rows(&t);
        assert_eq!(r.len(), HEAD_ROWS + WORST_ROWS, "{t}");
        assert!(r[0].starts_with("F1 "), "{t}");
        assert!(r[HEAD_ROWS].starts_with("F500 "), "{t}");
        assert!(r[HEAD_ROWS + 1].starts_with("F999 "), "{t}");
        assert!(r[HEAD_ROWS + 2].starts_with("F998 "), "{t}");
        assert!(t.contains(&format!("... {} more;", 999 - HEAD_ROWS)), "{t}");
        let all = t.lines().find(|l| l.starts_with("all ")).expect(&t);
        assert!(
            all.starts_with("all 999 followers: 10 settled, 989 never "),
            "{all}"
        );
        let stats = t.lines().last().expect(&t);
        assert!(
            stats.contains("rms e_l median 5.010 px, max NaN px (F500)"),
            "{stats}"
        );
        assert!(
            stats.contains("rms e_phi median 0.5000 rad, max 0.9990 rad (F999)"),
            "{stats}"
        );
    }
}
