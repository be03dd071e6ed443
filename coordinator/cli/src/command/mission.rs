//! `vigna mission show`: a mission file's items (QGC WPL 110 `.waypoints` or QGC `.plan`) with
//! their command and frame counts. `vigna mission upload`: the file's items sent to a MAVLink
//! vehicle with the mission protocol; `vigna mission fly`: flown in mission mode (vigna-mavlink).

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
        #[command(flatten)]
        vehicle: VehicleLink,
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
        #[command(flatten)]
        vehicle: VehicleLink,
        /// Silence after which the vehicle is lost (ms).
        #[arg(long, default_value_t = 3000)]
        heartbeat_timeout_ms: u64,
        /// Longest flight before it is given up (s).
        #[arg(long, default_value_t = 3600)]
        max_flight_s: u64,
    },
}

/// Which MAVLink vehicle, and who we are on its link.
#[derive(Debug, Clone, clap::Args)]
pub struct VehicleLink {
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
}

impl VehicleLink {
    fn target(&self) -> (u8, u8) {
        (self.target_system, self.target_component)
    }
}

pub async fn run(cmd: MissionCommand) -> anyhow::Result<()> {
    match cmd {
        MissionCommand::Show { file, json } => show(&file, json),
        MissionCommand::Upload {
            file,
            vehicle,
            timeout_ms,
            retries,
        } => {
            let cfg = vigna_mavlink::upload::UploadConfig {
                timeout_ms,
                retries,
            };
            upload(&file, &vehicle, cfg).await
        }
        MissionCommand::Fly {
            file,
            vehicle,
            heartbeat_timeout_ms,
            max_flight_s,
        } => {
            let cfg = vigna_mavlink::link::FlyConfig {
                heartbeat_timeout_ms,
                max_flight_ms: max_flight_s.saturating_mul(1000),
                ..Default::default()
            };
            fly(&file, &vehicle, cfg).await
        }
    }
}

/// A mission file's items as MISSION_ITEM_INT for the vehicle, and the link to it (opened,
/// its reader running).
struct Connected {
    items: Vec<vigna_mavlink::dialect::MISSION_ITEM_INT_DATA>,
    link: vigna_mavlink::link::Link,
    rx: vigna_mavlink::link::Inbox,
}

async fn connect(file: &Path, vehicle: &VehicleLink, doing: &str) -> anyhow::Result<Connected> {
    let seq = read_mission(file)?.sequence();
    let items = vigna_mavlink::items::to_item_ints(&seq, vehicle.target())
        .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    let link = vigna_mavlink::link::Link::connect(&vehicle.to, (vehicle.system_id, 190)).await?;
    let rx = link.spawn_reader();
    eprintln!(
        "{doing} {} items of {} to system {} on {}",
        items.len(),
        file.display(),
        vehicle.target_system,
        vehicle.to
    );
    Ok(Connected { items, link, rx })
}

/// Milliseconds since the command started.
fn clock() -> impl Fn() -> u64 + Sync {
    let t0 = std::time::Instant::now();
    move || t0.elapsed().as_millis() as u64
}

/// `vigna mission upload`.
async fn upload(
    file: &Path,
    vehicle: &VehicleLink,
    cfg: vigna_mavlink::upload::UploadConfig,
) -> anyhow::Result<()> {
    let Connected {
        items,
        link,
        mut rx,
    } = connect(file, vehicle, "uploading").await?;
    let target = vehicle.target();
    let mut up = vigna_mavlink::upload::MissionUpload::new(items, target, cfg);
    let r = vigna_mavlink::link::run_upload(&link, &mut rx, &mut up, target, &clock()).await?;
    println!(
        "{}",
        serde_json::json!({
            "file": file.display().to_string(),
            "to": vehicle.to,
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

/// `vigna mission fly`.
async fn fly(
    file: &Path,
    vehicle: &VehicleLink,
    cfg: vigna_mavlink::link::FlyConfig,
) -> anyhow::Result<()> {
    let Connected {
        items,
        link,
        mut rx,
    } = connect(file, vehicle, "flying").await?;
    let target = vehicle.target();
    let r = vigna_mavlink::link::fly_mission(&link, &mut rx, target, items, cfg, &clock()).await?;
    let events: Vec<serde_json::Value> = r
        .events
        .iter()
        .map(|(t, e)| serde_json::json!({ "t_ms": t, "event": format!("{e:?}") }))
        .collect();
    println!(
        "{}",
        serde_json::json!({
            "file": file.display().to_string(),
            "to": vehicle.to,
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
