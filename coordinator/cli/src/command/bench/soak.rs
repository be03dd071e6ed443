//! `vigna bench soak`: simulated agents publishing status against a real coordinator for a
//! while, with faults, watching memory, stream rates and liveliness.

use super::*;
use vigna_wire::messages::FleetStatus;

pub struct SoakBench {
    pub agents: usize,
    pub minutes: f64,
    pub rate_hz: f64,
    pub processes: usize,
    pub samples: usize,
    pub time_scale: Option<f64>,
}

/// The light agents of `bench soak`: `count` client sessions (the agent profile: 2 s lease),
/// ids `sim-FIRST..`, each with its liveliness token, publishing status at `rate` until SIGTERM.
pub async fn sim_agents(
    connect: &str,
    fleet: &FleetId,
    first: usize,
    count: usize,
    rate: f64,
) -> anyhow::Result<()> {
    if !vigna_net::exit_with_parent() {
        return Ok(());
    }
    let keys = FleetKeys::new(fleet);
    let period = Duration::from_secs_f64(1.0 / rate.clamp(0.1, 100.0));
    let mut tasks = tokio::task::JoinSet::new();
    let mut sessions = vec![];
    for i in first..first + count {
        let spec = SessionSpec {
            connect: vec![connect.to_owned()],
            ..Default::default()
        };
        let session = vigna_net::open(build_config(profiles::AGENT, &spec)?).await?;
        let id = AgentId::new(format!("sim-{i:04}"))?;
        let token = session
            .liveliness()
            .declare_token(keys.agent(&id, AgentKey::Alive))
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let publisher = session
            .declare_publisher(keys.agent(&id, AgentKey::Status))
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        sessions.push(session);
        tasks.spawn(async move {
            let _token = token;
            let mut tick = tokio::time::interval(period);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            for seq in 1.. {
                tick.tick().await;
                if let Ok(bytes) = encode(&sim_status(&id, seq)) {
                    let _ = publisher.put(bytes).await;
                }
            }
        });
    }
    vigna_net::shutdown_signal().await;
    tasks.abort_all();
    for s in sessions {
        let _ = s.close().await;
    }
    Ok(())
}

/// Resident memory of a process, MiB.
fn rss_mib(pid: u32) -> anyhow::Result<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    let kb = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse::<f64>().ok())
        .ok_or_else(|| anyhow::anyhow!("no VmRSS in /proc/{pid}/status"))?;
    Ok(kb / 1024.0)
}

