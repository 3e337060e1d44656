//! Agents on other machines: `formation host` runs the agent processes of the robots placed on
//! it, and a bridge process on the orchestrator's machine carries their share of the lockstep over
//! zenoh (docs/remote.md is the protocol).
//!
//! * [`placement`]: `--hosts` and `--place`, checked, and the automatic split;
//! * [`wire`]: the per-step messages, byte for byte;
//! * [`auth`]: the shared secret and the HMAC proof of it;
//! * [`job`]: what a host is asked to run, and its check;
//! * [`bridge`]: the bridge process (`formation __bridge`), an external controller of the run's
//!   iceoryx2 services on one side and a zenoh client of one host on the other;
//! * [`handshake`]: the queries before the first step (and the pre-flight check of the hosts);
//! * [`host`]: `formation host`;
//! * [`stand_in`]: the host's agent processes, to which it stands in for the plant.

pub mod auth;
pub mod bridge;
pub mod handshake;
pub mod host;
pub mod job;
pub mod placement;
pub mod stand_in;
pub mod wire;

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Hidden first argument that makes `formation` act as a bridge process.
pub const BRIDGE_SUBCOMMAND: &str = "__bridge";

/// Default port of `formation host`.
pub const DEFAULT_PORT: u16 = 7447;

/// Options of `formation run` for robots on other machines.
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
pub struct RemoteArgs {
    /// zenoh endpoints of `formation host` processes on other machines, e.g.
    /// `tcp/192.0.2.7:7447`; they are named host1, host2, ... in this order. Without `--place`
    /// the robots are split in contiguous blocks over this machine (which keeps the leader) and
    /// the hosts.
    #[arg(
        long,
        value_name = "ENDPOINT",
        value_delimiter = ',',
        conflicts_with = "in_process"
    )]
    pub hosts: Vec<String>,
    /// Put robots on a host: `host2=1-5,7` (repeat for more hosts); the robots not named stay on
    /// this machine.
    #[arg(long, value_name = "HOST=ROBOTS", requires = "hosts")]
    pub place: Vec<String>,
    /// File holding the secret shared with the hosts (at least 16 bytes; trailing newlines are
    /// not part of it). Required with `--hosts`.
    #[arg(long, value_name = "PATH")]
    pub secret_file: Option<PathBuf>,
}

/// Arguments of `formation host`.
#[derive(Debug, Clone, clap::Args)]
pub struct HostArgs {
    /// The zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447`.
    #[arg(long, value_name = "ENDPOINT", default_value = "tcp/0.0.0.0:7447")]
    pub listen: String,
    /// File holding the secret shared with the orchestrators allowed to start runs here.
    #[arg(long, value_name = "PATH")]
    pub secret_file: PathBuf,
    /// Serve this many runs, then exit (default: serve until stopped).
    #[arg(long, value_name = "N")]
    pub runs: Option<u64>,
}

/// The robots of a run placed on other machines, with the secret to reach them.
#[derive(Debug, Clone)]
pub struct RemotePlan {
    /// Every host that got robots.
    pub hosts: Vec<placement::HostPlan>,
    /// The secret shared with them.
    pub secret: auth::Secret,
}

impl RemotePlan {
    /// Whether `robot` runs on another machine.
    pub fn is_remote(&self, robot: u32) -> bool {
        self.hosts.iter().any(|h| h.robots.contains(&robot))
    }
}

/// Why `--hosts` cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// A bad placement.
    #[error(transparent)]
    Placement(#[from] placement::PlacementError),
    /// A bad or missing secret.
    #[error(transparent)]
    Secret(#[from] auth::SecretError),
    /// `--hosts` without `--secret-file`.
    #[error("--hosts needs --secret-file PATH: the secret shared with the hosts")]
    NoSecret,
}

/// The remote part of a run, or `None` when every robot runs here.
pub fn plan(a: &RemoteArgs, n: usize, external: &[u32]) -> Result<Option<RemotePlan>, PlanError> {
    let hosts = placement::plan(&a.hosts, &a.place, n, external)?;
    if a.hosts.is_empty() {
        return Ok(None);
    }
    let path = a.secret_file.as_ref().ok_or(PlanError::NoSecret)?;
    let secret = auth::Secret::read(path)?;
    Ok((!hosts.is_empty()).then_some(RemotePlan { hosts, secret }))
}

/// Key expressions of the protocol.
pub mod keys {
    /// The host's queryable: a nonce for the proof.
    pub const HELLO: &str = "formation/host/hello";
    /// The host's queryable: a run job with its proof.
    pub const START: &str = "formation/host/start";
    /// The host's queryable: a proof alone (is the secret right and the host free?).
    pub const CHECK: &str = "formation/host/check";

    /// `formation/run/<run>/<what>`.
    pub fn run(run: &str, what: &str) -> String {
        format!("formation/run/{run}/{what}")
    }
}

/// The host's answer to a `hello`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Hello {
    /// [`job::PROTOCOL`].
    pub protocol: u32,
    /// The nonce to prove the secret with, hex.
    pub nonce: String,
    /// The host's `formation` version.
    pub version: String,
}

/// A bridge's request to start a run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StartRequest {
    /// The [`job::HostJob`] as JSON text (the proof covers these exact bytes).
    pub job: String,
    /// The nonce of the host's hello, hex.
    pub nonce: String,
    /// HMAC-SHA256 of the secret over the nonce and the job, hex ([`auth::Secret::prove`]).
    pub proof: String,
}

/// The host's answer to a [`StartRequest`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StartReply {
    /// The run is started.
    pub ok: bool,
    /// Why not.
    pub message: String,
}

/// The limits of a listening session (`formation host`), against idle or slow connections that
/// never finish zenoh's opening handshake (docs/remote.md): zenoh 1.10's defaults let 100 such
/// connections (`accept_pending`) hold every place for 10 s (`accept_timeout`), so 100 idle TCP
/// connections to the port kept every run out. Here 4,096 may be pending, each for 2 s at most (a
/// handshake between two machines takes milliseconds); one run needs a handful of sessions, so
/// 256 open ones are plenty (`max_sessions`). The host raises its open-file limit to hold them.
pub const LISTENER_LIMITS: [(&str, u64); 3] = [
    ("transport/unicast/accept_pending", 4096),
    ("transport/unicast/accept_timeout", 2000),
    ("transport/unicast/max_sessions", 256),
];

/// A zenoh configuration with nothing but the given endpoint: no multicast or gossip scouting,
/// so a session talks to exactly the machines it is told.
pub fn zenoh_config(mode: &str, listen: Option<&str>, connect: Option<&str>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: String| {
        c.insert_json5(k, &v)
            .unwrap_or_else(|e| panic!("zenoh config {k} = {v}: {e}"));
    };
    set(&mut c, "mode", format!("{mode:?}"));
    set(&mut c, "scouting/multicast/enabled", "false".into());
    set(&mut c, "scouting/gossip/enabled", "false".into());
    if let Some(l) = listen {
        set(&mut c, "listen/endpoints", format!("[{l:?}]"));
        for (k, v) in LISTENER_LIMITS {
            set(&mut c, k, v.to_string());
        }
    }
    if let Some(e) = connect {
        set(&mut c, "connect/endpoints", format!("[{e:?}]"));
    }
    c
}

/// What summary.json `processes.hosts` reports of a plan.
pub fn layout(r: &RemotePlan) -> Vec<crate::record::metrics::HostLayout> {
    r.hosts
        .iter()
        .map(|h| crate::record::metrics::HostLayout {
            name: h.name.clone(),
            endpoint: h.endpoint.clone(),
            robots: h.robots.clone(),
        })
        .collect()
}
