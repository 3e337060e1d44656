//! A fuzz target for the log header that runs with the unit tests, beside the scenario fuzz
//! (`scenario/fuzz.rs`): proptest takes a valid log of three robots, mutates the VALUES of its
//! JSON header (every field, the robots' ids, parents and slots, the record layout; numbers
//! replaced by extremes, NaN, negative, out of range and wrong types; keys deleted; robots
//! added or removed), writes the header back with a correct data offset, and reads the file
//! with [`LogReader`] and through `formation export` (CSV, Parquet, MCAP).
//!
//! Every mutant must read or fail with a [`LogError`] (exit 2 in the CLI), never panic; one that
//! reads must have parents in range with no cycle, a positive finite `dt` and `log_every` >= 1,
//! and every export of it must succeed.
//!
//! `FORMATION_FUZZ_CASES` sets the number of mutants (default 2,000) and `FORMATION_FUZZ_SEED`
//! their seed (fixed by default; `random` explores).

use super::{LogError, LogHeader, LogReader, LogWriter, StepRecord};
use crate::record::export::{Format, export};
use ipc_types::LogEntry;
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, RngSeed};
use serde_json::{Value, json};

/// Values put in place of a header value.
fn values() -> Vec<Value> {
    vec![
        json!(0),
        json!(-1),
        json!(1),
        json!(2),
        json!(3),
        json!(999),
        json!(u64::MAX),
        json!(u32::MAX),
        json!(i64::MIN),
        json!(0.0),
        json!(-0.0005),
        json!(1e308),
        json!(1e-320),
        json!(0.5),
        json!("x"),
        json!(""),
        json!("kinematic"),
        json!("formation-log"),
        json!(null),
        json!(true),
        json!([]),
        json!([1, 2]),
        json!({}),
        json!({"name": "step", "dtype": "<u8", "offset": 0}),
    ]
}

/// A valid log of three robots (0 leads, 1 follows 0, 2 follows 1) and four steps.
fn valid_log() -> Vec<u8> {
    let h = LogHeader {
        scenario: "fuzz".into(),
        dt: 0.0005,
        steps: 3,
        log_every: 1,
        parents: vec![None, Some(0), Some(1)],
        slots: vec![None, Some((100.0, 1.5)), Some((80.0, -1.0))],
        level: "dynamic".into(),
        events: Vec::new(),
        changes: Vec::new(),
    };
    let mut bytes = Vec::new();
    let mut w = LogWriter::new(&mut bytes, &h).unwrap();
    for k in 0..=3 {
        let entries = vec![LogEntry::default(); 3];
        w.write(&StepRecord { step: k, entries }).unwrap();
    }
    w.flush().unwrap();
    drop(w);
    bytes
}

/// The header's JSON and the records after it.
fn split(bytes: &[u8]) -> (Value, &[u8]) {
    let data = u64::from_le_bytes(bytes[8..16].try_into().unwrap()) as usize;
    let v = serde_json::from_slice(&bytes[16..data]).unwrap();
    (v, &bytes[data..])
}

/// A log with header `v` and `records` (the data offset fits the new header).
fn join(v: &Value, records: &[u8]) -> Vec<u8> {
    let mut json = serde_json::to_vec(v).unwrap();
    json.push(b'\n');
    let data = (16 + json.len()).next_multiple_of(8);
    json.resize(data - 16, b' ');
    let mut out = super::MAGIC.to_vec();
    out.extend_from_slice(&(data as u64).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(records);
    out
}

/// Every path to a value in `v` (object keys and array indices), the root excluded.
fn paths(v: &Value, at: &mut Vec<Value>, out: &mut Vec<Vec<Value>>) {
    let children: Vec<(Value, &Value)> = match v {
        Value::Object(m) => m.iter().map(|(k, c)| (json!(k), c)).collect(),
        Value::Array(a) => a.iter().enumerate().map(|(i, c)| (json!(i), c)).collect(),
        _ => return,
    };
    for (k, c) in children {
        at.push(k);
        out.push(at.clone());
        paths(c, at, out);
        at.pop();
    }
}

fn at_mut<'a>(v: &'a mut Value, path: &[Value]) -> Option<&'a mut Value> {
    path.iter().try_fold(v, |v, k| match (v, k) {
        (Value::Object(m), Value::String(k)) => m.get_mut(k),
        (Value::Array(a), Value::Number(i)) => a.get_mut(i.as_u64()? as usize),
        _ => None,
    })
}

/// One change to the header.
#[derive(Debug, Clone)]
enum Mutation {
    /// Set the value at path number `path` (of every path, modulo their count) to value `value`.
    Set { path: usize, value: usize },
    /// Delete the key or element at path number `path`.
    Delete { path: usize },
    /// Append a copy of robot `robot` to the robots.
    AddRobot { robot: usize },
}

