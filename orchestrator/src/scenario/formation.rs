//! The followers and their parent graph: listed one by one (`[[followers]]`) or as a regular
//! formation (`[formation]`: chain, star, tree).

use std::ops::Range;

use agents::Scheme;
use plant::Pose;
use toml::Spanned;

use super::MAX_ROBOTS;
use super::errors::{Cx, Rule, ScenarioError, join};
use super::link::LinkFields;
use super::net::Net;
use super::raw::{RawFollower, RawFormation};
use super::resolve::{
    BodyFields, Follow, Robot, RobotDefaults, measure, parse_scheme, pose_of, slot_pose,
};

/// A robot's parents form a cycle: the robots on it, starting from the smallest id, each
/// followed by its parent.
pub(super) fn find_cycle(parents: &[usize]) -> Option<Vec<usize>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Walking,
        ReachesLeader,
    }
    let mut mark = vec![Mark::New; parents.len()];
    mark[0] = Mark::ReachesLeader;
    for start in 1..parents.len() {
        let mut walk = Vec::new();
        let mut cur = start;
        while mark[cur] == Mark::New {
            mark[cur] = Mark::Walking;
            walk.push(cur);
            cur = parents[cur];
        }
        if mark[cur] == Mark::Walking {
            let at = walk
                .iter()
                .position(|&r| r == cur)
                .expect("cur is on the walk");
            let mut cycle = walk.split_off(at);
            let min = cycle
                .iter()
                .enumerate()
                .min_by_key(|(_, r)| **r)
                .map_or(0, |m| m.0);
            cycle.rotate_left(min);
            return Some(cycle);
        }
        for r in walk {
            mark[r] = Mark::ReachesLeader;
        }
    }
    None
}

/// Robot ids in an order where every parent comes before its followers (breadth first from the
/// leader). `parents` must be free of cycles.
pub(super) fn parents_first(parents: &[usize]) -> Vec<usize> {
    let mut children = vec![Vec::new(); parents.len()];
    for (id, &p) in parents.iter().enumerate().skip(1) {
        children[p].push(id);
    }
    let mut order = vec![0];
    let mut i = 0;
    while i < order.len() {
        let r = order[i];
        order.extend_from_slice(&children[r]);
        i += 1;
    }
    order
}

/// Robots 1 ..= n from `[[followers]]`, appended to `robots` (which holds the leader).
pub(super) fn listed_followers(
    cx: &Cx,
    list: &Spanned<Vec<Spanned<RawFollower>>>,
    defaults: &RobotDefaults,
    scheme: Scheme,
    scheme_override: Option<Scheme>,
    net: &Net,
    robots: &mut Vec<Robot>,
) -> Result<(), ScenarioError> {
    let list = list.get_ref();
    let n = list.len();
    if n >= MAX_ROBOTS {
        return Err(cx.at(
            list[0].span(),
            "followers",
            format!("at most {} followers, got {n}", MAX_ROBOTS - 1),
        ));
    }
    let parents = parent_graph(cx, list)?;
    let (poses, slots) = starts_and_slots(cx, list, &parents, robots[0].pose)?;

    for (k, f) in list.iter().enumerate() {
        let id = k + 1;
        let raw = f.get_ref();
        let field = follower_at(k);
        let own_scheme = raw
            .scheme
            .as_ref()
            .map(|s| parse_scheme(cx, s, &join(&field, "scheme")))
            .transpose()?;
        let own = BodyFields {
            mass: raw.mass.as_ref(),
            inertia: raw.inertia.as_ref(),
            mass_estimate: raw.mass_estimate.as_ref(),
            inertia_estimate: raw.inertia_estimate.as_ref(),
        };
        let (body, m_hat0, i_hat0) = defaults.robot(cx, id, &field, own)?;
        let own_link = raw
            .link
            .as_ref()
            .map(|l| l.resolve(cx, &join(&field, "link"), net.clock))
            .transpose()?
            .unwrap_or_default();
        let (link, stale) = net.link(cx, id, &own_link)?;
        robots.push(Robot {
            pose: poses[id].expect("every robot reaches the leader"),
            body,
            m_hat0,
            i_hat0,
            follow: Some(Follow {
                parent: parents[id],
                l_d: slots[id].0,
                phi_d: slots[id].1,
                scheme: scheme_override.or(own_scheme).unwrap_or(scheme),
                link,
                stale,
            }),
        });
    }
    Ok(())
}

