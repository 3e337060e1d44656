//! The reference against the validation: every rule a row states is enforced, every default it
//! states is the one the resolved scenario holds, and every field the resolved scenario holds has
//! a row.

use super::{Allowed, FIELDS, Field};
use crate::scenario::errors::Rule;
use crate::scenario::{Overrides, load_str};

/// Valid values of the fields a table (or a kind of it) cannot do without.
fn required(table: &str, kind: &str) -> &'static [(&'static str, &'static str)] {
    match (table, kind) {
        ("followers" | "followers.link", _) => &[("parent", "0"), ("l_d", "100"), ("phi_d", "1")],
        ("formation", _) => &[
            ("kind", "\"tree\""),
            ("followers", "2"),
            ("l_d", "100"),
            ("phi_d", "1"),
        ],
        (_, "circle") => &[("w", "0.1")],
        (_, "figure-eight") => &[("a", "100"), ("period", "60")],
        (_, "polyline") => &[("points", "[[0, 0], [100, 0]]")],
        (_, "uniform") => &[("max", "5")],
        (_, "normal") => &[("std", "5")],
        (_, "pareto") => &[("scale", "2")],
        (_, "bernoulli") => &[("p", "0.1")],
        (_, "gilbert-elliott") => &[("p_gb", "0.1"), ("p_bg", "0.3")],
        _ => &[],
    }
}

/// A scenario that sets `fd` to `value` (TOML) and everything it needs to validly.
fn scenario_with(fd: &Field, value: &str) -> String {
    let kind = fd.kinds.split(", ").next().unwrap_or("");
    let mut lines = Vec::new();
    let set = |lines: &mut Vec<String>, table: &str| {
        let own = fd.table == table;
        if own && !kind.is_empty() {
            lines.push(format!("kind = \"{kind}\""));
        }
        for (k, v) in required(table, if own { kind } else { "" }) {
            let given = own && (*k == fd.name || (*k == "kind" && !kind.is_empty()));
            if !given {
                lines.push(format!("{k} = {v}"));
            }
        }
        if own {
            lines.push(format!("{} = {value}", fd.name));
        }
    };
    match fd.table {
        "" => {
            if fd.name != "followers" {
                lines.push("followers = []".into());
            }
            set(&mut lines, "");
        }
        "followers" => {
            lines.push("[[followers]]".into());
            set(&mut lines, "followers");
        }
        "formation" => {
            lines.push("[formation]".into());
            set(&mut lines, "formation");
        }
        t => {
            lines.push("followers = []".into());
            lines.push(format!("[{t}]"));
            set(&mut lines, t);
        }
    }
    lines.join("\n") + "\n"
}

/// A value each rule refuses.
fn bad(rule: Rule) -> &'static str {
    match rule {
        Rule::Positive => "0",
        Rule::NonNegative => "-1",
        Rule::Probability => "1.5",
    }
}

/// The path an error names for `fd`.
fn error_path(fd: &Field) -> String {
    match fd.table {
        "" => fd.name.to_owned(),
        "followers" => format!("followers[0].{}", fd.name),
        t => format!("{t}.{}", fd.name),
    }
}

#[test]
fn every_rule_a_row_states_is_the_one_validation_enforces() {
    let mut checked = 0;
    for fd in FIELDS {
        let Allowed::Num(rule, _) = fd.allowed else {
            continue;
        };
        let text = scenario_with(fd, bad(rule));
        let e = load_str("t.toml", &text, &Overrides::default())
            .err()
            .unwrap_or_else(|| panic!("{}: accepted {}\n{text}", error_path(fd), bad(rule)));
        let want = format!("{}: {}", error_path(fd), rule.check(f64::NAN).unwrap_err());
        let want = want.trim_end_matches(", got NaN");
        assert!(e.to_string().contains(want), "want {want:?} in {e}\n{text}");
        checked += 1;
    }
    assert!(checked > 60, "{checked}");
}

/// The value at a dotted path of the resolved scenario; `followers` is the first follower.
fn lookup<'a>(v: &'a toml::Value, table: &str, name: &str) -> Option<&'a toml::Value> {
    let mut at = v;
    let path = match table {
        "network" | "network.jitter" | "network.loss" => {
            format!("followers.{}", table.replace("network", "link"))
        }
        t => t.to_owned(),
    };
    for key in path.split('.').filter(|k| !k.is_empty()) {
        at = at.get(key)?;
        if let Some(first) = at.as_array().and_then(|a| a.first()) {
            at = first;
        }
    }
    at.get(name)
}

