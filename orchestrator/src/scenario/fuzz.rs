//! A fuzz target for the scenario parser that runs with the unit tests: proptest mutates the
//! shipped scenarios (flipped bytes, deleted, duplicated and swapped lines, numbers replaced by
//! extremes, NaN, huge, negative values and strings, inserted keys, truncation) and loads them.
//!
//! Every mutant must load or fail with a [`ScenarioError`], never panic; a failure must point
//! into the file as `file:line:col: ` with line and column from 1, except the two kinds that
//! have no place by their nature: [`ScenarioError::Missing`] (something the file does not say)
//! and [`ScenarioError::Toml`] (the parser gave no position), which still start with `file: `.
//! A mutant that loads must give a resolved TOML that loads back to the same [`RunSpec`], and
//! agents that can be built.
//!
//! `FORMATION_FUZZ_CASES` sets the number of mutants (default 20,000, 10-20 s in release on
//! 2 cores) and `FORMATION_FUZZ_SEED` their seed (fixed by default, so every run of the suite
//! gives the same verdict; `random` explores); a failure prints the shrunk mutations.

use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, RngSeed};

use super::builtin::BUILTIN;
use super::errors::Cx;
use super::{Overrides, ScenarioError, load_str};

/// Values put in place of a number: extremes, non-finite, negative, out-of-type, expressions
/// that overflow, durations far beyond any run.
const VALUES: &[&str] = &[
    "0",
    "-0",
    "-1",
    "1e308",
    "-1e308",
    "1e-320",
    "1e999",
    "nan",
    "inf",
    "-inf",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "0.5",
    "\"x\"",
    "\"\"",
    "\"1/0\"",
    "\"sqrt(-1)\"",
    "\"1e300*1e300\"",
    "\"((((((((1))))))))\"",
    "\"1e6 s\"",
    "\"1e300 steps\"",
    "\"-5ms\"",
    "[]",
    "[1, 2, 3, 4]",
    "{}",
    "true",
    "1979-05-27",
];

/// Lines put anywhere: keys that exist in some table, with values far out of range.
const LINES: &[&str] = &[
    "duration = 1e300",
    "dt = 1e-300",
    "dt = 1e300",
    "seed = -1",
    "name = \"..\"",
    "level = \"quantum\"",
    "[network]",
    "latency = \"1e9 s\"",
    "jitter = { kind = \"pareto\", scale = 1e300, shape = 1e-300 }",
    "loss = { kind = \"gilbert-elliott\", p_gb = 2 }",
    "[formation]",
    "followers = 9999",
    "[[followers]]",
    "parent = 1",
    "parent = 99999999999",
    "[leader]",
    "path = { kind = \"polyline\", points = [] }",
    "pose = [nan, 0, 0]",
    "[saturation]",
    "v_max = -1",
    "[",
    "]]",
    "=",
    "\"",
    "x.y.z = 1",
];

/// One change to a scenario's text.
#[derive(Debug, Clone)]
enum Mutation {
    /// Flip bit `bit` of the byte at `at` (modulo the length): may make the text not UTF-8.
    FlipBit { at: usize, bit: u8 },
    /// Delete line `at` (modulo the number of lines).
    DeleteLine { at: usize },
    /// Write line `at` twice.
    DuplicateLine { at: usize },
    /// Swap lines `a` and `b`.
    SwapLines { a: usize, b: usize },
    /// Replace the `which`-th number of the text by `VALUES[value]`.
    Number { which: usize, value: usize },
    /// Insert `LINES[line]` before line `at`.
    InsertLine { at: usize, line: usize },
    /// Keep only the first `keep` bytes (modulo the length).
    Truncate { keep: usize },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        1 => (any::<usize>(), 0u8..8).prop_map(|(at, bit)| Mutation::FlipBit { at, bit }),
        1 => any::<usize>().prop_map(|at| Mutation::DeleteLine { at }),
        1 => any::<usize>().prop_map(|at| Mutation::DuplicateLine { at }),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines { a, b }),
        3 => (any::<usize>(), 0..VALUES.len())
            .prop_map(|(which, value)| Mutation::Number { which, value }),
        2 => (any::<usize>(), 0..LINES.len()).prop_map(|(at, line)| Mutation::InsertLine { at, line }),
        1 => any::<usize>().prop_map(|keep| Mutation::Truncate { keep }),
    ]
}

