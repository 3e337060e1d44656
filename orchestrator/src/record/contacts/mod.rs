//! Closest approaches and body contacts between robots, found at every step with a spatial grid
//! so that the cost stays linear in N.
//!
//! Each robot's body is taken as a disc of radius its half track `L_i` (axle centre to wheel), so
//! two robots are in **contact** while the distance between their centres is below the sum of
//! their half tracks:
//! ```text
//! d_ij = |p_i - p_j|            [px]
//! contact(i, j)  <=>  d_ij < L_i + L_j
//! ```
//! Every pair closer than the **watch distance** `h = 2 max_ij (L_i + L_j)` is measured at every
//! step; a robot with no other robot that close has no closest approach. A pair in contact over
//! consecutive steps is one contact; a pair that parts and touches again is a second one.
//!
//! The pairs come from a Verlet neighbour list: a spatial hash grid ([`grid`]) lists every pair
//! closer than `h + s` (the skin `s = h / 2`), and the list holds, exactly, until some robot has
//! moved more than `s / 2` since it was made, since two robots that each moved at most `s / 2`
//! came at most `s` closer. So a step costs one pass over the robots and one over the listed
//! pairs, and the grid is rebuilt only every `s / (2 v dt)` steps at speed `v`. Were the list to
//! pass [`CROWDED`] pairs per robot (robots piled up), the grid is searched afresh every step
//! instead. Ties go to the earliest step, then the lowest ids.
//!
//! [`Contacts::push`] allocates nothing but the record of a new contact (rare, bounded by
//! [`MAX_CONTACTS`]) and, when the list is rebuilt, a longer list than any before.

mod grid;

use grid::PairGrid;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Most contacts recorded one by one; any more are only counted.
pub const MAX_CONTACTS: usize = 1000;

/// Listed pairs per robot past which the neighbour list is given up for a fresh grid search
/// every step.
pub const CROWDED: usize = 32;

/// What the run's robots came closest to and which of them touched.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ContactSummary {
    /// The watch distance `h`: pairs closer than this are measured [px].
    pub watch_px: f64,
    /// The closest two robots over the run, if any two came closer than `watch_px`.
    pub closest: Option<Approach>,
    /// Each robot's closest approach to any other, index = robot id (`None`: never closer than
    /// `watch_px`).
    pub robots: Vec<RobotContacts>,
    /// Every contact, in the order they began (at most [`MAX_CONTACTS`]).
    pub contacts: Vec<Contact>,
    /// Contacts beyond [`MAX_CONTACTS`], counted but not listed.
    pub unlisted: u64,
}

/// Two robots at their closest.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Approach {
    /// The lower robot id.
    pub a: u32,
    /// The higher robot id.
    pub b: u32,
    /// Distance between their centres [px].
    pub distance_px: f64,
    /// The step it happened at (the first, if more than one).
    pub step: u64,
    /// Its time [s].
    pub t: f64,
}

/// One robot's closest approach and contacts.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct RobotContacts {
    /// The closest it came to another robot [px] (`None`: never closer than the watch distance).
    pub min_distance_px: Option<f64>,
    /// The robot it came closest to.
    pub nearest: Option<u32>,
    /// Contacts it took part in.
    pub contacts: u64,
    /// Time it spent touching another robot, summed over its contacts [s].
    pub contact_s: f64,
}

/// Two robots whose bodies overlapped, over consecutive steps.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Contact {
    /// The lower robot id.
    pub a: u32,
    /// The higher robot id.
    pub b: u32,
    /// The first step of the contact.
    pub first_step: u64,
    /// Its time [s].
    pub t: f64,
    /// How long it lasted: its steps times dt [s].
    pub duration_s: f64,
    /// The smallest distance between their centres during it [px].
    pub min_distance_px: f64,
    /// Where it began: the midpoint of the two centres [px].
    pub at: [f64; 2],
}

