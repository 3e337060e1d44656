//! Reference paths for the leader: line, circle, figure-eight and a polyline through waypoints.
//!
//! Each path gives, at time t, the reference pose `(x_R, y_R, theta_R)` and the reference
//! velocities `(v_R, w_R)` that the Kanayama law (control-laws.md section 4) tracks.

use serde::{Deserialize, Serialize};

/// A point of the reference trajectory at one time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefPoint {
    /// x_R [px].
    pub x: f64,
    /// y_R [px].
    pub y: f64,
    /// theta_R [rad].
    pub theta: f64,
    /// v_R [px/s].
    pub v: f64,
    /// w_R [rad/s].
    pub w: f64,
}

/// A reference path, as written in a scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Path {
    /// Straight line from `(x0, y0)` with heading `theta0` at speed `v`.
    Line {
        /// Start x [px].
        x0: f64,
        /// Start y [px].
        y0: f64,
        /// Heading [rad].
        theta0: f64,
        /// Speed v_R [px/s].
        v: f64,
    },
    /// Circle from `(x0, y0, theta0)` with constant `v` and `w` (radius `v/w`):
    /// `theta_R = theta0 + w t`, `x_R = x0 + (v/w)(sin theta_R - sin theta0)`,
    /// `y_R = y0 - (v/w)(cos theta_R - cos theta0)`.
    Circle {
        /// Start x [px].
        x0: f64,
        /// Start y [px].
        y0: f64,
        /// Start heading [rad].
        theta0: f64,
        /// Speed v_R [px/s].
        v: f64,
        /// Turn rate w_R [rad/s], non-zero.
        w: f64,
    },
    /// Figure-eight (lemniscate of Gerono) centred on `(cx, cy)`:
    /// `x = cx + a sin(W t)`, `y = cy + (a/2) sin(2 W t)`, `W = 2 pi / period`.
    FigureEight {
        /// Centre x [px].
        cx: f64,
        /// Centre y [px].
        cy: f64,
        /// Half width a [px].
        a: f64,
        /// Time for one full figure [s].
        period: f64,
    },
    /// Polyline through waypoints at constant speed, corners rounded by circular arcs of
    /// `corner_radius` (shrunk where a segment is too short); straight on after the last point.
    Polyline {
        /// Waypoints `[x, y]` [px], at least two, consecutive points distinct.
        points: Vec<[f64; 2]>,
        /// Speed v_R [px/s].
        v: f64,
        /// Radius of the arcs that round the corners [px].
        corner_radius: f64,
    },
}

/// Errors of [`Path::sampler`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PathError {
    /// A parameter is out of its allowed range.
    #[error("{field} {what}, got {value}")]
    Bad {
        /// Parameter name.
        field: &'static str,
        /// What is allowed.
        what: &'static str,
        /// The value found.
        value: f64,
    },
    /// A polyline has fewer than two points or two consecutive equal points.
    #[error("a polyline needs at least two points, each distinct from the one before")]
    Polyline,
}

#[derive(Debug, Clone, PartialEq)]
enum Piece {
    Line {
        start: [f64; 2],
        theta: f64,
        len: f64,
    },
    Arc {
        centre: [f64; 2],
        radius: f64,
        theta_start: f64,
        /// +1 left turn, -1 right turn.
        sign: f64,
        len: f64,
    },
}

/// A path prepared for sampling (no allocation per sample).
#[derive(Debug, Clone, PartialEq)]
pub struct Sampler {
    path: Path,
    pieces: Vec<Piece>,
}

fn finite(field: &'static str, v: f64) -> Result<(), PathError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(PathError::Bad {
            field,
            what: "must be a finite number",
            value: v,
        })
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), PathError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(PathError::Bad {
            field,
            what: "must be positive and finite",
            value: v,
        })
    }
}