/// The field path of the `k`-th (from 0) `[[followers]]` entry, robot `k + 1`.
fn follower_at(k: usize) -> String {
    format!("followers[{k}]")
}

/// The parent of every robot by id (`parents[0] = 0`, the leader): every id exists, no robot
/// follows itself and every chain of parents ends at the leader.
fn parent_graph(cx: &Cx, list: &[Spanned<RawFollower>]) -> Result<Vec<usize>, ScenarioError> {
    let mut parents = vec![0; list.len() + 1];
    for (k, f) in list.iter().enumerate() {
        parents[k + 1] = parent_of(cx, k, f, list.len())?;
    }
    if let Some(cycle) = find_cycle(&parents) {
        let first = cycle[0];
        let chain: Vec<String> = cycle
            .iter()
            .chain([&first])
            .map(ToString::to_string)
            .collect();
        let span = list[first - 1]
            .get_ref()
            .parent
            .as_ref()
            .map_or_else(|| list[first - 1].span(), Spanned::span);
        return Err(cx.at(
            span,
            join(&follower_at(first - 1), "parent"),
            format!(
                "robots {} follow each other in a cycle (each robot -> its parent); every chain of \
                 parents must end at the leader, robot 0",
                chain.join(" -> ")
            ),
        ));
    }
    Ok(parents)
}

/// The parent of the `k`-th (from 0) of `n` followers: a robot id in `0 ..= n`, not its own.
fn parent_of(
    cx: &Cx,
    k: usize,
    f: &Spanned<RawFollower>,
    n: usize,
) -> Result<usize, ScenarioError> {
    let id = k + 1;
    let field = join(&follower_at(k), "parent");
    let range = if n == 0 {
        "0".to_owned()
    } else {
        format!("0 ..= {n}")
    };
    let allowed = format!(
        "a robot id {range} (0 is the leader, k the k-th [[followers]] entry; a scenario has \
         exactly one leader, the [leader] table)"
    );
    let Some(p) = &f.get_ref().parent else {
        return Err(cx.at(
            f.span(),
            field,
            format!("missing; every follower needs a parent: {allowed}"),
        ));
    };
    match p.get_ref() {
        toml::Value::Integer(i) if *i == id as i64 => Err(cx.at(
            p.span(),
            field,
            format!("is robot {id} itself; a robot cannot follow itself"),
        )),
        toml::Value::Integer(i) => match usize::try_from(*i) {
            Ok(i) if i <= n => Ok(i),
            _ => Err(cx.at(p.span(), field, format!("must be {allowed}, got {i}"))),
        },
        toml::Value::String(s) => Err(cx.at(
            p.span(),
            field,
            format!("must be {allowed}, got {s:?}; a follower cannot be a second leader"),
        )),
        other => Err(cx.at(
            p.span(),
            field,
            format!("must be {allowed}, got a {}", other.type_str()),
        )),
    }
}

/// Every robot's start pose and slot `(l_d, phi_d)`, by id.
type Starts = (Vec<Option<Pose>>, Vec<(f64, f64)>);

/// Every robot's start pose and slot `(l_d, phi_d)` by id, every parent resolved before its
/// followers (a default pose needs the parent's). `parents` must be free of cycles.
fn starts_and_slots(
    cx: &Cx,
    list: &[Spanned<RawFollower>],
    parents: &[usize],
    leader: Pose,
) -> Result<Starts, ScenarioError> {
    let n = list.len();
    let mut poses: Vec<Option<Pose>> = vec![None; n + 1];
    poses[0] = Some(leader);
    let mut slots = vec![(0.0, 0.0); n + 1];
    for id in parents_first(parents).into_iter().skip(1) {
        let parent = poses[parents[id]].expect("parents come first");
        let field = follower_at(id - 1);
        let (pose, l_d, phi_d) = start_and_slot(cx, &list[id - 1], &field, parent)?;
        finite_start(cx, list[id - 1].span(), &field, pose, l_d)?;
        poses[id] = Some(pose);
        slots[id] = (l_d, phi_d);
    }
    Ok((poses, slots))
}

