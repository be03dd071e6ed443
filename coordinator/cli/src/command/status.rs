//! `vigna status`: the mission and every agent, as a table or JSON, once or watched.

use std::time::Duration;

use vigna_domain::FleetId;
use vigna_net::{SessionSpec, build_config, get_one, open, profiles};
use vigna_wire::FleetKeys;
use vigna_wire::messages::{FleetStatus, PhaseState};

/// `vigna status`'s arguments.
#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// Router endpoint to connect to (default: the profile's, tcp/127.0.0.1:7447 built in).
    #[arg(long)]
    pub connect: Option<String>,
    /// A zenoh JSON5 config file replacing the built-in client profile, e.g. the secure
    /// profile's observer.json5 (deploy/secure/).
    #[arg(long)]
    pub zenoh_config: Option<std::path::PathBuf>,
    /// Patch the zenoh config: KEY=JSON5 (repeatable).
    #[arg(long = "zenoh-set")]
    pub zenoh_set: Vec<String>,
    /// Fleet name.
    #[arg(long, default_value = "demo")]
    pub fleet: FleetId,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Refresh every half second until interrupted.
    #[arg(long)]
    pub watch: bool,
    /// How long to wait for the coordinator (ms).
    #[arg(long = "timeout-ms", default_value = "3000", value_parser = parse_ms)]
    pub timeout: Duration,
}

fn parse_ms(s: &str) -> Result<Duration, String> {
    s.parse::<u64>()
        .map(Duration::from_millis)
        .map_err(|e| format!("{s:?}: {e} (a whole number of milliseconds)"))
}

/// Formats a fleet status as the operator's table.
pub fn render_table(s: &FleetStatus) -> String {
    let m = &s.mission;
    let mut out = String::new();
    let phase = m
        .phase
        .map_or(if m.finished { "finished" } else { "waiting" }, |p| {
            p.as_str()
        });
    out.push_str(&format!(
        "fleet {}  scenario {}  phase {}  map v{}  tasks {}/{} done, {} failed  dropped payloads: status {}, events {}, other {}\n",
        m.fleet,
        m.scenario,
        phase,
        m.map_version.map_or("-".into(), |v| v.to_string()),
        m.tasks.done,
        m.tasks.total,
        m.tasks.failed,
        s.dropped.status,
        s.dropped.events,
        s.dropped.other,
    ));
    for r in &m.phases {
        let state = match &r.state {
            PhaseState::Pending => "pending".to_string(),
            PhaseState::Running => format!("running {:.0}%", r.progress * 100.0),
            PhaseState::Done => "done".to_string(),
            PhaseState::NotRun(why) => format!("not run: {why}"),
            PhaseState::Failed(why) => format!("FAILED: {why}"),
        };
        out.push_str(&format!("  {:<11} {state}\n", r.phase.as_str()));
    }
    out.push_str(&format!(
        "{:<10} {:<11} {:<8} {:<9} {:<10} {:>5} {:>5} {:>22} {:>6} {:>7} {:>5}\n",
        "AGENT",
        "KIND",
        "ONLINE",
        "STATE",
        "TASK",
        "PROG",
        "BATT",
        "POSITION (E, N, U) m",
        "MAP",
        "AGE",
        "HELD"
    ));
    for a in &s.agents {
        let held = a
            .last_status
            .as_ref()
            .map_or("-".into(), |st| st.held_events.to_string());
        let (kind, state, task, prog, batt, pos, map) = match &a.last_status {
            Some(st) => (
                st.kind.to_string(),
                format!("{:?}", st.state).to_lowercase(),
                st.task.as_ref().map_or("-".into(), |t| t.to_string()),
                format!("{:.0}%", st.progress * 100.0),
                format!("{:.0}%", st.battery * 100.0),
                format!(
                    "{:.1}, {:.1}, {:.1}",
                    st.pose.enu.east, st.pose.enu.north, st.pose.enu.up
                ),
                st.map_version.map_or("-".into(), |v| format!("v{v}")),
            ),
            None => (
                "?".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                "-".into(),
            ),
        };
        let age = a
            .age_ms
            .map_or("-".into(), |ms| format!("{:.1}s", ms as f64 / 1000.0));
        out.push_str(&format!(
            "{:<10} {:<11} {:<8} {:<9} {:<10} {:>5} {:>5} {:>22} {:>6} {:>7} {:>5}\n",
            a.agent.as_str(),
            kind,
            if a.online { "yes" } else { "OFFLINE" },
            state,
            task,
            prog,
            batt,
            pos,
            map,
            age,
            held
        ));
    }
    let moved: Vec<String> = s
        .tasks
        .iter()
        .filter(|t| t.reassignments > 0)
        .map(|t| {
            format!(
                "{} ({}x, now {} {})",
                t.task,
                t.reassignments,
                t.agent.as_ref().map_or("nobody", |a| a.as_str()),
                format!("{:?}", t.state).to_lowercase()
            )
        })
        .collect();
    if !moved.is_empty() {
        out.push_str(&format!("reassigned tasks: {}\n", moved.join(", ")));
    }
    let unassignable: Vec<String> = m
        .phases
        .iter()
        .flat_map(|r| &r.notes)
        .filter_map(|(k, why)| {
            let task = k.strip_prefix(vigna_coordinator::passes::UNASSIGNABLE_NOTE_PREFIX)?;
            Some(format!("{task} ({why})"))
        })
        .collect();
    if !unassignable.is_empty() {
        out.push_str(&format!(
            "unassignable passes: {}\n",
            unassignable.join(", ")
        ));
    }
    for a in s.alerts.iter().rev().take(5).rev() {
        out.push_str(&format!("alert {:?}: {}\n", a.level, a.text));
    }
    out
}

