//! What a validated scenario gives: the [`RunSpec`] every later stage uses and the resolved
//! TOML (every default written out), which loads back to the same `RunSpec` bit for bit.

use agents::follower::{C2Gains, Case1Gains, PaperTanhGains, SwitchParams, UnifiedGains};
use agents::leader::KanayamaGains;
use agents::link::{Jitter, LinkModel, Loss, Stale};
use agents::reference::Path;
use agents::torque::MracParams;
use agents::{AgentConfig, Role, Saturation, Scheme};
use ipc_types::Level;
use plant::PlantConfig;
use serde::Serialize;

use super::resolve::pose_array;
use super::validate::Scenario;
use crate::spec::RunSpec;

/// The scenario with every default filled in; the same field names as the raw file.
#[derive(Debug, Serialize)]
pub(super) struct Resolved {
    pub(super) name: String,
    #[serde(skip_serializing_if = "String::is_empty")]
    pub(super) description: String,
    pub(super) duration: f64,
    pub(super) dt: f64,
    pub(super) level: Level,
    pub(super) scheme: Scheme,
    pub(super) seed: u64,
    pub(super) leader: ResolvedLeader,
    pub(super) followers: Vec<ResolvedFollower>,
    pub(super) robot: ResolvedRobot,
    pub(super) gains: ResolvedGains,
    pub(super) saturation: Saturation,
    pub(super) metrics: ResolvedMetrics,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub(super) events: Vec<super::events::ResolvedEvent>,
}

#[derive(Debug, Serialize)]
pub(super) struct ResolvedLeader {
    pub(super) pose: [f64; 3],
    pub(super) mass: f64,
    pub(super) inertia: f64,
    pub(super) mass_estimate: f64,
    pub(super) inertia_estimate: f64,
    pub(super) path: Path,
}

#[derive(Debug, Serialize)]
pub(super) struct ResolvedFollower {
    pub(super) parent: u32,
    pub(super) l_d: f64,
    pub(super) phi_d: f64,
    pub(super) pose: [f64; 3],
    pub(super) scheme: Scheme,
    pub(super) mass: f64,
    pub(super) inertia: f64,
    pub(super) mass_estimate: f64,
    pub(super) inertia_estimate: f64,
    pub(super) link: ResolvedLink,
}

/// A follower's link in steps, every field written: `"40 steps"`, `"10.5 steps"` (each f64
/// printed shortest-round-trip, so it reads back bit for bit at any `dt`).
#[derive(Debug, Serialize)]
pub(super) struct ResolvedLink {
    pub(super) latency: String,
    pub(super) reorder: bool,
    pub(super) stale: Stale,
    pub(super) max_delay: String,
    pub(super) jitter: ResolvedJitter,
    pub(super) loss: Loss,
}

#[derive(Debug, Clone, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub(super) enum ResolvedJitter {
    None,
    Uniform { max: String },
    Normal { std: String },
    Pareto { scale: String, shape: f64 },
}

impl ResolvedLink {
    pub(super) fn new(link: &LinkModel, stale: Stale) -> Self {
        Self {
            latency: format!("{} steps", link.delay),
            reorder: link.reorder,
            stale,
            max_delay: format!("{} steps", link.max_delay),
            jitter: ResolvedJitter::new(link.jitter),
            loss: link.loss,
        }
    }
}

impl ResolvedJitter {
    /// `jitter` with its scales in steps.
    pub(super) fn new(jitter: Jitter) -> Self {
        let steps = |v: f64| format!("{v} steps");
        match jitter {
            Jitter::None => Self::None,
            Jitter::Uniform { max } => Self::Uniform { max: steps(max) },
            Jitter::Normal { std } => Self::Normal { std: steps(std) },
            Jitter::Pareto { scale, shape } => Self::Pareto {
                scale: steps(scale),
                shape,
            },
        }
    }
}

#[derive(Debug, Serialize)]
pub(super) struct ResolvedRobot {
    pub(super) mass: f64,
    pub(super) inertia: f64,
    pub(super) wheel_radius: f64,
    pub(super) half_track: f64,
    pub(super) estimate_factors: Vec<f64>,
}

#[derive(Debug, Serialize)]
pub(super) struct ResolvedGains {
    pub(super) leader: KanayamaGains,
    pub(super) case1: Case1Gains,
    pub(super) paper: PaperTanhGains,
    pub(super) c2: C2Gains,
    pub(super) unified: UnifiedGains,
    pub(super) switching: SwitchParams,
    pub(super) mrac: MracParams,
}

