//! Helpers of the multi-host tests (`tests/tests/remote*.rs`): two network namespaces joined by
//! a veth pair, `formation host` in one and `formation run --hosts` in the other, and link
//! outages between them. Needs root (CI runs as root).

use crate::{Role, Seen, assert_ok, bin_dir, log_bytes, processes_of, temp_dir, wait_until};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

/// How long any process of these tests may take.
pub const WATCHDOG: Duration = Duration::from_mins(4);

/// Two network namespaces, `a` (the orchestrator's) and `b` (the hosts'), joined by a veth
/// pair; removed (with the pair) on drop.
pub struct Net {
    /// The orchestrator's namespace.
    pub a: String,
    /// The hosts' namespace.
    pub b: String,
    /// The hosts' address, reachable only from `a`.
    pub host_ip: String,
    /// The orchestrator's address, in `a`.
    pub orch_ip: String,
}

/// Runs `ip ARGS`; panics if it fails.
pub fn ip(args: &[&str]) {
    let st = Command::new("ip").args(args).status().expect("run ip");
    assert!(st.success(), "ip {args:?} failed");
}

impl Net {
    /// Makes the two namespaces and the pair.
    #[allow(
        clippy::new_without_default,
        reason = "it makes network namespaces: not a default value"
    )]
    pub fn new() -> Self {
        static SEQ: AtomicU32 = AtomicU32::new(0);
        let seq = SEQ.fetch_add(1, Ordering::Relaxed);
        let pid = std::process::id();
        let tag = format!("{}{seq}", pid % 100_000);
        let subnet = (pid * 7 + seq) % 250 + 1;
        let net = Self {
            a: format!("fmza{tag}"),
            b: format!("fmzb{tag}"),
            host_ip: format!("10.77.{subnet}.2"),
            orch_ip: format!("10.77.{subnet}.1"),
        };
        let orch_ip = net.orch_ip.clone();
        let (va, vb) = (format!("vza{tag}"), format!("vzb{tag}"));
        ip(&["netns", "add", &net.a]);
        ip(&["netns", "add", &net.b]);
        ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb]);
        ip(&["link", "set", &va, "netns", &net.a]);
        ip(&["link", "set", &vb, "netns", &net.b]);
        for (ns, dev, addr) in [(&net.a, &va, &orch_ip), (&net.b, &vb, &net.host_ip)] {
            ip(&["-n", ns, "addr", "add", &format!("{addr}/24"), "dev", dev]);
            ip(&["-n", ns, "link", "set", dev, "up"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
        }
        net
    }

    /// `formation ARGS` inside namespace `ns`.
    pub fn formation(ns: &str, args: &[&str]) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns])
            .arg(bin_dir().join("formation"))
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"));
        c
    }

    /// The zenoh endpoint of `port` on the hosts' side.
    pub fn endpoint(&self, port: u16) -> String {
        format!("tcp/{}:{port}", self.host_ip)
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        for ns in [&self.a, &self.b] {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

/// A `formation host` in namespace `b`, killed on drop; its stderr goes to a file.
pub struct Host {
    /// The `formation host` process.
    pub child: Child,
    /// Its stderr.
    pub log: PathBuf,
}

impl Host {
    /// Starts it and waits until it listens.
    pub fn start(net: &Net, port: u16, secret: &Path, dir: &Path) -> Self {
        let log = dir.join(format!("host-{port}.log"));
        let child = Net::formation(
            &net.b,
            &["host", "--listen", &net.endpoint(port), "--secret-file"],
        )
        .arg(secret)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("start formation host");
        let h = Self { child, log };
        wait_until("formation host listening", WATCHDOG, || {
            h.said("listening on")
        });
        h
    }

    /// Whether its stderr holds `what`.
    pub fn said(&self, what: &str) -> bool {
        std::fs::read_to_string(&self.log).is_ok_and(|s| s.contains(what))
    }

    /// Its stderr so far.
    pub fn text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Whether it still runs.
    pub fn alive(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }

    /// Its pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits until the host has started its `nth` run (counting from 1) and returns what that
    /// run has on the host: its agent processes and their shared memory (both checked to exist).
    pub fn nth_run(&self, nth: usize) -> Seen {
        wait_until("a run on the host", WATCHDOG, || {
            self.text().matches("started run").count() == nth
        });
        wait_until("the host's agent processes", WATCHDOG, || {
            !processes_of(self.pid(), Role::Agent).is_empty()
        });
        Seen::now(self.pid())
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A test's network, folder and secret, with one `formation host` on port 7447 of namespace `b`.
pub struct OneHost {
    /// The namespaces.
    pub net: Net,
    /// The test's folder.
    pub dir: tempfile::TempDir,
    /// The secret file.
    pub secret: PathBuf,
    /// The host's endpoint.
    pub endpoint: String,
}

impl OneHost {
    /// The network, folder and secret of the test `tag`.
    pub fn new(tag: &str) -> Self {
        let net = Net::new();
        let dir = temp_dir(tag);
        let secret = secret_file(dir.path(), "secret", "the-right-secret-0123456789\n");
        let endpoint = net.endpoint(7447);
        Self {
            net,
            dir,
            secret,
            endpoint,
        }
    }

    /// Starts the host (dropped, it is killed: before the network goes).
    pub fn host(&self) -> Host {
        Host::start(&self.net, 7447, &self.secret, self.dir.path())
    }

    /// `formation run` options of a long paper-line with both followers on the host.
    pub fn args(&self) -> Vec<&str> {
        self.args_for("600")
    }

    /// The same for a paper-line of `secs` simulated seconds.
    pub fn args_for<'a>(&'a self, secs: &'a str) -> Vec<&'a str> {
        vec![
            "--secret-file",
            self.secret.to_str().unwrap(),
            "--hosts",
            &self.endpoint,
            "--place",
            "host1=1-2",
            "--duration",
            secs,
        ]
    }
}

/// Writes `text` as the secret file `dir/name`.
pub fn secret_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A prefix of this test process and `tag`.
pub fn prefix(tag: &str) -> String {
    format!("remote_{}_{tag}_", std::process::id())
}

/// Starts `formation run SCEN ... --iox-prefix P EXTRA` in namespace `a`.
pub fn start_run(net: &Net, scen: &str, out: &Path, tag: &str, extra: &[&str]) -> Child {
    let out = out.to_str().unwrap();
    let p = prefix(tag);
    let mut args = vec![
        "run",
        scen,
        "--quiet",
        "--no-plots",
        "--out",
        out,
        "--iox-prefix",
        &p,
    ];
    args.extend_from_slice(extra);
    Net::formation(&net.a, &args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start formation run")
}

/// The log bytes of `scen` run in-process into `out`.
pub fn in_process(scen: &str, out: &Path, extra: &[&str]) -> Vec<u8> {
    let mut args = vec![
        "run",
        scen,
        "--quiet",
        "--no-plots",
        "--in-process",
        "--out",
    ];
    args.push(out.to_str().unwrap());
    args.extend_from_slice(extra);
    assert_ok(&crate::run(&args, WATCHDOG));
    log_bytes(out)
}

/// A finished process's stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Files of the iceoryx2 prefix `p` left in /dev/shm or /tmp/iceoryx2 (any level).
pub fn files_with_prefix(p: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut todo = vec![PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                todo.push(e.path());
            } else if e.file_name().to_string_lossy().starts_with(p) {
                out.push(e.path());
            }
        }
    }
    out
}

impl Net {
    /// Starts (`true`) or ends an outage of the link: blackhole routes both ways, so that
    /// packets vanish without an error to either side, as over a cut cable or a dead switch.
    pub fn outage(&self, on: bool) {
        let verb = if on { "add" } else { "del" };
        for (ns, to) in [(&self.a, &self.host_ip), (&self.b, &self.orch_ip)] {
            ip(&["-n", ns, "route", verb, "blackhole", &format!("{to}/32")]);
        }
    }
}
