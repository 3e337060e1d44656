//! The shipped scenarios, embedded in the binary from `scenarios/*.toml`.

/// The shipped scenarios, embedded in the binary: `(name, one-line description, TOML text)`.
pub fn builtin() -> &'static [(&'static str, &'static str, &'static str)] {
    BUILTIN
}

pub(super) const BUILTIN: &[(&str, &str, &str)] = &[
    (
        "paper-line",
        "Paper Fig. 2: leader on a straight line, two followers abeam it at 100 px.",
        include_str!("../../../scenarios/paper-line.toml"),
    ),
    (
        "paper-triangle",
        "Paper Fig. 3: straight line, followers 300*sqrt(2) px behind left and right.",
        include_str!("../../../scenarios/paper-triangle.toml"),
    ),
    (
        "triangle-h0",
        "paper-triangle with both followers starting at heading 0 instead of pi/2.",
        include_str!("../../../scenarios/triangle-h0.toml"),
    ),
    (
        "triangle-lossy",
        "paper-triangle with 50 ms latency, 10 ms jitter, 20 % loss; followers predict.",
        include_str!("../../../scenarios/triangle-lossy.toml"),
    ),
    (
        "circle-line",
        "Leader on a circle of radius 200 px, followers abeam it at 100 px, all off their slots.",
        include_str!("../../../scenarios/circle-line.toml"),
    ),
    (
        "circle-triangle",
        "Leader on a circle of radius 200 px, followers 100*sqrt(2) px behind left and right.",
        include_str!("../../../scenarios/circle-triangle.toml"),
    ),
    (
        "chain-10",
        "A chain of 10 robots, each 60 px behind the one before, starting 40 px aside; saturated.",
        include_str!("../../../scenarios/chain-10.toml"),
    ),
    (
        "chain-10-outage",
        "chain-10 started in formation, robot 3's link dark from 20 s to 25 s: how the error travels down the chain.",
        include_str!("../../../scenarios/chain-10-outage.toml"),
    ),
    (
        "chain-10-failure",
        "chain-10 in formation; robot 5 fails at 30 s and stops, robots 6-9 re-form behind robot 4.",
        include_str!("../../../scenarios/chain-10-failure.toml"),
    ),
    (
        "chain-100",
        "The chain-10 start pattern for 100 robots, written with the [formation] shorthand.",
        include_str!("../../../scenarios/chain-100.toml"),
    ),
    (
        "figure-eight",
        "Leader on a figure-eight, two followers in a triangle behind it (unified law).",
        include_str!("../../../scenarios/figure-eight.toml"),
    ),
    (
        "polyline",
        "Leader on a polyline with rounded corners, two followers in a triangle behind it.",
        include_str!("../../../scenarios/polyline.toml"),
    ),
];

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use agents::link::{Jitter, LinkModel, Loss, Stale};
    use agents::reference::Path;
    use agents::{Agent, Role, Saturation, Scheme};
    use ipc_types::Level;
    use plant::{BodyParams, Plant, Pose};

    use super::builtin;
    use crate::scenario::raw::RawScenario;
    use crate::scenario::test_util::*;
    use crate::scenario::{Overrides, resolve};

    #[test]
    fn every_builtin_loads_and_builds_a_plant_and_its_agents() {
        for (name, description, text) in builtin() {
            let loaded = resolve(name, &Overrides::default()).unwrap_or_else(|e| panic!("{e}"));
            let spec = &loaded.spec;
            assert_eq!(spec.name, *name);
            assert!(
                text.starts_with("# "),
                "{name} starts with a comment saying what it shows"
            );
            let raw: RawScenario = toml::from_str(text).unwrap();
            assert_eq!(raw.description.as_deref(), Some(*description), "{name}");
            assert_eq!(spec.plant.initial.len(), spec.robots());
            Plant::new(&spec.plant).unwrap();
            for a in &spec.agents {
                Agent::new(a).unwrap();
            }
            assert_eq!(spec.dt, 0.0005);
            // The paper's level, but for the failure: a robot with no torque and no friction
            // would roll on in its slot, so that one stops at the kinematic level.
            let level = if *name == "chain-10-failure" {
                Level::Kinematic
            } else {
                Level::Dynamic
            };
            assert_eq!(spec.plant.level, level, "{name}");
        }
    }

    #[test]
    fn paper_line_resolves_to_the_poses_of_section_13a() {
        let spec = resolve("paper-line", &Overrides::default()).unwrap().spec;
        let half_pi = (PI / 2.0).to_bits();
        let p = &spec.plant.initial;
        assert_eq!(p.len(), 3);
        assert_eq!(
            (p[0].x, p[0].y, p[0].theta.to_bits()),
            (400.0, 300.0, half_pi)
        );
        assert_eq!(
            (p[1].x, p[1].y, p[1].theta.to_bits()),
            (100.0, 0.0, half_pi)
        );
        assert_eq!(
            (p[2].x, p[2].y, p[2].theta.to_bits()),
            (700.0, 0.0, half_pi)
        );
        assert_eq!(spec.parents(), vec![None, Some(0), Some(0)]);
        let slots = spec.slots();
        assert_eq!(slots[1].unwrap().0, 100.0);
        assert_eq!(slots[1].unwrap().1.to_bits(), half_pi);
        assert_eq!(slots[2].unwrap().1.to_bits(), (3.0 * PI / 2.0).to_bits());
        assert_eq!(spec.steps, 200_000);
        assert_eq!(spec.dt.to_bits(), 0.0005f64.to_bits());
        let estimates: Vec<_> = spec.agents.iter().map(|a| (a.m_hat0, a.i_hat0)).collect();
        assert_eq!(
            estimates,
            vec![(15.0, 3000.0), (5.0, 1000.0), (15.0, 3000.0)]
        );
        assert!(
            spec.plant
                .bodies
                .iter()
                .all(|b| *b == BodyParams::default())
        );
        match &spec.agents[0].role {
            Role::Leader { path, .. } => assert_eq!(
                *path,
                Path::Line {
                    x0: 400.0,
                    y0: 300.0,
                    theta0: PI / 2.0,
                    v: 5.0
                }
            ),
            Role::Follower { .. } => panic!("robot 0 leads"),
        }
        assert!(
            spec.agents
                .iter()
                .all(|a| a.saturation == Saturation::default())
        );
        assert!(spec.agents.iter().skip(1).all(|a| matches!(
            a.role,
            Role::Follower {
                scheme: Scheme::Unified,
                ..
            }
        )));
    }

    /// One row of a section 13a table: parent, l_d, phi_d, initial pose.
    type Row = (Option<u32>, f64, f64, Pose);

    #[test]
    #[allow(clippy::too_many_lines)] // one table of cases, read top to bottom
    fn shipped_scenarios_match_the_tables_of_section_13a() {
        let h = PI / 2.0;
        let line = Path::Line {
            x0: 400.0,
            y0: 300.0,
            theta0: h,
            v: 5.0,
        };
        let circle = Path::Circle {
            x0: 400.0,
            y0: 300.0,
            theta0: h,
            v: 5.0,
            w: 0.025,
        };
        let lead = |p: Pose| (None, 0.0, 0.0, p);
        let tri = 300.0 * 2f64.sqrt();
        let small = 100.0 * 2f64.sqrt();
        let mut chain: Vec<Row> = vec![lead(pose(400.0, 300.0, h))];
        for i in 1..10_u32 {
            let (x, th) = if i % 2 == 1 {
                (440.0, h + 0.3)
            } else {
                (360.0, h - 0.3)
            };
            let y = 300.0 - 60.0 * f64::from(i) - 20.0;
            chain.push((Some(i - 1), 60.0, PI, pose(x, y, th)));
        }
        let sat = Saturation {
            v_max: Some(30.0),
            w_max: Some(1.5),
        };
        let cases: Vec<(&str, u64, &Path, Saturation, Vec<Row>)> = vec![
            (
                "paper-line",
                200_000,
                &line,
                Saturation::default(),
                vec![
                    lead(pose(400.0, 300.0, h)),
                    (Some(0), 100.0, h, pose(100.0, 0.0, h)),
                    (Some(0), 100.0, 3.0 * PI / 2.0, pose(700.0, 0.0, h)),
                ],
            ),
            (
                "paper-triangle",
                200_000,
                &line,
                Saturation::default(),
                vec![
                    lead(pose(400.0, 300.0, h)),
                    (Some(0), tri, 3.0 * PI / 4.0, pose(100.0, 0.0, h)),
                    (Some(0), tri, -3.0 * PI / 4.0, pose(700.0, 0.0, h)),
                ],
            ),
            (
                "triangle-h0",
                200_000,
                &line,
                Saturation::default(),
                vec![
                    lead(pose(400.0, 300.0, h)),
                    (Some(0), tri, 3.0 * PI / 4.0, pose(100.0, 0.0, 0.0)),
                    (Some(0), tri, -3.0 * PI / 4.0, pose(700.0, 0.0, 0.0)),
                ],
            ),
            (
                "circle-line",
                400_000,
                &circle,
                Saturation::default(),
                vec![
                    lead(pose(390.0, 290.0, h - 0.1)),
                    (Some(0), 100.0, h, pose(280.0, 270.0, h - 0.2)),
                    (Some(0), 100.0, -h, pose(530.0, 280.0, h + 0.2)),
                ],
            ),
            (
                "circle-triangle",
                400_000,
                &circle,
                Saturation::default(),
                vec![
                    lead(pose(390.0, 290.0, h - 0.1)),
                    (Some(0), small, 3.0 * PI / 4.0, pose(290.0, 180.0, h - 0.2)),
                    (Some(0), small, -3.0 * PI / 4.0, pose(520.0, 190.0, h + 0.2)),
                ],
            ),
            ("chain-10", 300_000, &line, sat, chain),
        ];
        for (name, steps, path, saturation, rows) in cases {
            let spec = resolve(name, &Overrides::default()).unwrap().spec;
            assert_eq!(spec.steps, steps, "{name}");
            assert_eq!(spec.robots(), rows.len(), "{name}");
            let got: Vec<Row> = (0..spec.robots())
                .map(|i| {
                    let (l, phi) = spec.slots()[i].unwrap_or((0.0, 0.0));
                    (spec.parents()[i], l, phi, spec.plant.initial[i])
                })
                .collect();
            // Exact: the file's expressions evaluate as Rust evaluates the same formulas.
            assert_eq!(format!("{got:?}"), format!("{rows:?}"), "{name}");
            for (i, a) in spec.agents.iter().enumerate() {
                assert_eq!(a.saturation, saturation, "{name}");
                let f = if i % 2 == 0 { 1.5 } else { 0.5 };
                assert_eq!((a.m_hat0, a.i_hat0), (f * 10.0, f * 2000.0), "{name}");
                if let Role::Leader { path: p, .. } = &a.role {
                    assert_eq!(p, path, "{name}");
                }
            }
        }
    }

    #[test]
    fn every_builtin_but_triangle_lossy_has_ideal_links() {
        for (name, ..) in builtin() {
            let spec = resolve(name, &Overrides::default()).unwrap().spec;
            if *name == "triangle-lossy" {
                let want = LinkModel {
                    delay: 100,
                    jitter: Jitter::Normal { std: 20.0 },
                    loss: Loss::Bernoulli { p: 0.2 },
                    reorder: false,
                    max_delay: 220,
                };
                assert_eq!(
                    links(&spec)[1..],
                    [(want, Stale::Predict), (want, Stale::Predict)]
                );
            } else {
                assert!(spec.agents.iter().all(|a| a.link.is_ideal()), "{name}");
            }
        }
    }
}
