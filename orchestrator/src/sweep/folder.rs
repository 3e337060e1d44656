//! The sweep folder: whose it is (`sweep.json` marks a sweep's own), which of its runs are
//! finished, and every run written under `runs/.partial/` and renamed into `runs/` once
//! complete, so that a run folder is complete or absent.
//!
//! A finished run's folder holds `sweep-run.json` ([`Marker`]): the hash of what it ran, its
//! status and reason. A later sweep with the same command reuses it when the hash matches and
//! the run did not fail; anything else is run again.

use super::jobs::Job;
use crate::record::summary::SummaryFile;
use crate::record::sweep_point::Point;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file that marks a folder as a sweep's.
pub const MANIFEST: &str = "sweep.json";
/// A finished run's record in its folder.
pub const MARKER: &str = "sweep-run.json";

/// What a finished run's folder records beside its summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Marker {
    /// [`Job::hash`] of the run.
    pub hash: String,
    /// `ok`, `diverged` or `failed`.
    pub status: String,
    /// Why it diverged or failed (empty when ok).
    pub reason: String,
}

/// Names a sweep writes at the top of its folder; `--overwrite` removes a folder's files only
/// when each is one of these or a run's (so that it never empties a folder of other things).
fn removable(name: &str) -> bool {
    const RUN_FILES: [&str; 6] = [
        "log.bin",
        "summary.json",
        "scenario.toml",
        "ipc.json",
        "runs",
        "experiment.toml",
    ];
    RUN_FILES.contains(&name)
        || name.starts_with("sweep")
        || [
            ".png", ".svg", ".csv", ".parquet", ".mcap", ".tmp", ".jsonl",
        ]
        .iter()
        .any(|e| name.ends_with(e))
}

/// Makes `out` ready: created and marked when new or empty; kept (to resume) when it is a
/// sweep's; emptied first with `fresh`. A folder holding something else is refused unless
/// `fresh` and every file in it is a run's or a sweep's. Returns how the folder was found.
pub fn prepare(out: &Path, fresh: bool, overwrite: bool) -> Result<bool, String> {
    let entries = list(out)?;
    let ours = entries.iter().any(|e| e == MANIFEST);
    if !entries.is_empty() && !ours && !overwrite {
        let shown: Vec<&str> = entries.iter().take(6).map(String::as_str).collect();
        return Err(format!(
            "{}: holds files that are not a sweep's ({}{}); --overwrite removes them, or choose another --out",
            out.display(),
            shown.join(", "),
            if entries.len() > 6 { ", ..." } else { "" }
        ));
    }
    if (fresh || overwrite) && !entries.is_empty() {
        if let Some(other) = entries.iter().find(|e| !removable(e)) {
            return Err(format!(
                "{}: holds {other}, which neither a run nor a sweep writes; not removing it",
                out.display()
            ));
        }
        for e in &entries {
            let p = out.join(e);
            let r = if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
            r.map_err(|err| format!("removing {}: {err}", p.display()))?;
        }
    }
    std::fs::create_dir_all(out.join("runs")).map_err(|e| format!("{}: {e}", out.display()))?;
    let manifest = serde_json::json!({ "written_by": "formation sweep", "version": env!("CARGO_PKG_VERSION") });
    std::fs::write(out.join(MANIFEST), format!("{manifest:#}\n"))
        .map_err(|e| format!("{}: {e}", out.join(MANIFEST).display()))?;
    Ok(ours && !fresh && !overwrite)
}

/// The names in `dir`, sorted; none when it does not exist.
fn list(dir: &Path) -> Result<Vec<String>, String> {
    let rd = match std::fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(format!("{}: {e}", dir.display())),
    };
    let mut names: Vec<String> = rd
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    Ok(names)
}

/// Where `job` is written while it runs.
pub fn partial_dir(out: &Path, job: &Job) -> PathBuf {
    out.join("runs").join(".partial").join(&job.name)
}

/// Where `job`'s folder is once complete.
pub fn final_dir(out: &Path, job: &Job) -> PathBuf {
    out.join("runs").join(&job.name)
}

/// Removes what an earlier attempt at `job` left under `.partial`, so the run starts clean.
pub fn clear_partial(out: &Path, job: &Job) -> std::io::Result<()> {
    match std::fs::remove_dir_all(partial_dir(out, job)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// Records `point`'s status in its partial folder and moves the folder to its place in
/// `runs/`, replacing an older folder of the same name.
pub fn complete(out: &Path, job: &Job, point: &Point) -> std::io::Result<()> {
    let from = partial_dir(out, job);
    std::fs::create_dir_all(&from)?;
    let marker = Marker {
        hash: job.hash.clone(),
        status: point.status.to_owned(),
        reason: point.reason.clone(),
    };
    let json = serde_json::to_string_pretty(&marker).expect("a marker serialises");
    std::fs::write(from.join(MARKER), json + "\n")?;
    let to = final_dir(out, job);
    if to.exists() {
        std::fs::remove_dir_all(&to)?;
    }
    std::fs::rename(&from, &to)
}

/// The point of `job` from its finished folder, if there is one of this very run (same hash)
/// that did not fail.
pub fn finished(out: &Path, job: &Job) -> Option<Point> {
    let dir = final_dir(out, job);
    let marker: Marker =
        serde_json::from_str(&std::fs::read_to_string(dir.join(MARKER)).ok()?).ok()?;
    if marker.hash != job.hash || marker.status == "failed" {
        return None;
    }
    let file: SummaryFile =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).ok()?).ok()?;
    let status = match marker.status.as_str() {
        "ok" => "ok",
        "diverged" => "diverged",
        _ => return None,
    };
    let mut p = super::jobs::point_of(job, status, marker.reason);
    p.summary = Some(file.summary);
    Some(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_of_something_else_is_refused_and_overwrite_removes_only_run_files() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("s");
        assert!(
            !prepare(&out, false, false).unwrap(),
            "a new folder is not resumed"
        );
        assert!(out.join(MANIFEST).exists() && out.join("runs").is_dir());
        assert!(
            prepare(&out, false, false).unwrap(),
            "a sweep's own folder resumes"
        );
        std::fs::write(out.join("sweep.csv"), "x").unwrap();
        assert!(!prepare(&out, true, false).unwrap(), "--fresh starts over");
        assert!(!out.join("sweep.csv").exists());

        let run = tmp.path().join("run");
        std::fs::create_dir_all(&run).unwrap();
        std::fs::write(run.join("log.bin"), "x").unwrap();
        std::fs::write(run.join("trajectories.png"), "x").unwrap();
        let e = prepare(&run, false, false).unwrap_err();
        assert!(
            e.contains("log.bin, trajectories.png") && e.contains("--overwrite"),
            "{e}"
        );
        assert!(!prepare(&run, false, true).unwrap());
        assert!(!run.join("log.bin").exists());

        let home = tmp.path().join("home");
        std::fs::create_dir_all(&home).unwrap();
        std::fs::write(home.join("thesis.tex"), "x").unwrap();
        let e = prepare(&home, false, true).unwrap_err();
        assert!(
            e.contains("thesis.tex") && e.contains("not removing"),
            "{e}"
        );
        assert!(home.join("thesis.tex").exists());
    }
}
