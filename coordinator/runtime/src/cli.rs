//! The `vigna` command line: the coordinator, the operator's status query, the demo and the
//! benchmarks.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use clap::{Parser, Subcommand};
use vigna_domain::FleetId;
use vigna_net::{SessionSpec, SystemClock, build_config, profiles};

use crate::config::FleetConfig;
use crate::runtime::CoordinatorSetup;

/// vigna: cooperative aerial and ground robots in a vineyard, over zenoh.
#[derive(Debug, Parser)]
#[command(name = "vigna", version, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the coordinator: the mission's phases, the map, the fleet status (a zenoh router).
    Coordinator(CoordinatorArgs),
    /// Show the mission and every agent, from a running coordinator.
    Status {
        /// Router endpoint to connect to (default: the profile's, tcp/127.0.0.1:7447 built in).
        #[arg(long)]
        connect: Option<String>,
        /// A zenoh JSON5 config file replacing the built-in client profile, e.g. the secure
        /// profile's observer.json5 (deploy/secure/).
        #[arg(long)]
        zenoh_config: Option<PathBuf>,
        /// Patch the zenoh config: KEY=JSON5 (repeatable).
        #[arg(long = "zenoh-set")]
        zenoh_set: Vec<String>,
        /// Fleet name.
        #[arg(long, default_value = "demo")]
        fleet: FleetId,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Refresh every half second until interrupted.
        #[arg(long)]
        watch: bool,
        /// How long to wait for the coordinator (ms).
        #[arg(long, default_value_t = 3000)]
        timeout_ms: u64,
    },
    /// Start a coordinator and the default fleet as separate processes, run the mission, write
    /// report.json and the plots, and stop everything.
    Demo {
        /// Endpoint of the demo's coordinator (follow it with `vigna status --watch`).
        #[arg(long, default_value = "tcp/127.0.0.1:7447")]
        listen: String,
        /// Output directory for report.json, plots, logs and the agents' map caches.
        #[arg(long, default_value = "vigna-out")]
        out: PathBuf,
        /// Fleet file (deploy/fleet.toml is built in).
        #[arg(long)]
        fleet_file: Option<PathBuf>,
        /// Simulated seconds per wall-clock second.
        #[arg(long, default_value_t = 10.0)]
        time_scale: f64,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 180)]
        timeout_s: u64,
        /// Address of the coordinator's browser dashboard, or `off`.
        #[arg(long, default_value = vigna_dashboard::DEFAULT_HTTP_ADDR)]
        http: String,
        /// Run with the secure profile: make a test CA, certificates and zenoh configs in
        /// OUT/secure (deploy/secure/make-certs.sh, needs openssl), then mutual TLS and access
        /// control for every process; a `tcp/` --listen becomes `tls/`.
        #[arg(long)]
        secure: bool,
        /// Mean wind of the simulated aerial flights (survey and quadrotors), east and north
        /// components in m/s, on top of the seeded turbulence of about 1 m/s, e.g.
        /// `--mean-wind 3.5,3.5` for 5 m/s from the south-west.
        #[arg(long, value_delimiter = ',', default_values_t = [0.0, 0.0], allow_negative_numbers = true)]
        mean_wind: Vec<f64>,
        #[command(flatten)]
        field: FieldArgs,
    },
    /// Describe the scenario: the built-in Barolo parcel, or a scenario file.
    Scenario {
        /// A scenario TOML file.
        #[arg(long)]
        file: Option<PathBuf>,
        /// Print the scenario as TOML (a starting point for your own vineyard).
        #[arg(long)]
        toml: bool,
        /// Also draw it to this SVG file.
        #[arg(long)]
        svg: Option<PathBuf>,
    },
    /// Phase 1 planning: the camera-driven survey grid and its mission files.
    Survey {
        #[command(subcommand)]
        which: SurveyCommand,
    },
    /// Phase 2 on a point cloud of your own: vine rows, meshes, occupancy grid, as a map file.
    Map {
        #[command(subcommand)]
        which: MapCommand,
    },
    /// The coordinator's mission journal (the task ledger on disk).
    Ledger {
        #[command(subcommand)]
        which: LedgerCommand,
    },
    /// Mission files (QGC WPL 110 `.waypoints`, QGC `.plan`).
    Mission {
        #[command(subcommand)]
        which: MissionCommand,
    },
    /// Benchmarks that print JSON.
    Bench {
        #[command(subcommand)]
        which: BenchCommand,
    },
}

#[derive(Debug, Subcommand)]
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

