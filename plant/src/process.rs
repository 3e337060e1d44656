//! The plant process: moves data between iceoryx2 and [`Plant`]; nothing else.
//!
//! One step k, as the plant sees it (ARCHITECTURE.md has the whole protocol):
//! 1. publish the states of step k on `formation/states` and notify its event;
//! 2. collect one command of step k per robot from `formation/commands`, waking on its event
//!    (every wait timed; after a stall period without progress, publish a [`Stall`] report);
//! 3. publish step k's log record (states and commands) on `formation/log`;
//! 4. integrate from k to k+1 with the commands held.
//!
//! After the last step's states it waits for its standard input to close: the orchestrator closes
//! it once it has read the whole log, so no sample is lost with the publisher.

use crate::failures::Failures;
use crate::pacing::Pacer;
use crate::senders::{Authority, Origin, Senders};
use crate::split::SplitPlant;
use crate::{Plant, PlantConfig};
use anyhow::{Context, Result, bail};
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use ipc_types::LogEntry;
use ipc_types::agents_to_plant::Command;
use ipc_types::doorbell::Doorbell;
use ipc_types::iox::{self, Services};
use ipc_types::plant_to_agents::{RobotState, StatesHeader};
use ipc_types::plant_to_orchestrator::{LogHeader, Stall};
use serde::{Deserialize, Serialize};
use std::io::BufRead;
use std::time::{Duration, Instant};

/// What the orchestrator sends the plant process on its standard input (one JSON line).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlantJob {
    /// The run's iceoryx2 prefix.
    pub prefix: String,
    /// The plant.
    pub plant: PlantConfig,
    /// Steps to run.
    pub steps: u64,
    /// Agent processes that will connect.
    pub agent_processes: usize,
    /// Wait this long for commands before publishing a stall report [ms].
    pub stall_ms: u64,
    /// Give up when the agents have not all connected after this long [ms].
    pub connect_timeout_ms: u64,
    /// Before blocking on the event, poll for commands this long, yielding the CPU between polls
    /// [us] (0: block at once).
    #[serde(default)]
    pub spin_us: u64,
    /// With the doorbell: how many agent processes are pinned to the plant's CPU, and how long
    /// to poll without yielding once they are done [us] ([`Doorbell::wait_commands_hot`]);
    /// `None`: always yield while polling.
    #[serde(default)]
    pub hot: Option<(u32, u64)>,
    /// The inherited descriptor of the run's [`Doorbell`]: when set, the lockstep wakes through
    /// its futex words instead of iceoryx2 events.
    #[serde(default)]
    pub doorbell_fd: Option<i32>,
    /// When set, time every step (wall clock, for benchmarks only; never logged) and write
    /// [`StepTiming`] as JSON to this file at the end.
    pub timing_path: Option<String>,
    /// When set, pace the steps to the wall clock at this real-time factor
    /// ([`crate::pacing::Pacer`]) and write the [`crate::pacing::Pacing`] report as JSON to
    /// `pacing_path` at the end.
    #[serde(default)]
    pub realtime: Option<f64>,
    /// Where the pacing report goes (with `realtime`).
    #[serde(default)]
    pub pacing_path: Option<String>,
    /// Threads that step the robots ([`crate::split::SplitPlant`]): 2 splits the plant in two
    /// parts stepped at once (`split::HEAD_SHARE_PERCENT` on the main thread); 1 (the default)
    /// steps every robot on the main thread.
    #[serde(default = "one")]
    pub threads: usize,
    /// The CPU of the second thread, if pinned.
    #[serde(default)]
    pub worker_cpu: Option<usize>,
    /// Robots driven from outside (`--external`): only outside processes may command them,
    /// each robot one publisher for the whole run ([`crate::senders`]).
    #[serde(default)]
    pub external: Vec<u32>,
    /// Planned failures `(robot, step)`: from its step the robot's command is
    /// [`Command::stopped`], applied here, and no process sends one ([`crate::failures`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failures: Vec<(u32, u64)>,
}

fn one() -> usize {
    1
}

/// Wall-clock timing of the plant's stepping loop, written for `formation bench`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct StepTiming {
    /// Steps per second over the whole loop.
    pub steps_per_s: f64,
    /// Median duration of one step [us].
    pub p50_us: f64,
    /// 99th percentile of one step [us].
    pub p99_us: f64,
}

