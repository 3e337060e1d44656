//! How many agent processes a run starts, where each runs, and how they wake each other.

/// How the plant and the agent processes wake each other at every step (the data always travels
/// through iceoryx2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Wake {
    /// Futex words in a shared page (`ipc_types::doorbell`): one system call wakes every agent
    /// process, and only the last agent of a step wakes the plant.
    #[default]
    Futex,
    /// iceoryx2 events (Unix datagram sockets): one notification per agent process and step each
    /// way, waited on in a WaitSet.
    Events,
}

/// Default polling budget before a process blocks on its doorbell or event [us]. Measured with
/// `formation bench --reps 3` on 2 cores, doorbell, `spread` placement: 300 us gives 4.4x / 4.5x
/// / 3.2x the plain event lockstep at N = 3 / 10 / 50, against 2.5x / 2.2x / 2.1x when blocking
/// at once; the spin yields between polls, so it never keeps a runnable peer off its core.
pub const DEFAULT_SPIN_US: u64 = 300;

/// How long the plant polls without yielding once every agent process pinned to its CPU is done
/// with the step [us] (`ipc_types::doorbell::Doorbell::wait_commands_hot`); past it the plant
/// yields again. The 200 us is a judgement (more than the other CPU's share of a 50-robot step,
/// less than the 300 us yielding budget), not a measured optimum. The poll itself was measured
/// with `formation bench --robots 3 --reps 3`, three rounds against the plain yielding poll (an
/// experiment build with the same mechanism): 100,654-109,299 against 84,136-87,007 steps/s at
/// N = 3; docs/benchmarks.md has the final build's figures.
pub const HOT_US: u64 = 200;

/// How many robots' controllers one agent process hosts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hosting {
    /// Exactly this many (the last process may host fewer).
    Fixed(usize),
    /// One per robot up to 64 robots; above, one agent process per CPU (N = 1,000 on 2 CPUs,
    /// pinned by the default placement: 3,600-4,200 steps/s, against 3,300-3,500 with two
    /// processes per CPU).
    Auto,
}

impl Hosting {
    /// Robots per agent process for `n` robots.
    pub fn per_process(self, n: usize) -> usize {
        match self {
            Hosting::Fixed(k) => k.clamp(1, n.max(1)),
            Hosting::Auto => {
                if n <= 64 {
                    1
                } else {
                    // The CPUs the processes are pinned to (affinity), as in [`Placement::plan`].
                    n.div_ceil(allowed_cpus().len().max(1))
                }
            }
        }
    }
}

impl std::str::FromStr for Hosting {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "auto" {
            return Ok(Hosting::Auto);
        }
        match s.parse::<usize>() {
            Ok(k) if k >= 1 => Ok(Hosting::Fixed(k)),
            _ => Err(format!("{s:?} is neither a count >= 1 nor `auto`")),
        }
    }
}

/// Where the plant and agent processes run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Placement {
    /// The default: `spread` when the allowed CPUs are otherwise idle, `os` when they are busy
    /// (another formation run is live, or other tasks stay runnable on more than a quarter of
    /// them over 8 ms: [`super::load`]). Decided once when the run starts; printed, and reported in
    /// summary.json `processes.placement`.
    #[default]
    Auto,
    /// Let the OS place them. What `formation sweep --jobs 2` and more uses, and what to use for
    /// runs started side by side by hand: pinned runs at once would pile onto the same CPUs.
    Os,
    /// The plant and every agent on the last allowed CPU (the orchestrator stays unpinned): a
    /// wake-up on the same core costs about 3 us, across cores about 60 us here.
    OneCore,
    /// The plant on the first allowed CPU (the orchestrator may run there too), the agents spread
    /// over the others: the plant never queues behind agents that poll for the next step, and the
    /// agents take turns on their own cores.
    Split,
    /// The plant on the first allowed CPU, the agent processes dealt out over every allowed CPU
    /// (the plant's included) in contiguous blocks whose sizes differ by at most one, the
    /// smaller ones first, beside the plant; with more CPUs than agent processes, each process
    /// on a CPU of its own. Each core then runs the same share of agents every step, in a fixed
    /// order, and no process migrates: a migrated process starts with cold caches and TLB. The
    /// choice of `auto` on idle CPUs: measured fastest here from N = 10 to N = 200 and on par
    /// at N = 3 (docs/benchmarks.md).
    Spread,
}

