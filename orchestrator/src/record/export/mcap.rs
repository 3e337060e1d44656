//! `log.mcap`: the run as a Foxglove recording, every message JSON encoded, `log_time` =
//! `step * dt` in nanoseconds (so the same log gives the same bytes).
//!
//! | topic | schema | per kept step |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms`: `world` -> `robot_<i>` for every robot | 1 |
//! | `/robot_<i>/pose` | `foxglove.PoseInFrame` in frame `world` | 1 per robot |
//! | `/robot_<i>/command` | `formation.Command`: mode, v_d, w_d, r_v, r_w, tau_l, tau_a, m_hat, i_hat, parent_age | 1 per robot |
//! | `/robot_<i>/error` | `formation.FormationError`: parent, l, phi, err_l, err_phi, link_dropped, link_delay | 1 per follower |
//!
//! Lengths are the simulator's pixels (one Foxglove metre = one px); angles are radians; the
//! heading theta is the rotation about +z, `(0, 0, sin(theta/2), cos(theta/2))`.

use super::Sink;
use super::rows::{Clock, Derived, derived};
use crate::record::log::{LogHeader, StepRecord};
use ipc_types::LogEntry;
use mcap::records::MessageHeader;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

const POSE_SCHEMA: &str = r#"{"title":"foxglove.PoseInFrame","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"pose":{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}}"#;

const TF_SCHEMA: &str = r#"{"title":"foxglove.FrameTransforms","type":"object","properties":{"transforms":{"type":"array","items":{"type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"rotation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}}}"#;

const COMMAND_SCHEMA: &str = r#"{"title":"formation.Command","type":"object","properties":{"mode":{"type":"integer","description":"0 leader, 1 turning, 2 straight, 3 law U"},"v_d":{"type":"number","description":"px/s"},"w_d":{"type":"number","description":"rad/s"},"r_v":{"type":"number","description":"px/s^2"},"r_w":{"type":"number","description":"rad/s^2"},"tau_l":{"type":"number","description":"kg px/s^2"},"tau_a":{"type":"number","description":"kg px^2/s^2"},"m_hat":{"type":"number","description":"kg"},"i_hat":{"type":"number","description":"kg px^2"},"parent_age":{"type":"integer","description":"steps"}}}"#;

const ERROR_SCHEMA: &str = r#"{"title":"formation.FormationError","type":"object","properties":{"parent":{"type":"integer"},"l":{"type":"number","description":"px"},"phi":{"type":"number","description":"rad"},"err_l":{"type":"number","description":"l - l_d, px"},"err_phi":{"type":"number","description":"wrap(phi - phi_d), rad"},"link_dropped":{"type":"integer"},"link_delay":{"type":["integer","null"],"description":"steps"}}}"#;

#[derive(Serialize)]
struct Time {
    sec: u64,
    nsec: u64,
}

#[derive(Serialize)]
struct Vec3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Quat {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct Pose {
    position: Vec3,
    orientation: Quat,
}

#[derive(Serialize)]
struct PoseInFrame<'a> {
    timestamp: Time,
    frame_id: &'a str,
    pose: Pose,
}

#[derive(Serialize)]
struct Transform<'a> {
    timestamp: Time,
    parent_frame_id: &'a str,
    child_frame_id: String,
    translation: Vec3,
    rotation: Quat,
}

#[derive(Serialize)]
struct Transforms<'a> {
    transforms: Vec<Transform<'a>>,
}

#[derive(Serialize)]
struct CommandMsg {
    mode: u32,
    v_d: f64,
    w_d: f64,
    r_v: f64,
    r_w: f64,
    tau_l: f64,
    tau_a: f64,
    m_hat: f64,
    i_hat: f64,
    parent_age: u64,
}

#[derive(Serialize)]
struct ErrorMsg {
    parent: u32,
    l: f64,
    phi: f64,
    err_l: f64,
    err_phi: f64,
    link_dropped: u8,
    link_delay: Option<u64>,
}