/// Entry point of the `plant` binary: reads the job from standard input and runs it.
pub fn main() -> std::process::ExitCode {
    iox::start_child();
    match read_job().and_then(|j| run(&j)) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn read_job() -> Result<PlantJob> {
    serde_json::from_str(&read_line("the job")?).context("parse the job")
}

/// One line of standard input (the job, then the [`Senders`] once they are started).
fn read_line(what: &str) -> Result<String> {
    let mut line = String::new();
    std::io::stdin()
        .lock()
        .read_line(&mut line)
        .with_context(|| format!("read {what} from standard input"))?;
    Ok(line)
}

/// The run's own command publishers, which the orchestrator writes on standard input once it
/// has started them.
fn read_senders() -> Result<Senders> {
    serde_json::from_str(&read_line("the command senders")?).context("parse the command senders")
}

/// The plant's ports on the run's services.
struct Ports {
    states_pub: Publisher<ipc::Service, [RobotState], StatesHeader>,
    states_ntf: Notifier<ipc::Service>,
    cmd_sub: Subscriber<ipc::Service, [Command], ()>,
    cmd_lst: Listener<ipc::Service>,
    log_pub: Publisher<ipc::Service, [LogEntry], LogHeader>,
    stall_pub: Publisher<ipc::Service, Stall, ()>,
}

impl Ports {
    /// Opens every port of the plant on `sv` for `n` robots.
    fn open(sv: &Services, n: usize) -> Result<Self> {
        Ok(Self {
            states_pub: sv
                .states
                .publisher_builder()
                .initial_max_slice_len(n)
                .create()
                .map_err(iox::err("states publisher"))?,
            states_ntf: sv
                .states_ev
                .notifier_builder()
                .create()
                .map_err(iox::err("states notifier"))?,
            cmd_sub: sv
                .commands
                .subscriber_builder()
                .buffer_size(sv.commands.static_config().subscriber_max_buffer_size())
                .create()
                .map_err(iox::err("commands subscriber"))?,
            cmd_lst: sv
                .commands_ev
                .listener_builder()
                .create()
                .map_err(iox::err("commands listener"))?,
            log_pub: sv
                .log
                .publisher_builder()
                .initial_max_slice_len(n)
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                .create()
                .map_err(iox::err("log publisher"))?,
            stall_pub: sv
                .stall
                .publisher_builder()
                .create()
                .map_err(iox::err("stall publisher"))?,
        })
    }
}

/// Waits until every agent process is connected (before step 0, or its first states are lost).
fn wait_for_agents(sv: &Services, node: &Node<ipc::Service>, job: &PlantJob) -> Result<()> {
    let p = job.agent_processes;
    let t0 = Instant::now();
    while sv.agents_connected() < p {
        if t0.elapsed() > Duration::from_millis(job.connect_timeout_ms) {
            bail!(
                "only {} of {p} agent processes connected within {} ms",
                sv.agents_connected(),
                job.connect_timeout_ms
            );
        }
        if node.wait(Duration::from_millis(1)).is_err() {
            bail!("terminated while waiting for the agents");
        }
    }
    Ok(())
}

/// Writes the step timing (`job.timing_path`, benchmarks) and the pacing report
/// (`job.pacing_path`) of a loop that started at `loop_start`.
fn write_reports(
    job: &PlantJob,
    times: &mut [u32],
    pacer: Option<&crate::pacing::Pacer>,
    loop_start: Instant,
) -> Result<()> {
    if let Some(path) = &job.timing_path {
        let total = loop_start.elapsed().as_secs_f64();
        times.sort_unstable();
        let q = |f: f64| f64::from(times[((times.len() - 1) as f64 * f) as usize]) / 1e3;
        let t = StepTiming {
            steps_per_s: job.steps as f64 / total,
            p50_us: q(0.5),
            p99_us: q(0.99),
        };
        std::fs::write(path, serde_json::to_string(&t)?).context("write the timing file")?;
    }
    if let (Some(p), Some(path)) = (pacer, &job.pacing_path) {
        let report = p.report(loop_start.elapsed());
        std::fs::write(path, serde_json::to_string(&report)?).context("write the pacing file")?;
    }
    Ok(())
}

/// Runs the plant's side of the lockstep for a whole run.
pub fn run(job: &PlantJob) -> Result<()> {
    let cfg = iox::config(&job.prefix)?;
    let node = iox::node(&cfg, "plant")?;
    let sv = Services::open(&node)?;
    let n = job.plant.initial.len();
    let Ports {
        states_pub,
        states_ntf,
        cmd_sub,
        cmd_lst,
        log_pub,
        stall_pub,
    } = Ports::open(&sv, n)?;
    let mut auth = Authority::new(n, &read_senders()?, &job.external);
    wait_for_agents(&sv, &node, job)?;

    let bell = job
        .doorbell_fd
        .map(|fd| Doorbell::inherit(fd, &job.prefix))
        .transpose()?;
    let terminated = || node.wait(Duration::ZERO).is_err();
    let ws = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(iox::err("waitset"))?;
    let _guard = ws
        .attach_notification(&cmd_lst)
        .map_err(iox::err("attach the commands listener"))?;
    let mut plant = SplitPlant::new(
        Plant::new(&job.plant)?,
        job.threads,
        job.worker_cpu,
        job.spin_us,
    )?;
    let mut cmds = vec![Command::default(); n];
    let mut got = vec![u64::MAX; n];
    let mut failures = Failures::new(&job.failures);
    let stall = Duration::from_millis(job.stall_ms.max(1));
    let mut times = step_times(job);
    let loop_start = Instant::now();
    let mut t_prev = loop_start;
    let mut pacer = job.realtime.map(|f| Pacer::new(job.plant.dt, f, job.steps));
    for k in 0..=job.steps {
        let last = k == job.steps;
        if let Some(p) = &mut pacer {
            std::thread::sleep(p.ready(k, loop_start.elapsed()));
        }
        let wake = StatesWake {
            bell: bell.as_ref(),
            ev: &sv.states_ev,
            ntf: &states_ntf,
            agent_processes: job.agent_processes,
        };
        // An outside process may send more than it should: whatever came after step k - 1's
        // commands and before step k's states is refused now, not taken for step k.
        if k > 0 && bell.is_none() {
            fence(k - 1, &cmd_sub, &mut auth, &got)?;
        }
        publish_states(&states_pub, &wake, k, last, plant.parts())?;
        if last {
            for (i, c) in cmds.iter_mut().enumerate() {
                *c = Command::idle(k, i as u32);
            }
            publish_log(&log_pub, k, plant.parts(), &cmds)?;
        } else {
            let wake = match &bell {
                Some(b) => Wake::Doorbell {
                    bell: b,
                    processes: job.agent_processes as u32,
                    hot: job.hot,
                    terminated: &terminated,
                },
                None => Wake::Events {
                    lst: &cmd_lst,
                    ws: &ws,
                },
            };
            let stopped = failures.fill(k, &mut cmds, &mut got);
            collect(
                k,
                stopped,
                &cmd_sub,
                &mut auth,
                &wake,
                &stall_pub,
                stall,
                job.spin_us,
                &mut cmds,
                &mut got,
            )?;
            // Step k's record goes out while the second thread (if any) integrates its part.
            let mut logged = Ok(());
            plant.step_with(&cmds, |head, tail| {
                logged = publish_log(&log_pub, k, (head, tail), &cmds);
            })?;
            logged?;
        }
        if job.timing_path.is_some() {
            time_step(&mut times, &mut t_prev);
        }
    }
    write_reports(job, &mut times, pacer.as_ref(), loop_start)?;
    // Wait until the orchestrator has read the log and closes our standard input.
    let mut rest = Vec::new();
    let _ = std::io::Read::read_to_end(&mut std::io::stdin(), &mut rest);
    Ok(())
}

/// Publishes step `k`'s log record: the states of step k (the plant's two parts, in robot order)
/// and the commands computed from them.
#[inline]
fn publish_log(
    log_pub: &Publisher<ipc::Service, [LogEntry], LogHeader>,
    k: u64,
    (head, tail): (&[RobotState], &[RobotState]),
    cmds: &[Command],
) -> Result<()> {
    let n = head.len() + tail.len();
    let mut rec = log_pub.loan_slice_uninit(n).map_err(iox::err("loan log"))?;
    *rec.user_header_mut() = LogHeader {
        step: k,
        robots: n as u64,
    };
    let rec = rec.write_from_fn(|i| LogEntry {
        state: state_at(head, tail, i),
        cmd: cmds[i],
    });
    rec.send().map_err(iox::err("send log"))?;
    Ok(())
}

/// Robot `i`'s state from the plant's two parts.
#[inline]
fn state_at(head: &[RobotState], tail: &[RobotState], i: usize) -> RobotState {
    if i < head.len() {
        head[i]
    } else {
        tail[i - head.len()]
    }
}

/// How the agents (and taps) learn of new states: the doorbell, else the states event.
struct StatesWake<'a> {
    bell: Option<&'a Doorbell>,
    ev: &'a iox::EventService,
    ntf: &'a Notifier<ipc::Service>,
    agent_processes: usize,
}

