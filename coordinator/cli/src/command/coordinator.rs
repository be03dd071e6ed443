//! `vigna coordinator`: the mission's phases, the map and the fleet status, served over zenoh
//! (a router by default), with the browser dashboard and the task ledger on disk.

use std::path::PathBuf;
use std::sync::Arc;

use vigna_coordinator::config::FleetConfig;
use vigna_coordinator::runtime::CoordinatorSetup;
use vigna_net::{SessionSpec, SystemClock, build_config, profiles};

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
        let origin = super::map::origin_of(origin)?;
        let home = match self.home.as_deref() {
            None => None,
            Some(&[e, n]) if e.is_finite() && n.is_finite() => Some([e, n]),
            Some(h) => anyhow::bail!("--home takes E,N in metres, got {h:?}"),
        };
        let absolute = |p: &PathBuf| {
            std::path::absolute(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))
        };
        fleet.field = Some(vigna_coordinator::config::FieldConfig {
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

/// Runs the coordinator until SIGINT or SIGTERM.
pub async fn run(args: CoordinatorArgs) -> anyhow::Result<()> {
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
    let (journal, resume) = match vigna_coordinator::journal::open(
        &args.ledger,
        &fleet.fleet,
        args.new_mission,
        vigna_net::Clock::now_ms(&SystemClock),
    )? {
        vigna_coordinator::journal::Opened::New { journal, set_aside } => {
            if let Some(old) = set_aside {
                tracing::info!(old = %old.display(), "new mission; the previous ledger is kept aside");
            }
            (journal, vec![])
        }
        vigna_coordinator::journal::Opened::Resumed { journal, records } => {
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
        let initial = vigna_coordinator::runtime::initial_status(&fleet, &scenario);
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
        feeds = Some(vigna_coordinator::runtime::DashboardFeeds {
            status: status_tx,
            map: map_tx,
        });
    }
    let result = vigna_coordinator::runtime::run(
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
