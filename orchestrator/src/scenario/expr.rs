//! Numbers as written: a TOML number or a string holding an expression (`"3*pi/4"`), evaluated
//! as Rust evaluates it, bit for bit.

use std::f64::consts::PI;
use std::fmt;

use serde::Deserialize;
use serde::de::{self, Deserializer, SeqAccess, Visitor};

/// A finite number, written as a TOML integer, a TOML float or a string holding an expression.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Num(pub(super) f64);

pub(super) const NUM_EXPECTED: &str =
    "a number or a string expression such as \"pi/2\" or \"300*sqrt(2)\"";

pub(super) fn finite<E: de::Error>(v: f64, written: impl fmt::Display) -> Result<Num, E> {
    if v.is_finite() {
        Ok(Num(v))
    } else {
        Err(E::custom(format!("must be a finite number, got {written}")))
    }
}

pub(super) struct NumVisitor;

impl Visitor<'_> for NumVisitor {
    type Value = Num;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(NUM_EXPECTED)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<Num, E> {
        Ok(Num(v as f64))
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<Num, E> {
        Ok(Num(v as f64))
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Num, E> {
        finite(v, v)
    }

    fn visit_str<E: de::Error>(self, s: &str) -> Result<Num, E> {
        let v = eval(s).map_err(E::custom)?;
        finite(v, format_args!("{v} (from {s:?})"))
    }
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NumVisitor)
    }
}

/// One [`Num`] or a list of them (a bare number reads as a list of one).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct NumList(pub(super) Vec<f64>);

impl<'de> Deserialize<'de> for NumList {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = NumList;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "{NUM_EXPECTED}, or a list of them")
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<NumList, E> {
                NumVisitor.visit_i64(v).map(|n| NumList(vec![n.0]))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<NumList, E> {
                NumVisitor.visit_u64(v).map(|n| NumList(vec![n.0]))
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<NumList, E> {
                NumVisitor.visit_f64(v).map(|n| NumList(vec![n.0]))
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<NumList, E> {
                NumVisitor.visit_str(s).map(|n| NumList(vec![n.0]))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<NumList, A::Error> {
                let mut out = Vec::new();
                while let Some(n) = seq.next_element::<Num>()? {
                    out.push(n.0);
                }
                Ok(NumList(out))
            }
        }
        d.deserialize_any(V)
    }
}

/// Exactly `N` [`Num`]s, an array such as a pose `[x, y, theta]` or a point `[x, y]`: fewer or
/// more elements are an error (serde's arrays would ignore the extra ones).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Nums<const N: usize>(pub(super) [Num; N]);

impl<'de, const N: usize> Deserialize<'de> for Nums<N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<const N: usize>;
        impl<'de, const N: usize> Visitor<'de> for V<N> {
            type Value = Nums<N>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                let names = if N == 2 { "[x, y]" } else { "[x, y, theta]" };
                write!(f, "an array of exactly {N} numbers {names}")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Nums<N>, A::Error> {
                let mut out = [Num(0.0); N];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                let mut len = N;
                while seq.next_element::<de::IgnoredAny>()?.is_some() {
                    len += 1;
                }
                if len > N {
                    return Err(de::Error::invalid_length(len, &self));
                }
                Ok(Nums(out))
            }
        }
        d.deserialize_seq(V::<N>)
    }
}

/// Evaluates a tiny arithmetic expression:
/// ```text
/// sum     := product (("+" | "-") product)*
/// product := unary (("*" | "/") unary)*
/// unary   := ("+" | "-") unary | atom
/// atom    := number | "pi" | "sqrt" "(" sum ")" | "(" sum ")"
/// ```
/// Operators associate to the left, as in Rust, so `"3*pi/4"` is `3.0 * PI / 4.0` exactly.
pub(super) fn eval(text: &str) -> Result<f64, String> {
    let mut p = Expr {
        text,
        bytes: text.as_bytes(),
        pos: 0,
        depth: 0,
    };
    let v = p.sum()?;
    if p.peek().is_some() {
        return Err(p.expected("an operator (+ - * /) or the end"));
    }
    Ok(v)
}

