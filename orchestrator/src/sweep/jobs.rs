//! The runs of a sweep: every grid point's scenario, resolved and validated before anything
//! starts, with its run options, its folder name and the hash that says whether a finished run
//! folder is this run.

use super::axes::{Grid, Values, dur_text};
use crate::process::Hosting;
use crate::record::sweep_point::{Cell, Point};
use crate::scenario::overrides::{FieldPath, OverrideError, Source, load_with};
use crate::scenario::{self, Overrides};

/// One run of the sweep, ready to start.
#[derive(Debug, Clone)]
pub struct Job {
    /// Its folder under `runs/`: `0007-latency_ms=20-loss=0.1-seed=0`.
    pub name: String,
    /// The scenario of the point.
    pub loaded: scenario::Loaded,
    /// Robots per agent process (multi-process runs).
    pub hosting: Hosting,
    /// Every axis but the seed, typed.
    pub cells: Vec<Cell>,
    /// The seed.
    pub seed: u64,
    /// SHA-256 (hex) of the resolved scenario and the run options: a run folder holding a
    /// summary with this hash is this run, finished.
    pub hash: String,
}

/// What every run shares: the scenario, the options that are not axes.
pub struct Base<'a> {
    /// The scenario's text.
    pub src: &'a Source,
    /// `--duration`, `--scheme`, `--stale` of the command line.
    pub ov: &'a Overrides,
    /// `--log-every`.
    pub log_every: u64,
    /// `--in-process`.
    pub in_process: bool,
}

/// The job of grid point `k`; the message of the scenario's refusal otherwise, naming the
/// point.
pub fn job(base: &Base, grid: &Grid, k: usize) -> Result<Job, String> {
    let at = grid.point(k);
    let mut ov = base.ov.clone();
    let mut hosting = Hosting::Auto;
    let mut sets: Vec<(&FieldPath, &toml::Value)> = Vec::new();
    let mut seed = None;
    for (axis, &i) in grid.axes.iter().zip(&at) {
        match &axis.values {
            Values::Field(p, v) => sets.push((p, &v[i])),
            Values::Latency(v) => ov.latency = Some(dur_text(v[i])),
            Values::Jitter(v) => ov.jitter = Some(dur_text(v[i])),
            Values::Loss(v) => ov.loss = Some(v[i]),
            Values::Stale(v) => ov.stale = Some(v[i].clone()),
            Values::Seed(v) => seed = Some(v[i]),
            Values::Hosting(v) => hosting = v[i],
        }
    }
    ov.seed = seed;
    let loaded = load_with(base.src, &sets, &ov).map_err(|e| at_point(grid, &at, &e))?;
    let dt = loaded.spec.dt;
    let mut cells = Vec::new();
    let mut name = format!("{k:04}");
    for (axis, &i) in grid.axes.iter().zip(&at) {
        name.push('-');
        name.push_str(&folder_part(&axis.name, &axis.texts[i]));
        if !matches!(axis.values, Values::Seed(_)) {
            cells.push(axis.cell(i, dt));
        }
    }
    let hash = hash(&loaded.resolved_toml, hosting, base);
    Ok(Job {
        name,
        seed: loaded.spec.seed,
        loaded,
        hosting,
        cells,
        hash,
    })
}

/// The error at a grid point: the point's values, then the scenario's message.
fn at_point(grid: &Grid, at: &[usize], e: &OverrideError) -> String {
    if let OverrideError::Unknown { .. } | OverrideError::Path { .. } = e {
        return format!("--vary {e}");
    }
    let point: Vec<String> = grid
        .axes
        .iter()
        .zip(at)
        .map(|(a, &i)| format!("{}={}", a.name, a.texts[i]))
        .collect();
    format!("at {}: {e}", point.join(", "))
}

/// `name=value` with every character that does not belong in a file name made `_`.
fn folder_part(name: &str, value: &str) -> String {
    let keep = |c: char| c.is_ascii_alphanumeric() || "._+=".contains(c);
    let clean = |s: &str| -> String {
        s.chars()
            .map(|c| if keep(c) { c } else { '_' })
            .take(40)
            .collect()
    };
    format!("{}={}", clean(name), clean(value))
}

