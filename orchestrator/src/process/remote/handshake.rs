//! The queries an orchestrator's side makes of a `formation host` before any step: `hello` (a
//! nonce and the protocol version), then `start` (the job, proven with the secret) from the
//! bridge, or `check` (a proof alone) from [`preflight`], which `formation run --hosts` calls
//! before it starts any process.

use super::auth::Secret;
use super::{Hello, RemotePlan, StartReply, StartRequest, keys, zenoh_config};
use crate::run::{HostError, HostProblem};
use anyhow::{Context, Result, anyhow, bail};
use std::time::Duration;
use zenoh::{Session, Wait};

/// How long one query of the handshake may take.
pub const HANDSHAKE: Duration = Duration::from_secs(10);

/// What a `check` request proves the secret over (never a valid job).
pub const CHECK_JOB: &str = "formation-preflight-check";

/// One query to the host at `endpoint`; the payload of its one reply.
fn query(session: &Session, key: &str, body: Option<Vec<u8>>, endpoint: &str) -> Result<Vec<u8>> {
    let mut get = session.get(key).timeout(HANDSHAKE);
    if let Some(b) = body {
        get = get.payload(b);
    }
    let replies = get.wait().map_err(|e| anyhow!("query {key}: {e}"))?;
    match replies.recv_timeout(HANDSHAKE + Duration::from_secs(1)) {
        Ok(Some(r)) => match r.result() {
            Ok(s) => Ok(s.payload().to_bytes().into_owned()),
            Err(e) => bail!("{key}: {e:?}"),
        },
        _ => bail!("no `formation host` answered {key} at {endpoint} within {HANDSHAKE:?}"),
    }
}

/// Asks the host for a nonce and checks it speaks this protocol.
fn hello(session: &Session, endpoint: &str) -> Result<Hello> {
    let hello: Hello = serde_json::from_slice(&query(session, keys::HELLO, None, endpoint)?)
        .context("the host's hello")?;
    if hello.protocol != super::job::PROTOCOL {
        bail!(
            "the host speaks protocol {} (formation {}), this is {} (formation {}): run the same \
             version on both",
            hello.protocol,
            hello.version,
            super::job::PROTOCOL,
            env!("CARGO_PKG_VERSION")
        );
    }
    Ok(hello)
}

/// Sends `text` proven with `secret` under a fresh nonce to the host's queryable `key`; an error
/// when the host refuses, with its reason.
fn prove(
    session: &Session,
    key: &str,
    text: String,
    secret: &Secret,
    endpoint: &str,
) -> Result<()> {
    let hello = hello(session, endpoint)?;
    let nonce = super::auth::unhex(&hello.nonce).ok_or_else(|| anyhow!("bad nonce"))?;
    let req = StartRequest {
        proof: secret.prove(&nonce, text.as_bytes()),
        job: text,
        nonce: hello.nonce,
    };
    let body = serde_json::to_vec(&req).expect("a request always serialises");
    let reply: StartReply = serde_json::from_slice(&query(session, key, Some(body), endpoint)?)
        .context("the host's answer")?;
    if !reply.ok {
        bail!("the host refused the run: {}", reply.message);
    }
    Ok(())
}

/// The bridge's handshake: has the host start its share of the run.
pub fn start(session: &Session, job: &super::job::BridgeJob) -> Result<()> {
    let secret = Secret::from_bytes(super::auth::unhex(&job.secret).unwrap_or_default());
    let text = serde_json::to_string(&job.host).expect("a job always serialises");
    prove(session, keys::START, text, &secret, &job.endpoint)
}

/// zenoh's account of an error without the source location it appends
/// (`... at /path/file.rs:447.`).
pub(super) fn zenoh_reason(e: &zenoh::Error) -> String {
    let text = e.to_string();
    match text.find(" at /") {
        Some(i) => text[..i].trim_end().to_string(),
        None => text,
    }
}

/// Before anything of a run starts: every host of `plan` is reached, speaks this protocol,
/// accepts the secret and is free. The error names the host.
pub fn preflight(plan: &RemotePlan) -> Result<(), HostError> {
    for h in &plan.hosts {
        let fail = |problem| HostError {
            host: h.name.clone(),
            endpoint: h.endpoint.clone(),
            problem,
        };
        let session = zenoh::open(zenoh_config("client", None, Some(&h.endpoint)))
            .wait()
            .map_err(|e| fail(HostProblem::Unreachable(zenoh_reason(&e))))?;
        prove(
            &session,
            keys::CHECK,
            CHECK_JOB.into(),
            &plan.secret,
            &h.endpoint,
        )
        .map_err(|e| fail(HostProblem::Handshake(format!("{e:#}"))))?;
        session
            .close()
            .wait()
            .map_err(|e| fail(HostProblem::Close(e.to_string())))?;
    }
    Ok(())
}
