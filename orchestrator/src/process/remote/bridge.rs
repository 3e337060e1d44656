//! The bridge process (`formation __bridge`): one per host, started and supervised by the
//! orchestrator like an agent process. Towards the run it is an agent process of the host's
//! robots: it reads `formation/states` and publishes one `[Command]` slice per step on
//! `formation/commands` (iceoryx2 events). Towards the host it is a zenoh client: per step one
//! [`StatesMsg`] out, one [`CommandsMsg`] back.
//!
//! It fails (exit 1, naming host, robots and step) when the host refuses the run, when the
//! host's liveliness token goes (its process or machine is gone), or when the host's commands of
//! a step do not come within the bridge's deadline (the host hangs or the link is down; a little
//! shorter than the run's, so that its message, which names the host, is the one reported).

use super::auth::Secret;
use super::handshake::HANDSHAKE;
use super::job::BridgeJob;
use super::job::HostJob;
use super::wire::{CommandsMsg, FailureMsg, StatesMsg};
use super::{keys, zenoh_config};
use anyhow::{Context, Result, anyhow, bail};
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use ipc_types::agents_to_plant::Command;
use ipc_types::iox::{self, Services};
use std::time::{Duration, Instant};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

/// `formation __bridge`: the job from standard input, then the run.
pub fn main() -> std::process::ExitCode {
    iox::start_child();
    let job = std::io::read_to_string(std::io::stdin())
        .context("read the job from standard input")
        .and_then(|s| serde_json::from_str::<BridgeJob>(&s).context("parse the job"));
    let who = job.as_ref().map_or_else(
        |_| "bridge".to_string(),
        |j| format!("bridge to {} ({})", j.host.host, j.endpoint),
    );
    match job.and_then(|j| run(&j)) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{who}: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// The zenoh side of a bridge: a session with one host and a started run.
struct Link {
    states: Publisher<'static>,
    commands: Subscriber<FifoChannelHandler<Sample>>,
    host_alive: Subscriber<FifoChannelHandler<Sample>>,
    robots: Vec<u32>,
    /// Each robot's planned failure step (`u64::MAX`: none): from it the host sends no command
    /// for the robot (the plant applies the stopped command itself).
    fails: Vec<u64>,
    name: String,
    _token: zenoh::liveliness::LivelinessToken,
    _session: Session,
}

fn z(what: &'static str) -> impl Fn(zenoh::Error) -> anyhow::Error {
    move |e| anyhow!("{what}: {e}")
}

impl Link {
    /// Connects, proves the secret, has the host start the run and waits until it is ready.
    fn open(job: &BridgeJob) -> Result<Self> {
        let session = zenoh::open(zenoh_config("client", None, Some(&job.endpoint)))
            .wait()
            .map_err(|e| {
                let why = super::handshake::zenoh_reason(&e);
                anyhow!("cannot reach {}: {why}", job.endpoint)
            })?;
        let run = format!("{}/{}", job.host.run, job.host.host);
        let token = session
            .liveliness()
            .declare_token(keys::run(&run, "bridge"))
            .wait()
            .map_err(z("liveliness token"))?;
        let host_alive = session
            .liveliness()
            .declare_subscriber(keys::run(&run, "host"))
            .history(true)
            .wait()
            .map_err(z("liveliness subscriber"))?;
        let commands = session
            .declare_subscriber(keys::run(&run, "commands"))
            .wait()
            .map_err(z("commands subscriber"))?;
        let states = session
            .declare_publisher(keys::run(&run, "states"))
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(z("states publisher"))?;
        super::handshake::start(&session, job)?;
        let link = Self {
            states,
            commands,
            host_alive,
            robots: job.host.robots.iter().map(|a| a.robot).collect(),
            fails: agents::schedule::fail_steps(&job.host.robots),
            name: format!("{} ({})", job.host.host, job.endpoint),
            _token: token,
            _session: session,
        };
        link.wait_ready()?;
        Ok(link)
    }

    /// Until the host's token is seen and its states subscriber matches.
    fn wait_ready(&self) -> Result<()> {
        let until = Instant::now() + HANDSHAKE;
        let mut alive = false;
        while Instant::now() < until {
            while let Ok(Some(s)) = self.host_alive.try_recv() {
                alive = s.kind() == SampleKind::Put;
            }
            let matching = self
                .states
                .matching_status()
                .wait()
                .map_err(z("matching status"))?
                .matching();
            if alive && matching {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        bail!(
            "{} accepted the run but did not get ready within {HANDSHAKE:?}",
            self.name
        )
    }

    /// The robots whose controllers still run at step `k`, ascending.
    fn running_at(&self, k: u64) -> impl Iterator<Item = u32> + '_ {
        self.robots
            .iter()
            .zip(&self.fails)
            .filter(move |&(_, &f)| f > k)
            .map(|(&r, _)| r)
    }

    fn robots(&self) -> String {
        self.robots
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The host's commands of step `k`, within `deadline`.
    fn commands(&self, k: u64, deadline: Duration) -> Result<CommandsMsg> {
        let until = Instant::now() + deadline;
        loop {
            if let Some(s) = self
                .commands
                .recv_timeout(Duration::from_millis(5))
                .map_err(z("receive commands"))?
            {
                let bytes = s.payload().to_bytes();
                if let Ok(f) = FailureMsg::decode(&bytes) {
                    bail!("host {}: {}", self.name, f.message);
                }
                let m = CommandsMsg::decode(&bytes)?;
                let ids: Vec<u32> = m.commands.iter().map(|c| c.robot).collect();
                if m.step != k || !ids.iter().copied().eq(self.running_at(k)) {
                    bail!(
                        "{} answered step {k} with commands of step {} for robots {ids:?}",
                        self.name,
                        m.step
                    );
                }
                return Ok(m);
            }
            while let Ok(Some(s)) = self.host_alive.try_recv() {
                if s.kind() == SampleKind::Delete {
                    // A host whose share failed sends a FailureMsg, then drops the run's token:
                    // the two travel apart, so the message is looked for a little longer first.
                    if let Ok(Some(s)) = self.commands.recv_timeout(Duration::from_millis(300))
                        && let Ok(f) = FailureMsg::decode(&s.payload().to_bytes())
                    {
                        bail!("host {}: {}", self.name, f.message);
                    }
                    bail!(
                        "host {} went away at step {k} (its zenoh liveliness token is gone): \
                         robot(s) {} have no controller",
                        self.name,
                        self.robots()
                    );
                }
            }
            if Instant::now() > until {
                bail!(
                    "host {} sent no commands for step {k} within {deadline:?} (the host \
                     hangs or the link to it is down): robot(s) {} have no controller",
                    self.name,
                    self.robots()
                );
            }
        }
    }
}

/// The bridge's whole life: connect the host, join the run's iceoryx2 services, then bridge
/// every step until the last.
///
/// A failed bridge does not close its zenoh session: when the link to the host is what failed,
/// the polite close waits for a flush that cannot happen, and the run's own deadline (naming
/// only robots) would speak before this message, which names the host. The process ends at
/// once after the message, and the kernel closes its socket.
pub fn run(job: &BridgeJob) -> Result<()> {
    let link = Link::open(job)?;
    let result = bridge(&link, job);
    if result.is_err() {
        std::mem::forget(link);
    }
    result
}

/// Every step from 0 to the last, over `link`.
fn bridge(link: &Link, job: &BridgeJob) -> Result<()> {
    let cfg = iox::config(&job.prefix)?;
    let node = iox::node(&cfg, &format!("bridge-{}", job.host.host))?;
    let sv = Services::open(&node)?;
    let iox::AgentPorts {
        states: sub,
        states_lst: lst,
        commands: publ,
        commands_ntf: ntf,
    } = iox::AgentPorts::open(&sv, link.robots.len())?;
    let ws = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(iox::err("waitset"))?;
    let _guard = ws
        .attach_notification(&lst)
        .map_err(iox::err("attach the states listener"))?;
    // Shorter than the run's deadline, so that this message (naming the host) comes first.
    let deadline = Duration::from_millis(job.host.step_deadline_ms * 3 / 4);
    let needs = &job.host.needs;
    let mut next = 0u64;
    loop {
        while let Some(s) = sub.receive().map_err(iox::err("receive states"))? {
            let h = *s.user_header();
            if h.step < next {
                continue;
            }
            if h.step > next {
                bail!("missed steps {next}..{}", h.step);
            }
            let states = s.payload();
            let out = StatesMsg {
                step: h.step,
                last: h.last != 0,
                states: needs.iter().map(|&r| (r, states[r as usize])).collect(),
            };
            drop(s);
            link.states
                .put(out.encode())
                .wait()
                .map_err(z("send states"))?;
            if out.last {
                // Let the host see the end before the session closes.
                std::thread::sleep(Duration::from_millis(50));
                return Ok(());
            }
            let m = link.commands(h.step, deadline)?;
            let slice = publ
                .loan_slice_uninit(m.commands.len())
                .map_err(iox::err("loan commands"))?;
            let slice = slice.write_from_fn(|i| -> Command { m.commands[i] });
            slice.send().map_err(iox::err("send commands"))?;
            ntf.notify().map_err(iox::err("notify commands"))?;
            next = h.step + 1;
        }
        let spin_us = if next == 0 { 0 } else { job.spin_us };
        if spin_us > 0 && iox::spin_until(spin_us, || sub.has_samples().unwrap_or(true)) {
            continue;
        }
        match ws.wait_and_process_once_with_timeout(
            |_| CallbackProgression::Continue,
            Duration::from_millis(10),
        ) {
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

/// The job of the bridge to `host` in a run of `spec` under `prefix`.
pub fn job(
    host: &super::placement::HostPlan,
    spec: &crate::spec::RunSpec,
    prefix: &str,
    secret: &Secret,
    step_deadline: Duration,
    spin_us: u64,
) -> BridgeJob {
    let robots: Vec<agents::AgentConfig> = host
        .robots
        .iter()
        .map(|&r| spec.agents[r as usize].clone())
        .collect();
    BridgeJob {
        prefix: prefix.to_string(),
        endpoint: host.endpoint.clone(),
        host: HostJob {
            protocol: super::job::PROTOCOL,
            run: prefix.trim_end_matches('_').to_string(),
            host: host.name.clone(),
            n_robots: spec.robots(),
            needs: super::job::needs(&robots),
            robots,
            step_deadline_ms: step_deadline.as_millis() as u64,
        },
        secret: super::auth::hex(secret.bytes()),
        spin_us,
    }
}
