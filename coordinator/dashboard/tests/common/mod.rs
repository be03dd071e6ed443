//! A synthetic feed for the dashboard tests: a small parcel with three rows, three vehicles of
//! the three kinds (the quadrotor offline), the in-field phase running, four tasks and an alert.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::sync::Arc;

use tokio::net::TcpListener;
use tokio::sync::{oneshot, watch};
use vigna_dashboard::DashboardFeed;
use vigna_domain::map::{MapSource, MappedRow, Mesh, OccupancyGrid, TerrainGrid};
use vigna_domain::{AgentId, Enu, FleetId, GeoPoint, TaskId, VehicleKind, VineyardMap};
use vigna_wire::messages::*;

pub const T0_MS: u64 = 1_760_000_000_000;

fn agent(id: &str) -> AgentId {
    AgentId::new(id).expect("agent id")
}

fn task(id: &str) -> TaskId {
    TaskId::new(id).expect("task id")
}

fn status(id: &str, kind: VehicleKind, e: f64, n: f64, yaw: f64, st: AgentState) -> AgentStatus {
    AgentStatus {
        agent: agent(id),
        kind,
        incarnation: T0_MS,
        seq: 1,
        sim_time_s: 10.0,
        state: st,
        task: None,
        task_epoch: 0,
        progress: 0.0,
        battery: 0.8,
        pose: Pose {
            enu: Enu::new(e, n, 300.0),
            geo: GeoPoint::new(44.6, 7.9, 300.0),
            yaw_deg: yaw,
        },
        speed_mps: 1.2,
        map_version: Some(2),
        held_events: 0,
        figures: BTreeMap::new(),
        envelope: None,
    }
}

/// The UGV's east position at `step`: it drives east along its inter-row.
pub fn ugv_east(step: u32) -> f64 {
    20.0 + 2.0 * step as f64
}

/// The fleet status at `step` (0 for the first snapshot): the UGV and the wing move with it.
pub fn fleet(step: u32) -> FleetStatus {
    let t = step as f64;
    let mut fw = status(
        "fw-1",
        VehicleKind::FixedWing,
        60.0 + 40.0 * (t * 0.2).cos(),
        40.0 + 25.0 * (t * 0.2).sin(),
        90.0 + t * 0.2_f64.to_degrees(),
        AgentState::Working,
    );
    fw.speed_mps = 16.0;
    let mut ugv = status(
        "ugv-1",
        VehicleKind::Ugv4ws,
        ugv_east(step),
        27.5,
        0.0,
        AgentState::Working,
    );
    ugv.task = Some(task("pass-1"));
    ugv.progress = 0.2 + 0.05 * t as f32;
    let quad = status(
        "quad-1",
        VehicleKind::Quadrotor,
        100.0,
        12.0,
        90.0,
        AgentState::Idle,
    );
    let phases = vec![
        phase(Phase::Survey, PhaseState::Done, 1.0),
        phase(Phase::MapBuild, PhaseState::Done, 1.0),
        phase(Phase::Allocation, PhaseState::Done, 1.0),
        phase(Phase::InField, PhaseState::Running, 0.35),
    ];
    let survey_plan = (0..4)
        .flat_map(|i| {
            let n = 10.0 + 17.0 * i as f64;
            let (a, b) = if i % 2 == 0 {
                (5.0, 115.0)
            } else {
                (115.0, 5.0)
            };
            [[a, n, 340.0], [b, n, 340.0]]
        })
        .collect();
    FleetStatus {
        mission: MissionStatus {
            fleet: FleetId::new("demo").expect("fleet id"),
            scenario: "test parcel".to_owned(),
            phase: Some(Phase::InField),
            phases,
            finished: false,
            map_version: Some(2),
            map_hash: Some("ab".repeat(32)),
            tasks: TaskCounts {
                total: 4,
                pending: 1,
                assigned: 2,
                done: 1,
                failed: 0,
            },
            survey_plan,
            started_ms: Some(T0_MS - 95_000),
            finished_ms: None,
        },
        agents: vec![
            AgentEntry {
                agent: agent("fw-1"),
                online: true,
                last_status: Some(fw),
                age_ms: Some(120),
            },
            AgentEntry {
                agent: agent("ugv-1"),
                online: true,
                last_status: Some(ugv),
                age_ms: Some(80),
            },
            AgentEntry {
                agent: agent("quad-1"),
                online: false,
                last_status: Some(quad),
                age_ms: Some(12_500 + 200 * step as u64),
            },
        ],
        tasks: vec![
            task_entry(
                "survey",
                "survey grid",
                Some("fw-1"),
                TaskState::Done,
                1.0,
                0,
            ),
            task_entry(
                "pass-1",
                "pass 1 forward (scouting)",
                Some("ugv-1"),
                TaskState::Running,
                0.2 + 0.05 * t as f32,
                0,
            ),
            task_entry(
                "spray-2",
                "spray row 2 <b>west</b>",
                None,
                TaskState::Pending,
                0.0,
                1,
            ),
            task_entry(
                "scout-3",
                "scout row 3 canopy",
                Some("fw-1"),
                TaskState::Assigned,
                0.0,
                0,
            ),
        ],
        alerts: vec![Alert {
            at_ms: T0_MS - 2_000,
            level: AlertLevel::Warning,
            agent: Some(agent("quad-1")),
            text: "quad-1 lost: no status for 12 s; spray-2 back to pending".to_owned(),
        }],
        dropped: DropCounters::default(),
        now_ms: T0_MS + 200 * step as u64,
    }
}

