//! The leader's reference over a whole run: the scenario's path, then the path of each path event
//! from its time on, placed so that the reference stays continuous in pose.
//!
//! A path event gives a path of any kind; from its time `t_k` the reference is that path, run
//! from its own time 0 and moved rigidly so that its pose at time 0 lands on the reference pose
//! at `t_k` (where the reference is then, heading included). With `p0` the new path's pose at 0,
//! `r` the reference at `t_k` and `d = theta_r - theta_p0`, the reference at `t >= t_k` is
//!
//! ```text
//! p = path(t - t_k)
//! x = x_r + cos d (x_p - x_p0) - sin d (y_p - y_p0)
//! y = y_r + sin d (x_p - x_p0) + cos d (y_p - y_p0)
//! theta = wrap(theta_p + d),  v = v_p,  w = w_p
//! ```
//!
//! The leader's controller, the metrics and the figures all sample the same [`Plan`], so they
//! agree bit for bit.

use crate::reference::{Path, PathError, RefPoint, Sampler};
use ipc_types::wrap;

/// One piece of the plan: a path from time `t0` on, and the rigid motion that places it.
#[derive(Debug, Clone)]
struct Piece {
    /// Start [s].
    t0: f64,
    sampler: Sampler,
    /// The new path's pose at its time 0, `(x, y, theta)`.
    from: (f64, f64, f64),
    /// The reference pose it is moved onto, `(x, y, theta)`.
    to: (f64, f64, f64),
    /// `(sin d, cos d)` of the rotation `d = theta_to - theta_from`.
    rot: (f64, f64),
}

/// The leader's reference over a run.
#[derive(Debug, Clone)]
pub struct Plan {
    first: Sampler,
    /// The pieces after the first, in time order.
    later: Vec<Piece>,
}

impl Plan {
    /// The plan of `path` changed at each `(t [s], path)` of `changes` (in time order).
    pub fn new(path: &Path, changes: &[(f64, Path)]) -> Result<Self, PathError> {
        let mut plan = Self {
            first: path.sampler()?,
            later: Vec::with_capacity(changes.len()),
        };
        for (t0, p) in changes {
            let sampler = p.sampler()?;
            let a = sampler.at(0.0);
            let r = plan.at(*t0);
            plan.later.push(Piece {
                t0: *t0,
                sampler,
                from: (a.x, a.y, a.theta),
                to: (r.x, r.y, r.theta),
                rot: (r.theta - a.theta).sin_cos(),
            });
        }
        Ok(plan)
    }

    /// The reference at time `t` [s].
    #[inline]
    pub fn at(&self, t: f64) -> RefPoint {
        let Some(piece) = self.later.iter().rev().find(|p| p.t0 <= t) else {
            return self.first.at(t);
        };
        let p = piece.sampler.at(t - piece.t0);
        let (s, c) = piece.rot;
        let (dx, dy) = (p.x - piece.from.0, p.y - piece.from.1);
        RefPoint {
            x: piece.to.0 + c * dx - s * dy,
            y: piece.to.1 + s * dx + c * dy,
            theta: wrap(p.theta + (piece.to.2 - piece.from.2)),
            v: p.v,
            w: p.w,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn a_new_path_starts_where_the_reference_is_and_keeps_its_own_shape() {
        let line = Path::Line {
            x0: 0.0,
            y0: 0.0,
            theta0: 0.0,
            v: 5.0,
        };
        // A circle written anywhere: from t = 10 s it starts at the line's (50, 0), heading +x.
        let circle = Path::Circle {
            x0: 300.0,
            y0: -20.0,
            theta0: FRAC_PI_2,
            v: 5.0,
            w: 0.1,
        };
        let plan = Plan::new(&line, &[(10.0, circle.clone())]).unwrap();
        let before = plan.at(9.0);
        assert_eq!((before.x, before.y, before.theta), (45.0, 0.0, 0.0));
        let at = plan.at(10.0);
        assert!((at.x - 50.0).abs() < 1e-12 && at.y.abs() < 1e-12 && at.theta.abs() < 1e-12);
        assert_eq!((at.v, at.w), (5.0, 0.1));
        // Radius 50 px, turning left: a quarter turn later it is 50 px on and 50 px up.
        let q = plan.at(10.0 + FRAC_PI_2 / 0.1);
        assert!(
            (q.x - 100.0).abs() < 1e-9 && (q.y - 50.0).abs() < 1e-9,
            "{q:?}"
        );
        assert!((q.theta - FRAC_PI_2).abs() < 1e-12);
        // Without changes it is the path itself, bit for bit.
        let same = Plan::new(&circle, &[]).unwrap();
        assert_eq!(same.at(3.7), circle.sampler().unwrap().at(3.7));
    }
}
