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
    /// Fly a mission file in mission mode on a MAVLink vehicle: upload it, arm, start it
    /// (COMMAND_LONG, each checked against its COMMAND_ACK), and follow MISSION_ITEM_REACHED to
    /// the last item. Prints the flight as JSON; exits non-zero when the vehicle is lost (no
    /// heartbeat for --heartbeat-timeout-ms), enters a failsafe (RTL or LAND nobody asked for),
    /// or does not finish in --max-flight-s. Arming a real vehicle makes it fly: use a
    /// simulator or a vehicle you are ready to fly.
    Fly {
        file: PathBuf,
        /// The vehicle's MAVLink address (see `upload`).
        #[arg(long, value_name = "ADDRESS")]
        to: String,
        #[arg(long, default_value_t = 1)]
        target_system: u8,
        #[arg(long, default_value_t = 1)]
        target_component: u8,
        #[arg(long, default_value_t = 255)]
        system_id: u8,
        /// Silence after which the vehicle is lost (ms).
        #[arg(long, default_value_t = 3000)]
        heartbeat_timeout_ms: u64,
        /// Longest flight before it is given up (s).
        #[arg(long, default_value_t = 3600)]
        max_flight_s: u64,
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
        MissionCommand::Fly {
            file,
            to,
            target_system,
            target_component,
            system_id,
            heartbeat_timeout_ms,
            max_flight_s,
        } => {
            let cfg = vigna_mavlink::link::FlyConfig {
                heartbeat_timeout_ms,
                max_flight_ms: max_flight_s.saturating_mul(1000),
                ..Default::default()
            };
            let target = (target_system, target_component);
            fly(&file, &to, target, system_id, cfg).await
        }
    }
}

/// `vigna mission fly`.
async fn fly(
    file: &Path,
    to: &str,
    target: (u8, u8),
    system_id: u8,
    cfg: vigna_mavlink::link::FlyConfig,
) -> anyhow::Result<()> {
    use vigna_mavlink::{items, link};
    let m = read_mission(file)?;
    let seq = m.sequence();
    let ints = items::to_item_ints(&seq, target)
        .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    let link = link::Link::connect(to, (system_id, 190)).await?;
    let mut rx = link.spawn_reader();
    let t0 = std::time::Instant::now();
    let now = move || t0.elapsed().as_millis() as u64;
    eprintln!("flying {} items of {} on {to}", seq.len(), file.display());
    let r = link::fly_mission(&link, &mut rx, target, ints, cfg, &now).await?;
    let events: Vec<serde_json::Value> = r
        .events
        .iter()
        .map(|(t, e)| serde_json::json!({ "t_ms": t, "event": format!("{e:?}") }))
        .collect();
    println!(
        "{}",
        serde_json::json!({
            "file": file.display().to_string(),
            "to": to,
            "completed": r.completed,
            "ended_by": r.ended_by,
            "items": r.upload.items,
            "items_reached": r.items_reached,
            "upload_ms": r.upload.duration_ms,
            "events": events,
        })
    );
    match r.ended_by {
        None => Ok(()),
        Some(why) => anyhow::bail!("the mission did not finish: {why}"),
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
