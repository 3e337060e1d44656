use agents::link::{LinkModel, Loss};
use agents::schedule::{AgentEvent, Change};

use crate::scenario::test_util::*;
use crate::scenario::{Overrides, load_str};

/// A leader and two followers, 10 s of dt = 0.01 s, with `events` appended.
fn with_events(events: &str) -> String {
    format!(
        "duration = 10\ndt = 0.01\n{}",
        two_followers("", "", events)
    )
}

fn cli(text: &str, events: &[&str]) -> Result<crate::scenario::Loaded, String> {
    let ov = Overrides {
        events: events.iter().map(|s| (*s).to_owned()).collect(),
        ..Overrides::default()
    };
    load_str(LABEL, text, &ov).map_err(|e| e.to_string())
}

#[test]
fn events_compile_into_each_robots_schedule_at_whole_steps() {
    let text = with_events(
        "[[events]]\nt = 2\nlink = 1\noutage = true\n\
         [[events]]\nt = \"2.5s\"\nlink = 1\noutage = false\n\
         [[events]]\nt = \"30 steps\"\nlink = 2\nlatency = \"40ms\"\nloss = { kind = \"bernoulli\", p = 0.5 }\n\
         [[events]]\nt = \"5004ms\"\nrobot = 2\nl_d = 20\n",
    );
    let spec = load(&text).unwrap().spec;
    let out = |step, on| AgentEvent {
        step,
        change: Change::Outage(on),
    };
    assert_eq!(spec.agents[1].events, vec![out(200, true), out(250, false)]);
    let link = LinkModel {
        delay: 4,
        loss: Loss::Bernoulli { p: 0.5 },
        max_delay: 4,
        ..LinkModel::default()
    };
    assert_eq!(
        spec.agents[2].events,
        vec![
            AgentEvent {
                step: 30,
                change: Change::Link(link)
            },
            AgentEvent {
                step: 500,
                change: Change::Slot {
                    l_d: 20.0,
                    phi_d: 2.0
                }
            },
        ]
    );
    assert!(spec.agents[0].events.is_empty());
    let steps: Vec<_> = spec.events.iter().map(|e| (e.step, e.robot)).collect();
    assert_eq!(steps, [(30, 2), (200, 1), (250, 1), (500, 2)]);
    assert_eq!(spec.events[1].what, "link=1 outage=true");
    assert_eq!(spec.events[3].what, "robot=2 l_d=20.0");
    assert_eq!(spec.events[3].t, 5.0);
    for a in &spec.agents {
        agents::Agent::new(a).unwrap();
    }
}

#[test]
fn the_resolved_file_holds_the_events_in_steps_and_loads_back_bit_for_bit() {
    let text = with_events(
        "[[events]]\nt = \"1.234s\"\nlink = 2\njitter = { kind = \"normal\", std = \"10ms\" }\n\
         [[events]]\nt = \"1.234s\"\nlink = 2\nstale = \"predict\"\n\
         [[events]]\nt = 3\nrobot = 1\nphi_d = \"pi/3\"\n",
    );
    let ov = Overrides {
        events: vec!["t=4s link=1 outage=true latency=20ms".into()],
        ..Overrides::default()
    };
    let loaded = load_str(LABEL, &text, &ov).unwrap();
    let toml = &loaded.resolved_toml;
    assert!(
        toml.contains("[[events]]\nt = \"123 steps\"\nlink = 2\n"),
        "{toml}"
    );
    assert!(toml.contains("t = \"400 steps\"\nlink = 1\n"), "{toml}");
    // The two events of step 123 on link 2 are one in the resolved file.
    assert_eq!(toml.matches("[[events]]").count(), 3, "{toml}");
    let back = load(toml).unwrap_or_else(|e| panic!("{e}\n{toml}"));
    assert_same_bits(&loaded.spec, &back.spec);
    assert_eq!(back.resolved_toml, *toml);
    assert_eq!(loaded.spec.events.len(), 3);
}

