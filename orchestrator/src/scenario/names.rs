//! The names that scenario files and the command line accept for each choice, one list per
//! concept: the parsers and their messages read these lists, and the tests check them against
//! the other crates' names (`FromStr` and serde).

use agents::Scheme;
use agents::link::Stale;
use ipc_types::Level;

/// `level` and `--level`: the motion model.
pub const LEVELS: &[(&str, Level)] =
    &[("kinematic", Level::Kinematic), ("dynamic", Level::Dynamic)];

/// `scheme`, `followers[k].scheme` and `--scheme`: the follower law.
pub const SCHEMES: &[(&str, Scheme)] = &[
    ("paper", Scheme::Paper),
    ("corrected", Scheme::Corrected),
    ("unified", Scheme::Unified),
];

/// `link.stale` and `--stale`: what a follower does without fresh data.
pub const STALE: &[(&str, Stale)] = &[("hold", Stale::Hold), ("predict", Stale::Predict)];

/// A jitter distribution, `link.jitter.kind` (see `agents::link::Jitter`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JitterKind {
    /// No jitter.
    None,
    /// Uniform on `[0, max]`.
    Uniform,
    /// Normal, mean 0.
    Normal,
    /// Lomax (Pareto type II).
    Pareto,
}

impl JitterKind {
    /// The fields of a `link.jitter` table of this kind, `kind` aside.
    #[must_use]
    pub fn fields(self) -> &'static [&'static str] {
        match self {
            JitterKind::None => &[],
            JitterKind::Uniform => &["max"],
            JitterKind::Normal => &["std"],
            JitterKind::Pareto => &["scale", "shape"],
        }
    }
}

/// `link.jitter.kind`; `--jitter-dist` takes each but `none`.
pub const JITTER_KINDS: &[(&str, JitterKind)] = &[
    ("none", JitterKind::None),
    ("uniform", JitterKind::Uniform),
    ("normal", JitterKind::Normal),
    ("pareto", JitterKind::Pareto),
];

/// `--jitter-dist`: every jitter kind but `none` (the first).
pub const JITTER_DISTS: &[(&str, JitterKind)] = JITTER_KINDS.split_at(1).1;

/// The value named `name` in `list`.
pub fn lookup<T: Copy>(list: &[(&str, T)], name: &str) -> Option<T> {
    list.iter().find(|(n, _)| *n == name).map(|e| e.1)
}

/// The names of `list`, comma separated, for messages: `"kinematic, dynamic"`.
#[must_use]
pub fn allowed<T>(list: &[(&str, T)]) -> String {
    list.iter().map(|e| e.0).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `value` as serde writes it in the resolved TOML.
    fn serde_name(value: impl serde::Serialize) -> String {
        #[derive(serde::Serialize)]
        struct One<T> {
            v: T,
        }
        let text = toml::to_string(&One { v: value }).unwrap();
        text.trim()
            .trim_start_matches("v = ")
            .trim_matches('"')
            .to_owned()
    }

    #[test]
    fn every_name_reads_and_writes_as_the_other_crates_spell_it() {
        for &(name, level) in LEVELS {
            assert_eq!(name.parse::<Level>(), Ok(level));
            assert_eq!(serde_name(level), name);
        }
        for &(name, scheme) in SCHEMES {
            assert_eq!(name.parse::<Scheme>(), Ok(scheme));
            assert_eq!(serde_name(scheme), name);
        }
        assert_eq!(allowed(SCHEMES), Scheme::NAMES);
        for &(name, stale) in STALE {
            assert_eq!(serde_name(stale), name);
        }
        let jitter = |kind| match kind {
            JitterKind::None => agents::link::Jitter::None,
            JitterKind::Uniform => agents::link::Jitter::Uniform { max: 1.0 },
            JitterKind::Normal => agents::link::Jitter::Normal { std: 1.0 },
            JitterKind::Pareto => agents::link::Jitter::Pareto {
                scale: 1.0,
                shape: 2.0,
            },
        };
        for &(name, kind) in JITTER_KINDS {
            let text = toml::to_string(&jitter(kind)).unwrap();
            assert!(text.contains(&format!("kind = \"{name}\"")), "{text}");
        }
        assert_eq!(JITTER_DISTS.len() + 1, JITTER_KINDS.len());
        assert!(JITTER_DISTS.iter().all(|k| k.1 != JitterKind::None));
        assert_eq!(lookup(LEVELS, "dynamic"), Some(Level::Dynamic));
        assert_eq!(lookup(LEVELS, "Dynamic"), None);
        assert_eq!(allowed(STALE), "hold, predict");
    }
}
