//! The iceoryx2 services of one run, created by the orchestrator with limits sized for the run
//! and opened by the plant and the agents with the very same types and settings.
//!
//! | service | payload | writer | readers |
//! |---|---|---|---|
//! | `formation/states` (pub-sub + event) | `[RobotState]` + [`StatesHeader`] | plant | every agent process |
//! | `formation/commands` (pub-sub + event) | [`Command`] | every agent process | plant |
//! | `formation/log` (pub-sub) | `[LogEntry]` + [`LogHeader`] | plant | orchestrator |
//! | `formation/stall` (pub-sub) | [`Stall`] | plant | orchestrator |

use crate::LogEntry;
use crate::agents_to_plant::Command;
use crate::plant_to_agents::{RobotState, StatesHeader};
use crate::plant_to_orchestrator::{LogHeader, Stall};
use crate::services;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

/// An error of setting up iceoryx2, with what was being done.
#[derive(Debug, thiserror::Error)]
#[error("iceoryx2: {what}: {detail}")]
pub struct IpcError {
    /// What was being done.
    pub what: String,
    /// The iceoryx2 error.
    pub detail: String,
}

/// Builds an [`IpcError`] from a context and an iceoryx2 error.
///
/// The context is turned into a `String` only when an error happens: the plant and agents call
/// this on every step, and the per-step path must not allocate.
pub fn err<E: std::fmt::Debug, W: Into<String>>(what: W) -> impl FnOnce(E) -> IpcError {
    move |e| IpcError {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}

/// The iceoryx2 configuration of a run: the default one with the run's own file prefix, so two
/// runs at once never see each other's resources.
pub fn config(prefix: &str) -> Result<Config, IpcError> {
    let mut cfg = Config::default();
    cfg.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(err(format!("prefix {prefix:?}")))?;
    // Each service open would otherwise read every node of the service for dead ones (a TOML file
    // each), and each node creation every node of the run: O(N) each, O(N^2) to start N agents.
    // A run's prefix is its own, a failed run is torn down whole, and the orchestrator removes the
    // files of dead runs by prefix before it starts.
    cfg.global.service.cleanup_dead_nodes_on_open = false;
    cfg.global.node.cleanup_dead_nodes_on_creation = false;
    cfg.global.node.cleanup_dead_nodes_on_destruction = false;
    Ok(cfg)
}

/// A node of the run named `name`.
pub fn node(cfg: &Config, name: &str) -> Result<Node<ipc::Service>, IpcError> {
    set_log_level(LogLevel::Error);
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(err(format!("node name {name:?}")))?)
        .config(cfg)
        .create::<ipc::Service>()
        .map_err(err(format!("create node {name}")))
}

/// A node of the run named `name` that registers no signal handler: the orchestrator's own
/// handlers decide what each signal does.
pub fn node_without_signal_handling(
    cfg: &Config,
    name: &str,
) -> Result<Node<ipc::Service>, IpcError> {
    set_log_level(LogLevel::Error);
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(err(format!("node name {name:?}")))?)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(err(format!("create node {name}")))
}

/// Sizes the creator gives the services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Agent processes in the run (each hosts one or more robots).
    pub agent_processes: usize,
    /// Log samples the orchestrator may lag behind before the plant waits.
    pub log_buffer: usize,
    /// Extra subscriber, listener and node slots on `formation/states` for outside readers
    /// (taps). The states publisher never waits for a subscriber (safe overflow), so a tap can
    /// neither slow nor stall the lockstep.
    pub taps: usize,
    /// Robots driven from outside (`--external`): an outside controller may send one slice per
    /// robot and step, so the plant's commands queue holds that many more than the 2 every
    /// publisher needs, and no valid command ever waits for room or is dropped.
    pub outside_robots: usize,
}

impl Limits {
    /// Samples the plant's commands subscriber holds per publisher.
    pub fn commands_buffer(&self) -> usize {
        2 + self.outside_robots
    }
}

