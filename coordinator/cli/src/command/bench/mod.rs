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

mod map_fetch;
mod runtime;
mod soak;

pub use map_fetch::{MapFetchBench, map_fetch};
pub use runtime::{RuntimeBench, runtime};
pub use soak::{SoakBench, sim_agents, soak};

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
        /// Skip the ablation runs (without the quartile heuristic; Dubins with uniform samples).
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

/// The soak's settings from its flags, checked.
fn soak_bench(
    agents: usize,
    minutes: f64,
    rate: f64,
    processes: usize,
    samples: usize,
    time_scale: Option<f64>,
) -> anyhow::Result<SoakBench> {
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
    Ok(SoakBench {
        agents,
        minutes,
        rate_hz: rate,
        processes: processes.min(agents),
        samples,
        time_scale,
    })
}

/// The map fetch's settings from its flags, checked.
fn map_fetch_bench(
    agents: usize,
    rounds: usize,
    density: f64,
    estate_scale: f64,
) -> anyhow::Result<MapFetchBench> {
    if !(estate_scale.is_finite() && (0.5..=10.0).contains(&estate_scale)) {
        anyhow::bail!("--estate-scale takes a number in [0.5, 10], got {estate_scale}");
    }
    if !(1..=1000).contains(&agents) || rounds == 0 || rounds > 1000 {
        anyhow::bail!("--agents takes 1..=1000 and --rounds 1..=1000, got {agents} and {rounds}");
    }
    if !(density.is_finite() && density > 0.0 && density <= 5000.0) {
        anyhow::bail!("--density takes a number in (0, 5000], got {density}");
    }
    Ok(MapFetchBench {
        agents,
        rounds,
        density_per_m2: density,
        estate_scale,
    })
}

/// The allocation bench's options from its flags, checked.
fn alloc_options(
    export: Option<std::path::PathBuf>,
    ortools: bool,
    ortools_limits: Vec<f64>,
) -> anyhow::Result<vigna_alloc::bench::BenchOptions> {
    if ortools_limits
        .iter()
        .any(|t| !(t.is_finite() && *t > 0.0 && *t <= 3600.0))
    {
        anyhow::bail!("--ortools-limits takes seconds in (0, 3600], got {ortools_limits:?}");
    }
    Ok(vigna_alloc::bench::BenchOptions {
        export,
        ortools,
        ortools_limits_s: ortools_limits,
    })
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
            soak(soak_bench(
                agents, minutes, rate, processes, samples, time_scale,
            )?)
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
        } => map_fetch(map_fetch_bench(agents, rounds, density, estate_scale)?).await,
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
            let opts = alloc_options(export, ortools, ortools_limits)?;
            print(&vigna_alloc::bench::run_with(&opts).map_err(|e| anyhow::anyhow!("{e}"))?)
        }
        BenchCommand::Map { json: _, density } => print(
            &vigna_mapping::bench::run_map_bench(density, 1).map_err(|e| anyhow::anyhow!("{e}"))?,
        ),
    }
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

/// Starts a coordinator for a bench on `endpoint` (no dashboard, a new mission on a ledger in
/// `logs`, the fleet file if given); returns its process id.
fn spawn_coordinator(
    group: &mut ChildGroup,
    vigna: &std::path::Path,
    endpoint: &str,
    fleet_file: Option<&std::path::Path>,
    logs: &std::path::Path,
) -> anyhow::Result<u32> {
    let mut args: Vec<String> = vec![
        "coordinator".into(),
        "--listen".into(),
        endpoint.into(),
        "--http".into(),
        "off".into(),
        "--ledger".into(),
        logs.join("ledger.redb").display().to_string(),
        "--new-mission".into(),
    ];
    if let Some(f) = fleet_file {
        args.extend(["--fleet-file".into(), f.display().to_string()]);
    }
    Ok(group.spawn("coordinator", vigna, &args, logs)?.child.id())
}

/// Starts `vigna bench echo-server` on `endpoint`: the trivial queryable raw gets are timed
/// against.
fn spawn_echo_server(
    group: &mut ChildGroup,
    vigna: &std::path::Path,
    endpoint: &str,
    logs: &std::path::Path,
) -> anyhow::Result<()> {
    let args: Vec<String> = vec![
        "bench".into(),
        "echo-server".into(),
        "--listen".into(),
        endpoint.into(),
    ];
    group.spawn("echo", vigna, &args, logs)?;
    Ok(())
}