/// An ongoing contact of a pair: its index in the list (or `usize::MAX` past the cap) and the
/// last step it was seen at.
#[derive(Debug, Clone, Copy)]
struct Ongoing {
    index: usize,
    last: u64,
}

/// The running results.
#[derive(Debug, Clone)]
struct Tally {
    /// Half track of each robot [px]: `L_i`.
    half_track: Vec<f64>,
    dt: f64,
    closest: Option<Approach>,
    robots: Vec<RobotContacts>,
    listed: Vec<Contact>,
    unlisted: u64,
    /// The contacts seen at the last step, by pair (a map: piled-up robots touch in thousands).
    ongoing: HashMap<(u32, u32), Ongoing>,
    /// Steps each listed contact lasted.
    steps: Vec<u64>,
}

/// Closest approaches and contacts of a run, step by step.
#[derive(Debug, Clone)]
pub struct Contacts {
    /// The watch distance `h` [px].
    h: f64,
    /// The skin `s` [px].
    skin: f64,
    grid: PairGrid,
    /// This step's positions [px].
    now: Vec<(f64, f64)>,
    /// The positions the pair list was made at [px].
    anchor: Vec<(f64, f64)>,
    /// Pairs `(i, j)`, `i < j`, closer than `h + s` at `anchor`, sorted.
    pairs: Vec<(u32, u32)>,
    /// No list yet, or too crowded for one.
    stale: bool,
    tally: Tally,
}

impl Contacts {
    /// A tracker for robots of half tracks `half_track` [px], stepped every `dt` [s].
    pub fn new(half_track: Vec<f64>, dt: f64) -> Self {
        let n = half_track.len();
        let widest = half_track.iter().copied().fold(0.0, f64::max);
        let h = 4.0 * widest.max(f64::MIN_POSITIVE);
        let free = RobotContacts {
            min_distance_px: None,
            nearest: None,
            contacts: 0,
            contact_s: 0.0,
        };
        Self {
            h,
            skin: 0.5 * h,
            grid: PairGrid::new(n),
            now: vec![(f64::NAN, f64::NAN); n],
            anchor: vec![(f64::NAN, f64::NAN); n],
            pairs: Vec::new(),
            stale: true,
            tally: Tally {
                half_track,
                dt,
                closest: None,
                robots: vec![free; n],
                listed: Vec::new(),
                unlisted: 0,
                ongoing: HashMap::new(),
                steps: Vec::new(),
            },
        }
    }

    /// Adds step `step`, whose robot `i` is at `xy(i)` [px]. A robot at a non-finite position is
    /// left out.
    pub fn push(&mut self, step: u64, xy: impl Fn(usize) -> (f64, f64)) {
        for (i, p) in self.now.iter_mut().enumerate() {
            *p = xy(i);
        }
        if self.stale || self.moved() {
            self.rebuild();
        }
        let (h, now, tally) = (self.h, &self.now, &mut self.tally);
        if self.stale {
            // Crowded: search the grid afresh.
            self.grid.each_pair(now, h, |i, j, d| {
                let (a, b) = if i < j { (i, j) } else { (j, i) };
                tally.near(step, a, b, d, (now[a], now[b]));
            });
        } else {
            for &(i, j) in &self.pairs {
                let (p, q) = (now[i as usize], now[j as usize]);
                let d = grid::distance(p, q);
                if d < h {
                    tally.near(step, i as usize, j as usize, d, (p, q));
                }
            }
        }
        tally.ongoing.retain(|_, o| o.last == step);
    }

    /// Whether some robot moved more than half the skin since the list was made, or became
    /// finite or non-finite.
    fn moved(&self) -> bool {
        let limit = (0.5 * self.skin).powi(2);
        let finite = |q: &(f64, f64)| q.0.is_finite() && q.1.is_finite();
        self.now
            .iter()
            .zip(&self.anchor)
            .any(|(p, a)| match (finite(p), finite(a)) {
                (true, true) => (p.0 - a.0).powi(2) + (p.1 - a.1).powi(2) > limit,
                (false, false) => false,
                _ => true,
            })
    }

