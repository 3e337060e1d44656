//! The WebSocket server and the thread that publishes the latest step at the display rate.

use super::Address;
use crate::record::foxglove::{Channels, SceneInfo};
use crate::record::log::LogHeader;
use crate::record::snapshot::Snapshot;
use foxglove::{Context, WebSocketServer, WebSocketServerHandle};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long the server stays up after the last frame while a client is connected, so that the
/// frames in its queue reach it.
const LINGER: Duration = Duration::from_millis(300);
/// Frames of every channel the server queues per client before it drops the oldest.
const BACKLOG_FRAMES: usize = 8;

/// Errors of starting a live view.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// The address could not be listened on (in use, not this machine's, unknown host).
    #[error("--foxglove {addr}: cannot listen there: {source}")]
    Bind {
        /// The address asked for.
        addr: String,
        /// What the server said.
        source: foxglove::FoxgloveError,
    },
}

/// A Foxglove WebSocket server with every channel of a run advertised.
pub struct LiveView {
    /// Keeps the channels and the server bound together.
    _ctx: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    channels: Arc<Channels>,
    snapshot: Arc<Snapshot>,
    publisher: Option<(Arc<AtomicBool>, JoinHandle<()>)>,
    url: String,
}

impl LiveView {
    /// Listens on `addr` and advertises the channels of a run with `header`'s robots.
    pub fn bind(addr: &Address, header: &LogHeader, info: SceneInfo) -> Result<Self, ViewError> {
        let ctx = Context::new();
        let channels = Arc::new(Channels::new(&ctx, header, info));
        let per_step = 3 + 3 * header.parents.len();
        let server = WebSocketServer::new()
            .name(format!("formation {}", header.scenario))
            .context(&ctx)
            .bind(addr.host.clone(), addr.port)
            .message_backlog_size((BACKLOG_FRAMES * per_step).max(1024))
            .start_blocking()
            .map_err(|source| ViewError::Bind {
                addr: format!("{}:{}", addr.host, addr.port),
                source,
            })?;
        let host = if addr.host.contains(':') {
            format!("[{}]", addr.host)
        } else {
            addr.host.clone()
        };
        let url = format!("ws://{host}:{}", server.port());
        Ok(Self {
            _ctx: ctx,
            server: Some(server),
            channels,
            snapshot: Arc::new(Snapshot::new(&url)),
            publisher: None,
            url,
        })
    }

    /// The URL a client connects to (`ws://HOST:PORT`, the port the system picked for 0).
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The channels, for a caller that logs steps itself (replay).
    pub fn channels(&self) -> &Channels {
        &self.channels
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server
            .as_ref()
            .map_or(0, WebSocketServerHandle::client_count)
    }

    /// The mailbox the log writer offers its records to.
    pub fn snapshot(&self) -> Arc<Snapshot> {
        Arc::clone(&self.snapshot)
    }

    /// Starts the thread that asks the [`Snapshot`] for a step `rate_hz` times a second of
    /// wall time and logs what it gets.
    pub fn publish_snapshots(&mut self, rate_hz: f64) {
        let stop = Arc::new(AtomicBool::new(false));
        let (s, snap, ch) = (
            Arc::clone(&stop),
            Arc::clone(&self.snapshot),
            Arc::clone(&self.channels),
        );
        let period = Duration::from_secs_f64(1.0 / rate_hz);
        let handle = std::thread::Builder::new()
            .name("foxglove".into())
            .spawn(move || publish(&snap, &ch, period, &s))
            .expect("spawn the foxglove publisher");
        self.publisher = Some((stop, handle));
    }

    /// Publishes what is left (the last step), lets connected clients receive it, and stops.
    pub fn finish(mut self) {
        if let Some((stop, handle)) = self.publisher.take() {
            stop.store(true, Ordering::Release);
            let _ = handle.join();
        }
        if self.clients() > 0 {
            std::thread::sleep(LINGER);
        }
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
    }
}

/// The publisher's loop: ask, wait a period, log the step the writer left; once stopped, log
/// the last one.
fn publish(snap: &Snapshot, channels: &Channels, period: Duration, stop: &AtomicBool) {
    let mut next = Instant::now();
    loop {
        snap.request();
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
        let stopping = stop.load(Ordering::Acquire);
        if let Some(rec) = snap.take() {
            channels.log(&rec, true);
        }
        if stopping {
            return;
        }
    }
}
