//! Watching a running multi-process run: take every log record in step order into the sink,
//! and stop the run when a process exits, a step misses its deadline, the outside controllers
//! do not come, or a stop is asked for. Then, after a clean end, let the processes go.

use super::launch::{Running, describe_exit};
use super::start::{Ipc, Layout};
use super::{ProcessOptions, live};
use crate::record::metrics::KilledProcess;
use crate::record::sink::Recorded;
use crate::run::RunSink;
use crate::run::{LockstepError, ProcessError, Progress, RunError, signals};
use ipc_types::plant_to_orchestrator::Stall;
use std::time::{Duration, Instant};

/// How long a step may take before the run counts as hung.
#[derive(Debug, Clone, Copy)]
pub(super) struct Deadlines {
    /// For step 0: the processes start and connect (and outside controllers with them).
    pub startup: Duration,
    /// For every later step: the deadline, plus the period of a paced step (its wait for its
    /// time is not a hang).
    pub step: Duration,
}

impl Deadlines {
    /// The deadlines of a run of `layout` under `popts`, paced at `realtime` with step `dt`.
    pub fn of(layout: &Layout, popts: &ProcessOptions, realtime: Option<f64>, dt: f64) -> Self {
        let startup = if popts.live.external.is_empty() {
            Duration::from_secs(30) + Duration::from_millis(20 * layout.groups.len() as u64)
        } else {
            popts.live.external_timeout() + popts.step_deadline
        };
        let period = realtime.map_or(Duration::ZERO, |f| Duration::from_secs_f64(dt / f));
        Self {
            startup,
            step: popts.step_deadline + period,
        }
    }
}

/// How the watch ended.
pub(super) struct Outcome {
    /// The run failed (or was interrupted) at the step it names.
    pub failure: Option<RunError>,
    /// The sink stopped the run (divergence, or the log writer failed): the processes are
    /// stopped without waiting for them to end by themselves.
    pub stop_now: bool,
    /// The agent processes killed as planned (every robot they hosted failed).
    pub killed: Vec<KilledProcess>,
}

/// The run as the watch sees it.
pub(super) struct Watch<'a> {
    pub ipc: &'a Ipc,
    pub sink: &'a mut RunSink,
    pub running: &'a mut Running,
    pub layout: &'a Layout,
    pub popts: &'a ProcessOptions,
    pub deadlines: Deadlines,
    /// The run's last step.
    pub steps: u64,
    /// Every commands publisher of a run with outside controllers has connected (once seen,
    /// it stays set).
    pub all_connected: bool,
    /// The agent processes of `layout.departures` killed so far.
    pub killed: Vec<KilledProcess>,
}

/// What the records said: go on, the run is over (cleanly or stopped by the sink), or failed.
enum Taken {
    Some,
    None,
    Done,
    StopNow,
    Failed(RunError),
}