/// The state pub-sub service.
pub type StatesService = publish_subscribe::PortFactory<ipc::Service, [RobotState], StatesHeader>;
/// The command pub-sub service: one slice per agent process per step, one command per hosted
/// robot.
pub type CommandsService = publish_subscribe::PortFactory<ipc::Service, [Command], ()>;
/// The log pub-sub service.
pub type LogService = publish_subscribe::PortFactory<ipc::Service, [LogEntry], LogHeader>;
/// The stall report service.
pub type StallService = publish_subscribe::PortFactory<ipc::Service, Stall, ()>;
/// An event service.
pub type EventService = event::PortFactory<ipc::Service>;

/// All services of a run.
pub struct Services {
    /// States, plant to agents.
    pub states: StatesService,
    /// "States of a new step are published", plant to agents.
    pub states_ev: EventService,
    /// Commands, agents to plant.
    pub commands: CommandsService,
    /// "Commands are published", agents to plant.
    pub commands_ev: EventService,
    /// Log records, plant to orchestrator.
    pub log: LogService,
    /// Stall reports, plant to orchestrator.
    pub stall: StallService,
}

fn name(s: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(s).map_err(err(format!("service name {s}")))
}

impl Services {
    /// How many agent processes have opened every port of the lockstep: the fewest of the
    /// states subscribers, commands publishers, states listeners and commands notifiers. Before
    /// step 0 the plant (and a remote host's stand-in) waits for this to reach the number of
    /// agent processes, or the first states would reach only some of them.
    pub fn agents_connected(&self) -> usize {
        self.states
            .dynamic_config()
            .number_of_subscribers()
            .min(self.commands.dynamic_config().number_of_publishers())
            .min(self.states_ev.dynamic_config().number_of_listeners())
            .min(self.commands_ev.dynamic_config().number_of_notifiers())
    }

    /// Creates every service with limits for the run (the orchestrator does this, before it
    /// starts any other process).
    pub fn create(node: &Node<ipc::Service>, l: &Limits) -> Result<Self, IpcError> {
        let nodes = l.agent_processes + 3 + l.taps;
        Ok(Self {
            states: node
                .service_builder(&name(services::STATES)?)
                .publish_subscribe::<[RobotState]>()
                .user_header::<StatesHeader>()
                .max_publishers(1)
                .max_subscribers(l.agent_processes.max(1) + l.taps)
                .max_nodes(nodes)
                .subscriber_max_buffer_size(2)
                .history_size(0)
                .enable_safe_overflow(true)
                .create()
                .map_err(err("create the states service"))?,
            states_ev: node
                .service_builder(&name(services::STATES)?)
                .event()
                .max_notifiers(1)
                .max_listeners(l.agent_processes.max(1) + l.taps)
                .max_nodes(nodes)
                .create()
                .map_err(err("create the states event"))?,
            commands: node
                .service_builder(&name(services::COMMANDS)?)
                .publish_subscribe::<[Command]>()
                .max_publishers(l.agent_processes.max(1))
                .max_subscribers(1)
                .max_nodes(nodes)
                .subscriber_max_buffer_size(l.commands_buffer())
                .history_size(0)
                .enable_safe_overflow(false)
                .create()
                .map_err(err("create the commands service"))?,
            commands_ev: node
                .service_builder(&name(services::COMMANDS)?)
                .event()
                .max_notifiers(l.agent_processes.max(1))
                .max_listeners(1)
                .max_nodes(nodes)
                .create()
                .map_err(err("create the commands event"))?,
            log: node
                .service_builder(&name(services::LOG)?)
                .publish_subscribe::<[LogEntry]>()
                .user_header::<LogHeader>()
                .max_publishers(1)
                .max_subscribers(1)
                .max_nodes(nodes)
                .subscriber_max_buffer_size(l.log_buffer)
                .history_size(0)
                .enable_safe_overflow(false)
                .create()
                .map_err(err("create the log service"))?,
            stall: node
                .service_builder(&name(services::STALL)?)
                .publish_subscribe::<Stall>()
                .max_publishers(1)
                .max_subscribers(1)
                .max_nodes(nodes)
                .subscriber_max_buffer_size(1)
                .history_size(1)
                .enable_safe_overflow(true)
                .create()
                .map_err(err("create the stall service"))?,
        })
    }