fn hash(resolved: &str, hosting: Hosting, base: &Base) -> String {
    let mode = if base.in_process {
        "in-process"
    } else {
        "multi-process"
    };
    let opts = format!(
        "\nlog_every={} {mode} hosting={hosting:?}\n",
        base.log_every
    );
    // The header comment names where the scenario came from (a shipped file, an experiment's
    // [scenario]); the same run from either is the same run.
    let body: String = resolved
        .lines()
        .skip_while(|l| l.starts_with('#'))
        .flat_map(|l| [l, "\n"])
        .collect();
    crate::record::summary::sha256_hex([body.as_str(), &opts].concat().as_bytes())
}

/// Depth of every follower in the formation tree (1 = follows the leader), by follower order.
pub fn depths(parents: &[Option<u32>]) -> Vec<u32> {
    parents
        .iter()
        .enumerate()
        .skip(1)
        .map(|(mut i, _)| {
            let mut d = 0;
            while let Some(p) = parents[i] {
                d += 1;
                i = p as usize;
            }
            d
        })
        .collect()
}

/// The point of `job` with no result yet: its values, no summary.
pub fn point_of(job: &Job, status: &'static str, reason: String) -> Point {
    let spec = &job.loaded.spec;
    Point {
        name: job.name.clone(),
        axes: job.cells.clone(),
        seed: job.seed,
        summary: None,
        status,
        reason,
        depth: depths(&spec.parents()),
    }
}

#[cfg(test)]
mod tests {
    use super::super::axes::Axis;
    use super::*;

    fn jobs(scenario: &str, axes: &[(&str, &str)]) -> Result<Vec<Job>, String> {
        let src = scenario::overrides::source(scenario).unwrap();
        let ov = Overrides::default();
        let base = Base {
            src: &src,
            ov: &ov,
            log_every: 100,
            in_process: true,
        };
        let axes = axes
            .iter()
            .map(|(n, l)| Axis::parse(n, l).unwrap())
            .collect();
        let grid = Grid::new(axes, &[])?;
        (0..grid.size().unwrap())
            .map(|k| job(&base, &grid, k))
            .collect()
    }

    #[test]
    fn every_point_gets_its_values_a_folder_and_a_hash_of_what_it_runs() {
        let j = jobs(
            "paper-triangle",
            &[
                ("gains.unified.c1", "0.5,2"),
                ("latency", "0,20ms"),
                ("seed", "0..2"),
            ],
        )
        .unwrap();
        assert_eq!(j.len(), 8);
        assert_eq!(j[3].name, "0003-gains.unified.c1=0.5-latency=20ms-seed=1");
        assert_eq!(j[3].cells, [Cell::Float(0.5), Cell::Float(20.0)]);
        assert_eq!(j[3].seed, 1);
        assert!(j[3].loaded.resolved_toml.contains("c1 = 0.5"));
        let mut hashes: Vec<&str> = j.iter().map(|j| j.hash.as_str()).collect();
        hashes.sort_unstable();
        hashes.dedup();
        assert_eq!(hashes.len(), 8, "every run differs");
        let again = jobs(
            "paper-triangle",
            &[
                ("gains.unified.c1", "0.5,2"),
                ("latency", "0,20ms"),
                ("seed", "0..2"),
            ],
        )
        .unwrap();
        assert_eq!(again[5].hash, j[5].hash, "the same run, the same hash");
    }

    #[test]
    fn a_point_the_scenario_refuses_is_named() {
        let e = jobs(
            "paper-triangle",
            &[("seed", "0,1"), ("gains.unified.c1", "1,-1")],
        )
        .unwrap_err();
        assert!(
            e.starts_with("at seed=0, gains.unified.c1=-1: gains.unified.c1: "),
            "{e}"
        );
        let e = jobs("paper-triangle", &[("gains.unifed.c1", "1")]).unwrap_err();
        assert!(e.contains("did you mean gains.unified?"), "{e}");
    }

    #[test]
    fn depth_counts_the_parents_up_to_the_leader() {
        assert_eq!(
            depths(&[None, Some(0), Some(1), Some(2), Some(0)]),
            vec![1, 2, 3, 1]
        );
    }
}
