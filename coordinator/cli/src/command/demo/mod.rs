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

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use vigna_net::{SessionSpec, build_config, open, profiles};
use vigna_wire::FleetKeys;
use vigna_wire::messages::{FleetStatus, PhaseState};

use vigna_coordinator::config::FleetConfig;

use crate::supervisor::vigna_exe;

pub mod fault_spec;
pub mod faults;
pub mod processes;
pub mod report;
mod watch;

use fault_spec::{FaultAction, FaultSpec};
use processes::DemoProcesses;
use vigna_coordinator::audit::ExactlyOnce;
use watch::Watch;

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

/// The port of a `tcp/HOST:PORT` or `tls/HOST:PORT` endpoint.
fn endpoint_port(endpoint: &str) -> Option<(&str, u16)> {
    let (proto, addr) = endpoint.split_once('/')?;
    let port = addr.rsplit_once(':')?.1.parse().ok()?;
    Some((proto, port))
}

/// The fleet (the file's or the built-in one, with the user's field) and its scenario; the
/// faults checked against it.
fn load_fleet(args: &DemoArgs) -> anyhow::Result<(FleetConfig, vigna_domain::Scenario)> {
    let mut fleet = match &args.fleet_file {
        Some(p) => FleetConfig::load(p)?,
        None => FleetConfig::builtin(),
    };
    args.field.apply(&mut fleet)?;
    let scenario = fleet.scenario()?;
    check_fault_targets(&args.faults, &fleet)?;
    Ok((fleet, scenario))
}

/// With `--secure`, the test CA, certificates and zenoh configs in OUT/secure.
fn secure_profile(
    t0: Instant,
    args: &DemoArgs,
    fleet: &FleetConfig,
) -> anyhow::Result<Option<SecureProfile>> {
    if !args.secure {
        return Ok(None);
    }
    let p = make_secure_profile(&args.out.join("secure"), fleet, &args.listen)?;
    println!(
        "{} secure profile: test CA, certificates and zenoh configs in {}",
        elapsed(t0),
        p.dir.display()
    );
    Ok(Some(p))
}

/// What the demo's steps share once it is set up.
struct Demo<'a> {
    t0: Instant,
    args: &'a DemoArgs,
    fleet: &'a FleetConfig,
    secure: Option<&'a SecureProfile>,
    out: &'a OutDirs,
}