    /// Opens the services the orchestrator created.
    pub fn open(node: &Node<ipc::Service>) -> Result<Self, IpcError> {
        Ok(Self {
            states: node
                .service_builder(&name(services::STATES)?)
                .publish_subscribe::<[RobotState]>()
                .user_header::<StatesHeader>()
                .open()
                .map_err(err("open the states service"))?,
            states_ev: node
                .service_builder(&name(services::STATES)?)
                .event()
                .open()
                .map_err(err("open the states event"))?,
            commands: node
                .service_builder(&name(services::COMMANDS)?)
                .publish_subscribe::<[Command]>()
                .open()
                .map_err(err("open the commands service"))?,
            commands_ev: node
                .service_builder(&name(services::COMMANDS)?)
                .event()
                .open()
                .map_err(err("open the commands event"))?,
            log: node
                .service_builder(&name(services::LOG)?)
                .publish_subscribe::<[LogEntry]>()
                .user_header::<LogHeader>()
                .open()
                .map_err(err("open the log service"))?,
            stall: node
                .service_builder(&name(services::STALL)?)
                .publish_subscribe::<Stall>()
                .open()
                .map_err(err("open the stall service"))?,
        })
    }
}

/// The ports of a process on the agents' side of the lockstep (an agent process, or a bridge to
/// another machine): it reads states and their event, and writes commands and their event.
pub struct AgentPorts {
    /// States of every robot, from the plant.
    pub states: iceoryx2::port::subscriber::Subscriber<ipc::Service, [RobotState], StatesHeader>,
    /// "States are published".
    pub states_lst: iceoryx2::port::listener::Listener<ipc::Service>,
    /// Commands of the robots this process drives, one slice per step.
    pub commands: iceoryx2::port::publisher::Publisher<ipc::Service, [Command], ()>,
    /// "Commands are published".
    pub commands_ntf: iceoryx2::port::notifier::Notifier<ipc::Service>,
}

impl AgentPorts {
    /// Opens the ports on `sv` for a process that publishes `robots` commands per step.
    pub fn open(sv: &Services, robots: usize) -> Result<Self, IpcError> {
        Ok(Self {
            states: sv
                .states
                .subscriber_builder()
                .create()
                .map_err(err("states subscriber"))?,
            states_lst: sv
                .states_ev
                .listener_builder()
                .create()
                .map_err(err("states listener"))?,
            commands: sv
                .commands
                .publisher_builder()
                .initial_max_slice_len(robots.max(1))
                .create()
                .map_err(err("commands publisher"))?,
            commands_ntf: sv
                .commands_ev
                .notifier_builder()
                .create()
                .map_err(err("commands notifier"))?,
        })
    }
}

/// Makes this process die with its parent, so no process of a run outlives the orchestrator, not
/// even after `kill -9` of the orchestrator. `parent` is the pid the orchestrator passed; if it is
/// already gone, the process exits at once.
pub fn die_with_parent(parent: Option<i32>) {
    use rustix::process::{Signal, getppid, set_parent_process_death_signal};
    let _ = set_parent_process_death_signal(Some(Signal::KILL));
    if let Some(p) = parent
        && getppid()
            .map(rustix::process::Pid::as_raw_nonzero)
            .map(i32::from)
            != Some(p)
    {
        std::process::exit(3);
    }
}

/// Environment variable carrying the orchestrator's pid to the processes it starts.
pub const PARENT_PID_ENV: &str = "FORMATION_PARENT_PID";

/// Environment variable naming the CPU a process of the run is pinned to (unset: not pinned).
pub const CPU_ENV: &str = "FORMATION_CPU";

