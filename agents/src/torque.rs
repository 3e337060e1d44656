//! Velocity-tracking torque law with model-reference adaptive control (MRAC) and projection,
//! control-laws.md section 10 (eq 21-24, corrected).
//!
//! ```text
//! r_v = (v_d - v~)/tau_f,  v~' = r_v                      (derivative filter, v~(0) = v_d(0))
//! tau_l = m^ r_v + k_l (v_d - v)                           (eq 22)
//! v_m' = r_v + T_v (v_d - v_m),  e_v = v - v_m             (reference model)
//! m^' = -gamma1 e_v r_v,  k_l' = -gamma2 e_v (v_d - v)     (eq 23)
//! ```
//! and the same for the angular channel with `(w, I^, k_a, T_w, gamma3, gamma4)` (eq 24).
//! With `V = e_v^2/2 + (m^ - m)^2/(2 gamma1 m) + (k_l - T_v m)^2/(2 gamma2 m)`, `V' = -T_v e_v^2`.
//!
//! The controller is discrete: it computes the torque from the measured state at step k, holds it
//! over the step, and advances its own states by one explicit Euler step with the very `r_v` it
//! used, so the plant law and the reference model always see the same signal.

use serde::{Deserialize, Serialize};

/// Adaptation gains and filter constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MracParams {
    /// Reference model bandwidth T_v [1/s].
    pub t_v: f64,
    /// Reference model bandwidth T_w [1/s].
    pub t_w: f64,
    /// Derivative filter time constant tau_f [s].
    pub tau_f: f64,
    /// Adaptation gain of m^ (gamma1).
    pub gamma1: f64,
    /// Adaptation gain of k_l (gamma2).
    pub gamma2: f64,
    /// Adaptation gain of I^ (gamma3).
    pub gamma3: f64,
    /// Adaptation gain of k_a (gamma4).
    pub gamma4: f64,
    /// Projection: a parameter is kept above this fraction of its initial value.
    pub proj_lo: f64,
    /// Projection: a parameter is kept below this multiple of its initial value.
    pub proj_hi: f64,
}

impl Default for MracParams {
    /// T_v = T_w = 10 /s, tau_f = 0.05 s, gamma = (0.5, 5, 2e3, 2e4), projection [0.1, 10]x.
    fn default() -> Self {
        Self {
            t_v: 10.0,
            t_w: 10.0,
            tau_f: 0.05,
            gamma1: 0.5,
            gamma2: 5.0,
            gamma3: 2e3,
            gamma4: 2e4,
            proj_lo: 0.1,
            proj_hi: 10.0,
        }
    }
}

/// One channel (linear or angular) of the adaptive velocity loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Channel {
    /// Filter state v~ (or w~).
    pub filt: f64,
    /// Reference model output v_m (or w_m).
    pub model: f64,
    /// Feed-forward gain estimate m^ (or I^).
    pub theta1: f64,
    /// Feedback gain k_l (or k_a).
    pub theta2: f64,
    /// Initial values of (theta1, theta2), for the projection bounds.
    init: (f64, f64),
}

/// Projection of section 10: hold a parameter at its bound when its derivative points outward.
#[inline]
fn project(p: f64, dp: f64, p0: f64, lo: f64, hi: f64) -> f64 {
    if (p <= lo * p0 && dp < 0.0) || (p >= hi * p0 && dp > 0.0) {
        0.0
    } else {
        dp
    }
}

impl Channel {
    /// A channel with feed-forward estimate `theta1_0` and `k(0) = t theta1_0`, at rest.
    pub fn new(theta1_0: f64, t: f64) -> Self {
        Self {
            filt: 0.0,
            model: 0.0,
            theta1: theta1_0,
            theta2: t * theta1_0,
            init: (theta1_0, t * theta1_0),
        }
    }