/// Least-squares slope of `y` over `x`.
fn slope(xy: &[(f64, f64)]) -> f64 {
    let n = xy.len() as f64;
    if xy.len() < 2 {
        return 0.0;
    }
    let (mx, my) = (
        xy.iter().map(|p| p.0).sum::<f64>() / n,
        xy.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx > 0.0 { sxy / sxx } else { 0.0 }
}

/// What the witness saw of one simulated agent's status stream.
#[derive(Default, Clone, Copy)]
struct Stream {
    first: u64,
    last: u64,
    received: u64,
    out_of_order: u64,
}

/// One injected fault on a process of simulated agents, and when the coordinator saw it.
struct SoakFault {
    what: &'static str,
    proc: String,
    agents: Vec<String>,
    at: Instant,
    detected_ms: Option<f64>,
    resumed_at: Option<Instant>,
    rejoined_ms: Option<f64>,
}

fn online_in(status: &vigna_wire::messages::FleetStatus, id: &str) -> Option<bool> {
    status
        .agents
        .iter()
        .find(|a| a.agent.as_str() == id)
        .map(|a| a.online)
}

/// The real agent processes of the soak: id and kind.
const REAL_AGENTS: [(&str, &str); 2] = [("ugv-1", "ugv4ws"), ("quad-1", "quadrotor")];

/// The soak's fleet file in `logs`: the real agents and the coordinator's settings.
fn write_fleet_file(logs: &std::path::Path) -> anyhow::Result<std::path::PathBuf> {
    let mut fleet = "fleet = \"soak\"\nwait_for_fleet_s = 30.0\nstatus_rate_hz = 5.0\nlease_ms = 2000\nmap_density_per_m2 = 20.0\n".to_string();
    for (id, kind) in REAL_AGENTS {
        fleet.push_str(&format!(
            "\n[[vehicle]]\nid = \"{id}\"\nkind = \"{kind}\"\n"
        ));
    }
    let fleet_file = logs.join("fleet.toml");
    std::fs::write(&fleet_file, fleet)?;
    Ok(fleet_file)
}

/// Waits (up to 20 s) for the coordinator to answer the status query; stops the group if it
/// does not.
async fn wait_for_coordinator(
    observer: &zenoh::Session,
    status_key: &str,
    group: &mut ChildGroup,
    logs: &std::path::Path,
) -> anyhow::Result<()> {
    let t_ready = Instant::now();
    while vigna_net::get_one::<FleetStatus>(observer, status_key, Duration::from_secs(1))
        .await
        .ok()
        .flatten()
        .is_none()
    {
        if t_ready.elapsed() > Duration::from_secs(20) {
            group.stop_all(Duration::from_secs(3));
            anyhow::bail!(
                "the coordinator did not answer within 20 s (logs in {})",
                logs.display()
            );
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    Ok(())
}

/// Where the soak's processes run: the binary, the coordinator's endpoint, the logs.
struct SoakProcs<'a> {
    vigna: &'a std::path::Path,
    ep: &'a str,
    logs: &'a std::path::Path,
}

/// Starts the real agent processes, one per [`REAL_AGENTS`], at `time_scale`.
fn spawn_real_agents(
    group: &mut ChildGroup,
    at: &SoakProcs,
    time_scale: f64,
) -> anyhow::Result<()> {
    for (slot, (id, kind)) in REAL_AGENTS.iter().enumerate() {
        group.spawn(
            id,
            at.vigna,
            &[
                "agent".into(),
                "--kind".into(),
                (*kind).into(),
                "--id".into(),
                (*id).into(),
                "--fleet".into(),
                "soak".into(),
                "--connect".into(),
                at.ep.to_owned(),
                "--time-scale".into(),
                time_scale.to_string(),
                "--cache-dir".into(),
                at.logs.join("cache").display().to_string(),
                "--slot".into(),
                slot.to_string(),
            ],
            at.logs,
        )?;
    }
    Ok(())
}

/// The status streams of the simulated agents, as the witness counts them.
type Streams = std::sync::Arc<std::sync::Mutex<BTreeMap<String, Stream>>>;

/// The witness: every status sample on the fleet's keys from a simulated agent, counted per
/// agent into `streams`.
async fn watch_sim_streams(
    witness: &zenoh::Session,
    keys: &FleetKeys,
    streams: Streams,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    witness
        .declare_subscriber(keys.every_agent(AgentKey::Status))
        .callback(move |sample| {
            let Ok(st) = vigna_wire::decode::<AgentStatus>(&sample.payload().to_bytes()) else {
                return;
            };
            if !st.agent.as_str().starts_with("sim-") {
                return;
            }
            let mut map = streams.lock().unwrap_or_else(|e| e.into_inner());
            let s = map.entry(st.agent.as_str().to_owned()).or_default();
            if s.received == 0 {
                s.first = st.seq;
            }
            if st.seq <= s.last {
                s.out_of_order += 1;
            }
            s.last = s.last.max(st.seq);
            s.received += 1;
        })
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))
}

/// The light agents, spread over processes: each process's name and the ids of its agents.
fn spawn_sim_agents(
    group: &mut ChildGroup,
    at: &SoakProcs,
    b: &SoakBench,
) -> anyhow::Result<Vec<(String, Vec<String>)>> {
    let per = b.agents.div_ceil(b.processes);
    let mut procs: Vec<(String, Vec<String>)> = vec![];
    for p in 0..b.processes {
        let first = p * per;
        let count = per.min(b.agents.saturating_sub(first));
        if count == 0 {
            break;
        }
        let name = format!("sim-{p}");
        group.spawn(
            &name,
            at.vigna,
            &[
                "bench".into(),
                "sim-agents".into(),
                "--connect".into(),
                at.ep.to_owned(),
                "--fleet".into(),
                "soak".into(),
                "--first".into(),
                first.to_string(),
                "--count".into(),
                count.to_string(),
                "--rate".into(),
                b.rate_hz.to_string(),
            ],
            at.logs,
        )?;
        procs.push((
            name,
            (first..first + count)
                .map(|i| format!("sim-{i:04}"))
                .collect(),
        ));
    }
    Ok(procs)
}

