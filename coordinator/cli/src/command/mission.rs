//! `vigna mission show`: a mission file's items (QGC WPL 110 `.waypoints` or QGC `.plan`) with
//! their command and frame counts.

use std::path::{Path, PathBuf};

use vigna_survey::mission;

#[derive(Debug, clap::Subcommand)]
pub enum MissionCommand {
    /// Print a mission file's items with their command and frame counts.
    Show {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: MissionCommand) -> anyhow::Result<()> {
    match cmd {
        MissionCommand::Show { file, json } => show(&file, json),
    }
}

pub fn show(file: &Path, json: bool) -> anyhow::Result<()> {
    let m = mission::parse_mission(&super::read_text(
        file,
        mission::MAX_MISSION_BYTES,
        "a mission file",
    )?)
    .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    if json {
        println!(
            "{}",
            vigna_wire::json::to_string_pretty(
                &serde_json::json!({ "summary": m.summary(), "items": m.sequence() })
            )?
        );
    } else {
        print!("{}", m.summary());
        for it in m.sequence() {
            println!("{it}");
        }
    }
    Ok(())
}
