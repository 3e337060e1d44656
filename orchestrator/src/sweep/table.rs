//! The sweep's table as text: `sweep.csv` (one row per run x follower), the `--json` rows (one
//! object per run) and the short table printed at the end.

use crate::record::sweep_point::{Cell, Point};
use std::fmt::Write as _;

/// The CSV of a sweep whose axis columns are `columns`: one row per (grid point, follower); a
/// failed run keeps one row with its status and reason and empty numbers.
pub fn sweep_csv(columns: &[String], points: &[Point]) -> String {
    super::tidy::table(columns, points).csv()
}

/// The grid as a JSON array, one object per run: every axis column, the seed, the status, the
/// reason and the run's summary.
pub fn sweep_json(columns: &[String], points: &[Point]) -> String {
    let rows: Vec<serde_json::Value> = points
        .iter()
        .map(|p| {
            let mut row = serde_json::Map::new();
            for (c, v) in columns.iter().zip(&p.axes) {
                row.insert(c.clone(), v.json());
            }
            row.insert("seed".into(), p.seed.into());
            row.insert("run".into(), p.name.as_str().into());
            row.insert("status".into(), p.status.into());
            row.insert("reason".into(), p.reason.as_str().into());
            row.insert(
                "summary".into(),
                serde_json::to_value(&p.summary).expect("serialisable"),
            );
            serde_json::Value::Object(row)
        })
        .collect();
    serde_json::to_string_pretty(&rows).expect("rows always serialise")
}

/// A short table: per grid point (every axis but the seed), the mean over seeds and followers of
/// the RMS separation error and how many of its runs were ok.
pub fn sweep_table(columns: &[String], points: &[Point]) -> String {
    let mut s = String::from("mean RMS |l - l_d| [px] over seeds and followers\n");
    for c in columns {
        let _ = write!(s, "{c:>14} ");
    }
    let _ = writeln!(s, "{:>12} {:>8}", "mean rms_l", "ok runs");
    let mut done: Vec<&[Cell]> = Vec::new();
    for p in points {
        if done.contains(&p.axes.as_slice()) {
            continue;
        }
        done.push(&p.axes);
        let same: Vec<&Point> = points.iter().filter(|x| x.axes == p.axes).collect();
        let v: Vec<f64> = same
            .iter()
            .filter_map(|x| x.summary.as_ref())
            .flat_map(|s| s.followers.iter().map(|f| f.rms_err_l))
            .collect();
        for c in &p.axes {
            let _ = write!(s, "{:>14} ", c.to_string());
        }
        let ok = same.iter().filter(|x| x.status == "ok").count();
        if v.is_empty() {
            let _ = writeln!(s, "{:>12} {ok:>4}/{}", "-", same.len());
        } else {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let _ = writeln!(s, "{m:>12.2} {ok:>4}/{}", same.len());
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cols() -> Vec<String> {
        vec!["latency_ms".into(), "loss".into()]
    }

    #[test]
    fn a_failed_point_keeps_its_row_with_status_and_quoted_reason() {
        let p = Point {
            name: "x".into(),
            axes: vec![Cell::Float(20.0), Cell::Float(0.1)],
            seed: 3,
            summary: None,
            status: "failed",
            reason: "agent of robot 2 was killed by signal 9 (SIGKILL), \"x\"".into(),
            depth: vec![1, 2],
        };
        let csv = sweep_csv(&cols(), &[p]);
        let mut lines = csv.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(head[..4], ["latency_ms", "loss", "seed", "follower"]);
        assert_eq!(head[head.len() - 3..], ["status", "reason", "run"]);
        let row = lines.next().unwrap();
        assert!(row.starts_with("20,0.1,3,"), "{row}");
        assert!(
            row.ends_with(
                ",failed,\"agent of robot 2 was killed by signal 9 (SIGKILL), \"\"x\"\"\",x"
            ),
            "{row}"
        );
        // Everything before the quoted reason has one cell per column.
        let before = row.split(",\"").next().unwrap();
        assert_eq!(before.split(',').count(), head.len() - 2);
        assert!(lines.next().is_none());
    }

    #[test]
    fn text_axes_with_commas_are_quoted() {
        let p = Point {
            name: "x".into(),
            axes: vec![Cell::Text("[1, 2]".into()), Cell::Text("hold".into())],
            seed: 0,
            summary: None,
            status: "failed",
            reason: String::new(),
            depth: vec![],
        };
        let csv = sweep_csv(&["a.b".into(), "stale".into()], &[p]);
        assert!(
            csv.lines()
                .nth(1)
                .unwrap()
                .starts_with("\"[1, 2]\",hold,0,"),
            "{csv}"
        );
    }
}