/// Publishes the states of step `k` (`last`: the run's last step) and wakes their readers.
#[inline]
fn publish_states(
    states_pub: &Publisher<ipc::Service, [RobotState], StatesHeader>,
    wake: &StatesWake<'_>,
    k: u64,
    last: bool,
    (head, tail): (&[RobotState], &[RobotState]),
) -> Result<()> {
    let n = head.len() + tail.len();
    let mut sample = states_pub
        .loan_slice_uninit(n)
        .map_err(iox::err("loan states"))?;
    *sample.user_header_mut() = StatesHeader {
        step: k,
        robots: n as u64,
        last: u64::from(last),
    };
    let sample = sample.write_from_fn(|i| state_at(head, tail, i));
    sample.send().map_err(iox::err("send states"))?;
    match wake.bell {
        Some(b) => {
            b.ring_states();
            notify_taps(wake.ev, wake.ntf, wake.agent_processes);
        }
        None => {
            wake.ntf.notify().map_err(iox::err("notify states"))?;
        }
    }
    Ok(())
}

/// With the doorbell, wakes outside readers (taps, which cannot map the doorbell) through the
/// states event, but only while one is attached: every agent process holds one listener of the
/// event, so more than `agent_processes` listeners means a tap. Without a tap this costs one read
/// of a counter in shared memory per step; with one, a notification that never blocks (a tap
/// that does not drain its listener is sent nothing more until it does), and a failure only
/// concerns the tap, so it is ignored.
fn notify_taps(
    ev: &iox::EventService,
    ntf: &iceoryx2::port::notifier::Notifier<ipc::Service>,
    agent_processes: usize,
) {
    if ev.dynamic_config().number_of_listeners() > agent_processes {
        let _ = ntf.notify();
    }
}

