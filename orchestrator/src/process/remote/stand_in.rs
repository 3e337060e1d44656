//! On a `formation host`: the robots placed there run in agent processes of their own, and the
//! host stands in for the plant towards them.
//!
//! The agent processes are the very ones of a run on one machine (the `agent` binary beside
//! `formation`, or `formation __agent`), with the same job, the same iceoryx2 services and the
//! same futex doorbell, under a prefix of the host's own (`fm_<host pid>_<seq>_`): one agent
//! process per CPU of the host (fewer when fewer robots are placed there), each with a contiguous
//! block of robots, blocking at once on the doorbell instead of polling. A remote step waits on
//! the network far longer than its controllers compute, so more processes, or polling ones, only
//! take the cores from the host's zenoh threads (`scripts/remote-bench`, chain-10 with five robots
//! on the host: 4,900-5,200 steps/s against 4,000-4,700 with one polling process per robot).
//! Per step the host publishes the states it received from the bridge on `formation/states`,
//! rings the doorbell, waits until every agent process is done, and takes their commands in
//! placement order: exactly what the plant would do, so the commands are bit-identical.
//!
//! Dropping a [`LocalRun`] kills and reaps its agent processes and removes its shared memory,
//! however the run ended. The agent processes die with the host (`PR_SET_PDEATHSIG`); the files of
//! a host killed with -9 are removed by the next `formation host` or `formation run` on that
//! machine (their pid is dead).

use super::job::HostJob;
use crate::process::cleanup::unique_prefix;
use crate::process::launch::{Launcher, Running, describe_exit};
use crate::process::start::{AgentCommon, Layout, start_agents};
use crate::process::{CpuPlan, DEFAULT_SPIN_US, Wake};
use anyhow::{Context, Result, anyhow, bail};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::agents_to_plant::Command;
use ipc_types::doorbell::Doorbell;
use ipc_types::iox::{self, Limits, Services};
use ipc_types::plant_to_agents::{RobotState, StatesHeader};
use std::time::{Duration, Instant};

/// How long the agent processes of a run may take to start and connect (within the bridge's
/// 10 s wait for the host's answer).
const CONNECT: Duration = Duration::from_secs(8);

/// One blocking wait for the agents' commands; between two, the host looks at its children.
const WAIT: Duration = Duration::from_millis(10);

/// A run's agent processes on this host and the host's ports towards them. Fields drop in order:
/// the ports and services first, then the processes (killed, with the files removed), then the
/// doorbell.
pub struct LocalRun {
    states_pub: Publisher<ipc::Service, [RobotState], StatesHeader>,
    cmd_sub: Subscriber<ipc::Service, [Command], ()>,
    sv: Services,
    _node: Node<ipc::Service>,
    running: Running,
    bell: Doorbell,
    /// The latest states of every robot of the run; those the host is not sent stay zero (no
    /// controller here reads them).
    all: Vec<RobotState>,
    /// The commands of the current step, in placement order.
    cmds: Vec<Command>,
    /// The step of the command in each slot of `cmds`.
    got: Vec<u64>,
    /// The planned failure step of the robot in each slot (`u64::MAX`: none): from it the
    /// robot's agent process sends no command for it, and the host none to the bridge.
    fails: Vec<u64>,
    /// The commands of the robots still running, once some have failed.
    still: Vec<Command>,
    /// Slot in `cmds` of each robot of the run (`usize::MAX`: not placed here).
    slot: Vec<usize>,
    /// The run's agent processes.
    processes: u32,
}

impl LocalRun {
    /// Starts the agent processes of `job` and waits until every one is connected.
    pub fn start(job: &HostJob) -> Result<Self> {
        crate::process::remove_stale_runs();
        let prefix = unique_prefix();
        let n = job.n_robots;
        // Declared before the shared memory: on an error below, the ports and services go first,
        // then the processes are killed and the files removed.
        let mut running = Running {
            procs: Vec::new(),
            plant_stdin: None,
            prefix: prefix.clone(),
        };
        // One agent process per CPU of the host (see the module's documentation).
        let cpus = crate::process::allowed_cpus().len().max(1);
        let per_process = job.robots.len().div_ceil(cpus).max(1);
        let groups: Vec<_> = job.robots.chunks(per_process).map(<[_]>::to_vec).collect();
        let m = groups.len();
        let cfg = iox::config(&prefix)?;
        let node = iox::node_without_signal_handling(&cfg, "host")?;
        let limits = Limits {
            agent_processes: m,
            log_buffer: 16,
            taps: 0,
            outside_robots: 0,
        };
        let sv = Services::create(&node, &limits)?;
        let states_pub = sv
            .states
            .publisher_builder()
            .initial_max_slice_len(n.max(1))
            .create()
            .map_err(iox::err("states publisher"))?;
        let cmd_sub = sv
            .commands
            .subscriber_builder()
            .create()
            .map_err(iox::err("commands subscriber"))?;
        let bell = Doorbell::create(&prefix)?;
        let layout = Layout {
            groups,
            per_process,
            publishers: m,
            wake: Wake::Futex,
            // No process is killed here: one whose robots have all failed rings on, with no
            // command (`agents::process`).
            departures: Vec::new(),
        };
        let common = AgentCommon {
            prefix: &prefix,
            robots: n,
            // Block at once: the host's zenoh threads need the cores while a step is away.
            spin_us: 0,
            doorbell_fd: Some(bell.fd()),
        };
        let exe = std::env::current_exe().context("locate the formation binary")?;
        let dir = exe.parent().unwrap_or(std::path::Path::new("."));
        let bin = Launcher::find(dir, "agent", true)?;
        let unpinned = CpuPlan {
            plant: None,
            agents: Vec::new(),
        };
        start_agents(&bin, &layout, &common, &unpinned, &mut running)?;
        let mut slot = vec![usize::MAX; n];
        for (i, a) in job.robots.iter().enumerate() {
            slot[a.robot as usize] = i;
        }
        let mut run = Self {
            states_pub,
            cmd_sub,
            sv,
            _node: node,
            running,
            bell,
            all: vec![RobotState::default(); n],
            cmds: job
                .robots
                .iter()
                .map(|a| Command::idle(0, a.robot))
                .collect(),
            got: vec![u64::MAX; job.robots.len()],
            fails: agents::schedule::fail_steps(&job.robots),
            still: Vec::with_capacity(job.robots.len()),
            slot,
            processes: m as u32,
        };
        run.wait_connected()?;
        Ok(run)
    }