    /// Lists the pairs closer than `h + s` now; too many, and the list is left stale.
    fn rebuild(&mut self) {
        self.anchor.copy_from_slice(&self.now);
        let cap = CROWDED * self.now.len().max(1);
        let pairs = &mut self.pairs;
        pairs.clear();
        self.grid
            .each_pair(&self.now, self.h + self.skin, |i, j, _| {
                if pairs.len() <= cap {
                    pairs.push((i.min(j) as u32, i.max(j) as u32));
                }
            });
        self.stale = pairs.len() > cap;
        if self.stale {
            pairs.clear();
        }
        pairs.sort_unstable();
    }

    /// The results of every step pushed so far.
    pub fn finish(self) -> ContactSummary {
        self.tally.finish(self.h)
    }
}

impl Tally {
    /// Records robots `i < j` at distance `d` < h, at positions `pq`.
    #[inline]
    fn near(&mut self, step: u64, i: usize, j: usize, d: f64, pq: ((f64, f64), (f64, f64))) {
        // Each keeps the smallest (distance, other id), the run the smallest (distance, step,
        // ids): whatever order the pairs of a step come in.
        for (r, other) in [(i, j), (j, i)] {
            let rc = &mut self.robots[r];
            let closer = match (rc.min_distance_px, rc.nearest) {
                (Some(m), Some(o)) => d.total_cmp(&m).then(other.cmp(&(o as usize))).is_lt(),
                _ => true,
            };
            if closer {
                rc.min_distance_px = Some(d);
                rc.nearest = Some(other as u32);
            }
        }
        let better = |c: &Approach| {
            let was = (c.step, c.a as usize, c.b);
            d.total_cmp(&c.distance_px)
                .then((step, i, j as u32).cmp(&was))
                .is_lt()
        };
        if self.closest.as_ref().is_none_or(better) {
            self.closest = Some(Approach {
                a: i as u32,
                b: j as u32,
                distance_px: d,
                step,
                t: step as f64 * self.dt,
            });
        }
        if d < self.half_track[i] + self.half_track[j] {
            self.touching(step, i, j, d, pq);
        }
    }

    /// Robots `i < j` touch at `step`: extends their ongoing contact or begins one.
    #[cold]
    fn touching(&mut self, step: u64, i: usize, j: usize, d: f64, pq: ((f64, f64), (f64, f64))) {
        let (a, b) = (i as u32, j as u32);
        for r in [i, j] {
            self.robots[r].contact_s += self.dt;
        }
        if let Some(o) = self.ongoing.get_mut(&(a, b)) {
            o.last = step;
            if let Some(c) = self.listed.get_mut(o.index) {
                c.min_distance_px = c.min_distance_px.min(d);
                self.steps[o.index] += 1;
            }
            return;
        }
        for r in [i, j] {
            self.robots[r].contacts += 1;
        }
        let index = if self.listed.len() < MAX_CONTACTS {
            self.listed.push(Contact {
                a,
                b,
                first_step: step,
                t: step as f64 * self.dt,
                duration_s: 0.0,
                min_distance_px: d,
                at: [0.5 * (pq.0.0 + pq.1.0), 0.5 * (pq.0.1 + pq.1.1)],
            });
            self.steps.push(1);
            self.listed.len() - 1
        } else {
            self.unlisted += 1;
            usize::MAX
        };
        self.ongoing.insert((a, b), Ongoing { index, last: step });
    }

    /// The summary, `h` being the watch distance [px].
    fn finish(mut self, h: f64) -> ContactSummary {
        for (c, &s) in self.listed.iter_mut().zip(&self.steps) {
            c.duration_s = s as f64 * self.dt;
        }
        ContactSummary {
            watch_px: h,
            closest: self.closest,
            robots: self.robots,
            contacts: self.listed,
            unlisted: self.unlisted,
        }
    }
}

#[cfg(test)]
mod tests;
