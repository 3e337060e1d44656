//! Durations as written (`"20ms"`, `"0.02 s"`, `"40 steps"`, a bare number of ms): the one
//! parser for scenario files and the command line.

use std::fmt;

use serde::Deserialize;
use serde::de::{self, Deserializer, Visitor};

use super::expr::eval;

/// The unit a [`Dur`] was written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unit {
    /// Milliseconds (also a bare number).
    Ms,
    /// Seconds.
    S,
    /// Steps of the run's `dt`.
    Steps,
}

/// A duration as written: a bare number of milliseconds, or a string `"<expression> <unit>"`
/// with the unit `ms`, `s` or `steps` (milliseconds without a unit). Finite; the sign is the
/// caller's to check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dur {
    pub(super) value: f64,
    pub(super) unit: Unit,
}

pub(super) const DUR_EXPECTED: &str = "a duration: a number of milliseconds, or a string with a unit such as \
                            \"20ms\", \"0.02 s\" or \"40 steps\"";

impl Dur {
    /// Parses `"20ms"`, `"0.02 s"`, `"40 steps"`, `"1/30 s"`, `"20"` (ms).
    ///
    /// # Errors
    /// An unknown unit, an expression that does not evaluate, or a value that is not finite.
    pub fn parse(text: &str) -> Result<Dur, String> {
        let (expr, unit) = split_unit(text)?;
        Self::finish(text, expr, unit.unwrap_or(Unit::Ms))
    }

    /// Parses a comma-separated list such as `"0,10,50,100ms"` or `"0,40 steps"`: each value as
    /// [`Dur::parse`] reads it, where a unit at the end of the list applies to every value
    /// written without one (`"0.01s,20"` is 0.01 s and 20 ms, `"0,40 steps"` 0 and 40 steps).
    ///
    /// # Errors
    /// The first value [`Dur::parse`] refuses, with the value.
    pub fn parse_list(text: &str) -> Result<Vec<Dur>, String> {
        let items: Vec<&str> = text.split(',').collect();
        let last = items
            .last()
            .map_or(Ok(None), |t| split_unit(t).map(|u| u.1))?;
        items
            .iter()
            .map(|t| {
                let (expr, unit) = split_unit(t)?;
                Self::finish(t, expr, unit.or(last).unwrap_or(Unit::Ms))
            })
            .collect()
    }

    fn finish(text: &str, expr: &str, unit: Unit) -> Result<Dur, String> {
        let value = eval(expr)?;
        if !value.is_finite() {
            return Err(format!(
                "must be a finite duration, got {value} (from {text:?})"
            ));
        }
        Ok(Dur { value, unit })
    }

    /// The number as written, in [`Dur::unit`].
    #[must_use]
    pub fn value(self) -> f64 {
        self.value
    }

    /// The unit as written.
    #[must_use]
    pub fn unit(self) -> Unit {
        self.unit
    }

    /// The duration in milliseconds (`value * 1000` for seconds), or `None` for one in steps,
    /// which needs the run's `dt`.
    #[must_use]
    pub fn millis(self) -> Option<f64> {
        match self.unit {
            Unit::Ms => Some(self.value),
            Unit::S => Some(self.value * 1000.0),
            Unit::Steps => None,
        }
    }

    /// The duration in steps of `dt` [s], not rounded.
    #[must_use]
    pub fn steps(self, dt: f64) -> f64 {
        match self.unit {
            Unit::Ms => self.value / 1000.0 / dt,
            Unit::S => self.value / dt,
            Unit::Steps => self.value,
        }
    }
}

/// `text` split into its expression and its unit (`None` without one, trailing space trimmed).
fn split_unit(text: &str) -> Result<(&str, Option<Unit>), String> {
    let t = text.trim_end();
    let (expr, unit) = t.split_at(t.trim_end_matches(|c: char| c.is_ascii_alphabetic()).len());
    let unit = match unit {
        "" => None,
        "ms" => Some(Unit::Ms),
        "s" => Some(Unit::S),
        "step" | "steps" => Some(Unit::Steps),
        other => {
            return Err(format!(
                "unknown unit `{other}` in {text:?}; a duration's unit is `ms`, `s` or `steps` \
                 (a bare number is ms)"
            ));
        }
    };
    Ok((expr, unit))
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
    #[test]
    fn a_list_of_durations_takes_its_last_unit_for_the_values_without_one() {
        let list = |t: &str| {
            Dur::parse_list(t)
                .unwrap()
                .into_iter()
                .map(|d| (d.value, d.unit))
                .collect::<Vec<_>>()
        };
        assert_eq!(
            list("0,10,50,100ms"),
            [
                (0.0, Unit::Ms),
                (10.0, Unit::Ms),
                (50.0, Unit::Ms),
                (100.0, Unit::Ms)
            ]
        );
        assert_eq!(
            list("0,40 steps"),
            [(0.0, Unit::Steps), (40.0, Unit::Steps)]
        );
        assert_eq!(list("0.01s,20"), [(0.01, Unit::S), (20.0, Unit::Ms)]);
        assert_eq!(list("5, 1/30 s"), [(5.0, Unit::S), (1.0 / 30.0, Unit::S)]);
        assert_eq!(list("20"), [(20.0, Unit::Ms)]);
        // Each value reads as `Dur::parse` reads it alone.
        for t in ["20ms", " 2 * 10 ms ", "1e-3s", "1 step", "sqrt(4)"] {
            assert_eq!(Dur::parse_list(t).unwrap(), [Dur::parse(t).unwrap()], "{t}");
        }
        assert!(
            Dur::parse_list("0,,10ms")
                .unwrap_err()
                .contains("at character 1")
        );
        assert!(
            Dur::parse_list("0,10 parsecs")
                .unwrap_err()
                .contains("unknown unit")
        );
    }
}
