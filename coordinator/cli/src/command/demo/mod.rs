//! `vigna demo`: a coordinator and the default fleet as separate OS processes on localhost,
//! the mission run to its end with progress on the terminal, `report.json` and the plots
//! written, and every process stopped (also on Ctrl-C).
//!
//! It is a fault-tolerance demo as much as a mission demo: an agent that dies (or is killed by
//! hand) is reported on the progress line while the coordinator hands its work on, and the demo
//! carries on; `--restart-agents` starts it again after a delay so that it rejoins; a
//! coordinator that dies is started again on its ledger. `--fault SPEC` injects the fault
//! suite's faults on a schedule ([`fault_spec`], [`faults`]). At the end the ledger is replayed
//! and checked (every pass done, each credited once), and everything lands in `report.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::json;
use vigna_net::{SessionSpec, build_config, get_one, open, profiles};
use vigna_wire::FleetKeys;
use vigna_wire::messages::{FleetStatus, PhaseState};

use vigna_coordinator::config::FleetConfig;

use crate::supervisor::vigna_exe;

pub mod fault_spec;
pub mod faults;
pub mod processes;
pub mod report;

use fault_spec::{FaultAction, FaultSpec};
use processes::DemoProcesses;

/// How often a coordinator that dies on its own is started again before the demo gives up.
const COORDINATOR_RESTARTS_MAX: u32 = 3;

/// `vigna demo`'s arguments.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Endpoint of the demo's coordinator (follow it with `vigna status --watch`).
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub listen: String,
    /// Output directory for report.json, plots, logs and the agents' map caches.
    #[arg(long, default_value = "vigna-out")]
    pub out: PathBuf,
    /// Fleet file (deploy/fleet.toml is built in).
    #[arg(long)]
    pub fleet_file: Option<PathBuf>,
    /// Simulated seconds per wall-clock second.
    #[arg(long, default_value_t = 10.0)]
    pub time_scale: f64,
    /// Give up after this many seconds.
    #[arg(long = "timeout-s", default_value_t = 180)]
    pub timeout_s: u64,
    /// Address of the coordinator's browser dashboard, or `off`.
    #[arg(long, default_value = vigna_dashboard::DEFAULT_HTTP_ADDR)]
    pub http: String,
    /// Run with the secure profile: make a test CA, certificates and zenoh configs in
    /// OUT/secure (deploy/secure/make-certs.sh, needs openssl), then mutual TLS and access
    /// control for every process; a `tcp/` --listen becomes `tls/`.
    #[arg(long)]
    pub secure: bool,
    /// Mean wind of the simulated aerial flights (survey and quadrotors), east and north
    /// components in m/s, added on top of the seeded turbulence of about 1 m/s every aerial
    /// flight has by default (the quadrotors' with discrete gusts too), e.g.
    /// `--mean-wind 3.5,3.5` for 5 m/s from the south-west.
    #[arg(long, value_delimiter = ',', default_values_t = [0.0, 0.0], allow_negative_numbers = true)]
    pub mean_wind: Vec<f64>,
    /// Inject a fault on a schedule (repeatable): `kill:ID@PHASE+Ns`,
    /// `stop:ID@PHASE+Ns,for=Ns` (SIGSTOP past the lease, then SIGCONT), `cut-link@PHASE+Ns,for=Ns`,
    /// `kill:coordinator@PHASE+Ns[,for=Ns]` (started again on its ledger), `garbage:ID@PHASE+Ns`;
    /// PHASE is start, survey, map-build, allocation or in-field. E.g.
    /// `--fault kill:ugv-1@in-field+10s`.
    #[arg(long = "fault", value_name = "SPEC")]
    pub faults: Vec<FaultSpec>,
    /// Start an agent that died (or was killed) again after --restart-delay-s, so that it rejoins.
    #[arg(long)]
    pub restart_agents: bool,
    /// With --restart-agents: seconds before a dead agent is started again.
    #[arg(long, default_value_t = 5.0)]
    pub restart_delay_s: f64,
    #[command(flatten)]
    pub field: super::coordinator::FieldArgs,
}