    /// The torque for demand `d` and measurement `x`, then one Euler step of the channel states.
    /// Returns `(torque, r)`. `gains = (T, gamma_a, gamma_b)`.
    #[inline]
    pub fn step(
        &mut self,
        d: f64,
        x: f64,
        p: &MracParams,
        gains: (f64, f64, f64),
        dt: f64,
    ) -> (f64, f64) {
        let (t, ga, gb) = gains;
        let r = (d - self.filt) / p.tau_f;
        let torque = self.theta1 * r + self.theta2 * (d - x);
        let e = x - self.model;
        let d1 = project(self.theta1, -ga * e * r, self.init.0, p.proj_lo, p.proj_hi);
        let d2 = project(
            self.theta2,
            -gb * e * (d - x),
            self.init.1,
            p.proj_lo,
            p.proj_hi,
        );
        self.model += dt * (r + t * (d - self.model));
        self.filt += dt * r;
        self.theta1 += dt * d1;
        self.theta2 += dt * d2;
        (torque, r)
    }
}

/// The adaptive velocity-tracking controller of one robot (both channels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mrac {
    params: MracParams,
    /// Linear channel (v, m^, k_l).
    pub lin: Channel,
    /// Angular channel (w, I^, k_a).
    pub ang: Channel,
    started: bool,
}

impl Mrac {
    /// A controller with initial estimates `m_hat0` [kg] and `i_hat0` [kg px^2].
    pub fn new(params: MracParams, m_hat0: f64, i_hat0: f64) -> Self {
        Self {
            params,
            lin: Channel::new(m_hat0, params.t_v),
            ang: Channel::new(i_hat0, params.t_w),
            started: false,
        }
    }

    /// Torques `(tau_l, tau_a)` and filter rates `(r_v, r_w)` for demands `(v_d, w_d)` and measured
    /// `(v, w)`, and the controller advanced by `dt` [s].
    ///
    /// On the first call the filters start at the demands (`v~(0) = v_d(0)`) and the reference
    /// models at the measured velocities (`v_m(0) = v(0)`).
    #[inline]
    pub fn step(&mut self, v_d: f64, w_d: f64, v: f64, w: f64, dt: f64) -> (f64, f64, f64, f64) {
        let p = self.params;
        if !self.started {
            self.started = true;
            self.lin.filt = v_d;
            self.ang.filt = w_d;
            self.lin.model = v;
            self.ang.model = w;
        }
        let (tau_l, r_v) = self.lin.step(v_d, v, &p, (p.t_v, p.gamma1, p.gamma2), dt);
        let (tau_a, r_w) = self.ang.step(w_d, w, &p, (p.t_w, p.gamma3, p.gamma4), dt);
        (tau_l, tau_a, r_v, r_w)
    }
}

/// The derivative filter alone, for the kinematic level: `r = (d - d~)/tau_f`, `d~' = r`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RateFilter {
    v: f64,
    w: f64,
    started: bool,
}

