//! `formation run`: a run prepared (scenario loaded, options checked), executed and reported.
//! [`prepare`] and [`execute`] are also what Python's `formation.run` calls.

use super::RunArgs;
use crate::process::{ProcessOptions, run_multi_process};
use crate::run::{ProcessError, RunError, RunOptions, run_in_process};
use crate::scenario::{self, Overrides};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

fn overrides(a: &RunArgs) -> Overrides {
    Overrides {
        duration: a.duration,
        dt: a.dt,
        scheme: a.scheme,
        level: a.level,
        seed: a.seed,
        followers: a.followers,
        latency: a.latency.clone(),
        jitter: a.jitter.clone(),
        jitter_dist: a.jitter_dist.clone(),
        loss: a.loss,
        reorder: a.reorder,
        stale: a.stale.clone(),
        events: a.events.clone(),
    }
}

/// The one line that says how the robots are hosted, e.g. "multi-process (2 agent processes of
/// up to 500 robots, auto; the plant on 2 threads)".
fn hosting_line(
    h: crate::process::Hosting,
    placement: crate::process::Placement,
    n: usize,
) -> String {
    let k = h.per_process(n);
    let procs = n.div_ceil(k);
    let how = match h {
        crate::process::Hosting::Auto => "auto",
        crate::process::Hosting::Fixed(_) => "--agents-per-process",
    };
    let threads = placement
        .plant_threads(&crate::process::allowed_cpus(), n)
        .threads;
    let plant = if threads > 1 {
        format!("; the plant on {threads} threads")
    } else {
        String::new()
    };
    if k == 1 {
        format!("multi-process (one agent process per robot, {how}{plant})")
    } else {
        format!("multi-process ({procs} agent processes of up to {k} robots, {how}{plant})")
    }
}

/// A warning when the requested hosting starts far more processes than `auto` would, on this
/// machine's CPUs (each extra process costs a context switch per step).
fn hosting_warning(h: crate::process::Hosting, n: usize) -> Option<String> {
    use crate::process::Hosting;
    let asked = n.div_ceil(h.per_process(n));
    let auto = n.div_ceil(Hosting::Auto.per_process(n));
    (matches!(h, Hosting::Fixed(_)) && asked >= 4 * auto && asked > 64).then(|| {
        format!(
            "{asked} agent processes for {n} robots on {} CPUs will be far slower than the {auto} \
             that --agents-per-process auto (the default) starts",
            crate::process::allowed_cpus().len()
        )
    })
}

/// Exit code of a run whose state or command diverged (the program worked, the controller did
/// not): the run stops at that step, summary.json says where.
pub const EXIT_DIVERGED: u8 = 3;

/// With `--json`, prints the run's summary.json on stdout.
fn print_json(a: &RunArgs, out: &std::path::Path) {
    if a.json {
        match std::fs::read_to_string(out.join("summary.json")) {
            Ok(s) => print!("{s}"),
            Err(e) => eprintln!("warning: cannot read summary.json: {e}"),
        }
    }
}

/// Exit code of a run that was stopped with Ctrl-C (128 + SIGINT); SIGTERM gives 143, SIGHUP 129.
pub const EXIT_INTERRUPTED: u8 = 130;

/// Whether the run fits the machine ([`crate::run::limits::check`]) and its folder is free for
/// it: the default folder (runs/<scenario>) is the run's own, so an earlier run there is
/// replaced; another `--out` holding a run is refused unless `--overwrite`.
fn check_room(a: &RunArgs, loaded: &scenario::Loaded, out: &std::path::Path) -> Result<(), String> {
    let n = loaded.spec.robots();
    let agent_processes = (!a.in_process).then(|| n.div_ceil(a.agents_per_process.per_process(n)));
    crate::run::limits::check(&loaded.spec, out, a.log_every, agent_processes)
        .map_err(|e| e.to_string())?;
    crate::run::make_room(out, a.overwrite || a.out.is_none())
}