/// One follower's start pose and slot `(pose, l_d, phi_d)`: what is not given follows from the
/// rest (the slot from the poses, or the pose exactly in the slot).
fn start_and_slot(
    cx: &Cx,
    f: &Spanned<RawFollower>,
    field: &str,
    parent: Pose,
) -> Result<(Pose, f64, f64), ScenarioError> {
    let raw = f.get_ref();
    let l_d = raw
        .l_d
        .as_ref()
        .map(|v| cx.num(v, &join(field, "l_d"), Rule::Positive))
        .transpose()?;
    let phi_d = raw.phi_d.as_ref().map(|v| v.get_ref().0);
    match (raw.pose.as_ref().map(pose_of), l_d, phi_d) {
        (Some(pose), l_d, phi_d) => {
            let (l, phi) = measure(pose, parent);
            let l_d = match l_d {
                Some(l_d) => l_d,
                None if l > 0.0 => l,
                None => {
                    return Err(cx.at(
                        f.span(),
                        join(field, "l_d"),
                        "missing, and it cannot be taken from the poses: the robot starts on its \
                         parent",
                    ));
                }
            };
            Ok((pose, l_d, phi_d.unwrap_or(phi)))
        }
        (None, Some(l_d), Some(phi_d)) => Ok((slot_pose(parent, l_d, phi_d), l_d, phi_d)),
        (None, ..) => Err(cx.at(
            f.span(),
            field,
            "needs `pose`, or both `l_d` and `phi_d` (it then starts exactly in its slot)",
        )),
    }
}

/// Robots 1 ..= n from `[formation]`, appended to `robots` (which holds the leader).
pub(super) fn formation_followers(
    cx: &Cx,
    f: &Spanned<RawFormation>,
    count_override: Option<usize>,
    defaults: &RobotDefaults,
    scheme: Scheme,
    net: &Net,
    robots: &mut Vec<Robot>,
) -> Result<(), ScenarioError> {
    let span = f.span();
    let f = f.get_ref();
    let missing = |name: &str, what: &str| missing_in_formation(cx, &span, name, what);
    let (shape, branching) = formation_shape(cx, f, &span)?;
    let n = formation_size(cx, f, &span, count_override)?;
    let l_d = f
        .l_d
        .as_ref()
        .ok_or_else(|| missing("l_d", "the separation [px] of every follower"))?;
    let l_d = cx.num(l_d, "formation.l_d", Rule::Positive)?;
    let phis = f.phi_d.as_ref().ok_or_else(|| {
        missing(
            "phi_d",
            "the bearing [rad] of every follower, or a list of bearings",
        )
    })?;
    if phis.get_ref().0.is_empty() {
        return Err(cx.at(
            phis.span(),
            "formation.phi_d",
            "must hold at least one bearing, got an empty list",
        ));
    }
    let phis = &phis.get_ref().0;
    let offset = f.offset.as_ref().map_or(Pose::default(), pose_of);
    // Every follower of a formation has the [network] link.
    let (link, stale) = net.link(cx, 1, &LinkFields::default())?;

    let mut nominal = vec![robots[0].pose];
    for id in 1..=n {
        let (parent, which) = shape(id, branching);
        let phi_d = phis[which % phis.len()];
        let slot = slot_pose(nominal[parent], l_d, phi_d);
        finite_start(cx, span.clone(), "formation", slot, l_d)?;
        nominal.push(slot);
        let s = if id % 2 == 1 { 1.0 } else { -1.0 };
        let (body, m_hat0, i_hat0) = defaults.robot(cx, id, "formation", BodyFields::NONE)?;
        robots.push(Robot {
            pose: Pose {
                x: slot.x + s * offset.x,
                y: slot.y + offset.y,
                theta: slot.theta + s * offset.theta,
            },
            body,
            m_hat0,
            i_hat0,
            follow: Some(Follow {
                parent,
                l_d,
                phi_d,
                scheme,
                link,
                stale,
            }),
        });
    }
    Ok(())
}

