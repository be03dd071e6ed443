//! Three machines in a line for the topology tests: the ground station, a field gateway and
//! the vehicles. Each is a network namespace of its own, joined to the next by a veth pair
//! (ground ↔ gateway, gateway ↔ vehicles: the vehicles reach the ground only through the
//! gateway's router), when the test can make them (root, iproute2); otherwise every machine is
//! this host's loopback and only the ports differ. Which one ran is printed. The namespaces'
//! addresses exist only inside them: nothing can leave the host. Processes are started inside
//! their machine with `ip netns exec` (which execs, so the process id is the program's), are
//! killed when the topology drops, and the namespaces are deleted after them.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use serde_json::Value;
use vigna_cli::supervisor::{ChildGroup, free_port};

use super::{VIGNA, run_with_timeout};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Machine {
    Ground,
    Gateway,
    Vehicles,
}

const MACHINES: [Machine; 3] = [Machine::Ground, Machine::Gateway, Machine::Vehicles];

impl Machine {
    fn index(self) -> usize {
        match self {
            Machine::Ground => 0,
            Machine::Gateway => 1,
            Machine::Vehicles => 2,
        }
    }
}

/// How the machines were made.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Kind {
    /// One network namespace per machine, these names.
    Namespaces([String; 3]),
    /// All on this host's loopback; why namespaces could not be made.
    Loopback(String),
}

pub struct Topology {
    /// First field: its processes are killed before the namespaces go.
    pub group: ChildGroup,
    pub kind: Kind,
    pub dir: tempfile::TempDir,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// The addresses of the two links: ground ↔ gateway is 10.213.0.0/30, gateway ↔ vehicles
/// 10.213.0.4/30. They exist only inside the test's own namespaces.
const GROUND_GW: (&str, &str) = ("10.213.0.1", "10.213.0.2");
const GW_VEHICLES: (&str, &str) = ("10.213.0.5", "10.213.0.6");

fn make_namespaces(tag: &str) -> Result<[String; 3], String> {
    let pid = std::process::id();
    let names = MACHINES.map(|m| format!("vigna-{tag}-{pid}-{}", m.index()));
    let made = (|| {
        for n in &names {
            ip(&["netns", "add", n])?;
            ip(&["-n", n, "link", "set", "lo", "up"])?;
        }
        // interface names are at most 15 characters: v, the pid, the topology's number
        static MADE: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = MADE.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let short = format!("{:x}{n}", pid & 0xff_ffff);
        for (i, (a, b), (addr_a, addr_b)) in [
            (0usize, (0usize, 1usize), GROUND_GW),
            (1, (1, 2), GW_VEHICLES),
        ] {
            let (va, vb) = (format!("v{short}{i}a"), format!("v{short}{i}b"));
            ip(&[
                "link", "add", &va, "netns", &names[a], "type", "veth", "peer", "name", &vb,
                "netns", &names[b],
            ])?;
            ip(&[
                "-n",
                &names[a],
                "addr",
                "add",
                &format!("{addr_a}/30"),
                "dev",
                &va,
            ])?;
            ip(&[
                "-n",
                &names[b],
                "addr",
                "add",
                &format!("{addr_b}/30"),
                "dev",
                &vb,
            ])?;
            ip(&["-n", &names[a], "link", "set", &va, "up"])?;
            ip(&["-n", &names[b], "link", "set", &vb, "up"])?;
        }
        Ok(())
    })();
    match made {
        Ok(()) => Ok(names),
        Err(e) => {
            for n in &names {
                let _ = ip(&["netns", "del", n]);
            }
            Err(e)
        }
    }
}

impl Topology {
    /// Namespaces when they can be made, else loopback; says which on stderr (the test's
    /// output), and `VIGNA_TOPOLOGY=loopback` asks for loopback.
    pub fn new(tag: &str) -> Self {
        let kind = if std::env::var("VIGNA_TOPOLOGY").as_deref() == Ok("loopback") {
            Kind::Loopback("VIGNA_TOPOLOGY=loopback".into())
        } else {
            match make_namespaces(tag) {
                Ok(names) => Kind::Namespaces(names),
                Err(e) => Kind::Loopback(e),
            }
        };
        match &kind {
            Kind::Namespaces(n) => eprintln!(
                "topology {tag}: network namespaces {} (ground), {} (gateway), {} (vehicles), veth pairs ground-gateway {}/{}, gateway-vehicles {}/{}",
                n[0], n[1], n[2], GROUND_GW.0, GROUND_GW.1, GW_VEHICLES.0, GW_VEHICLES.1
            ),
            Kind::Loopback(why) => eprintln!(
                "topology {tag}: LOOPBACK PORTS on 127.0.0.1 (no network namespaces: {why})"
            ),
        }
        Topology {
            group: ChildGroup::new(),
            kind,
            dir: tempfile::tempdir().expect("tempdir"),
        }
    }

    /// Every machine on this host's loopback, distinct ports (for a test whose own process
    /// must reach the processes it starts).
    pub fn new_loopback(tag: &str) -> Self {
        eprintln!(
            "topology {tag}: LOOPBACK PORTS on 127.0.0.1 (chosen: the test's own sessions take part)"
        );
        Topology {
            group: ChildGroup::new(),
            kind: Kind::Loopback("chosen by the test".into()),
            dir: tempfile::tempdir().expect("tempdir"),
        }
    }

    pub fn namespaces(&self) -> bool {
        matches!(self.kind, Kind::Namespaces(_))
    }

