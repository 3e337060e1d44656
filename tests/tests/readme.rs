//! Every shell block of README.md runs as printed: the blocks run in order, each in `bash -e` in
//! one temporary folder (so later blocks see the run folders of earlier ones), with the built
//! `formation` first on `PATH`, under a watchdog, and must exit 0. A block preceded by
//! `<!-- readme-test: skip (why) -->` is not run (it builds, needs another machine, a second
//! program at the same time, or a window); the reason is required.

use formation_tests::{bin_dir, temp_dir, wait_with_watchdog};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// The marker that keeps the next block from running.
const SKIP: &str = "<!-- readme-test: skip (";

/// A shell block of the README: its first line number, its text and why it is skipped, if it
/// is.
struct Block {
    line: usize,
    text: String,
    skip: Option<String>,
}

/// The ```sh and ```bash blocks of `text`.
fn blocks(text: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut lines = text.lines().enumerate();
    let mut before = "";
    while let Some((i, line)) = lines.next() {
        if line == "```sh" || line == "```bash" {
            let body: Vec<&str> = lines
                .by_ref()
                .map(|(_, l)| l)
                .take_while(|l| *l != "```")
                .collect();
            let skip = before
                .strip_prefix(SKIP)
                .map(|r| r.trim_end_matches(") -->").to_owned());
            out.push(Block {
                line: i + 1,
                text: body.join("\n"),
                skip,
            });
        }
        if !line.trim().is_empty() {
            before = line.trim();
        }
    }
    out
}

#[test]
fn the_markers_are_read() {
    let b = blocks(
        "a\n```sh\necho 1\n```\n<!-- readme-test: skip (needs a host) -->\n\n```bash\nx\ny\n```\n",
    );
    assert_eq!(b.len(), 2);
    assert_eq!(
        (b[0].line, b[0].text.as_str(), b[0].skip.as_deref()),
        (2, "echo 1", None)
    );
    assert_eq!(
        (b[1].text.as_str(), b[1].skip.as_deref()),
        ("x\ny", Some("needs a host"))
    );
}

#[test]
fn every_shell_block_of_the_readme_runs_as_printed() {
    let readme = Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md");
    let text = std::fs::read_to_string(&readme).expect("README.md");
    let all = blocks(&text);
    let run: Vec<&Block> = all.iter().filter(|b| b.skip.is_none()).collect();
    assert!(run.len() >= 4, "only {} runnable blocks", run.len());
    for b in all.iter().filter(|b| b.skip.is_some()) {
        assert!(
            !b.skip.as_deref().unwrap_or("").trim().is_empty(),
            "README.md:{}: a skipped block says why",
            b.line
        );
    }
    let dir = temp_dir("readme");
    // The README's commands run from a checkout's root: its experiment files are there.
    let experiments = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments");
    std::fs::create_dir(dir.path().join("experiments")).expect("experiments folder");
    for f in std::fs::read_dir(&experiments).expect("experiments/") {
        let f = f.expect("experiments/").path();
        let to = dir
            .path()
            .join("experiments")
            .join(f.file_name().expect("a file"));
        std::fs::copy(&f, to).expect("copy an experiment");
    }
    let path = format!(
        "{}:{}",
        bin_dir().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    // Output goes to files, so that a chatty block cannot fill a pipe nobody reads.
    let log = dir.path().join("readme-test.log");
    for b in run {
        let file = std::fs::File::create(&log).expect("log file");
        let child = Command::new("bash")
            .args(["-euo", "pipefail", "-c", &b.text])
            .current_dir(dir.path())
            .env("PATH", &path)
            .stdin(Stdio::null())
            .stdout(file.try_clone().expect("log file"))
            .stderr(file)
            .spawn()
            .expect("bash");
        let out = wait_with_watchdog(child, Duration::from_mins(10));
        assert!(
            out.status.success(),
            "README.md:{}: the block exited {:?}\n{}\noutput:\n{}",
            b.line,
            out.status,
            b.text,
            std::fs::read_to_string(&log).unwrap_or_default()
        );
    }
}