/// A start pose or separation derived from the others (a slot far out, poses far apart) must
/// still be finite: the run, and the resolved TOML that is written for it, need real numbers.
fn finite_start(
    cx: &Cx,
    span: Range<usize>,
    field: &str,
    pose: Pose,
    l_d: f64,
) -> Result<(), ScenarioError> {
    let finite = [pose.x, pose.y, pose.theta, l_d]
        .iter()
        .all(|v| v.is_finite());
    if finite {
        return Ok(());
    }
    Err(cx.at(
        span,
        field,
        format!(
            "gives a start that is not a finite number (pose [{}, {}, {}], l_d = {l_d}): \
             choose separations and poses well inside +-1e300",
            pose.x, pose.y, pose.theta
        ),
    ))
}

/// `formation.<name>` is missing; `what` says what it needs.
fn missing_in_formation(cx: &Cx, span: &Range<usize>, name: &str, what: &str) -> ScenarioError {
    cx.at(
        span.clone(),
        join("formation", name),
        format!("missing; {what}"),
    )
}

/// Parent of robot `id` (>= 1) and the index that picks its bearing, given the branching.
type Shape = fn(usize, usize) -> (usize, usize);

/// The formation's shape (from `kind`) and its branching (`tree` only; 2 otherwise).
fn formation_shape(
    cx: &Cx,
    f: &RawFormation,
    span: &Range<usize>,
) -> Result<(Shape, usize), ScenarioError> {
    let kind = f
        .kind
        .as_ref()
        .ok_or_else(|| missing_in_formation(cx, span, "kind", "one of chain, star, tree"))?;
    let branching = match &f.branching {
        Some(b) if kind.get_ref() != "tree" => {
            return Err(cx.at(
                b.span(),
                "formation.branching",
                "only applies to kind = \"tree\"",
            ));
        }
        Some(b) => match usize::try_from(*b.get_ref()) {
            Ok(v) if v >= 1 => v,
            _ => {
                return Err(cx.at(
                    b.span(),
                    "formation.branching",
                    format!("must be an integer >= 1, got {}", b.get_ref()),
                ));
            }
        },
        None => 2,
    };
    let shape: Shape = match kind.get_ref().as_str() {
        "chain" => |id, _| (id - 1, id - 1),
        "star" => |id, _| (0, id - 1),
        "tree" => |id, b| ((id - 1) / b, (id - 1) % b),
        other => {
            return Err(cx.at(
                kind.span(),
                "formation.kind",
                format!("must be one of chain, star, tree; got {other:?}"),
            ));
        }
    };
    Ok((shape, branching))
}

