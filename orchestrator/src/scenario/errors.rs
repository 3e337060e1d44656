//! [`ScenarioError`] and where it points: the file being loaded ([`Cx`]) turns a byte span into
//! `file:line:col: field: what`; [`Rule`] says what a number must satisfy.

use std::ops::Range;
use std::path::PathBuf;

use toml::Spanned;

use super::expr::Num;

/// Why a scenario cannot be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The scenario file cannot be read.
    #[error("cannot read scenario file {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// Neither a builtin scenario nor an existing file has this name.
    #[error("no scenario `{name}`: it is neither a builtin ({builtins}) nor an existing file")]
    NotFound {
        /// The name or path given.
        name: String,
        /// The names of the builtin scenarios, comma separated.
        builtins: String,
    },
    /// The text is not valid TOML.
    #[error("{file}:{line}:{col}: {what}")]
    Syntax {
        /// File label.
        file: String,
        /// Line, from 1.
        line: usize,
        /// Column in characters, from 1.
        col: usize,
        /// What is wrong.
        what: String,
    },
    /// The file is not UTF-8 text.
    #[error("{file}:{line}:{col}: not UTF-8 text: byte {byte:#04x} at byte offset {offset}")]
    NotUtf8 {
        /// File label.
        file: String,
        /// Line, from 1.
        line: usize,
        /// Column in characters, from 1.
        col: usize,
        /// Offset of the first byte that is not UTF-8, from 0.
        offset: usize,
        /// That byte.
        byte: u8,
    },
    /// A value or a table of the file is not allowed.
    #[error("{file}:{line}:{col}: {field}: {what}")]
    Invalid {
        /// File label.
        file: String,
        /// Line, from 1.
        line: usize,
        /// Column in characters, from 1.
        col: usize,
        /// Field path, e.g. `followers[1].mass`.
        field: String,
        /// What is allowed and what was found.
        what: String,
    },
    /// Something the file must say is absent, or a default does not fit the rest of the file.
    #[error("{file}: {field}: {what}")]
    Missing {
        /// File label.
        file: String,
        /// Field path.
        field: String,
        /// What is needed.
        what: String,
    },
    /// The TOML parser reported an error without a position.
    #[error("{file}: {what}")]
    Toml {
        /// File label.
        file: String,
        /// The parser's message.
        what: String,
    },
    /// A command-line override is not allowed.
    #[error("command line: --{flag}: {what}")]
    Override {
        /// The option, without its dashes.
        flag: &'static str,
        /// What is allowed and what was found.
        what: String,
    },
}

/// What a number must satisfy.
#[derive(Debug, Clone, Copy)]
pub(super) enum Rule {
    /// Strictly greater than zero.
    Positive,
    /// Zero or greater.
    NonNegative,
    /// In [0, 1].
    Probability,
}

impl Rule {
    pub(super) fn check(self, v: f64) -> Result<f64, String> {
        let (ok, what) = match self {
            Rule::Positive => (v > 0.0, "must be positive and finite"),
            Rule::NonNegative => (v >= 0.0, "must be zero or positive"),
            Rule::Probability => ((0.0..=1.0).contains(&v), "must be a probability in [0, 1]"),
        };
        if ok && v.is_finite() {
            Ok(v)
        } else {
            Err(format!("{what}, got {v}"))
        }
    }
}

/// `a.b`, or `b` at the top level.
pub(super) fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_owned()
    } else {
        format!("{prefix}.{name}")
    }
}

/// The file being loaded: its label for messages and its text for line and column numbers.
pub(super) struct Cx<'a> {
    pub(super) file: &'a str,
    pub(super) text: &'a str,
}

impl Cx<'_> {
    /// The error for `bytes`, a file that is not UTF-8: where its first invalid byte is.
    pub(super) fn not_utf8(file: &str, bytes: &[u8], e: &std::str::Utf8Error) -> ScenarioError {
        let offset = e.valid_up_to();
        let text = std::str::from_utf8(&bytes[..offset]).expect("valid up to here");
        let (line, col) = Cx { file, text }.line_col(offset);
        ScenarioError::NotUtf8 {
            file: file.to_owned(),
            line,
            col,
            offset,
            byte: bytes[offset],
        }
    }

    /// Line and column (in characters), both from 1, of a byte offset.
    pub(super) fn line_col(&self, offset: usize) -> (usize, usize) {
        let mut offset = offset.min(self.text.len());
        while !self.text.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &self.text[..offset];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        (line, before[line_start..].chars().count() + 1)
    }

    pub(super) fn at(
        &self,
        span: Range<usize>,
        field: impl Into<String>,
        what: impl Into<String>,
    ) -> ScenarioError {
        let (line, col) = self.line_col(span.start);
        ScenarioError::Invalid {
            file: self.file.to_owned(),
            line,
            col,
            field: field.into(),
            what: what.into(),
        }
    }

    pub(super) fn missing(
        &self,
        field: impl Into<String>,
        what: impl Into<String>,
    ) -> ScenarioError {
        ScenarioError::Missing {
            file: self.file.to_owned(),
            field: field.into(),
            what: what.into(),
        }
    }

    pub(super) fn num(
        &self,
        v: &Spanned<Num>,
        field: &str,
        rule: Rule,
    ) -> Result<f64, ScenarioError> {
        rule.check(v.get_ref().0)
            .map_err(|what| self.at(v.span(), field, what))
    }

    pub(super) fn opt(
        &self,
        v: Option<&Spanned<Num>>,
        field: &str,
        rule: Rule,
        default: f64,
    ) -> Result<f64, ScenarioError> {
        v.map_or(Ok(default), |v| self.num(v, field, rule))
    }

    /// A parser error with its position and, when it can be found, the field path at it.
    pub(super) fn toml_error(&self, e: &toml::de::Error) -> ScenarioError {
        let what = e.message().trim_end().to_owned();
        let Some(span) = e.span() else {
            return ScenarioError::Toml {
                file: self.file.to_owned(),
                what,
            };
        };
        let (line, col) = self.line_col(span.start);
        // The parser says only "duplicate key"; its span is the key as written.
        let what = match self.text.get(span.clone()).map(str::trim) {
            Some(key) if what == "duplicate key" && !key.is_empty() => {
                format!("duplicate key `{key}`: a key may be given only once in a table")
            }
            _ => what,
        };
        match field_at(self.text, &span) {
            Some(field) => ScenarioError::Invalid {
                file: self.file.to_owned(),
                line,
                col,
                field,
                what,
            },
            None => ScenarioError::Syntax {
                file: self.file.to_owned(),
                line,
                col,
                what,
            },
        }
    }
}

