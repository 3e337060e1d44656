//! Records `git describe --always` of the checkout, when there is one, for summary.json's
//! provenance (`FORMATION_GIT_DESCRIBE`).
//!
//! It runs again when this checkout's HEAD or the branch it names moves, and only then: a commit
//! on another branch or in another worktree does not rebuild the orchestrator.

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let o = Command::new("git").args(args).output().ok()?;
    let s = String::from_utf8_lossy(&o.stdout).trim().to_string();
    (o.status.success() && !s.is_empty()).then_some(s)
}

/// The files whose change moves HEAD: HEAD itself, the branch it names, the packed refs.
fn watched() -> Vec<PathBuf> {
    let (Some(git_dir), Some(common)) = (
        git(&["rev-parse", "--git-dir"]),
        git(&["rev-parse", "--git-common-dir"]),
    ) else {
        return Vec::new();
    };
    let head = Path::new(&git_dir).join("HEAD");
    let mut files = vec![head.clone(), Path::new(&common).join("packed-refs")];
    if let Ok(text) = std::fs::read_to_string(&head)
        && let Some(r) = text.trim().strip_prefix("ref: ")
    {
        files.push(Path::new(&common).join(r));
    }
    // A path that does not exist would make the script run every time.
    files.retain(|f| f.exists());
    files
}

fn main() {
    for f in watched() {
        println!("cargo:rerun-if-changed={}", f.display());
    }
    println!("cargo:rerun-if-changed=build.rs");
    if let Some(d) = git(&["describe", "--always", "--tags"]) {
        println!("cargo:rustc-env=FORMATION_GIT_DESCRIBE={d}");
    }
}
