//! The agent process: moves data between iceoryx2 and one or more [`Agent`]s; nothing else.
//!
//! Per step: wake on the `formation/states` event, drain it, take the newest states sample, run
//! every hosted controller on it ([`Agent::step`] reads only its own and its parent's entry),
//! publish one command per hosted robot on `formation/commands`, and notify the plant once.
//! Every wait is timed, so a lost notification costs at most one wait period.

use crate::{Agent, AgentConfig};
use anyhow::{Context, Result, bail};
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use ipc_types::doorbell::Doorbell;
use ipc_types::iox::{self, Services};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// What the orchestrator sends an agent process on its standard input (JSON).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AgentJob {
    /// The run's iceoryx2 prefix.
    pub prefix: String,
    /// Index of this agent process.
    pub process: usize,
    /// The controllers this process hosts.
    pub robots: Vec<AgentConfig>,
    /// Robots in the run.
    pub n_robots: usize,
    /// Before blocking on the event, poll the subscriber this long, yielding the CPU between
    /// polls [us] (0: block at once).
    #[serde(default)]
    pub spin_us: u64,
    /// The inherited descriptor of the run's [`Doorbell`]: when set, the lockstep wakes through
    /// its futex words instead of iceoryx2 events.
    #[serde(default)]
    pub doorbell_fd: Option<i32>,
    /// Agent processes in the run (the last of them to finish a step wakes the plant).
    #[serde(default)]
    pub agent_processes: usize,
    /// This process is pinned to the plant's CPU: it says so when done with a step
    /// ([`Doorbell::commands_done_beside`]).
    #[serde(default)]
    pub beside_plant: bool,
}

/// The hosted controllers still running: a planned failure ([`crate::schedule::Change::Fail`])
/// takes its robot out from its step on, so the process sends no command for it.
struct Live {
    /// Indices into the job's robots of the controllers still running.
    robots: Vec<usize>,
    /// Each hosted robot's failure step (`u64::MAX`: none).
    fails: Vec<u64>,
    /// The earliest failure still to come.
    next_fail: u64,
}

impl Live {
    fn new(job: &AgentJob) -> Self {
        let fails = crate::schedule::fail_steps(&job.robots);
        let mut live = Self {
            robots: (0..fails.len()).collect(),
            next_fail: 0,
            fails,
        };
        live.at(0);
        live
    }

    /// Takes out the robots failed at or before step `k`.
    #[inline]
    fn at(&mut self, k: u64) {
        if k < self.next_fail {
            return;
        }
        let fails = &self.fails;
        self.robots.retain(|&i| fails[i] > k);
        self.next_fail = self
            .robots
            .iter()
            .map(|&i| fails[i])
            .min()
            .unwrap_or(u64::MAX);
    }
}

/// Upper bound on one wait: a lost notification (seen rarely in the WaitSet path) is recovered
/// after this long.
const WAIT: Duration = Duration::from_millis(10);

/// Entry point of the `agent` binary: reads the job from standard input and runs it.
pub fn main() -> std::process::ExitCode {
    iox::start_child();
    let job = std::io::read_to_string(std::io::stdin())
        .context("read the job from standard input")
        .and_then(|s| serde_json::from_str::<AgentJob>(&s).context("parse the job"));
    match job.and_then(|j| run(&j)) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("agent: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Runs the agents' side of the lockstep until the plant publishes the last step.
pub fn run(job: &AgentJob) -> Result<()> {
    let cfg = iox::config(&job.prefix)?;
    let node = iox::node(&cfg, &format!("agent-{}", job.process))?;
    let sv = Services::open(&node)?;
    let mut agents = job
        .robots
        .iter()
        .map(Agent::new)
        .collect::<Result<Vec<_>, _>>()?;
    let iox::AgentPorts {
        states: sub,
        states_lst: lst,
        commands: publ,
        commands_ntf: ntf,
    } = iox::AgentPorts::open(&sv, agents.len())?;
    // A WaitSet (epoll) wait costs fewer system calls than a timed wait on the listener.
    let ws = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(iox::err("waitset"))?;
    let _guard = ws
        .attach_notification(&lst)
        .map_err(iox::err("attach the states listener"))?;
    let bell = job
        .doorbell_fd
        .map(|fd| Doorbell::inherit(fd, &job.prefix))
        .transpose()?;
    let processes = job.agent_processes.max(1) as u32;
    let mut live = Live::new(job);
    let mut next = 0u64;
    loop {
        // Read before the drain, so a ring between the drain and the wait is not slept through.
        let seen = bell.as_ref().map(Doorbell::states);
        while let Some(s) = sub.receive().map_err(iox::err("receive states"))? {
            let h = *s.user_header();
            if h.step < next {
                continue;
            }
            if h.step > next {
                bail!("missed steps {next}..{}", h.step);
            }
            if h.last != 0 {
                return Ok(());
            }
            let states = s.payload();
            if states.len() != job.n_robots {
                bail!(
                    "states of {} robots, expected {}",
                    states.len(),
                    job.n_robots
                );
            }
            live.at(h.step);
            if live.robots.is_empty() {
                // Every robot of this process has failed (planned): it sends nothing more and
                // waits for the orchestrator's SIGKILL (or, failing that, the last step). On a
                // `formation host`, which kills no process and counts every one on its doorbell
                // (a run on one machine rings none here: its processes with departures wake
                // with iceoryx2 events), it still says it is done with each step.
                if let Some(b) = &bell {
                    b.commands_done(processes);
                }
                next = h.step + 1;
                continue;
            }
            let out = publ
                .loan_slice_uninit(live.robots.len())
                .map_err(iox::err("loan commands"))?;
            let out = out.write_from_fn(|i| agents[live.robots[i]].step(h.step, states));
            out.send().map_err(iox::err("send commands"))?;
            match &bell {
                Some(b) if job.beside_plant => b.commands_done_beside(processes),
                Some(b) => b.commands_done(processes),
                None => {
                    ntf.notify().map_err(iox::err("notify commands"))?;
                }
            }
            next = h.step + 1;
            if bell.is_some() {
                // One sample per ring: no second (empty) receive on the per-step path.
                break;
            }
        }
        // No polling before step 0: while the orchestrator is still starting the others, a
        // polling agent only takes the CPU from them (N = 200: 1.0 million sched_yield calls in
        // a 1.5 s start-up).
        let spin_us = if next == 0 { 0 } else { job.spin_us };
        if let (Some(b), Some(seen)) = (&bell, seen) {
            if !b.wait_states(seen, spin_us, WAIT) && node.wait(Duration::ZERO).is_err() {
                bail!("terminated at step {next}");
            }
            continue;
        }
        if spin_us > 0 && iox::spin_until(spin_us, || sub.has_samples().unwrap_or(true)) {
            continue;
        }
        // A signal (a debugger attaching, SIGSTOP/SIGCONT) interrupts the wait harmlessly; the
        // orchestrator ends agents with SIGKILL. After every wake, drain the listener: the
        // subscriber is checked again at the top of the loop.
        match ws.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, WAIT) {
            Ok(WaitSetRunResult::TerminationRequest) => bail!("terminated at step {next}"),
            Ok(_) => {}
            Err(e) => bail!("waiting for step {next}: {e:?}"),
        }
        match lst.try_wait(|_| {}) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
            Err(e) => bail!("draining the states listener: {e:?}"),
        }
    }
}
