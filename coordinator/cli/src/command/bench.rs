//! `vigna bench runtime`: the status query's round trip against a raw zenoh `get` on a trivial
//! queryable (both served by a router process one hop away), and the coordinator's CPU share while
//! simulated agents publish status. `vigna bench map-fetch`: a real coordinator's built map fetched
//! at once by many agent sessions, each decoding it and checking its hash. Prints JSON. Wall-clock
//! timing lives here and nowhere else.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use serde_json::json;
use vigna_domain::stats::percentile;
use vigna_domain::{AgentId, Enu, FleetId, GeoPoint, VehicleKind};
use vigna_net::{SessionSpec, build_config, profiles};
use vigna_wire::messages::{AgentState, AgentStatus, Pose};
use vigna_wire::{AgentKey, FleetKeys, encode};

use crate::supervisor::{ChildGroup, free_port, vigna_exe};

#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// A coordinator's built map (the Barolo parcel, a few MB) fetched at once by 20 agent
    /// sessions, each decoding it and checking its hash: time until all hold it.
    MapFetch {
        /// Print JSON only (the figures go to stdout either way).
        #[arg(long)]
        json: bool,
        /// Agent sessions fetching at once.
        #[arg(long, default_value_t = 20)]
        agents: usize,
        /// Timed rounds (after one warm-up round).
        #[arg(long, default_value_t = 10)]
        rounds: usize,
        /// Points per m² of the simulated cloud the map is built from.
        #[arg(long, default_value_t = 1500.0)]
        density: f64,
    },
    /// Status query round trip against raw zenoh, and the coordinator's CPU share under 100
    /// agents publishing at 10 Hz.
    Runtime {
        /// Print JSON only (the figures go to stdout either way).
        #[arg(long)]
        json: bool,
        /// Number of queries for the round-trip figures.
        #[arg(long, default_value_t = 2000)]
        queries: usize,
        /// Simulated agents for the CPU figure.
        #[arg(long, default_value_t = 100)]
        agents: usize,
        /// Their status rate (Hz).
        #[arg(long, default_value_t = 10.0)]
        rate: f64,
        /// Length of the CPU measurement (s).
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
    },
    /// Tube-MPC step time (p50/p99) and the offline tube computation, on the fixed-wing's
    /// synthetic survey under 1 m/s turbulence.
    Survey {
        #[arg(long)]
        json: bool,
        /// Control steps per run.
        #[arg(long, default_value_t = 5000)]
        steps: usize,
        /// Identical replays (the per-step minimum over replays filters pre-emption).
        #[arg(long, default_value_t = 3)]
        runs: usize,
    },
    /// RRT* on the vineyard U-turn problem (geometric and kinematic), the DWA step and the
    /// wheel-speed QP. About a minute with the defaults.
    Planner {
        #[arg(long)]
        json: bool,
        /// Seeded runs per mode.
        #[arg(long, default_value_t = 20)]
        runs: usize,
        /// Time limit of each run (ms).
        #[arg(long, default_value_t = 1000)]
        time_limit_ms: u64,
    },
    /// Quadrotor MPC step time, 12 states, 4 inputs, horizon 20, box limits.
    Mpc {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value_t = 3000)]
        steps: usize,
    },
    /// Task allocation: 17 passes / 4 vehicles against the exact optimum, 2000 tasks / 100
    /// vehicles with the gap to a lower bound.
    Alloc {
        #[arg(long)]
        json: bool,
    },
    /// The map-build pipeline on a simulated Barolo cloud: points per second and peak memory.
    Map {
        #[arg(long)]
        json: bool,
        /// Points per square metre of the simulated cloud (the paper's is 1500).
        #[arg(long, default_value_t = 1500.0)]
        density: f64,
    },
    /// (internal) A trivial zenoh queryable in router mode: the raw baseline of `bench runtime`.
    #[command(hide = true)]
    EchoServer {
        #[arg(long)]
        listen: String,
    },
}