impl Demo<'_> {
    /// Starts the coordinator on a new mission and says where to follow it.
    fn start_coordinator(
        &self,
        procs: &mut DemoProcesses,
        coord_args: &[String],
    ) -> anyhow::Result<()> {
        let t0 = self.t0;
        let mut first = coord_args.to_vec();
        first.push("--new-mission".into());
        procs.start("coordinator", first)?;
        println!(
            "{} coordinator started on {} (log: {})",
            elapsed(t0),
            self.args.listen,
            procs.log("coordinator").display()
        );
        if !self.args.http.eq_ignore_ascii_case("off") {
            println!("{} dashboard: http://{}/", elapsed(t0), self.args.http);
        }
        if let Some(p) = self.secure {
            println!(
                "{} follow it with: vigna status --watch --fleet {} --zenoh-config {}",
                elapsed(t0),
                self.fleet.fleet,
                p.observer().display()
            );
        }
        Ok(())
    }

    /// Starts one agent process per vehicle, connecting to `connect`, and lists them and the
    /// faults scheduled.
    fn start_agents(&self, procs: &mut DemoProcesses, connect: &str) -> anyhow::Result<()> {
        let (t0, fleet) = (self.t0, self.fleet);
        for (slot, v) in fleet.vehicles.iter().enumerate() {
            let mut a = agent_args(self.args, fleet, v, slot, connect, self.out);
            if let Some(p) = self.secure {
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
        for f in &self.args.faults {
            println!("{} fault scheduled: {f}", elapsed(t0));
        }
        Ok(())
    }
}

/// After the processes are stopped: those killed after the grace period, and the faults that
/// were never due.
fn print_stop_notes(t0: Instant, killed: &[String], injector: &faults::Injector) {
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
}

/// Writes `scenario.svg` and `report.json` into `out_dir`; returns their paths.
fn write_outputs(
    out_dir: &Path,
    outcome: &report::DemoOutcome<'_>,
) -> anyhow::Result<(PathBuf, PathBuf)> {
    let svg = out_dir.join("scenario.svg");
    crate::plots::scenario_svg(outcome.scenario, &svg).map_err(|e| anyhow::anyhow!(e))?;
    let report_path = out_dir.join("report.json");
    let report = report::demo_report(outcome)?;
    std::fs::write(&report_path, vigna_wire::json::to_string_pretty(&report)?)
        .map_err(|e| anyhow::anyhow!("{}: {e}", report_path.display()))?;
    Ok((svg, report_path))
}

pub async fn run(args: DemoArgs) -> anyhow::Result<()> {
    args.check()?;
    let t0 = Instant::now();
    let (fleet, scenario) = load_fleet(&args)?;
    let exe = vigna_exe()?;
    let args = check_listen(args)?;
    let secure = secure_profile(t0, &args, &fleet)?;
    let out = OutDirs::fresh(&args.out)?;
    let demo = Demo {
        t0,
        args: &args,
        fleet: &fleet,
        secure: secure.as_ref(),
        out: &out,
    };
    let mut procs = DemoProcesses::new(exe, out.logs.clone());
    let coord_args = coordinator_args(&args, &fleet, &out.ledger, secure.as_ref());
    // The agents work in the coordinator's scenario (its frame and home): the fleet file's
    // scenario, the user's field, or the built-in parcel, handed over as a file.
    std::fs::write(&out.scenario, scenario.spec.to_toml())
        .map_err(|e| anyhow::anyhow!("{}: {e}", out.scenario.display()))?;
    demo.start_coordinator(&mut procs, &coord_args)?;
    let (relay, agent_connect) = link_relay(&args)?;
    let session = observer_session(&args, secure.as_ref(), &procs).await?;
    demo.start_agents(&mut procs, &agent_connect)?;

    let mut injector =
        faults::Injector::new(&args.faults, coord_args.clone(), relay, fleet.fleet.clone());
    let mut watch = Watch::new(t0, &args, fleet.vehicles.len());
    let outcome = watch
        .until_the_end(
            &session,
            &FleetKeys::new(&fleet.fleet),
            &mut procs,
            &mut injector,
            &coord_args,
        )
        .await;
    let _ = session.close().await;
    let killed = procs.stop_all(Duration::from_secs(5));
    let status = outcome?;
    print_stop_notes(t0, &killed, &injector);
    let check = ledger_check(&out.ledger, &fleet);
    print_ledger_check(t0, &check);

    let (svg, report_path) = write_outputs(
        &args.out,
        &report::DemoOutcome {
            fleet: &fleet,
            scenario: &scenario,
            status: &status,
            watch: &watch,
            killed: &killed,
            injector: &injector,
            restarts: &procs.restarts,
            check: &check,
        },
    )?;
    print_phase_outcomes(t0, &status);
    println!(
        "{} done: report {}, plots {} and {}, logs {}",
        elapsed(t0),
        report_path.display(),
        svg.display(),
        args.out.join("plots").display(),
        out.logs.display()
    );
    verdict(&status, check, &out.ledger)
}

/// A `--fault` aimed at a vehicle names one of the fleet's.
fn check_fault_targets(faults: &[FaultSpec], fleet: &FleetConfig) -> anyhow::Result<()> {
    for f in faults {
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
    Ok(())
}

/// The endpoint the coordinator will listen on: `tls/` for the secure demo, well formed, and
/// free.
fn check_listen(mut args: DemoArgs) -> anyhow::Result<DemoArgs> {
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
    Ok(args)
}

/// Where one demo run writes, in its output directory.
struct OutDirs {
    logs: PathBuf,
    cache: PathBuf,
    ledger: PathBuf,
    scenario: PathBuf,
}

impl OutDirs {
    /// A demo starts from nothing: an old cache would hide the map distribution, old logs would
    /// be mistaken for this run's, and the last demo's mission ledger does not carry over (the
    /// demo is its output's only user).
    fn fresh(out: &Path) -> anyhow::Result<Self> {
        let dirs = Self {
            logs: out.join("logs"),
            cache: out.join("cache"),
            ledger: out.join("ledger.redb"),
            scenario: out.join("scenario.toml"),
        };
        std::fs::create_dir_all(&dirs.logs)
            .map_err(|e| anyhow::anyhow!("{}: {e}", dirs.logs.display()))?;
        let _ = std::fs::remove_dir_all(&dirs.cache);
        if let Ok(dir) = std::fs::read_dir(&dirs.logs) {
            for e in dir.flatten() {
                let _ = std::fs::remove_file(e.path());
            }
        }
        let _ = std::fs::remove_file(&dirs.ledger);
        Ok(dirs)
    }
}

/// The coordinator's command line; it is started again (after a crash or a `--fault`) on its
/// ledger with the same arguments, so without `--new-mission`.
fn coordinator_args(
    args: &DemoArgs,
    fleet: &FleetConfig,
    ledger: &Path,
    secure: Option<&SecureProfile>,
) -> Vec<String> {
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
    if let Some(p) = secure {
        coord_args.extend([
            "--zenoh-config".into(),
            p.coordinator().display().to_string(),
        ]);
    }
    coord_args
}

/// With `--fault cut-link`, a relay the agents connect through so that their link can be cut;
/// returns it and the endpoint the agents connect to.
fn link_relay(args: &DemoArgs) -> anyhow::Result<(Option<crate::link_relay::LinkRelay>, String)> {
    if !args.faults.iter().any(|f| f.action == FaultAction::CutLink) {
        return Ok((None, args.listen.clone()));
    }
    let (proto, port) = endpoint_port(&args.listen).ok_or_else(|| {
        anyhow::anyhow!("--fault cut-link needs a tcp/ or tls/ --listen endpoint")
    })?;
    let relay = crate::link_relay::LinkRelay::start(port)
        .map_err(|e| anyhow::anyhow!("the link relay for --fault cut-link: {e}"))?;
    let connect = format!("{proto}/127.0.0.1:{}", relay.port());
    Ok((Some(relay), connect))
}

/// The demo's own session, which follows the status; with the secure profile it is an observer
/// and may only get the status.
async fn observer_session(
    args: &DemoArgs,
    secure: Option<&SecureProfile>,
    procs: &DemoProcesses,
) -> anyhow::Result<zenoh::Session> {
    let spec = SessionSpec {
        config_file: secure.map(SecureProfile::observer),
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
    Ok(session)
}

/// One agent's command line (`vigna agent ...`), without the secure profile's config.
fn agent_args(
    args: &DemoArgs,
    fleet: &FleetConfig,
    v: &vigna_coordinator::config::VehicleEntry,
    slot: usize,
    connect: &str,
    out: &OutDirs,
) -> Vec<String> {
    vec![
        "agent".to_string(),
        "--kind".into(),
        v.kind.to_string(),
        "--id".into(),
        v.id.to_string(),
        "--fleet".into(),
        fleet.fleet.to_string(),
        "--connect".into(),
        connect.to_string(),
        "--rate".into(),
        fleet.status_rate_hz.to_string(),
        "--lease-ms".into(),
        fleet.lease_ms.to_string(),
        "--cache-dir".into(),
        out.cache.display().to_string(),
        "--slot".into(),
        slot.to_string(),
        "--time-scale".into(),
        args.time_scale.to_string(),
        "--plot-dir".into(),
        args.out.join("plots").display().to_string(),
        "--scenario".into(),
        out.scenario.display().to_string(),
        format!("--mean-wind={},{}", args.mean_wind[0], args.mean_wind[1]),
    ]
}

/// The ledger on disk, replayed: every pass done, each credited exactly once, none assigned to
/// two vehicles at a time, and each credited to a vehicle of the fleet whose kind and implements
/// allow it.
fn ledger_check(ledger: &Path, fleet: &FleetConfig) -> Result<ExactlyOnce, String> {
    let (_, records) = vigna_coordinator::journal::read_file(ledger).map_err(|e| e.to_string())?;
    let records: Vec<_> = records.into_iter().map(|(_, r)| r).collect();
    let audit = vigna_coordinator::audit::audit(&records);
    let mut check = audit.exactly_once();
    check
        .violations
        .extend(audit.credited_to_incapable(|agent| {
            let v = fleet.vehicles.iter().find(|v| &v.id == agent)?;
            Some((v.kind, v.capability_set().ok()?))
        }));
    Ok(check)
}

fn print_ledger_check(t0: Instant, check: &Result<ExactlyOnce, String>) {
    match check {
        Ok(c) if c.holds() => println!(
            "{} ledger check: {} of {} passes done, each credited exactly once and assigned to one \
             vehicle at a time{}",
            elapsed(t0),
            c.done,
            c.passes,
            match c.worked_again_after_handover {
                0 => String::new(),
                n => format!(
                    "; {n} also worked by the vehicle they had been taken from (after a fault)"
                ),
            }
        ),
        Ok(c) => println!(
            "{} ledger check FAILED: {}",
            elapsed(t0),
            c.violations.join("; ")
        ),
        Err(e) => println!("{} ledger check: cannot read the ledger: {e}", elapsed(t0)),
    }
}

/// Says which phases were not run or failed, and why.
fn print_phase_outcomes(t0: Instant, status: &FleetStatus) {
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
}

/// The demo's exit: an error when the in-field work failed or the ledger check does not hold.
fn verdict(
    status: &FleetStatus,
    check: Result<ExactlyOnce, String>,
    ledger: &Path,
) -> anyhow::Result<()> {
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
