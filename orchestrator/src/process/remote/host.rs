//! `formation host`: waits for runs, checks each (the secret's proof, then the job), starts the
//! agent processes of the robots placed on it ([`super::stand_in`]) and answers every step's
//! states with their commands.
//!
//! One run at a time; between runs it only listens. When an agent process dies or hangs, the
//! host answers the step with a [`FailureMsg`] naming the robots, and drops the run. When the
//! orchestrator's bridge goes away (its zenoh liveliness token is gone) or stays silent far
//! beyond the step deadline, the run is dropped too. Dropping a run kills its agent processes and
//! removes its shared memory; the host then waits for the next one.

use super::auth::{self, Secret};
use super::job::HostJob;
use super::stand_in::LocalRun;
use super::wire::{CommandsMsg, FailureMsg, StatesMsg};
use super::{Hello, HostArgs, StartReply, StartRequest, keys, zenoh_config};
use anyhow::{Context, Result, anyhow, bail};
use std::collections::VecDeque;
use std::process::ExitCode;
use std::time::{Duration, Instant};
use zenoh::query::Query;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

/// Nonces handed out and not yet used that a host remembers (older ones are forgotten).
const NONCES: usize = 64;

/// How long one wait for a query or a step's states lasts before the host looks around.
const POLL: Duration = Duration::from_millis(10);

/// `formation host`: serves runs until stopped (exit 0), or exits 2 on bad arguments and 1 when
/// it cannot listen.
pub fn main(a: &HostArgs) -> ExitCode {
    if let Err(e) = crate::run::signals::install() {
        eprintln!("warning: signal handlers not installed: {e}");
    }
    let secret = match Secret::read(&a.secret_file)
        .map_err(anyhow::Error::from)
        .and_then(|s| {
            super::placement::check_endpoint(&a.listen)
                .map(|()| s)
                .map_err(Into::into)
        }) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e:#}");
            return ExitCode::from(2);
        }
    };
    match serve(a, &secret) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn stopped() -> bool {
    crate::run::signals::stop_signal().is_some()
}

fn serve(a: &HostArgs, secret: &Secret) -> Result<()> {
    // Every pending connection (`LISTENER_LIMITS`) holds a descriptor.
    crate::process::raise_nofile_limit();
    let session = zenoh::open(zenoh_config("peer", Some(&a.listen), None))
        .wait()
        .map_err(|e| anyhow!("cannot listen on {}: {e}", a.listen))?;
    let hello = session
        .declare_queryable(keys::HELLO)
        .wait()
        .map_err(|e| anyhow!("declare {}: {e}", keys::HELLO))?;
    let start = session
        .declare_queryable(keys::START)
        .wait()
        .map_err(|e| anyhow!("declare {}: {e}", keys::START))?;
    let check = session
        .declare_queryable(keys::CHECK)
        .wait()
        .map_err(|e| anyhow!("declare {}: {e}", keys::CHECK))?;
    // What an earlier host on this machine left when it was killed with -9.
    crate::process::remove_stale_runs();
    eprintln!("formation host: listening on {}", a.listen);
    let mut nonces = VecDeque::new();
    let mut served = 0u64;
    while !stopped() && a.runs.is_none_or(|n| served < n) {
        if let Ok(Some(q)) = hello.recv_timeout(POLL) {
            answer_hello(&q, &mut nonces)?;
        }
        while let Ok(Some(q)) = check.try_recv() {
            answer_check(&q, secret, &mut nonces, None);
        }
        while let Ok(Some(q)) = start.try_recv() {
            let Some(job) = accept(&q, secret, &mut nonces) else {
                continue;
            };
            let what = format!("run {} as {}", job.run, job.host);
            // While a run is on, other orchestrators are told the host is busy.
            let mut busy = || {
                while let Ok(Some(q)) = hello.try_recv() {
                    let _ = answer_hello(&q, &mut nonces);
                }
                while let Ok(Some(q)) = check.try_recv() {
                    answer_check(&q, secret, &mut nonces, Some(&what));
                }
                while let Ok(Some(q)) = start.try_recv() {
                    refuse(&q, busy_with(&what));
                }
            };
            run(&session, q, &job, &mut busy);
            served += 1;
        }
    }
    Ok(())
}