/// Waits (up to 60 s) until `expected` agents are online; stops the group if they are not.
async fn wait_all_online(
    observer: &zenoh::Session,
    status_key: &str,
    expected: usize,
    group: &mut ChildGroup,
    logs: &std::path::Path,
) -> anyhow::Result<()> {
    let t_online = Instant::now();
    loop {
        if let Ok(Some(s)) =
            vigna_net::get_one::<FleetStatus>(observer, status_key, Duration::from_secs(2)).await
            && s.agents.iter().filter(|a| a.online).count() >= expected
        {
            break;
        }
        if t_online.elapsed() > Duration::from_secs(60) {
            group.stop_all(Duration::from_secs(3));
            anyhow::bail!(
                "not every agent was online within 60 s (logs in {})",
                logs.display()
            );
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    Ok(())
}

/// A fault about to be injected on process `idx` of `procs`, if there is one.
fn fault_on(procs: &[(String, Vec<String>)], what: &'static str, idx: usize) -> Option<SoakFault> {
    let (name, agents) = procs.get(idx)?;
    Some(SoakFault {
        what,
        proc: name.clone(),
        agents: agents.clone(),
        at: Instant::now(),
        detected_ms: None,
        resumed_at: None,
        rejoined_ms: None,
    })
}

/// SIGKILL to the first process at a third of the run, SIGSTOP to the second at a half.
fn inject_faults(
    faults: &mut Vec<SoakFault>,
    procs: &[(String, Vec<String>)],
    group: &mut ChildGroup,
    now: Duration,
    run: Duration,
) {
    if faults.is_empty() && now >= run / 3 {
        if let Some(f) = fault_on(procs, "sigkill", 0)
            && let Some(p) = group.get_mut(&f.proc)
        {
            let _ = p.signal(nix::sys::signal::Signal::SIGKILL);
            faults.push(SoakFault {
                at: Instant::now(),
                ..f
            });
        }
    } else if faults.len() == 1
        && now >= run / 2
        && let Some(f) = fault_on(procs, "sigstop", 1)
        && let Some(p) = group.get_mut(&f.proc)
    {
        let _ = p.signal(nix::sys::signal::Signal::SIGSTOP);
        faults.push(SoakFault {
            at: Instant::now(),
            ..f
        });
    }
}

/// What one status reply says of the faults: when their agents were first seen offline (a hung
/// process is let go then) and when they were seen back.
async fn track_faults(faults: &mut [SoakFault], s: &FleetStatus, group: &mut ChildGroup) {
    for f in faults {
        let all_off = f.agents.iter().all(|id| online_in(s, id) == Some(false));
        if f.detected_ms.is_none() && all_off {
            f.detected_ms = Some(f.at.elapsed().as_secs_f64() * 1e3);
            // a hung process is let go again a second after it was seen offline
            if f.what == "sigstop"
                && let Some(p) = group.get_mut(&f.proc)
            {
                tokio::time::sleep(Duration::from_secs(1)).await;
                let _ = p.signal(nix::sys::signal::Signal::SIGCONT);
                f.resumed_at = Some(Instant::now());
            }
        }
        if let Some(r) = f.resumed_at
            && f.rejoined_ms.is_none()
            && f.agents.iter().all(|id| online_in(s, id) == Some(true))
        {
            f.rejoined_ms = Some(r.elapsed().as_secs_f64() * 1e3);
        }
    }
}

/// What the measured run gathered.
struct SoakMeasured {
    faults: Vec<SoakFault>,
    queries: Vec<f64>,
    series: Vec<serde_json::Value>,
    mem_points: Vec<(f64, f64)>,
    last_status: Option<FleetStatus>,
    failed_queries: u64,
    wall: f64,
}

/// The coordinator's CPU and memory, sampled every `every` over the run.
struct Sampler {
    coord_pid: u32,
    t0: Instant,
    every: Duration,
    next: Duration,
    c_prev: f64,
    t_prev: Instant,
}

impl Sampler {
    /// Takes a sample into `m` if one is due.
    fn sample_if_due(&mut self, m: &mut SoakMeasured) -> anyhow::Result<()> {
        if self.t0.elapsed() < self.next {
            return Ok(());
        }
        let (c, tn) = (cpu_seconds(self.coord_pid)?, Instant::now());
        let rss = rss_mib(self.coord_pid)?;
        let at_s = self.t0.elapsed().as_secs_f64();
        let interval = tn.duration_since(self.t_prev).as_secs_f64();
        let last_status = &m.last_status;
        let ms = last_status.as_ref().map(|s| &s.mission);
        m.series.push(json!({
            "t_s": at_s,
            "cpu_pct_of_one_core": if interval > 0.0 { 100.0 * (c - self.c_prev) / interval } else { 0.0 },
            "rss_mib": rss,
            "phase": ms.and_then(|m| m.phase).map(|p| p.as_str()),
            "tasks_done": ms.map(|m| m.tasks.done),
            "agents_online": last_status.as_ref().map(|s| s.agents.iter().filter(|a| a.online).count()),
        }));
        m.mem_points.push((at_s / 60.0, rss));
        (self.c_prev, self.t_prev) = (c, tn);
        self.next += self.every;
        Ok(())
    }
}

/// The measured run: faults injected on the simulated agents' processes, the status query
/// polled every 50 ms, the coordinator sampled `samples` times.
async fn measure(
    observer: &zenoh::Session,
    status_key: &str,
    group: &mut ChildGroup,
    procs: &[(String, Vec<String>)],
    coord_pid: u32,
    b: &SoakBench,
) -> anyhow::Result<SoakMeasured> {
    let run = Duration::from_secs_f64(b.minutes * 60.0);
    let mut m = SoakMeasured {
        faults: vec![],
        queries: vec![],
        series: vec![],
        mem_points: vec![],
        last_status: None,
        failed_queries: 0,
        wall: 0.0,
    };
    let t0 = Instant::now();
    let mut sampler = Sampler {
        coord_pid,
        t0,
        every: run.div_f64(b.samples as f64),
        next: Duration::ZERO,
        c_prev: cpu_seconds(coord_pid)?,
        t_prev: t0,
    };
    while t0.elapsed() < run {
        inject_faults(&mut m.faults, procs, group, t0.elapsed(), run);
        let t = Instant::now();
        match vigna_net::get_one::<FleetStatus>(observer, status_key, Duration::from_secs(2)).await
        {
            Ok(Some(s)) => {
                m.queries.push(t.elapsed().as_secs_f64() * 1e6);
                track_faults(&mut m.faults, &s, group).await;
                m.last_status = Some(s);
            }
            _ => m.failed_queries += 1,
        }
        sampler.sample_if_due(&mut m)?;
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    m.wall = t0.elapsed().as_secs_f64();
    Ok(m)
}

/// SIGCONT to every process stopped and not let go yet.
fn resume_stopped(faults: &[SoakFault], group: &mut ChildGroup) {
    for f in faults {
        if f.what == "sigstop"
            && f.resumed_at.is_none()
            && let Some(p) = group.get_mut(&f.proc)
        {
            let _ = p.signal(nix::sys::signal::Signal::SIGCONT);
        }
    }
}

/// Losses on the streams of the agents no fault touched.
struct StreamLosses {
    expected: u64,
    received: u64,
    out_of_order: u64,
    silent: usize,
}

/// Losses on the streams of the agents no fault touched: the seq numbers not received.
fn stream_losses(
    procs: &[(String, Vec<String>)],
    faults: &[SoakFault],
    streams: &BTreeMap<String, Stream>,
) -> StreamLosses {
    let faulted: std::collections::BTreeSet<&String> =
        faults.iter().flat_map(|f| f.agents.iter()).collect();
    let mut l = StreamLosses {
        expected: 0,
        received: 0,
        out_of_order: 0,
        silent: 0,
    };
    for (_, ids) in procs {
        for id in ids.iter().filter(|id| !faulted.contains(id)) {
            match streams.get(id) {
                Some(s) => {
                    l.expected += s.last - s.first + 1;
                    l.received += s.received - s.out_of_order;
                    l.out_of_order += s.out_of_order;
                }
                None => l.silent += 1,
            }
        }
    }
    l
}

/// The coordinator's part of the report: the series, CPU, and memory (the slope after the
/// first sample, which is start-up, and first against last).
fn coordinator_report(
    series: &[serde_json::Value],
    mem_points: &[(f64, f64)],
) -> serde_json::Value {
    let steady: Vec<(f64, f64)> = mem_points.iter().skip(1).copied().collect();
    let cpu: Vec<f64> = series
        .iter()
        .skip(1)
        .filter_map(|s| s["cpu_pct_of_one_core"].as_f64())
        .collect();
    json!({
        "series": series,
        "cpu_pct_of_one_core_mean": cpu.iter().sum::<f64>() / (cpu.len().max(1) as f64),
        "cpu_pct_of_one_core_max": cpu.iter().copied().fold(0.0, f64::max),
        "rss_mib_first": mem_points.first().map(|p| p.1),
        "rss_mib_last": mem_points.last().map(|p| p.1),
        "rss_mib_max": mem_points.iter().map(|p| p.1).fold(0.0, f64::max),
        "rss_growth_mib_per_min_after_start": slope(&steady),
    })
}

/// The soak's JSON report.
fn soak_report(
    b: &SoakBench,
    processes: usize,
    time_scale: f64,
    m: SoakMeasured,
    final_status: Option<&FleetStatus>,
    l: &StreamLosses,
) -> serde_json::Value {
    let mission = final_status.map(|s| {
        json!({
            "phase": s.mission.phase.map(|p| p.as_str()),
            "finished": s.mission.finished,
            "tasks_done": s.mission.tasks.done,
            "tasks_total": s.mission.tasks.total,
        })
    });
    json!({
        "bench": "soak",
        "light_agents": b.agents,
        "light_agents_are": format!("zenoh client sessions (agent profile, 2 s lease) in {processes} processes, each with its liveliness token"),
        "real_agents": REAL_AGENTS.iter().map(|(id, _)| *id).collect::<Vec<_>>(),
        "rate_hz": b.rate_hz,
        "minutes": m.wall / 60.0,
        "agents_time_scale": time_scale,
        "mission": mission,
        "coordinator": coordinator_report(&m.series, &m.mem_points),
        "status_query_under_load": summary(m.queries),
        "status_queries_unanswered": m.failed_queries,
        "status_reply_agents": final_status.map(|s| s.agents.len()),
        "messages": {
            "witness_expected": l.expected,
            "witness_received": l.received,
            "witness_lost": l.expected.saturating_sub(l.received),
            "witness_out_of_order": l.out_of_order,
            "agents_never_heard": l.silent,
            "coordinator_refused": final_status.map(|s| json!({
                "status": s.dropped.status, "events": s.dropped.events, "other": s.dropped.other,
            })),
        },
        "faults": m.faults.iter().map(|f| json!({
            "what": f.what,
            "process": f.proc,
            "agents": f.agents.len(),
            "detected_offline_ms": f.detected_ms,
            "rejoined_after_sigcont_ms": f.rejoined_ms,
            "poll_interval_ms": 50,
        })).collect::<Vec<_>>(),
    })
}

/// `vigna bench soak`: see [`BenchCommand::Soak`].
pub async fn soak(b: SoakBench) -> anyhow::Result<()> {
    let vigna = vigna_exe()?;
    let logs = std::env::temp_dir().join(format!("vigna-bench-soak-{}", std::process::id()));
    std::fs::create_dir_all(&logs).map_err(|e| anyhow::anyhow!("{}: {e}", logs.display()))?;
    // the demo's mission takes about 600 simulated seconds: stretch it over about the run
    let time_scale = b
        .time_scale
        .unwrap_or_else(|| (10.0 / b.minutes).clamp(1.0, 20.0));
    let fleet_file = write_fleet_file(&logs)?;
    let ep = format!("tcp/127.0.0.1:{}", free_port()?);
    let at = SoakProcs {
        vigna: &vigna,
        ep: &ep,
        logs: &logs,
    };
    let mut group = ChildGroup::new();
    let coord_pid = spawn_coordinator(&mut group, &vigna, &ep, Some(&fleet_file), &logs)?;
    let observer = client(&ep).await?;
    let keys = FleetKeys::new(&FleetId::new("soak")?);
    let status_key = keys.status();
    wait_for_coordinator(&observer, &status_key, &mut group, &logs).await?;
    spawn_real_agents(&mut group, &at, time_scale)?;
    let streams: Streams = Default::default();
    let witness = client(&ep).await?;
    let _sub = watch_sim_streams(&witness, &keys, streams.clone()).await?;
    let procs = spawn_sim_agents(&mut group, &at, &b)?;
    // all online, then the run begins
    let expected = b.agents + REAL_AGENTS.len();
    wait_all_online(&observer, &status_key, expected, &mut group, &logs).await?;

    let mut m = measure(&observer, &status_key, &mut group, &procs, coord_pid, &b).await?;
    let final_status =
        vigna_net::get_one::<FleetStatus>(&observer, &status_key, Duration::from_secs(2))
            .await
            .ok()
            .flatten()
            .or(m.last_status.take());
    resume_stopped(&m.faults, &mut group);
    let streams = streams.lock().unwrap_or_else(|e| e.into_inner()).clone();
    let _ = witness.close().await;
    let _ = observer.close().await;
    group.stop_all(Duration::from_secs(5));

    let losses = stream_losses(&procs, &m.faults, &streams);
    let out = soak_report(
        &b,
        procs.len(),
        time_scale,
        m,
        final_status.as_ref(),
        &losses,
    );
    println!("{}", vigna_wire::json::to_string_pretty(&out)?);
    let _ = std::fs::remove_dir_all(&logs);
    Ok(())
}
