//! The dashboard on the built-in Barolo parcel with a made-up moving fleet, without zenoh or
//! agents: for looking at the page.
//!
//! `cargo run --release -p vigna-dashboard --example dashboard_demo [ADDR]` (default
//! 127.0.0.1:8080), then open the address in a browser. Ctrl-C stops it.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use vigna_dashboard::{DEFAULT_HTTP_ADDR, DashboardFeed};
use vigna_domain::map::{MapSource, MappedRow, Mesh, TerrainGrid};
use vigna_domain::{AgentId, Enu, FleetId, Scenario, TaskId, VehicleKind, VineyardMap};
use vigna_wire::messages::*;

fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or_default()
}

fn id(s: &str) -> AgentId {
    AgentId::new(s).unwrap_or_else(|e| panic!("{e}"))
}

fn map_of(scenario: &Scenario) -> MapResource {
    let rows: Vec<MappedRow> = scenario
        .rows
        .iter()
        .map(|r| MappedRow {
            index: r.index as u32,
            centerline: r.centerline.iter().step_by(5).copied().collect(),
            ends: r.ends(),
            width_m: r.canopy.width_m,
            height_m: r.canopy.top_m,
            mesh: Mesh::default(),
        })
        .collect();
    // Headland turning areas: a strip beyond each end of the row block.
    let strip = |end: usize, out: f64| -> Vec<[f64; 2]> {
        let (Some(first), Some(last)) = (rows.first(), rows.last()) else {
            return Vec::new();
        };
        let (a, b) = (first.ends[end], last.ends[end]);
        let (o0, o1) = (first.ends[1 - end], first.ends[end]);
        let len = ((o1[0] - o0[0]).powi(2) + (o1[1] - o0[1]).powi(2))
            .sqrt()
            .max(1e-9);
        let d = [(o1[0] - o0[0]) / len * out, (o1[1] - o0[1]) / len * out];
        vec![a, b, [b[0] + d[0], b[1] + d[1]], [a[0] + d[0], a[1] + d[1]]]
    };
    let turning_areas = vec![strip(0, 6.0), strip(1, 6.0)];
    let virtual_obstacles = rows
        .iter()
        .flat_map(|r| {
            let [a, b] = r.ends;
            let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2))
                .sqrt()
                .max(1e-9);
            let d = [(b[0] - a[0]) / len * 6.0, (b[1] - a[1]) / len * 6.0];
            [
                [a, [a[0] - d[0], a[1] - d[1]]],
                [b, [b[0] + d[0], b[1] + d[1]]],
            ]
        })
        .collect();
    let map = VineyardMap {
        version: 2,
        source: MapSource::PointCloud,
        origin: scenario.spec.origin,
        boundary: scenario.boundary.clone(),
        terrain: TerrainGrid {
            origin: [0.0, 0.0],
            cell_m: 1.0,
            cols: 0,
            rows: 0,
            heights: Vec::new(),
        },
        rows,
        virtual_obstacles,
        turning_areas,
        grid: None,
    };
    MapResource {
        hash: vigna_wire::map_hash(&map),
        map,
    }
}

fn agent_status(kind: VehicleKind, name: &str, e: f64, n: f64, yaw: f64, t: f64) -> AgentStatus {
    AgentStatus {
        agent: id(name),
        kind,
        incarnation: 1,
        seq: (t * 5.0) as u64,
        sim_time_s: t,
        state: AgentState::Working,
        task: None,
        task_epoch: 1,
        progress: 0.0,
        battery: (0.95 - t as f32 / 3000.0).max(0.1),
        pose: Pose {
            enu: Enu::new(e, n, 290.0),
            geo: vigna_domain::GeoPoint::new(0.0, 0.0, 0.0),
            yaw_deg: yaw,
        },
        speed_mps: 1.0,
        map_version: Some(2),
        held_events: 0,
        figures: BTreeMap::new(),
        envelope: None,
    }
}

