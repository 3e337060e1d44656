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
//! The grid's cells are `h = 2 max_ij (L_i + L_j)` wide, and every pair in the same or
//! neighbouring cells is measured, so every pair closer than `h` (the **watch distance**) is
//! found; a robot with no other robot that close has no closest approach. A pair in contact over
//! consecutive steps is one contact; a pair that parts and touches again is a second one.
//!
//! [`Contacts::push`] allocates nothing but the record of a new contact, which is rare and
//! bounded by [`MAX_CONTACTS`].

use serde::{Deserialize, Serialize};

/// Most contacts recorded one by one; any more are only counted.
pub const MAX_CONTACTS: usize = 1000;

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

/// An ongoing contact: its index in `contacts` (or `usize::MAX` past the cap) and the last step
/// it was seen at.
#[derive(Debug, Clone, Copy)]
struct Ongoing {
    a: u32,
    b: u32,
    index: usize,
    last: u64,
}

/// The per-step grid and the running results.
#[derive(Debug, Clone)]
pub struct Contacts {
    /// Sum of half tracks of each robot [px]: `L_i`.
    half_track: Vec<f64>,
    /// Cell width [px].
    h: f64,
    /// Bucket mask (`buckets - 1`, a power of two).
    mask: u64,
    /// Each robot's cell.
    cell: Vec<(i64, i64)>,
    /// Start of each bucket in `order` (`buckets + 1` entries).
    start: Vec<u32>,
    /// Robot ids sorted by bucket.
    order: Vec<u32>,
    /// Each robot's bucket.
    bucket: Vec<u32>,
    dt: f64,
    closest: Option<Approach>,
    robots: Vec<RobotContacts>,
    listed: Vec<Contact>,
    unlisted: u64,
    ongoing: Vec<Ongoing>,
    /// Steps each listed contact lasted.
    steps: Vec<u64>,
}

/// The neighbouring cells visited from a robot's cell: one of each opposite pair, so that the
/// robots of two neighbouring cells are measured once.
const HALF_NEIGHBOURS: [(i64, i64); 4] = [(1, -1), (1, 0), (1, 1), (0, 1)];

/// A cell's bucket.
#[inline]
fn hash(c: (i64, i64), mask: u64) -> usize {
    let h = (c.0 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (c.1 as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    ((h ^ (h >> 29)) & mask) as usize
}

impl Contacts {
    /// A tracker for robots of half tracks `half_track` [px], stepped every `dt` [s].
    pub fn new(half_track: Vec<f64>, dt: f64) -> Self {
        let n = half_track.len();
        let widest = half_track.iter().copied().fold(0.0, f64::max);
        let buckets = (2 * n).next_power_of_two().max(2);
        Self {
            h: 4.0 * widest.max(f64::MIN_POSITIVE),
            mask: buckets as u64 - 1,
            cell: vec![(0, 0); n],
            start: vec![0; buckets + 1],
            order: vec![0; n],
            bucket: vec![0; n],
            dt,
            closest: None,
            robots: vec![
                RobotContacts {
                    min_distance_px: None,
                    nearest: None,
                    contacts: 0,
                    contact_s: 0.0,
                };
                n
            ],
            listed: Vec::new(),
            unlisted: 0,
            ongoing: Vec::new(),
            steps: Vec::new(),
            half_track,
        }
    }

    /// Adds step `step`, whose robot `i` is at `xy(i)` [px]. A robot at a non-finite position is
    /// left out.
    pub fn push(&mut self, step: u64, xy: impl Fn(usize) -> (f64, f64)) {
        self.fill(&xy);
        for i in 0..self.cell.len() {
            let (x, y) = xy(i);
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            let (cx, cy) = self.cell[i];
            // Its own cell (higher ids only) and half of the neighbours: each pair once.
            self.visit(step, i, (x, y), (cx, cy), true, &xy);
            for (dx, dy) in HALF_NEIGHBOURS {
                self.visit(step, i, (x, y), (cx + dx, cy + dy), false, &xy);
            }
        }
        self.ongoing.retain(|o| o.last == step);
    }

    /// Sorts the robots into buckets (a counting sort).
    fn fill(&mut self, xy: &impl Fn(usize) -> (f64, f64)) {
        self.start.fill(0);
        for i in 0..self.cell.len() {
            let (x, y) = xy(i);
            // Saturating casts: a far or non-finite robot lands in a corner cell.
            let c = ((x / self.h).floor() as i64, (y / self.h).floor() as i64);
            let b = hash(c, self.mask);
            self.cell[i] = c;
            self.bucket[i] = b as u32;
            self.start[b + 1] += 1;
        }
        for b in 1..self.start.len() {
            self.start[b] += self.start[b - 1];
        }
        for i in 0..self.cell.len() {
            let b = self.bucket[i] as usize;
            self.order[self.start[b] as usize] = i as u32;
            self.start[b] += 1;
        }
        // `start[b]` now ends bucket b: shift back by one bucket.
        for b in (1..self.start.len()).rev() {
            self.start[b] = self.start[b - 1];
        }
        self.start[0] = 0;
    }

    /// Measures robot `i` at `p` against every robot of cell `c` (only the higher ids when `c`
    /// is its own cell).
    #[inline]
    fn visit(
        &mut self,
        step: u64,
        i: usize,
        p: (f64, f64),
        c: (i64, i64),
        own: bool,
        xy: &impl Fn(usize) -> (f64, f64),
    ) {
        let b = hash(c, self.mask);
        for k in self.start[b]..self.start[b + 1] {
            let j = self.order[k as usize] as usize;
            if (own && j <= i) || self.cell[j] != c {
                continue;
            }
            let q = xy(j);
            let d = (p.0 - q.0).hypot(p.1 - q.1);
            if d < self.h {
                let (lo, hi) = if i < j {
                    ((i, p), (j, q))
                } else {
                    ((j, q), (i, p))
                };
                self.near(step, lo.0, hi.0, d, (lo.1, hi.1));
            }
        }
    }

    /// Records robots `i < j` at distance `d` < h, at positions `pq`.
    #[inline]
    fn near(&mut self, step: u64, i: usize, j: usize, d: f64, pq: ((f64, f64), (f64, f64))) {
        for (r, other) in [(i, j), (j, i)] {
            let rc = &mut self.robots[r];
            if rc.min_distance_px.is_none_or(|m| d < m) {
                rc.min_distance_px = Some(d);
                rc.nearest = Some(other as u32);
            }
        }
        if self.closest.is_none_or(|c| d < c.distance_px) {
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
        if let Some(o) = self.ongoing.iter_mut().find(|o| o.a == a && o.b == b) {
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
        self.ongoing.push(Ongoing {
            a,
            b,
            index,
            last: step,
        });
    }

    /// The results of every step pushed so far.
    pub fn finish(mut self) -> ContactSummary {
        for (c, &s) in self.listed.iter_mut().zip(&self.steps) {
            c.duration_s = s as f64 * self.dt;
        }
        ContactSummary {
            watch_px: self.h,
            closest: self.closest,
            robots: self.robots,
            contacts: self.listed,
            unlisted: self.unlisted,
        }
    }
}

#[cfg(test)]
#[path = "contacts_tests.rs"]
mod tests;
