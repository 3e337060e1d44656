//! `formation sweep plot DIR`: a sweep's figures drawn again from its table alone
//! (`DIR/sweep.parquet`), over any of its axes and for any metric.

use super::parquet::from_parquet;
use super::tidy::{Table, Val};
use crate::plot::sweep::{Choice, write_sweep_plots};
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `formation sweep plot`.
#[derive(Debug, Args)]
#[command(after_help = "\
Examples:
  formation sweep plot runs/sweep                                  the figures of the sweep again
  formation sweep plot runs/sw --x formation.followers --y stale    followers on x, a line per policy
  formation sweep plot runs/sw --x latency --metric rms_err_phi     the bearing error against latency
  formation sweep plot runs/sw --metric settling_time_s --figure-size column --out paper/

The axes are the table's columns before `seed` (the sweep's --vary axes; `latency` names
latency_ms). A metric is any numeric follower column: rms_err_l, rms_err_phi, peak_err_l,
max_err_phi, final_err_l, final_err_phi, settling_time_s, loss_seen, mean_delay_ms,
min_distance_px, contacts, ...
An unknown axis or metric is refused with the list of the table's own (exit 2).")]
pub struct PlotArgs {
    /// The sweep folder (the --out of `formation sweep`, holding sweep.parquet).
    pub dir: PathBuf,
    /// The x axis: an axis column of the table [default: the first with more than one value].
    #[arg(long, value_name = "AXIS")]
    pub x: Option<String>,
    /// One line per value of this axis, the rows of the heat map [default: the next axis with
    /// more than one value].
    #[arg(long, value_name = "AXIS")]
    pub y: Option<String>,
    /// The follower column drawn: any numeric one [default: rms_err_l].
    #[arg(long, value_name = "NAME")]
    pub metric: Option<String>,
    /// Printed size of the figures: screen (7 in wide) or column (3.5 in).
    #[arg(long, value_enum, default_value_t)]
    pub figure_size: crate::plot::FigureSize,
    /// Folder for the figures [default: DIR].
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Reads `dir/sweep.parquet`.
fn read_table(dir: &Path) -> Result<Table, String> {
    let path = dir.join("sweep.parquet");
    let file = std::fs::File::open(&path).map_err(|e| {
        format!(
            "no sweep table in {}: {}: {e} (is it the --out folder of a formation sweep?)",
            dir.display(),
            path.display()
        )
    })?;
    from_parquet(file).map_err(|e| format!("{}: {e}", path.display()))
}

/// The scenario's name for the titles: that in the summary of the first run kept, else `sweep`.
fn scenario_name(dir: &Path, t: &Table) -> String {
    let at = |name: &str| t.names.iter().position(|n| n == name);
    let (Some(status), Some(run)) = (at("status"), at("run")) else {
        return "sweep".to_owned();
    };
    let first = t.rows.iter().find_map(|r| match (&r[status], &r[run]) {
        (Val::S(s), Val::S(name)) if s == "ok" => Some(name.clone()),
        _ => None,
    });
    first
        .and_then(|name| {
            std::fs::read_to_string(dir.join("runs").join(name).join("summary.json")).ok()
        })
        .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok())
        .and_then(|v| v["scenario"].as_str().map(str::to_owned))
        .unwrap_or_else(|| "sweep".to_owned())
}

/// Draws the figures: exit 0 (also when nothing is varied, saying so), 2 for a folder without
/// a table or an axis or metric the table does not have, 1 when a figure could not be written.
pub fn main(a: &PlotArgs) -> ExitCode {
    let table = match read_table(&a.dir) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let choice = Choice {
        x: a.x.clone(),
        y: a.y.clone(),
        metric: a.metric.clone(),
        size: a.figure_size,
    };
    let out = a.out.as_deref().unwrap_or(&a.dir);
    match write_sweep_plots(out, &table, &scenario_name(&a.dir, &table), &choice) {
        Ok(files) if files.is_empty() => {
            eprintln!(
                "nothing to draw: no axis of {} has more than one value (give one with --x)",
                a.dir.join("sweep.parquet").display()
            );
            ExitCode::SUCCESS
        }
        Ok(files) => {
            for f in files {
                println!("{}", f.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(if e.is_bad_input() { 2 } else { 1 })
        }
    }
}
