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
        /// A larger estate: the Barolo parcel scaled by this factor in each direction (rows,
        /// their length, the terrain), so the map grows about with its square; 3.4 gives a
        /// map of about 20 MB (use a lower --density: the cloud grows the same way).
        #[arg(long, default_value_t = 1.0)]
        estate_scale: f64,
    },
    /// A soak: a coordinator running a real mission (real agent processes), plus light
    /// simulated agents (zenoh client sessions in a few processes of their own) publishing
    /// status at 10 Hz; the coordinator's CPU and memory over time, the status query under that
    /// load, lost and refused messages, and how fast agents killed (SIGKILL) or hung (SIGSTOP)
    /// during the run are seen offline.
    Soak {
        /// Print JSON only (the figures go to stdout either way).
        #[arg(long)]
        json: bool,
        /// Light simulated agents.
        #[arg(long, default_value_t = 100)]
        agents: usize,
        /// Length of the run, minutes (fractions allowed: 0.2 is 12 s).
        #[arg(long, default_value_t = 10.0)]
        minutes: f64,
        /// Status rate of each simulated agent (Hz).
        #[arg(long, default_value_t = 10.0)]
        rate: f64,
        /// Processes the simulated agents are spread over (one is killed, one stopped).
        #[arg(long, default_value_t = 4)]
        processes: usize,
        /// Samples of CPU and memory over the run.
        #[arg(long, default_value_t = 20)]
        samples: usize,
        /// Simulated seconds per wall second of the real agents (default: the mission is
        /// stretched over about the run, between 1 and 20).
        #[arg(long)]
        time_scale: Option<f64>,
    },
    /// (internal) Light simulated agents for `bench soak`: client sessions publishing status.
    #[command(hide = true)]
    SimAgents {
        #[arg(long)]
        connect: String,
        #[arg(long)]
        fleet: FleetId,
        #[arg(long)]
        first: usize,
        #[arg(long)]
        count: usize,
        #[arg(long)]
        rate: f64,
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
    /// synthetic survey under 1 m/s turbulence, a 2 m/s mean wind and 1.5 m/s gusts: the
    /// active-set solver and clarabel side by side.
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
    /// RRT* on the vineyard U-turn problem: the kinematic planner with exact Dubins and
    /// Reeds–Shepp steering (with and without the quartile heuristic), the geometric mode, the
    /// DWA step and the wheel-speed QP; every run read at 10, 100 and 1000 ms. A few minutes
    /// with the defaults.
    Planner {
        #[arg(long)]
        json: bool,
        /// Seeded runs per variant.
        #[arg(long, default_value_t = 20)]
        runs: usize,
        /// Time limit of each run (ms).
        #[arg(long, default_value_t = 1000)]
        time_limit_ms: u64,
        /// OMPL's planners on the same problem in the same run: the path of the anchor binary
        /// built from shared/anchors/vineyard_ompl_kin.cpp (Debian's libompl-dev).
        #[arg(long, value_name = "PATH")]
        ompl: Option<std::path::PathBuf>,
        /// Skip the runs without the quartile heuristic.
        #[arg(long)]
        no_ablation: bool,
    },
    /// Quadrotor MPC step time, 12 states, 4 inputs, horizon 20, box limits: the controller in
    /// closed loop on the nonlinear plant in gusty wind, the active-set solver and clarabel side
    /// by side, every step replayed through clarabel.
    Mpc {
        #[arg(long)]
        json: bool,
        /// At least this many steps per solver and scenario (whole missions are flown).
        #[arg(long, default_value_t = 3000)]
        steps: usize,
    },
    /// Task allocation: 17 passes / 4 vehicles against the exact optimum, 2000 tasks / 100
    /// vehicles with the gap to a lower bound, a repair after losing vehicles.
    Alloc {
        #[arg(long)]
        json: bool,
        /// Write the large instance as JSON (tasks, vehicles, travel costs) for other solvers.
        #[arg(long, value_name = "FILE")]
        export: Option<std::path::PathBuf>,
        /// Also solve the large instance with Google OR-Tools' routing solver (python3 with
        /// the `ortools` package) and put its makespans beside ours.
        #[arg(long)]
        ortools: bool,
        /// OR-Tools' time limits, s.
        #[arg(long, value_delimiter = ',', default_values_t = [1.0, 10.0])]
        ortools_limits: Vec<f64>,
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
        BenchCommand::Soak {
            json: _,
            agents,
            minutes,
            rate,
            processes,
            samples,
            time_scale,
        } => {
            if !(1..=2000).contains(&agents)
                || !(1..=64).contains(&processes)
                || !(1..=10_000).contains(&samples)
            {
                anyhow::bail!(
                    "--agents takes 1..=2000, --processes 1..=64 and --samples 1..=10000, got {agents}, {processes} and {samples}"
                );
            }
            if !(minutes.is_finite() && minutes > 0.0 && minutes <= 24.0 * 60.0) {
                anyhow::bail!("--minutes takes a number in (0, 1440], got {minutes}");
            }
            if !(rate.is_finite() && rate > 0.0 && rate <= 100.0) {
                anyhow::bail!("--rate takes Hz in (0, 100], got {rate}");
            }
            if let Some(t) = time_scale
                && !(t.is_finite() && t > 0.0 && t <= 100.0)
            {
                anyhow::bail!("--time-scale takes a number in (0, 100], got {t}");
            }
            soak(SoakBench {
                agents,
                minutes,
                rate_hz: rate,
                processes: processes.min(agents),
                samples,
                time_scale,
            })
            .await
        }
        BenchCommand::SimAgents {
            connect,
            fleet,
            first,
            count,
            rate,
        } => sim_agents(&connect, &fleet, first, count, rate).await,
        BenchCommand::MapFetch {
            json: _,
            agents,
            rounds,
            density,
            estate_scale,
        } => {
            if !(estate_scale.is_finite() && (0.5..=10.0).contains(&estate_scale)) {
                anyhow::bail!("--estate-scale takes a number in [0.5, 10], got {estate_scale}");
            }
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
                estate_scale,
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
            ompl,
            no_ablation,
        } => {
            let cfg = vigna_ugv::bench::BenchConfig {
                runs,
                time_limit: Duration::from_millis(time_limit_ms),
                ompl_anchor: ompl,
                quartile_ablation: !no_ablation,
                ..Default::default()
            };
            print(&vigna_ugv::bench::bench_planner(&cfg))
        }
        BenchCommand::Mpc { json: _, steps } => {
            print(&vigna_quadrotor::bench::bench_mpc(steps, 1).map_err(|e| anyhow::anyhow!("{e}"))?)
        }
        BenchCommand::Alloc {
            json: _,
            export,
            ortools,
            ortools_limits,
        } => {
            if ortools_limits
                .iter()
                .any(|t| !(t.is_finite() && *t > 0.0 && *t <= 3600.0))
            {
                anyhow::bail!(
                    "--ortools-limits takes seconds in (0, 3600], got {ortools_limits:?}"
                );
            }
            let opts = vigna_alloc::bench::BenchOptions {
                export,
                ortools,
                ortools_limits_s: ortools_limits,
            };
            print(&vigna_alloc::bench::run_with(&opts).map_err(|e| anyhow::anyhow!("{e}"))?)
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
    // 64 bytes, or `?bytes=N` (up to 64 MiB): the same size as a reply it is compared with;
    // each size is allocated once and its replies share the buffer
    let mut payloads: BTreeMap<usize, zenoh::bytes::ZBytes> = BTreeMap::new();
    let shutdown = vigna_net::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            r = q.recv_async() => match r {
                Ok(query) => {
                    let n = echo_size(query.parameters().as_str());
                    let payload = payloads
                        .entry(n)
                        .or_insert_with(|| zenoh::bytes::ZBytes::from(vec![7u8; n]))
                        .clone();
                    tokio::spawn(async move { let _ = query.reply(ECHO_KEY, payload).await; });
                }
                Err(_) => break,
            },
            () = &mut shutdown => break,
        }
    }
    Ok(())
}

