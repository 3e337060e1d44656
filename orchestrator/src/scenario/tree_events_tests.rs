//! Tests of the events that change the tree: re-parenting (`robot = R, parent = P`) and
//! failures (`fail = R`, `orphans`), compiled and refused.

use agents::schedule::{AgentEvent, Change};

use super::test_util::*;

/// A chain 0 <- 1 <- 2 <- 3, 10 s of dt = 0.01 s, with `events` appended (line 17 is the
/// first line after `[[events]]`).
fn chain(events: &str) -> String {
    format!(
        "duration = 10\ndt = 0.01\n[leader]\n\
         [[followers]]\nparent = 0\nl_d = 10\nphi_d = 3\n\
         [[followers]]\nparent = 1\nl_d = 10\nphi_d = 3\n\
         [[followers]]\nparent = 2\nl_d = 10\nphi_d = 3\n[[events]]\n{events}\n"
    )
}

fn at(step: u64, change: Change) -> AgentEvent {
    AgentEvent { step, change }
}

#[test]
fn a_failure_stops_the_robot_and_hands_its_followers_to_its_parent() {
    let spec = load(&chain("t = 2\nfail = 2")).unwrap().spec;
    assert_eq!(spec.agents[2].events, [at(200, Change::Fail)]);
    let orphan = Change::Parent {
        parent: 1,
        slot: None,
    };
    assert_eq!(spec.agents[3].events, [at(200, orphan)]);
    assert_eq!(spec.events[0].what, "fail=2 orphans=\"grandparent\"");
    let stay = load(&chain("t = 2\nfail = 2\norphans = \"stay\""))
        .unwrap()
        .spec;
    assert!(stay.agents[3].events.is_empty());
}

#[test]
fn a_new_parent_takes_its_slot_as_given_or_where_the_robot_is() {
    let spec = load(&chain(
        "t = 1\nrobot = 3\nparent = 1\n[[events]]\nt = 2\nrobot = 2\nparent = 0\nl_d = 20\nphi_d = 2",
    ))
    .unwrap()
    .spec;
    let taken = Change::Parent {
        parent: 1,
        slot: None,
    };
    assert_eq!(spec.agents[3].events, [at(100, taken)]);
    let given = Change::Parent {
        parent: 0,
        slot: Some((20.0, 2.0)),
    };
    assert_eq!(spec.agents[2].events, [at(200, given)]);
    assert_eq!(spec.events[0].what, "robot=3 parent=1");
}

#[test]
fn the_resolved_file_keeps_failures_and_new_parents_and_loads_back_bit_for_bit() {
    let loaded = load(&chain(
        "t = 1\nrobot = 3\nparent = 1\n[[events]]\nt = 3\nfail = 1\norphans = \"grandparent\"",
    ))
    .unwrap();
    let toml = &loaded.resolved_toml;
    assert!(
        toml.contains("fail = 1\norphans = \"grandparent\""),
        "{toml}"
    );
    let back = load(toml).unwrap_or_else(|e| panic!("{e}\n{toml}"));
    assert_same_bits(&loaded.spec, &back.spec);
}

#[test]
fn events_that_break_the_tree_are_refused_at_their_field() {
    assert_error(&chain("t = 1\nfail = 0"), 18, "events[0].fail", "leader");
    assert_error(
        &chain("t = 1\nfail = 9"),
        18,
        "events[0].fail",
        "does not exist",
    );
    assert_error(
        &chain("t = 1\nrobot = 1\nparent = 3"),
        16,
        "events[0].parent",
        "would make a cycle",
    );
    assert_error(
        &chain("t = 1\nrobot = 2\nparent = 2"),
        16,
        "events[0].parent",
        "cannot follow itself",
    );
    assert_error(
        &chain("t = 1\nrobot = 3\nparent = 1\nl_d = 5"),
        19,
        "events[0].parent",
        "give both l_d and phi_d",
    );
    assert_error(
        &chain("t = 1\nfail = 2\norphans = \"adopt\""),
        19,
        "events[0].orphans",
        "allowed: \"grandparent\"",
    );
    assert_error(
        &chain("t = 1\nfail = 2\nl_d = 4"),
        19,
        "events[0].l_d",
        "is a slot field",
    );
    assert_error(
        &chain("t = 1\nlink = 2\norphans = \"stay\""),
        19,
        "events[0].orphans",
        "is a failure's field",
    );
    assert_error(
        &chain("t = 1\nlink = 2\nfail = 2"),
        19,
        "events[0].fail",
        "one target",
    );
}

#[test]
fn nothing_may_name_a_robot_after_it_failed_or_follow_it() {
    let after = "t = 1\nfail = 2\n[[events]]\nt = 2\nlink = 2\noutage = true";
    assert_error(
        &chain(after),
        19,
        "events[1].link",
        "robot 2 has failed at step 100",
    );
    let twice = "t = 1\nfail = 2\n[[events]]\nt = 2\nfail = 2";
    assert_error(&chain(twice), 19, "events[1].fail", "has failed");
    let follow = "t = 1\nfail = 1\norphans = \"stay\"\n[[events]]\nt = 2\nrobot = 3\nparent = 1";
    assert_error(&chain(follow), 20, "events[1].parent", "the new parent");
    let partial = "t = 1\nrobot = 3\nparent = 1\n[[events]]\nt = 2\nrobot = 3\nl_d = 4";
    assert_error(
        &chain(partial),
        20,
        "events[1].l_d",
        "give both l_d and phi_d",
    );
}

#[test]
fn a_path_event_gives_the_leader_a_new_path_and_loads_back_bit_for_bit() {
    let loaded = load(&chain("t = 2\npath = { kind = \"circle\", w = 0.1 }")).unwrap();
    let spec = &loaded.spec;
    assert_eq!(spec.agents[0].paths.len(), 1);
    assert_eq!(spec.agents[0].paths[0].0, 200);
    assert!(spec.agents[1].paths.is_empty());
    let plan = spec.agents[0].plan().unwrap().unwrap();
    let (before, after) = (plan.at(1.0), plan.at(3.0));
    assert_eq!(before.w, 0.0);
    assert_eq!(after.w, 0.1);
    let toml = &loaded.resolved_toml;
    let back = load(toml).unwrap_or_else(|e| panic!("{e}\n{toml}"));
    assert_same_bits(spec, &back.spec);
    assert_error(
        &chain("t = 1\npath = { kind = \"line\" }\nlink = 2"),
        19,
        "events[0].link",
        "one target",
    );
    assert_error(
        &chain("t = 1\npath = { kind = \"circle\", w = 0 }"),
        18,
        "events[0].path.w",
        "non-zero",
    );
}
