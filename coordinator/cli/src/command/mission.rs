//! `vigna mission show`: a mission file's items (QGC WPL 110 `.waypoints` or QGC `.plan`) with
//! their command and frame counts. `vigna mission upload`: the file's items sent to a MAVLink
//! vehicle with the mission protocol (vigna-mavlink).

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
    /// Upload a mission file's items to a MAVLink vehicle (MISSION_COUNT, MISSION_REQUEST_INT,
    /// MISSION_ITEM_INT, MISSION_ACK, with the protocol's timeouts and resends) and print what
    /// happened as JSON. Exits non-zero when the vehicle refuses or does not answer.
    Upload {
        file: PathBuf,
        /// The vehicle's MAVLink address as the `mavlink` crate writes it: udpout:HOST:PORT
        /// (send to an autopilot or SITL listening there), udpin:HOST:PORT, tcpout:HOST:PORT
        #[arg(long, value_name = "ADDRESS")]
        to: String,
        /// The vehicle's system id.
        #[arg(long, default_value_t = 1)]
        target_system: u8,
        /// The vehicle's component id (1: the autopilot).
        #[arg(long, default_value_t = 1)]
        target_component: u8,
        /// Our system id on the link (255: a ground station's custom).
        #[arg(long, default_value_t = 255)]
        system_id: u8,
        /// Silence before a message is sent again (ms).
        #[arg(long, default_value_t = 1500)]
        timeout_ms: u64,
        /// Resends before the upload fails.
        #[arg(long, default_value_t = 5)]
        retries: u32,
    },
}

pub async fn run(cmd: MissionCommand) -> anyhow::Result<()> {
    match cmd {
        MissionCommand::Show { file, json } => show(&file, json),
        MissionCommand::Upload {
            file,
            to,
            target_system,
            target_component,
            system_id,
            timeout_ms,
            retries,
        } => {
            let target = (target_system, target_component);
            let cfg = vigna_mavlink::upload::UploadConfig {
                timeout_ms,
                retries,
            };
            upload(&file, &to, target, system_id, cfg).await
        }
    }
}

/// `vigna mission upload`.
async fn upload(
    file: &Path,
    to: &str,
    target: (u8, u8),
    system_id: u8,
    cfg: vigna_mavlink::upload::UploadConfig,
) -> anyhow::Result<()> {
    use vigna_mavlink::{items, link, upload};
    let m = read_mission(file)?;
    let seq = m.sequence();
    let ints = items::to_item_ints(&seq, target)
        .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    let link = link::Link::connect(to, (system_id, 190)).await?;
    let mut rx = link.spawn_reader();
    let mut up = upload::MissionUpload::new(ints, target, cfg);
    let t0 = std::time::Instant::now();
    let now = move || t0.elapsed().as_millis() as u64;
    eprintln!(
        "uploading {} items of {} to system {} on {to}",
        seq.len(),
        file.display(),
        target.0
    );
    let r = link::run_upload(&link, &mut rx, &mut up, target, &now).await?;
    println!(
        "{}",
        serde_json::json!({
            "file": file.display().to_string(),
            "to": to,
            "accepted": true,
            "items": r.items,
            "items_sent": r.items_sent,
            "resends": r.resends,
            "bad_requests": r.bad_requests,
            "duration_ms": r.duration_ms,
        })
    );
    Ok(())
}

/// A mission file read and parsed; its errors name the file.
fn read_mission(file: &Path) -> anyhow::Result<mission::Mission> {
    let text = super::read_text(file, mission::MAX_MISSION_BYTES, "a mission file")?;
    mission::parse_mission(&text).map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))
}

pub fn show(file: &Path, json: bool) -> anyhow::Result<()> {
    let m = read_mission(file)?;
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
