//! Overrides of any field of a scenario, in the dotted form of its TOML (`gains.unified.c1`,
//! `network.jitter.std`, `followers[2].l_d`): each is set in the file's value tree, and the tree
//! then goes through the ordinary parse and validation, so that every field can be overridden,
//! every value is read like the file's own (`"pi/2"`, `"10ms"`) and checked by the same rules.
//!
//! Errors name the field and the value, never a line of the rewritten text (the file itself is
//! loaded first, so that its own errors keep their `file:line:col`).

use super::builtin::BUILTIN;
use super::{Loaded, Overrides, ScenarioError, load_str};
use std::fmt::Write as _;

/// Why an override cannot be applied.
#[derive(Debug, thiserror::Error)]
pub enum OverrideError {
    /// The field path is not of the form `a.b[2].c`.
    #[error("`{path}` is not a field path (like gains.unified.c1 or followers[2].l_d): {what}")]
    Path {
        /// The path as given.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// The path goes through a value that is not a table or an array, or past an array's end.
    #[error("{path}: {what}")]
    Shape {
        /// The path as given.
        path: String,
        /// What is in the way.
        what: String,
    },
    /// The scenario has no such field.
    #[error("{field}: no such field{}", hint(suggest, valid))]
    Unknown {
        /// The field path of the unknown name.
        field: String,
        /// The nearest valid names, full paths, best first.
        suggest: Vec<String>,
        /// Every valid name at that place.
        valid: Vec<String>,
    },
    /// The scenario with the overrides is refused by its own validation.
    #[error("{0}")]
    Invalid(String),
}

fn hint(suggest: &[String], valid: &[String]) -> String {
    match (suggest, valid) {
        ([], []) => String::new(),
        ([], v) => format!("; valid here: {}", v.join(", ")),
        (s, _) => format!("; did you mean {}?", s.join(" or ")),
    }
}

/// One step of a field path: a table key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Seg {
    Key(String),
    Index(usize),
}

/// A field of a scenario in the dotted form of its TOML: `gains.unified.c1`, `followers[2].l_d`
/// (`followers[k]` counts from 0 in file order, so `followers[2]` is robot 3).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldPath {
    text: String,
    segs: Vec<Seg>,
}