#[derive(Debug, Subcommand)]
pub enum SurveyCommand {
    /// Plan the snake grid over the parcel from the camera, the overlaps and the terrain, and
    /// write it as a mission file.
    Plan(crate::survey_cmd::SurveyPlanArgs),
}

#[derive(Debug, Subcommand)]
pub enum MapCommand {
    /// Build the map from a PLY, LAS, LAZ or XYZ/CSV cloud and write it as a map file.
    Build(crate::map_cmd::MapBuildArgs),
    /// Summarise a map file: rows, their spacing, lengths and orientation, the grid.
    Show {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, Subcommand)]
pub enum LedgerCommand {
    /// Replay a ledger file (not one a running coordinator holds open): every task's state, its
    /// agent, how often it changed hands and how many completions were credited.
    Show {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, Subcommand)]
pub enum MissionCommand {
    /// Print a mission file's items with their command and frame counts.
    Show {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

/// A vineyard of the user's own on the command line (the fleet file's `[field]` table).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct FieldArgs {
    /// Run the mission on a point cloud of your own vineyard (PLY, LAS, LAZ or XYZ/CSV: metres
    /// east and north of --origin, heights above mean sea level) instead of the simulated
    /// parcel: the map is built from it. Needs --boundary and --origin.
    #[arg(long, requires_all = ["boundary", "origin"])]
    pub cloud: Option<PathBuf>,
    /// With --cloud: the vineyard's boundary, a GeoJSON polygon (WGS84).
    #[arg(long, requires = "cloud")]
    pub boundary: Option<PathBuf>,
    /// With --cloud: where the cloud frame's origin is, LAT,LON[,ALT_M] (degrees, metres above
    /// mean sea level).
    #[arg(
        long,
        requires = "cloud",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub origin: Option<Vec<f64>>,
    /// With --cloud: where the vehicles park, E,N metres of the cloud frame (default: 5 m inside
    /// the boundary's south-western corner).
    #[arg(
        long,
        requires = "cloud",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub home: Option<Vec<f64>>,
    /// With --cloud: fly the survey anyway, for its report (the map still comes from the cloud).
    #[arg(long, requires = "cloud")]
    pub fly_survey: bool,
}

impl FieldArgs {
    /// Puts the field into `fleet` (replacing a `[field]` table of its file), with the paths made
    /// absolute so that they do not depend on the fleet file's folder. Nothing without --cloud.
    pub fn apply(&self, fleet: &mut FleetConfig) -> anyhow::Result<()> {
        let Some(cloud) = &self.cloud else {
            return Ok(());
        };
        let (Some(boundary), Some(origin)) = (&self.boundary, &self.origin) else {
            anyhow::bail!("--cloud needs --boundary FILE.geojson and --origin LAT,LON[,ALT_M]");
        };
        let origin = crate::map_cmd::origin_of(origin)?;
        let home = match self.home.as_deref() {
            None => None,
            Some(&[e, n]) if e.is_finite() && n.is_finite() => Some([e, n]),
            Some(h) => anyhow::bail!("--home takes E,N in metres, got {h:?}"),
        };
        let absolute = |p: &PathBuf| {
            std::path::absolute(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))
        };
        fleet.field = Some(crate::config::FieldConfig {
            cloud: absolute(cloud)?,
            boundary: absolute(boundary)?,
            origin: [origin.lat_deg, origin.lon_deg, origin.alt_m],
            home,
            fly_survey: self.fly_survey,
        });
        Ok(())
    }
}

#[derive(Debug, clap::Args)]
pub struct CoordinatorArgs {
    #[command(flatten)]
    pub field: FieldArgs,
    /// Endpoint to listen on (repeatable; default: the profile's, tcp/127.0.0.1:7447 built in,
    /// so that a --zenoh-config file's own endpoints are kept).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Routers to connect to, e.g. a stand-alone router (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// zenoh mode: router (default: agents connect to it), peer or client (behind a separate router).
    #[arg(long)]
    pub mode: Option<String>,
    /// Fleet file (deploy/fleet.toml is built in).
    #[arg(long)]
    pub fleet_file: Option<PathBuf>,
    /// A zenoh JSON5 config file replacing the built-in profile (deploy/zenoh/coordinator.json5).
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Patch the zenoh config: KEY=JSON5 (repeatable).
    #[arg(long = "zenoh-set")]
    pub zenoh_set: Vec<String>,
    /// Address of the browser dashboard (the map, the vehicles, the mission, live), or `off`.
    #[arg(long, default_value = vigna_dashboard::DEFAULT_HTTP_ADDR)]
    pub http: String,
    /// The task ledger on disk. A missing file starts a new mission; one holding an unfinished
    /// mission of this fleet resumes it (after a crash or a restart).
    #[arg(long, default_value = "vigna-state/ledger.redb")]
    pub ledger: PathBuf,
    /// Start a new mission even if the ledger holds one (finished, unfinished or unreadable): the
    /// old file is moved aside to LEDGER.<ms>.old, never deleted.
    #[arg(long)]
    pub new_mission: bool,
    /// Write the map build's plots here: map-rows.svg (the rows' meshes over the cloud) and
    /// map-grid.svg (the occupancy grid, its virtual obstacles and turning areas).
    #[arg(long)]
    pub plot_dir: Option<PathBuf>,
}

