//! Watching a run in Foxglove (or Lichtblick): the official SDK's WebSocket server serves the
//! channels of [`crate::record::foxglove`] while a run goes (`formation run --foxglove`) or a
//! finished run is replayed (`formation replay`).
//!
//! The server never touches the stepping path: the log writer offers the records it has written
//! to a [`Snapshot`], which the publisher thread of [`LiveView`] asks for at the display rate
//! (`--foxglove-rate`, wall time) and logs at its simulated time. A slow or silent client only
//! loses frames in the server's backlog (the oldest are dropped); the log is the same bytes with
//! or without one.
//!
//! `server` binds the address and publishes, `replay` paces a finished log. Imports `record`,
//! `run` (signals), `scenario` and `spec`; imported by `cli` only.

mod replay;
mod server;

pub use replay::{ReplayArgs, Replayed, main, replay};
pub use server::{LiveView, ViewError};

use crate::record::foxglove::SceneInfo;

/// The address `--foxglove` serves on without a value.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";
/// Frames per second of wall time the view sends by default.
pub const DEFAULT_RATE_HZ: f64 = 30.0;

/// Where to serve a live view: a host name or IP address and a port (0: any free port).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Address {
    /// Host name or IP address (without brackets for IPv6).
    pub host: String,
    /// TCP port; 0 lets the system pick a free one.
    pub port: u16,
}

/// Parses `HOST:PORT` (`[::1]:8765` for IPv6).
pub fn parse_address(s: &str) -> Result<Address, String> {
    let bad = || {
        format!(
            "{s:?} is not HOST:PORT (e.g. {DEFAULT_ADDRESS}, 0.0.0.0:8765, or port 0 for any \
             free port); give the scenario before --foxglove"
        )
    };
    let (host, port) = s.rsplit_once(':').ok_or_else(bad)?;
    let host = host
        .strip_prefix('[')
        .and_then(|h| h.strip_suffix(']'))
        .unwrap_or(host);
    let port = port.parse::<u16>().map_err(|_| bad())?;
    if host.is_empty() || host.contains(char::is_whitespace) || host.contains('/') {
        return Err(bad());
    }
    Ok(Address {
        host: host.to_string(),
        port,
    })
}

/// A display rate: a finite number of frames per second above 0, at most 1000.
fn parse_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(f) if f.is_finite() && f > 0.0 && f <= 1000.0 => Ok(f),
        _ => Err(format!(
            "{s:?} is not a display rate: frames per second of wall time, above 0 and at most 1000"
        )),
    }
}

/// `--foxglove [HOST:PORT]` and `--foxglove-rate HZ` of `formation run` and `formation replay`.
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct FoxgloveArgs {
    /// Serve the run live to Foxglove (or Lichtblick) over WebSocket on HOST:PORT [default:
    /// 127.0.0.1:8765; port 0 picks a free one]. The URL is printed (and, multi-process, written
    /// to ipc.json); in Foxglove: Open connection, Foxglove WebSocket, that URL. Channels and the
    /// layout file: docs/foxglove.md. A client never slows the run or changes its log.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1,
          default_missing_value = DEFAULT_ADDRESS, value_parser = parse_address)]
    pub foxglove: Option<Address>,
    /// Frames per second of wall time the live view sends.
    #[arg(long, value_name = "HZ", default_value_t = DEFAULT_RATE_HZ, value_parser = parse_rate)]
    pub foxglove_rate: f64,
}

impl Default for FoxgloveArgs {
    fn default() -> Self {
        Self {
            foxglove: None,
            foxglove_rate: DEFAULT_RATE_HZ,
        }
    }
}

/// Starts the live view of a run of `loaded` (logging every `log_every`-th step) when
/// `--foxglove` asks for one: binds (an address in use is an error before the run starts),
/// prints the URL and starts publishing.
pub fn for_run(
    args: &FoxgloveArgs,
    loaded: &crate::scenario::Loaded,
    log_every: u64,
) -> Result<Option<LiveView>, ViewError> {
    let Some(addr) = &args.foxglove else {
        return Ok(None);
    };
    let header = crate::run::log_header(&loaded.spec, log_every);
    let mut view = LiveView::bind(addr, &header, SceneInfo::of(&loaded.spec))?;
    eprintln!(
        "foxglove: serving the run on {} (Foxglove: Open connection, Foxglove WebSocket; \
         layout: docs/foxglove-layout.json)",
        view.url()
    );
    view.publish_snapshots(args.foxglove_rate);
    Ok(Some(view))
}

#[cfg(test)]
mod tests {
    use super::{Address, parse_address, parse_rate};

    #[test]
    fn addresses_are_host_and_port() {
        let a = |h: &str, p| {
            Ok(Address {
                host: h.into(),
                port: p,
            })
        };
        assert_eq!(parse_address("127.0.0.1:8765"), a("127.0.0.1", 8765));
        assert_eq!(parse_address("localhost:0"), a("localhost", 0));
        assert_eq!(parse_address("[::1]:9000"), a("::1", 9000));
        for bad in [
            "8765",
            "paper-line",
            ":8765",
            "host:",
            "host:70000",
            "a b:1",
            "h:-1",
        ] {
            assert!(parse_address(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn rates_are_positive_and_bounded() {
        assert_eq!(parse_rate("30"), Ok(30.0));
        for bad in ["0", "-1", "nan", "inf", "5000", "x"] {
            assert!(parse_rate(bad).is_err(), "{bad}");
        }
    }
}