/// The number of followers: `--followers`, else `formation.followers`.
fn formation_size(
    cx: &Cx,
    f: &RawFormation,
    span: &Range<usize>,
    count_override: Option<usize>,
) -> Result<usize, ScenarioError> {
    let file_count = f
        .followers
        .as_ref()
        .map(|count| match usize::try_from(*count.get_ref()) {
            Ok(c) if (1..MAX_ROBOTS).contains(&c) => Ok(c),
            _ => Err(cx.at(
                count.span(),
                "formation.followers",
                format!("must be 1 ..= {}, got {}", MAX_ROBOTS - 1, count.get_ref()),
            )),
        })
        .transpose()?;
    count_override.or(file_count).ok_or_else(|| {
        let what = format!("the number of followers, 1 ..= {}", MAX_ROBOTS - 1);
        missing_in_formation(cx, span, "followers", &what)
    })
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use approx::assert_relative_eq;

    use super::*;
    use crate::scenario::test_util::*;
    use crate::scenario::{Overrides, load_str, resolve};

    #[test]
    fn the_chain_shorthand_with_an_offset_reproduces_chain_10_to_1e_9() {
        let ov = Overrides {
            followers: Some(9),
            ..Overrides::default()
        };
        let short = resolve("chain-100", &ov).unwrap().spec;
        let long = resolve("chain-10", &Overrides::default()).unwrap().spec;
        assert_eq!(short.robots(), 10);
        assert_eq!(short.parents(), long.parents());
        assert_eq!(short.slots(), long.slots());
        for (a, b) in short.plant.initial.iter().zip(&long.plant.initial) {
            assert_relative_eq!(a.x, b.x, epsilon = 1e-9);
            assert_relative_eq!(a.y, b.y, epsilon = 1e-9);
            assert_relative_eq!(a.theta, b.theta, epsilon = 1e-9);
        }
        assert_eq!(short.agents[3].saturation, long.agents[3].saturation);
        assert_eq!(short.steps, long.steps);
    }

    #[test]
    fn the_chain_shorthand_makes_each_robot_follow_the_one_before() {
        let spec = resolve("chain-100", &Overrides::default()).unwrap().spec;
        assert_eq!(spec.robots(), 100);
        for (i, p) in spec.parents().into_iter().enumerate().skip(1) {
            assert_eq!(p, Some(i as u32 - 1));
        }
    }

    #[test]
    fn the_star_shorthand_cycles_its_bearings_and_starts_in_the_slots() {
        let text = r#"
[leader]
pose = [0, 0, 0]
[formation]
kind = "star"
followers = 3
l_d = 50
phi_d = ["pi/2", "-pi/2"]
"#;
        let spec = load(text).unwrap().spec;
        assert_eq!(spec.parents(), vec![None, Some(0), Some(0), Some(0)]);
        let phis: Vec<f64> = spec.slots().iter().skip(1).map(|s| s.unwrap().1).collect();
        assert_eq!(phis, vec![PI / 2.0, -PI / 2.0, PI / 2.0]);
        let p = spec.plant.initial[2];
        assert_relative_eq!(p.x, 0.0, epsilon = 1e-12);
        assert_relative_eq!(p.y, -50.0, epsilon = 1e-12);
    }

    #[test]
    fn a_follower_without_a_pose_starts_in_its_slot_and_one_without_a_slot_keeps_its_start() {
        let text = r#"
[leader]
pose = [400, 300, "pi/2"]

[[followers]]
parent = 2          # a parent later in the file is fine
l_d = 60
phi_d = "pi"

[[followers]]
parent = 0
pose = [300, 300, 1]
"#;
        let spec = load(text).unwrap().spec;
        let (l, phi) = spec.slots()[2].unwrap();
        assert_relative_eq!(l, 100.0, epsilon = 1e-12);
        assert_relative_eq!(phi, PI / 2.0, epsilon = 1e-12);
        // Robot 1 sits 60 px behind robot 2, which starts at (300, 300) heading 1 rad.
        let p = spec.plant.initial[1];
        assert_relative_eq!(p.x, 300.0 - 60.0 * 1f64.cos(), epsilon = 1e-9);
        assert_relative_eq!(p.y, 300.0 - 60.0 * 1f64.sin(), epsilon = 1e-9);
        assert_eq!(p.theta, 1.0);
    }

    #[test]
    fn a_parent_must_exist() {
        let text = "[leader]\n[[followers]]\nparent = 5\nl_d = 1\nphi_d = 0\n";
        assert_error(text, 3, "followers[0].parent", "must be a robot id 0 ..= 1");
        let text = "[leader]\n[[followers]]\nparent = -1\nl_d = 1\nphi_d = 0\n";
        assert_error(text, 3, "followers[0].parent", "got -1");
        let text = "[leader]\n[[followers]]\nparent = 1.0\nl_d = 1\nphi_d = 0\n";
        assert_error(text, 3, "followers[0].parent", "got a float");
        let text = "[leader]\n[[followers]]\nparent = 1\nl_d = 1\nphi_d = 0\n";
        assert_error(text, 3, "followers[0].parent", "cannot follow itself");
    }

    #[test]
    fn a_second_leader_is_rejected() {
        let text = "[leader]\n[[followers]]\nl_d = 1\nphi_d = 0\n";
        assert_error(
            text,
            2,
            "followers[0].parent",
            "missing; every follower needs a parent",
        );
        let text = "[leader]\n[[followers]]\nparent = \"none\"\nl_d = 1\nphi_d = 0\n";
        assert_error(text, 3, "followers[0].parent", "cannot be a second leader");
    }

    #[test]
    fn a_cycle_of_parents_is_detected() {
        let text = r"[leader]
[[followers]]
parent = 0
l_d = 1
phi_d = 0
[[followers]]
parent = 3
l_d = 1
phi_d = 0
[[followers]]
parent = 2
l_d = 1
phi_d = 0
";
        assert_error(
            text,
            7,
            "followers[1].parent",
            "robots 2 -> 3 -> 2 follow each other in a cycle",
        );
        assert_eq!(find_cycle(&[0, 0, 1, 2]), None);
        assert_eq!(find_cycle(&[0, 3, 1, 2]), Some(vec![1, 3, 2]));
        assert_eq!(find_cycle(&[0, 0, 3, 4, 2]), Some(vec![2, 3, 4]));
    }

    #[test]
    fn a_slot_that_overflows_is_refused_where_it_is_set() {
        let text = "[leader]\npose = [0, 0, 0]\n[formation]\nkind = \"chain\"\nfollowers = 3\n\
                    l_d = 1e308\nphi_d = 0\n";
        assert_error(text, 3, "formation", "not a finite number");
        let text = "[leader]\npose = [0, 0, 0]\n[[followers]]\nparent = 0\n\
                    pose = [-1e308, 0, 0]\n[[followers]]\nparent = 1\npose = [1e308, 0, 0]\n";
        assert_error(text, 6, "followers[1]", "not a finite number");
    }

    #[test]
    fn a_slot_needs_a_positive_separation() {
        let text = "[leader]\n[[followers]]\nparent = 0\nl_d = 0\nphi_d = 0\n";
        assert_error(
            text,
            4,
            "followers[0].l_d",
            "must be positive and finite, got 0",
        );
        let text = "[leader]\n[[followers]]\nparent = 0\n";
        assert_error(
            text,
            2,
            "followers[0]",
            "needs `pose`, or both `l_d` and `phi_d`",
        );
        let text = "[leader]\npose = [1, 1, 0]\n[[followers]]\nparent = 0\npose = [1, 1, 0]\n";
        assert_error(
            text,
            3,
            "followers[0].l_d",
            "the robot starts on its parent",
        );
        let text = "[leader]\n[formation]\nkind = \"chain\"\nfollowers = 2\nl_d = -60\nphi_d = 0\n";
        assert_error(text, 5, "formation.l_d", "must be positive");
    }

    #[test]
    fn followers_and_formation_exclude_each_other() {
        let text = "followers = []\n[formation]\nkind = \"chain\"\n";
        assert_error(text, 2, "formation", "not both");
        let e = load("[leader]\n").unwrap_err().to_string();
        assert!(
            e.starts_with("t.toml: followers: a scenario needs its followers"),
            "{e}"
        );
        let text = "[formation]\nkind = \"ring\"\n";
        assert_error(text, 2, "formation.kind", "must be one of chain, star");
        let text = "[formation]\nkind = \"chain\"\nfollowers = 3\nl_d = 3\n";
        assert_error(text, 1, "formation.phi_d", "missing");
    }

    #[test]
    fn a_tree_formation_gives_each_robot_its_breadth_first_parent() {
        let text = "[leader]\npose = [0, 0, 0]\n[formation]\nkind = \"tree\"\nbranching = 2\n\
                    followers = 6\nl_d = 50\nphi_d = [\"3*pi/4\", \"-3*pi/4\"]\n";
        let l = load_str("tree.toml", text, &Overrides::default()).unwrap();
        assert_eq!(
            l.spec.parents(),
            vec![None, Some(0), Some(0), Some(1), Some(1), Some(2), Some(2)]
        );
        let slots = l.spec.slots();
        assert_eq!(slots[3].unwrap().1, 3.0 * std::f64::consts::PI / 4.0);
        assert_eq!(slots[4].unwrap().1, -3.0 * std::f64::consts::PI / 4.0);
        let bad = text.replace("kind = \"tree\"", "kind = \"chain\"");
        let e = load_str("tree.toml", &bad, &Overrides::default()).unwrap_err();
        assert!(e.to_string().contains("formation.branching"), "{e}");
    }
}