#[derive(Debug, Serialize)]
pub(super) struct ResolvedMetrics {
    pub(super) settle_l_frac: f64,
    pub(super) settle_phi: f64,
    pub(super) band_l_frac: f64,
    pub(super) band_phi: f64,
}

impl Scenario {
    /// The run description every later stage uses.
    pub(super) fn spec(&self) -> RunSpec {
        let agents = self
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| AgentConfig {
                robot: i as u32,
                dt: self.dt,
                level: self.level,
                role: match r.follow {
                    None => Role::Leader {
                        path: self.path.clone(),
                        gains: self.gains.leader,
                    },
                    Some(f) => Role::Follower {
                        parent: f.parent as u32,
                        l_d: f.l_d,
                        phi_d: f.phi_d,
                        scheme: f.scheme,
                        gains: self.gains.follower,
                    },
                },
                saturation: self.saturation,
                mrac: self.gains.mrac,
                m_hat0: r.m_hat0,
                i_hat0: r.i_hat0,
                link: r.follow.map_or_else(LinkModel::default, |f| f.link),
                stale: r.follow.map_or_else(Stale::default, |f| f.stale),
                seed: self.seed,
                events: self.events.schedules[i].clone(),
                paths: match r.follow {
                    None => self.events.paths.clone(),
                    Some(_) => Vec::new(),
                },
            })
            .collect();
        RunSpec {
            name: self.name.clone(),
            dt: self.dt,
            steps: self.steps,
            seed: self.seed,
            plant: PlantConfig {
                dt: self.dt,
                level: self.level,
                bodies: self.robots.iter().map(|r| r.body).collect(),
                initial: self.robots.iter().map(|r| r.pose).collect(),
            },
            agents,
            settle_l_frac: self.settle_l_frac,
            settle_phi: self.settle_phi,
            band_l_frac: self.band_l_frac,
            band_phi: self.band_phi,
            events: self.events.infos.clone(),
        }
    }

    /// The scenario as a TOML file with every value written out.
    pub(super) fn resolved_toml(&self, file: &str) -> String {
        let leader = &self.robots[0];
        let (gains, body) = (&self.gains, &self.defaults.body);
        let resolved = Resolved {
            name: self.name.clone(),
            description: self.description.clone(),
            duration: self.duration,
            dt: self.dt,
            level: self.level,
            scheme: self.scheme,
            seed: self.seed,
            leader: ResolvedLeader {
                pose: pose_array(leader.pose),
                mass: leader.body.mass,
                inertia: leader.body.inertia,
                mass_estimate: leader.m_hat0,
                inertia_estimate: leader.i_hat0,
                path: self.path.clone(),
            },
            followers: self
                .robots
                .iter()
                .filter_map(|r| {
                    r.follow.map(|f| ResolvedFollower {
                        parent: f.parent as u32,
                        l_d: f.l_d,
                        phi_d: f.phi_d,
                        pose: pose_array(r.pose),
                        scheme: f.scheme,
                        mass: r.body.mass,
                        inertia: r.body.inertia,
                        mass_estimate: r.m_hat0,
                        inertia_estimate: r.i_hat0,
                        link: ResolvedLink::new(&f.link, f.stale),
                    })
                })
                .collect(),
            robot: ResolvedRobot {
                mass: body.mass,
                inertia: body.inertia,
                wheel_radius: body.wheel_radius,
                half_track: body.half_track,
                estimate_factors: self.defaults.factors.clone(),
            },
            gains: ResolvedGains {
                leader: gains.leader,
                case1: gains.follower.case1,
                paper: gains.follower.paper,
                c2: gains.follower.c2,
                unified: gains.follower.unified,
                switching: gains.follower.switching,
                mrac: gains.mrac,
            },
            saturation: self.saturation,
            metrics: ResolvedMetrics {
                settle_l_frac: self.settle_l_frac,
                settle_phi: self.settle_phi,
                band_l_frac: self.band_l_frac,
                band_phi: self.band_phi,
            },
            events: self.events.resolved.clone(),
        };
        // Seeds are checked to fit an i64 and every number is finite, so this cannot fail.
        let body = toml::to_string(&resolved).expect("a resolved scenario serialises");
        format!(
            "# Scenario `{}`, resolved from {file}: every default filled in, every expression\n\
             # evaluated, the command-line overrides applied. Loading this file gives the same\n\
             # run.\n\n{body}",
            self.name
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::test_util::*;
    use crate::scenario::{Overrides, builtin, load_str, resolve};

    #[test]
    fn the_resolved_toml_loads_back_to_the_same_run_bit_for_bit() {
        let overridden = Overrides {
            duration: Some(12.5),
            dt: Some(0.001),
            scheme: Some(Scheme::Corrected),
            level: Some(Level::Kinematic),
            seed: Some(99),
            latency: Some("7.3ms".into()),
            jitter: Some("0.3 ms".into()),
            jitter_dist: Some("pareto".into()),
            loss: Some(0.05),
            reorder: true,
            stale: Some("predict".into()),
            ..Overrides::default()
        };
        let star = r#"
[leader]
pose = [1, 2, 3]
[formation]
kind = "star"
followers = 5
l_d = 7
phi_d = ["pi/3", "-pi/3", 0.1]
offset = [1, -2, 0.3]
"#;
        let sparse = r#"
[leader]
path = { kind = "figure-eight", a = 30, period = 9 }
[[followers]]
parent = 2
l_d = 5
phi_d = 1
[[followers]]
parent = 0
pose = [-3, 4, -0.0]
mass_estimate = 1
[saturation]
w_max = 0.5
[gains.unified]
use_dbeta = true
"#;
        // Durations that are no whole number of steps, and every kind of jitter and loss.
        let lossy = r#"
dt = 0.0007
[leader]
[[followers]]
parent = 0
l_d = 5
phi_d = 1
link = { jitter = { kind = "pareto", scale = "1/3 ms", shape = 1.7 }, reorder = true }
[[followers]]
parent = 1
l_d = 5
phi_d = 2
[followers.link]
latency = "0.0123 s"
loss = { kind = "gilbert-elliott", p_gb = 0.01, p_bg = 0.3, loss_good = 0.001 }
jitter = { kind = "uniform", max = "2.2 steps" }
max_delay = 90
[[followers]]
parent = 2
l_d = 5
phi_d = 3
[network]
latency = 13.3
jitter = { kind = "normal", std = "0.1ms" }
loss = { kind = "bernoulli", p = "1/3" }
stale = "predict"
[metrics]
band_l_frac = "1/7"
band_phi = 0.2
"#;
        let net_star = format!("{star}[network]\nlatency = \"1ms\"\nstale = \"predict\"\n");
        let texts: Vec<(&str, &str)> = builtin()
            .iter()
            .map(|b| (b.0, b.2))
            .chain([
                ("alone", "followers = []\n"),
                ("star", star),
                ("sparse", sparse),
                ("lossy", lossy),
                ("net-star", net_star.as_str()),
            ])
            .collect();
        for (name, text) in texts {
            for (i, ov) in [&Overrides::default(), &overridden].into_iter().enumerate() {
                // The shortened duration would put a scenario's events outside the run (refused).
                if i == 1 && text.contains("[[events]]") {
                    continue;
                }
                let first = load_str(&format!("{name}.toml"), text, ov).unwrap();
                let again = load_str("again.toml", &first.resolved_toml, &Overrides::default())
                    .unwrap_or_else(|e| panic!("{name}: {e}\n{}", first.resolved_toml));
                assert_same_bits(&first.spec, &again.spec);
                let third =
                    load_str("again.toml", &again.resolved_toml, &Overrides::default()).unwrap();
                assert_eq!(
                    again.resolved_toml, third.resolved_toml,
                    "{name}: resolving is idempotent"
                );
            }
        }
    }

    #[test]
    fn the_resolved_toml_states_every_default() {
        let text = load("followers = []\n").unwrap().resolved_toml;
        for needle in [
            "name = \"t\"",
            "dt = 0.0005",
            "duration = 100.0",
            "level = \"dynamic\"",
            "scheme = \"unified\"",
            "[leader.path]",
            "kind = \"line\"",
            "[gains.mrac]",
            "gamma4 = 20000.0",
            "estimate_factors = [1.5, 0.5]",
            "settle_phi = 0.01",
            "band_phi = 0.1",
        ] {
            assert!(text.contains(needle), "{needle:?} missing from\n{text}");
        }
    }

    #[test]
    fn the_resolved_toml_writes_each_followers_link_in_steps() {
        let text = resolve("triangle-lossy", &Overrides::default())
            .unwrap()
            .resolved_toml;
        for needle in [
            "[followers.link]",
            "latency = \"100 steps\"",
            "max_delay = \"220 steps\"",
            "stale = \"predict\"",
            "reorder = false",
            "[followers.link.jitter]\nkind = \"normal\"\nstd = \"20 steps\"",
            "[followers.link.loss]\nkind = \"bernoulli\"\np = 0.2",
        ] {
            let n = text.matches(needle).count();
            assert_eq!(n, 2, "{needle:?} once per follower in\n{text}");
        }
        assert!(!text.contains("[network]"), "{text}");
    }
}
