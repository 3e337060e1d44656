//! A run's steps as Foxglove channels, the same for the live view (`formation run --foxglove`,
//! `formation replay`) and the MCAP export (`log.mcap`). Every message is protobuf encoded with
//! its schema in the channel, and logged at `log_time` = the step's simulated time
//! (`step * dt` in nanoseconds), so Foxglove's timeline shows seconds of the run.
//!
//! | topic | schema | per step |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms`: `world` -> `robot_<i>` for every robot | 1 |
//! | `/scene` | `foxglove.SceneUpdate` ([`scene`]): bodies, headings, parent lines, slots, path | 1 |
//! | `/links` | `formation.Links`: follower, parent, dropped, delay, age of every link | 1 |
//! | `/robot_<i>/pose` | `foxglove.PoseInFrame` in frame `world` | 1 per robot |
//! | `/robot_<i>/command` | `formation.CommandMsg` | 1 per robot |
//! | `/robot_<i>/error` | `formation.FormationError`: parent, l, phi, err_l, err_phi | 1 per follower |
//! | `/events` | `foxglove.Log`: each planned event at its step (a failure as a warning) | 1 per event |
//!
//! A follower's parent and slot are those of the step ([`crate::record::tree`]); a robot whose
//! controller has stopped is drawn grey, with no parent line, slot or error.
//!
//! Building the messages is pure; logging them hands them to whatever sinks the
//! [`foxglove::Context`] has (a WebSocket server, an MCAP writer).

pub mod messages;
pub mod scene;

pub use scene::SceneInfo;

use crate::record::clock::Clock;
use crate::record::export::rows::derived;
use crate::record::log::{LogHeader, StepRecord};
use crate::record::tree::Tree;
use foxglove::messages::{FrameTransforms, PoseInFrame, SceneUpdate};
use foxglove::{Channel, Context, PartialMetadata};
use messages::{CommandMsg, FormationError, Links};
use std::sync::{Arc, Mutex, PoisonError};

/// The channels of one robot.
struct RobotChannels {
    pose: Channel<PoseInFrame>,
    command: Channel<CommandMsg>,
    error: Option<Channel<FormationError>>,
}

/// Every channel of a run, in one [`Context`].
pub struct Channels {
    tf: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
    links: Channel<Links>,
    events: Channel<foxglove::messages::Log>,
    /// The run's planned events, in step order.
    event_list: Vec<crate::spec::EventInfo>,
    robots: Vec<RobotChannels>,
    clock: Clock,
    /// The tree at the step last logged, the scene drawn with it (the events change both) and
    /// how many events were logged; locked only by the one thread that logs.
    scene_state: Mutex<(Tree, SceneInfo, usize)>,
}

impl Channels {
    /// Creates (advertises) every channel of a run with `header`'s robots in `ctx`.
    pub fn new(ctx: &Arc<Context>, header: &LogHeader, info: SceneInfo) -> Self {
        let robots = header
            .parents
            .iter()
            .enumerate()
            .map(|(i, p)| RobotChannels {
                pose: ctx.channel_builder(format!("/robot_{i}/pose")).build(),
                command: ctx.channel_builder(format!("/robot_{i}/command")).build(),
                error: p.map(|_| ctx.channel_builder(format!("/robot_{i}/error")).build()),
            })
            .collect();
        Self {
            tf: ctx.channel_builder("/tf").build(),
            scene: ctx.channel_builder("/scene").build(),
            links: ctx.channel_builder("/links").build(),
            events: ctx.channel_builder("/events").build(),
            event_list: header.events.clone(),
            robots,
            clock: Clock::new(header.dt),
            scene_state: Mutex::new((Tree::of_header(header), info, 0)),
        }
    }

    /// The log time of `step` [ns].
    pub fn nanos(&self, step: u64) -> u64 {
        self.clock.nanos(step)
    }

    /// Logs every message of `rec` at its simulated time; the scene carries the reference path
    /// when `with_reference`. A channel nobody listens to (no client subscribed to it) is
    /// skipped before its message is built. Returns the messages logged.
    pub fn log(&self, rec: &StepRecord, with_reference: bool) -> u64 {
        let ns = self.nanos(rec.step);
        let at = || PartialMetadata::with_log_time(ns);
        let e = &rec.entries;
        let mut count = 0;
        let mut state = self
            .scene_state
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let (tree, info, events_done) = &mut *state;
        if rec.step >= tree.next_step {
            tree.at_record(rec);
            info.follow(tree);
        }
        while let Some(ev) = self
            .event_list
            .get(*events_done)
            .filter(|e| e.step <= rec.step)
        {
            let t = self.nanos(ev.step);
            let meta = PartialMetadata::with_log_time(t);
            self.events.log_with_meta(&messages::event_log(ev, t), meta);
            *events_done += 1;
            count += 1;
        }
        if self.tf.has_sinks() {
            self.tf.log_with_meta(&messages::transforms(e, ns), at());
            count += 1;
        }
        if self.scene.has_sinks() {
            let scene = scene::scene_update(info, e, ns, with_reference);
            self.scene.log_with_meta(&scene, at());
            count += 1;
        }
        let mut links = Vec::new();
        for (i, r) in self.robots.iter().enumerate().take(e.len()) {
            if r.pose.has_sinks() {
                r.pose
                    .log_with_meta(&messages::pose_in_frame(&e[i], ns), at());
                count += 1;
            }
            if r.command.has_sinks() {
                r.command.log_with_meta(&messages::command(&e[i].cmd), at());
                count += 1;
            }
            let Some(d) = derived(tree, rec.step, i, e) else {
                continue;
            };
            if let Some(ch) = r.error.as_ref().filter(|c| c.has_sinks()) {
                ch.log_with_meta(&messages::error(&d), at());
                count += 1;
            }
            links.push(messages::link(i, &d, &e[i].cmd));
        }
        if self.links.has_sinks() {
            self.links.log_with_meta(&Links { links }, at());
            count += 1;
        }
        count
    }
}
