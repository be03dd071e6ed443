//! The multi-process harness: a coordinator and N agents as child processes of the test, on a
//! free loopback port, each with its log in a temporary directory; readiness waited for with
//! timeouts; every process killed when the harness is dropped.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use serde_json::Value;
use vigna_cli::link_relay::LinkRelay;
use vigna_cli::supervisor::{ChildGroup, free_port};

pub const VIGNA: &str = env!("CARGO_BIN_EXE_vigna");
/// `vigna-agent`, the deployments' alias of `vigna agent` (the harness starts agents as
/// `vigna agent`; a few tests use the alias so that it stays working).
pub const AGENT: &str = env!("CARGO_BIN_EXE_vigna-agent");

/// The default fleet of the case study: 1 fixed-wing, 2 UGVs, 2 quadrotors.
pub const DEFAULT_FLEET: [(&str, &str); 5] = [
    ("uav-1", "fixed-wing"),
    ("ugv-1", "ugv4ws"),
    ("ugv-2", "ugv4ws"),
    ("quad-1", "quadrotor"),
    ("quad-2", "quadrotor"),
];

pub struct Harness {
    pub group: ChildGroup,
    pub endpoint: String,
    pub fleet: String,
    pub dir: tempfile::TempDir,
    pub lease_ms: u64,
    /// Where agents connect, when not straight to the coordinator (a link a test can cut).
    pub agent_connect: Option<String>,
    /// How the coordinator was started, to start it again on the same ledger.
    coordinator_args: Vec<String>,
}

/// Runs `vigna demo` listening on `listen` with its output in `out` (`extra` before the common
/// flags: a 600 s mission timeout, no dashboard) and checks it succeeded. Returns its stdout.
pub fn run_demo(out: &std::path::Path, listen: &str, extra: &[&str]) -> String {
    let out_dir = out.display().to_string();
    let mut args = vec!["demo"];
    args.extend_from_slice(extra);
    args.extend([
        "--listen",
        listen,
        "--out",
        &out_dir,
        "--timeout-s",
        "600",
        "--http",
        "off",
    ]);
    let done = run_with_timeout(Command::new(VIGNA).args(&args), Duration::from_secs(700));
    let stdout = String::from_utf8_lossy(&done.stdout).into_owned();
    assert!(
        done.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&done.stderr)
    );
    stdout
}