/// The reply size a query to the echo server asks for: `bytes=N`, else 64.
fn echo_size(parameters: &str) -> usize {
    parameters
        .split(';')
        .find_map(|kv| kv.strip_prefix("bytes="))
        .and_then(|n| n.parse::<usize>().ok())
        .map_or(64, |n| n.clamp(1, 64 << 20))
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
    // Under load the status reply carries every agent: compared with a raw get of 64 bytes and
    // with a raw get of the same size, alternating so that all three see the same machine.
    let (mut loaded, mut loaded_raw, mut loaded_raw_same) = (vec![], vec![], vec![]);
    let mut loaded_bytes = 0;
    while t0.elapsed().as_secs_f64() < b.seconds {
        let (t, n) = round_trip(&s_coord, &status_key).await?;
        loaded.push(t);
        loaded_bytes = n;
        let (t, _) = round_trip(&s_echo, ECHO_KEY).await?;
        loaded_raw.push(t);
        let (t, _) = round_trip(&s_echo, &format!("{ECHO_KEY}?bytes={loaded_bytes}")).await?;
        loaded_raw_same.push(t);
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let p50 = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        percentile(&v, 0.5).unwrap_or(f64::NAN)
    };
    let loaded_ratio = p50(&loaded) / p50(&loaded_raw);
    let loaded_ratio_same = p50(&loaded) / p50(&loaded_raw_same);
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
            "status_reply_bytes_under_load": loaded_bytes,
            "raw_zenoh_get_under_load": summary(loaded_raw),
            "raw_zenoh_get_same_size_under_load": summary(loaded_raw_same),
            "status_over_raw_p50_under_load": loaded_ratio,
            "status_over_raw_same_size_p50_under_load": loaded_ratio_same,
        },
    });
    println!("{}", vigna_wire::json::to_string_pretty(&out)?);
    Ok(())
}