/// Where the UGV is after `s` metres along a snake through the inter-rows.
fn along_rows(map: &VineyardMap, s: f64) -> (f64, f64, f64) {
    let rows = &map.rows;
    if rows.len() < 2 {
        return (0.0, 0.0, 0.0);
    }
    let mut s = s;
    loop {
        for i in 0..rows.len() - 1 {
            let mid = |k: usize| {
                let (p, q) = (rows[i].ends[k], rows[i + 1].ends[k]);
                [(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0]
            };
            let (mut a, mut b) = (mid(0), mid(1));
            if i % 2 == 1 {
                std::mem::swap(&mut a, &mut b);
            }
            let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            if s <= len {
                let f = s / len.max(1e-9);
                let yaw = (b[1] - a[1]).atan2(b[0] - a[0]).to_degrees();
                return (a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f, yaw);
            }
            s -= len;
        }
    }
}

/// The survey grid shown on the page: eight lines across the parcel.
fn survey_plan() -> Vec<[f64; 3]> {
    (0..8)
        .flat_map(|i| {
            let n = -70.0 + 20.0 * i as f64;
            let (a, b) = if i % 2 == 0 {
                (-70.0, 70.0)
            } else {
                (70.0, -70.0)
            };
            [[a, n, 330.0], [b, n, 330.0]]
        })
        .collect()
}

/// The in-field phase's progress at `t` (s).
fn in_field_progress(t: f64) -> f32 {
    (t as f32 / 300.0).clamp(0.0, 1.0)
}

/// The made-up fleet: a fixed-wing circling, a quadrotor hovering (lost after 20 s) and a UGV
/// snaking through the inter-rows.
struct MadeUpFleet {
    fleet: FleetId,
    scenario: String,
    map: MapResource,
    plan: Vec<[f64; 3]>,
    started: u64,
}

impl MadeUpFleet {
    /// The fleet's status `t` seconds in.
    fn status_at(&self, t: f64) -> FleetStatus {
        let lost = t > 20.0;
        FleetStatus {
            mission: self.mission_at(t),
            agents: self.agents_at(t),
            tasks: tasks_at(t),
            alerts: if lost {
                vec![Alert {
                    at_ms: self.started + 20_000,
                    level: AlertLevel::Warning,
                    agent: Some(id("q4t-1")),
                    text: "q4t-1 lost: no status for 2 s".to_owned(),
                }]
            } else {
                Vec::new()
            },
            dropped: DropCounters::default(),
            now_ms: now_ms(),
        }
    }

    /// The mission: in the field, the phases before it done.
    fn mission_at(&self, t: f64) -> MissionStatus {
        MissionStatus {
            fleet: self.fleet.clone(),
            scenario: self.scenario.clone(),
            phase: Some(Phase::InField),
            phases: vec![
                phase(Phase::Survey, PhaseState::Done, 1.0),
                phase(Phase::MapBuild, PhaseState::Done, 1.0),
                phase(Phase::Allocation, PhaseState::Done, 1.0),
                phase(Phase::InField, PhaseState::Running, in_field_progress(t)),
            ],
            finished: false,
            map_version: Some(2),
            map_hash: Some(self.map.hash.clone()),
            tasks: TaskCounts {
                total: 3,
                pending: 0,
                assigned: 2,
                done: 1,
                failed: 0,
            },
            survey_plan: self.plan.clone(),
            started_ms: Some(self.started),
            finished_ms: None,
        }
    }

    /// The three agents where they are at `t`; the quadrotor offline after 20 s.
    fn agents_at(&self, t: f64) -> Vec<AgentEntry> {
        let (ue, un, uyaw) = along_rows(&self.map.map, t * 1.2);
        let a = t * 0.09;
        let fw = agent_status(
            VehicleKind::FixedWing,
            "mh900-1",
            70.0 * a.cos(),
            55.0 * a.sin(),
            a.to_degrees() + 90.0,
            t,
        );
        let q = agent_status(
            VehicleKind::Quadrotor,
            "q4t-1",
            -20.0 + 8.0 * (t * 0.3).sin(),
            10.0,
            0.0,
            t,
        );
        let ugv = agent_status(VehicleKind::Ugv4ws, "disafa-1", ue, un, uyaw, t);
        let lost = t > 20.0;
        vec![
            AgentEntry {
                agent: id("mh900-1"),
                online: true,
                last_status: Some(fw),
                age_ms: Some(150),
            },
            AgentEntry {
                agent: id("disafa-1"),
                online: true,
                last_status: Some(ugv),
                age_ms: Some(90),
            },
            AgentEntry {
                agent: id("q4t-1"),
                online: !lost,
                last_status: Some(q),
                age_ms: Some(if lost {
                    ((t - 20.0) * 1000.0) as u64
                } else {
                    100
                }),
            },
        ]
    }
}

/// The three tasks at `t`: the survey done, the UGV's passes and a spray running.
fn tasks_at(t: f64) -> Vec<TaskEntry> {
    vec![
        task(
            "survey",
            "survey grid",
            Some("mh900-1"),
            TaskState::Done,
            1.0,
        ),
        task(
            "pass-1",
            "passes 1–12 (scouting)",
            Some("disafa-1"),
            TaskState::Running,
            in_field_progress(t),
        ),
        task(
            "spray-3",
            "spray row 3",
            Some("q4t-1"),
            TaskState::Running,
            0.4,
        ),
    ]
}

#[tokio::main]
async fn main() -> std::io::Result<()> {
    let addr = std::env::args()
        .nth(1)
        .unwrap_or_else(|| DEFAULT_HTTP_ADDR.to_owned());
    let scenario = Scenario::barolo();
    let map = map_of(&scenario);
    let started = now_ms();
    let made_up = MadeUpFleet {
        fleet: FleetId::new("demo").unwrap_or_else(|e| panic!("{e}")),
        scenario: scenario.spec.name.clone(),
        map: map.clone(),
        plan: survey_plan(),
        started,
    };
    let (status_tx, status) = tokio::sync::watch::channel(Arc::new(made_up.status_at(0.0)));
    let (_map_tx, map_rx) = tokio::sync::watch::channel(Some(Arc::new(map.clone())));
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        loop {
            tick.tick().await;
            let t = (now_ms() - started) as f64 / 1000.0;
            status_tx.send_replace(Arc::new(made_up.status_at(t)));
        }
    });
    let listener = tokio::net::TcpListener::bind(&addr).await?;
    println!("dashboard demo on http://{}/", listener.local_addr()?);
    let feed = DashboardFeed {
        status,
        map: map_rx,
    };
    vigna_dashboard::serve(listener, feed, async {
        let _ = tokio::signal::ctrl_c().await;
    })
    .await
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

fn task(t: &str, label: &str, who: Option<&str>, state: TaskState, progress: f32) -> TaskEntry {
    TaskEntry {
        task: TaskId::new(t).unwrap_or_else(|e| panic!("{e}")),
        label: label.to_owned(),
        agent: who.map(id),
        state,
        progress,
        reassignments: 0,
        note: None,
    }
}