/// Runs a command to completion with a time limit; the child is killed past it.
pub fn run_with_timeout(cmd: &mut Command, limit: Duration) -> Output {
    let mut child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    let deadline = Instant::now() + limit;
    loop {
        if child.try_wait().expect("try_wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!(
                "{cmd:?} did not finish within {limit:?}; stderr: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

pub fn fleet_toml(fleet: &str, vehicles: &[(&str, &str)], lease_ms: u64) -> String {
    fleet_toml_with_map(fleet, vehicles, lease_ms, 0.0)
}

/// A fleet file whose map-build phase runs on a simulated cloud of `density` points per m²
/// (0 skips it, which keeps the timing tests free of a CPU-heavy phase).
pub fn fleet_toml_with_map(
    fleet: &str,
    vehicles: &[(&str, &str)],
    lease_ms: u64,
    density: f64,
) -> String {
    let mut s = format!(
        "fleet = \"{fleet}\"\nwait_for_fleet_s = 30.0\nstatus_rate_hz = 5.0\nlease_ms = {lease_ms}\nmap_density_per_m2 = {density:?}\n"
    );
    for (id, kind) in vehicles {
        s.push_str(&format!(
            "\n[[vehicle]]\nid = \"{id}\"\nkind = \"{kind}\"\n"
        ));
    }
    s
}

impl Harness {
    /// Starts a coordinator for `vehicles` and waits until it answers status queries.
    pub fn coordinator(vehicles: &[(&str, &str)]) -> Self {
        Self::coordinator_for("test", vehicles)
    }

    /// The same for a fleet of another name.
    pub fn coordinator_for(fleet: &str, vehicles: &[(&str, &str)]) -> Self {
        Self::coordinator_with(fleet, vehicles, 0.0)
    }

    /// A coordinator whose map-build phase runs on a simulated cloud of `density` points per m².
    pub fn coordinator_with(fleet: &str, vehicles: &[(&str, &str)], density: f64) -> Self {
        Self::coordinator_http(fleet, vehicles, density, None)
    }

    /// The same with the dashboard on `http` (`None`: off).
    pub fn coordinator_http(
        fleet: &str,
        vehicles: &[(&str, &str)],
        density: f64,
        http: Option<u16>,
    ) -> Self {
        let dir = tempfile::tempdir().expect("tempdir");
        let endpoint = format!("tcp/127.0.0.1:{}", free_port().expect("free port"));
        let lease_ms = 2000;
        let fleet_file = dir.path().join("fleet.toml");
        std::fs::write(
            &fleet_file,
            fleet_toml_with_map(fleet, vehicles, lease_ms, density),
        )
        .expect("write fleet");
        let mut h = Harness {
            group: ChildGroup::new(),
            endpoint,
            fleet: fleet.into(),
            dir,
            lease_ms,
            agent_connect: None,
            coordinator_args: vec![],
        };
        // A port found free may be taken by another process before the coordinator binds it:
        // on "address in use" the coordinator exits at once, and it is started again elsewhere.
        for attempt in 1..=3 {
            let args = vec![
                "coordinator".to_string(),
                "--listen".into(),
                h.endpoint.clone(),
                "--fleet-file".into(),
                fleet_file.display().to_string(),
                "--http".into(),
                http.map_or("off".into(), |p| format!("127.0.0.1:{p}")),
                "--ledger".into(),
                h.ledger().display().to_string(),
            ];
            let logs = h.logs();
            h.group
                .spawn("coordinator", Path::new(VIGNA), &args, &logs)
                .expect("start coordinator");
            h.coordinator_args = args;
            if h.wait_for_coordinator(Duration::from_secs(20)) || attempt == 3 {
                break;
            }
            h.endpoint = format!("tcp/127.0.0.1:{}", free_port().expect("free port"));
        }
        h.wait_until("the coordinator answers", Duration::from_secs(5), |_| true);
        h
    }

    /// Waits until the coordinator answers (true), or until it exits because its zenoh port was
    /// taken (false). Any other exit is left for the caller's wait to report with the logs.
    fn wait_for_coordinator(&mut self, limit: Duration) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if self.status().is_some() {
                return true;
            }
            let proc = self
                .group
                .get_mut("coordinator")
                .expect("coordinator started");
            if proc.exited().is_some() {
                let log = std::fs::read_to_string(self.logs().join("coordinator.log"))
                    .unwrap_or_default();
                return !log.contains("Address already in use");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        true
    }

    /// Starts the coordinator and every vehicle's agent, and waits for all of them online.
    pub fn fleet(vehicles: &[(&str, &str)]) -> Self {
        Self::fleet_with(vehicles, 0.0, &[])
    }

    /// [`Harness::fleet`] with a map-build density and extra agent arguments.
    pub fn fleet_with(vehicles: &[(&str, &str)], density: f64, agent_args: &[&str]) -> Self {
        Self::fleet_http(vehicles, density, agent_args, None)
    }

    /// [`Harness::fleet_with`] with the dashboard on `http`.
    pub fn fleet_http(
        vehicles: &[(&str, &str)],
        density: f64,
        agent_args: &[&str],
        http: Option<u16>,
    ) -> Self {
        let mut h = Self::coordinator_http("test", vehicles, density, http);
        h.start_fleet_agents(vehicles, agent_args);
        h
    }

    /// [`Harness::fleet_with`] with the agents connected through a [`LinkRelay`] the
    /// test can cut.
    pub fn fleet_via_proxy(
        vehicles: &[(&str, &str)],
        density: f64,
        agent_args: &[&str],
    ) -> (Self, LinkRelay) {
        let mut h = Self::coordinator_http("test", vehicles, density, None);
        let port: u16 = h
            .endpoint
            .rsplit(':')
            .next()
            .and_then(|p| p.parse().ok())
            .expect("the coordinator's port");
        let link = LinkRelay::start(port).expect("start the link relay");
        h.agent_connect = Some(link.endpoint());
        h.start_fleet_agents(vehicles, agent_args);
        (h, link)
    }

    /// Starts every vehicle's agent and waits for all of them online.
    pub fn start_fleet_agents(&mut self, vehicles: &[(&str, &str)], agent_args: &[&str]) {
        self.start_fleet_agents_each(vehicles, |_| {
            agent_args.iter().map(|a| a.to_string()).collect()
        });
    }

    /// [`Harness::start_fleet_agents`] with each agent's arguments from `args_of(id)`.
    pub fn start_fleet_agents_each(
        &mut self,
        vehicles: &[(&str, &str)],
        args_of: impl Fn(&str) -> Vec<String>,
    ) {
        let h = self;
        for (slot, (id, kind)) in vehicles.iter().enumerate() {
            let args = args_of(id);
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            h.start_agent_with(id, kind, slot, &args);
        }
        let ids: Vec<String> = vehicles.iter().map(|(id, _)| id.to_string()).collect();
        h.wait_until(
            "every agent online with a fresh status",
            Duration::from_secs(20),
            |s| {
                ids.iter()
                    .all(|id| agent(s, id).is_some_and(|a| a["online"] == true && fresh(a, 1500)))
            },
        );
    }

    /// Starts the coordinator again, as it was started (same endpoint, same ledger), after it was
    /// killed; its earlier log is kept as `coordinator-N.log`.
    pub fn restart_coordinator(&mut self) {
        let logs = self.logs();
        for n in 1.. {
            let kept = logs.join(format!("coordinator-{n}.log"));
            if !kept.exists() {
                let _ = std::fs::rename(logs.join("coordinator.log"), kept);
                break;
            }
        }
        let args = self.coordinator_args.clone();
        self.group
            .spawn("coordinator", Path::new(VIGNA), &args, &logs)
            .expect("restart coordinator");
    }

    /// Stops the coordinator (SIGTERM, then SIGKILL after 10 s) so its ledger can be read.
    pub fn stop_coordinator(&mut self) {
        let p = self.group.get_mut("coordinator").expect("coordinator");
        let _ = p.signal(nix::sys::signal::Signal::SIGTERM);
        let t0 = Instant::now();
        while p.exited().is_none() {
            if t0.elapsed() > Duration::from_secs(10) {
                let _ = p.signal(nix::sys::signal::Signal::SIGKILL);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// `vigna ledger show --json` on the coordinator's ledger (stop the coordinator first).
    pub fn ledger_report(&self) -> Value {
        let out = run_with_timeout(
            Command::new(VIGNA).args([
                "ledger",
                "show",
                "--json",
                &self.ledger().display().to_string(),
            ]),
            Duration::from_secs(30),
        );
        assert!(
            out.status.success(),
            "vigna ledger show failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("ledger JSON")
    }

    /// The coordinator's ledger file (kept across a restart of the coordinator).
    pub fn ledger(&self) -> PathBuf {
        self.dir.path().join("ledger.redb")
    }

    pub fn logs(&self) -> PathBuf {
        self.dir.path().join("logs")
    }

    pub fn start_agent(&mut self, id: &str, kind: &str, slot: usize) {
        self.start_agent_with(id, kind, slot, &[]);
    }

    pub fn start_agent_with(&mut self, id: &str, kind: &str, slot: usize, extra: &[&str]) {
        let args: Vec<String> = [
            "agent",
            "--kind",
            kind,
            "--id",
            id,
            "--fleet",
            &self.fleet,
            "--connect",
            self.agent_connect.as_ref().unwrap_or(&self.endpoint),
            "--rate",
            "5",
            "--lease-ms",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([
            self.lease_ms.to_string(),
            "--cache-dir".into(),
            self.dir.path().join("cache").display().to_string(),
            "--slot".into(),
            slot.to_string(),
        ])
        .chain(extra.iter().map(|s| s.to_string()))
        .collect();
        let logs = self.logs();
        self.group
            .spawn(id, Path::new(VIGNA), &args, &logs)
            .expect("start agent");
    }

    /// `vigna status --json` against this harness's coordinator; `None` when it fails.
    pub fn status(&self) -> Option<Value> {
        let out = run_with_timeout(
            Command::new(VIGNA).args([
                "status",
                "--json",
                "--connect",
                &self.endpoint,
                "--fleet",
                &self.fleet,
                "--timeout-ms",
                "1000",
            ]),
            Duration::from_secs(10),
        );
        if !out.status.success() {
            return None;
        }
        serde_json::from_slice(&out.stdout).ok()
    }

    /// Polls the status until `pred` holds; panics with the last status and the logs' tails
    /// after `limit`. Returns the status and how long it took.
    pub fn wait_until(
        &self,
        what: &str,
        limit: Duration,
        pred: impl Fn(&Value) -> bool,
    ) -> (Value, Duration) {
        let t0 = Instant::now();
        let mut last = None;
        while t0.elapsed() < limit {
            if let Some(s) = self.status() {
                if pred(&s) {
                    return (s, t0.elapsed());
                }
                last = Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!(
            "timed out after {limit:?} waiting until {what}; last status: {last:#?}\n{}",
            self.log_tails()
        );
    }

    pub fn log_tails(&self) -> String {
        log_tails_in(&self.logs())
    }
}

/// A plain zenoh client session on `endpoint`, for tests that put or listen on keys themselves.
pub async fn client_session(endpoint: &str) -> zenoh::Session {
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", r#""client""#).unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    config
        .insert_json5("connect/endpoints", &format!(r#"["{endpoint}"]"#))
        .unwrap();
    zenoh::open(config).await.unwrap()
}

/// The entry of agent `id` in a status JSON.
/// The texts of the alerts in a fleet status.
pub fn alert_texts(status: &Value) -> Vec<&str> {
    status["alerts"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|a| a["text"].as_str())
        .collect()
}

pub fn agent<'a>(status: &'a Value, id: &str) -> Option<&'a Value> {
    status["agents"]
        .as_array()?
        .iter()
        .find(|a| a["agent"] == id)
}

/// Whether an agent entry's last status is younger than `max_ms`.
pub fn fresh(entry: &Value, max_ms: u64) -> bool {
    entry["age_ms"].as_u64().is_some_and(|age| age <= max_ms)
}

/// The last 15 lines of every log in `dir`, each under its path: what a failed test prints.
pub fn log_tails_in(dir: &std::path::Path) -> String {
    let mut out = String::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let text = std::fs::read_to_string(e.path()).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(15).collect();
            out.push_str(&format!("--- {}\n", e.path().display()));
            for l in tail.iter().rev() {
                out.push_str(l);
                out.push('\n');
            }
        }
    }
    out
}
