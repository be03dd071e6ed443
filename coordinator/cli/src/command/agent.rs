//! `vigna agent` (also installed as `vigna-agent`): one vehicle's agent process.

use std::path::PathBuf;
use std::sync::Arc;

use clap::Parser;
use vigna_domain::{AgentId, FleetId, Scenario, ScenarioSpec, VehicleKind};
use vigna_net::{SessionSpec, SystemClock, build_config, profiles};

use vigna_agents::map_cache::MapCache;
use vigna_agents::plant::ParkedVehicle;
use vigna_agents::runtime::{AgentSetup, parking_spot};

/// One vehicle's agent: plans and controls on board, reports its status over zenoh, keeps a
/// cached copy of the map.
#[derive(Debug, Parser)]
#[command(name = "vigna-agent", version)]
pub struct AgentArgs {
    /// Vehicle kind: fixed-wing, ugv4ws or quadrotor.
    #[arg(long)]
    pub kind: VehicleKind,
    /// Agent id: lowercase letters, digits and '-'.
    #[arg(long)]
    pub id: AgentId,
    /// Fleet name (the second segment of every key).
    #[arg(long, default_value = "demo")]
    pub fleet: FleetId,
    /// Router endpoint to connect to (repeatable; default: the profile's, tcp/127.0.0.1:7447
    /// built in, so that a --zenoh-config file's own endpoints are kept).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Status publication rate (Hz).
    #[arg(long, default_value_t = 5.0)]
    pub rate: f64,
    /// Link lease (ms): a hung agent is seen offline after about this long.
    #[arg(long, default_value_t = 2000)]
    pub lease_ms: u64,
    /// Directory of the on-disk map cache.
    #[arg(long, default_value = "vigna-out/cache")]
    pub cache_dir: PathBuf,
    /// Scenario TOML file (the built-in Barolo parcel when absent).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Parking slot: the vehicle starts this many 3 m steps north of the scenario's home.
    #[arg(long, default_value_t = 0)]
    pub slot: usize,
    /// Simulated seconds per wall-clock second.
    #[arg(long, default_value_t = 1.0)]
    pub time_scale: f64,
    /// Mean wind of the simulated aerial flights (fixed-wing and quadrotor), east and north
    /// components in m/s, added on top of the seeded turbulence of about 1 m/s they always fly
    /// in (the quadrotor's with discrete gusts too), e.g. `--mean-wind 5,0`.
    #[arg(long, value_delimiter = ',', default_values_t = [0.0, 0.0], allow_negative_numbers = true)]
    pub mean_wind: Vec<f64>,
    /// Write each sortie's plots (track against reference, control signals) here as SVG.
    #[arg(long)]
    pub plot_dir: Option<PathBuf>,
    /// A zenoh JSON5 config file replacing the built-in agent profile (deploy/zenoh/agent.json5).
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Patch the zenoh config: KEY=JSON5 (repeatable), e.g. transport/link/tx/lease=1000.
    #[arg(long = "zenoh-set")]
    pub zenoh_set: Vec<String>,
    /// Fault injection (ugv4ws only; repeatable): the implement fails a third of the way along
    /// inter-row N; the pass is reported failed and the sortie ends there.
    #[arg(long, value_name = "N")]
    pub fail_in_inter_row: Vec<u32>,
}

/// An agent ready to run: its zenoh config, its set-up and its vehicle.
pub struct PreparedAgent {
    pub config: zenoh::Config,
    pub setup: AgentSetup,
    pub plant: Box<dyn vigna_agents::plant::VehiclePlant>,
}

/// Runs the agent with its arguments until SIGINT or SIGTERM; the error is the one line the
/// user sees.
pub async fn run(args: AgentArgs) -> anyhow::Result<()> {
    if !vigna_net::exit_with_parent() {
        return Ok(());
    }
    let a = prepare(args)?;
    vigna_agents::runtime::run(
        vigna_net::open(a.config),
        a.setup,
        a.plant,
        Arc::new(SystemClock),
        vigna_net::shutdown_signal(),
    )
    .await
}

