//! What a sweep runs, from the command line or from an experiment file, and the resolved
//! experiment that runs it again.

use super::SweepArgs;
use super::axes::{Axis, Values};
use super::experiment::{AxisTable, Experiment, SweepTable, value_text};
use crate::scenario::Overrides;
use crate::scenario::overrides::{Source, source};
use std::path::{Path, PathBuf};

/// How the runs are run and where they go.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The sweep folder.
    pub out: PathBuf,
    /// Log every K-th step.
    pub log_every: u64,
    /// Runs at a time.
    pub jobs: usize,
    /// In-process runs instead of multi-process ones.
    pub in_process: bool,
    /// No progress bar, no table.
    pub quiet: bool,
}

/// A sweep: the scenario, the axes, the overrides every run shares, the settings.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The scenario's text.
    pub src: Source,
    /// The axes, the seed's included, in grid order.
    pub axes: Vec<Axis>,
    /// Groups of axes that pair one to one.
    pub zips: Vec<Vec<String>>,
    /// `duration`, `scheme`, `stale` of every run.
    pub ov: Overrides,
    /// How the runs are run.
    pub settings: Settings,
}

/// The plan of the command line, or of the experiment file it names.
pub fn plan(a: &SweepArgs) -> Result<Plan, String> {
    // Required by clap unless `plot` is given, which never plans.
    let scenario = a.scenario.as_deref().unwrap_or_default();
    if super::experiment::is_experiment(scenario) {
        return from_experiment(a, Path::new(scenario));
    }
    let mut axes = Vec::new();
    let legacy = a.vary.is_empty();
    for (name, given, default) in [
        ("latency", &a.latency, "0,10,50,100ms"),
        ("loss", &a.loss, "0,0.1,0.3"),
    ] {
        if let Some(list) = given.as_deref().or(legacy.then_some(default)) {
            axes.push(Axis::parse(name, list).map_err(|e| format!("--{name}: {e}"))?);
        }
    }
    for v in &a.vary {
        axes.push(Axis::parse_vary(v)?);
    }
    let ov = Overrides {
        duration: a.duration,
        scheme: a.scheme,
        stale: a.stale.clone(),
        ..Overrides::default()
    };
    conflicts(&axes, &ov, a.seeds)?;
    add_seeds(&mut axes, a.seeds.unwrap_or(if legacy { 3 } else { 1 }))?;
    Ok(Plan {
        src: source(scenario).map_err(|e| e.to_string())?,
        axes,
        zips: a
            .zip
            .iter()
            .map(|z| z.split(',').map(|s| s.trim().to_owned()).collect())
            .collect(),
        ov,
        settings: settings(a, &SweepTable::default()),
    })
}

/// The command line's settings, the experiment's where the command line gives none.
fn settings(a: &SweepArgs, t: &SweepTable) -> Settings {
    Settings {
        out: a
            .out
            .clone()
            .or_else(|| t.out.clone())
            .unwrap_or_else(|| PathBuf::from("runs/sweep")),
        log_every: a.log_every.or(t.log_every).unwrap_or(100),
        jobs: a.jobs.or(t.jobs).unwrap_or(1),
        in_process: a.in_process || t.in_process.unwrap_or(false),
        quiet: a.quiet,
    }
}

/// An option given both as a flag and as an axis is refused.
fn conflicts(axes: &[Axis], ov: &Overrides, seeds: Option<u64>) -> Result<(), String> {
    let varied = |n: &str| axes.iter().any(|x| x.name == n);
    for (flag, given) in [
        ("duration", ov.duration.is_some()),
        ("scheme", ov.scheme.is_some()),
        ("stale", ov.stale.is_some()),
        ("seed", seeds.is_some()),
    ] {
        if given && varied(flag) {
            let s = if flag == "seed" { "s" } else { "" };
            return Err(format!("--{flag}{s} and an axis {flag}: give one"));
        }
    }
    Ok(())
}

/// The seed axis `0..n` last, unless an axis varies the seed already.
fn add_seeds(axes: &mut Vec<Axis>, n: u64) -> Result<(), String> {
    if !axes.iter().any(|x| x.name == "seed") {
        if n == 0 {
            return Err("seeds: must be >= 1".into());
        }
        axes.push(Axis::parse("seed", &format!("0..{n}"))?);
    }
    Ok(())
}