/// Pins the calling thread (and the threads it starts later) to CPU `cpu`. Returns false when
/// the system refuses.
pub fn pin_to_cpu(cpu: usize) -> bool {
    use rustix::thread::{CpuSet, sched_setaffinity};
    if cpu >= CpuSet::MAX_CPU {
        return false;
    }
    let mut set = CpuSet::new();
    set.set(cpu);
    sched_setaffinity(None, &set).is_ok()
}

/// What the plant and every agent process do first: die with the orchestrator whose pid is in
/// [`PARENT_PID_ENV`] (see [`die_with_parent`]), and pin to the CPU in [`CPU_ENV`], if any.
pub fn start_child() {
    let parent = std::env::var(PARENT_PID_ENV)
        .ok()
        .and_then(|p| p.parse().ok());
    die_with_parent(parent);
    pin_from_env();
}

/// Pins this process to the CPU named by [`CPU_ENV`], if any.
pub fn pin_from_env() {
    if let Some(cpu) = std::env::var(CPU_ENV).ok().and_then(|c| c.parse().ok()) {
        pin_to_cpu(cpu);
    }
}

/// Polls `ready` for up to `budget_us` microseconds (counted from its 8th poll), yielding the CPU
/// to any other runnable process between polls, so a short spin never starves a peer on the same
/// core. Returns whether `ready` became true.
///
/// The clock is read every 8th poll only, and first at the 8th: with many processes per core
/// each poll is a yield, and a lockstep wait usually ends within a few polls, so most waits read
/// no clock at all (one read per wait measured as about 2 % of an N = 50 run).
#[inline]
pub fn spin_until(budget_us: u64, ready: impl FnMut() -> bool) -> bool {
    poll_until(budget_us, 8, std::thread::yield_now, ready)
}

/// Polls `ready` for up to `budget_us` microseconds (counted from its 64th poll) without giving
/// up the CPU: for a process whose CPU has nothing else to do. Returns whether `ready` became
/// true.
#[inline]
pub fn spin_hot(budget_us: u64, ready: impl FnMut() -> bool) -> bool {
    poll_until(budget_us, 64, std::hint::spin_loop, ready)
}

/// Polls `ready`, calling `pause` between polls, until it is true or `budget_us` microseconds
/// have passed since the `every`-th poll; the clock is read at every `every`-th poll only.
#[inline]
fn poll_until(
    budget_us: u64,
    every: u32,
    pause: impl Fn(),
    mut ready: impl FnMut() -> bool,
) -> bool {
    let budget = std::time::Duration::from_micros(budget_us);
    let mut start: Option<std::time::Instant> = None;
    let mut polls = 0u32;
    loop {
        if ready() {
            return true;
        }
        polls = polls.wrapping_add(1);
        if polls.is_multiple_of(every)
            && start.get_or_insert_with(std::time::Instant::now).elapsed() >= budget
        {
            return false;
        }
        pause();
    }
}

#[cfg(test)]
mod tests {
    use super::{spin_hot, spin_until};
    use std::time::{Duration, Instant};

    #[test]
    fn a_spin_ends_when_ready_or_when_its_budget_is_spent() {
        type Spin = fn(u64, &mut dyn FnMut() -> bool) -> bool;
        let spins: [Spin; 2] = [|b, r| spin_until(b, r), |b, r| spin_hot(b, r)];
        for spin in spins {
            let mut polls = 0;
            assert!(spin(1_000_000, &mut || {
                polls += 1;
                polls == 100
            }));
            assert_eq!(
                polls, 100,
                "it polls until ready, past the first clock read"
            );
            // Never ready within the budget; ready after 5 s, so that a spin that ignored its
            // budget fails here instead of hanging.
            let start = Instant::now();
            assert!(!spin(2_000, &mut || start.elapsed() > Duration::from_secs(5)));
            let took = start.elapsed();
            assert!(took >= Duration::from_millis(2), "gave up after {took:?}");
            assert!(took < Duration::from_secs(1), "spun for {took:?}");
        }
    }
}