impl Watch<'_> {
    /// Takes every log record that has arrived into the sink; `next` is the step due.
    fn take_records(&mut self, next: &mut u64) -> Taken {
        let mut got = Taken::None;
        loop {
            let sample = match self.ipc.log_sub.receive() {
                Ok(Some(s)) => s,
                Ok(None) => return got,
                Err(e) => {
                    return Taken::Failed(
                        ProcessError::from(LockstepError::Receive(format!("{e:?}"))).into(),
                    );
                }
            };
            let step = sample.user_header().step;
            if step != *next {
                return Taken::Failed(
                    ProcessError::from(LockstepError::OutOfOrder {
                        got: step,
                        due: *next,
                    })
                    .into(),
                );
            }
            let recorded = self.sink.record(step, sample.payload());
            drop(sample);
            match recorded {
                Recorded::Kept => {}
                // The writer failed (its error comes from sink.finish), or the run diverged.
                Recorded::WriterStopped | Recorded::Diverged => return Taken::StopNow,
            }
            *next += 1;
            self.kill_departed(*next);
            if step == self.steps {
                return Taken::Done;
            }
            got = Taken::Some;
        }
    }

    /// Kills the agent processes whose robots have all failed by step `next`, now that every
    /// command of step `next - 1` is in (their last).
    fn kill_departed(&mut self, next: u64) {
        while let Some(&(step, group)) = self.layout.departures.get(self.killed.len())
            && step <= next
        {
            // procs[0] is the plant, then one process per group, then one bridge per host.
            let exit = self.running.kill_planned(1 + group);
            self.killed.push(KilledProcess {
                process: self.running.procs[1 + group].what.clone(),
                step,
                exit,
            });
        }
    }

    /// Why the step `next` is overdue, when it is.
    fn overdue(&self, next: u64, waited: Duration, stall: Option<Stall>) -> Option<RunError> {
        if next == 0
            && waited > self.popts.live.external_timeout()
            && let Some(e) = live::not_connected(
                &self.popts.live,
                live::commands_publishers(&self.ipc.sv),
                self.layout.publishers,
            )
        {
            return Some(e.into());
        }
        // Once every outside controller is connected, step 0 has the deadline of any step, from
        // then on (the watch restarts its clock at that moment): a connected controller whose
        // command is missing is a hang, not a controller still to come.
        let limit = if next == 0 && !self.all_connected {
            self.deadlines.startup
        } else {
            self.deadlines.step
        };
        if waited <= limit {
            return None;
        }
        let e = match stall {
            Some(s) if s.step == next => ProcessError::NoCommand {
                robots: s
                    .robots
                    .iter()
                    .copied()
                    .filter(|&r| r != u32::MAX)
                    .collect(),
                missing: s.missing,
                step: next,
                limit,
            },
            _ => ProcessError::NoProgress { step: next, limit },
        };
        Some(e.into())
    }

    /// Watches the run until its last record, a failure, or `stop`.
    pub fn run(mut self, progress: &mut Progress, stop: &dyn Fn() -> bool) -> Outcome {
        let (failure, stop_now) = self.watch(progress, stop);
        Outcome {
            failure,
            stop_now,
            killed: self.killed,
        }
    }

    fn watch(
        &mut self,
        progress: &mut Progress,
        stop: &dyn Fn() -> bool,
    ) -> (Option<RunError>, bool) {
        let mut next = 0u64; // the next step whose record we expect
        let mut last_progress = Instant::now();
        let mut last_stall: Option<Stall> = None;
        let mut resumed = signals::resumed_count();
        let ended = |failure, stop_now| (failure, stop_now);
        for polls in 1u64.. {
            match self.take_records(&mut next) {
                Taken::Done => return ended(None, false),
                Taken::StopNow => return ended(None, true),
                Taken::Failed(e) => return ended(Some(e), false),
                Taken::Some => {
                    last_progress = Instant::now();
                    progress.update(next);
                }
                Taken::None => {}
            }
            while let Ok(Some(s)) = self.ipc.stall_sub.receive() {
                last_stall = Some(*s.payload());
            }
            // Every publisher is there, or was: the plant reports a stall of step 0 only once it
            // has seen them all and sent step 0's states (a controller that leaves at once is
            // gone before a count of the publishers would see it).
            if next == 0
                && !self.all_connected
                && !self.popts.live.external.is_empty()
                && (last_stall.is_some_and(|s| s.step == 0)
                    || live::commands_publishers(&self.ipc.sv) >= self.layout.publishers)
            {
                self.all_connected = true;
                last_progress = Instant::now();
            }
            if polls.is_multiple_of(8)
                && let Some((i, status)) = self.running.failed()
            {
                let e = ProcessError::Exited {
                    what: self.running.procs[i].what.clone(),
                    how: describe_exit(status),
                    step: next,
                };
                return ended(Some(e.into()), false);
            }
            if let Some(e) = self.overdue(next, last_progress.elapsed(), last_stall) {
                return ended(Some(e), false);
            }
            if stop() {
                let e = RunError::Interrupted {
                    step: next,
                    signal: signals::stop_signal(),
                };
                return ended(Some(e), false);
            }
            if signals::resumed_count() != resumed {
                // The run was suspended (Ctrl-Z): the pause is not a hang.
                resumed = signals::resumed_count();
                last_progress = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        unreachable!("the watch loop ends by returning")
    }
}

/// After the last record: lets the plant go (it waits for its standard input to close), then
/// waits up to 5 s for every process to end by itself; the first that fails is the run's failure.
pub(super) fn let_go(running: &mut Running) -> Option<RunError> {
    running.plant_stdin = None;
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut failure = None;
    for p in running.procs.iter_mut().filter(|p| !p.done) {
        loop {
            match p.child.try_wait() {
                Ok(Some(s)) if !s.success() => {
                    failure.get_or_insert_with(|| {
                        ProcessError::ExitedAfter {
                            what: p.what.clone(),
                            how: describe_exit(s),
                        }
                        .into()
                    });
                    break;
                }
                Ok(Some(_)) | Err(_) => break,
                Ok(None) if Instant::now() > deadline => break,
                Ok(None) => std::thread::sleep(Duration::from_millis(1)),
            }
        }
    }
    failure
}