impl DemoArgs {
    /// The checks clap cannot make: one line naming the flag.
    fn check(&self) -> anyhow::Result<()> {
        vigna_dashboard::parse_http_flag(&self.http).map_err(anyhow::Error::msg)?;
        if !(self.time_scale.is_finite() && self.time_scale > 0.0) {
            anyhow::bail!(
                "--time-scale must be a positive number, got {}",
                self.time_scale
            );
        }
        if self.mean_wind.len() != 2
            || self
                .mean_wind
                .iter()
                .any(|w| !(w.is_finite() && w.abs() <= 30.0))
        {
            anyhow::bail!(
                "--mean-wind takes two components in m/s, each within ±30, got {:?}",
                self.mean_wind
            );
        }
        if !(self.restart_delay_s.is_finite() && (0.0..=600.0).contains(&self.restart_delay_s)) {
            anyhow::bail!(
                "--restart-delay-s must be within 0..600, got {}",
                self.restart_delay_s
            );
        }
        if self.secure
            && let Some(f) = self
                .faults
                .iter()
                .find(|f| matches!(f.action, FaultAction::Garbage(_)))
        {
            anyhow::bail!(
                "--fault {f}: the secure demo watches as an observer, which may not put on an \
                 agent's keys (the access list refuses it)"
            );
        }
        Ok(())
    }
}

/// deploy/secure/make-certs.sh, built in so that `vigna demo --secure` runs from anywhere.
pub const MAKE_CERTS_SH: &str = include_str!("../../../../../deploy/secure/make-certs.sh");

/// The secure profile's files: certificates and zenoh configs written by make-certs.sh.
pub struct SecureProfile {
    pub dir: PathBuf,
}

impl SecureProfile {
    pub fn coordinator(&self) -> PathBuf {
        self.dir.join("coordinator.json5")
    }
    pub fn agent(&self, id: &str) -> PathBuf {
        self.dir.join(format!("agent-{id}.json5"))
    }
    pub fn observer(&self) -> PathBuf {
        self.dir.join("observer.json5")
    }
}

/// Makes a fresh test CA, the certificates and the zenoh configs of `fleet` in `dir` by running
/// the built-in make-certs.sh (which needs openssl).
pub fn make_secure_profile(
    dir: &Path,
    fleet: &FleetConfig,
    endpoint: &str,
) -> anyhow::Result<SecureProfile> {
    // A demo starts from nothing: no CA or certificate of an earlier run is kept.
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
    }
    std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
    let script = dir.join("make-certs.sh");
    std::fs::write(&script, MAKE_CERTS_SH)
        .map_err(|e| anyhow::anyhow!("{}: {e}", script.display()))?;
    let out = std::process::Command::new("sh")
        .arg(&script)
        .args(["--fleet", fleet.fleet.as_str(), "--endpoint", endpoint])
        .arg(dir)
        .args(fleet.vehicles.iter().map(|v| v.id.to_string()))
        .output()
        .map_err(|e| anyhow::anyhow!("cannot run sh {}: {e}", script.display()))?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let why = stderr.lines().rev().find(|l| !l.trim().is_empty());
        anyhow::bail!(
            "{} failed ({}): {}",
            script.display(),
            out.status,
            why.unwrap_or("no message")
        );
    }
    Ok(SecureProfile {
        dir: dir.to_path_buf(),
    })
}

/// The command-line flags of a field (absolute paths), for the demo's coordinator.
fn field_flags(f: &vigna_coordinator::config::FieldConfig) -> Vec<String> {
    let [lat, lon, alt] = f.origin;
    let mut out = vec![
        "--cloud".to_string(),
        f.cloud.display().to_string(),
        "--boundary".into(),
        f.boundary.display().to_string(),
        format!("--origin={lat},{lon},{alt}"),
    ];
    if let Some([e, n]) = f.home {
        out.push(format!("--home={e},{n}"));
    }
    if f.fly_survey {
        out.push("--fly-survey".into());
    }
    out
}

fn elapsed(t0: Instant) -> String {
    format!("[{:>5.1}s]", t0.elapsed().as_secs_f64())
}

fn elapsed_s(t0: Instant) -> f64 {
    t0.elapsed().as_secs_f64()
}