/// How the plant learns that commands are published.
enum Wake<'a> {
    /// iceoryx2 events, waited on in a `WaitSet`.
    Events {
        lst: &'a iceoryx2::port::listener::Listener<ipc::Service>,
        ws: &'a iceoryx2::waitset::WaitSet<ipc::Service>,
    },
    /// The run's futex doorbell.
    Doorbell {
        bell: &'a Doorbell,
        processes: u32,
        /// Agent processes beside the plant and the unyielding poll once they are done [us].
        hot: Option<(u32, u64)>,
        terminated: &'a dyn Fn() -> bool,
    },
}

/// Who sent a sample of commands: its process and publisher.
#[inline]
fn origin(s: &iceoryx2::sample::Sample<ipc::Service, [Command], ()>) -> Origin {
    use iceoryx2::service::header::payload_header::PayloadHeader;
    let h = s.header();
    Origin {
        pid: h
            .node_id()
            .pid::<ipc::Service>()
            .map_or(0, |p| p.value() as u32),
        publisher: h.publisher_id().value(),
    }
}

/// Pushes the wall time since `t_prev` [ns, at most u32::MAX] and moves `t_prev` to now.
fn time_step(times: &mut Vec<u32>, t_prev: &mut Instant) {
    let now = Instant::now();
    times.push((now - *t_prev).as_nanos().min(u128::from(u32::MAX)) as u32);
    *t_prev = now;
}

/// Room for every step's wall time when the job asks for them (`timing_path`), none otherwise.
fn step_times(job: &PlantJob) -> Vec<u32> {
    Vec::with_capacity(if job.timing_path.is_some() {
        job.steps as usize + 1
    } else {
        0
    })
}

