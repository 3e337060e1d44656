//! Export of a run's binary log (`log.bin`) to CSV (`log.csv`), one row per (step, robot).
//!
//! Columns, with their units:
//! ```text
//! step                 step number
//! t                    step dt [s]
//! robot                robot id (0 is the leader)
//! x, y [px], theta [rad], v [px/s], w [rad/s], a_v [px/s^2], a_w [rad/s^2]     state
//! mode                 0 leader, 1 turning case, 2 straight case, 3 law U
//! v_d [px/s], w_d [rad/s], r_v [px/s^2], r_w [rad/s^2]                         command
//! tau_l [kg px/s^2], tau_a [kg px^2/s^2], m_hat [kg], i_hat [kg px^2]            dynamic level
//! parent_age           age of the parent state the command used [steps]
//! ```
//! Floats are printed shortest-round-trip (`{}` of `f64`): parsing a cell gives back the exact
//! value in the log.

use crate::log::{LogError, LogReader};
use ipc_types::LogEntry;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The CSV header row.
pub const CSV_HEADER: &str =
    "step,t,robot,x,y,theta,v,w,a_v,a_w,mode,v_d,w_d,r_v,r_w,tau_l,tau_a,m_hat,i_hat,parent_age";

/// Errors of [`export_csv`].
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// `every` was 0.
    #[error("the export stride must be at least 1 step")]
    ZeroStride,
    /// The log could not be read.
    #[error("reading {path}: {source}")]
    Log {
        /// The log file.
        path: PathBuf,
        /// What went wrong.
        source: LogError,
    },
    /// The CSV could not be written.
    #[error("writing {path}: {source}")]
    Io {
        /// The file being written.
        path: PathBuf,
        /// What went wrong.
        source: io::Error,
    },
}