/// Runs one benchmark.
pub async fn run(which: BenchCommand) -> anyhow::Result<()> {
    match which {
        BenchCommand::Runtime {
            json: _,
            queries,
            agents,
            rate,
            seconds,
        } => {
            runtime(RuntimeBench {
                queries,
                agents,
                rate_hz: rate,
                seconds,
            })
            .await
        }
        BenchCommand::EchoServer { listen } => echo_server(&listen).await,
        BenchCommand::MapFetch {
            json: _,
            agents,
            rounds,
            density,
        } => {
            if !(1..=1000).contains(&agents) || rounds == 0 || rounds > 1000 {
                anyhow::bail!(
                    "--agents takes 1..=1000 and --rounds 1..=1000, got {agents} and {rounds}"
                );
            }
            if !(density.is_finite() && density > 0.0 && density <= 5000.0) {
                anyhow::bail!("--density takes a number in (0, 5000], got {density}");
            }
            map_fetch(MapFetchBench {
                agents,
                rounds,
                density_per_m2: density,
            })
            .await
        }
        BenchCommand::Survey {
            json: _,
            steps,
            runs,
        } => print(
            &vigna_fixedwing::bench::tube_mpc_bench(steps, runs, 1)
                .map_err(|e| anyhow::anyhow!("{e}"))?,
        ),
        BenchCommand::Planner {
            json: _,
            runs,
            time_limit_ms,
        } => {
            let cfg = vigna_ugv::bench::BenchConfig {
                runs,
                time_limit: Duration::from_millis(time_limit_ms),
                ..Default::default()
            };
            print(&vigna_ugv::bench::bench_planner(&cfg))
        }
        BenchCommand::Mpc { json: _, steps } => {
            print(&vigna_quadrotor::bench::bench_mpc(steps, 1).map_err(|e| anyhow::anyhow!("{e}"))?)
        }
        BenchCommand::Alloc { json: _ } => {
            print(&vigna_alloc::bench::run().map_err(|e| anyhow::anyhow!("{e}"))?)
        }
        BenchCommand::Map { json: _, density } => print(
            &vigna_mapping::bench::run_map_bench(density, 1).map_err(|e| anyhow::anyhow!("{e}"))?,
        ),
    }
}

pub struct RuntimeBench {
    pub queries: usize,
    pub agents: usize,
    pub rate_hz: f64,
    pub seconds: f64,
}

const ECHO_KEY: &str = "bench/echo";

/// Prints a phase crate's benchmark figures as JSON on stdout.
pub fn print<T: serde::Serialize>(figures: &T) -> anyhow::Result<()> {
    println!("{}", vigna_wire::json::to_string_pretty(figures)?);
    Ok(())
}

/// A router with one queryable answering 64 bytes: the baseline.
pub async fn echo_server(listen: &str) -> anyhow::Result<()> {
    if !vigna_net::exit_with_parent() {
        return Ok(());
    }
    let spec = SessionSpec {
        listen: vec![listen.to_owned()],
        ..Default::default()
    };
    let session = vigna_net::open(build_config(profiles::COORDINATOR, &spec)?).await?;
    let q = session
        .declare_queryable(ECHO_KEY)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let payload = vec![7u8; 64];
    let shutdown = vigna_net::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            r = q.recv_async() => match r {
                Ok(query) => { let _ = query.reply(ECHO_KEY, payload.clone()).await; }
                Err(_) => break,
            },
            () = &mut shutdown => break,
        }
    }
    Ok(())
}

async fn client(endpoint: &str) -> anyhow::Result<zenoh::Session> {
    let spec = SessionSpec {
        connect: vec![endpoint.to_owned()],
        ..Default::default()
    };
    let mut config = build_config(profiles::CLIENT, &spec)?;
    config
        .insert_json5("connect/timeout_ms", "{ client: 10000 }")
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(vigna_net::open(config).await?)
}

