//! Simulated time of a step, `t = step * dt`, computed in decimal so that it prints without float
//! noise. Used by the exports and by the divergence report.

/// `step * dt` as an exact decimal string, when `dt` prints as a plain decimal.
#[derive(Debug, Clone)]
pub struct Clock {
    /// dt = mantissa / 10^decimals, when it has such a form.
    decimal: Option<(u128, u32)>,
    dt: f64,
}

impl Clock {
    /// The clock of a log with step `dt` [s].
    pub fn new(dt: f64) -> Self {
        let s = format!("{dt}");
        let decimal = s
            .split_once('.')
            .map_or(Some((s.as_str(), "")), Some)
            .and_then(|(int, frac)| {
                let digits = format!("{int}{frac}");
                Some((digits.parse::<u128>().ok()?, frac.len() as u32))
            });
        Self { decimal, dt }
    }

    /// `t` of `step` as text, e.g. `0.0045`.
    pub fn text(&self, step: u64) -> String {
        let Some((m, d)) = self.decimal else {
            return format!("{}", step as f64 * self.dt);
        };
        let v = m * u128::from(step);
        let p = 10u128.pow(d);
        let (int, frac) = (v / p, v % p);
        if frac == 0 {
            return int.to_string();
        }
        let frac = format!("{frac:0width$}", width = d as usize);
        format!("{int}.{}", frac.trim_end_matches('0'))
    }

    /// `t` of `step` [s]: the double nearest the decimal [`Clock::text`].
    pub fn seconds(&self, step: u64) -> f64 {
        self.text(step).parse().expect("a decimal number")
    }

    /// `t` of `step` in whole nanoseconds (MCAP log time).
    pub fn nanos(&self, step: u64) -> u64 {
        match self.decimal {
            Some((m, d)) if d <= 9 => (m * u128::from(step) * 10u128.pow(9 - d)) as u64,
            _ => (step as f64 * self.dt * 1e9).round() as u64,
        }
    }
}