fn phase(phase: Phase, state: PhaseState, progress: f32) -> PhaseReport {
    PhaseReport {
        phase,
        state,
        progress,
        figures: BTreeMap::new(),
        notes: Default::default(),
    }
}

fn task_entry(
    id: &str,
    label: &str,
    who: Option<&str>,
    state: TaskState,
    progress: f32,
    reassignments: u32,
) -> TaskEntry {
    TaskEntry {
        task: task(id),
        label: label.to_owned(),
        agent: who.map(agent),
        state,
        progress,
        reassignments,
        note: None,
    }
}

/// A small map: a 120 m × 70 m parcel, three rows running east, headlands at both ends.
pub fn map() -> MapResource {
    let rows = (0..3)
        .map(|i| {
            let n = 20.0 + 15.0 * i as f64;
            MappedRow {
                index: i + 1,
                centerline: vec![[15.0, n], [60.0, n + 0.4], [105.0, n]],
                ends: [[15.0, n], [105.0, n]],
                width_m: 0.9,
                height_m: 1.8,
                mesh: Mesh {
                    vertices: vec![[15.0, n as f32, 301.0]; 64],
                    triangles: vec![[0, 1, 2]; 32],
                },
            }
        })
        .collect();
    let boundary = vec![[0.0, 0.0], [120.0, 4.0], [118.0, 72.0], [2.0, 68.0]];
    let mut virtual_obstacles = Vec::new();
    for i in 0..3 {
        let n = 20.0 + 15.0 * i as f64;
        virtual_obstacles.push([[15.0, n], [0.8, n]]);
        virtual_obstacles.push([[105.0, n], [119.3, n]]);
    }
    MapResource {
        hash: "ab".repeat(32),
        map: VineyardMap {
            version: 2,
            source: MapSource::PointCloud,
            origin: GeoPoint::new(44.6, 7.9, 300.0),
            boundary,
            terrain: TerrainGrid {
                origin: [0.0, 0.0],
                cell_m: 2.0,
                cols: 61,
                rows: 37,
                heights: vec![300.0; 61 * 37],
            },
            rows,
            virtual_obstacles,
            turning_areas: vec![
                vec![[0.4, 10.0], [12.0, 10.0], [12.0, 60.0], [1.6, 60.0]],
                vec![[108.0, 10.0], [119.6, 10.0], [118.9, 60.0], [108.0, 60.0]],
            ],
            grid: Some(OccupancyGrid {
                origin: [0.0, 0.0],
                resolution_m: 0.5,
                cols: 240,
                rows: 144,
                cells: vec![0; 240 * 144],
            }),
        },
    }
}

/// A dashboard served on a free loopback port, with the senders that drive it.
pub struct Served {
    pub addr: std::net::SocketAddr,
    pub status: watch::Sender<Arc<FleetStatus>>,
    pub map: watch::Sender<Option<Arc<MapResource>>>,
    stop: Option<oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
}

impl Served {
    /// Starts `serve` on 127.0.0.1:0 on the current runtime.
    pub async fn start(map: Option<MapResource>) -> Served {
        let listener = TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind loopback");
        let addr = listener.local_addr().expect("local addr");
        let (status, status_rx) = watch::channel(Arc::new(fleet(0)));
        let (map, map_rx) = watch::channel(map.map(Arc::new));
        let (stop, stop_rx) = oneshot::channel::<()>();
        let feed = DashboardFeed {
            status: status_rx,
            map: map_rx,
        };
        let task = tokio::spawn(vigna_dashboard::serve(listener, feed, async move {
            let _ = stop_rx.await;
        }));
        Served {
            addr,
            status,
            map,
            stop: Some(stop),
            task: Some(task),
        }
    }

    /// Resolves the shutdown future and waits for `serve` to return.
    pub async fn stop(mut self) -> std::io::Result<()> {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        match self.task.take() {
            Some(task) => task.await.expect("serve task panicked"),
            None => Ok(()),
        }
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        if let Some(task) = self.task.take() {
            task.abort();
        }
    }
}
