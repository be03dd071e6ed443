//! Golden bytes: the exact encoding of one sample of every message. A layout change fails here;
//! when it is deliberate, bump `WIRE_VERSION` and update the bytes (the failure prints them).

use std::collections::BTreeMap;

use vigna_domain::map::{MapSource, TerrainGrid};
use vigna_domain::task::{Direction, Requirement, WorkKind};
use vigna_domain::{
    AgentId, Enu, FleetId, GeoPoint, Task, TaskId, TaskKind, VehicleKind, VineyardMap,
};

use crate::codec::{CodecError, WIRE_VERSION, WireMessage, decode, encode};
use crate::messages::*;

fn agent() -> AgentId {
    AgentId::new("ugv-1").unwrap()
}

fn task_id() -> TaskId {
    TaskId::new("pass-3").unwrap()
}

fn pose() -> Pose {
    Pose {
        enu: Enu::new(1.5, -2.0, 0.25),
        geo: GeoPoint::new(44.5, 7.5, 280.0),
        yaw_deg: 90.0,
    }
}

fn status() -> AgentStatus {
    let mut figures = BTreeMap::new();
    figures.insert("cte_m".to_string(), 0.125);
    AgentStatus {
        agent: agent(),
        kind: VehicleKind::Ugv4ws,
        incarnation: 1_700_000_000_000,
        seq: 7,
        sim_time_s: 1.5,
        state: AgentState::Working,
        task: Some(task_id()),
        task_epoch: 2,
        progress: 0.5,
        battery: 0.75,
        pose: pose(),
        speed_mps: 1.25,
        map_version: Some(1),
        held_events: 0,
        figures,
        envelope: Some(vigna_domain::PerformanceEnvelope {
            turn_radius_m: 50.0,
            turn_step_rad: 0.5,
            climb_gradient_max: 0.0625,
        }),
    }
}

fn event() -> AgentEvent {
    AgentEvent {
        agent: agent(),
        incarnation: 1_700_000_000_000,
        seq: 9,
        sim_time_s: 3.0,
        body: EventBody::TaskProgress {
            task: task_id(),
            epoch: 2,
            progress: 0.25,
        },
    }
}

fn capture_event() -> AgentEvent {
    AgentEvent {
        agent: AgentId::new("uav-1").unwrap(),
        incarnation: 1_700_000_000_000,
        seq: 1,
        sim_time_s: 10.0,
        body: EventBody::SurveyCapture(Capture {
            index: 0,
            time_s: 10.0,
            position: Enu::new(0.0, 0.0, 150.0),
            roll_deg: 1.0,
            pitch_deg: -1.0,
            yaw_deg: 0.0,
            footprint: [[-66.5, -50.0], [66.5, -50.0], [66.5, 50.0], [-66.5, 50.0]],
        }),
    }
}

fn assignment() -> TaskAssignment {
    TaskAssignment {
        agent: agent(),
        epoch: 2,
        route: vec![Task {
            id: task_id(),
            kind: TaskKind::Pass {
                inter_row: 3,
                direction: Direction::Reverse,
                work: WorkKind::Spraying,
                segment: None,
            },
            requirement: Requirement::Either,
        }],
    }
}

fn mission() -> MissionStatus {
    MissionStatus {
        fleet: FleetId::new("demo").unwrap(),
        scenario: "barolo".into(),
        phase: Some(Phase::MapBuild),
        phases: vec![
            PhaseReport {
                phase: Phase::Survey,
                state: PhaseState::NotRun("not built".into()),
                progress: 0.0,
                figures: BTreeMap::new(),
                notes: Default::default(),
            },
            PhaseReport {
                phase: Phase::MapBuild,
                state: PhaseState::Done,
                progress: 1.0,
                figures: [("rows_detected".to_string(), 16.0)].into_iter().collect(),
                notes: [("cloud_source".to_string(), "a file".to_string())]
                    .into_iter()
                    .collect(),
            },
        ],
        finished: false,
        map_version: Some(1),
        map_hash: Some("ab".into()),
        tasks: TaskCounts {
            total: 4,
            pending: 1,
            assigned: 1,
            done: 2,
            failed: 0,
        },
        survey_plan: vec![[-60.0, -20.0, 430.0], [60.0, -20.0, 432.5]],
        started_ms: Some(1000),
        finished_ms: None,
    }
}

fn fleet() -> FleetStatus {
    FleetStatus {
        mission: mission(),
        agents: vec![AgentEntry {
            agent: agent(),
            online: true,
            last_status: None,
            age_ms: Some(120),
        }],
        tasks: vec![TaskEntry {
            task: task_id(),
            label: "pass 3 forward (scouting)".into(),
            agent: Some(agent()),
            state: TaskState::Running,
            progress: 0.25,
            reassignments: 1,
            note: None,
        }],
        alerts: vec![Alert {
            at_ms: 4000,
            level: AlertLevel::Warning,
            agent: Some(agent()),
            text: "ugv-1 lost".into(),
        }],
        dropped: DropCounters {
            status: 1,
            events: 2,
            other: 0,
        },
        now_ms: 5000,
    }
}

fn map_resource() -> MapResource {
    let map = VineyardMap {
        version: 1,
        source: MapSource::Prior,
        origin: GeoPoint::new(44.5, 7.5, 280.0),
        boundary: vec![[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]],
        terrain: TerrainGrid {
            origin: [0.0, 0.0],
            cell_m: 5.0,
            cols: 1,
            rows: 1,
            heights: vec![280.0],
        },
        rows: vec![],
        virtual_obstacles: vec![],
        turning_areas: vec![],
        grid: None,
    };
    MapResource {
        hash: crate::map_hash(&map),
        map,
    }
}