/// Recursive-descent state of [`eval`]. `pos` only ever steps over ASCII, so it always lies on a
/// character boundary.
pub(super) struct Expr<'a> {
    pub(super) text: &'a str,
    pub(super) bytes: &'a [u8],
    pub(super) pos: usize,
    pub(super) depth: usize,
}

impl Expr<'_> {
    /// Bounds the recursion, so that `"(((((..."` cannot overflow the stack.
    pub(super) const MAX_DEPTH: usize = 64;

    pub(super) fn peek(&mut self) -> Option<u8> {
        while self
            .bytes
            .get(self.pos)
            .is_some_and(u8::is_ascii_whitespace)
        {
            self.pos += 1;
        }
        self.bytes.get(self.pos).copied()
    }

    pub(super) fn expected(&self, what: &str) -> String {
        let at = self.text[..self.pos].chars().count() + 1;
        format!(
            "cannot evaluate {:?}: expected {what} at character {at}",
            self.text
        )
    }

    pub(super) fn nested(
        &mut self,
        f: impl FnOnce(&mut Self) -> Result<f64, String>,
    ) -> Result<f64, String> {
        if self.depth == Self::MAX_DEPTH {
            return Err(format!(
                "cannot evaluate {:?}: nested too deeply",
                self.text
            ));
        }
        self.depth += 1;
        let v = f(self);
        self.depth -= 1;
        v
    }

    pub(super) fn sum(&mut self) -> Result<f64, String> {
        let mut v = self.product()?;
        loop {
            match self.peek() {
                Some(b'+') => {
                    self.pos += 1;
                    v += self.product()?;
                }
                Some(b'-') => {
                    self.pos += 1;
                    v -= self.product()?;
                }
                _ => return Ok(v),
            }
        }
    }

    pub(super) fn product(&mut self) -> Result<f64, String> {
        let mut v = self.unary()?;
        loop {
            match self.peek() {
                Some(b'*') => {
                    self.pos += 1;
                    v *= self.unary()?;
                }
                Some(b'/') => {
                    self.pos += 1;
                    v /= self.unary()?;
                }
                _ => return Ok(v),
            }
        }
    }

    pub(super) fn unary(&mut self) -> Result<f64, String> {
        match self.peek() {
            Some(b'-') => {
                self.pos += 1;
                self.nested(Self::unary).map(|v| -v)
            }
            Some(b'+') => {
                self.pos += 1;
                self.nested(Self::unary)
            }
            _ => self.atom(),
        }
    }

    pub(super) fn atom(&mut self) -> Result<f64, String> {
        match self.peek() {
            Some(b'(') => {
                self.pos += 1;
                let v = self.nested(Self::sum)?;
                self.close()?;
                Ok(v)
            }
            Some(c) if c.is_ascii_digit() || c == b'.' => self.number(),
            Some(c) if c.is_ascii_alphabetic() => {
                let start = self.pos;
                while self
                    .bytes
                    .get(self.pos)
                    .is_some_and(|c| c.is_ascii_alphanumeric() || *c == b'_')
                {
                    self.pos += 1;
                }
                match &self.text[start..self.pos] {
                    "pi" => Ok(PI),
                    "sqrt" => {
                        if self.peek() != Some(b'(') {
                            return Err(self.expected("`(` after `sqrt`"));
                        }
                        self.pos += 1;
                        let v = self.nested(Self::sum)?;
                        self.close()?;
                        Ok(v.sqrt())
                    }
                    name => {
                        let name = name.to_owned();
                        self.pos = start;
                        Err(self.expected(&format!(
                            "a number, `pi`, `sqrt(..)` or `(`, not the unknown name `{name}`,"
                        )))
                    }
                }
            }
            _ => Err(self.expected("a number, `pi`, `sqrt(..)` or `(`")),
        }
    }

    pub(super) fn close(&mut self) -> Result<(), String> {
        if self.peek() == Some(b')') {
            self.pos += 1;
            Ok(())
        } else {
            Err(self.expected("`)`"))
        }
    }

    pub(super) fn skip_digits(&mut self) {
        while self.bytes.get(self.pos).is_some_and(u8::is_ascii_digit) {
            self.pos += 1;
        }
    }

    pub(super) fn number(&mut self) -> Result<f64, String> {
        let start = self.pos;
        self.skip_digits();
        if self.bytes.get(self.pos) == Some(&b'.') {
            self.pos += 1;
            self.skip_digits();
        }
        if matches!(self.bytes.get(self.pos), Some(b'e' | b'E')) {
            let mark = self.pos;
            self.pos += 1;
            if matches!(self.bytes.get(self.pos), Some(b'+' | b'-')) {
                self.pos += 1;
            }
            if self.bytes.get(self.pos).is_some_and(u8::is_ascii_digit) {
                self.skip_digits();
            } else {
                self.pos = mark;
            }
        }
        self.text[start..self.pos].parse::<f64>().map_err(|_| {
            self.pos = start;
            self.expected("a number")
        })
    }
}