#[test]
fn every_default_a_row_states_is_the_one_the_resolved_scenario_holds() {
    let mut checked = 0;
    for fd in FIELDS {
        let Ok(want) = toml::from_str::<toml::Value>(&format!("x = {}", fd.default)) else {
            continue; // said in words
        };
        let want = &want["x"];
        // The scenario gives the tagged table its kind and the required fields only.
        let text = scenario_with(
            &Field {
                name: "__unused",
                ..*fd
            },
            "0",
        )
        .replace("__unused = 0\n", "");
        let text = if fd.table.starts_with("network") || fd.table == "followers" {
            text.replace("followers = []\n", "")
                + "[[followers]]\nparent = 0\nl_d = 100\nphi_d = 1\n"
        } else {
            text
        };
        let loaded = load_str("t.toml", &text, &Overrides::default())
            .unwrap_or_else(|e| panic!("{e}\n{text}"));
        let resolved: toml::Value = toml::from_str(&loaded.resolved_toml).unwrap();
        let Some(got) = lookup(&resolved, fd.table, fd.name) else {
            continue; // not written out (a link duration in steps, a bound that is none)
        };
        // A link's durations are written in steps (of the default dt, 0.5 ms), the page's in ms.
        let steps = |g: &toml::Value| {
            g.as_str()
                .and_then(|s| s.strip_suffix(" steps"))
                .and_then(|s| s.parse::<f64>().ok())
                .map(|k| k * 0.5)
        };
        let number = |g: &toml::Value| g.as_float().or(g.as_integer().map(|i| i as f64));
        let same = match number(want) {
            Some(w) => number(got).or_else(|| steps(got)) == Some(w),
            None => got == want,
        };
        assert!(
            same,
            "{}.{}: the page says {want}, the resolved scenario holds {got}",
            fd.table, fd.name
        );
        checked += 1;
    }
    assert!(checked > 50, "{checked}");
}

/// Every `(table, key)` of the leaves of `v`, arrays of tables read as their table.
fn leaves(v: &toml::Value, table: &str, out: &mut Vec<(String, String)>) {
    let Some(t) = v.as_table() else { return };
    for (k, v) in t {
        let sub = if table.is_empty() {
            k.clone()
        } else {
            format!("{table}.{k}")
        };
        match v {
            toml::Value::Table(_) => leaves(v, &sub, out),
            toml::Value::Array(a) if a.first().is_some_and(toml::Value::is_table) => {
                for item in a {
                    leaves(item, &sub, out);
                }
            }
            _ => out.push((table.replace("followers.link", "network"), k.clone())),
        }
    }
}

#[test]
fn every_field_the_resolved_scenario_holds_has_a_row() {
    let paths = [
        "{ kind = \"circle\", w = 0.1 }",
        "{ kind = \"figure-eight\", a = 100, period = 60 }",
        "{ kind = \"polyline\", points = [[0, 0], [100, 0]], corner_radius = 5 }",
    ];
    for path in paths {
        let text = format!(
            "description = \"d\"\n[leader]\npath = {path}\n[[followers]]\nparent = 0\nl_d = 100\n\
             phi_d = 1\n[followers.link]\njitter = {{ kind = \"pareto\", scale = 2 }}\n\
             loss = {{ kind = \"gilbert-elliott\", p_gb = 0.1, p_bg = 0.3 }}\n\
             [saturation]\nv_max = 30\nw_max = 1\n"
        );
        let loaded = load_str("t.toml", &text, &Overrides::default()).unwrap();
        let resolved: toml::Value = toml::from_str(&loaded.resolved_toml).unwrap();
        let mut found = Vec::new();
        leaves(&resolved, "", &mut found);
        for (table, name) in found {
            assert!(
                FIELDS.iter().any(|f| f.table == table && f.name == name),
                "the resolved scenario holds `{table}.{name}`, which docs/scenario.md does not \
                 list: add a row to orchestrator/src/scenario/reference.rs, then run \
                 `cargo run -- __gen-docs docs`"
            );
        }
    }
}

#[test]
fn every_event_field_the_page_lists_is_one_the_parser_takes_and_no_other() {
    use super::EVENT_FIELDS;
    let two = "duration = 10\ndt = 0.01\n[leader]\n[[followers]]\nparent = 0\nl_d = 10\n\
               phi_d = 1\n[[followers]]\nparent = 1\nl_d = 10\nphi_d = 1\n[[events]]\nt = 1\n";
    for (name, ..) in EVENT_FIELDS.iter().filter(|f| f.0 != "t") {
        let text = format!("{two}{name} = 1\n");
        let e = load_str("t.toml", &text, &Overrides::default()).err();
        let e = e.map(|e| e.to_string()).unwrap_or_default();
        assert!(!e.contains("unknown field"), "{name}: {e}");
    }
    let e = load_str(
        "t.toml",
        &format!("{two}speed = 1\n"),
        &Overrides::default(),
    )
    .err()
    .unwrap()
    .to_string();
    // serde names every field it takes: each is on the page.
    let taken = e
        .split("expected one of")
        .nth(1)
        .expect("serde lists the fields");
    for word in taken.split(',') {
        let field = word.trim().trim_matches('`');
        assert!(
            EVENT_FIELDS.iter().any(|f| f.0 == field),
            "events take `{field}`, which docs/scenario.md does not list: {e}"
        );
    }
}
