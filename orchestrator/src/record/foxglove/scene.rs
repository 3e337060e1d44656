//! `/scene`: what the 3D panel draws of one step. Every robot's body is a box as wide as its
//! wheel track, coloured by role (leader red, followers blue), with an arrow for its heading and a
//! line to its parent; each follower's slot is a translucent ghost box where it should be (at
//! the parent's heading); the leader's reference path is a green line over the whole run.

use super::messages::{WORLD, pose, timestamp, yaw};
use crate::record::log::LogHeader;
use crate::spec::RunSpec;
use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, LinePrimitive, Point3, Pose, SceneEntity, SceneUpdate,
    Vector3, line_primitive,
};
use ipc_types::LogEntry;

/// Points of the reference path drawn.
const REFERENCE_POINTS: usize = 200;
/// Half track of a robot whose body is unknown (no scenario beside the log) [px].
const DEFAULT_HALF_TRACK: f64 = 10.0;

/// What the scene needs besides the states: the tree, the slots, the bodies and the path.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneInfo {
    /// Each robot's parent (`None` for the leader).
    pub parents: Vec<Option<u32>>,
    /// Each follower's slot `(l_d [px], phi_d [rad])`.
    pub slots: Vec<Option<(f64, f64)>>,
    /// Each robot's half wheel track [px].
    pub half_track: Vec<f64>,
    /// The leader's reference path over the run, `(x, y)` [px]; empty when unknown.
    pub reference: Vec<(f64, f64)>,
    /// Robots whose controller has stopped (a `fail` event): grey, with no parent line or slot.
    pub stopped: Vec<bool>,
}

impl SceneInfo {
    /// The scene of a run of `spec`.
    pub fn of(spec: &RunSpec) -> Self {
        let duration = spec.duration();
        let reference = spec
            .agents
            .iter()
            .find_map(|a| a.plan().and_then(Result::ok))
            .map(|s| {
                (0..=REFERENCE_POINTS)
                    .map(|k| {
                        let r = s.at(duration * k as f64 / REFERENCE_POINTS as f64);
                        (r.x, r.y)
                    })
                    .collect()
            })
            .unwrap_or_default();
        Self {
            parents: spec.parents(),
            slots: spec.slots(),
            half_track: spec.plant.bodies.iter().map(|b| b.half_track).collect(),
            reference,
            stopped: vec![false; spec.robots()],
        }
    }

    /// Takes each robot's parent, slot and stop from `tree` (at the step being drawn).
    pub fn follow(&mut self, tree: &crate::record::tree::Tree) {
        self.parents.clone_from(&tree.parent);
        self.slots.clone_from(&tree.slot);
        for (s, t) in self.stopped.iter_mut().zip(&tree.stopped) {
            *s = t.is_some();
        }
    }

    /// The scene of a log alone: no path, bodies of [`DEFAULT_HALF_TRACK`].
    pub fn of_header(h: &LogHeader) -> Self {
        Self {
            parents: h.parents.clone(),
            slots: h.slots.clone(),
            half_track: vec![DEFAULT_HALF_TRACK; h.parents.len()],
            reference: Vec::new(),
            stopped: vec![false; h.parents.len()],
        }
    }

    /// The scene of the run in `dir`: from its `scenario.toml` when that loads and has the
    /// log's robots, else from the log alone.
    pub fn of_run_dir(dir: &std::path::Path, header: &LogHeader) -> Self {
        crate::scenario::load_file(
            &dir.join("scenario.toml"),
            &crate::scenario::Overrides::default(),
        )
        .ok()
        .filter(|l| l.spec.robots() == header.parents.len())
        .map_or_else(|| Self::of_header(header), |l| Self::of(&l.spec))
    }

