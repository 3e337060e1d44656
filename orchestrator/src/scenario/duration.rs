//! Durations as written (`"20ms"`, `"0.02 s"`, `"40 steps"`, a bare number of ms): the one
//! parser for scenario files and the command line.

use std::fmt;

use serde::Deserialize;
use serde::de::{self, Deserializer, Visitor};

use super::expr::eval;

/// The unit a [`Dur`] was written in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Unit {
    Ms,
    S,
    Steps,
}

/// A duration as written: a bare number of milliseconds, or a string `"<expression> <unit>"`
/// with the unit `ms`, `s` or `steps` (milliseconds without a unit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Dur {
    pub(super) value: f64,
    pub(super) unit: Unit,
}

pub(super) const DUR_EXPECTED: &str = "a duration: a number of milliseconds, or a string with a unit such as \
                            \"20ms\", \"0.02 s\" or \"40 steps\"";

impl Dur {
    /// Parses `"20ms"`, `"0.02 s"`, `"40 steps"`, `"1/30 s"`, `"20"` (ms).
    pub(super) fn parse(text: &str) -> Result<Dur, String> {
        let t = text.trim_end();
        let (expr, unit) = t.split_at(t.trim_end_matches(|c: char| c.is_ascii_alphabetic()).len());
        let unit = match unit {
            "" | "ms" => Unit::Ms,
            "s" => Unit::S,
            "step" | "steps" => Unit::Steps,
            other => {
                return Err(format!(
                    "unknown unit `{other}` in {text:?}; a duration's unit is `ms`, `s` or `steps` \
                     (a bare number is ms)"
                ));
            }
        };
        let value = eval(expr)?;
        if !value.is_finite() {
            return Err(format!(
                "must be a finite duration, got {value} (from {text:?})"
            ));
        }
        Ok(Dur { value, unit })
    }

    /// The duration in steps of `dt` [s], not rounded.
    pub(super) fn steps(self, dt: f64) -> f64 {
        match self.unit {
            Unit::Ms => self.value / 1000.0 / dt,
            Unit::S => self.value / dt,
            Unit::Steps => self.value,
        }
    }
}

impl fmt::Display for Dur {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let unit = match self.unit {
            Unit::Ms => "ms",
            Unit::S => "s",
            Unit::Steps => "steps",
        };
        write!(f, "{} {unit}", self.value)
    }
}

impl<'de> Deserialize<'de> for Dur {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Dur;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(DUR_EXPECTED)
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Dur, E> {
                self.visit_f64(v as f64)
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Dur, E> {
                self.visit_f64(v as f64)
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Dur, E> {
                if v.is_finite() {
                    Ok(Dur {
                        value: v,
                        unit: Unit::Ms,
                    })
                } else {
                    Err(E::custom(format!("must be a finite duration, got {v}")))
                }
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<Dur, E> {
                Dur::parse(s).map_err(E::custom)
            }
        }
        d.deserialize_any(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse_with_their_unit() {
        let d = |t: &str| Dur::parse(t).unwrap();
        assert_eq!(
            d("20ms"),
            Dur {
                value: 20.0,
                unit: Unit::Ms
            }
        );
        assert_eq!(
            d(" 2 * 10 ms "),
            Dur {
                value: 20.0,
                unit: Unit::Ms
            }
        );
        assert_eq!(
            d("1e-3s"),
            Dur {
                value: 0.001,
                unit: Unit::S
            }
        );
        assert_eq!(
            d("1 step"),
            Dur {
                value: 1.0,
                unit: Unit::Steps
            }
        );
        assert_eq!(
            d("sqrt(4)"),
            Dur {
                value: 2.0,
                unit: Unit::Ms
            }
        );
        assert!(Dur::parse("ms").unwrap_err().contains("at character 1"));
        assert!(
            Dur::parse("2*pi")
                .unwrap_err()
                .contains("unknown unit `pi`")
        );
        // Written back as "<shortest round-trip f64> steps", a duration reads back bit for bit.
        for v in [
            0.1f64 + 0.2,
            1.0 / 3.0,
            20.000000000000004,
            1e-300,
            1e300,
            -0.0,
        ] {
            let back = d(&format!("{v} steps"));
            assert_eq!(back.value.to_bits(), v.to_bits(), "{v}");
        }
    }
}