pub struct MapFetchBench {
    pub agents: usize,
    pub rounds: usize,
    pub density_per_m2: f64,
    pub estate_scale: f64,
}

/// One agent's fetch of `key`, as an agent does it (`vigna_net::fetch_map`: `get`, decode, the
/// hash checked over the received bytes). Its time, s.
async fn fetch_verified(session: zenoh::Session, key: String, t0: Instant) -> anyhow::Result<f64> {
    vigna_net::fetch_map(&session, &key, Duration::from_secs(10))
        .await
        .map_err(anyhow::Error::msg)?;
    Ok(t0.elapsed().as_secs_f64())
}

/// A raw `get` of `selector`, the payload taken as one buffer (`to_bytes`), nothing decoded. s.
async fn fetch_raw(session: zenoh::Session, selector: String, t0: Instant) -> anyhow::Result<f64> {
    let replies = session
        .get(&selector)
        .timeout(Duration::from_secs(10))
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let reply = replies
        .recv_async()
        .await
        .map_err(|_| anyhow::anyhow!("nobody answered {selector}"))?;
    let n = reply
        .result()
        .map(|s| s.payload().to_bytes().len())
        .map_err(|_| anyhow::anyhow!("{selector}: error reply"))?;
    if n == 0 {
        anyhow::bail!("{selector}: empty reply");
    }
    Ok(t0.elapsed().as_secs_f64())
}