/// Byte ranges of the numbers of `text`: a digit not preceded by a letter, a digit, `_` or `.`,
/// with the digits, dots, exponents and signs that follow it.
fn numbers(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        let starts = text[i].is_ascii_digit()
            && (i == 0 || !(text[i - 1].is_ascii_alphanumeric() || b"_.".contains(&text[i - 1])));
        if starts {
            let s = i;
            while i < text.len()
                && (text[i].is_ascii_digit()
                    || b".eE_".contains(&text[i])
                    || (b"+-".contains(&text[i]) && b"eE".contains(&text[i - 1])))
            {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

fn apply(text: &mut Vec<u8>, m: &Mutation) {
    let lines =
        |t: &[u8]| -> Vec<Vec<u8>> { t.split(|b| *b == b'\n').map(<[u8]>::to_vec).collect() };
    match *m {
        Mutation::FlipBit { at, bit } if !text.is_empty() => {
            let n = text.len();
            text[at % n] ^= 1 << bit;
        }
        Mutation::Truncate { keep } if !text.is_empty() => {
            let n = text.len();
            text.truncate(keep % n);
        }
        Mutation::FlipBit { .. } | Mutation::Truncate { .. } => {}
        Mutation::DeleteLine { at } => {
            let mut l = lines(text);
            let n = l.len();
            l.remove(at % n);
            *text = l.join(&b'\n');
        }
        Mutation::DuplicateLine { at } => {
            let mut l = lines(text);
            let i = at % l.len();
            l.insert(i, l[i].clone());
            *text = l.join(&b'\n');
        }
        Mutation::SwapLines { a, b } => {
            let mut l = lines(text);
            let n = l.len();
            l.swap(a % n, b % n);
            *text = l.join(&b'\n');
        }
        Mutation::InsertLine { at, line } => {
            let mut l = lines(text);
            let i = at % (l.len() + 1);
            l.insert(i, LINES[line].as_bytes().to_vec());
            *text = l.join(&b'\n');
        }
        Mutation::Number { which, value } => {
            let nums = numbers(text);
            if !nums.is_empty() {
                let (s, e) = nums[which % nums.len()];
                text.splice(s..e, VALUES[value].bytes());
            }
        }
    }
}

/// Loads `bytes` as [`super::load_file`] does a file: UTF-8 first, then the scenario.
fn load_bytes(label: &str, bytes: &[u8]) -> Result<super::Loaded, ScenarioError> {
    let text = std::str::from_utf8(bytes).map_err(|e| Cx::not_utf8(label, bytes, &e))?;
    load_str(label, text, &Overrides::default())
}

/// True when `msg` starts with `label:LINE:COL: `, both from 1.
fn located(label: &str, msg: &str) -> bool {
    let Some(rest) = msg.strip_prefix(label).and_then(|r| r.strip_prefix(':')) else {
        return false;
    };
    let mut parts = rest.splitn(3, ':');
    let num = |p: Option<&str>| {
        p.and_then(|s| s.parse::<usize>().ok())
            .is_some_and(|n| n >= 1)
    };
    num(parts.next()) && num(parts.next()) && parts.next().is_some_and(|r| r.starts_with(' '))
}

fn cases() -> u32 {
    std::env::var("FORMATION_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_000)
}

/// The mutants' seed: `FORMATION_FUZZ_SEED` (a number, or `random` to explore), default fixed so
/// that the test suite gives the same verdict on every run.
fn seed() -> RngSeed {
    match std::env::var("FORMATION_FUZZ_SEED").as_deref() {
        Ok("random") => RngSeed::Random,
        Ok(s) => RngSeed::Fixed(s.parse().expect("FORMATION_FUZZ_SEED is a u64 or `random`")),
        Err(_) => RngSeed::Fixed(0x5eed_f0a1),
    }
}

proptest! {
    #![proptest_config(Config {
        cases: cases(),
        rng_seed: seed(),
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..Config::default()
    })]

    #[test]
    fn a_mutated_shipped_scenario_loads_or_fails_with_a_located_error(
        which in 0..BUILTIN.len(),
        mutations in proptest::collection::vec(mutation(), 1..5),
    ) {
        let (name, _, text) = BUILTIN[which];
        let label = format!("scenarios/{name}.toml");
        let mut bytes = text.as_bytes().to_vec();
        for m in &mutations {
            apply(&mut bytes, m);
        }
        match load_bytes(&label, &bytes) {
            Ok(loaded) => {
                let again = load_str("resolved.toml", &loaded.resolved_toml, &Overrides::default());
                let again = again.map_err(|e| TestCaseError::fail(format!(
                    "the resolved TOML does not load back: {e}\n{}", loaded.resolved_toml
                )))?;
                prop_assert_eq!(&again.spec, &loaded.spec);
                for a in &loaded.spec.agents {
                    // Rings of very long runs are sized, not allocated, here.
                    if agents::link::LinkReceiver::buffer_bytes(&a.link) < 1 << 26 {
                        prop_assert!(agents::Agent::new(a).is_ok(), "robot {}", a.robot);
                    }
                }
            }
            Err(e) => {
                let msg = e.to_string();
                let ok = match e {
                    ScenarioError::Missing { .. } | ScenarioError::Toml { .. } => {
                        msg.starts_with(&format!("{label}: "))
                    }
                    ScenarioError::Syntax { .. }
                    | ScenarioError::NotUtf8 { .. }
                    | ScenarioError::Invalid { .. } => located(&label, &msg),
                    ScenarioError::Io { .. }
                    | ScenarioError::NotFound { .. }
                    | ScenarioError::Override { .. } => false,
                };
                prop_assert!(ok, "{:?} is not located in {}", msg, label);
            }
        }
    }
}

#[test]
fn the_mutations_do_what_they_say() {
    let mut t = b"a = 1\nb = 2.5e-3\nc = \"x1\"".to_vec();
    assert_eq!(numbers(&t), vec![(4, 5), (10, 16)]);
    apply(&mut t, &Mutation::Number { which: 1, value: 7 });
    assert_eq!(t, b"a = 1\nb = nan\nc = \"x1\"");
    apply(&mut t, &Mutation::DuplicateLine { at: 0 });
    apply(&mut t, &Mutation::DeleteLine { at: 3 });
    assert_eq!(t, b"a = 1\na = 1\nb = nan");
    apply(&mut t, &Mutation::SwapLines { a: 0, b: 2 });
    apply(&mut t, &Mutation::Truncate { keep: 7 });
    assert_eq!(t, b"b = nan");
    assert!(located("f.toml", "f.toml:3:14: x: y"));
    assert!(!located("f.toml", "f.toml: x: y"));
    assert!(!located("f.toml", "f.toml:0:1: x"));
}

/// What the fuzz target found, one regression test each.
mod found {
    use super::super::test_util::{assert_error, builtin_text};

    #[test]
    fn an_estimate_factor_that_overflows_the_mass_is_refused_at_the_factor() {
        let text = builtin_text("paper-line").replace(
            "estimate_factors = [1.5, 0.5]",
            "estimate_factors = [1e308, 0.5]",
        );
        let line = 1 + text[..text.find("[1e308").unwrap()].matches('\n').count();
        assert_error(
            &text,
            line,
            "leader.mass",
            "gives an initial estimate of inf",
        );
    }

    #[test]
    fn a_jitter_of_more_steps_than_a_float_holds_is_refused() {
        let text = builtin_text("triangle-lossy");
        let at = text.find("std = ").expect("a normal jitter");
        let end = at + text[at..].find(['}', ',']).unwrap();
        let text = format!("{}std = 1e308 {}", &text[..at], &text[end..]);
        let line = 1 + text[..at].matches('\n').count();
        assert_error(
            &text,
            line,
            "network.jitter.std",
            "must be a finite number of steps",
        );
    }

    #[test]
    fn a_run_of_more_than_2_pow_53_steps_is_refused_at_its_duration() {
        let text = builtin_text("paper-line").replace("duration = 100", "duration = 1e300");
        let line = 1 + text[..text.find("duration = 1e300").unwrap()]
            .matches('\n')
            .count();
        assert_error(
            &text,
            line,
            "duration",
            "must be at most 9007199254740992 steps",
        );
    }
}
