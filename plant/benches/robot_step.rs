//! The per-step cost of the pure core.
//!
//! * `follower_robot_step`: one robot-step, as the in-process run does it for a follower at the
//!   dynamic level with law U: `Agent::step` (law U, saturation, MRAC torque law) then
//!   `plant::step_robot` (wheel mapping and one RK4 step of `[x, y, theta, v, w]`).
//! * `plant_step_10`: `Plant::step` of 10 robots at the dynamic level under held commands.
//! * `closed_loop_step_chain_10`: a whole closed-loop step of a 10-robot chain: every agent's
//!   command, then `Plant::step`; divide by 10 for the cost per robot-step.
//!
//! Run: `cargo bench -p plant --bench robot_step -- --warm-up-time 1 --measurement-time 3`.

use agents::follower::FollowerGains;
use agents::leader::KanayamaGains;
use agents::link::{LinkModel, Stale};
use agents::reference::Path;
use agents::torque::MracParams;
use agents::{Agent, AgentConfig, Role, Saturation, Scheme};
use criterion::{Criterion, black_box, criterion_main};
use ipc_types::Level;
use ipc_types::agents_to_plant::Command;
use ipc_types::plant_to_agents::RobotState;
use plant::{BodyParams, Plant, PlantConfig, Pose, step_robot};
use std::f64::consts::{FRAC_PI_2, PI};

const DT: f64 = 0.0005;

/// Robot `robot` of a chain: the leader on the line x = 400 north at 5 px/s, robot i 60 px
/// behind robot i - 1, with the chain-10 gains, saturation and estimates.
fn chain_agent(robot: u32) -> AgentConfig {
    let role = if robot == 0 {
        Role::Leader {
            path: Path::Line {
                x0: 400.0,
                y0: 300.0,
                theta0: FRAC_PI_2,
                v: 5.0,
            },
            gains: KanayamaGains::default(),
        }
    } else {
        Role::Follower {
            parent: robot - 1,
            l_d: 60.0,
            phi_d: PI,
            scheme: Scheme::Unified,
            gains: FollowerGains::default(),
        }
    };
    let f = [1.5, 0.5][robot as usize % 2];
    AgentConfig {
        robot,
        dt: DT,
        level: Level::Dynamic,
        role,
        saturation: Saturation {
            v_max: Some(30.0),
            w_max: Some(1.5),
        },
        mrac: MracParams::default(),
        m_hat0: f * 10.0,
        i_hat0: f * 2000.0,
        // An ideal link: the parent's state of the same step, as in the in-process run.
        link: LinkModel::default(),
        stale: Stale::default(),
        seed: 0,
        events: Vec::new(),
        paths: Vec::new(),
    }
}

/// The chain-10 start: robot i at (400 +- 40, 300 - 60 i - 20, pi/2 +- 0.3), + for odd i.
fn chain_pose(i: usize) -> Pose {
    if i == 0 {
        return Pose {
            x: 400.0,
            y: 300.0,
            theta: FRAC_PI_2,
        };
    }
    let s = if i % 2 == 1 { 1.0 } else { -1.0 };
    Pose {
        x: 400.0 + 40.0 * s,
        y: 300.0 - 60.0 * i as f64 - 20.0,
        theta: FRAC_PI_2 + 0.3 * s,
    }
}

fn chain_plant(n: usize) -> Plant {
    Plant::new(&PlantConfig {
        dt: DT,
        level: Level::Dynamic,
        bodies: vec![BodyParams::default(); n],
        initial: (0..n).map(chain_pose).collect(),
    })
    .expect("a valid plant")
}

fn follower_robot_step(c: &mut Criterion) {
    // F1 of chain-10 behind a leader that drives its line at exactly 5 px/s. The loop is closed
    // on the follower, so its state, command and estimates evolve as in a run.
    let mut agent = Agent::new(&chain_agent(1)).expect("a valid agent");
    let body = BodyParams::default();
    let p = chain_pose(1);
    let mut states = [
        RobotState {
            x: 400.0,
            y: 300.0,
            theta: FRAC_PI_2,
            v: 5.0,
            ..RobotState::default()
        },
        RobotState {
            x: p.x,
            y: p.y,
            theta: p.theta,
            ..RobotState::default()
        },
    ];
    let mut k = 0u64;
    c.bench_function(
        "follower_robot_step (Agent::step + step_robot, unified, dynamic)",
        |b| {
            b.iter(|| {
                let cmd = agent.step(k, black_box(&states));
                states[1] = step_robot(Level::Dynamic, &body, &states[1], &cmd, DT);
                states[0].y += 5.0 * DT;
                k += 1;
                black_box(&states[1]);
            });
        },
    );
}

fn plant_step_10(c: &mut Criterion) {
    // The commands of the chain's first step, held for ever: the plant's cost does not depend on
    // the values (no branch in the dynamic step).
    let mut plant = chain_plant(10);
    let mut agents: Vec<Agent> = (0..10)
        .map(|i| Agent::new(&chain_agent(i)).expect("a valid agent"))
        .collect();
    let cmds: Vec<Command> = agents
        .iter_mut()
        .map(|a| a.step(0, plant.states()))
        .collect();
    c.bench_function("plant_step_10 (Plant::step, 10 robots, dynamic)", |b| {
        b.iter(|| {
            plant.step(black_box(&cmds)).expect("one command per robot");
            black_box(plant.states());
        });
    });
}

fn closed_loop_step_chain_10(c: &mut Criterion) {
    // Restarted from the chain-10 start every 300 000 steps (its 150 s) so it stays a chain-10 run.
    let fresh = || {
        (
            chain_plant(10),
            (0..10)
                .map(|i| Agent::new(&chain_agent(i)).expect("a valid agent"))
                .collect::<Vec<_>>(),
        )
    };
    let (mut plant, mut agents) = fresh();
    let mut cmds = vec![Command::default(); 10];
    let mut k = 0u64;
    c.bench_function(
        "closed_loop_step_chain_10 (10 x Agent::step + Plant::step)",
        |b| {
            b.iter(|| {
                if k == 300_000 {
                    (plant, agents) = fresh();
                    k = 0;
                }
                for (c, a) in cmds.iter_mut().zip(agents.iter_mut()) {
                    *c = a.step(k, plant.states());
                }
                plant.step(&cmds).expect("one command per robot");
                k += 1;
                black_box(plant.states());
            });
        },
    );
}

// A private module: `criterion_group!` makes a public function without documentation.
mod group {
    use super::{closed_loop_step_chain_10, follower_robot_step, plant_step_10};
    criterion::criterion_group!(
        benches,
        follower_robot_step,
        plant_step_10,
        closed_loop_step_chain_10
    );
}
criterion_main!(group::benches);
