//! The generated pages of docs/ (scenario.md, cli.md) are what the code writes now.

use clap::CommandFactory;
use orchestrator::cli::Cli;
use orchestrator::manual::{REGENERATE, pages, stale};
use std::path::Path;

#[test]
fn the_generated_pages_in_docs_are_current() {
    let docs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs");
    let stale = stale(&docs, &Cli::command());
    assert!(
        stale.is_empty(),
        "docs/{} {} stale (the code changed, the page did not): regenerate with `{REGENERATE}` \
         and commit the result",
        stale.join(", docs/"),
        if stale.len() == 1 { "is" } else { "are" }
    );
}

#[test]
fn the_pages_list_every_subcommand_and_scenario_table() {
    let pages = pages(&Cli::command());
    let cli = &pages.iter().find(|p| p.0 == "cli.md").unwrap().1;
    for sub in [
        "run",
        "sweep",
        "export",
        "bench",
        "host",
        "plot",
        "summarize",
    ] {
        assert!(cli.contains(&format!("## `formation {sub}`")), "{sub}");
    }
    assert!(cli.contains("| `--log-every` `LOG_EVERY` | `1` |"), "{cli}");
    assert!(
        !cli.contains("## `formation __"),
        "a hidden command is listed"
    );
    let scenario = &pages.iter().find(|p| p.0 == "scenario.md").unwrap().1;
    for table in [
        "`[robot]`",
        "`[network.loss]`",
        "`[gains.mrac]`",
        "`[[followers]]`",
    ] {
        assert!(scenario.contains(&format!("## {table}")), "{table}");
    }
    assert!(
        scenario.contains("| `dt` |  | s | 0.0005 | positive |"),
        "{scenario}"
    );
}