async fn coordinator(args: CoordinatorArgs) -> anyhow::Result<()> {
    if !vigna_net::exit_with_parent() {
        return Ok(());
    }
    let mut fleet = match &args.fleet_file {
        Some(p) => FleetConfig::load(p)?,
        None => FleetConfig::builtin(),
    };
    args.field.apply(&mut fleet)?;
    let scenario = fleet.scenario()?;
    let spec = SessionSpec {
        config_file: args.zenoh_config.clone(),
        listen: args.listen.clone(),
        connect: args.connect.clone(),
        mode: args.mode.clone(),
        patches: args.zenoh_set.clone(),
        ..Default::default()
    };
    let config = build_config(profiles::COORDINATOR, &spec)?;
    let http = vigna_dashboard::parse_http_flag(&args.http).map_err(anyhow::Error::msg)?;
    let (journal, resume) = match crate::journal::open(
        &args.ledger,
        &fleet.fleet,
        args.new_mission,
        vigna_net::Clock::now_ms(&SystemClock),
    )? {
        crate::journal::Opened::New { journal, set_aside } => {
            if let Some(old) = set_aside {
                tracing::info!(old = %old.display(), "new mission; the previous ledger is kept aside");
            }
            (journal, vec![])
        }
        crate::journal::Opened::Resumed { journal, records } => {
            tracing::info!(
                ledger = %args.ledger.display(),
                records = records.len(),
                "resuming the unfinished mission"
            );
            (journal, records)
        }
    };
    // bind before anything else starts, so a busy port is a plain error at start
    let listener = match http {
        Some(addr) => Some(
            tokio::net::TcpListener::bind(addr)
                .await
                .map_err(|e| anyhow::anyhow!("--http {addr}: {e}"))?,
        ),
        None => None,
    };
    let session = vigna_net::open(config).await?;
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let mut server = None;
    let mut feeds = None;
    if let Some(listener) = listener {
        let initial = crate::runtime::initial_status(&fleet, &scenario);
        let (status_tx, status_rx) = tokio::sync::watch::channel(Arc::new(initial));
        let (map_tx, map_rx) = tokio::sync::watch::channel(None);
        let addr = listener.local_addr()?;
        tracing::info!("dashboard on http://{addr}/");
        let feed = vigna_dashboard::DashboardFeed {
            status: status_rx,
            map: map_rx,
        };
        server = Some(tokio::spawn(vigna_dashboard::serve(
            listener,
            feed,
            async {
                let _ = stop_rx.await;
            },
        )));
        feeds = Some(crate::runtime::DashboardFeeds {
            status: status_tx,
            map: map_tx,
        });
    }
    let result = crate::runtime::run(
        session,
        CoordinatorSetup {
            fleet,
            scenario,
            plot_dir: args.plot_dir.clone(),
            dashboard: feeds,
            journal,
            resume,
        },
        Arc::new(SystemClock),
        vigna_net::shutdown_signal(),
    )
    .await;
    let _ = stop_tx.send(());
    if let Some(server) = server {
        match server.await {
            Ok(Err(e)) => tracing::warn!("dashboard: {e}"),
            Err(e) => tracing::warn!("dashboard task: {e}"),
            Ok(Ok(())) => {}
        }
    }
    result
}

