//! Chaos: every way a run can be cut short, at random steps, each checked for the same
//! invariants: the documented exit code and a message that names the process (robot or plant)
//! and the step, no process left (`children_of`), no shared-memory or iceoryx2 file of the run
//! left (`iox_files_of`), and a log that `formation export --format csv` reads up to at least
//! the step where the fault was injected.
//!
//! The faults: `kill -9` and `SIGSTOP` of the plant and of a random agent, and SIGHUP, SIGTERM
//! and SIGINT of the orchestrator. The steps and robots come from a seeded generator with a
//! fixed seed, so that a verdict repeats (`FORMATION_CHAOS_SEED=random` explores, and the seed
//! is printed: `FORMATION_CHAOS_SEED=<seed>` repeats a run; `FORMATION_CHAOS_ROUNDS` sets how
//! many times every fault is tried, default 4: 28 runs, about 45 s on 2 cores).

use formation_tests::*;
use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The seed of CI's runs, so that a verdict repeats; `FORMATION_CHAOS_SEED=random` explores.
const CHAOS_SEED: u64 = 0x5eed_c4a0_5000_0016;

/// Robots of chain-10: the leader and 9 followers, one agent process each.
const ROBOTS: usize = 10;

/// SplitMix64: a small seeded generator, so a failing run can be repeated.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

#[derive(Debug, Clone, Copy)]
enum Fault {
    KillPlant,
    KillAgent,
    StopPlant,
    StopAgent,
    Hup,
    Term,
    Int,
}

const FAULTS: [Fault; 7] = [
    Fault::KillPlant,
    Fault::KillAgent,
    Fault::StopPlant,
    Fault::StopAgent,
    Fault::Hup,
    Fault::Term,
    Fault::Int,
];

/// Steps of the log on disk: `(file length - data offset) / record bytes`.
fn logged_steps(log: &Path) -> u64 {
    let Ok(mut f) = std::fs::File::open(log) else {
        return 0;
    };
    let mut head = [0u8; 16];
    if f.read_exact(&mut head).is_err() {
        return 0;
    }
    let data = u64::from_le_bytes(head[8..16].try_into().unwrap());
    let len = f.metadata().map_or(0, |m| m.len());
    len.saturating_sub(data) / (8 + 152 * ROBOTS as u64)
}

/// The plant's pid and the agents' pids in robot order (agents start in robot order).
fn processes(orch: u32) -> (u32, Vec<u32>) {
    let cmdline =
        |p: u32| std::fs::read_to_string(format!("/proc/{p}/cmdline")).unwrap_or_default();
    let mut agents = Vec::new();
    let mut plant = None;
    for p in children_of(orch) {
        let c = cmdline(p);
        let c = c.trim_end_matches('\0');
        if c.ends_with("agent") {
            agents.push(p);
        } else if c.ends_with("plant") {
            plant = Some(p);
        }
    }
    agents.sort_unstable();
    (plant.expect("a plant process"), agents)
}

fn signal(pid: u32, sig: &str) {
    let _ = Command::new("kill").args([sig, &pid.to_string()]).status();
}

/// Starts a long chain-10 run and waits until its log holds `step` steps.
fn start_and_reach(out: &Path, step: u64) -> Child {
    let child = formation()
        .args([
            "run",
            &scenario("chain-10"),
            "--quiet",
            "--no-plots",
            "--duration",
            "3000",
            "--step-deadline-ms",
            "500",
            "--out",
        ])
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start formation");
    let start = Instant::now();
    let log = out.join("log.bin");
    while children_of(child.id()).len() < ROBOTS + 1 || logged_steps(&log) < step {
        if start.elapsed() > Duration::from_mins(1) {
            kill_descendants_of(child.id());
            panic!("the run did not reach step {step} within a minute");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    // Positive control: the run's processes and files are there, so "nothing left" is not vacuous.
    let _ = Seen::now(child.id());
    child
}

/// Waits for every process of the run to be gone and checks that no file of it is left.
fn assert_nothing_left(orch: u32, what: &str) {
    let start = Instant::now();
    while !children_of(orch).is_empty() && start.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        children_of(orch).is_empty(),
        "{what}: processes left: {:?}",
        children_of(orch)
    );
    assert!(
        iox_files_of(orch).is_empty(),
        "{what}: files left: {:?}",
        iox_files_of(orch)
    );
}

#[test]
fn every_fault_at_a_random_step_ends_as_documented_and_leaves_a_readable_log() {
    let seed = std::env::var("FORMATION_CHAOS_SEED")
        .ok()
        .map_or(Some(CHAOS_SEED), |s| {
            (s == "random")
                .then(|| {
                    std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .unwrap()
                        .as_nanos() as u64
                })
                .or_else(|| s.parse().ok())
        })
        .expect("FORMATION_CHAOS_SEED is a number or `random`");
    let rounds: usize = std::env::var("FORMATION_CHAOS_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4);
    eprintln!("chaos seed: {seed} (FORMATION_CHAOS_SEED={seed} repeats this run)");
    let mut rng = Rng(seed);
    let tmp = temp_dir("chaos");
    for round in 0..rounds {
        for fault in FAULTS {
            let step = 1 + rng.below(3000);
            let robot = 1 + rng.below(ROBOTS as u64 - 1) as usize;
            let what =
                format!("seed {seed}, round {round}, {fault:?} at step {step} (robot {robot})");
            eprintln!("chaos: {what}");
            let out = tmp.path().join(format!("r{round}-{fault:?}"));
            let child = start_and_reach(&out, step);
            let orch = child.id();
            let (plant, agents) = processes(orch);
            assert_eq!(agents.len(), ROBOTS, "{what}");
            let (code, says): (i32, Vec<String>) = match fault {
                Fault::KillPlant => {
                    signal(plant, "-9");
                    (
                        1,
                        vec!["plant was killed by signal 9 (SIGKILL) at step".into()],
                    )
                }
                Fault::KillAgent => {
                    signal(agents[robot], "-9");
                    (
                        1,
                        vec![format!(
                            "agent of robot {robot} was killed by signal 9 (SIGKILL) at step"
                        )],
                    )
                }
                Fault::StopPlant => {
                    signal(plant, "-STOP");
                    (1, vec!["the plant made no progress on step".into()])
                }
                Fault::StopAgent => {
                    signal(agents[robot], "-STOP");
                    (
                        1,
                        vec![format!("robot(s) {robot} sent no command for step")],
                    )
                }
                Fault::Hup => {
                    signal(orch, "-HUP");
                    (129, vec!["interrupted by SIGHUP at step".into()])
                }
                Fault::Term => {
                    signal(orch, "-TERM");
                    (143, vec!["interrupted by SIGTERM at step".into()])
                }
                Fault::Int => {
                    signal(orch, "-INT");
                    (130, vec!["interrupted by SIGINT at step".into()])
                }
            };
            let o = wait_with_watchdog(child, Duration::from_secs(30));
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(code), "{what}: stderr: {err}");
            for s in &says {
                assert!(
                    err.contains(s.as_str()),
                    "{what}: {s:?} not in stderr: {err}"
                );
            }
            assert_nothing_left(orch, &what);
            let last = exported_last_step(&out, &what);
            assert!(
                last + 1 >= step,
                "{what}: the log ends at step {last}, before the fault"
            );
        }
    }
}
