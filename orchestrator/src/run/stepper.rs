//! The closed loop one step at a time: the in-process run's loop, and what Python's
//! `formation.Sim` steps.
//!
//! At step k the stepper holds the plant's states of step k and every controller's command
//! computed from them ([`Stepper::commands_mut`] may replace some of them: a controller outside,
//! as with `--external`). [`Stepper::advance`] records step k (states and commands), integrates
//! from k to k+1 and computes the commands of step k+1. The last step, `steps`, is recorded with
//! idle commands and not integrated, as in the multi-process run.

use super::{RunError, RunOptions, RunSink, open_run};
use crate::record::sink::Recorded;
use crate::scenario::Loaded;
use agents::Agent;
use ipc_types::LogEntry;
use ipc_types::agents_to_plant::Command;
use ipc_types::plant_to_agents::RobotState;
use plant::Plant;

/// The plant, the controllers and the log sink of a run in this process, at one step.
pub struct Stepper {
    plant: Plant,
    agents: Vec<Agent>,
    cmds: Vec<Command>,
    entries: Vec<LogEntry>,
    sink: RunSink,
    k: u64,
    steps: u64,
    ended: bool,
    /// The last step recorded.
    recorded: Option<u64>,
}

impl Stepper {
    /// Opens the run folder and the log, and computes the commands of step 0.
    pub fn start(loaded: &Loaded, opts: &RunOptions) -> Result<Self, RunError> {
        let spec = &loaded.spec;
        let plant = Plant::new(&spec.plant)?;
        let agents = spec
            .agents
            .iter()
            .map(Agent::new)
            .collect::<Result<Vec<_>, _>>()?;
        let sink = open_run(loaded, opts)?;
        let n = spec.robots();
        let mut s = Self {
            plant,
            agents,
            cmds: vec![Command::default(); n],
            entries: Vec::with_capacity(n),
            sink,
            k: 0,
            steps: spec.steps,
            ended: false,
            recorded: None,
        };
        s.compute_commands();
        Ok(s)
    }

    /// The current step k.
    pub fn k(&self) -> u64 {
        self.k
    }

    /// Whether the run has ended: its last step was recorded, it diverged, or its log failed.
    pub fn ended(&self) -> bool {
        self.ended
    }

    /// Every robot's state at step k.
    pub fn states(&self) -> &[RobotState] {
        self.plant.states()
    }

    /// The commands of step k (the controllers' own until replaced here).
    pub fn commands_mut(&mut self) -> &mut [Command] {
        &mut self.cmds
    }

    /// Robot `i`'s controller.
    pub fn agent(&self, i: usize) -> &Agent {
        &self.agents[i]
    }

    /// The last step [`Stepper::advance`] recorded (its entries are [`Stepper::entries`]).
    pub fn recorded(&self) -> Option<u64> {
        self.recorded
    }

    /// The log entries of the step last recorded (or being recorded).
    pub fn entries(&self) -> &[LogEntry] {
        &self.entries
    }

    /// Where the run diverged, once it did (it then has ended).
    pub fn diverged(&self) -> Option<&crate::record::diverge::Divergence> {
        self.sink.diverged()
    }

    /// The metrics of the steps recorded so far.
    pub fn summary_so_far(&self) -> crate::record::metrics::Summary {
        self.sink.summary_so_far()
    }

    fn compute_commands(&mut self) {
        let states = self.plant.states();
        if self.k < self.steps {
            for (c, a) in self.cmds.iter_mut().zip(self.agents.iter_mut()) {
                *c = a.step(self.k, states);
            }
        } else {
            for (i, c) in self.cmds.iter_mut().enumerate() {
                *c = Command::idle(self.k, i as u32);
            }
        }
    }

    /// Records step k and, unless it was the last, integrates to k+1 and computes its
    /// commands. Returns whether the run goes on.
    pub fn advance(&mut self) -> Result<bool, RunError> {
        if self.ended {
            return Ok(false);
        }
        self.entries.clear();
        self.entries.extend(
            self.plant
                .states()
                .iter()
                .zip(&self.cmds)
                .map(|(s, c)| LogEntry { state: *s, cmd: *c }),
        );
        let recorded = self.sink.record(self.k, &self.entries);
        self.recorded = Some(self.k);
        match recorded {
            Recorded::Kept => {}
            Recorded::WriterStopped | Recorded::Diverged => {
                self.ended = true;
                return Ok(false);
            }
        }
        if self.k == self.steps {
            self.ended = true;
            return Ok(false);
        }
        self.plant.step(&self.cmds)?;
        self.k += 1;
        self.compute_commands();
        Ok(true)
    }

    /// Ends the log: the sink's summary, divergence and traces (see [`super::close_run`]).
    pub fn finish(self) -> Result<super::RunFinished, RunError> {
        Ok(self.sink.finish()?)
    }
}
