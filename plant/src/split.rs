//! The plant on two threads: the main thread steps robots `0..at`, a second thread, on a CPU of
//! its own, steps robots `at..`, at the same time.
//!
//! Every robot moves on its own ([`Plant::split_off`]), so the states are bit for bit those of
//! one thread. What the lockstep gains: while the plant integrates, the agent processes wait for
//! its states, so the plant's share of a step is on the critical path, and at N = 1,000 it is
//! about a third of the step; on two CPUs the second one would otherwise idle through it.
//!
//! Per step the main thread hands the worker its commands (one copy of `N - at` commands into a
//! recycled buffer, passed over a bounded channel: no allocation, no lock), runs a job of its own
//! (the plant process publishes the step's log record), steps its part and takes the worker's
//! states back (the worker copies them into a second recycled buffer, swapped in, not copied).
//! Both threads poll for their hand-off for a while, yielding the CPU between polls, before
//! they block.

use crate::{Plant, PlantError};
use crossbeam_channel::{Receiver, Sender, TryRecvError, bounded};
use ipc_types::agents_to_plant::Command;
use ipc_types::plant_to_agents::RobotState;

/// The main thread's share of the robots [%]: it also takes the commands, publishes the step's
/// log record and the next states, so the second thread steps more than half.
pub const HEAD_SHARE_PERCENT: usize = 40;

/// The plant, stepped on one thread or two.
pub struct SplitPlant {
    head: Plant,
    worker: Option<Worker>,
}

/// What travels to the worker and back once per step.
struct Part {
    /// The commands of the worker's robots.
    cmds: Vec<Command>,
    /// Their states after the step.
    states: Vec<RobotState>,
    /// What the worker's `Plant::step` returned.
    result: Result<(), PlantError>,
}

/// The second thread and the main thread's end of the hand-off.
struct Worker {
    at: usize,
    to: Option<Sender<Part>>,
    from: Receiver<Part>,
    /// The buffers, while the main thread holds them.
    part: Option<Part>,
    /// The worker's states of the current step.
    tail: Vec<RobotState>,
    spin_us: u64,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Errors of the two-thread plant.
#[derive(Debug, thiserror::Error)]
pub enum SplitError {
    /// A part's `Plant::step` failed.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// The second thread is gone (it panicked).
    #[error("the plant's second thread stopped")]
    WorkerGone,
    /// The second thread could not be started.
    #[error("cannot start the plant's second thread: {0}")]
    Spawn(#[source] std::io::Error),
}

impl SplitPlant {
    /// Steps `plant` on one thread when `threads < 2` or it has fewer than two robots; else on two,
    /// the second one pinned to `cpu` when given (else where the OS puts it). Each thread polls
    /// for its hand-off `spin_us` microseconds before it blocks.
    pub fn new(
        mut plant: Plant,
        threads: usize,
        cpu: Option<usize>,
        spin_us: u64,
    ) -> Result<Self, SplitError> {
        if threads < 2 || plant.len() < 2 {
            return Ok(Self {
                head: plant,
                worker: None,
            });
        }
        let at = plant.len() * HEAD_SHARE_PERCENT / 100;
        let tail = plant.split_off(at);
        let worker = Worker::start(tail, at, cpu, spin_us)?;
        Ok(Self {
            head: plant,
            worker: Some(worker),
        })
    }

    /// Whether a second thread steps part of the robots.
    pub fn is_split(&self) -> bool {
        self.worker.is_some()
    }

    /// The states of the current step: robots `0..at`, then robots `at..` (empty on one thread).
    pub fn parts(&self) -> (&[RobotState], &[RobotState]) {
        let tail = self.worker.as_ref().map_or(&[][..], |w| &w.tail[..]);
        (self.head.states(), tail)
    }

    /// Integrates every robot from step k to k+1 under `cmds` (one per robot, as
    /// [`Plant::step`]); `meanwhile` runs on the calling thread with the states of step k (as
    /// [`SplitPlant::parts`]) while the worker steps its part, before the calling thread steps
    /// its own.
    pub fn step_with(
        &mut self,
        cmds: &[Command],
        meanwhile: impl FnOnce(&[RobotState], &[RobotState]),
    ) -> Result<(), SplitError> {
        let Some(w) = &mut self.worker else {
            meanwhile(self.head.states(), &[]);
            return Ok(self.head.step(cmds)?);
        };
        if cmds.len() != w.at + w.tail.len() {
            return Err(PlantError::CommandCount {
                got: cmds.len(),
                robots: w.at + w.tail.len(),
            }
            .into());
        }
        w.begin(&cmds[w.at..])?;
        meanwhile(self.head.states(), &w.tail);
        let head = self.head.step(&cmds[..w.at]);
        let tail = w.finish();
        head?;
        tail
    }
}

impl Worker {
    fn start(
        mut plant: Plant,
        at: usize,
        cpu: Option<usize>,
        spin_us: u64,
    ) -> Result<Self, SplitError> {
        let (to, inbox) = bounded::<Part>(1);
        let (outbox, from) = bounded::<Part>(1);
        let n = plant.len();
        let tail = plant.states().to_vec();
        let part = Part {
            cmds: vec![Command::default(); n],
            states: tail.clone(),
            result: Ok(()),
        };
        let thread = std::thread::Builder::new()
            .name("plant-worker".into())
            .spawn(move || {
                if let Some(c) = cpu {
                    ipc_types::iox::pin_to_cpu(c);
                }
                while let Some(mut part) = recv_polling(&inbox, spin_us) {
                    part.result = plant.step(&part.cmds);
                    part.states.copy_from_slice(plant.states());
                    if outbox.send(part).is_err() {
                        break;
                    }
                }
            })
            .map_err(SplitError::Spawn)?;
        Ok(Self {
            at,
            to: Some(to),
            from,
            part: Some(part),
            tail,
            spin_us,
            thread: Some(thread),
        })
    }