/// One `get` round trip in µs, and the reply's size.
async fn round_trip(session: &zenoh::Session, selector: &str) -> anyhow::Result<(f64, usize)> {
    let t = Instant::now();
    let replies = session
        .get(selector)
        .timeout(Duration::from_secs(5))
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut size = 0;
    while let Ok(r) = replies.recv_async().await {
        if let Ok(s) = r.result() {
            size = s.payload().len();
        }
    }
    if size == 0 {
        anyhow::bail!("no reply on {selector}");
    }
    Ok((t.elapsed().as_secs_f64() * 1e6, size))
}

fn summary(mut v: Vec<f64>) -> serde_json::Value {
    v.sort_by(f64::total_cmp);
    json!({ "n": v.len(), "p50_us": percentile(&v, 0.5), "p99_us": percentile(&v, 0.99), "max_us": v.last() })
}

/// utime + stime of a process, in seconds.
fn cpu_seconds(pid: u32) -> anyhow::Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    // Fields after the command name (which may hold spaces) start after the last ')'.
    let rest = stat
        .rsplit_once(')')
        .map(|(_, r)| r)
        .ok_or_else(|| anyhow::anyhow!("bad /proc stat"))?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields
        .get(11)
        .and_then(|u| u.parse::<f64>().ok())
        .unwrap_or(0.0)
        + fields
            .get(12)
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap_or(0.0);
    let hz = nix::unistd::sysconf(nix::unistd::SysconfVar::CLK_TCK)
        .ok()
        .flatten()
        .unwrap_or(100) as f64;
    Ok(ticks / hz)
}

fn sim_status(id: &AgentId, seq: u64) -> AgentStatus {
    let mut figures = BTreeMap::new();
    figures.insert("cte_m".into(), 0.02);
    AgentStatus {
        agent: id.clone(),
        kind: VehicleKind::Ugv4ws,
        incarnation: 1,
        seq,
        sim_time_s: seq as f64 * 0.1,
        state: AgentState::Working,
        task: None,
        task_epoch: 0,
        progress: 0.5,
        battery: 0.8,
        pose: Pose {
            enu: Enu::new(1.0, 2.0, 280.0),
            geo: GeoPoint::new(44.6, 7.9, 280.0),
            yaw_deg: 10.0,
        },
        speed_mps: 1.2,
        map_version: Some(1),
        held_events: 0,
        figures,
        envelope: None,
    }
}