impl FieldPath {
    /// Parses `a.b[2].c`: keys of letters, digits, `_` and `-`, each optionally indexed.
    pub fn parse(s: &str) -> Result<Self, OverrideError> {
        let bad = |what: &str| OverrideError::Path {
            path: s.to_owned(),
            what: what.to_owned(),
        };
        let mut segs = Vec::new();
        for part in s.split('.') {
            let (key, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
            let key_ok = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
            if key.is_empty() || !key.chars().all(key_ok) {
                return Err(bad(
                    "every part needs a name of letters, digits, `_` or `-`",
                ));
            }
            segs.push(Seg::Key(key.to_owned()));
            while !rest.is_empty() {
                let close = rest.find(']').ok_or_else(|| bad("`[` without `]`"))?;
                let index = rest[1..close]
                    .parse()
                    .map_err(|_| bad("an index is a whole number >= 0"))?;
                segs.push(Seg::Index(index));
                rest = &rest[close + 1..];
                if !rest.is_empty() && !rest.starts_with('[') {
                    return Err(bad("`]` must end the part or open another index"));
                }
            }
        }
        Ok(Self {
            text: s.to_owned(),
            segs,
        })
    }

    /// The path as written.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// The path of the first `n` steps, as written.
    fn prefix(&self, n: usize) -> String {
        let mut s = String::new();
        for seg in &self.segs[..n] {
            match seg {
                Seg::Key(k) if s.is_empty() => s.push_str(k),
                Seg::Key(k) => {
                    s.push('.');
                    s.push_str(k);
                }
                Seg::Index(i) => {
                    let _ = write!(s, "[{i}]");
                }
            }
        }
        s
    }
}

/// A value as TOML would read it after `key =`: `0.5`, `3`, `true`, `[1, 2]`, `"x"`, `{ p = 0.1 }`;
/// anything else (`hold`, `10ms`, `pi/2`) is that text as a string, which is how the scenario
/// format writes names, durations and expressions.
pub fn parse_value(s: &str) -> toml::Value {
    let s = s.trim();
    match toml::from_str::<toml::Table>(&format!("v = {s}")) {
        Ok(mut t) if t.len() == 1 => t.remove("v").expect("the one key"),
        _ => toml::Value::String(s.to_owned()),
    }
}

/// A scenario's text and the label its errors carry.
#[derive(Debug, Clone)]
pub struct Source {
    /// `scenarios/NAME.toml` for a builtin, else the path.
    pub label: String,
    /// The TOML text.
    pub text: String,
}

/// The text of a builtin scenario by name, otherwise of the file at that path.
pub fn source(name_or_path: &str) -> Result<Source, ScenarioError> {
    if let Some((name, _, text)) = BUILTIN.iter().find(|(n, ..)| *n == name_or_path) {
        return Ok(Source {
            label: format!("scenarios/{name}.toml"),
            text: (*text).to_owned(),
        });
    }
    let path = std::path::Path::new(name_or_path);
    if !path.exists() {
        return Err(ScenarioError::NotFound {
            name: name_or_path.to_owned(),
            builtins: BUILTIN.iter().map(|b| b.0).collect::<Vec<_>>().join(", "),
        });
    }
    let bytes = std::fs::read(path).map_err(|source| ScenarioError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let label = path.display().to_string();
    let text = String::from_utf8(bytes)
        .map_err(|e| super::errors::Cx::not_utf8(&label, e.as_bytes(), &e.utf8_error()))?;
    Ok(Source { label, text })
}

/// The scenario of `src` with every `(field, value)` of `sets` applied in order, then `ov`;
/// validated as a whole. With no `sets` this is [`load_str`] on the file itself.
pub fn load_with(
    src: &Source,
    sets: &[(&FieldPath, &toml::Value)],
    ov: &Overrides,
) -> Result<Loaded, OverrideError> {
    if sets.is_empty() {
        return load_str(&src.label, &src.text, ov)
            .map_err(|e| OverrideError::Invalid(e.to_string()));
    }
    let mut tree: toml::Table = toml::from_str(&src.text)
        .map_err(|e| OverrideError::Invalid(format!("{}: {}", src.label, e.message())))?;
    for (path, value) in sets {
        set(&mut tree, path, value)?;
    }
    let text = toml::to_string(&tree).map_err(|e| OverrideError::Invalid(e.to_string()))?;
    load_str(&src.label, &text, ov).map_err(|e| explain(e, sets))
}

/// Sets `path` in `tree`, creating the tables on the way.
fn set(tree: &mut toml::Table, path: &FieldPath, value: &toml::Value) -> Result<(), OverrideError> {
    let shape = |n: usize, what: String| OverrideError::Shape {
        path: path.prefix(n),
        what,
    };
    let Some(Seg::Key(first)) = path.segs.first() else {
        unreachable!("a parsed path starts with a key")
    };
    let mut cur = tree
        .entry(first.clone())
        .or_insert_with(|| empty_for(path.segs.get(1)));
    for (n, seg) in path.segs.iter().enumerate().skip(1) {
        let next = path.segs.get(n + 1);
        cur = match (seg, cur) {
            (Seg::Key(k), toml::Value::Table(t)) => {
                t.entry(k.clone()).or_insert_with(|| empty_for(next))
            }
            (Seg::Index(i), toml::Value::Array(a)) => {
                let len = a.len();
                a.get_mut(*i).ok_or_else(|| {
                    shape(
                        n,
                        format!(
                            "has {len} entries (indices 0 to {}), no [{i}]",
                            len as i64 - 1
                        ),
                    )
                })?
            }
            (_, other) => {
                let kind = if matches!(seg, Seg::Key(_)) {
                    "table"
                } else {
                    "array"
                };
                return Err(shape(n, format!("is a {}, not a {kind}", other.type_str())));
            }
        };
    }
    *cur = value.clone();
    Ok(())
}

/// What a missing step becomes: a table before a key, an array before an index, and a
/// placeholder (replaced at once) at the end.
fn empty_for(next: Option<&Seg>) -> toml::Value {
    match next {
        Some(Seg::Index(_)) => toml::Value::Array(Vec::new()),
        _ => toml::Value::Table(toml::Table::new()),
    }
}

/// The validation's error without the line and column of the rewritten text; an unknown field
/// with the nearest valid names.
fn explain(e: ScenarioError, sets: &[(&FieldPath, &toml::Value)]) -> OverrideError {
    let (field, what) = match e {
        ScenarioError::Invalid { field, what, .. } | ScenarioError::Missing { field, what, .. } => {
            (Some(field), what)
        }
        ScenarioError::Syntax { what, .. } | ScenarioError::Toml { what, .. } => (None, what),
        other => return OverrideError::Invalid(other.to_string()),
    };
    if let Some(unknown) = unknown_name(&what) {
        let valid = expected_names(&what);
        // The override that brought the name in, and where in it.
        for (path, _) in sets {
            let Some(n) = path
                .segs
                .iter()
                .position(|s| *s == Seg::Key(unknown.clone()))
            else {
                continue;
            };
            let parent = path.prefix(n);
            let full = |name: &str| super::errors::join(&parent, name);
            let suggest = nearest(&unknown, &valid).iter().map(|v| full(v)).collect();
            return OverrideError::Unknown {
                field: path.prefix(n + 1),
                suggest,
                valid: valid.iter().map(|v| full(v)).collect(),
            };
        }
    }
    OverrideError::Invalid(match field {
        Some(f) if !f.is_empty() => format!("{f}: {what}"),
        _ => what,
    })
}

/// The name of serde's "unknown field `x`, expected ..." message.
fn unknown_name(what: &str) -> Option<String> {
    let rest = what.strip_prefix("unknown field `")?;
    Some(rest[..rest.find('`')?].to_owned())
}

/// The names after "expected" in serde's message: "expected one of `a`, `b`" or "expected `a`".
fn expected_names(what: &str) -> Vec<String> {
    let Some(i) = what.find("expected") else {
        return Vec::new();
    };
    what[i..]
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_owned)
        .collect()
}

/// The names of `valid` nearest to `name` in edit distance (all at the best distance, at most
/// three), and only those close enough to be a typo (distance at most a third of the name, at
/// least 2).
fn nearest(name: &str, valid: &[String]) -> Vec<String> {
    let limit = (name.chars().count() / 3).max(2);
    let mut scored: Vec<(usize, &String)> = valid
        .iter()
        .map(|v| (edit_distance(name, v), v))
        .filter(|(d, _)| *d <= limit)
        .collect();
    scored.sort();
    let best = scored.first().map_or(0, |s| s.0);
    scored
        .into_iter()
        .take_while(|(d, _)| *d == best)
        .take(3)
        .map(|(_, v)| v.clone())
        .collect()
}

/// Levenshtein distance in characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let sub = diag + usize::from(ca != *cb);
            diag = row[j + 1];
            row[j + 1] = sub.min(row[j] + 1).min(diag + 1);
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The label the resolved text of paper-triangle names as its origin.
    fn src_label() -> String {
        source("paper-triangle").unwrap().label
    }