fn check<T: WireMessage + PartialEq + std::fmt::Debug>(msg: T, golden: &str) {
    let bytes = encode(&msg).unwrap();
    assert_eq!(
        hex::encode(&bytes),
        golden,
        "{} layout changed; new bytes: {}",
        T::NAME,
        hex::encode(&bytes)
    );
    assert_eq!(decode::<T>(&bytes).unwrap(), msg);
    // The same bytes with one more byte, under another version, or cut short are refused.
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(matches!(
        decode::<T>(&longer),
        Err(CodecError::TrailingBytes { extra: 1, .. })
    ));
    let mut other = bytes.clone();
    other[0] = WIRE_VERSION + 1;
    assert!(matches!(
        decode::<T>(&other),
        Err(CodecError::UnknownVersion { found, .. }) if found == WIRE_VERSION + 1
    ));
    assert!(decode::<T>(&bytes[..bytes.len() - 1]).is_err());
    assert!(matches!(decode::<T>(&[]), Err(CodecError::Empty { .. })));
}

#[test]
fn golden_agent_status() {
    check(status(), GOLDEN_STATUS);
}
#[test]
fn golden_agent_event() {
    check(event(), GOLDEN_EVENT);
    check(capture_event(), GOLDEN_CAPTURE);
}
#[test]
fn golden_task_assignment() {
    check(assignment(), GOLDEN_ASSIGNMENT);
}
#[test]
fn golden_event_ack() {
    check(
        EventAck {
            agent: agent(),
            incarnation: 1_700_000_000_000,
            seq: 42,
        },
        GOLDEN_ACK,
    );
}
#[test]
fn golden_mission() {
    check(mission(), GOLDEN_MISSION);
}
#[test]
fn golden_fleet_status() {
    check(fleet(), GOLDEN_FLEET);
}
#[test]
fn golden_map() {
    check(map_resource(), GOLDEN_MAP);
}

#[test]
fn bad_ids_on_the_wire_are_refused() {
    let mut bytes = encode(&event()).unwrap();
    // The agent id starts after the version byte and its length byte: "ugv-1" -> "ugv/1".
    assert_eq!(&bytes[2..7], b"ugv-1");
    bytes[5] = b'/';
    // postcard reports a validation failure as a generic serde error; it is refused all the same.
    assert!(matches!(
        decode::<AgentEvent>(&bytes),
        Err(CodecError::Malformed { .. })
    ));
}

#[test]
fn oversized_payloads_are_refused_before_decoding() {
    let mut big = vec![crate::WIRE_VERSION];
    big.resize(AgentStatus::MAX_BYTES + 1, 0);
    assert!(matches!(
        decode::<AgentStatus>(&big),
        Err(CodecError::TooLarge { .. })
    ));
}

#[test]
fn json_is_readable_without_our_types() {
    let v: serde_json::Value = serde_json::from_slice(&crate::to_json(&status()).unwrap()).unwrap();
    assert_eq!(v["agent"], "ugv-1");
    assert_eq!(v["kind"], "ugv4ws");
    assert_eq!(v["state"], "working");
    assert_eq!(v["pose"]["geo"]["lat_deg"], 44.5);
}

const GOLDEN_STATUS: &str = "03057567762d310180d095ffbc3107000000000000f83f020106706173732d33020000003f0000403f000000000000f83f00000000000000c0000000000000d03f00000000004046400000000000001e4000000000008071400000000000805640000000000000f43f01010001056374655f6d000000000000c03f010000000000004940000000000000e03f000000000000b03f";
const GOLDEN_EVENT: &str = "03057567762d3180d095ffbc310900000000000008400106706173732d33020000803e";
const GOLDEN_CAPTURE: &str = "03057561762d3180d095ffbc3101000000000000244004000000000000002440000000000000000000000000000000000000000000c06240000000000000f03f000000000000f0bf00000000000000000000000000a050c000000000000049c00000000000a0504000000000000049c00000000000a0504000000000000049400000000000a050c00000000000004940";
const GOLDEN_ASSIGNMENT: &str = "03057567762d31020106706173732d33010301010002";
const GOLDEN_MISSION: &str = "030464656d6f066261726f6c6f0101020003096e6f74206275696c7400000000000001020000803f010d726f77735f64657465637465640000000000003040010c636c6f75645f736f7572636506612066696c65000101010261620401010200020000000000004ec000000000000034c00000000000e07a400000000000004e4000000000000034c00000000000087b4001e80700";
const GOLDEN_FLEET: &str = "030464656d6f066261726f6c6f0101020003096e6f74206275696c7400000000000001020000803f010d726f77735f64657465637465640000000000003040010c636c6f75645f736f7572636506612066696c65000101010261620401010200020000000000004ec000000000000034c00000000000e07a400000000000004e4000000000000034c00000000000087b4001e8070001057567762d31010001780106706173732d331970617373203320666f7277617264202873636f7574696e672901057567762d31020000803e010001a01f0101057567762d310a7567762d31206c6f73740102008827";
const GOLDEN_MAP: &str = "034031363233393539373039346430323032346230313438363733643238663736386666613630346634623132303665306332363861356161363933633335633934010000000000004046400000000000001e4000000000008071400300000000000000000000000000000000000000000000244000000000000000000000000000000000000000000000244000000000000000000000000000000000000000000000144001010100008c4300000000";
const GOLDEN_ACK: &str = "03057567762d3180d095ffbc312a";