    /// The address at which `m` is reached from `from` (the same machine: loopback).
    pub fn addr(&self, m: Machine, from: Machine) -> &'static str {
        if !self.namespaces() || m == from {
            return "127.0.0.1";
        }
        match (m, from) {
            (Machine::Ground, _) => GROUND_GW.0,
            (Machine::Gateway, Machine::Ground) => GROUND_GW.1,
            (Machine::Gateway, _) => GW_VEHICLES.0,
            (Machine::Vehicles, _) => GW_VEHICLES.1,
        }
    }

    /// The endpoints a router on `m` listens on so that its own machine and its neighbours
    /// reach it.
    pub fn listen_endpoints(&self, m: Machine, port: u16) -> Vec<String> {
        let mut out = vec![format!("tcp/127.0.0.1:{port}")];
        if self.namespaces() {
            for from in MACHINES {
                let a = self.addr(m, from);
                let neighbour = (m.index() as i32 - from.index() as i32).abs() == 1;
                if neighbour && !out.iter().any(|e| e.contains(a)) {
                    out.push(format!("tcp/{a}:{port}"));
                }
            }
        }
        out
    }

    pub fn port(&self) -> u16 {
        free_port().expect("free port")
    }

    pub fn logs(&self) -> PathBuf {
        self.dir.path().join("logs")
    }

    /// The program and leading arguments that run `vigna` on `m`.
    fn on(&self, m: Machine) -> (PathBuf, Vec<String>) {
        match &self.kind {
            Kind::Namespaces(n) => (
                PathBuf::from("ip"),
                vec![
                    "netns".into(),
                    "exec".into(),
                    n[m.index()].clone(),
                    VIGNA.into(),
                ],
            ),
            Kind::Loopback(_) => (PathBuf::from(VIGNA), vec![]),
        }
    }

    /// Starts `vigna ARGS` on `m` as `name`, its log in the topology's log folder.
    pub fn spawn(&mut self, name: &str, m: Machine, args: &[String]) {
        let (program, mut full) = self.on(m);
        full.extend(args.iter().cloned());
        let logs = self.logs();
        self.group
            .spawn(name, &program, &full, &logs)
            .expect("start a process");
    }

    /// `vigna router` on `m` as `name`, listening on `port`, connecting to `connect`, with
    /// `extra` arguments; waits for its "router ready" line.
    pub fn router(
        &mut self,
        name: &str,
        m: Machine,
        port: u16,
        connect: &[String],
        extra: &[&str],
    ) {
        let mut args = vec!["router".to_string()];
        for e in self.listen_endpoints(m, port) {
            args.extend(["--listen".into(), e]);
        }
        for c in connect {
            args.extend(["--connect".into(), c.clone()]);
        }
        args.extend(extra.iter().map(|s| s.to_string()));
        self.spawn(name, m, &args);
        self.wait_log(name, "router ready", Duration::from_secs(20));
    }

    /// Waits until `name`'s log holds `text`; panics with the logs past `limit`.
    pub fn wait_log(&mut self, name: &str, text: &str, limit: Duration) {
        let t0 = Instant::now();
        let log = self.logs().join(format!("{name}.log"));
        while t0.elapsed() < limit {
            if std::fs::read_to_string(&log).is_ok_and(|l| l.contains(text)) {
                return;
            }
            if let Some(p) = self.group.get_mut(name)
                && let Some(st) = p.exited()
            {
                panic!("{name} exited ({st}) before {text:?}\n{}", self.log_tails());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!(
            "{name} did not log {text:?} within {limit:?}\n{}",
            self.log_tails()
        );
    }

    /// Runs `vigna ARGS` on `m` to completion (30 s at most).
    pub fn run(&self, m: Machine, args: &[&str]) -> Output {
        let (program, mut full) = self.on(m);
        full.extend(args.iter().map(|s| s.to_string()));
        run_with_timeout(Command::new(program).args(&full), Duration::from_secs(30))
    }

    /// `vigna status --json` of `fleet` from `m` through `endpoint` (`extra`: e.g. a zenoh
    /// config); `None` when it fails.
    pub fn status(&self, m: Machine, endpoint: &str, fleet: &str, extra: &[&str]) -> Option<Value> {
        let mut args = vec![
            "status",
            "--json",
            "--connect",
            endpoint,
            "--fleet",
            fleet,
            "--timeout-ms",
            "1000",
        ];
        args.extend_from_slice(extra);
        let out = self.run(m, &args);
        if !out.status.success() {
            return None;
        }
        serde_json::from_slice(&out.stdout).ok()
    }

    /// Polls the status until `pred` holds; panics with the last status and the logs' tails
    /// past `limit`. Returns the status and how long it took.
    pub fn wait_status(
        &self,
        what: &str,
        (m, endpoint, fleet, extra): (Machine, &str, &str, &[&str]),
        limit: Duration,
        pred: impl Fn(&Value) -> bool,
    ) -> (Value, Duration) {
        let t0 = Instant::now();
        let mut last = None;
        while t0.elapsed() < limit {
            if let Some(s) = self.status(m, endpoint, fleet, extra) {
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
        super::harness::log_tails_in(&self.logs())
    }

    pub fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.logs().join(format!("{name}.log"))).unwrap_or_default()
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
}

impl Drop for Topology {
    fn drop(&mut self) {
        self.group.stop_all(Duration::from_secs(3));
        if let Kind::Namespaces(names) = &self.kind {
            for n in names {
                if let Err(e) = ip(&["netns", "del", n]) {
                    eprintln!("cannot delete namespace {n}: {e}");
                }
            }
        }
    }
}

/// A file path as a string argument.
pub fn arg(p: &Path) -> String {
    p.display().to_string()
}