    fn half_track(&self, i: usize) -> f64 {
        self.half_track
            .get(i)
            .copied()
            .unwrap_or(DEFAULT_HALF_TRACK)
    }
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

fn role_colour(leader: bool, a: f64) -> Color {
    if leader {
        rgba(0.90, 0.25, 0.20, a)
    } else {
        rgba(0.15, 0.45, 0.95, a)
    }
}

fn point(x: f64, y: f64) -> Point3 {
    Point3 { x, y, z: 0.0 }
}

fn body(at: Pose, half_track: f64, colour: Color) -> CubePrimitive {
    CubePrimitive {
        pose: Some(at),
        size: Some(Vector3 {
            x: 2.4 * half_track,
            y: 2.0 * half_track,
            z: half_track,
        }),
        color: Some(colour),
    }
}

fn line(points: Vec<Point3>, thickness: f64, colour: Color) -> LinePrimitive {
    LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        pose: None,
        thickness,
        scale_invariant: true,
        points,
        color: Some(colour),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

fn entity(id: String, ns: u64) -> SceneEntity {
    SceneEntity {
        timestamp: Some(timestamp(ns)),
        frame_id: WORLD.into(),
        id,
        ..SceneEntity::default()
    }
}

/// Robot `i`'s body, heading and line to its parent.
fn robot(info: &SceneInfo, entries: &[LogEntry], i: usize, ns: u64) -> SceneEntity {
    let e = &entries[i];
    let h = info.half_track(i);
    let stopped = info.stopped.get(i).copied().unwrap_or(false);
    let parent = info.parents.get(i).copied().flatten();
    let colour = if stopped {
        rgba(0.5, 0.5, 0.5, 1.0)
    } else {
        role_colour(parent.is_none(), 1.0)
    };
    let parent = parent.filter(|_| !stopped);
    let mut ent = entity(format!("robot_{i}"), ns);
    ent.cubes.push(body(pose(e), h, colour));
    ent.arrows.push(ArrowPrimitive {
        pose: Some(pose(e)),
        shaft_length: 2.5 * h,
        shaft_diameter: 0.3 * h,
        head_length: 0.8 * h,
        head_diameter: 0.8 * h,
        color: Some(rgba(1.0, 0.85, 0.1, 1.0)),
    });
    if let Some(p) = parent.and_then(|p| entries.get(p as usize)) {
        ent.lines.push(line(
            vec![point(e.state.x, e.state.y), point(p.state.x, p.state.y)],
            1.5,
            rgba(0.6, 0.6, 0.6, 0.8),
        ));
    }
    ent
}

/// Follower `i`'s slot as a ghost: where it should be, at its parent's heading.
fn ghost(info: &SceneInfo, entries: &[LogEntry], i: usize, ns: u64) -> Option<SceneEntity> {
    if info.stopped.get(i).copied().unwrap_or(false) {
        return None;
    }
    let p = &entries[info.parents.get(i).copied().flatten()? as usize].state;
    let (l_d, phi_d) = info.slots.get(i).copied().flatten()?;
    let (s, c) = p.theta.sin_cos();
    let (lx, ly) = (l_d * phi_d.cos(), l_d * phi_d.sin());
    let at = Pose {
        position: Some(Vector3 {
            x: p.x + lx * c - ly * s,
            y: p.y + lx * s + ly * c,
            z: 0.0,
        }),
        orientation: Some(yaw(p.theta)),
    };
    let mut ent = entity(format!("slot_{i}"), ns);
    ent.cubes
        .push(body(at, info.half_track(i), role_colour(false, 0.25)));
    Some(ent)
}

/// The scene of one step; the reference path only when `with_reference` (it never changes, and
/// an entity stays until replaced).
pub fn scene_update(
    info: &SceneInfo,
    entries: &[LogEntry],
    ns: u64,
    with_reference: bool,
) -> SceneUpdate {
    let mut entities: Vec<SceneEntity> = (0..entries.len())
        .map(|i| robot(info, entries, i, ns))
        .collect();
    entities.extend((0..entries.len()).filter_map(|i| ghost(info, entries, i, ns)));
    if with_reference && !info.reference.is_empty() {
        let mut ent = entity("reference".into(), ns);
        let pts = info.reference.iter().map(|&(x, y)| point(x, y)).collect();
        ent.lines.push(line(pts, 1.0, rgba(0.2, 0.75, 0.3, 0.9)));
        entities.push(ent);
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}
