//! The async side: a MAVLink connection (UDP, TCP, as `mavlink` addresses them:
//! `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT`, ...), a reader task that turns it
//! into a channel, and the drivers that run the pure protocol machines over it. The clock is
//! passed in.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{AsyncMavConnection, MavHeader, Message};
use thiserror::Error;
use tokio::sync::mpsc;

use crate::command::{CommandError, CommandExchange};
use crate::monitor::{VehicleEvent, VehicleMonitor};
use crate::upload::{MissionUpload, UploadError, UploadReport};

/// What [`Link::spawn_reader`] delivers: each message with its sender's header.
pub type Inbox = mpsc::Receiver<(MavHeader, MavMessage)>;

/// A link failure (as opposed to a protocol outcome).
#[derive(Debug, Error)]
pub enum LinkError {
    #[error("MAVLink connection {address}: {source}")]
    Connect {
        address: String,
        source: std::io::Error,
    },
    #[error("sending {message}: {detail}")]
    Send {
        message: &'static str,
        detail: String,
    },
    #[error("the link closed")]
    Closed,
    #[error(transparent)]
    Upload(#[from] UploadError),
    #[error(transparent)]
    Command(#[from] CommandError),
}

/// One MAVLink connection, our system and component ids on it, and what was dropped.
pub struct Link {
    conn: Arc<mavlink::AsyncConnection<MavMessage>>,
    us: (u8, u8),
    sequence: AtomicU8,
    /// Frames that did not parse (bad CRC, unknown id, truncated).
    pub unreadable: Arc<AtomicU64>,
}

impl Link {
    /// Opens `address` as ground station `us` (system, component; 255/190 is a GCS's custom).
    pub async fn connect(address: &str, us: (u8, u8)) -> Result<Self, LinkError> {
        let conn = mavlink::connect_async::<MavMessage>(address)
            .await
            .map_err(|source| LinkError::Connect {
                address: address.to_string(),
                source,
            })?;
        Ok(Self {
            conn: Arc::new(conn),
            us,
            sequence: AtomicU8::new(0),
            unreadable: Arc::new(AtomicU64::new(0)),
        })
    }

    /// Sends one message with our header.
    pub async fn send(&self, msg: &MavMessage) -> Result<(), LinkError> {
        let header = MavHeader {
            system_id: u32::from(self.us.0),
            component_id: self.us.1,
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
        };
        self.conn
            .send(&header, msg)
            .await
            .map(|_| ())
            .map_err(|e| LinkError::Send {
                message: msg.message_name(),
                detail: e.to_string(),
            })
    }

    /// A task reading the connection into a channel (cancel-safe for `select!`, unlike a
    /// `recv` in flight). Unreadable frames are counted and skipped; the channel closes when
    /// the connection fails for good or the receiver is dropped.
    pub fn spawn_reader(&self) -> Inbox {
        let (tx, rx) = mpsc::channel(256);
        let conn = self.conn.clone();
        let unreadable = self.unreadable.clone();
        tokio::spawn(async move {
            loop {
                match conn.recv().await {
                    Ok(m) => {
                        if tx.send(m).await.is_err() {
                            return;
                        }
                    }
                    Err(mavlink::error::MessageReadError::Io(e))
                        if e.kind() != std::io::ErrorKind::InvalidData =>
                    {
                        // a socket error that is not a bad frame: wait a little and go on
                        // (UDP reports a refused port this way); the receiver decides on loss
                        if tx.is_closed() {
                            return;
                        }
                        tokio::time::sleep(Duration::from_millis(50)).await;
                    }
                    Err(_) => {
                        unreadable.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        });
        rx
    }

    /// Whether a message from `header` is from `target` and, when it is addressed, to us.
    pub fn is_for_us_from(&self, header: &MavHeader, msg: &MavMessage, target: (u8, u8)) -> bool {
        header.system_id == u32::from(target.0)
            && msg
                .target_system_id()
                .is_none_or(|s| s == 0 || s == self.us.0)
    }
}

/// Runs `upload` to its end over `link`, reading `rx` (from [`Link::spawn_reader`]) and taking
/// the time in ms from `now_ms`.
pub async fn run_upload(
    link: &Link,
    rx: &mut Inbox,
    upload: &mut MissionUpload,
    target: (u8, u8),
    now_ms: &(dyn Fn() -> u64 + Sync),
) -> Result<UploadReport, LinkError> {
    for m in upload.start(now_ms()) {
        link.send(&m).await?;
    }
    loop {
        if let Some(r) = upload.outcome() {
            return r.clone().map_err(LinkError::from);
        }
        let wait = upload
            .deadline_ms()
            .map_or(0, |d| d.saturating_sub(now_ms()));
        let out = tokio::select! {
            got = rx.recv() => match got {
                None => return Err(LinkError::Closed),
                Some((h, m)) if link.is_for_us_from(&h, &m, target) => upload.on_message(&m, now_ms()),
                Some(_) => Vec::new(),
            },
            () = tokio::time::sleep(Duration::from_millis(wait)) => upload.on_tick(now_ms()),
        };
        for m in out {
            link.send(&m).await?;
        }
    }
}

/// Runs one COMMAND_LONG exchange to its end over `link`, folding every message of the target
/// that passes by into `monitor` (the telemetry keeps flowing while a command waits).
pub async fn run_command(
    link: &Link,
    rx: &mut Inbox,
    cmd: &mut CommandExchange,
    monitor: &mut VehicleMonitor,
    target: (u8, u8),
    now_ms: &(dyn Fn() -> u64 + Sync),
) -> Result<Vec<VehicleEvent>, LinkError> {
    let mut events = Vec::new();
    for m in cmd.start(now_ms()) {
        link.send(&m).await?;
    }
    loop {
        if let Some(r) = cmd.outcome() {
            return r.clone().map(|()| events).map_err(LinkError::from);
        }
        let wait = cmd.deadline_ms().map_or(0, |d| d.saturating_sub(now_ms()));
        let out = tokio::select! {
            got = rx.recv() => match got {
                None => return Err(LinkError::Closed),
                Some((h, m)) if link.is_for_us_from(&h, &m, target) => {
                    events.extend(monitor.on_message(&m, now_ms()));
                    cmd.on_message(&m, now_ms());
                    Vec::new()
                }
                Some(_) => Vec::new(),
            },
            () = tokio::time::sleep(Duration::from_millis(wait)) => {
                events.extend(monitor.on_tick(now_ms()));
                cmd.on_tick(now_ms())
            }
        };
        for m in out {
            link.send(&m).await?;
        }
    }
}

/// Watches the target for `for_ms`, or until `stop` says so after an event: the events.
pub async fn watch(
    rx: &mut Inbox,
    link: &Link,
    monitor: &mut VehicleMonitor,
    target: (u8, u8),
    now_ms: &(dyn Fn() -> u64 + Sync),
    for_ms: u64,
    stop: impl Fn(&VehicleEvent) -> bool,
) -> Vec<(u64, VehicleEvent)> {
    let end = now_ms() + for_ms;
    let mut events = Vec::new();
    while now_ms() < end {
        let got = tokio::select! {
            got = rx.recv() => got,
            () = tokio::time::sleep(Duration::from_millis(50)) => None,
        };
        let t = now_ms();
        let mut new = monitor.on_tick(t);
        if let Some((h, m)) = got
            && link.is_for_us_from(&h, &m, target)
        {
            new.extend(monitor.on_message(&m, t));
        }
        let done = new.iter().any(&stop);
        events.extend(new.into_iter().map(|e| (t, e)));
        if done {
            break;
        }
    }
    events
}

/// Settings of [`fly_mission`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FlyConfig {
    pub upload: crate::upload::UploadConfig,
    pub command: crate::command::CommandConfig,
    /// Silence after which the vehicle is lost (ms).
    pub heartbeat_timeout_ms: u64,
    /// How long the flight may take before it is given up (ms).
    pub max_flight_ms: u64,
}

impl Default for FlyConfig {
    fn default() -> Self {
        Self {
            upload: crate::upload::UploadConfig::default(),
            command: crate::command::CommandConfig::default(),
            heartbeat_timeout_ms: 3000,
            max_flight_ms: 3_600_000,
        }
    }
}

/// How a mission flight went.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightReport {
    pub upload: UploadReport,
    /// Every event with its time (ms on the caller's clock).
    pub events: Vec<(u64, VehicleEvent)>,
    /// The items the vehicle reported reached, in order.
    pub items_reached: Vec<u16>,
    /// The last item was reached.
    pub completed: bool,
    /// Why it ended otherwise: the vehicle lost, a failsafe, or the time limit.
    pub ended_by: Option<String>,
}

/// Mission mode: uploads `items`, arms the vehicle, starts the mission (COMMAND_LONG, each
/// checked against its COMMAND_ACK) and follows it until the last item is reached, the vehicle
/// is lost, the autopilot enters a failsafe, or `cfg.max_flight_ms` passes. A refused upload or
/// command is an error; how the flight itself ended is in the report.
pub async fn fly_mission(
    link: &Link,
    rx: &mut Inbox,
    target: (u8, u8),
    items: Vec<mavlink::dialects::ardupilotmega::MISSION_ITEM_INT_DATA>,
    cfg: FlyConfig,
    now_ms: &(dyn Fn() -> u64 + Sync),
) -> Result<FlightReport, LinkError> {
    use mavlink::dialects::ardupilotmega::MavCmd;
    let last = items.len().checked_sub(1).map(|k| k as u16);
    let mut upload = MissionUpload::new(items, target, cfg.upload);
    let up = run_upload(link, rx, &mut upload, target, now_ms).await?;
    let mut monitor = VehicleMonitor::new(cfg.heartbeat_timeout_ms);
    let mut events = Vec::new();
    for (command, p1) in [
        (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
        (MavCmd::MAV_CMD_MISSION_START, 0.0),
    ] {
        let mut c = CommandExchange::new(
            command,
            [p1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            target,
            cfg.command,
        );
        let t = now_ms();
        let got = run_command(link, rx, &mut c, &mut monitor, target, now_ms).await?;
        events.extend(got.into_iter().map(|e| (t, e)));
    }
    let done = |e: &VehicleEvent| match e {
        VehicleEvent::ItemReached { seq } => Some(*seq) == last,
        VehicleEvent::Lost { .. } | VehicleEvent::Failsafe { .. } => true,
        _ => false,
    };
    let already = events.iter().any(|(_, e)| done(e));
    if !already && last.is_some() {
        let got = watch(
            rx,
            link,
            &mut monitor,
            target,
            now_ms,
            cfg.max_flight_ms,
            done,
        )
        .await;
        events.extend(got);
    }
    let completed = last.is_none_or(|l| monitor.telemetry.items_reached.contains(&l));
    let ended_by = (!completed).then(|| {
        events
            .iter()
            .find_map(|(_, e)| match e {
                VehicleEvent::Lost { silent_ms } => {
                    Some(format!("vehicle lost: no heartbeat for {silent_ms} ms"))
                }
                VehicleEvent::Failsafe { mode } => {
                    Some(format!("failsafe: the autopilot entered {mode:?}"))
                }
                _ => None,
            })
            .unwrap_or_else(|| format!("not finished within {} ms", cfg.max_flight_ms))
    });
    Ok(FlightReport {
        upload: up,
        events,
        items_reached: monitor.telemetry.items_reached.clone(),
        completed,
        ended_by,
    })
}