    /// Hands the worker the commands of its robots and starts its step.
    fn begin(&mut self, cmds: &[Command]) -> Result<(), SplitError> {
        let mut part = self.part.take().ok_or(SplitError::WorkerGone)?;
        part.cmds.copy_from_slice(cmds);
        let to = self.to.as_ref().ok_or(SplitError::WorkerGone)?;
        to.send(part).map_err(|_| SplitError::WorkerGone)
    }

    /// Waits for the worker's step and takes its states.
    fn finish(&mut self) -> Result<(), SplitError> {
        let mut part = recv_polling(&self.from, self.spin_us).ok_or(SplitError::WorkerGone)?;
        std::mem::swap(&mut self.tail, &mut part.states);
        let result = std::mem::replace(&mut part.result, Ok(()));
        self.part = Some(part);
        Ok(result?)
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        // Closing the channel ends the worker's loop.
        self.to = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Receives from `rx`, polling for up to `spin_us` microseconds (yielding between polls, as
/// [`ipc_types::iox::spin_until`]) before it blocks; `None` once the other end is gone.
fn recv_polling<T>(rx: &Receiver<T>, spin_us: u64) -> Option<T> {
    let mut got = Err(TryRecvError::Empty);
    ipc_types::iox::spin_until(spin_us, || {
        got = rx.try_recv();
        !matches!(got, Err(TryRecvError::Empty))
    });
    match got {
        Ok(v) => Some(v),
        Err(TryRecvError::Disconnected) => None,
        Err(TryRecvError::Empty) => rx.recv().ok(),
    }
}

#[cfg(test)]
mod tests {
    use super::SplitPlant;
    use crate::{BodyParams, Level, Plant, PlantConfig, Pose};
    use ipc_types::agents_to_plant::Command;
    use ipc_types::plant_to_agents::RobotState;

    fn plant(n: u32) -> Plant {
        Plant::new(&PlantConfig {
            dt: 0.0005,
            level: Level::Dynamic,
            bodies: vec![BodyParams::default(); n as usize],
            initial: (0..n)
                .map(|i| Pose {
                    x: f64::from(i),
                    y: 2.0 * f64::from(i),
                    theta: 0.1 * f64::from(i),
                })
                .collect(),
        })
        .unwrap()
    }

    #[test]
    fn two_threads_step_bit_for_bit_like_one_and_show_the_states_of_the_step() {
        let n = 9;
        let mut one = SplitPlant::new(plant(n), 1, None, 0).unwrap();
        let mut two = SplitPlant::new(plant(n), 2, None, 50).unwrap();
        assert!(!one.is_split() && two.is_split());
        for k in 0..300u32 {
            let cmds: Vec<Command> = (0..n)
                .map(|i| Command {
                    tau_l: f64::from(i % 4) - 1.5 + f64::from(k % 5),
                    tau_a: 30.0 * f64::from(i) - 100.0,
                    ..Command::default()
                })
                .collect();
            let mut seen = (Vec::new(), Vec::new());
            let before: Vec<RobotState> = concat(one.parts());
            one.step_with(&cmds, |a, b| seen.0 = concat((a, b)))
                .unwrap();
            two.step_with(&cmds, |a, b| seen.1 = concat((a, b)))
                .unwrap();
            // `meanwhile` sees the states of step k, on one thread and on two.
            assert_eq!(seen.0, before);
            assert_eq!(seen.1, before);
            assert_eq!(concat(one.parts()), concat(two.parts()));
        }
        assert_ne!(one.parts().0[0], one.parts().0[1]);
    }

    #[test]
    fn a_wrong_command_count_is_refused_on_two_threads_too() {
        let mut two = SplitPlant::new(plant(4), 2, None, 0).unwrap();
        let err = two
            .step_with(&[Command::default(); 3], |_, _| {})
            .unwrap_err();
        assert_eq!(err.to_string(), "3 commands for 4 robots");
        // The plant still steps after the refusal.
        two.step_with(&[Command::default(); 4], |_, _| {}).unwrap();
    }

    fn concat((a, b): (&[RobotState], &[RobotState])) -> Vec<RobotState> {
        a.iter().chain(b).copied().collect()
    }
}