impl RateFilter {
    /// Rates `(r_v, r_w)` of the demands and the filter advanced by `dt` [s].
    #[inline]
    pub fn step(&mut self, v_d: f64, w_d: f64, tau_f: f64, dt: f64) -> (f64, f64) {
        if !self.started {
            self.started = true;
            self.v = v_d;
            self.w = w_d;
        }
        let (rv, rw) = ((v_d - self.v) / tau_f, (w_d - self.w) / tau_f);
        self.v += dt * rv;
        self.w += dt * rw;
        (rv, rw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    #[test]
    fn the_projection_holds_an_estimate_only_at_a_bound_and_only_outward() {
        // Bounds 0.1 * 4 = 0.4 and 10 * 4 = 40.
        let at = |p: f64, dp: f64| project(p, dp, 4.0, 0.1, 10.0);
        assert_eq!(at(20.0, -3.0), -3.0); // inside: free both ways
        assert_eq!(at(20.0, 3.0), 3.0);
        assert_eq!(at(0.4, -3.0), 0.0); // at the lower bound: held going down ...
        assert_eq!(at(0.3, -3.0), 0.0);
        assert_eq!(at(0.4, 3.0), 3.0); // ... free going up
        assert_eq!(at(40.0, 3.0), 0.0); // at the upper bound: held going up ...
        assert_eq!(at(41.0, 3.0), 0.0);
        assert_eq!(at(40.0, -3.0), -3.0); // ... free going down
        assert_eq!(at(1.0, -3.0), -3.0); // above lo * p0 (not lo / p0)
        assert_eq!(at(39.0, 3.0), 3.0);
    }

    #[test]
    fn an_estimate_pushed_down_for_ever_stops_at_its_lower_bound() {
        // The plant is always faster than the model (x > x_m, r > 0), so m^ only ever falls.
        let p = MracParams::default();
        let mut c = Channel::new(15.0, 10.0);
        // dm^/dt = -gamma e r = -0.01 * 50 * 20 = -10 per second: 0.005 per step.
        for _ in 0..10_000 {
            c.step(1.0, 50.0, &p, (10.0, 0.01, 0.0), 0.0005);
            c.filt = 0.0; // keep r = d / tau_f > 0 and e = x - x_m > 0
            c.model = 0.0;
        }
        let lo = p.proj_lo * 15.0;
        assert!(
            c.theta1 <= lo && c.theta1 > lo - 0.0051,
            "m^ = {}, bound {lo}",
            c.theta1
        );
    }

    #[test]
    fn the_first_step_starts_the_filters_at_the_demands_and_the_models_at_the_velocities() {
        let mut c = Mrac::new(MracParams::default(), 10.0, 100.0);
        let (_, _, r_v, r_w) = c.step(2.0, 0.5, 1.5, 0.25, 0.0005);
        // v~(0) = v_d(0): no rate on the first step; v_m(0) = v(0), moved by one Euler step.
        assert_eq!((r_v, r_w), (0.0, 0.0));
        assert_eq!((c.lin.filt, c.ang.filt), (2.0, 0.5));
        let t_v = MracParams::default().t_v;
        assert_relative_eq!(
            c.lin.model,
            1.5 + 0.0005 * t_v * (2.0 - 1.5),
            epsilon = 1e-12
        );
        // Later steps do not start again: a jump in the demand now gives a rate.
        let (_, _, r_v, _) = c.step(3.0, 0.5, 1.5, 0.25, 0.0005);
        assert_relative_eq!(
            r_v,
            (3.0 - 2.0) / MracParams::default().tau_f,
            epsilon = 1e-12
        );
    }

    #[test]
    fn the_rate_filter_starts_at_the_demand_and_follows_a_step_with_time_constant_tau_f() {
        let mut f = RateFilter::default();
        assert_eq!(f.step(2.0, -1.0, 0.05, 0.001), (0.0, 0.0));
        // A step of +1 and -2: r = (d - d~) / tau_f, and d~ moves by dt r each step.
        let (mut lag_v, mut lag_w) = (1.0, -2.0);
        for _ in 0..100 {
            let (rv, rw) = f.step(3.0, -3.0, 0.05, 0.001);
            assert_relative_eq!(rv, lag_v / 0.05, epsilon = 1e-9);
            assert_relative_eq!(rw, lag_w / 0.05, epsilon = 1e-9);
            lag_v *= 1.0 - 0.001 / 0.05;
            lag_w *= 1.0 - 0.001 / 0.05;
        }
        // After 2 tau_f the lag is (1 - dt / tau_f)^100 = 13 % of the step.
        assert_relative_eq!(lag_v, 0.98_f64.powi(100), epsilon = 1e-12);
    }

    #[test]
    fn torque_law_matches_hand_computed_values() {
        // m^ = 15, k_l = 150, v~ = 0, v_d = 1, v = 0.5: r = 20, tau = 15*20 + 150*0.5 = 375.
        let p = MracParams::default();
        let mut c = Channel::new(15.0, 10.0);
        let (tau, r) = c.step(1.0, 0.5, &p, (10.0, 0.5, 5.0), 0.0005);
        assert_relative_eq!(r, 20.0, epsilon = 1e-12);
        assert_relative_eq!(tau, 375.0, epsilon = 1e-12);
    }

    /// The Lyapunov function of one channel for the true parameter `m` (m or I) and gains
    /// `(T, gamma_a, gamma_b)`, at plant velocity `x`:
    /// `V = e^2/2 + (theta1 - m)^2/(2 gamma_a m) + (theta2 - T m)^2/(2 gamma_b m)`, `e = x - x_m`.
    fn channel_v(c: &Channel, x: f64, m: f64, (t, ga, gb): (f64, f64, f64)) -> f64 {
        let e = x - c.model;
        0.5 * e * e
            + (c.theta1 - m).powi(2) / (2.0 * ga * m)
            + (c.theta2 - t * m).powi(2) / (2.0 * gb * m)
    }

    /// Checks one closed-loop step of one channel, from `(c0, x0)` to `(c1, x1)`.
    ///
    /// The channel states and the plant velocity (`m x' = tau` with tau held: exact) all move by
    /// one Euler increment `dt f(s_0)` of the state `s_0` at the step's start, and V is quadratic,
    /// so exactly `V(s_1) - V(s_0) = dt grad V(s_0) . f(s_0) + R`, with the second-order term
    /// `R = (de^2 + dtheta1^2/(gamma_a m) + dtheta2^2/(gamma_b m))/2 >= 0` of the increments
    /// seen. The law makes `grad V . f = -T e^2` (less where the projection holds a parameter),
    /// so `V(s_1) - V(s_0) <= -dt T e_0^2 + R`, up to rounding of 1e-10 (1 + V).
    fn check_channel_step(
        (c0, x0): (&Channel, f64),
        (c1, x1): (&Channel, f64),
        m: f64,
        gains: (f64, f64, f64),
        dt: f64,
    ) -> Result<(), TestCaseError> {
        let (t, ga, gb) = gains;
        let (v0, v1) = (channel_v(c0, x0, m, gains), channel_v(c1, x1, m, gains));
        let e0 = x0 - c0.model;
        let de = (x1 - c1.model) - e0;
        let r = 0.5
            * (de * de
                + (c1.theta1 - c0.theta1).powi(2) / (ga * m)
                + (c1.theta2 - c0.theta2).powi(2) / (gb * m));
        let bound = -dt * t * e0 * e0 + r + 1e-10 * (1.0 + v0);
        prop_assert!(
            v1 - v0 <= bound,
            "V {} -> {}: rose by {:e} > bound {:e}",
            v0,
            v1,
            v1 - v0,
            bound
        );
        Ok(())
    }

    proptest! {
        /// The production controller ([`Mrac::step`]) on the plant m v' = tau_l, I w' = tau_a,
        /// from random controller states, estimates, true parameters and demands: the Lyapunov
        /// function of section 10 of each channel never rises beyond the second-order term of
        /// the Euler step (see `check_channel_step`), and falls by dt T e^2 to first order.
        #[test]
        fn mrac_lyapunov_never_increases_along_closed_loop_steps(
            m_hat0 in 2.0f64..40.0, m_frac in 0.2f64..5.0, i_hat0 in 200.0f64..8000.0,
            i_frac in 0.2f64..5.0,
            (f1, f2, f3, f4) in (0.2f64..5.0, 0.2f64..5.0, 0.2f64..5.0, 0.2f64..5.0),
            (v0, vm0, vf0) in (-20.0f64..20.0, -20.0f64..20.0, -20.0f64..20.0),
            (w0, wm0, wf0) in (-2.0f64..2.0, -2.0f64..2.0, -2.0f64..2.0),
            (av, aw, om) in (0.0f64..20.0, 0.0f64..2.0, 0.1f64..20.0),
            dt in 1e-4f64..2e-3,
        ) {
            let p = MracParams::default();
            let (m, inertia) = (m_frac * m_hat0, i_frac * i_hat0);
            let mut c = Mrac::new(p, m_hat0, i_hat0);
            // The first call starts the filters and models; then the states are set at random
            // (inside the projection bounds, which hold the true parameters as well).
            c.step(0.0, 0.0, 0.0, 0.0, dt);
            c.lin.filt = vf0;
            c.lin.model = vm0;
            c.lin.theta1 = f1 * m_hat0;
            c.lin.theta2 = f2 * p.t_v * m_hat0;
            c.ang.filt = wf0;
            c.ang.model = wm0;
            c.ang.theta1 = f3 * i_hat0;
            c.ang.theta2 = f4 * p.t_w * i_hat0;
            let (mut v, mut w) = (v0, w0);
            let lin = (p.t_v, p.gamma1, p.gamma2);
            let ang = (p.t_w, p.gamma3, p.gamma4);
            for k in 0..50 {
                let t = f64::from(k) * dt;
                let (vd, wd) = (av * (om * t).sin() + v0, aw * (1.3 * om * t).cos());
                let before = c;
                let (tau_l, tau_a, _, _) = c.step(vd, wd, v, w, dt);
                let (v1, w1) = (v + dt * tau_l / m, w + dt * tau_a / inertia);
                check_channel_step((&before.lin, v), (&c.lin, v1), m, lin, dt)?;
                check_channel_step((&before.ang, w), (&c.ang, w1), inertia, ang, dt)?;
                (v, w) = (v1, w1);
            }
        }
    }

    /// Runs the controller against the true plant (m = 10 kg, I = 2000 kg px^2) for `secs` [s]
    /// under persistently exciting demands, and returns the estimates `(m^, I^)` every second.
    fn estimates_under_excitation(m_hat0: f64, i_hat0: f64, secs: u32) -> Vec<(f64, f64)> {
        let (m, inertia, dt) = (10.0, 2000.0, 0.0005);
        let mut c = Mrac::new(MracParams::default(), m_hat0, i_hat0);
        let (mut v, mut w) = (0.0, 0.0);
        let mut out = vec![(m_hat0, i_hat0)];
        for k in 1..=secs * 2000 {
            let t = f64::from(k) * dt;
            let vd = 5.0 + 5.0 * (2.0 * t).sin() + 2.0 * (5.3 * t).sin();
            let wd = (1.7 * t).sin() + 0.5 * (4.1 * t).cos();
            let (tl, ta, _, _) = c.step(vd, wd, v, w, dt);
            v += dt * tl / m;
            w += dt * ta / inertia;
            if k % 2000 == 0 {
                out.push((c.lin.theta1, c.ang.theta1));
            }
        }
        out
    }

    #[test]
    fn mrac_estimates_move_toward_the_true_mass_and_inertia_under_excitation() {
        // m^0 and I^0 50 % wrong either way, as the reference starts them.
        for (m_hat0, i_hat0) in [(5.0, 3000.0), (15.0, 1000.0)] {
            let est = estimates_under_excitation(m_hat0, i_hat0, 60);
            let (m_err0, i_err0) = ((m_hat0 - 10.0f64).abs(), (i_hat0 - 2000.0f64).abs());
            let (m_end, i_end) = est[est.len() - 1];
            let (m_mid, i_mid) = est[est.len() / 2];
            // Halfway the error has shrunk, and by the end it is a small part of what it was.
            assert!((m_mid - 10.0).abs() < 0.5 * m_err0, "m^: {est:?}");
            assert!((i_mid - 2000.0).abs() < 0.5 * i_err0, "I^: {est:?}");
            assert!((m_end - 10.0).abs() < 0.1 * m_err0, "m^: {est:?}");
            assert!((i_end - 2000.0).abs() < 0.1 * i_err0, "I^: {est:?}");
        }
    }

    #[test]
    fn mrac_tracks_a_velocity_step_with_fifty_percent_wrong_mass() {
        // Simulate m v' = tau with m = 10 and m^0 = 5 (50 % low): v follows v_d = 5 px/s.
        for m_hat0 in [5.0, 15.0] {
            let mut c = Mrac::new(MracParams::default(), m_hat0, 2000.0);
            let (m, dt) = (10.0, 0.0005);
            let (mut v, mut w) = (0.0, 0.0);
            let mut vm_err_late: f64 = 0.0;
            for k in 0..40_000 {
                let (tl, ta, _, _) = c.step(5.0, 0.1, v, w, dt);
                v += dt * tl / m;
                w += dt * ta / 2000.0;
                if k > 20_000 {
                    vm_err_late = vm_err_late.max((v - 5.0).abs());
                }
            }
            assert!(vm_err_late < 1e-3, "m^0 {m_hat0}: late error {vm_err_late}");
            assert_relative_eq!(w, 0.1, epsilon = 1e-3);
        }
    }
}