fn yaw(theta: f64) -> Quat {
    let (s, c) = (theta / 2.0).sin_cos();
    Quat {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

fn pose(e: &LogEntry) -> Pose {
    Pose {
        position: Vec3 {
            x: e.state.x,
            y: e.state.y,
            z: 0.0,
        },
        orientation: yaw(e.state.theta),
    }
}

/// The channel ids of one robot.
struct RobotChannels {
    pose: u16,
    command: u16,
    error: Option<u16>,
}

/// Writes the MCAP recording.
pub struct McapSink<W: Write + Seek> {
    writer: mcap::Writer<W>,
    header: LogHeader,
    clock: Clock,
    tf: u16,
    robots: Vec<RobotChannels>,
    sequence: u32,
    messages: u64,
}

impl<W: Write + Seek> McapSink<W> {
    /// Starts a recording on `out` with every schema and channel.
    pub fn new(out: W, header: &LogHeader) -> Result<Self, String> {
        let opts = mcap::WriteOptions::new()
            .compression(None)
            .library(format!("formation {}", env!("CARGO_PKG_VERSION")));
        let mut w = opts.create(out).map_err(|e| e.to_string())?;
        let mut schema = |name: &str, data: &str| w.add_schema(name, "jsonschema", data.as_bytes());
        let ids = (|| {
            Ok::<_, mcap::McapError>((
                schema("foxglove.PoseInFrame", POSE_SCHEMA)?,
                schema("foxglove.FrameTransforms", TF_SCHEMA)?,
                schema("formation.Command", COMMAND_SCHEMA)?,
                schema("formation.FormationError", ERROR_SCHEMA)?,
            ))
        })()
        .map_err(|e| e.to_string())?;
        let (pose_s, tf_s, cmd_s, err_s) = ids;
        let meta = BTreeMap::new();
        let mut channel = |s, topic: &str| w.add_channel(s, topic, "json", &meta);
        let tf = channel(tf_s, "/tf").map_err(|e| e.to_string())?;
        let mut robots = Vec::new();
        for (i, p) in header.parents.iter().enumerate() {
            let r = (|| {
                Ok::<_, mcap::McapError>(RobotChannels {
                    pose: channel(pose_s, &format!("/robot_{i}/pose"))?,
                    command: channel(cmd_s, &format!("/robot_{i}/command"))?,
                    error: match p {
                        Some(_) => Some(channel(err_s, &format!("/robot_{i}/error"))?),
                        None => None,
                    },
                })
            })()
            .map_err(|e| e.to_string())?;
            robots.push(r);
        }
        Ok(Self {
            writer: w,
            header: header.clone(),
            clock: Clock::new(header.dt),
            tf,
            robots,
            sequence: 0,
            messages: 0,
        })
    }

    fn put<T: Serialize>(&mut self, channel: u16, ns: u64, msg: &T) -> Result<(), String> {
        let data = serde_json::to_vec(msg).map_err(|e| e.to_string())?;
        let h = MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: ns,
            publish_time: ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.messages += 1;
        self.writer
            .write_to_known_channel(&h, &data)
            .map_err(|e| e.to_string())
    }

    fn robot(&mut self, rec: &StepRecord, i: usize, ns: u64) -> Result<(), String> {
        let time = || Time {
            sec: ns / 1_000_000_000,
            nsec: ns % 1_000_000_000,
        };
        let e = &rec.entries[i];
        let msg = PoseInFrame {
            timestamp: time(),
            frame_id: "world",
            pose: pose(e),
        };
        self.put(self.robots[i].pose, ns, &msg)?;
        let c = &e.cmd;
        let cmd = CommandMsg {
            mode: c.mode,
            v_d: c.v_d,
            w_d: c.w_d,
            r_v: c.r_v,
            r_w: c.r_w,
            tau_l: c.tau_l,
            tau_a: c.tau_a,
            m_hat: c.m_hat,
            i_hat: c.i_hat,
            parent_age: c.parent_age,
        };
        self.put(self.robots[i].command, ns, &cmd)?;
        if let (Some(ch), Some(d)) = (
            self.robots[i].error,
            derived(&self.header, rec.step, i, &rec.entries),
        ) {
            self.put(ch, ns, &error_msg(&d))?;
        }
        Ok(())
    }
}

fn error_msg(d: &Derived) -> ErrorMsg {
    ErrorMsg {
        parent: d.parent,
        l: d.l,
        phi: d.phi,
        err_l: d.err_l,
        err_phi: d.err_phi,
        link_dropped: d.link_dropped,
        link_delay: d.link_delay,
    }
}

impl<W: Write + Seek> Sink for McapSink<W> {
    fn record(&mut self, rec: &StepRecord) -> Result<(), String> {
        let ns = self.clock.nanos(rec.step);
        let transforms = rec
            .entries
            .iter()
            .enumerate()
            .map(|(i, e)| Transform {
                timestamp: Time {
                    sec: ns / 1_000_000_000,
                    nsec: ns % 1_000_000_000,
                },
                parent_frame_id: "world",
                child_frame_id: format!("robot_{i}"),
                translation: pose(e).position,
                rotation: yaw(e.state.theta),
            })
            .collect();
        self.put(self.tf, ns, &Transforms { transforms })?;
        for i in 0..rec.entries.len() {
            self.robot(rec, i, ns)?;
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<u64, String> {
        self.writer.finish().map_err(|e| e.to_string())?;
        let messages = self.messages;
        super::flush(self.writer.into_inner())?;
        Ok(messages)
    }
}