fn scenario_cmd(file: Option<PathBuf>, toml: bool, svg: Option<PathBuf>) -> anyhow::Result<()> {
    let spec = match &file {
        Some(p) => crate::config::load_scenario_spec(p)?,
        None => vigna_domain::ScenarioSpec::barolo(),
    };
    let name = file
        .as_ref()
        .map_or("built-in scenario".into(), |p| p.display().to_string());
    let s = vigna_domain::Scenario::build(spec).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
    if toml {
        print!("{}", s.spec.to_toml());
    } else {
        let lengths: Vec<f64> = s.rows.iter().map(|r| r.length()).collect();
        let plants: usize = s.rows.iter().map(|r| r.plants.len()).sum();
        let missing = s
            .rows
            .iter()
            .flat_map(|r| &r.plants)
            .filter(|p| !p.present)
            .count();
        println!(
            "scenario {} (origin {:.5}° N, {:.5}° E)",
            s.spec.name, s.spec.origin.lat_deg, s.spec.origin.lon_deg
        );
        println!("  boundary: {} vertices", s.boundary.len());
        println!(
            "  home: ({:.1}, {:.1}) m east, north of the origin",
            s.spec.home[0], s.spec.home[1]
        );
        if !s.has_ground_truth() {
            println!("  rows: none known (a field of your own: the map build finds them)");
        } else {
            println!(
                "  rows: {}, {:.1}–{:.1} m long, {} m apart; {} plants, {} missing",
                s.rows.len(),
                lengths.iter().cloned().fold(f64::MAX, f64::min),
                lengths.iter().cloned().fold(f64::MIN, f64::max),
                s.spec.rows.spacing_m,
                plants,
                missing
            );
        }
    }
    if let Some(svg) = svg {
        crate::plots::scenario_svg(&s, &svg).map_err(|e| anyhow::anyhow!(e))?;
    }
    Ok(())
}

/// Runs the parsed command line.
pub async fn main_with(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Coordinator(args) => coordinator(args).await,
        Command::Status {
            connect,
            zenoh_config,
            zenoh_set,
            fleet,
            json,
            watch,
            timeout_ms,
        } => {
            crate::status_cmd::run(crate::status_cmd::StatusArgs {
                connect,
                zenoh_config,
                zenoh_set,
                fleet,
                json,
                watch,
                timeout: Duration::from_millis(timeout_ms),
            })
            .await
        }
        Command::Demo {
            listen,
            out,
            fleet_file,
            time_scale,
            timeout_s,
            http,
            secure,
            mean_wind,
            field,
        } => {
            vigna_dashboard::parse_http_flag(&http).map_err(anyhow::Error::msg)?;
            if !(time_scale.is_finite() && time_scale > 0.0) {
                anyhow::bail!("--time-scale must be a positive number, got {time_scale}");
            }
            if mean_wind.len() != 2
                || mean_wind
                    .iter()
                    .any(|w| !(w.is_finite() && w.abs() <= 30.0))
            {
                anyhow::bail!(
                    "--mean-wind takes two components in m/s, each within ±30, got {mean_wind:?}"
                );
            }
            crate::demo::run(crate::demo::DemoArgs {
                field,
                listen,
                out,
                fleet_file,
                time_scale,
                timeout: Duration::from_secs(timeout_s),
                http,
                secure,
                mean_wind: [mean_wind[0], mean_wind[1]],
            })
            .await
        }
        Command::Scenario { file, toml, svg } => scenario_cmd(file, toml, svg),
        Command::Survey {
            which: SurveyCommand::Plan(args),
        } => crate::survey_cmd::plan(args),
        Command::Map {
            which: MapCommand::Build(args),
        } => crate::map_cmd::build(args),
        Command::Map {
            which: MapCommand::Show { file, json },
        } => crate::map_cmd::show(&file, json),
        Command::Ledger {
            which: LedgerCommand::Show { file, json },
        } => crate::ledger_cmd::show(&file, json),
        Command::Mission {
            which: MissionCommand::Show { file, json },
        } => crate::survey_cmd::show(&file, json),
        Command::Bench { which } => match which {
            BenchCommand::Runtime {
                json: _,
                queries,
                agents,
                rate,
                seconds,
            } => {
                crate::bench::runtime(crate::bench::RuntimeBench {
                    queries,
                    agents,
                    rate_hz: rate,
                    seconds,
                })
                .await
            }
            BenchCommand::EchoServer { listen } => crate::bench::echo_server(&listen).await,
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
                crate::bench::map_fetch(crate::bench::MapFetchBench {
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
            } => crate::bench::print(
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
                crate::bench::print(&vigna_ugv::bench::bench_planner(&cfg))
            }
            BenchCommand::Mpc { json: _, steps } => crate::bench::print(
                &vigna_quadrotor::bench::bench_mpc(steps, 1).map_err(|e| anyhow::anyhow!("{e}"))?,
            ),
            BenchCommand::Alloc { json: _ } => {
                crate::bench::print(&vigna_alloc::bench::run().map_err(|e| anyhow::anyhow!("{e}"))?)
            }
            BenchCommand::Map { json: _, density } => crate::bench::print(
                &vigna_mapping::bench::run_map_bench(density, 1)
                    .map_err(|e| anyhow::anyhow!("{e}"))?,
            ),
        },
    }
}
