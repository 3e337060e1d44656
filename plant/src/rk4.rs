//! Fixed-step classical Runge-Kutta (RK4).
//!
//! `q(t+h) = q + h/6 (k1 + 2 k2 + 2 k3 + k4)` with `k1 = f(q)`, `k2 = f(q + h/2 k1)`,
//! `k3 = f(q + h/2 k2)`, `k4 = f(q + h k3)`. The right-hand side is autonomous because every input
//! is held over the step (zero-order hold).

use nalgebra::SVector;

/// One RK4 step of size `h` [s] of `q' = f(q)`.
#[inline]
pub fn step<const N: usize>(
    q: SVector<f64, N>,
    h: f64,
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
) -> SVector<f64, N> {
    let k1 = f(&q);
    let k2 = f(&(q + k1 * (h / 2.0)));
    let k3 = f(&(q + k2 * (h / 2.0)));
    let k4 = f(&(q + k3 * h));
    q + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Vector1;

    #[test]
    fn exponential_decay_has_fourth_order_error() {
        // q' = -q, q(0) = 1: one step of h has local error about h^5/120.
        let exact = (-0.1f64).exp();
        let q = step(Vector1::new(1.0), 0.1, |q| -q);
        assert_relative_eq!(q[0], exact, epsilon = 1e-7);
        let err_h = (q[0] - exact).abs();
        let q2 = step(step(Vector1::new(1.0), 0.05, |q| -q), 0.05, |q| -q);
        let err_h2 = (q2[0] - exact).abs();
        // Global error over a fixed interval scales as h^4: halving h divides it by about 16.
        assert!(err_h / err_h2 > 12.0, "{err_h} / {err_h2}");
    }
}