fn reply(q: &Query, bytes: Vec<u8>) {
    if let Err(e) = q.reply(q.key_expr().clone(), bytes).wait() {
        eprintln!("formation host: cannot answer {}: {e}", q.key_expr());
    }
}

fn answer_hello(q: &Query, nonces: &mut VecDeque<Vec<u8>>) -> Result<()> {
    let n = auth::nonce().context("read a nonce from /dev/urandom")?;
    if nonces.len() == NONCES {
        nonces.pop_front();
    }
    nonces.push_back(n.to_vec());
    let h = Hello {
        protocol: super::job::PROTOCOL,
        nonce: auth::hex(&n),
        version: env!("CARGO_PKG_VERSION").into(),
    };
    reply(
        q,
        serde_json::to_vec(&h).expect("a hello always serialises"),
    );
    Ok(())
}

fn refuse(q: &Query, message: String) {
    eprintln!("formation host: refused a run: {message}");
    let r = StartReply { ok: false, message };
    reply(
        q,
        serde_json::to_vec(&r).expect("a reply always serialises"),
    );
}

/// What a host busy with the run `what` answers.
fn busy_with(what: &str) -> String {
    format!("busy with {what}; try again when it ends")
}

/// The request in `q` if it is one, its nonce was handed out and not used, and its proof is
/// good; otherwise it is refused (answered and logged).
fn proven(q: &Query, secret: &Secret, nonces: &mut VecDeque<Vec<u8>>) -> Option<StartRequest> {
    let bytes = q
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    let req: StartRequest = match serde_json::from_slice(&bytes) {
        Ok(r) => r,
        Err(e) => {
            refuse(q, format!("not a start request: {e}"));
            return None;
        }
    };
    let nonce = auth::unhex(&req.nonce).unwrap_or_default();
    let Some(i) = nonces.iter().position(|n| *n == nonce) else {
        refuse(q, "unknown or already used nonce (ask hello first)".into());
        return None;
    };
    nonces.remove(i);
    if !secret.verify(&nonce, req.job.as_bytes(), &req.proof) {
        refuse(
            q,
            "wrong secret: the orchestrator's --secret-file does not match this host's".into(),
        );
        return None;
    }
    Some(req)
}

/// Answers an orchestrator's pre-flight check: the secret is right and the host is free (`busy`:
/// the run it is busy with).
fn answer_check(q: &Query, secret: &Secret, nonces: &mut VecDeque<Vec<u8>>, busy: Option<&str>) {
    let Some(req) = proven(q, secret, nonces) else {
        return;
    };
    if req.job != super::handshake::CHECK_JOB {
        return refuse(q, "a check request proves the check text".into());
    }
    if let Some(what) = busy {
        return refuse(q, busy_with(what));
    }
    let ok = StartReply {
        ok: true,
        message: String::new(),
    };
    reply(
        q,
        serde_json::to_vec(&ok).expect("a reply always serialises"),
    );
}

/// The job of a start request whose proof and content are good; otherwise the request is
/// refused (answered and logged) and nothing is started.
fn accept(q: &Query, secret: &Secret, nonces: &mut VecDeque<Vec<u8>>) -> Option<HostJob> {
    let req = proven(q, secret, nonces)?;
    let job = serde_json::from_str::<HostJob>(&req.job)
        .map_err(|e| format!("bad job: {e}"))
        .and_then(|j| j.validate().map(|_| j).map_err(|e| format!("bad job: {e}")));
    match job {
        Ok(j) => Some(j),
        Err(m) => {
            refuse(q, m);
            None
        }
    }
}