/// The plan of an experiment file (the command line's settings first).
fn from_experiment(a: &SweepArgs, path: &Path) -> Result<Plan, String> {
    let label = path.display().to_string();
    if !a.vary.is_empty() || a.latency.is_some() || a.loss.is_some() || !a.zip.is_empty() {
        return Err(format!(
            "{label} is an experiment: its axes are its [[sweep.axis]] tables, not --vary, --latency, --loss or --zip"
        ));
    }
    let e: Experiment = super::experiment::load(path)?;
    let t = &e.sweep;
    let src = match (&t.scenario, &e.scenario) {
        (Some(_), Some(_)) => {
            return Err(format!("{label}: sweep.scenario and [scenario]: give one"));
        }
        (None, None) => {
            return Err(format!(
                "{label}: sweep.scenario or a [scenario] table is needed"
            ));
        }
        (None, Some(table)) => Source {
            label: format!("{label} [scenario]"),
            text: toml::to_string(table).map_err(|e| e.to_string())?,
        },
        (Some(name), None) => {
            let beside = path.parent().unwrap_or(Path::new(".")).join(name);
            let name = if beside.exists() {
                beside.display().to_string()
            } else {
                name.clone()
            };
            source(&name).map_err(|e| format!("{label}: sweep.scenario: {e}"))?
        }
    };
    let mut axes = Vec::new();
    for x in &t.axis {
        let list: Vec<String> = x.values.iter().map(|v| value_text(&x.name, v)).collect();
        axes.push(
            Axis::parse(&x.name, &list.join(","))
                .map_err(|e| format!("{label}: sweep.axis {}: {e}", x.name))?,
        );
    }
    let ov = Overrides {
        duration: a.duration.or(t.duration),
        scheme: a.scheme,
        stale: a.stale.clone(),
        ..Overrides::default()
    };
    let seeds = a.seeds.or(t.seeds);
    conflicts(&axes, &ov, seeds).map_err(|e| format!("{label}: {e}"))?;
    add_seeds(&mut axes, seeds.unwrap_or(1)).map_err(|e| format!("{label}: {e}"))?;
    Ok(Plan {
        src,
        axes,
        zips: t.zip.clone(),
        ov,
        settings: settings(a, t),
    })
}

/// The resolved experiment of `plan`: every setting given, every axis listed (the seeds too),
/// the scenario inlined. `formation sweep` of it runs the same runs, bit for bit.
pub fn resolved(plan: &Plan) -> Result<String, String> {
    if plan.ov.scheme.is_some() || plan.ov.stale.is_some() {
        return Err("--scheme and --stale are not part of an experiment (vary scheme or stale on an axis instead)".into());
    }
    let scenario: toml::Table = toml::from_str(&plan.src.text).map_err(|e| e.to_string())?;
    let s = &plan.settings;
    let table = SweepTable {
        scenario: None,
        seeds: None,
        duration: plan.ov.duration,
        jobs: Some(s.jobs),
        in_process: Some(s.in_process),
        log_every: Some(s.log_every),
        out: Some(s.out.clone()),
        zip: plan.zips.clone(),
        axis: plan.axes.iter().map(axis_table).collect(),
    };
    let e = Experiment {
        sweep: table,
        scenario: Some(scenario),
    };
    let body = toml::to_string(&e).map_err(|e| e.to_string())?;
    Ok(format!(
        "# The resolved experiment of this sweep: `formation sweep {}` runs it again.\n{body}",
        s.out.join("experiment.toml").display()
    ))
}

/// An axis as its `[[sweep.axis]]` table.
fn axis_table(x: &Axis) -> AxisTable {
    let text = |v: &[String]| v.iter().map(|t| toml::Value::String(t.clone())).collect();
    let values = match &x.values {
        Values::Field(_, v) => v.clone(),
        Values::Latency(d) | Values::Jitter(d) => d
            .iter()
            .map(|d| toml::Value::String(super::axes::dur_text(*d)))
            .collect(),
        Values::Loss(p) => p.iter().map(|p| toml::Value::Float(*p)).collect(),
        Values::Seed(s) => s.iter().map(|s| toml::Value::Integer(*s as i64)).collect(),
        Values::Stale(_) | Values::Hosting(_) => text(&x.texts),
    };
    AxisTable {
        name: x.name.clone(),
        values,
    }
}
