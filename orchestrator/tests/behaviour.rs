use agents::Scheme;
use ipc_types::Level;
use orchestrator::run::{RunOptions, run_in_process};
use orchestrator::scenario::{Overrides, resolve};

fn show(name: &str, ov: Overrides) {
    let dir = std::env::temp_dir().join(format!("explore-{}-{name}-{:?}-{:?}", std::process::id(), ov.scheme, ov.level));
    let loaded = resolve(name, &ov).unwrap();
    let r = run_in_process(&loaded, &RunOptions { out: dir.clone(), log_every: 1000, quiet: true, plots: false }, &|| false).unwrap();
    println!("=== {name} {:?} {:?}\n{}", ov.scheme, ov.level, orchestrator::metrics::summary_table(&r.summary));
    for rb in &r.summary.robots { println!("  {} {:?}", rb.id, rb.final_pose); }
    let recs = orchestrator::log::LogReader::open(&dir.join("log.bin")).unwrap().records().unwrap();
    let n = recs.len();
    for rec in &recs[n-2..] { for e in &rec.entries { println!("   step {} m_hat {} i_hat {}", rec.step, e.cmd.m_hat, e.cmd.i_hat); } }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn explore() {
    for name in ["paper-line", "chain-10", "triangle-h0", "circle-triangle", "circle-line", "paper-triangle"] {
        show(name, Overrides::default());
    }
    for name in ["paper-line", "circle-line"] {
        show(name, Overrides { scheme: Some(Scheme::Paper), ..Default::default() });
        show(name, Overrides { scheme: Some(Scheme::Corrected), ..Default::default() });
    }
    for name in ["paper-line", "paper-triangle", "circle-line"] {
        show(name, Overrides { level: Some(Level::Kinematic), ..Default::default() });
    }
}