/// A process exit the demo saw, for `report.json` → `faults.process_exits`.
struct ProcessExit {
    process: String,
    at_s: f64,
    status: String,
    /// Killed by a `--fault`.
    injected: bool,
    restarted_s: Option<f64>,
}

/// The port of a `tcp/HOST:PORT` or `tls/HOST:PORT` endpoint.
fn endpoint_port(endpoint: &str) -> Option<(&str, u16)> {
    let (proto, addr) = endpoint.split_once('/')?;
    let port = addr.rsplit_once(':')?.1.parse().ok()?;
    Some((proto, port))
}

pub async fn run(args: DemoArgs) -> anyhow::Result<()> {
    args.check()?;
    let t0 = Instant::now();
    let mut fleet = match &args.fleet_file {
        Some(p) => FleetConfig::load(p)?,
        None => FleetConfig::builtin(),
    };
    args.field.apply(&mut fleet)?;
    let scenario = fleet.scenario()?;
    for f in &args.faults {
        if let FaultAction::KillAgent(id) | FaultAction::Freeze(id) | FaultAction::Garbage(id) =
            &f.action
            && !fleet.vehicles.iter().any(|v| &v.id == id)
        {
            anyhow::bail!(
                "--fault {f}: {id} is not in the fleet ({})",
                fleet
                    .vehicles
                    .iter()
                    .map(|v| v.id.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    let exe = vigna_exe()?;
    let mut args = args;
    if args.secure
        && let Some(addr) = args.listen.strip_prefix("tcp/")
    {
        args.listen = format!("tls/{addr}");
    }
    vigna_net::check_endpoint(&args.listen)?;
    if args.secure && !args.listen.starts_with("tls/") {
        anyhow::bail!(
            "--listen {}: the secure demo listens on tls/HOST:PORT",
            args.listen
        );
    }
    if let Some(addr) = args
        .listen
        .strip_prefix("tcp/")
        .or_else(|| args.listen.strip_prefix("tls/"))
        && std::net::TcpListener::bind(addr).is_err()
    {
        anyhow::bail!(
            "{} is already in use: is another coordinator running? choose another with --listen",
            args.listen
        );
    }
    let secure = if args.secure {
        let p = make_secure_profile(&args.out.join("secure"), &fleet, &args.listen)?;
        println!(
            "{} secure profile: test CA, certificates and zenoh configs in {}",
            elapsed(t0),
            p.dir.display()
        );
        Some(p)
    } else {
        None
    };
    let logs = args.out.join("logs");
    let cache = args.out.join("cache");
    std::fs::create_dir_all(&logs).map_err(|e| anyhow::anyhow!("{}: {e}", logs.display()))?;
    // A demo starts from nothing: an old cache would hide the map distribution, and the old
    // logs would be mistaken for this run's
    let _ = std::fs::remove_dir_all(&cache);
    if let Ok(dir) = std::fs::read_dir(&logs) {
        for e in dir.flatten() {
            let _ = std::fs::remove_file(e.path());
        }
    }
    // nor does the last demo's mission ledger carry over: the demo is its output's only user
    let ledger = args.out.join("ledger.redb");
    let _ = std::fs::remove_file(&ledger);

    let mut procs = DemoProcesses::new(exe, logs.clone());
    // started again (after a crash or a --fault) on its ledger, so without --new-mission
    let mut coord_args = vec![
        "coordinator".to_string(),
        "--listen".into(),
        args.listen.clone(),
        "--http".into(),
        args.http.clone(),
        "--ledger".into(),
        ledger.display().to_string(),
        "--plot-dir".into(),
        args.out.join("plots").display().to_string(),
    ];
    if let Some(f) = &args.fleet_file {
        coord_args.extend(["--fleet-file".into(), f.display().to_string()]);
    }
    if let (Some(_), Some(f)) = (&args.field.cloud, &fleet.field) {
        coord_args.extend(field_flags(f));
    }
    if let Some(p) = &secure {
        coord_args.extend([
            "--zenoh-config".into(),
            p.coordinator().display().to_string(),
        ]);
    }
    // The agents work in the coordinator's scenario (its frame and home): the fleet file's
    // scenario, the user's field, or the built-in parcel, handed over as a file.
    let scenario_file = args.out.join("scenario.toml");
    std::fs::write(&scenario_file, scenario.spec.to_toml())
        .map_err(|e| anyhow::anyhow!("{}: {e}", scenario_file.display()))?;
    let mut first = coord_args.clone();
    first.push("--new-mission".into());
    procs.start("coordinator", first)?;
    println!(
        "{} coordinator started on {} (log: {})",
        elapsed(t0),
        args.listen,
        procs.log("coordinator").display()
    );
    if !args.http.eq_ignore_ascii_case("off") {
        println!("{} dashboard: http://{}/", elapsed(t0), args.http);
    }
    if let Some(p) = &secure {
        println!(
            "{} follow it with: vigna status --watch --fleet {} --zenoh-config {}",
            elapsed(t0),
            fleet.fleet,
            p.observer().display()
        );
    }
    // A link that --fault cut-link can cut: the agents connect through a relay.
    let relay = if args.faults.iter().any(|f| f.action == FaultAction::CutLink) {
        let (_, port) = endpoint_port(&args.listen).ok_or_else(|| {
            anyhow::anyhow!("--fault cut-link needs a tcp/ or tls/ --listen endpoint")
        })?;
        Some(
            crate::link_relay::LinkRelay::start(port)
                .map_err(|e| anyhow::anyhow!("the link relay for --fault cut-link: {e}"))?,
        )
    } else {
        None
    };
    let agent_connect = match (&relay, endpoint_port(&args.listen)) {
        (Some(r), Some((proto, _))) => format!("{proto}/127.0.0.1:{}", r.port()),
        _ => args.listen.clone(),
    };

    // With the secure profile the demo watches as an observer: it may only get the status.
    let spec = SessionSpec {
        config_file: secure.as_ref().map(SecureProfile::observer),
        connect: vec![args.listen.clone()],
        ..Default::default()
    };
    let mut config = build_config(profiles::CLIENT, &spec)?;
    config
        .insert_json5("connect/timeout_ms", "{ client: -1 }")
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let session = tokio::time::timeout(Duration::from_secs(15), open(config))
        .await
        .map_err(|_| {
            anyhow::anyhow!(
                "the coordinator did not come up within 15 s; see {}",
                procs.log("coordinator").display()
            )
        })??;

    for (slot, v) in fleet.vehicles.iter().enumerate() {
        let mut a = vec![
            "agent".to_string(),
            "--kind".into(),
            v.kind.to_string(),
            "--id".into(),
            v.id.to_string(),
            "--fleet".into(),
            fleet.fleet.to_string(),
            "--connect".into(),
            agent_connect.clone(),
            "--rate".into(),
            fleet.status_rate_hz.to_string(),
            "--lease-ms".into(),
            fleet.lease_ms.to_string(),
            "--cache-dir".into(),
            cache.display().to_string(),
            "--slot".into(),
            slot.to_string(),
            "--time-scale".into(),
            args.time_scale.to_string(),
            "--plot-dir".into(),
            args.out.join("plots").display().to_string(),
            "--scenario".into(),
            scenario_file.display().to_string(),
            format!("--mean-wind={},{}", args.mean_wind[0], args.mean_wind[1]),
        ];
        if let Some(p) = &secure {
            a.extend([
                "--zenoh-config".into(),
                p.agent(v.id.as_str()).display().to_string(),
            ]);
        }
        procs.start(v.id.as_str(), a)?;
    }
    println!(
        "{} started {} agents: {}",
        elapsed(t0),
        fleet.vehicles.len(),
        fleet
            .vehicles
            .iter()
            .map(|v| format!("{} ({})", v.id, v.kind))
            .collect::<Vec<_>>()
            .join(", ")
    );
    for f in &args.faults {
        println!("{} fault scheduled: {f}", elapsed(t0));
    }

    let keys = FleetKeys::new(&fleet.fleet);
    let mut injector =
        faults::Injector::new(&args.faults, coord_args.clone(), relay, fleet.fleet.clone());
    let events_sub = if injector.wants_events() {
        Some(
            session
                .declare_subscriber(keys.every_agent(vigna_wire::AgentKey::Events))
                .await
                .map_err(|e| anyhow::anyhow!("{e}"))?,
        )
    } else {
        None
    };
    let key = keys.status();
    let deadline = Instant::now() + Duration::from_secs(args.timeout_s);
    let mut last_line = String::new();
    let (mut all_online_s, mut all_mapped_s) = (None, None);
    let mut exits: Vec<ProcessExit> = vec![];
    let mut restarts_due: Vec<(f64, String)> = vec![];
    let mut coordinator_answered = false;
    let mut coordinator_restarts = 0u32;
    let mut ctrl_c = std::pin::pin!(tokio::signal::ctrl_c());
    let outcome: anyhow::Result<FleetStatus> = 'watch: loop {
        let t = elapsed_s(t0);
        for (name, status) in procs.new_exits() {
            let injected =
                injector.killed(&name) && !exits.iter().any(|e| e.process == name && e.injected);
            if !injected {
                println!(
                    "{} {name} exited ({status}){}; see {}",
                    elapsed(t0),
                    if name == "coordinator" {
                        ""
                    } else {
                        ": the coordinator hands its work on"
                    },
                    procs.log(&name).display()
                );
            }
            exits.push(ProcessExit {
                process: name.clone(),
                at_s: t,
                status: status.to_string(),
                injected,
                restarted_s: None,
            });
            if name == "coordinator" {
                if injected {
                    continue; // the injector starts it again
                }
                if !coordinator_answered || coordinator_restarts >= COORDINATOR_RESTARTS_MAX {
                    break 'watch Err(anyhow::anyhow!(
                        "the coordinator exited ({status}){}; see {}",
                        if coordinator_answered {
                            format!(", {COORDINATOR_RESTARTS_MAX} times")
                        } else {
                            " before it answered".into()
                        },
                        procs.log("coordinator").display()
                    ));
                }
                coordinator_restarts += 1;
                restarts_due.push((t, name));
            } else if args.restart_agents {
                restarts_due.push((t + args.restart_delay_s, name));
            }
        }
        let (due, later): (Vec<_>, Vec<_>) = restarts_due.drain(..).partition(|(at, _)| *at <= t);
        restarts_due = later;
        for (_, name) in due {
            let result = if name == "coordinator" {
                procs.respawn(&name, coord_args.clone())
            } else {
                procs.restart(&name)
            };
            match result {
                Ok(()) => {
                    println!(
                        "{} {name} started again{}",
                        elapsed(t0),
                        if name == "coordinator" {
                            " on its ledger"
                        } else {
                            ""
                        }
                    );
                    if let Some(e) = exits
                        .iter_mut()
                        .rev()
                        .find(|e| e.process == name && e.restarted_s.is_none())
                    {
                        e.restarted_s = Some(t);
                    }
                }
                Err(e) => println!("{} {name} could not be started again: {e}", elapsed(t0)),
            }
        }
        if Instant::now() > deadline {
            break Err(anyhow::anyhow!(
                "the mission did not finish within {} s",
                args.timeout_s
            ));
        }
        let status = match get_one::<FleetStatus>(&session, &key, Duration::from_secs(1)).await {
            Ok(s) => s,
            Err(e) => break Err(anyhow::anyhow!("bad status reply: {e}")),
        };
        coordinator_answered |= status.is_some();
        for line in injector
            .step(t, status.as_ref(), &mut procs, &session)
            .await
        {
            println!("{} {line}", elapsed(t0));
        }
        if let Some(sub) = &events_sub {
            while let Ok(Some(sample)) = sub.try_recv() {
                if let Some((agent, _)) = keys.parse_agent_key(sample.key_expr().as_str()) {
                    injector.saw_event(agent, sample.payload().to_bytes().to_vec());
                }
            }
        }
        let Some(status) = status else {
            let line = format!("waiting for the coordinator to answer on {key}");
            if line != last_line {
                println!("{} {line}", elapsed(t0));
                last_line = line;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
            continue;
        };
        let n = fleet.vehicles.len();
        let online = status.agents.iter().filter(|a| a.online).count();
        let mapped = status
            .agents
            .iter()
            .filter(|a| {
                a.online
                    && a.last_status.as_ref().is_some_and(|s| {
                        s.map_version.is_some() && s.map_version == status.mission.map_version
                    })
            })
            .count();
        if online == n && all_online_s.is_none() {
            all_online_s = Some(t0.elapsed().as_secs_f64());
        }
        // Time until every agent holds the *current* map version (reset when a new one is announced).
        if all_mapped_s.is_some_and(|(v, _)| Some(v) != status.mission.map_version) {
            all_mapped_s = None;
        }
        if mapped == n && all_mapped_s.is_none() {
            all_mapped_s = status
                .mission
                .map_version
                .map(|v| (v, t0.elapsed().as_secs_f64()));
        }
        let line = progress_line(&status, n, online, mapped);
        if line != last_line {
            println!("{} {line}", elapsed(t0));
            last_line = line;
        }
        // the end: the mission finished, every agent still there holds the map, and every
        // fault injected has run its course
        let faults_quiet = injector
            .runs
            .iter()
            .all(|r| r.injected_s.is_none() || r.spec.duration_s.is_none() || r.ended_s.is_some());
        if status.mission.finished && mapped == online && faults_quiet {
            break Ok(status);
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(250)) => {}
            _ = &mut ctrl_c => {
                println!("{} interrupted: stopping every process", elapsed(t0));
                let _ = session.close().await;
                procs.stop_all(Duration::from_secs(5));
                std::process::exit(130);
            }
        }
    };
    let _ = session.close().await;
    let killed = procs.stop_all(Duration::from_secs(5));
    let status = outcome?;
    if !killed.is_empty() {
        println!(
            "{} had to kill {} after the grace period",
            elapsed(t0),
            killed.join(", ")
        );
    }
    for r in injector.never_injected() {
        println!(
            "{} fault {} not injected: the mission ended before it was due",
            elapsed(t0),
            r.spec
        );
    }
    // the ledger on disk, replayed: every pass done, each credited exactly once
    let check = match vigna_coordinator::journal::read_file(&ledger) {
        Ok((_, records)) => {
            let records: Vec<_> = records.into_iter().map(|(_, r)| r).collect();
            Ok(vigna_coordinator::audit::audit(&records).exactly_once())
        }
        Err(e) => Err(e.to_string()),
    };
    match &check {
        Ok(c) if c.holds() => println!(
            "{} ledger check: {} of {} passes done, each credited exactly once and worked by one \
             vehicle",
            elapsed(t0),
            c.done,
            c.passes
        ),
        Ok(c) => println!(
            "{} ledger check FAILED: {}",
            elapsed(t0),
            c.violations.join("; ")
        ),
        Err(e) => println!("{} ledger check: cannot read the ledger: {e}", elapsed(t0)),
    }

    let svg = args.out.join("scenario.svg");
    crate::plots::scenario_svg(&scenario, &svg).map_err(|e| anyhow::anyhow!(e))?;
    let mut report = serde_json::Map::new();
    report.insert(
        "scenario".into(),
        if let Some(f) = fleet.field.as_ref().filter(|_| !scenario.has_ground_truth()) {
            // a field of the user's own: what is known of it is in the `map` section
            json!({
                "name": scenario.spec.name,
                "cloud": fleet.base_dir.join(&f.cloud).display().to_string(),
                "boundary": fleet.base_dir.join(&f.boundary).display().to_string(),
                "origin": f.origin,
                "home": scenario.spec.home,
            })
        } else {
            json!({
                "name": scenario.spec.name,
                "rows": scenario.rows.len(),
                "row_length_m": scenario.rows.iter().map(|r| r.length()).sum::<f64>() / scenario.rows.len().max(1) as f64,
                "row_spacing_m": scenario.spec.rows.spacing_m,
            })
        },
    );
    report.insert(
        "fleet".into(),
        json!({
            "fleet": fleet.fleet.as_str(),
            "vehicles": status.agents.iter().map(|a| json!({
                "id": a.agent.as_str(),
                "kind": a.last_status.as_ref().map(|s| s.kind.to_string()),
                "online": a.online,
                "map_version": a.last_status.as_ref().and_then(|s| s.map_version),
                "battery": a.last_status.as_ref().map(|s| s.battery),
            })).collect::<Vec<_>>(),
            "all_online_s": all_online_s,
            "all_holding_map_s": all_mapped_s.map(|(_, t)| t),
            "map_version_held": all_mapped_s.map(|(v, _)| v),
            "dropped_payloads": status.dropped,
            "processes_killed_after_grace": killed,
        }),
    );
    report.insert("mission".into(), serde_json::to_value(&status.mission)?);
    let mut sections = report::phase_sections(&status);
    let mut faults = report::faults_section(&mut sections);
    if let Some(serde_json::Value::Object(f)) = faults.get_mut("faults") {
        f.insert(
            "injected".into(),
            json!(injector.runs.iter().map(|r| r.report()).collect::<Vec<_>>()),
        );
        f.insert(
            "process_exits".into(),
            json!(
                exits
                    .iter()
                    .map(|e| json!({
                        "process": e.process,
                        "at_s": e.at_s,
                        "status": e.status,
                        "injected": e.injected,
                        "restarted_s": e.restarted_s,
                    }))
                    .collect::<Vec<_>>()
            ),
        );
        f.insert(
            "restarts".into(),
            json!(procs.restarts.iter().collect::<BTreeMap<_, _>>()),
        );
        f.insert(
            "ledger_check".into(),
            match &check {
                Ok(c) => json!({
                    "passes": c.passes,
                    "done": c.done,
                    "credited_once": c.credited_once,
                    "worked_once": c.worked_once,
                    "holds": c.holds(),
                    "violations": c.violations,
                }),
                Err(e) => json!({ "holds": false, "error": e }),
            },
        );
    }
    report.extend(faults);
    report.extend(report::vehicle_sections(&status, &sections));
    report::drop_sortie_figures(&mut sections);
    report.extend(sections);
    let report_path = args.out.join("report.json");
    std::fs::write(
        &report_path,
        vigna_wire::json::to_string_pretty(&serde_json::Value::Object(report))?,
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", report_path.display()))?;
    for r in &status.mission.phases {
        match &r.state {
            PhaseState::NotRun(why) => println!(
                "{} phase {:<10} not run: {why}",
                elapsed(t0),
                r.phase.as_str()
            ),
            PhaseState::Failed(why) => println!(
                "{} phase {:<10} FAILED: {why}",
                elapsed(t0),
                r.phase.as_str()
            ),
            _ => {}
        }
    }
    println!(
        "{} done: report {}, plots {} and {}, logs {}",
        elapsed(t0),
        report_path.display(),
        svg.display(),
        args.out.join("plots").display(),
        logs.display()
    );
    let in_field_failed = status.mission.phases.iter().find_map(|r| match &r.state {
        PhaseState::Failed(why) if r.phase == vigna_wire::messages::Phase::InField => Some(why),
        _ => None,
    });
    if let Some(why) = in_field_failed {
        anyhow::bail!("the in-field work failed: {why}");
    }
    match check {
        Ok(c) if !c.holds() => {
            anyhow::bail!("the ledger check failed: {}", c.violations.join("; "))
        }
        Err(e) => anyhow::bail!("the ledger check could not read {}: {e}", ledger.display()),
        Ok(_) => Ok(()),
    }
}

/// The progress line: agents, map, phase, tasks.
fn progress_line(status: &FleetStatus, n: usize, online: usize, mapped: usize) -> String {
    let phase = status.mission.phase.map_or(
        if status.mission.finished {
            "finished"
        } else {
            "waiting for the fleet"
        },
        |p| p.as_str(),
    );
    let progress = status
        .mission
        .phase
        .and_then(|p| status.mission.phases.iter().find(|r| r.phase == p))
        // in steps of 10 %, so the line changes now and then, not at every poll
        .map_or(String::new(), |r| {
            format!(" {:.0} %", (r.progress * 10.0).floor() * 10.0)
        });
    let t = status.mission.tasks;
    format!(
        "agents online {online}/{n}, holding map v{} {mapped}/{online}, mission: {phase}{progress}, tasks done {}/{}{}",
        status.mission.map_version.unwrap_or(0),
        t.done,
        t.total,
        if t.failed > 0 {
            format!(" ({} failed)", t.failed)
        } else {
            String::new()
        }
    )
}
