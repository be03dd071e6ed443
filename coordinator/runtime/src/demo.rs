//! `vigna demo`: a coordinator and the default fleet as separate OS processes on localhost,
//! the mission run to its end with progress on the terminal, `report.json` and the plots
//! written, and every process stopped (also on Ctrl-C).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::json;
use vigna_net::{SessionSpec, build_config, get_one, open, profiles};
use vigna_wire::FleetKeys;
use vigna_wire::messages::{FleetStatus, Phase, PhaseState};

use crate::config::FleetConfig;
use crate::procs::{ChildGroup, sibling_binary};

pub struct DemoArgs {
    /// A field of the user's own (`--cloud`, `--boundary`, `--origin`, ...).
    pub field: crate::cli::FieldArgs,
    pub listen: String,
    pub out: PathBuf,
    pub fleet_file: Option<PathBuf>,
    pub time_scale: f64,
    pub timeout: Duration,
    /// The dashboard's address, or `off`.
    pub http: String,
    /// Run with the secure profile (mutual TLS, access control) made in `out/secure`.
    pub secure: bool,
    /// Mean wind of the simulated aerial flights, east and north, m/s.
    pub mean_wind: [f64; 2],
}

/// deploy/secure/make-certs.sh, built in so that `vigna demo --secure` runs from anywhere.
pub const MAKE_CERTS_SH: &str = include_str!("../../../deploy/secure/make-certs.sh");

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
fn field_flags(f: &crate::config::FieldConfig) -> Vec<String> {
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

/// The phase sections of `report.json`: a phase that did not run says so and why.
fn phase_sections(status: &FleetStatus) -> serde_json::Map<String, serde_json::Value> {
    let mut out = serde_json::Map::new();
    for r in &status.mission.phases {
        let name = match r.phase {
            Phase::Survey => "survey",
            Phase::MapBuild => "map",
            Phase::Allocation => "allocation",
            Phase::InField => "in_field",
        };
        let v = match &r.state {
            PhaseState::NotRun(why) => json!({ "state": "not-run", "reason": why }),
            PhaseState::Failed(why) => json!({ "state": "failed", "reason": why }),
            PhaseState::Done => json!({ "state": "done" }),
            PhaseState::Running => json!({ "state": "running", "progress": r.progress }),
            PhaseState::Pending => json!({ "state": "pending" }),
        };
        let mut v = v;
        if !r.figures.is_empty()
            && let Some(obj) = v.as_object_mut()
        {
            for (k, x) in &r.figures {
                obj.insert(k.clone(), json!(x));
            }
        }
        out.insert(name.into(), v);
    }
    out
}

/// The `ugv` and `quadrotor` sections of `report.json`: each vehicle's closed-loop figures,
/// taken from the in-field phase's `ID.figure` entries.
fn vehicle_sections(
    status: &FleetStatus,
    sections: &serde_json::Map<String, serde_json::Value>,
) -> serde_json::Map<String, serde_json::Value> {
    let kind_of = |id: &str| {
        status
            .agents
            .iter()
            .find(|a| a.agent.as_str() == id)
            .and_then(|a| a.last_status.as_ref())
            .map(|s| s.kind)
    };
    let mut ugv = serde_json::Map::new();
    let mut quad = serde_json::Map::new();
    if let Some(serde_json::Value::Object(f)) = sections.get("in_field") {
        for (k, v) in f {
            let Some((id, name)) = k.split_once('.') else {
                continue;
            };
            let section = match kind_of(id) {
                Some(vigna_domain::VehicleKind::Ugv4ws) => &mut ugv,
                Some(vigna_domain::VehicleKind::Quadrotor) => &mut quad,
                _ => continue,
            };
            if let serde_json::Value::Object(o) =
                section.entry(id.to_owned()).or_insert_with(|| json!({}))
            {
                o.insert(name.to_owned(), v.clone());
            }
        }
    }
    let mut out = serde_json::Map::new();
    out.insert("ugv".into(), serde_json::Value::Object(ugv));
    out.insert("quadrotor".into(), serde_json::Value::Object(quad));
    out
}

/// The `faults` section of `report.json`: the in-field phase's `faults.*` figures (vehicles lost
/// and rejoined, tasks reassigned, how long a lost vehicle was silent before it was detected,
/// coordinator restarts, duplicate, stale and garbage events), moved out of `in_field`.
fn faults_section(
    sections: &mut serde_json::Map<String, serde_json::Value>,
) -> serde_json::Map<String, serde_json::Value> {
    let mut faults = serde_json::Map::new();
    if let Some(serde_json::Value::Object(f)) = sections.get_mut("in_field") {
        let keys: Vec<String> = f
            .keys()
            .filter(|k| k.starts_with("faults."))
            .cloned()
            .collect();
        for k in keys {
            if let Some(v) = f.remove(&k) {
                faults.insert(k["faults.".len()..].to_owned(), v);
            }
        }
    }
    let mut out = serde_json::Map::new();
    out.insert("faults".into(), serde_json::Value::Object(faults));
    out
}

pub async fn run(args: DemoArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let mut fleet = match &args.fleet_file {
        Some(p) => FleetConfig::load(p)?,
        None => FleetConfig::builtin(),
    };
    args.field.apply(&mut fleet)?;
    let scenario = fleet.scenario()?;
    let vigna = sibling_binary("vigna")?;
    let agent_bin = sibling_binary("vigna-agent")?;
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
    // A demo starts from nothing: an old cache would hide the map distribution.
    let _ = std::fs::remove_dir_all(&cache);
    // nor does the last demo's mission ledger carry over: the demo is its output's only user
    let _ = std::fs::remove_file(args.out.join("ledger.redb"));

    let mut group = ChildGroup::new();
    let mut coord_args = vec![
        "coordinator".to_string(),
        "--listen".into(),
        args.listen.clone(),
        "--http".into(),
        args.http.clone(),
        "--ledger".into(),
        args.out.join("ledger.redb").display().to_string(),
        "--new-mission".into(),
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
    group.spawn("coordinator", &vigna, &coord_args, &logs)?;
    println!(
        "{} coordinator started on {} (log: {})",
        elapsed(t0),
        args.listen,
        logs.join("coordinator.log").display()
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
                logs.join("coordinator.log").display()
            )
        })??;

    for (slot, v) in fleet.vehicles.iter().enumerate() {
        let mut a = vec![
            "--kind".to_string(),
            v.kind.to_string(),
            "--id".into(),
            v.id.to_string(),
            "--fleet".into(),
            fleet.fleet.to_string(),
            "--connect".into(),
            args.listen.clone(),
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
        group.spawn(v.id.as_str(), &agent_bin, &a, &logs)?;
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

    let key = FleetKeys::new(&fleet.fleet).status();
    let deadline = Instant::now() + args.timeout;
    let mut last_line = String::new();
    let (mut all_online_s, mut all_mapped_s) = (None, None);
    let mut ctrl_c = std::pin::pin!(tokio::signal::ctrl_c());
    let outcome: anyhow::Result<FleetStatus> = loop {
        if let Some((name, status)) = group.first_exited() {
            break Err(anyhow::anyhow!(
                "{name} exited early ({status}); see {}",
                logs.join(format!("{name}.log")).display()
            ));
        }
        if Instant::now() > deadline {
            break Err(anyhow::anyhow!(
                "the mission did not finish within {:?}",
                args.timeout
            ));
        }
        let status = match get_one::<FleetStatus>(&session, &key, Duration::from_secs(2)).await {
            Ok(Some(s)) => s,
            Ok(None) => {
                let line = format!("waiting for the coordinator to answer on {key}");
                if line != last_line {
                    println!("{} {line}", elapsed(t0));
                    last_line = line;
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
                continue;
            }
            Err(e) => break Err(anyhow::anyhow!("bad status reply: {e}")),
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
        let line = format!(
            "agents online {online}/{n}, holding map v{} {mapped}/{n}, mission: {phase}{progress}, tasks done {}/{}{}",
            status.mission.map_version.unwrap_or(0),
            t.done,
            t.total,
            if t.failed > 0 {
                format!(" ({} failed)", t.failed)
            } else {
                String::new()
            }
        );
        if line != last_line {
            println!("{} {line}", elapsed(t0));
            last_line = line;
        }
        if status.mission.finished && mapped == n {
            break Ok(status);
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(250)) => {}
            _ = &mut ctrl_c => {
                println!("{} interrupted: stopping every process", elapsed(t0));
                let _ = session.close().await;
                group.stop_all(Duration::from_secs(5));
                std::process::exit(130);
            }
        }
    };
    let _ = session.close().await;
    let killed = group.stop_all(Duration::from_secs(5));
    let status = outcome?;
    if !killed.is_empty() {
        println!(
            "{} had to kill {} after the grace period",
            elapsed(t0),
            killed.join(", ")
        );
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
    let mut sections = phase_sections(&status);
    report.extend(faults_section(&mut sections));
    report.extend(vehicle_sections(&status, &sections));
    report.extend(sections);
    let report_path = args.out.join("report.json");
    std::fs::write(
        &report_path,
        serde_json::to_string_pretty(&serde_json::Value::Object(report))?,
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", report_path.display()))?;
    for r in &status.mission.phases {
        if let PhaseState::NotRun(why) = &r.state {
            println!(
                "{} phase {:<10} not run: {why}",
                elapsed(t0),
                r.phase.as_str()
            );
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
    Ok(())
}
