//! The `vigna` command line: one file per command. Only this crate depends on both the
//! coordinator and the agent side: `vigna agent` runs a vehicle's agent from the same
//! executable, so `vigna demo` (and the test harness) start every process through the binary
//! the user ran.

use std::path::Path;

use clap::{Parser, Subcommand};

pub mod agent;
pub mod bench;
pub mod coordinator;
pub mod demo;
pub mod ledger;
pub mod map;
pub mod mission;
pub mod router;
pub mod scenario;
pub mod status;
pub mod survey;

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
    Coordinator(coordinator::CoordinatorArgs),
    /// Run one vehicle's agent: it plans and controls on board, reports its status and keeps a
    /// cached copy of the map (`vigna-agent` is the same program under its own name).
    Agent(agent::AgentArgs),
    /// Run a stand-alone zenoh router (zenoh's own router runtime, deploy/zenoh/router.json5
    /// built in): for a field gateway, a ground station, or a router that outlives the
    /// coordinator.
    Router(router::RouterArgs),
    /// Show the mission and every agent, from a running coordinator.
    Status(status::StatusArgs),
    /// Start a coordinator and the default fleet as separate processes, run the mission, write
    /// report.json and the plots, and stop everything. A vehicle lost on the way (its process
    /// dead or killed, or a fault injected with --fault) has its work handed on; the demo goes
    /// on and reports the loss.
    Demo(demo::DemoArgs),
    /// Describe the scenario: the built-in Barolo parcel, or a scenario file.
    Scenario(scenario::ScenarioArgs),
    /// Phase 1 planning: the camera-driven survey grid and its mission files.
    Survey {
        #[command(subcommand)]
        which: survey::SurveyCommand,
    },
    /// Phase 2 on a point cloud of your own: vine rows, meshes, occupancy grid, as a map file.
    Map {
        #[command(subcommand)]
        which: map::MapCommand,
    },
    /// The coordinator's mission journal (the task ledger on disk).
    Ledger {
        #[command(subcommand)]
        which: ledger::LedgerCommand,
    },
    /// Mission files (QGC WPL 110 `.waypoints`, QGC `.plan`): show one, or upload it to a
    /// MAVLink vehicle.
    Mission {
        #[command(subcommand)]
        which: mission::MissionCommand,
    },
    /// Benchmarks that print JSON.
    Bench {
        #[command(subcommand)]
        which: bench::BenchCommand,
    },
}

impl Command {
    /// Whether the command is a long-running service (its log is the service's, not a tool's).
    pub fn is_service(&self) -> bool {
        matches!(
            self,
            Command::Coordinator(_) | Command::Agent(_) | Command::Router(_) | Command::Demo(_)
        )
    }
}

/// Runs the parsed command line.
pub async fn main_with(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Coordinator(args) => coordinator::run(args).await,
        Command::Agent(args) => agent::run(args).await,
        Command::Router(args) => router::run(args).await,
        Command::Status(args) => status::run(args).await,
        Command::Demo(args) => demo::run(args).await,
        Command::Scenario(args) => scenario::run(args),
        Command::Survey { which } => survey::run(which),
        Command::Map { which } => map::run(which),
        Command::Ledger { which } => ledger::run(which),
        Command::Mission { which } => mission::run(which).await,
        Command::Bench { which } => bench::run(which).await,
    }
}

/// A text file of a command's input, refused past the reader's own size limit; the error names
/// the file.
pub(crate) fn read_text(path: &Path, max: usize, what: &'static str) -> anyhow::Result<String> {
    vigna_domain::files::read_text_limited(path, max as u64, what)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}