impl Path {
    /// Checks the parameters and prepares the path for sampling.
    pub fn sampler(&self) -> Result<Sampler, PathError> {
        let mut pieces = Vec::new();
        match self {
            Path::Line { x0, y0, theta0, v } => {
                finite("x0", *x0)?;
                finite("y0", *y0)?;
                finite("theta0", *theta0)?;
                positive("v", *v)?;
            }
            Path::Circle {
                x0,
                y0,
                theta0,
                v,
                w,
            } => {
                finite("x0", *x0)?;
                finite("y0", *y0)?;
                finite("theta0", *theta0)?;
                positive("v", *v)?;
                if !(w.is_finite() && *w != 0.0) {
                    return Err(PathError::Bad {
                        field: "w",
                        what: "must be finite and non-zero (use a line for w = 0)",
                        value: *w,
                    });
                }
            }
            Path::FigureEight { cx, cy, a, period } => {
                finite("cx", *cx)?;
                finite("cy", *cy)?;
                positive("a", *a)?;
                positive("period", *period)?;
            }
            Path::Polyline {
                points,
                v,
                corner_radius,
            } => {
                positive("v", *v)?;
                if !(corner_radius.is_finite() && *corner_radius >= 0.0) {
                    return Err(PathError::Bad {
                        field: "corner_radius",
                        what: "must be zero or positive",
                        value: *corner_radius,
                    });
                }
                pieces = polyline_pieces(points, *corner_radius)?;
            }
        }
        Ok(Sampler {
            path: self.clone(),
            pieces,
        })
    }
}

fn polyline_pieces(points: &[[f64; 2]], radius: f64) -> Result<Vec<Piece>, PathError> {
    if points.len() < 2 || points.iter().flatten().any(|c| !c.is_finite()) {
        return Err(PathError::Polyline);
    }
    let seg: Vec<([f64; 2], f64, f64)> = points
        .windows(2)
        .map(|w| {
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            (w[0], dy.atan2(dx), dx.hypot(dy))
        })
        .collect();
    if seg.iter().any(|s| s.2 == 0.0) {
        return Err(PathError::Polyline);
    }
    // Tangent length cut from each end of every segment by the corner arcs.
    let n = seg.len();
    let mut cut_in = vec![0.0; n]; // cut at the start of segment i
    let mut cut_out = vec![0.0; n]; // cut at the end of segment i
    let mut arcs = Vec::with_capacity(n.saturating_sub(1));
    for i in 0..n.saturating_sub(1) {
        let alpha = crate::wrap(seg[i + 1].1 - seg[i].1);
        let half = (alpha.abs() / 2.0).tan();
        let mut r = radius;
        if half > 0.0 {
            // The tangent length must fit in half of each neighbouring segment.
            let fit = 0.5 * seg[i].2.min(seg[i + 1].2);
            r = r.min(fit / half);
        }
        let t = r * half;
        cut_out[i] = t;
        cut_in[i + 1] = t;
        arcs.push((alpha, r, t));
    }
    let mut pieces = Vec::with_capacity(2 * n);
    for i in 0..n {
        let (p, th, len) = seg[i];
        let (c, s) = (th.cos(), th.sin());
        let start = [p[0] + c * cut_in[i], p[1] + s * cut_in[i]];
        let line_len = len - cut_in[i] - cut_out[i];
        pieces.push(Piece::Line {
            start,
            theta: th,
            len: line_len,
        });
        if let Some(&(alpha, r, _)) = arcs.get(i)
            && r > 0.0
            && alpha != 0.0
        {
            let sign = alpha.signum();
            let end = [start[0] + c * line_len, start[1] + s * line_len];
            // The centre lies on the inside normal of the heading.
            let centre = [end[0] - sign * s * r, end[1] + sign * c * r];
            pieces.push(Piece::Arc {
                centre,
                radius: r,
                theta_start: th,
                sign,
                len: r * alpha.abs(),
            });
        }
    }
    Ok(pieces)
}