/// Runs one accepted job to its end; whatever ends it is logged, and the host goes on.
fn run(session: &Session, q: Query, job: &HostJob, busy: &mut dyn FnMut()) {
    let ids: Vec<String> = job.robots.iter().map(|a| a.robot.to_string()).collect();
    let what = format!(
        "run {} as {} (robots {})",
        job.run,
        job.host,
        ids.join(", ")
    );
    let local = match LocalRun::start(job) {
        Ok(l) => l,
        Err(e) => {
            refuse(&q, format!("cannot start the agent processes: {e:#}"));
            return;
        }
    };
    match step_loop(session, q, job, local, busy) {
        Ok(steps) => eprintln!("formation host: {what}: finished after {steps} steps"),
        Err(e) => eprintln!("formation host: {what}: stopped: {e:#}"),
    }
}

fn step_loop(
    session: &Session,
    q: Query,
    job: &HostJob,
    mut local: LocalRun,
    busy: &mut dyn FnMut(),
) -> Result<u64> {
    let key = |w: &str| keys::run(&format!("{}/{}", job.run, job.host), w);
    let z = |what: &'static str| move |e: zenoh::Error| anyhow!("{what}: {e}");
    let states = session
        .declare_subscriber(key("states"))
        .wait()
        .map_err(z("states subscriber"))?;
    let commands = session
        .declare_publisher(key("commands"))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(z("commands publisher"))?;
    let bridge = session
        .liveliness()
        .declare_subscriber(key("bridge"))
        .history(true)
        .wait()
        .map_err(z("liveliness subscriber"))?;
    let _token = session
        .liveliness()
        .declare_token(key("host"))
        .wait()
        .map_err(z("token"))?;
    let ok = StartReply {
        ok: true,
        message: String::new(),
    };
    reply(
        &q,
        serde_json::to_vec(&ok).expect("a reply always serialises"),
    );
    // Dropping the query sends the final reply.
    drop(q);
    let pids: Vec<String> = local.pids().iter().map(ToString::to_string).collect();
    eprintln!(
        "formation host: started run {} as {} (agent processes {})",
        job.run,
        job.host,
        pids.join(", ")
    );
    let idle = Duration::from_millis(job.step_deadline_ms.saturating_mul(10).max(10_000));
    // Shorter than the bridge's deadline (3/4 of the run's), so that this host's message, which
    // names the robots, is the one reported; the margins (a quarter of the deadline each) leave
    // room for a loaded machine to deliver it.
    let deadline = Duration::from_millis(job.step_deadline_ms / 2);
    let mut next = 0u64;
    let mut last = Instant::now();
    while !stopped() {
        busy();
        let Some(sample) = states.recv_timeout(POLL).map_err(z("receive states"))? else {
            while let Ok(Some(s)) = bridge.try_recv() {
                if s.kind() == SampleKind::Delete {
                    bail!("the orchestrator's bridge went away at step {next}");
                }
            }
            if last.elapsed() > idle {
                bail!("no states for {idle:?} at step {next}");
            }
            continue;
        };
        let m = StatesMsg::decode(&sample.payload().to_bytes())?;
        if m.step != next {
            bail!("states of step {} arrived when step {next} was due", m.step);
        }
        let answer = local.step(m.step, m.last, &m.states, deadline);
        if m.last {
            answer?;
            local.finish(Duration::from_secs(5))?;
            return Ok(next);
        }
        let bytes = match answer {
            Ok(cmds) => CommandsMsg {
                step: m.step,
                commands: cmds.to_vec(),
            }
            .encode(),
            Err(e) => {
                let f = FailureMsg {
                    step: m.step,
                    message: format!("{e:#}"),
                };
                let _ = commands.put(f.encode()).wait();
                // Let the message leave before the run's token goes (they travel apart).
                std::thread::sleep(Duration::from_millis(50));
                return Err(e);
            }
        };
        commands.put(bytes).wait().map_err(z("send commands"))?;
        next += 1;
        last = Instant::now();
    }
    bail!("stopped by a signal at step {next}")
}