/// Every session fetches at once with `f`, `rounds` times after one warm-up round: the time
/// until all of them hold it (µs, one per round) and each one's time (µs).
async fn rounds_of<F, Fut>(
    sessions: &[zenoh::Session],
    rounds: usize,
    f: F,
) -> anyhow::Result<(Vec<f64>, Vec<f64>)>
where
    F: Fn(zenoh::Session, Instant) -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<f64>> + Send + 'static,
{
    let (mut all, mut each) = (Vec::new(), Vec::new());
    for round in 0..=rounds {
        let t0 = Instant::now();
        let mut set = tokio::task::JoinSet::new();
        for s in sessions {
            set.spawn(f(s.clone(), t0));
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
    Ok((all, each))
}

/// Median wall time (µs) of `f` over `n` runs.
fn median_us(n: usize, mut f: impl FnMut()) -> f64 {
    let mut v: Vec<f64> = (0..n.max(1))
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    v.sort_by(f64::total_cmp);
    percentile(&v, 0.5).unwrap_or(f64::NAN)
}

/// The Barolo parcel scaled by `k` in each direction about its origin: rows (count and
/// length), their centre, the terrain's extent and the home, so a larger estate of the same
/// shape.
fn scaled_estate(k: f64) -> vigna_domain::ScenarioSpec {
    let mut spec = vigna_domain::ScenarioSpec::barolo();
    let (lat0, lon0) = (spec.origin.lat_deg, spec.origin.lon_deg);
    for p in &mut spec.boundary {
        *p = [lat0 + (p[0] - lat0) * k, lon0 + (p[1] - lon0) * k];
    }
    spec.name = format!("barolo-x{k}");
    spec.rows.count = ((spec.rows.count as f64) * k).round() as usize;
    spec.rows.length_m *= k;
    spec.rows.center = [spec.rows.center[0] * k, spec.rows.center[1] * k];
    spec.terrain.extent_m *= k;
    spec.home = [spec.home[0] * k, spec.home[1] * k];
    spec
}

/// A coordinator process builds the Barolo map (no vehicles, so the mission stops there) and
/// serves it; `agents` client sessions then fetch it all at once, `rounds` times; one session
/// alone fetches it `rounds` times; the same sizes through a raw queryable give the transfer
/// alone; the codec's steps are timed in this process on the fetched bytes.
pub async fn map_fetch(b: MapFetchBench) -> anyhow::Result<()> {
    let vigna = vigna_exe()?;
    let logs = std::env::temp_dir().join(format!("vigna-bench-map-{}", std::process::id()));
    std::fs::create_dir_all(&logs).map_err(|e| anyhow::anyhow!("{}: {e}", logs.display()))?;
    let fleet_file = logs.join("fleet.toml");
    let mut fleet = format!(
        "fleet = \"bench\"\nwait_for_fleet_s = 0.0\nmap_density_per_m2 = {:?}\n",
        b.density_per_m2
    );
    if b.estate_scale != 1.0 {
        let scenario = logs.join("estate.toml");
        std::fs::write(&scenario, scaled_estate(b.estate_scale).to_toml())?;
        fleet.push_str(&format!(
            "scenario = {:?}\n",
            scenario.display().to_string()
        ));
    }
    std::fs::write(&fleet_file, fleet)?;
    let (ep, echo_ep) = (
        format!("tcp/127.0.0.1:{}", free_port()?),
        format!("tcp/127.0.0.1:{}", free_port()?),
    );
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
        if t_build.elapsed() > Duration::from_secs(600) {
            group.stop_all(Duration::from_secs(3));
            anyhow::bail!("no built map within 600 s (logs in {})", logs.display());
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    let build_s = t_build.elapsed().as_secs_f64();
    let key = keys.map(version);
    let mut sessions = Vec::with_capacity(b.agents);
    for _ in 0..b.agents {
        sessions.push(client(&ep).await?);
    }
    let mut echo_sessions = Vec::with_capacity(b.agents);
    for _ in 0..b.agents {
        echo_sessions.push(client(&echo_ep).await?);
    }
    let payload: Vec<u8> = {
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
            .map(|s| s.payload().to_bytes().into_owned())
            .map_err(|_| anyhow::anyhow!("{key}: error reply"))?
    };
    let bytes = payload.len();

    // the agents' fetch, all at once and one alone
    let (all, each) = rounds_of(&sessions, b.rounds, |s, t0| {
        fetch_verified(s, key.clone(), t0)
    })
    .await?;
    let (_, alone) = rounds_of(&sessions[..1], b.rounds, |s, t0| {
        fetch_verified(s, key.clone(), t0)
    })
    .await?;
    // the same bytes through a queryable that does nothing else: the transfer alone
    let raw_sel = format!("{ECHO_KEY}?bytes={bytes}");
    let (raw_all, _) = rounds_of(&echo_sessions, b.rounds, |s, t0| {
        fetch_raw(s, raw_sel.clone(), t0)
    })
    .await?;
    let (_, raw_alone) = rounds_of(&echo_sessions[..1], b.rounds, |s, t0| {
        fetch_raw(s, raw_sel.clone(), t0)
    })
    .await?;
    // the codec's steps on these bytes, in this process (one core)
    let m: vigna_wire::messages::MapResource = vigna_wire::decode(&payload)?;
    let n = b.rounds.max(5);
    let breakdown = json!({
        "encode_us": median_us(n, || { let _ = vigna_wire::encode(&m); }),
        "decode_us": median_us(n, || { let _ = vigna_wire::decode::<vigna_wire::messages::MapResource>(&payload); }),
        "hash_reencoded_us": median_us(n, || { let _ = vigna_wire::map_hash(&m.map); }),
        "hash_of_received_bytes_us": median_us(n, || { let _ = vigna_net::map_fetch::content_hash(&payload, &m); }),
        "check_content_us": median_us(n, || { let _ = vigna_agents::map_cache::check_content(&m.map); }),
        "raw_get_one_alone": summary(raw_alone),
        "raw_get_all_agents": summary(raw_all),
    });
    for s in sessions.into_iter().chain(echo_sessions) {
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
        "estate_scale": b.estate_scale,
        "map_build_s": build_s,
        "agents": b.agents,
        "rounds": b.rounds,
        "all_agents_verified": summary(all),
        "each_agent_verified_in_a_round": summary(each),
        "one_agent_alone_verified": summary(alone),
        "breakdown": breakdown,
        "target_one_agent_alone_us": 10_000,
        "target_all_agents_us": if bytes > 8 << 20 { 500_000 } else { 50_000 },
    });
    println!("{}", vigna_wire::json::to_string_pretty(&out)?);
    Ok(())
}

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

/// `vigna bench soak`: see [`BenchCommand::Soak`].
pub async fn soak(b: SoakBench) -> anyhow::Result<()> {
    use vigna_wire::messages::FleetStatus;
    let vigna = vigna_exe()?;
    let logs = std::env::temp_dir().join(format!("vigna-bench-soak-{}", std::process::id()));
    std::fs::create_dir_all(&logs).map_err(|e| anyhow::anyhow!("{}: {e}", logs.display()))?;
    let run = Duration::from_secs_f64(b.minutes * 60.0);
    // the demo's mission takes about 600 simulated seconds: stretch it over about the run
    let time_scale = b
        .time_scale
        .unwrap_or_else(|| (10.0 / b.minutes).clamp(1.0, 20.0));
    let real = [("ugv-1", "ugv4ws"), ("quad-1", "quadrotor")];
    let mut fleet = "fleet = \"soak\"\nwait_for_fleet_s = 30.0\nstatus_rate_hz = 5.0\nlease_ms = 2000\nmap_density_per_m2 = 20.0\n".to_string();
    for (id, kind) in real {
        fleet.push_str(&format!(
            "\n[[vehicle]]\nid = \"{id}\"\nkind = \"{kind}\"\n"
        ));
    }
    let fleet_file = logs.join("fleet.toml");
    std::fs::write(&fleet_file, fleet)?;
    let ep = format!("tcp/127.0.0.1:{}", free_port()?);
    let mut group = ChildGroup::new();
    let coord_pid = group
        .spawn(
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
        )?
        .child
        .id();
    let observer = client(&ep).await?;
    let keys = FleetKeys::new(&FleetId::new("soak")?);
    let status_key = keys.status();
    let t_ready = Instant::now();
    while vigna_net::get_one::<FleetStatus>(&observer, &status_key, Duration::from_secs(1))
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
    for (slot, (id, kind)) in real.iter().enumerate() {
        group.spawn(
            id,
            &vigna,
            &[
                "agent".into(),
                "--kind".into(),
                (*kind).into(),
                "--id".into(),
                (*id).into(),
                "--fleet".into(),
                "soak".into(),
                "--connect".into(),
                ep.clone(),
                "--time-scale".into(),
                time_scale.to_string(),
                "--cache-dir".into(),
                logs.join("cache").display().to_string(),
                "--slot".into(),
                slot.to_string(),
            ],
            &logs,
        )?;
    }
    // the witness: every status sample on the fleet's keys, counted per agent
    let streams = std::sync::Arc::new(std::sync::Mutex::new(BTreeMap::<String, Stream>::new()));
    let witness = client(&ep).await?;
    let seen = streams.clone();
    let _sub = witness
        .declare_subscriber(keys.every_agent(AgentKey::Status))
        .callback(move |sample| {
            let Ok(st) = vigna_wire::decode::<AgentStatus>(&sample.payload().to_bytes()) else {
                return;
            };
            if !st.agent.as_str().starts_with("sim-") {
                return;
            }
            let mut map = seen.lock().unwrap_or_else(|e| e.into_inner());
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
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    // the light agents, spread over processes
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
            &vigna,
            &[
                "bench".into(),
                "sim-agents".into(),
                "--connect".into(),
                ep.clone(),
                "--fleet".into(),
                "soak".into(),
                "--first".into(),
                first.to_string(),
                "--count".into(),
                count.to_string(),
                "--rate".into(),
                b.rate_hz.to_string(),
            ],
            &logs,
        )?;
        procs.push((
            name,
            (first..first + count)
                .map(|i| format!("sim-{i:04}"))
                .collect(),
        ));
    }
    // all online, then the run begins
    let t_online = Instant::now();
    loop {
        if let Ok(Some(s)) =
            vigna_net::get_one::<FleetStatus>(&observer, &status_key, Duration::from_secs(2)).await
            && s.agents.iter().filter(|a| a.online).count() >= b.agents + real.len()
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

    let mut faults: Vec<SoakFault> = vec![];
    let mut queries = vec![];
    let mut series = vec![];
    let mut mem_points = vec![];
    let t0 = Instant::now();
    let sample_every = run.div_f64(b.samples as f64);
    let (mut next_sample, mut c_prev, mut t_prev) = (Duration::ZERO, cpu_seconds(coord_pid)?, t0);
    let mut last_status: Option<FleetStatus> = None;
    let mut failed_queries = 0u64;
    while t0.elapsed() < run {
        let now = t0.elapsed();
        // SIGKILL to the first process at a third of the run, SIGSTOP to the second at a half
        let inject = |what: &'static str, idx: usize| -> Option<SoakFault> {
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
        };
        if faults.is_empty() && now >= run / 3 {
            if let Some(f) = inject("sigkill", 0)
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
            && let Some(f) = inject("sigstop", 1)
            && let Some(p) = group.get_mut(&f.proc)
        {
            let _ = p.signal(nix::sys::signal::Signal::SIGSTOP);
            faults.push(SoakFault {
                at: Instant::now(),
                ..f
            });
        }
        let t = Instant::now();
        match vigna_net::get_one::<FleetStatus>(&observer, &status_key, Duration::from_secs(2))
            .await
        {
            Ok(Some(s)) => {
                queries.push(t.elapsed().as_secs_f64() * 1e6);
                for f in &mut faults {
                    let all_off = f.agents.iter().all(|id| online_in(&s, id) == Some(false));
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
                        && f.agents.iter().all(|id| online_in(&s, id) == Some(true))
                    {
                        f.rejoined_ms = Some(r.elapsed().as_secs_f64() * 1e3);
                    }
                }
                last_status = Some(s);
            }
            _ => failed_queries += 1,
        }
        if t0.elapsed() >= next_sample {
            let (c, tn) = (cpu_seconds(coord_pid)?, Instant::now());
            let rss = rss_mib(coord_pid)?;
            let at_s = t0.elapsed().as_secs_f64();
            let interval = tn.duration_since(t_prev).as_secs_f64();
            let m = last_status.as_ref().map(|s| &s.mission);
            series.push(json!({
                "t_s": at_s,
                "cpu_pct_of_one_core": if interval > 0.0 { 100.0 * (c - c_prev) / interval } else { 0.0 },
                "rss_mib": rss,
                "phase": m.and_then(|m| m.phase).map(|p| p.as_str()),
                "tasks_done": m.map(|m| m.tasks.done),
                "agents_online": last_status.as_ref().map(|s| s.agents.iter().filter(|a| a.online).count()),
            }));
            mem_points.push((at_s / 60.0, rss));
            (c_prev, t_prev) = (c, tn);
            next_sample += sample_every;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let wall = t0.elapsed().as_secs_f64();
    let final_status =
        vigna_net::get_one::<FleetStatus>(&observer, &status_key, Duration::from_secs(2))
            .await
            .ok()
            .flatten()
            .or(last_status);
    for f in &faults {
        if f.what == "sigstop"
            && f.resumed_at.is_none()
            && let Some(p) = group.get_mut(&f.proc)
        {
            let _ = p.signal(nix::sys::signal::Signal::SIGCONT);
        }
    }
    let streams = streams.lock().unwrap_or_else(|e| e.into_inner()).clone();
    let _ = witness.close().await;
    let _ = observer.close().await;
    group.stop_all(Duration::from_secs(5));

    // losses on the streams of the agents no fault touched: the seq numbers not received
    let faulted: std::collections::BTreeSet<&String> =
        faults.iter().flat_map(|f| f.agents.iter()).collect();
    let (mut expected, mut received, mut out_of_order, mut silent) = (0u64, 0u64, 0u64, 0usize);
    for (_, ids) in &procs {
        for id in ids.iter().filter(|id| !faulted.contains(id)) {
            match streams.get(id) {
                Some(s) => {
                    expected += s.last - s.first + 1;
                    received += s.received - s.out_of_order;
                    out_of_order += s.out_of_order;
                }
                None => silent += 1,
            }
        }
    }
    // memory: the slope after the first sample (start-up), and first against last
    let steady: Vec<(f64, f64)> = mem_points.iter().skip(1).copied().collect();
    let cpu: Vec<f64> = series
        .iter()
        .skip(1)
        .filter_map(|s| s["cpu_pct_of_one_core"].as_f64())
        .collect();
    let mission = final_status.as_ref().map(|s| {
        json!({
            "phase": s.mission.phase.map(|p| p.as_str()),
            "finished": s.mission.finished,
            "tasks_done": s.mission.tasks.done,
            "tasks_total": s.mission.tasks.total,
        })
    });
    let out = json!({
        "bench": "soak",
        "light_agents": b.agents,
        "light_agents_are": format!("zenoh client sessions (agent profile, 2 s lease) in {} processes, each with its liveliness token", procs.len()),
        "real_agents": real.iter().map(|(id, _)| *id).collect::<Vec<_>>(),
        "rate_hz": b.rate_hz,
        "minutes": wall / 60.0,
        "agents_time_scale": time_scale,
        "mission": mission,
        "coordinator": {
            "series": series,
            "cpu_pct_of_one_core_mean": cpu.iter().sum::<f64>() / (cpu.len().max(1) as f64),
            "cpu_pct_of_one_core_max": cpu.iter().copied().fold(0.0, f64::max),
            "rss_mib_first": mem_points.first().map(|p| p.1),
            "rss_mib_last": mem_points.last().map(|p| p.1),
            "rss_mib_max": mem_points.iter().map(|p| p.1).fold(0.0, f64::max),
            "rss_growth_mib_per_min_after_start": slope(&steady),
        },
        "status_query_under_load": summary(queries),
        "status_queries_unanswered": failed_queries,
        "status_reply_agents": final_status.as_ref().map(|s| s.agents.len()),
        "messages": {
            "witness_expected": expected,
            "witness_received": received,
            "witness_lost": expected.saturating_sub(received),
            "witness_out_of_order": out_of_order,
            "agents_never_heard": silent,
            "coordinator_refused": final_status.as_ref().map(|s| json!({
                "status": s.dropped.status, "events": s.dropped.events, "other": s.dropped.other,
            })),
        },
        "faults": faults.iter().map(|f| json!({
            "what": f.what,
            "process": f.proc,
            "agents": f.agents.len(),
            "detected_offline_ms": f.detected_ms,
            "rejoined_after_sigcont_ms": f.rejoined_ms,
            "poll_interval_ms": 50,
        })).collect::<Vec<_>>(),
    });
    println!("{}", vigna_wire::json::to_string_pretty(&out)?);
    let _ = std::fs::remove_dir_all(&logs);
    Ok(())
}