impl Sampler {
    /// The reference point at time `t` [s].
    pub fn at(&self, t: f64) -> RefPoint {
        match self.path {
            Path::Line { x0, y0, theta0, v } => RefPoint {
                x: x0 + v * t * theta0.cos(),
                y: y0 + v * t * theta0.sin(),
                theta: theta0,
                v,
                w: 0.0,
            },
            Path::Circle {
                x0,
                y0,
                theta0,
                v,
                w,
            } => {
                let th = theta0 + w * t;
                let r = v / w;
                RefPoint {
                    x: x0 + r * (th.sin() - theta0.sin()),
                    y: y0 - r * (th.cos() - theta0.cos()),
                    theta: th,
                    v,
                    w,
                }
            }
            Path::FigureEight { cx, cy, a, period } => {
                let om = std::f64::consts::TAU / period;
                let (s1, c1) = (om * t).sin_cos();
                let (s2, c2) = (2.0 * om * t).sin_cos();
                let (dx, dy) = (a * om * c1, a * om * c2);
                let (ddx, ddy) = (-a * om * om * s1, -2.0 * a * om * om * s2);
                let v2 = dx * dx + dy * dy;
                RefPoint {
                    x: cx + a * s1,
                    y: cy + 0.5 * a * s2,
                    theta: dy.atan2(dx),
                    v: v2.sqrt(),
                    w: (dx * ddy - dy * ddx) / v2,
                }
            }
            Path::Polyline { v, .. } => self.polyline_at(v * t.max(0.0), v),
        }
    }