/// Checks the arguments and builds the agent (the in-process tests run it on a session, clock
/// and shutdown signal of their own).
pub fn prepare(args: AgentArgs) -> anyhow::Result<PreparedAgent> {
    if !args.fail_in_inter_row.is_empty() && args.kind != VehicleKind::Ugv4ws {
        anyhow::bail!(
            "--fail-in-inter-row is for a ugv4ws agent, not a {}",
            args.kind
        );
    }
    if !(args.time_scale.is_finite() && args.time_scale > 0.0) {
        anyhow::bail!(
            "--time-scale must be a positive number, got {}",
            args.time_scale
        );
    }
    if args.mean_wind.len() != 2
        || args
            .mean_wind
            .iter()
            .any(|w| !w.is_finite() || w.abs() > 30.0)
    {
        anyhow::bail!(
            "--mean-wind takes two components in m/s, each within ±30, got {:?}",
            args.mean_wind
        );
    }
    let spec = match &args.scenario {
        Some(path) => {
            let text = vigna_domain::files::read_text_limited(
                path,
                vigna_domain::scenario::MAX_SCENARIO_BYTES as u64,
                "a scenario file",
            )
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            ScenarioSpec::from_toml(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        }
        None => ScenarioSpec::barolo(),
    };
    let scenario = Scenario::build(spec)?;
    // the simulated plant lives in the scenario's ground truth (regenerated here: the
    // generator is seeded); planning and control only ever get the published map
    let truth = vigna_agents::truth::GroundTruth::of(&scenario).map(Arc::new);
    let session_spec = SessionSpec {
        config_file: args.zenoh_config.clone(),
        connect: args.connect.clone(),
        lease_ms: Some(args.lease_ms),
        patches: args.zenoh_set.clone(),
        ..Default::default()
    };
    let config = build_config(profiles::AGENT, &session_spec)?;
    let home = scenario.spec.home;
    let spot = parking_spot(home, args.slot, 0.0);
    let ground = scenario.ground(spot.east, spot.north);
    // ENU `up` is relative to the frame's origin; the terrain model gives heights AMSL.
    let mut position = spot;
    position.up = ground - scenario.spec.origin.alt_m;
    let plant = Box::new(ParkedVehicle::new(args.kind, position, 0.0));
    let setup = AgentSetup {
        cache: MapCache::new(&args.cache_dir, args.id.as_str()),
        id: args.id,
        kind: args.kind,
        fleet: args.fleet,
        status_rate_hz: args.rate,
        time_scale: args.time_scale,
        frame: scenario.frame,
        mean_wind_enu_mps: [args.mean_wind[0], args.mean_wind[1], 0.0],
        plot_dir: args.plot_dir.clone(),
        fail_in_inter_rows: args.fail_in_inter_row.clone(),
        vehicles: Arc::new(vigna_agents::vehicles::SimulatedVehicles::new(
            truth.clone(),
        )),
        truth,
        envelope: vigna_agents::envelope::performance_envelope(args.kind)
            .map_err(|e| anyhow::anyhow!("{} performance envelope: {e}", args.kind))?,
    };
    Ok(PreparedAgent {
        config,
        setup,
        plant,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_wind_takes_one_comma_separated_pair() {
        let parse = |w: &str| {
            AgentArgs::try_parse_from(
                ["vigna-agent", "--kind", "quadrotor", "--id", "q"]
                    .iter()
                    .copied()
                    .chain(["--mean-wind", w]),
            )
            .map(|a| a.mean_wind)
        };
        assert_eq!(parse("0,-5").unwrap(), vec![0.0, -5.0]);
        assert_eq!(parse("3.5,3.5").unwrap(), vec![3.5, 3.5]);
        // a third component parses but is refused by the set-up's check (a one-line error)
        assert_eq!(parse("1,2,3").unwrap().len(), 3);
        assert!(parse("east").is_err());
        let calm = AgentArgs::try_parse_from(["vigna-agent", "--kind", "quadrotor", "--id", "q"]);
        assert_eq!(calm.unwrap().mean_wind, vec![0.0, 0.0]);
    }
}