/// The CPUs this process may run on, in increasing order.
pub fn allowed_cpus() -> Vec<usize> {
    use rustix::thread::{CpuSet, sched_getaffinity};
    sched_getaffinity(None).map_or_else(
        |_| Vec::new(),
        |set| (0..CpuSet::MAX_CPU).filter(|&c| set.is_set(c)).collect(),
    )
}

/// The CPU of each process of a run under a placement.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CpuPlan {
    /// The plant's CPU, if pinned.
    pub plant: Option<usize>,
    /// The CPU of agent process i is `agents[i % agents.len()]`; empty: not pinned.
    pub agents: Vec<usize>,
}

/// From this many robots up, the plant steps its robots on two threads when two CPUs are allowed
/// (`plant::split`): the agent processes wait while the plant integrates, so on two CPUs one
/// of them idles through the plant's share of every step. The threshold is a judgement, not a
/// measurement: at about 57 ns per robot-step (`perf record` of a 1,000-robot run) 256 robots
/// are 15 us of integration, against a hand-off of two channel messages per step; two threads
/// were measured only at 1,000 and 10,000 robots (docs/benchmarks.md).
pub const PLANT_SPLIT_MIN: usize = 256;

/// How many threads the plant steps its robots on, and the CPU of the second one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlantThreads {
    /// 1 or 2.
    pub threads: usize,
    /// The second thread's CPU, if pinned.
    pub worker_cpu: Option<usize>,
}

impl Placement {
    /// The placement itself, or for `auto` the one it stands for on a machine that is `busy`
    /// or not.
    #[must_use]
    pub fn resolve(self, busy: bool) -> Placement {
        match self {
            Placement::Auto if busy => Placement::Os,
            Placement::Auto => Placement::Spread,
            p => p,
        }
    }

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Placement::Auto => "auto",
            Placement::Os => "os",
            Placement::OneCore => "one-core",
            Placement::Split => "split",
            Placement::Spread => "spread",
        }
    }

    /// The plant's threads for `robots` robots on the allowed `cpus` (ascending): two from
    /// [`PLANT_SPLIT_MIN`] robots up when at least two CPUs are allowed and the placement does
    /// not put the plant on one core with the agents; the second thread goes to the CPU after the
    /// plant's (`spread`, `split`) or where the OS puts it (`os`).
    pub fn plant_threads(self, cpus: &[usize], robots: usize) -> PlantThreads {
        let one = PlantThreads {
            threads: 1,
            worker_cpu: None,
        };
        match (self, cpus) {
            _ if robots < PLANT_SPLIT_MIN => one,
            (Placement::OneCore, _) | (_, [] | [_]) => one,
            (Placement::Os, _) => PlantThreads {
                threads: 2,
                worker_cpu: None,
            },
            (Placement::Split | Placement::Spread | Placement::Auto, [_, second, ..]) => {
                PlantThreads {
                    threads: 2,
                    worker_cpu: Some(*second),
                }
            }
        }
    }
}

impl CpuPlan {
    /// The CPU of agent process `i`, if pinned.
    pub fn agent(&self, i: usize) -> Option<usize> {
        (!self.agents.is_empty()).then(|| self.agents[i % self.agents.len()])
    }

    /// Whether agent process i is pinned to the plant's CPU.
    pub fn beside_plant(&self, i: usize) -> bool {
        self.plant.is_some() && self.agent(i) == self.plant
    }
}