    fn polyline_at(&self, mut s: f64, v: f64) -> RefPoint {
        for (i, piece) in self.pieces.iter().enumerate() {
            let last = i + 1 == self.pieces.len();
            match *piece {
                Piece::Line { start, theta, len } => {
                    if s <= len || last {
                        return RefPoint {
                            x: start[0] + s * theta.cos(),
                            y: start[1] + s * theta.sin(),
                            theta,
                            v,
                            w: 0.0,
                        };
                    }
                    s -= len;
                }
                Piece::Arc {
                    centre,
                    radius,
                    theta_start,
                    sign,
                    len,
                } => {
                    if s <= len {
                        let th = theta_start + sign * s / radius;
                        return RefPoint {
                            x: centre[0] + sign * radius * th.sin(),
                            y: centre[1] - sign * radius * th.cos(),
                            theta: th,
                            v,
                            w: sign * v / radius,
                        };
                    }
                    s -= len;
                }
            }
        }
        unreachable!("a polyline always ends with a line piece")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::PI;

    #[test]
    fn circle_returns_to_its_start_after_one_period() {
        let p = Path::Circle {
            x0: 400.0,
            y0: 300.0,
            theta0: PI / 2.0,
            v: 5.0,
            w: 0.025,
        }
        .sampler()
        .unwrap();
        let r0 = p.at(0.0);
        assert_relative_eq!(r0.x, 400.0, epsilon = 1e-12);
        let half = p.at(PI / 0.025);
        // Half a turn left from heading +y: 2R = 400 px to the left.
        assert_relative_eq!(half.x, 0.0, epsilon = 1e-9);
        assert_relative_eq!(half.y, 300.0, epsilon = 1e-9);
        let full = p.at(2.0 * PI / 0.025);
        assert_relative_eq!(full.x, 400.0, epsilon = 1e-9);
    }

    #[test]
    fn figure_eight_velocity_matches_finite_difference() {
        let p = Path::FigureEight {
            cx: 0.0,
            cy: 0.0,
            a: 200.0,
            period: 120.0,
        }
        .sampler()
        .unwrap();
        for t in [0.0, 13.0, 30.0, 47.5, 90.0] {
            let h = 1e-5;
            let (a, b) = (p.at(t - h), p.at(t + h));
            let speed = (b.x - a.x).hypot(b.y - a.y) / (2.0 * h);
            let turn = crate::wrap(b.theta - a.theta) / (2.0 * h);
            let r = p.at(t);
            assert_relative_eq!(r.v, speed, epsilon = 1e-5);
            assert_relative_eq!(r.w, turn, epsilon = 1e-5);
        }
    }

    #[test]
    fn polyline_is_continuous_and_turns_at_corners() {
        let p = Path::Polyline {
            points: vec![[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]],
            v: 10.0,
            corner_radius: 20.0,
        }
        .sampler()
        .unwrap();
        let mut prev = p.at(0.0);
        let mut max_w: f64 = 0.0;
        for k in 1..4000 {
            let r = p.at(k as f64 * 0.005);
            let jump = (r.x - prev.x).hypot(r.y - prev.y);
            assert!(jump < 0.051, "jump {jump} at step {k}");
            max_w = max_w.max(r.w);
            prev = r;
        }
        assert_relative_eq!(max_w, 0.5, epsilon = 1e-12); // v / r = 10 / 20, a left turn
        // After the last waypoint it carries on straight up.
        let end = p.at(30.0);
        assert_relative_eq!(end.x, 100.0, epsilon = 1e-9);
        assert_relative_eq!(end.theta, PI / 2.0, epsilon = 1e-12);
    }

    #[test]
    fn bad_paths_are_rejected() {
        let bad = Path::Circle {
            x0: 0.0,
            y0: 0.0,
            theta0: 0.0,
            v: 5.0,
            w: 0.0,
        };
        assert!(matches!(
            bad.sampler(),
            Err(PathError::Bad { field: "w", .. })
        ));
        let bad = Path::Polyline {
            points: vec![[0.0, 0.0]],
            v: 1.0,
            corner_radius: 1.0,
        };
        assert_eq!(bad.sampler().unwrap_err(), PathError::Polyline);
    }

    /// Central differences of the sampled path: the velocity is `v (cos theta, sin theta)` and
    /// the turn rate `w`, wherever both neighbours lie on the same piece (`w` the same).
    fn assert_kinematic(p: &Sampler, times: impl Iterator<Item = f64>) {
        let h = 1e-6;
        for t in times {
            let (a, r, b) = (p.at(t - h), p.at(t), p.at(t + h));
            let (vx, vy) = ((b.x - a.x) / (2.0 * h), (b.y - a.y) / (2.0 * h));
            assert!(
                (vx - r.v * r.theta.cos()).abs() < 1e-4 && (vy - r.v * r.theta.sin()).abs() < 1e-4,
                "t = {t}: velocity ({vx}, {vy}) against v = {} along {}",
                r.v,
                r.theta
            );
            if a.w == b.w {
                let turn = crate::wrap(b.theta - a.theta) / (2.0 * h);
                assert!(
                    (turn - r.w).abs() < 1e-4,
                    "t = {t}: turn {turn} against w = {}",
                    r.w
                );
            }
        }
    }

    #[test]
    fn a_figure_eight_about_its_centre_crosses_it_every_half_period() {
        let (cx, cy, a, period) = (300.0, -50.0, 120.0, 80.0);
        let p = Path::FigureEight { cx, cy, a, period }.sampler().unwrap();
        // x = cx + a sin(2 pi t / T), y = cy + a/2 sin(4 pi t / T).
        for (t, x, y) in [
            (0.0, cx, cy),
            (period / 4.0, cx + a, cy),
            (period / 8.0, cx + a * 0.5_f64.sqrt(), cy + 0.5 * a),
            (period / 2.0, cx, cy),
            (period, cx, cy),
        ] {
            let r = p.at(t);
            assert_relative_eq!(r.x, x, epsilon = 1e-9);
            assert_relative_eq!(r.y, y, epsilon = 1e-9);
        }
        // Through the centre at t = 0 heading up and to the right, at speed a om sqrt(2).
        let om = std::f64::consts::TAU / period;
        let r0 = p.at(0.0);
        assert_relative_eq!(r0.theta, PI / 4.0, epsilon = 1e-12);
        assert_relative_eq!(r0.v, a * om * 2.0_f64.sqrt(), epsilon = 1e-12);
        assert_kinematic(&p, (0..50).map(|k| 0.3 + 1.7 * k as f64));
    }

    #[test]
    fn a_line_moves_at_v_along_theta0_from_its_start() {
        let p = Path::Line {
            x0: 30.0,
            y0: -40.0,
            theta0: 0.6,
            v: 7.0,
        }
        .sampler()
        .unwrap();
        for t in [0.0, 1.5, 20.0] {
            let r = p.at(t);
            assert_relative_eq!(r.x, 30.0 + 7.0 * t * 0.6_f64.cos(), epsilon = 1e-12);
            assert_relative_eq!(r.y, -40.0 + 7.0 * t * 0.6_f64.sin(), epsilon = 1e-12);
            assert_eq!((r.theta, r.v, r.w), (0.6, 7.0, 0.0));
        }
    }

    #[test]
    fn a_circle_keeps_its_radius_about_its_centre_and_turns_at_w() {
        let (x0, y0, th0, v, w) = (50.0, 80.0, 0.4, 6.0, -0.05);
        let p = Path::Circle {
            x0,
            y0,
            theta0: th0,
            v,
            w,
        }
        .sampler()
        .unwrap();
        let r = v / w; // signed: negative turns right
        let centre = (x0 - r * th0.sin(), y0 + r * th0.cos());
        let r0 = p.at(0.0);
        assert_relative_eq!(r0.x, x0, epsilon = 1e-12);
        assert_relative_eq!(r0.y, y0, epsilon = 1e-12);
        for t in [0.0, 3.0, 17.0, 60.0] {
            let q = p.at(t);
            assert_relative_eq!(
                (q.x - centre.0).hypot(q.y - centre.1),
                r.abs(),
                epsilon = 1e-9
            );
            assert_relative_eq!(q.theta, th0 + w * t, epsilon = 1e-12);
        }
        assert_kinematic(&p, (0..40).map(|k| 0.37 + 2.0 * k as f64));
    }

    /// A polyline with a left turn of about 110 degrees that takes the whole corner radius,
    /// and two right turns whose arcs are shrunk to fit half of the short segment between them.
    fn crooked() -> (Vec<[f64; 2]>, f64, f64) {
        let points = vec![
            [10.0, 20.0],
            [110.0, 45.0],
            [60.0, 120.0],
            [65.0, 140.0],
            [200.0, 130.0],
        ];
        (points, 4.0, 30.0)
    }

    /// The corners of `points` as `(turn [rad], radius)`: the radius fitted so that each tangent
    /// length `r tan(|turn| / 2)` is at most half of either neighbouring segment.
    fn corners(points: &[[f64; 2]], radius: f64) -> Vec<(f64, f64, f64, f64)> {
        let seg: Vec<(f64, f64)> = points
            .windows(2)
            .map(|w| {
                let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
                (dy.atan2(dx), dx.hypot(dy))
            })
            .collect();
        seg.windows(2)
            .map(|s| {
                let turn = crate::wrap(s[1].0 - s[0].0);
                let fit = 0.5 * s[0].1.min(s[1].1) / (turn.abs() / 2.0).tan();
                (turn, radius.min(fit), s[0].1, s[1].1)
            })
            .collect()
    }

    #[test]
    fn a_polyline_follows_its_rounded_corners_and_ends_on_its_last_point() {
        let (points, v, radius) = crooked();
        let p = Path::Polyline {
            points: points.clone(),
            v,
            corner_radius: radius,
        }
        .sampler()
        .unwrap();
        let cs = corners(&points, radius);
        // The oracle's view of the corners: the first keeps the full radius, the others are fitted.
        assert!(cs[0].0 > 1.5 && cs[0].1 == radius, "{cs:?}");
        assert!(cs[1].0 < 0.0 && cs[1].1 < radius && cs[2].0 < 0.0 && cs[2].1 < radius);
        // Arc length: the segments, less two tangent lengths per corner, plus the arcs.
        let total: f64 = points
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum::<f64>()
            + cs.iter()
                .map(|c| c.1 * c.0.abs() - 2.0 * c.1 * (c.0.abs() / 2.0).tan())
                .sum::<f64>();
        let start = p.at(0.0);
        assert_relative_eq!(start.x, 10.0, epsilon = 1e-12);
        assert_relative_eq!(start.y, 20.0, epsilon = 1e-12);
        let end = p.at(total / v);
        assert_relative_eq!(end.x, 200.0, epsilon = 1e-9);
        assert_relative_eq!(end.y, 130.0, epsilon = 1e-9);
        assert_relative_eq!(end.theta, (-10.0_f64).atan2(135.0), epsilon = 1e-12);
        // Each corner turns at v / r of its own radius, in its own direction, and the path never
        // jumps: consecutive samples are at most v dt apart, also where an arc meets a line.
        let mut turns: Vec<f64> = Vec::new();
        let dt = total / v / 20_000.0;
        let mut prev = p.at(0.0);
        for k in 1..=20_000 {
            let r = p.at(k as f64 * dt);
            let jump = (r.x - prev.x).hypot(r.y - prev.y);
            assert!(
                jump <= v * dt * (1.0 + 1e-9),
                "jump of {jump} px at t = {}",
                k as f64 * dt
            );
            if r.w != 0.0 && turns.last() != Some(&r.w) {
                turns.push(r.w);
            }
            prev = r;
        }
        let want: Vec<f64> = cs.iter().map(|c| c.0.signum() * v / c.1).collect();
        assert_eq!(turns.len(), 3, "{turns:?}");
        for (got, want) in turns.iter().zip(&want) {
            assert_relative_eq!(*got, *want, epsilon = 1e-12);
        }
        assert_kinematic(&p, (0..200).map(|k| 0.013 + k as f64 * total / v / 200.0));
    }

    #[test]
    fn a_polyline_of_two_points_is_a_line_and_a_sharp_corner_has_no_arc() {
        let two = Path::Polyline {
            points: vec![[5.0, 5.0], [8.0, 9.0]],
            v: 2.0,
            corner_radius: 10.0,
        }
        .sampler()
        .unwrap();
        let r = two.at(2.5); // 5 px along a 3-4-5 segment: exactly its end
        assert_relative_eq!(r.x, 8.0, epsilon = 1e-12);
        assert_relative_eq!(r.y, 9.0, epsilon = 1e-12);
        let sharp = Path::Polyline {
            points: vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]],
            v: 1.0,
            corner_radius: 0.0,
        }
        .sampler()
        .unwrap();
        let c = sharp.at(10.0);
        assert_eq!((c.x, c.y, c.w), (10.0, 0.0, 0.0));
        assert!((0..2000).all(|k| sharp.at(k as f64 * 0.01).w == 0.0));
    }

    #[test]
    fn every_parameter_is_checked_at_its_bounds() {
        let line = |x0: f64, v: f64| Path::Line {
            x0,
            y0: 0.0,
            theta0: 0.0,
            v,
        };
        assert!(line(1e300, 1e-300).sampler().is_ok());
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(matches!(
                line(bad, 1.0).sampler(),
                Err(PathError::Bad { field: "x0", .. })
            ));
        }
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                line(0.0, bad).sampler(),
                Err(PathError::Bad { field: "v", .. })
            ));
        }
        let eight = |a: f64, period: f64| Path::FigureEight {
            cx: 0.0,
            cy: 0.0,
            a,
            period,
        };
        assert!(matches!(
            eight(0.0, 1.0).sampler(),
            Err(PathError::Bad { field: "a", .. })
        ));
        assert!(matches!(
            eight(1.0, f64::INFINITY).sampler(),
            Err(PathError::Bad {
                field: "period",
                ..
            })
        ));
        let poly = |corner_radius: f64| Path::Polyline {
            points: vec![[0.0, 0.0], [1.0, 0.0]],
            v: 1.0,
            corner_radius,
        };
        assert!(poly(0.0).sampler().is_ok());
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                poly(bad).sampler(),
                Err(PathError::Bad {
                    field: "corner_radius",
                    ..
                })
            ));
        }
        let repeated = Path::Polyline {
            points: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]],
            v: 1.0,
            corner_radius: 1.0,
        };
        assert_eq!(repeated.sampler().unwrap_err(), PathError::Polyline);
    }
}