/// Why a run did not start or did not finish.
#[derive(Debug, thiserror::Error)]
pub enum Failure {
    /// The scenario or an override is invalid (exit 2).
    #[error(transparent)]
    Scenario(#[from] scenario::ScenarioError),
    /// The options do not fit the scenario, the machine or the folder (exit 2).
    #[error("{0}")]
    Refused(String),
    /// The run failed, or was interrupted.
    #[error(transparent)]
    Run(#[from] RunError),
}

/// A run checked and ready to start: nothing has run yet, the folder is free.
pub struct Prepared {
    /// The scenario with the overrides applied.
    pub loaded: scenario::Loaded,
    /// How the run is carried out.
    pub opts: RunOptions,
    remote: Option<crate::process::remote::RemotePlan>,
    view: Option<crate::live_view::LiveView>,
}

/// Loads the scenario (`text` is its TOML, with `a.scenario` as its label; otherwise
/// `a.scenario` names a shipped scenario or a file), applies the options and checks the run
/// against the machine and its folder. Starts nothing but the live view's server.
pub fn prepare(a: &RunArgs, text: Option<&str>) -> Result<Prepared, Failure> {
    let loaded = match text {
        Some(t) => scenario::load_str(&a.scenario, t, &overrides(a))?,
        None => scenario::resolve(&a.scenario, &overrides(a))?,
    };
    let mut opts = RunOptions {
        out: a
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(&loaded.spec.name)),
        log_every: a.log_every,
        quiet: a.quiet,
        plots: !a.no_plots,
        realtime: a.realtime,
        view: None,
        priority: "normal",
    };
    let n = loaded.spec.robots();
    let remote = crate::process::remote::plan(&a.remote, n, &a.live.external)
        .map_err(|e| Failure::Refused(e.to_string()))?;
    check_room(a, &loaded, &opts.out).map_err(Failure::Refused)?;
    let view = crate::live_view::for_run(&a.foxglove, &loaded, a.log_every)
        .map_err(|e| Failure::Refused(e.to_string()))?;
    opts.view = view.as_ref().map(crate::live_view::LiveView::snapshot);
    Ok(Prepared {
        loaded,
        opts,
        remote,
        view,
    })
}

/// Carries out a prepared run, in this process or with the plant and agent processes; `stop`
/// is polled for a stop request.
pub fn execute(
    a: &RunArgs,
    p: Prepared,
    stop: &dyn Fn() -> bool,
) -> Result<crate::run::RunReport, RunError> {
    let result = if a.in_process {
        run_in_process(&p.loaded, &p.opts, stop)
    } else {
        let popts = ProcessOptions {
            bin_dir: None,
            step_deadline: Duration::from_millis(a.step_deadline_ms),
            agents_per_process: a.agents_per_process,
            placement: a.placement,
            spin_us: a.spin_us,
            wake: a.wake,
            live: a.live.clone(),
            remote: p.remote,
            ..ProcessOptions::default()
        };
        run_multi_process(&p.loaded, &p.opts, &popts, stop)
    };
    if let Some(v) = p.view {
        v.finish();
    }
    result
}

/// `formation run`: prepare, say what runs, execute, report.
pub(super) fn run(a: &RunArgs) -> ExitCode {
    let mut p = match prepare(a, None) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    match crate::run::priority::apply(a.priority, a.realtime.is_some()) {
        Ok((what, warning)) => {
            if let Some(w) = warning {
                eprintln!("warning: {w}");
            }
            p.opts.priority = what;
        }
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    }
    if let Err(e) = crate::run::signals::install() {
        eprintln!("warning: signal handlers not installed: {e}");
    }
    let stop = || {
        crate::run::signals::suspend_if_asked();
        crate::run::signals::stop_signal().is_some()
    };
    announce(a, &p);
    let out = p.opts.out.clone();
    let spec = p.loaded.spec.clone();
    let mut result = execute(a, p, &stop);
    if let Ok(r) = &mut result
        && let Err(e) = draw(r, &spec, a.figure_size)
    {
        eprintln!("error: plots: {e}");
        return ExitCode::FAILURE;
    }
    report(a, spec.steps, &out, result)
}

/// Draws a finished run's figures into its folder from the traces it handed back (none when
/// the run was asked for no plots), adding them to its files and their time to `figures`. A
/// diverged run's figures show it up to the step it diverged.
pub fn draw(
    r: &mut crate::run::RunReport,
    spec: &crate::spec::RunSpec,
    size: crate::plot::FigureSize,
) -> Result<(), crate::plot::run::PlotError> {
    let Some(tap) = r.traces.take() else {
        return Ok(());
    };
    let drawing = std::time::Instant::now();
    let files = crate::plot::run::draw_plots(&r.out, spec, tap, Some(&r.summary), size)?;
    r.files.extend(files);
    r.figures = Some(drawing.elapsed());
    Ok(())
}

/// The lines a run prints before it starts: what runs where.
fn announce(a: &RunArgs, p: &Prepared) {
    let spec = &p.loaded.spec;
    if !a.in_process
        && let Some(w) = hosting_warning(a.agents_per_process, spec.robots())
    {
        eprintln!("warning: {w}");
    }
    if a.quiet {
        return;
    }
    eprintln!(
        "{}: {} robots, {} steps of {} s ({} s), {}, into {}",
        spec.name,
        spec.robots(),
        spec.steps,
        spec.dt,
        spec.duration(),
        if a.in_process {
            "in-process".to_string()
        } else {
            hosting_line(a.agents_per_process, a.placement, spec.robots())
        },
        p.opts.out.display()
    );
    if let Some(r) = &p.remote {
        for h in &r.hosts {
            let ids: Vec<String> = h.robots.iter().map(ToString::to_string).collect();
            eprintln!("robot(s) {} on {} ({})", ids.join(", "), h.name, h.endpoint);
        }
    }
}

/// Says how the run ended and gives its exit code (the table in the README).
fn report(
    a: &RunArgs,
    steps: u64,
    out: &std::path::Path,
    result: Result<crate::run::RunReport, RunError>,
) -> ExitCode {
    match result {
        Ok(r) if r.diverged.is_some() => {
            let d = r.diverged.as_ref().expect("checked");
            eprintln!(
                "diverged: {d}; the run stopped there (the log holds steps 0 to {}); summary.json \
                 and the plots in {} show it up to that step",
                d.step,
                r.out.display()
            );
            print_json(a, &r.out);
            ExitCode::from(EXIT_DIVERGED)
        }
        Ok(r) => {
            if !a.quiet {
                let sps = steps as f64 / r.wall.as_secs_f64().max(1e-9);
                let figures = r
                    .figures
                    .map(|d| format!(", figures in {:.2} s", d.as_secs_f64()))
                    .unwrap_or_default();
                eprintln!(
                    "{} steps in {:.2} s ({:.0} steps/s){figures}; wrote {}",
                    steps,
                    r.wall.as_secs_f64(),
                    sps,
                    r.out.display()
                );
            }
            print_json(a, &r.out);
            ExitCode::SUCCESS
        }
        Err(e @ RunError::Interrupted { signal, .. }) => {
            eprintln!("{e} (in {})", out.display());
            ExitCode::from(signal.map_or(EXIT_INTERRUPTED, |s| 128 + s as u8))
        }
        Err(e @ RunError::Process(ProcessError::Live(_) | ProcessError::OpenFiles { .. })) => {
            // Bad --external or --iox-prefix use, or a layout the open-file limit refuses:
            // found before any process started.
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