#[cfg(test)]
mod tests {
    use plant::Pose;

    use super::*;
    use crate::scenario::test_util::{assert_error, load};

    #[test]
    fn expressions_evaluate_as_rust_does_bit_for_bit() {
        let cases = [
            ("pi/2", PI / 2.0),
            ("3*pi/4", 3.0 * PI / 4.0),
            ("-3*pi/4", -3.0 * PI / 4.0),
            ("300*sqrt(2)", 300.0 * 2f64.sqrt()),
            ("pi/2 + 0.3", PI / 2.0 + 0.3),
            (" pi / 2 - 0.1 ", PI / 2.0 - 0.1),
            ("1 + 2 * 3", 7.0),
            ("(1 + 2) * 3", 9.0),
            ("8 / 4 / 2", 1.0),
            ("2 - -1", 3.0),
            ("2.5e-3", 0.0025),
            ("1E2", 100.0),
            ("sqrt(sqrt(16))", 2.0),
            ("42", 42.0),
        ];
        for (text, want) in cases {
            assert_eq!(eval(text).unwrap().to_bits(), want.to_bits(), "{text}");
        }
    }

    #[test]
    fn bad_expressions_say_what_was_expected_and_where() {
        for (text, says) in [
            (
                "pi/",
                "expected a number, `pi`, `sqrt(..)` or `(` at character 4",
            ),
            (
                "2pi",
                "expected an operator (+ - * /) or the end at character 2",
            ),
            ("(1 + 2", "expected `)` at character 7"),
            ("tau", "unknown name `tau`"),
            ("sqrt 2", "expected `(` after `sqrt`"),
            ("", "at character 1"),
        ] {
            let e = eval(text).unwrap_err();
            assert!(e.contains(says), "{text:?}: {e:?}");
        }
        let deep = "(".repeat(1000) + "1" + &")".repeat(1000);
        assert!(eval(&deep).unwrap_err().contains("nested too deeply"));
    }
    #[test]
    fn an_array_with_extra_elements_is_refused_at_the_field() {
        let follower = "[leader]\n[[followers]]\nparent = 0\nl_d = 10\nphi_d = 0\n";
        let says = "invalid length 4, expected an array of exactly 3 numbers [x, y, theta]";
        assert_error(
            &format!("{follower}pose = [100, 0, 1, \"garbage\"]\n"),
            6,
            "followers[0].pose",
            says,
        );
        assert_error(
            "followers = []\n[leader]\npose = [1, 2, 3, 4]\n",
            3,
            "leader.pose",
            says,
        );
        assert_error(
            "[formation]\nkind = \"chain\"\nfollowers = 2\nl_d = 10\nphi_d = 0\n\
             offset = [1, 2, 3, [4]]\n",
            6,
            "formation.offset",
            says,
        );
        assert_error(
            "followers = []\n[leader.path]\nkind = \"polyline\"\npoints = [[0, 0], [10, 0, 5]]\n",
            4,
            "leader.path.points[1]",
            "invalid length 3, expected an array of exactly 2 numbers [x, y]",
        );
        // Too few is refused as before, and exactly enough is read.
        assert_error(
            &format!("{follower}pose = [1, 2]\n"),
            6,
            "followers[0].pose",
            "invalid length 2, expected an array of exactly 3 numbers",
        );
        let spec = load(&format!("{follower}pose = [100, 0, 1]\n"))
            .unwrap()
            .spec;
        assert_eq!(
            spec.plant.initial[1],
            Pose {
                x: 100.0,
                y: 0.0,
                theta: 1.0
            }
        );
    }
}
