//! `formation bench`: steps/s of the multi-process lockstep, beside the in-process run of the same
//! scenario and the plain iceoryx2 event lockstep of `../shared/ipc-baseline`, in one invocation.
//!
//! Absolute figures on a shared 2-core VM swing about 3x from hour to hour, so the table states
//! the ratio to the baseline measured in the same run, interleaved repetition by repetition.

use crate::multi::{Placement, ProcessOptions, run_multi_process};
use crate::run::{RunOptions, run_in_process};
use crate::scenario::{self, Overrides};
use clap::Args;
use plant::process::StepTiming;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Arguments of `formation bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Team sizes to measure (robots, leader included).
    #[arg(long, value_delimiter = ',', default_value = "3,10,50")]
    pub robots: Vec<usize>,
    /// Simulated seconds per measurement (at dt = 0.5 ms: 2000 steps per second).
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Repetitions per configuration; the table shows medians.
    #[arg(long, default_value_t = 3)]
    pub reps: usize,
    /// The baseline's `ioxbench` binary [default: $TMPDIR/ipc-baseline-target/release/ioxbench,
    /// built from --baseline-src when missing].
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Source of the baseline, built with cargo when its binary is missing.
    #[arg(long, default_value = "../shared/ipc-baseline")]
    pub baseline_src: PathBuf,
    /// Robots hosted per agent process: a count or `auto`.
    #[arg(long, default_value = "1")]
    pub agents_per_process: crate::multi::Hosting,
    /// Where the processes run.
    #[arg(long, value_enum, default_value_t = Placement::Spread)]
    pub placement: Placement,
    /// Poll before blocking this long [us], yielding between polls (0: block at once).
    #[arg(long, default_value_t = crate::multi::DEFAULT_SPIN_US)]
    pub spin_us: u64,
    /// How processes wake each other every step.
    #[arg(long, value_enum, default_value_t = crate::multi::Wake::Futex)]
    pub wake: crate::multi::Wake,
    /// Write every K-th step to the log (1 = full-rate logging; metrics always see every step).
    #[arg(long, default_value_t = 1)]
    pub log_every: u64,
}

fn chain_toml(n: usize, seconds: f64) -> String {
    format!(
        "name = \"bench-chain-{n}\"\nduration = {seconds}\ndt = 0.0005\n\
         [leader]\npose = [400, 300, \"pi/2\"]\n\
         path = {{ kind = \"line\", x0 = 400, y0 = 300, theta0 = \"pi/2\", v = 5 }}\n\
         [formation]\nkind = \"chain\"\nfollowers = {}\nl_d = 60\nphi_d = \"pi\"\noffset = [40, -20, 0.3]\n\
         [saturation]\nv_max = 30\nw_max = 1.5\n",
        n.saturating_sub(1)
    )
}

fn baseline_bin(a: &BenchArgs) -> Option<PathBuf> {
    let bin = a.baseline.clone().unwrap_or_else(|| {
        std::env::temp_dir()
            .join("ipc-baseline-target")
            .join("release")
            .join("ioxbench")
    });
    if bin.exists() {
        return Some(bin);
    }
    let manifest = a.baseline_src.join("Cargo.toml");
    if !manifest.exists() {
        return None;
    }
    eprintln!(
        "building the baseline from {} ...",
        a.baseline_src.display()
    );
    let target = bin.parent()?.parent()?.to_path_buf();
    let ok = std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(["build", "--release", "--manifest-path"])
        .arg(&manifest)
        .env("CARGO_TARGET_DIR", &target)
        .status()
        .is_ok_and(|s| s.success());
    (ok && bin.exists()).then_some(bin)
}

/// Steps/s of the baseline lockstep with `n` agent processes, or None when it cannot run.
fn run_baseline(bin: &PathBuf, n: usize, steps: u64) -> Option<f64> {
    let prefix = format!("fmbase_{}_", std::process::id());
    let out = std::process::Command::new(bin)
        .args(["lockstep", &n.to_string(), &steps.to_string(), "event"])
        .env("IOX_STUDY_PREFIX", &prefix)
        .output()
        .ok()?;
    // The baseline leaves its global management segment behind; it is not ours to keep.
    crate::multi::remove_files_with_prefix(&prefix);
    let text = String::from_utf8_lossy(&out.stdout);
    text.split_whitespace()
        .find_map(|w| w.strip_prefix("steps/s="))
        .and_then(|v| v.parse().ok())
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs the benchmark and prints its table.
pub fn main(a: &BenchArgs) -> ExitCode {
    let base = baseline_bin(a);
    if base.is_none() {
        eprintln!(
            "note: baseline not found (give --baseline or --baseline-src); its column stays empty"
        );
    }
    // Removed when it drops, also on the early error returns below.
    let tmp_guard = match tempfile::Builder::new()
        .prefix("formation-bench-")
        .tempdir()
    {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: cannot create a temporary folder: {e}");
            return ExitCode::FAILURE;
        }
    };
    let tmp = tmp_guard.path();
    let mut rows = Vec::new();
    for &n in &a.robots {
        let text = chain_toml(n, a.seconds);
        let loaded = match scenario::load_str("bench", &text, &Overrides::default()) {
            Ok(l) => l,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
        };
        let steps = loaded.spec.steps;
        let opts = RunOptions {
            out: tmp.join(format!("n{n}")),
            log_every: a.log_every.max(1),
            quiet: true,
            plots: false,
        };
        let (mut multi, mut p50, mut p99, mut inproc, mut baseline) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for rep in 0..a.reps {
            eprintln!("N = {n}: repetition {} of {}", rep + 1, a.reps);
            let timing = tmp.join(format!("timing-{n}.json"));
            let popts = ProcessOptions {
                agents_per_process: a.agents_per_process,
                timing_path: Some(timing.clone()),
                step_deadline: Duration::from_secs(5),
                placement: a.placement,
                spin_us: a.spin_us,
                wake: a.wake,
                ..ProcessOptions::default()
            };
            match run_multi_process(&loaded, &opts, &popts, &|| false) {
                Ok(_) => {
                    if let Some(t) = std::fs::read_to_string(&timing)
                        .ok()
                        .and_then(|s| serde_json::from_str::<StepTiming>(&s).ok())
                    {
                        multi.push(t.steps_per_s);
                        p50.push(t.p50_us);
                        p99.push(t.p99_us);
                    }
                }
                Err(e) => {
                    eprintln!("error: multi-process run of N = {n}: {e}");
                    return ExitCode::FAILURE;
                }
            }
            match run_in_process(&loaded, &opts, &|| false) {
                Ok(r) => inproc.push(steps as f64 / r.wall.as_secs_f64()),
                Err(e) => {
                    eprintln!("error: in-process run of N = {n}: {e}");
                    return ExitCode::FAILURE;
                }
            }
            // The baseline starts one process per robot and cannot host several: it is only
            // comparable (and only feasible) with one process per robot.
            if a.agents_per_process == crate::multi::Hosting::Fixed(1)
                && let Some(b) = &base
                && let Some(s) = run_baseline(b, n, steps)
            {
                baseline.push(s);
            }
        }
        rows.push((
            n,
            median(&mut multi),
            median(&mut p50),
            median(&mut p99),
            median(&mut inproc),
            median(&mut baseline),
        ));
    }
    drop(tmp_guard);
    println!(
        "| robots | multi-process steps/s | us/step p50 | us/step p99 | in-process steps/s | baseline steps/s | multi / baseline | multi / in-process |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (n, m, p50, p99, ip, b) in rows {
        // The baseline cannot run every size (it starts one process per robot): say so.
        let (b, ratio) = if b.is_nan() {
            ("n/a".to_string(), "n/a".to_string())
        } else {
            (format!("{b:.0}"), format!("{:.2}", m / b))
        };
        println!(
            "| {n} | {m:.0} | {p50:.1} | {p99:.1} | {ip:.0} | {b} | {ratio} | {:.4} |",
            m / ip
        );
    }
    ExitCode::SUCCESS
}