pub async fn runtime(b: RuntimeBench) -> anyhow::Result<()> {
    let vigna = vigna_exe()?;
    let logs = std::env::temp_dir().join(format!("vigna-bench-{}", std::process::id()));
    let (p1, p2) = (free_port()?, free_port()?);
    let (coord_ep, echo_ep) = (format!("tcp/127.0.0.1:{p1}"), format!("tcp/127.0.0.1:{p2}"));
    let mut group = ChildGroup::new();
    let coord_pid = group
        .spawn(
            "coordinator",
            &vigna,
            &[
                "coordinator".into(),
                "--listen".into(),
                coord_ep.clone(),
                "--http".into(),
                "off".into(),
                "--ledger".into(),
                logs.join("ledger.redb").display().to_string(),
                "--new-mission".into(),
            ],
            &logs,
        )?
        .child
        .id();
    group.spawn(
        "echo",
        &vigna,
        &[
            "bench".into(),
            "echo-server".into(),
            "--listen".into(),
            echo_ep.clone(),
        ],
        &logs,
    )?;
    let s_coord = client(&coord_ep).await?;
    let s_echo = client(&echo_ep).await?;
    let fleet = FleetId::new("demo")?;
    let keys = FleetKeys::new(&fleet);
    let status_key = keys.status();

    // The routers accept connections a moment before their queryables are declared.
    let ready = Instant::now();
    while round_trip(&s_coord, &status_key).await.is_err()
        || round_trip(&s_echo, ECHO_KEY).await.is_err()
    {
        if ready.elapsed() > Duration::from_secs(15) {
            anyhow::bail!(
                "the coordinator or the echo server did not answer within 15 s (logs in {})",
                logs.display()
            );
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // Warm up both paths, then alternate so both see the same machine state.
    for _ in 0..200 {
        round_trip(&s_coord, &status_key).await?;
        round_trip(&s_echo, ECHO_KEY).await?;
    }
    let (mut st, mut raw) = (Vec::with_capacity(b.queries), Vec::with_capacity(b.queries));
    let (mut status_bytes, mut raw_bytes) = (0, 0);
    for _ in 0..b.queries {
        let (t, n) = round_trip(&s_coord, &status_key).await?;
        st.push(t);
        status_bytes = n;
        let (t, n) = round_trip(&s_echo, ECHO_KEY).await?;
        raw.push(t);
        raw_bytes = n;
    }
    let ratio_p50 = {
        let (mut a, mut r) = (st.clone(), raw.clone());
        a.sort_by(f64::total_cmp);
        r.sort_by(f64::total_cmp);
        percentile(&a, 0.5)
            .zip(percentile(&r, 0.5))
            .map(|(a, r)| a / r)
    };

    // 100 simulated agents, each its own client session, publishing status at the rate.
    let mut sessions = Vec::with_capacity(b.agents);
    for _ in 0..b.agents {
        sessions.push(client(&coord_ep).await?);
    }
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let period = Duration::from_secs_f64(1.0 / b.rate_hz.max(0.1));
    let mut tasks = vec![];
    for (i, s) in sessions.iter().enumerate() {
        let id = AgentId::new(format!("sim-{i:03}"))?;
        let key = keys.agent(&id, AgentKey::Status);
        let token = s
            .liveliness()
            .declare_token(keys.agent(&id, AgentKey::Alive))
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let publisher = s
            .declare_publisher(key)
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let stop = stop.clone();
        tasks.push(tokio::spawn(async move {
            let _token = token;
            let mut tick = tokio::time::interval(period);
            let mut seq = 0;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                tick.tick().await;
                seq += 1;
                if let Ok(bytes) = encode(&sim_status(&id, seq)) {
                    let _ = publisher.put(bytes).await;
                }
            }
        }));
    }
    tokio::time::sleep(Duration::from_secs(2)).await;
    let c0 = cpu_seconds(coord_pid)?;
    let t0 = Instant::now();
    let mut loaded = vec![];
    while t0.elapsed().as_secs_f64() < b.seconds {
        let (t, _) = round_trip(&s_coord, &status_key).await?;
        loaded.push(t);
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds(coord_pid)? - c0;
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for t in tasks {
        let _ = t.await;
    }
    for s in sessions {
        let _ = s.close().await;
    }
    let _ = s_coord.close().await;
    let _ = s_echo.close().await;
    group.stop_all(Duration::from_secs(3));
    let _ = std::fs::remove_dir_all(&logs);

    let cpu_pct = 100.0 * cpu / wall;
    let out = json!({
        "bench": "runtime",
        "status_query": summary(st),
        "status_reply_bytes": status_bytes,
        "raw_zenoh_get": summary(raw),
        "raw_reply_bytes": raw_bytes,
        "status_over_raw_p50": ratio_p50,
        "target_status_over_raw_p50": 1.5,
        "load": {
            "agents": b.agents,
            "rate_hz": b.rate_hz,
            "seconds": wall,
            "coordinator_cpu_pct_of_one_core": cpu_pct,
            "target_cpu_pct": 5.0,
            "status_query_under_load": summary(loaded),
        },
    });
    println!("{}", vigna_wire::json::to_string_pretty(&out)?);
    Ok(())
}

pub struct MapFetchBench {
    pub agents: usize,
    pub rounds: usize,
    pub density_per_m2: f64,
}

/// One agent's fetch of `key`, as an agent does it: `get`, decode, check the hash. Its time, s.
async fn fetch_verified(session: zenoh::Session, key: String, t0: Instant) -> anyhow::Result<f64> {
    let m: vigna_wire::messages::MapResource =
        vigna_net::get_one(&session, &key, Duration::from_secs(10))
            .await
            .map_err(anyhow::Error::msg)?
            .ok_or_else(|| anyhow::anyhow!("nobody answered {key}"))?;
    if vigna_wire::map_hash(&m.map) != m.hash {
        anyhow::bail!("{key}: the map's hash does not match its content");
    }
    Ok(t0.elapsed().as_secs_f64())
}

/// A coordinator process builds the Barolo map (no vehicles, so the mission stops there) and
/// serves it; `agents` client sessions then fetch it all at once, `rounds` times.
pub async fn map_fetch(b: MapFetchBench) -> anyhow::Result<()> {
    let vigna = vigna_exe()?;
    let logs = std::env::temp_dir().join(format!("vigna-bench-map-{}", std::process::id()));
    std::fs::create_dir_all(&logs).map_err(|e| anyhow::anyhow!("{}: {e}", logs.display()))?;
    let fleet_file = logs.join("fleet.toml");
    std::fs::write(
        &fleet_file,
        format!(
            "fleet = \"bench\"\nwait_for_fleet_s = 0.0\nmap_density_per_m2 = {:?}\n",
            b.density_per_m2
        ),
    )?;
    let ep = format!("tcp/127.0.0.1:{}", free_port()?);
    let mut group = ChildGroup::new();
    group.spawn(
        "coordinator",
        &vigna,
        &[
            "coordinator".into(),
            "--listen".into(),
            ep.clone(),
            "--http".into(),
            "off".into(),
            "--fleet-file".into(),
            fleet_file.display().to_string(),
            "--ledger".into(),
            logs.join("ledger.redb").display().to_string(),
            "--new-mission".into(),
        ],
        &logs,
    )?;
    let watcher = client(&ep).await?;
    let keys = FleetKeys::new(&FleetId::new("bench")?);
    // wait for the built map (version 2; the prior map is version 1)
    let t_build = Instant::now();
    let version = loop {
        let mission: Option<vigna_wire::messages::MissionStatus> =
            vigna_net::get_one(&watcher, &keys.mission(), Duration::from_secs(2))
                .await
                .unwrap_or(None);
        if let Some(v) = mission.and_then(|m| m.map_version).filter(|v| *v >= 2) {
            break v;
        }
        if t_build.elapsed() > Duration::from_secs(120) {
            group.stop_all(Duration::from_secs(3));
            anyhow::bail!("no built map within 120 s (logs in {})", logs.display());
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    let key = keys.map(version);
    let mut sessions = Vec::with_capacity(b.agents);
    for _ in 0..b.agents {
        sessions.push(client(&ep).await?);
    }
    let bytes = {
        let replies = watcher
            .get(&key)
            .timeout(Duration::from_secs(10))
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let reply = replies
            .recv_async()
            .await
            .map_err(|e| anyhow::anyhow!("{key}: {e}"))?;
        reply
            .result()
            .map(|s| s.payload().len())
            .map_err(|_| anyhow::anyhow!("{key}: error reply"))?
    };
    let (mut all, mut each) = (Vec::new(), Vec::new());
    // round 0 warms the connections up and is not counted
    for round in 0..=b.rounds {
        let t0 = Instant::now();
        let mut set = tokio::task::JoinSet::new();
        for s in &sessions {
            set.spawn(fetch_verified(s.clone(), key.clone(), t0));
        }
        let mut times = Vec::with_capacity(sessions.len());
        while let Some(r) = set.join_next().await {
            times.push(r.map_err(|e| anyhow::anyhow!("{e}"))??);
        }
        if round > 0 {
            all.push(t0.elapsed().as_secs_f64() * 1e6);
            each.extend(times.iter().map(|t| t * 1e6));
        }
    }
    for s in sessions {
        let _ = s.close().await;
    }
    let _ = watcher.close().await;
    group.stop_all(Duration::from_secs(3));
    let _ = std::fs::remove_dir_all(&logs);
    let out = json!({
        "bench": "map-fetch",
        "map_version": version,
        "map_bytes": bytes,
        "density_per_m2": b.density_per_m2,
        "agents": b.agents,
        "rounds": b.rounds,
        "all_agents_verified": summary(all),
        "one_agent_verified": summary(each),
        "target_all_agents_us": 1e6,
    });
    println!("{}", vigna_wire::json::to_string_pretty(&out)?);
    Ok(())
}
