//! The UGV's sortie plots (Figs. 18–19): the track among the passes' lines, the first turn
//! between passes enlarged, and the steering and wheel-speed commands against what the vehicle
//! actuated.

use vigna_ugv::drive::{DriveLog, TurnInfo};

use crate::plots::{
    CONTEXT, FLOWN, FOURTH, Panel, REFERENCE, THIRD, clipped, ring, series, window_around,
};

/// The UGV's drive: the track among the passes' lines, and steering and wheel-speed commands
/// against what the vehicle actuated.
pub fn drive_panels(log: &DriveLog, lines: &[Vec<[f64; 2]>], rows: &[Vec<[f64; 2]>]) -> Vec<Panel> {
    let mut track: Vec<_> = lines
        .iter()
        .map(|l| series("pass lines", CONTEXT, l.iter().map(|p| (p[0], p[1]))))
        .collect();
    track.push(series(
        "driven",
        FLOWN,
        log.track.iter().map(|s| (s.pose.x, s.pose.y)),
    ));
    let mut panels = vec![Panel {
        title: "track over the passes".into(),
        x_desc: "east (m)",
        y_desc: "north (m)",
        series: track,
        equal_scale: true,
        ..Panel::default()
    }];
    // the first turn between two passes (else the first turn), enlarged
    let turn = log
        .turns
        .iter()
        .find(|t| t.to_pass > 0)
        .or_else(|| log.turns.first());
    if let Some(turn) = turn
        && let Some(panel) = turn_panel(log, turn, lines, rows)
    {
        panels.push(panel);
    }
    panels.extend(command_panels(log));
    panels
}

/// One turn enlarged: the rows and pass lines near it, its RRT* nodes and the track driven.
fn turn_panel(
    log: &DriveLog,
    turn: &TurnInfo,
    lines: &[Vec<[f64; 2]>],
    rows: &[Vec<[f64; 2]>],
) -> Option<Panel> {
    let window = window_around(turn.waypoints.iter().map(|p| (p.x, p.y)), 3.0)?;
    let mut near: Vec<_> = rows
        .iter()
        .map(|fp| clipped("row meshes", CONTEXT, ring(fp), window))
        .collect();
    for l in lines {
        near.push(clipped(
            "pass lines",
            THIRD,
            l.iter().map(|p| (p[0], p[1])),
            window,
        ));
    }
    near.push(series(
        "RRT* nodes",
        REFERENCE,
        turn.waypoints.iter().map(|p| (p.x, p.y)),
    ));
    near.push(clipped(
        "driven",
        FLOWN,
        log.track.iter().map(|s| (s.pose.x, s.pose.y)),
        window,
    ));
    Some(Panel {
        title: format!(
            "turn into pass {} enlarged: RRT* nodes ({} cusps) and the {} reference driven",
            turn.to_pass,
            turn.cusps,
            if turn.dwa_reference { "DWA" } else { "RRT*" }
        ),
        x_desc: "east (m)",
        y_desc: "north (m)",
        series: near,
        equal_scale: true,
        window: Some(window),
        ..Panel::default()
    })
}

/// Steering angles and wheel speeds (front left, rear right): commanded and actuated.
fn command_panels(log: &DriveLog) -> [Panel; 2] {
    let c = &log.commands;
    [
        Panel {
            title: "steering: commanded and actuated".into(),
            x_desc: "time (s)",
            y_desc: "rad",
            series: vec![
                series(
                    "front, commanded",
                    REFERENCE,
                    c.iter().map(|s| (s.t, s.delta_cmd[0])),
                ),
                series(
                    "front, actuated",
                    FLOWN,
                    c.iter().map(|s| (s.t, s.delta_act[0])),
                ),
                series(
                    "rear, commanded",
                    THIRD,
                    c.iter().map(|s| (s.t, s.delta_cmd[1])),
                ),
                series(
                    "rear, actuated",
                    FOURTH,
                    c.iter().map(|s| (s.t, s.delta_act[1])),
                ),
            ],
            equal_scale: false,
            ..Panel::default()
        },
        Panel {
            title: "wheel speeds (front left, rear right): commanded and actuated".into(),
            x_desc: "time (s)",
            y_desc: "rad/s",
            series: vec![
                series(
                    "FL commanded",
                    REFERENCE,
                    c.iter().map(|s| (s.t, s.omega_cmd[0])),
                ),
                series(
                    "FL actuated",
                    FLOWN,
                    c.iter().map(|s| (s.t, s.omega_act[0])),
                ),
                series(
                    "RR commanded",
                    THIRD,
                    c.iter().map(|s| (s.t, s.omega_cmd[3])),
                ),
                series(
                    "RR actuated",
                    FOURTH,
                    c.iter().map(|s| (s.t, s.omega_act[3])),
                ),
            ],
            equal_scale: false,
            ..Panel::default()
        },
    ]
}