impl Placement {
    /// Where each process goes, given the CPUs allowed (ascending) and the number of agent
    /// processes. Fewer than two CPUs: nothing is pinned.
    pub fn plan(self, cpus: &[usize], agent_processes: usize) -> CpuPlan {
        match (self, cpus) {
            (Placement::Os, _) | (_, [] | [_]) => CpuPlan {
                plant: None,
                agents: Vec::new(),
            },
            (Placement::OneCore, [.., last]) => CpuPlan {
                plant: Some(*last),
                agents: vec![*last],
            },
            (Placement::Split, [first, rest @ ..]) => CpuPlan {
                plant: Some(*first),
                agents: rest.to_vec(),
            },
            // A core of its own for every process when there are enough.
            // `auto` unresolved (a library caller's): as on idle CPUs.
            (Placement::Spread | Placement::Auto, [first, rest @ ..])
                if agent_processes <= rest.len() =>
            {
                CpuPlan {
                    plant: Some(*first),
                    agents: rest[..agent_processes].to_vec(),
                }
            }
            (Placement::Spread | Placement::Auto, [first, ..]) => CpuPlan {
                plant: Some(*first),
                agents: (0..agent_processes)
                    .map(|i| cpus[(i * cpus.len() + cpus.len() - 1) / agent_processes])
                    .collect(),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{CpuPlan, Hosting, Placement};

    #[test]
    fn auto_hosting_is_one_process_per_robot_up_to_64_then_one_per_cpu() {
        let cpus = super::allowed_cpus().len().max(1);
        assert_eq!(Hosting::Auto.per_process(3), 1);
        assert_eq!(Hosting::Auto.per_process(64), 1);
        assert_eq!(Hosting::Auto.per_process(1000), 1000_usize.div_ceil(cpus));
        assert_eq!(Hosting::Fixed(4).per_process(10), 4);
        assert_eq!(Hosting::Fixed(40).per_process(10), 10);
        assert_eq!("auto".parse::<Hosting>(), Ok(Hosting::Auto));
        assert!("0".parse::<Hosting>().is_err());
    }

    #[test]
    fn the_plant_steps_on_two_threads_from_256_robots_when_two_cpus_are_allowed() {
        use super::{PLANT_SPLIT_MIN, PlantThreads};
        let t = |p: Placement, cpus: &[usize], n| {
            let PlantThreads {
                threads,
                worker_cpu,
            } = p.plant_threads(cpus, n);
            (threads, worker_cpu)
        };
        assert_eq!(
            t(Placement::Spread, &[0, 1], PLANT_SPLIT_MIN - 1),
            (1, None)
        );
        assert_eq!(t(Placement::Spread, &[0, 1], PLANT_SPLIT_MIN), (2, Some(1)));
        assert_eq!(t(Placement::Split, &[2, 5, 7], 1000), (2, Some(5)));
        assert_eq!(t(Placement::Os, &[0, 1], 1000), (2, None));
        assert_eq!(t(Placement::OneCore, &[0, 1], 1000), (1, None));
        assert_eq!(t(Placement::Spread, &[3], 1000), (1, None));
    }

    #[test]
    fn placements_pin_as_documented() {
        let none = CpuPlan {
            plant: None,
            agents: vec![],
        };
        assert_eq!(Placement::Os.plan(&[0, 1], 5), none);
        assert_eq!(Placement::Split.plan(&[3], 5), none);
        assert_eq!(Placement::Spread.plan(&[3], 5), none);
        let one = Placement::OneCore.plan(&[0, 1], 5);
        assert_eq!(
            (one.plant, one.agent(0), one.agent(7)),
            (Some(1), Some(1), Some(1))
        );
        let spread = Placement::Spread.plan(&[0, 1], 5);
        assert_eq!(spread.plant, Some(0));
        assert_eq!(
            (0..5).map(|i| spread.agent(i)).collect::<Vec<_>>(),
            [Some(0), Some(0), Some(1), Some(1), Some(1)]
        );
        let own = Placement::Spread.plan(&[0, 1, 2, 3, 4, 5, 6, 7], 3);
        assert_eq!((own.plant, own.agents), (Some(0), vec![1, 2, 3]));
        let spread = Placement::Spread.plan(&[0, 1], 1);
        assert_eq!((spread.plant, spread.agents), (Some(0), vec![1]));
        let spread = Placement::Spread.plan(&[2, 4, 6], 50);
        let on = |c| (0..50).filter(|&i| spread.agent(i) == Some(c)).count();
        assert_eq!((on(2), on(4), on(6)), (16, 17, 17));
        let split = Placement::Split.plan(&[2, 4, 6], 4);
        assert_eq!(split.plant, Some(2));
        assert_eq!(
            (0..4).map(|i| split.agent(i)).collect::<Vec<_>>(),
            [Some(4), Some(6), Some(4), Some(6)]
        );
    }
}