/// Refuses every command that is waiting once step `k` is complete, before the states of step
/// k + 1 go out: each is another step's, a second one, or not its sender's robot.
fn fence(
    k: u64,
    sub: &iceoryx2::port::subscriber::Subscriber<ipc::Service, [Command], ()>,
    auth: &mut Authority,
    got: &[u64],
) -> Result<()> {
    while let Some(s) = sub.receive().map_err(iox::err("receive commands"))? {
        let who = auth.sender(origin(&s));
        if let Some(c) = s.payload().first() {
            auth.check(k, who, c, got).map_err(anyhow::Error::msg)?;
            bail!(
                "a command of robot {} for step {k} came after that step was complete",
                c.robot
            );
        }
    }
    Ok(())
}

/// Collects one command of step `k` per robot into `cmds`, of which `stopped` (planned
/// failures) are there already.
fn collect(
    k: u64,
    stopped: usize,
    sub: &iceoryx2::port::subscriber::Subscriber<ipc::Service, [Command], ()>,
    auth: &mut Authority,
    wake: &Wake<'_>,
    stall_pub: &iceoryx2::port::publisher::Publisher<ipc::Service, Stall, ()>,
    stall: Duration,
    spin_us: u64,
    cmds: &mut [Command],
    got: &mut [u64],
) -> Result<()> {
    let n = cmds.len();
    let mut count = stopped;
    let mut since = Instant::now();
    loop {
        // Read before the drain: every process increments the word after it published, so once
        // all have, every command of the step is visible to the drain that follows.
        let done = match *wake {
            Wake::Doorbell {
                bell, processes, ..
            } => bell.commands() >= processes,
            Wake::Events { .. } => false,
        };
        // With the doorbell, take the commands once, when all are published: each receive scans
        // every publisher's queue, so draining while they trickle in costs O(M^2) per step. A
        // stall report needs to know who is missing, so it drains too.
        // Once every process is done the step ends below (taken, or an error), so no report is
        // due and the clock is not read.
        let report_due = !done && since.elapsed() >= stall;
        let drain = done || report_due || matches!(wake, Wake::Events { .. });
        while drain && let Some(s) = sub.receive().map_err(iox::err("receive commands"))? {
            let who = auth.sender(origin(&s));
            for c in s.payload() {
                auth.check(k, who, c, got).map_err(anyhow::Error::msg)?;
                let r = c.robot as usize;
                got[r] = k;
                cmds[r] = *c;
                count += 1;
            }
        }
        let wait = stall.min(Duration::from_millis(10));
        match *wake {
            Wake::Doorbell {
                bell,
                processes,
                hot,
                terminated,
            } => {
                if done && count == n {
                    bell.reset_commands();
                    return Ok(());
                }
                if done {
                    bail!(
                        "every agent process is done with step {k} but {} of {n} commands are \
                         missing",
                        n - count
                    );
                }
                let ok = match hot {
                    Some((beside, hot_us)) => {
                        bell.wait_commands_hot(processes, beside, hot_us, spin_us, wait)
                    }
                    None => bell.wait_commands(processes, spin_us, wait),
                };
                if !ok && terminated() {
                    bail!("terminated at step {k}");
                }
            }
            Wake::Events { lst, ws } => {
                if count == n {
                    return Ok(());
                }
                if spin_us > 0 && iox::spin_until(spin_us, || sub.has_samples().unwrap_or(true)) {
                    continue;
                }
                // Drain every pending notification; the subscriber is checked again after each
                // wake. Short waits: a lost notification (seen rarely in the WaitSet path) costs
                // at most 10 ms; the stall report below still comes once per stall period.
                match ws.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, wait)
                {
                    Ok(WaitSetRunResult::TerminationRequest) => bail!("terminated at step {k}"),
                    Ok(_) => {}
                    Err(e) => return Err(iox::err("wait for commands")(e).into()),
                }
                match lst.try_wait(|_| {}) {
                    Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                    Err(e) => return Err(iox::err("drain the commands listener")(e).into()),
                }
            }
        }
        if report_due {
            since = Instant::now();
            let mut report = Stall {
                step: k,
                missing: (n - count) as u64,
                robots: [u32::MAX; 16],
            };
            for (slot, (i, _)) in report
                .robots
                .iter_mut()
                .zip(got.iter().enumerate().filter(|(_, g)| **g != k))
            {
                *slot = i as u32;
            }
            stall_pub
                .send_copy(report)
                .map_err(iox::err("send stall report"))?;
        }
    }
}
