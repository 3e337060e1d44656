//! What `summary.json` holds besides the metrics: its schema version, how the run was made,
//! and whether it diverged.
//!
//! ```text
//! { "schema_version": 2, <the metrics of Summary>, "diverged": null | {robot, step, t, field, value},
//!   "provenance": { "formation_version", "git_describe", "command_line", "seed", "scenario_sha256" } }
//! ```
//! The provenance holds no clock time or host name, so the same command gives the same file.

use crate::record::diverge::Divergence;
use crate::record::metrics::Summary;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Version of the `summary.json` layout: 2 added `schema_version`, `diverged` and `provenance`.
pub const SCHEMA_VERSION: u32 = 2;

/// How a run was made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The formation package version.
    pub formation_version: String,
    /// `git describe --always` of the checkout it was built from, when built from one.
    pub git_describe: Option<String>,
    /// The command line, arguments joined by spaces.
    pub command_line: String,
    /// The seed of every random draw.
    pub seed: u64,
    /// SHA-256 of the resolved scenario (`scenario.toml` in the run folder) without its leading
    /// comment lines (they name the file it was resolved from), hex: a re-run from the run
    /// folder's `scenario.toml` gives the same hash.
    pub scenario_sha256: String,
}

impl Provenance {
    /// The provenance of a run of `resolved_toml` with `seed`, started by this process.
    pub fn of_this_process(resolved_toml: &str, seed: u64) -> Self {
        let args: Vec<String> = std::env::args().collect();
        Self {
            formation_version: env!("CARGO_PKG_VERSION").into(),
            git_describe: option_env!("FORMATION_GIT_DESCRIBE").map(Into::into),
            command_line: args.join(" "),
            seed,
            scenario_sha256: scenario_hash(resolved_toml),
        }
    }
}

/// SHA-256 of a resolved scenario, leading comment lines left out.
pub fn scenario_hash(resolved_toml: &str) -> String {
    let body: Vec<&str> = resolved_toml
        .lines()
        .skip_while(|l| l.starts_with('#'))
        .collect();
    sha256_hex(body.join("\n").as_bytes())
}

/// Lower-case hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .fold(String::with_capacity(64), |mut s, b| {
            use std::fmt::Write as _;
            let _ = write!(s, "{b:02x}");
            s
        })
}

/// The whole of `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryFile {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The metrics.
    #[serde(flatten)]
    pub summary: Summary,
    /// Where the run diverged (`null`: it did not).
    pub diverged: Option<Divergence>,
    /// How the run was made (absent when rebuilt from a log by `formation summarize`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Provenance>,
}

/// `summary.json` (or its temporary file) could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct WriteError {
    /// The file.
    pub path: std::path::PathBuf,
    /// Why.
    #[source]
    pub source: std::io::Error,
}

/// Writes `dir/summary.json` through a temporary file, so a reader never sees half of it.
pub fn write_summary(dir: &std::path::Path, file: &SummaryFile) -> Result<(), WriteError> {
    use std::io::Write as _;
    let path = dir.join("summary.json");
    let tmp = dir.join(".summary.json.tmp");
    let err = |path: &std::path::Path| {
        let path = path.to_path_buf();
        move |source| WriteError { path, source }
    };
    // Streamed: at N = 100,000 the text is 77 MB, which a String would hold twice over.
    let mut out =
        std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(&tmp).map_err(err(&tmp))?);
    serde_json::to_writer_pretty(&mut out, file).map_err(|e| err(&tmp)(std::io::Error::from(e)))?;
    out.write_all(b"\n").map_err(err(&tmp))?;
    out.into_inner().map_err(|e| err(&tmp)(e.into_error()))?;
    std::fs::rename(&tmp, &path).map_err(err(&path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scenario_hash_ignores_the_leading_comment_but_not_the_body() {
        let a = scenario_hash("# resolved from a.toml\n# more\ndt = 0.5\n");
        assert_eq!(
            a,
            scenario_hash("# resolved from b/scenario.toml\ndt = 0.5\n")
        );
        assert_ne!(a, scenario_hash("# resolved from a.toml\ndt = 0.25\n"));
    }

    #[test]
    fn sha256_is_the_standard_digest() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