/// Removes the temporary file unless the export completed.
struct TempFile {
    path: PathBuf,
    keep: bool,
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if !self.keep {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Writes `run_dir/log.csv` from `run_dir/log.bin`, keeping the logged steps divisible by
/// `every` (every robot of each). Returns the path of the CSV.
///
/// The CSV is written to a temporary file in `run_dir` and renamed into place at the end, so an
/// error never leaves a half-written `log.csv` (an earlier one stays as it was).
pub fn export_csv(run_dir: &Path, every: u64) -> Result<PathBuf, ExportError> {
    if every == 0 {
        return Err(ExportError::ZeroStride);
    }
    let log_path = run_dir.join("log.bin");
    let out_path = run_dir.join("log.csv");
    let log_err = |source| ExportError::Log {
        path: log_path.clone(),
        source,
    };
    let mut reader = LogReader::open(&log_path).map_err(log_err)?;
    let dt = reader.header.dt;

    let mut tmp = TempFile {
        path: run_dir.join(format!(".log.csv.{}.tmp", std::process::id())),
        keep: false,
    };
    let io_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ExportError::Io { path, source }
    };
    let file = File::create(&tmp.path).map_err(io_err(&tmp.path))?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    writeln!(out, "{CSV_HEADER}").map_err(io_err(&tmp.path))?;
    while let Some(rec) = reader.next_record().map_err(log_err)? {
        if rec.step % every != 0 {
            continue;
        }
        let t = rec.step as f64 * dt;
        for (robot, e) in rec.entries.iter().enumerate() {
            write_row(&mut out, rec.step, t, robot, e).map_err(io_err(&tmp.path))?;
        }
    }
    let file = out
        .into_inner()
        .map_err(|e| io_err(&tmp.path)(e.into_error()))?;
    file.sync_all().map_err(io_err(&tmp.path))?;
    drop(file);
    std::fs::rename(&tmp.path, &out_path).map_err(io_err(&out_path))?;
    tmp.keep = true;
    Ok(out_path)
}

fn write_row<W: Write>(
    out: &mut W,
    step: u64,
    t: f64,
    robot: usize,
    e: &LogEntry,
) -> io::Result<()> {
    let (s, c) = (&e.state, &e.cmd);
    writeln!(
        out,
        "{step},{t},{robot},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        s.x,
        s.y,
        s.theta,
        s.v,
        s.w,
        s.a_v,
        s.a_w,
        c.mode,
        c.v_d,
        c.w_d,
        c.r_v,
        c.r_w,
        c.tau_l,
        c.tau_a,
        c.m_hat,
        c.i_hat,
        c.parent_age
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::{LogHeader, LogWriter, StepRecord};

    /// A fresh empty directory under the system temp dir.
    fn temp_dir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("formation-export-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn write_log(dir: &Path, steps: u64) {
        let header = LogHeader {
            scenario: "csv".into(),
            dt: 0.1,
            steps,
            log_every: 1,
            parents: vec![None, Some(0)],
            slots: vec![None, Some((100.0, 1.5))],
            level: "dynamic".into(),
        };
        let mut w = LogWriter::create(&dir.join("log.bin"), &header).unwrap();
        for k in 0..=steps {
            let mut entries = vec![LogEntry::default(); 2];
            for (i, e) in entries.iter_mut().enumerate() {
                e.state.x = 0.1 * k as f64 + i as f64;
                e.state.theta = -1.0 / 3.0;
                e.cmd.mode = if i == 0 { 0 } else { 3 };
                e.cmd.m_hat = 1e-7;
                e.cmd.i_hat = 2e20;
                e.cmd.parent_age = k;
            }
            w.write(&StepRecord { step: k, entries }).unwrap();
        }
        w.flush().unwrap();
    }

    #[test]
    fn csv_has_a_header_and_a_row_per_kept_step_and_robot() {
        let dir = temp_dir("rows");
        write_log(&dir, 10);
        let path = export_csv(&dir, 5).unwrap();
        assert_eq!(path, dir.join("log.csv"));
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], CSV_HEADER);
        assert_eq!(lines.len(), 1 + 3 * 2); // steps 0, 5, 10; two robots each
        let cols = CSV_HEADER.split(',').count();
        assert!(lines.iter().all(|l| l.split(',').count() == cols));
        let row: Vec<&str> = lines[4].split(',').collect();
        assert_eq!(&row[..3], ["5", "0.5", "1"]);
        assert_eq!(row[10], "3");
        assert_eq!(row[19], "5");
        // No temporary file is left behind.
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn csv_floats_round_trip_exactly() {
        let dir = temp_dir("exact");
        write_log(&dir, 3);
        let text = std::fs::read_to_string(export_csv(&dir, 1).unwrap()).unwrap();
        let recs = LogReader::open(&dir.join("log.bin"))
            .unwrap()
            .records()
            .unwrap();
        for (line, (k, robot)) in text
            .lines()
            .skip(1)
            .zip((0..=3).flat_map(|k| [(k, 0), (k, 1)]))
        {
            let row: Vec<&str> = line.split(',').collect();
            let e = &recs[k].entries[robot];
            let x: f64 = row[3].parse().unwrap();
            let theta: f64 = row[5].parse().unwrap();
            let m_hat: f64 = row[17].parse().unwrap();
            let i_hat: f64 = row[18].parse().unwrap();
            assert_eq!(x.to_bits(), e.state.x.to_bits());
            assert_eq!(theta.to_bits(), e.state.theta.to_bits());
            assert_eq!(m_hat.to_bits(), e.cmd.m_hat.to_bits());
            assert_eq!(i_hat.to_bits(), e.cmd.i_hat.to_bits());
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_missing_log_leaves_no_file_and_a_zero_stride_is_refused() {
        let dir = temp_dir("missing");
        assert!(matches!(export_csv(&dir, 1), Err(ExportError::Log { .. })));
        assert!(matches!(export_csv(&dir, 0), Err(ExportError::ZeroStride)));
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_corrupt_log_leaves_no_half_written_csv() {
        let dir = temp_dir("corrupt");
        write_log(&dir, 3);
        let path = dir.join("log.bin");
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.truncate(bytes.len() - 7); // cut the last frame short
        std::fs::write(&path, bytes).unwrap();
        assert!(matches!(export_csv(&dir, 1), Err(ExportError::Log { .. })));
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["log.bin"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
