//! Helpers shared by the scenario module's tests.

use agents::link::{LinkModel, Stale};
use plant::Pose;

use super::builtin::BUILTIN;
use super::{Loaded, Overrides, ScenarioError, load_str};
use crate::spec::RunSpec;

pub(super) const LABEL: &str = "t.toml";

pub(super) fn load(text: &str) -> Result<Loaded, ScenarioError> {
    load_str(LABEL, text, &Overrides::default())
}

pub(super) fn builtin_text(name: &str) -> &'static str {
    BUILTIN.iter().find(|b| b.0 == name).expect("a builtin").2
}

/// Asserts that `text` fails at `line` naming `field` and saying `says`.
#[track_caller]
pub(super) fn assert_error(text: &str, line: usize, field: &str, says: &str) {
    let e = load(text).expect_err("the scenario is invalid").to_string();
    let at = format!("{LABEL}:{line}:");
    assert!(e.starts_with(&at), "{e:?} is not at {at:?}");
    assert!(
        e.contains(&format!(" {field}: ")),
        "{e:?} does not name {field}"
    );
    assert!(e.contains(says), "{e:?} does not say {says:?}");
}

/// Bit-for-bit equality of two specs: `Debug` prints every f64 exactly, -0.0 included.
#[track_caller]
pub(super) fn assert_same_bits(a: &RunSpec, b: &RunSpec) {
    assert_eq!(a, b);
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
}

pub(super) fn pose(x: f64, y: f64, theta: f64) -> Pose {
    Pose { x, y, theta }
}

/// A leader at the origin and two followers, then `extra` (tables such as `[network]`).
pub(super) fn two_followers(f1: &str, f2: &str, extra: &str) -> String {
    format!(
        "[leader]\n[[followers]]\nparent = 0\nl_d = 10\nphi_d = 1\n{f1}\n\
         [[followers]]\nparent = 0\nl_d = 10\nphi_d = 2\n{f2}\n{extra}"
    )
}

pub(super) fn links(spec: &RunSpec) -> Vec<(LinkModel, Stale)> {
    spec.agents.iter().map(|a| (a.link, a.stale)).collect()
}