#[test]
fn a_bad_event_is_refused_at_its_field() {
    let ev = |body: &str| with_events(&format!("[[events]]\n{body}\n"));
    assert_error(
        &ev("t = 1\nlink = 7\noutage = true"),
        16,
        "events[0].link",
        "robot 7 does not exist; the robots are 0 ..= 2",
    );
    assert_error(
        &ev("t = 1\nlink = 0\noutage = true"),
        16,
        "events[0].link",
        "robot 0 is the leader",
    );
    assert_error(
        &ev("t = 10\nlink = 1\noutage = true"),
        15,
        "events[0].t",
        "must be within the run, 0 <= t < 10 s",
    );
    assert_error(
        &ev("t = -1\nlink = 1\noutage = true"),
        15,
        "events[0].t",
        "must be within the run",
    );
    assert_error(
        &ev("t = \"2\"\nlink = 1\noutage = true"),
        15,
        "events[0].t",
        "needs a unit",
    );
    assert_error(
        &ev("t = 1\nrobot = 1\noutage = true"),
        17,
        "events[0].outage",
        "is a link field",
    );
    assert_error(
        &ev("t = 1\nlink = 1\nl_d = 5"),
        17,
        "events[0].l_d",
        "is a slot field",
    );
    assert_error(
        &ev("t = 1\nrobot = 1\nl_d = -5"),
        17,
        "events[0].l_d",
        "must be positive",
    );
    assert_error(&ev("link = 1\noutage = true"), 14, "events[0].t", "missing");
    assert_error(
        &ev("t = 1\noutage = true"),
        14,
        "events[0]",
        "names no target",
    );
    assert_error(&ev("t = 1\nlink = 1"), 14, "events[0]", "sets nothing");
    assert_error(
        &ev("t = 1\nlink = 1\nlatency = -3"),
        17,
        "events[0].latency",
        "zero or positive",
    );
    // The same thing twice at one step (1 s and 1.004 s round to step 100).
    let twice =
        ev("t = 1\nlink = 2\noutage = true\n[[events]]\nt = 1.004\nlink = 2\noutage = false");
    assert_error(
        &twice,
        21,
        "events[1].outage",
        "is set twice at step 100: events[0] sets it",
    );
    // Two different things at one step are fine.
    load(&ev(
        "t = 1\nlink = 2\noutage = true\n[[events]]\nt = 1\nlink = 2\nstale = \"predict\"",
    ))
    .unwrap();
}

#[test]
fn a_bad_command_line_event_names_the_option_and_the_argument() {
    let text = with_events("[[events]]\nt = 1\nlink = 2\noutage = true\n");
    let e = cli(&text, &["t=1s link=9 outage=true"]).unwrap_err();
    assert_eq!(
        e,
        "command line: --event: \"t=1s link=9 outage=true\": link: robot 9 does not exist; \
         the robots are 0 ..= 2"
    );
    let e = cli(&text, &["t=1s link=2 outage=false"]).unwrap_err();
    assert!(e.starts_with("command line: --event: \"t=1s link=2 outage=false\": outage: is set twice at step 100: events[0]"), "{e}");
    let e = cli(&text, &["t=1s link=2 speed=3"]).unwrap_err();
    assert!(
        e.starts_with("command line: --event: \"t=1s link=2 speed=3\": ") && e.contains("speed"),
        "{e}"
    );
    let e = cli(&text, &["t=1s link=2 outage"]).unwrap_err();
    assert!(e.contains("`outage` is not `key=value`"), "{e}");
    let ok = cli(
        &text,
        &["t=2s link=1 loss={ kind = \"bernoulli\", p = 0.25 }"],
    )
    .unwrap();
    assert_eq!(
        ok.spec.agents[1].events[0].change,
        Change::Link(LinkModel {
            loss: Loss::Bernoulli { p: 0.25 },
            ..LinkModel::default()
        })
    );
}