    fn load(name: &str, sets: &[(&str, &str)]) -> Result<Loaded, OverrideError> {
        let src = source(name).unwrap();
        let paths: Vec<(FieldPath, toml::Value)> = sets
            .iter()
            .map(|(p, v)| (FieldPath::parse(p).unwrap(), parse_value(v)))
            .collect();
        let refs: Vec<(&FieldPath, &toml::Value)> = paths.iter().map(|(p, v)| (p, v)).collect();
        load_with(&src, &refs, &Overrides::default())
    }

    #[test]
    fn values_read_like_toml_and_bare_words_are_strings() {
        assert_eq!(parse_value("0.5"), toml::Value::Float(0.5));
        assert_eq!(parse_value("3"), toml::Value::Integer(3));
        assert_eq!(parse_value("true"), toml::Value::Boolean(true));
        assert_eq!(parse_value("pi/2"), toml::Value::String("pi/2".into()));
        assert_eq!(parse_value("10ms"), toml::Value::String("10ms".into()));
        assert_eq!(parse_value("\"hold\""), toml::Value::String("hold".into()));
        assert!(matches!(parse_value("[1, 2, \"pi\"]"), toml::Value::Array(a) if a.len() == 3));
    }

    #[test]
    fn paths_parse_keys_and_indices_and_refuse_the_rest() {
        let p = FieldPath::parse("followers[2].l_d").unwrap();
        assert_eq!(
            p.segs,
            [
                Seg::Key("followers".into()),
                Seg::Index(2),
                Seg::Key("l_d".into())
            ]
        );
        assert_eq!(p.prefix(2), "followers[2]");
        for bad in ["", "a..b", "a[x]", "a[1", "a[1]b", "a b"] {
            assert!(FieldPath::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn any_field_is_set_and_checked_by_the_scenario_itself() {
        let base = load("chain-100", &[]).unwrap();
        let n = load("chain-100", &[("formation.followers", "3")]).unwrap();
        assert_eq!(n.spec.robots(), 4);
        assert_eq!(base.spec.robots(), 100);
        let dt = load("chain-10", &[("dt", "0.001"), ("duration", "1")]).unwrap();
        assert_eq!(dt.spec.steps, 1000);
        // An expression and a unit, as in the file.
        let j = load(
            "paper-triangle",
            &[
                ("network.jitter", "{ kind = \"normal\", std = \"10ms\" }"),
                ("robot.mass", "2*pi"),
            ],
        );
        let j = j.unwrap();
        assert!(
            j.resolved_toml.contains("6.283185307179586"),
            "{}",
            j.resolved_toml
        );
        let f = load("paper-triangle", &[("followers[1].l_d", "123")]).unwrap();
        assert_eq!(f.spec.slots()[2].map(|s| s.0), Some(123.0));
        assert_ne!(f.spec.slots()[1].map(|s| s.0), Some(123.0));
        // The same scenario loads back bit for bit from its resolved text.
        let again = load_str(&src_label(), &f.resolved_toml, &Overrides::default()).unwrap();
        assert_eq!(again.resolved_toml, f.resolved_toml);
    }

    #[test]
    fn an_unknown_field_names_the_nearest_valid_ones() {
        let e = load("paper-triangle", &[("gains.unified.c11", "1")]).unwrap_err();
        let m = e.to_string();
        assert!(
            m.starts_with("gains.unified.c11: no such field; did you mean gains.unified.c1"),
            "{m}"
        );
        let e = load("paper-triangle", &[("gain.unified.c1", "1")]).unwrap_err();
        assert!(e.to_string().contains("did you mean gains?"), "{e}");
        let e = load("paper-triangle", &[("zzzzzzzz", "1")]).unwrap_err();
        assert!(e.to_string().contains("valid here: name, "), "{e}");
    }

    #[test]
    fn wrong_types_bad_values_and_bad_shapes_are_refused_without_a_line_of_the_rewrite() {
        let m = load("chain-100", &[("formation.followers", "0")])
            .unwrap_err()
            .to_string();
        assert!(m.starts_with("formation.followers: "), "{m}");
        let m = load("chain-100", &[("formation.followers", "ten")])
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("formation.followers") && m.contains("ten"),
            "{m}"
        );
        let m = load("paper-triangle", &[("gains.unified.c1", "-1")])
            .unwrap_err()
            .to_string();
        assert!(m.starts_with("gains.unified.c1: "), "{m}");
        assert!(!m.contains("toml:"), "no line of the rewritten text: {m}");
        let m = load("paper-triangle", &[("followers[7].l_d", "1")])
            .unwrap_err()
            .to_string();
        assert!(
            m.starts_with("followers: has 2 entries (indices 0 to 1), no [7]"),
            "{m}"
        );
        let m = load("paper-triangle", &[("dt.x", "1")])
            .unwrap_err()
            .to_string();
        assert!(m.starts_with("dt: is a float, not a table"), "{m}");
    }
}