/// Runs the command; the error is the one line the operator sees.
pub async fn run(args: StatusArgs) -> anyhow::Result<()> {
    let spec = SessionSpec {
        config_file: args.zenoh_config.clone(),
        connect: args.connect.iter().cloned().collect(),
        patches: args.zenoh_set.clone(),
        ..Default::default()
    };
    let config = build_config(profiles::CLIENT, &spec)?;
    let via = match (&args.connect, &args.zenoh_config) {
        (Some(c), _) => c.clone(),
        (None, Some(f)) => format!("the endpoints of {}", f.display()),
        (None, None) => "tcp/127.0.0.1:7447".into(),
    };
    let session = tokio::time::timeout(args.timeout + Duration::from_secs(1), open(config))
        .await
        .map_err(|_| {
            anyhow::anyhow!(
                "no zenoh router at {via} answered within {:?}",
                args.timeout
            )
        })?
        .map_err(|e| {
            anyhow::anyhow!(
                "no zenoh router answered at {via} (is the coordinator running? with the secure profile, are the certificates right?): {e}"
            )
        })?;
    let key = FleetKeys::new(&args.fleet).status();
    let result = loop {
        match get_one::<FleetStatus>(&session, &key, args.timeout).await {
            Ok(Some(status)) => {
                if args.json {
                    println!("{}", vigna_wire::json::to_string_pretty(&status)?);
                } else {
                    if args.watch {
                        // Clear the screen and go home, like `watch`.
                        print!("\x1b[2J\x1b[H");
                    }
                    print!("{}", render_table(&status));
                }
                if !args.watch {
                    break Ok(());
                }
            }
            Ok(None) => {
                break Err(anyhow::anyhow!(
                    "no coordinator for fleet {} answered on {key} within {:?} (via {via})",
                    args.fleet,
                    args.timeout,
                ));
            }
            Err(e) => break Err(anyhow::anyhow!("bad reply on {key}: {e}")),
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    };
    let _ = session.close().await;
    result
}