    /// The agent processes of the run.
    pub fn pids(&self) -> Vec<u32> {
        self.running.procs.iter().map(|p| p.child.id()).collect()
    }

    /// Until every agent process has its ports on the run's services.
    fn wait_connected(&mut self) -> Result<()> {
        let p = self.processes as usize;
        let t0 = Instant::now();
        loop {
            let connected = self.sv.agents_connected();
            if connected >= p {
                return Ok(());
            }
            self.check_children("before step 0")?;
            if t0.elapsed() > CONNECT {
                bail!("only {connected} of {p} agent processes connected within {CONNECT:?}");
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// An error naming the first agent process that has failed, if one has.
    fn check_children(&mut self, when: &str) -> Result<()> {
        match self.running.failed() {
            Some((i, status)) => bail!(
                "the {} {} {when}",
                self.running.procs[i].what,
                describe_exit(status)
            ),
            None => Ok(()),
        }
    }

    /// Step `k`: publishes `states` (merged into the latest states of the run) to the agent
    /// processes and returns their commands in placement order, or an error naming the robots
    /// when an agent process dies or they are not all done within `deadline`. With `last` the run
    /// is over: the agents are told and no commands are awaited.
    pub fn step(
        &mut self,
        k: u64,
        last: bool,
        states: &[(u32, RobotState)],
        deadline: Duration,
    ) -> Result<&[Command]> {
        for &(id, s) in states {
            *self
                .all
                .get_mut(id as usize)
                .ok_or_else(|| anyhow!("a state of robot {id}, which the run does not have"))? = s;
        }
        let n = self.all.len();
        let mut sample = self
            .states_pub
            .loan_slice_uninit(n)
            .map_err(iox::err("loan states"))?;
        *sample.user_header_mut() = StatesHeader {
            step: k,
            robots: n as u64,
            last: u64::from(last),
        };
        let all = &self.all;
        let sample = sample.write_from_fn(|i| all[i]);
        sample.send().map_err(iox::err("send states"))?;
        self.bell.ring_states();
        if last {
            return Ok(&[]);
        }
        self.collect(k, deadline)?;
        if self.fails.iter().all(|&f| f > k) {
            return Ok(&self.cmds);
        }
        self.still.clear();
        let fails = &self.fails;
        self.still.extend(
            self.cmds
                .iter()
                .zip(fails)
                .filter(|&(_, &f)| f > k)
                .map(|(c, _)| *c),
        );
        Ok(&self.still)
    }

    /// Waits until every agent process is done with step `k`, then takes their commands.
    fn collect(&mut self, k: u64, deadline: Duration) -> Result<()> {
        let t0 = Instant::now();
        loop {
            if self.bell.commands() >= self.processes {
                let missing = self.take(k)?;
                if !missing.is_empty() {
                    bail!(
                        "every agent process is done with step {k} but robot(s) {} sent no \
                         command",
                        missing.join(", ")
                    );
                }
                self.bell.reset_commands();
                return Ok(());
            }
            if self
                .bell
                .wait_commands(self.processes, DEFAULT_SPIN_US, WAIT)
            {
                continue;
            }
            self.check_children(&format!("at step {k}"))?;
            if t0.elapsed() > deadline {
                let missing = self.take(k)?;
                bail!(
                    "the agent process(es) of robot(s) {} sent no command for step {k} within \
                     {deadline:?}",
                    missing.join(", ")
                );
            }
        }
    }

    /// Takes every command of step `k` published so far; returns the robots still missing.
    fn take(&mut self, k: u64) -> Result<Vec<String>> {
        while let Some(s) = self
            .cmd_sub
            .receive()
            .map_err(iox::err("receive commands"))?
        {
            for c in s.payload() {
                let i = self.slot.get(c.robot as usize).copied();
                if let Some(i) = i.filter(|&i| i != usize::MAX)
                    && c.step == k
                {
                    self.got[i] = k;
                    self.cmds[i] = *c;
                }
            }
        }
        Ok(self
            .cmds
            .iter()
            .zip(&self.got)
            .zip(&self.fails)
            .filter(|&((_, &g), &f)| g != k && f > k)
            .map(|((c, _), _)| c.robot.to_string())
            .collect())
    }

    /// After the last step's states: waits up to `patience` for the agent processes to end by
    /// themselves; an agent that fails meanwhile is the error.
    pub fn finish(mut self, patience: Duration) -> Result<()> {
        let until = Instant::now() + patience;
        while self.running.procs.iter_mut().any(|p| !p.done) && Instant::now() < until {
            self.check_children("after the last step")?;
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(())
    }
}
