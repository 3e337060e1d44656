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
}