/// The path (`followers[1].mass`) of the innermost key or value whose span holds `target`;
/// `None` if the text is not valid TOML.
pub(super) fn field_at(text: &str, target: &Range<usize>) -> Option<String> {
    use toml::de::{DeTable, DeValue};

    fn table(t: &DeTable, prefix: &str, target: &Range<usize>, best: &mut Option<(usize, String)>) {
        for (k, v) in t {
            let path = join(prefix, k.get_ref());
            consider(&k.span(), &path, target, best);
            value(v, &path, target, best);
        }
    }
    fn value(
        v: &Spanned<DeValue>,
        path: &str,
        target: &Range<usize>,
        best: &mut Option<(usize, String)>,
    ) {
        consider(&v.span(), path, target, best);
        match v.get_ref() {
            DeValue::Table(t) => table(t, path, target, best),
            DeValue::Array(a) => {
                for (i, e) in a.iter().enumerate() {
                    value(e, &format!("{path}[{i}]"), target, best);
                }
            }
            _ => {}
        }
    }
    // Children are visited after their parent, so on equal spans (an array of tables and its
    // first element share the header) the deeper path wins.
    fn consider(
        span: &Range<usize>,
        path: &str,
        target: &Range<usize>,
        best: &mut Option<(usize, String)>,
    ) {
        if span.start <= target.start
            && target.end <= span.end
            && best.as_ref().is_none_or(|b| span.len() <= b.0)
        {
            *best = Some((span.len(), path.to_owned()));
        }
    }

    let doc = DeTable::parse(text).ok()?;
    let mut best = None;
    table(doc.get_ref(), "", target, &mut best);
    best.map(|b| b.1)
}

#[cfg(test)]
mod tests {
    use crate::scenario::test_util::*;

    #[test]
    fn an_error_reads_file_line_column_field_and_what_is_allowed() {
        let text = r#"[leader]
pose = [400, 300, "pi/2"]

[[followers]]
parent = 0
l_d = 100
phi_d = "pi/2"
pose = [100, 0, "pi/2"]

[[followers]]
parent = 0
mass = -3
l_d = 100
phi_d = "-pi/2"
"#;
        let e = load(text).unwrap_err().to_string();
        assert_eq!(
            e,
            "t.toml:12:8: followers[1].mass: must be positive and finite, got -3"
        );
    }

    #[test]
    fn an_unknown_field_is_named_with_its_table() {
        assert_error(
            "followers = []\n[leader]\nspeed = 3\n",
            3,
            "leader.speed",
            "unknown field `speed`",
        );
        assert_error(
            "followers = []\n[leader]\npath = { kind = \"line\", speed = 3 }\n",
            3,
            "leader.path.speed",
            "unknown field `speed`",
        );
        assert_error(
            "followers = []\n[gains.c2]\nc4 = 1\n",
            3,
            "gains.c2.c4",
            "expected one of",
        );
        assert_error("followers = []\nlenght = 3\n", 2, "lenght", "unknown field");
    }

    #[test]
    fn a_wrong_type_is_named_with_what_is_expected() {
        assert_error(
            "followers = []\ndt = true\n",
            2,
            "dt",
            "a number or a string expression",
        );
        assert_error(
            "[leader]\n[[followers]]\nparent = 0\nl_d = 10\nphi_d = 0\npose = [1, 2]\n",
            6,
            "followers[0].pose",
            "invalid length 2",
        );
        assert_error(
            "followers = []\n[leader]\npose = [0, \"x\", 0]\n",
            3,
            "leader.pose[1]",
            "unknown name `x`",
        );
    }

    #[test]
    fn a_toml_syntax_error_has_a_position() {
        let e = load("followers = []\ndt = \n").unwrap_err().to_string();
        assert!(e.starts_with("t.toml:2:"), "{e}");
        let e = load("followers = []\nfollowers = []\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.toml:2:1: "), "{e}");
    }
    #[test]
    fn a_duplicate_key_is_named_where_it_repeats() {
        for (text, at, key) in [
            ("followers = []\ndt = 0.001\ndt = 0.002\n", "3:1", "dt"),
            (
                "followers = []\n[leader]\nmass = 1\nmass = 2\n",
                "4:1",
                "mass",
            ),
            ("followers = []\n[leader]\n[leader]\n", "3:2", "leader"),
            (
                "followers = []\n[leader]\npath = { kind = \"line\", v = 1, v = 2 }\n",
                "3:32",
                "v",
            ),
        ] {
            assert_eq!(
                load(text).unwrap_err().to_string(),
                format!(
                    "{LABEL}:{at}: duplicate key `{key}`: a key may be given only once in a table"
                )
            );
        }
    }
}