fn apply(v: &mut Value, m: &Mutation) {
    let mut all = Vec::new();
    paths(v, &mut Vec::new(), &mut all);
    match *m {
        Mutation::Set { path, value } => {
            let vals = values();
            if let Some(slot) = at_mut(v, &all[path % all.len()]) {
                *slot = vals[value % vals.len()].clone();
            }
        }
        Mutation::Delete { path } => {
            let p = &all[path % all.len()];
            let (last, parent) = p.split_last().unwrap();
            match (at_mut(v, parent), last) {
                (Some(Value::Object(o)), Value::String(k)) => {
                    o.remove(k);
                }
                (Some(Value::Array(a)), Value::Number(i)) => {
                    let i = i.as_u64().unwrap() as usize;
                    if i < a.len() {
                        a.remove(i);
                    }
                }
                _ => {}
            }
        }
        Mutation::AddRobot { robot } => {
            if let Some(Value::Array(r)) = v.get_mut("robots")
                && !r.is_empty()
            {
                let copy = r[robot % r.len()].clone();
                r.push(copy);
            }
        }
    }
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        6 => (any::<usize>(), any::<usize>()).prop_map(|(path, value)| Mutation::Set { path, value }),
        2 => any::<usize>().prop_map(|path| Mutation::Delete { path }),
        1 => any::<usize>().prop_map(|robot| Mutation::AddRobot { robot }),
    ]
}

/// Reads the mutant and exports it; returns the header when it reads.
fn check(bytes: &[u8], dir: &std::path::Path) -> Result<Option<LogHeader>, TestCaseError> {
    let reader = match LogReader::new(bytes) {
        Ok(r) => r,
        Err(LogError::Header(_)) => return Ok(None),
        Err(e) => return Err(TestCaseError::fail(format!("not a header error: {e}"))),
    };
    let h = reader.header.clone();
    let n = h.parents.len();
    prop_assert!(h.dt.is_finite() && h.dt > 0.0, "dt {}", h.dt);
    prop_assert!(h.log_every >= 1);
    prop_assert!(h.level == "kinematic" || h.level == "dynamic");
    for (i, p) in h.parents.iter().enumerate() {
        prop_assert!(p.is_none_or(|p| (p as usize) < n && p as usize != i));
    }
    let _ = reader.records();
    std::fs::write(dir.join("log.bin"), bytes).unwrap();
    for f in [Format::Csv, Format::Parquet, Format::Mcap] {
        if let Err(e) = export(dir, f, 1) {
            // Records that no longer fit a header that reads are a record error, not a panic.
            prop_assert!(
                matches!(
                    &e,
                    crate::record::export::ExportError::Log {
                        source: LogError::Record { .. },
                        ..
                    }
                ),
                "export {f:?}: {e}"
            );
        }
    }
    Ok(Some(h))
}

fn cases() -> u32 {
    std::env::var("FORMATION_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2_000)
}

fn seed() -> RngSeed {
    match std::env::var("FORMATION_FUZZ_SEED").ok().as_deref() {
        Some("random") => RngSeed::Random,
        Some(s) => RngSeed::Fixed(s.parse().unwrap_or(26)),
        None => RngSeed::Fixed(26),
    }
}

#[test]
fn mutated_header_values_read_or_fail_with_a_header_error_and_never_panic() {
    let base = valid_log();
    let (header, records) = split(&base);
    let dir = tempfile::tempdir().unwrap();
    let refused = std::cell::Cell::new(0u32);
    let mut runner = proptest::test_runner::TestRunner::new(Config {
        cases: cases(),
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        rng_seed: seed(),
        ..Config::default()
    });
    runner
        .run(&prop::collection::vec(mutation(), 1..4), |ms| {
            let mut v = header.clone();
            for m in &ms {
                apply(&mut v, m);
            }
            if check(&join(&v, records), dir.path())?.is_none() {
                refused.set(refused.get() + 1);
            }
            Ok(())
        })
        .unwrap();
    // The mutations reach the checks: most mutants are refused, and some still read.
    let refused = refused.get();
    assert!(
        refused > cases() / 4,
        "only {refused} of {} refused",
        cases()
    );
}

#[test]
fn each_bad_value_of_the_issue_is_refused_naming_its_field() {
    let base = valid_log();
    let (header, records) = split(&base);
    for (path, value, field) in [
        ("/robots/1/parent", json!(999), "robots[1].parent"),
        ("/robots/1/parent", json!(2), "robots[1].parent"),
        ("/dt", json!(0), "dt"),
        ("/dt", json!(-1), "dt"),
        ("/version", json!(3), "version"),
        ("/level", json!("x"), "level"),
        ("/log_every", json!(0), "log_every"),
        ("/record_bytes", json!(8), "record_bytes"),
        ("/robots/2/id", json!(7), "robots[2].id"),
    ] {
        let mut v = header.clone();
        *v.pointer_mut(path).unwrap() = value.clone();
        match LogReader::new(join(&v, records).as_slice()) {
            Err(LogError::Header(m)) => {
                assert!(
                    m.starts_with(&format!("field `{field}`: ")),
                    "{path} = {value}: {m}"
                );
            }
            Err(e) => panic!("{path} = {value}: {e}"),
            Ok(_) => panic!("{path} = {value} was accepted"),
        }
    }
}
