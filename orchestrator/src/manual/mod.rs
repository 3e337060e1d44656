//! The pages of `docs/` that are generated from the code: the scenario reference (from
//! `scenario::reference`) and the command-line reference (from clap's command tree). The test
//! `orchestrator/tests/manual.rs` fails when a page in `docs/` differs from what this writes.

mod cli;

use std::path::Path;
use std::process::ExitCode;

/// The one command that rewrites every generated page.
pub const REGENERATE: &str = "cargo run -- __gen-docs docs";

/// The hidden argument of `formation` that writes the pages: `formation __gen-docs DIR`.
pub const SUBCOMMAND: &str = "__gen-docs";

/// Every generated page: its file name in `docs/` and its text. `command` is `formation`'s clap
/// command (the caller owns the command line).
pub fn pages(command: &clap::Command) -> Vec<(&'static str, String)> {
    vec![
        ("scenario.md", crate::scenario::reference_markdown()),
        ("cli.md", cli::markdown(command)),
    ]
}

/// The generated pages that are missing from `dir` or differ from what [`pages`] gives.
pub fn stale(dir: &Path, command: &clap::Command) -> Vec<&'static str> {
    pages(command)
        .into_iter()
        .filter(|(name, text)| std::fs::read_to_string(dir.join(name)).ok().as_ref() != Some(text))
        .map(|(name, _)| name)
        .collect()
}

/// `formation __gen-docs DIR`: writes every generated page into DIR (default `docs`).
pub fn main(command: &clap::Command) -> ExitCode {
    let dir = std::env::args().nth(2).unwrap_or_else(|| "docs".to_owned());
    for (name, text) in pages(command) {
        let path = Path::new(&dir).join(name);
        if let Err(e) = std::fs::write(&path, text) {
            eprintln!("error: cannot write {}: {e}", path.display());
            return ExitCode::FAILURE;
        }
        println!("{}", path.display());
    }
    ExitCode::SUCCESS
}
