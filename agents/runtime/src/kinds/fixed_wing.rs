//! The fixed-wing's sortie: one survey task, the grid's waypoints flown by guidance + tube MPC
//! (`vigna_fixedwing::fly_mission_on`) on the plant the agent's vehicle source gives, with the
//! camera's captures reported as they are taken; and its plots (Figs. 9–11).

use std::collections::BTreeMap;

use vigna_domain::{Enu, TaskKind};
use vigna_fixedwing::{FlightConfig, FlightMetrics, FlightStep, SurveyFlightLog, Waypoint};
use vigna_wire::messages::Capture;

use crate::plant::PlantState;
use crate::plots::{CONTEXT, FLOWN, Panel, REFERENCE, THIRD, series, series3};
use crate::sortie::plan::{ReportSink, SortiePlan, SortieReport, plot, terrain_of};
use crate::sortie::tracking::{MOVED_EVERY_S, Outcome, Pace, SortieEnd, Tracker};

/// The survey task's waypoints and camera rate, checked.
fn survey_task(plan: &SortiePlan) -> Result<(Vec<Waypoint>, f64), String> {
    let [task] = plan.tasks.as_slice() else {
        return Err(format!(
            "a fixed-wing sortie flies one survey task, got {}",
            plan.tasks.len()
        ));
    };
    let TaskKind::Survey {
        waypoints,
        trigger_hz,
        ..
    } = &task.kind
    else {
        return Err(format!("{} is not a survey task", task.id));
    };
    if waypoints.len() < 2 {
        return Err("a survey needs at least two waypoints".into());
    }
    let wps = waypoints
        .iter()
        .map(|w| Waypoint {
            east: w.east,
            north: w.north,
            up: w.up,
        })
        .collect();
    Ok((wps, *trigger_hz))
}

/// What the flight's hook does at each control step: pace to the agent's clock, forward the
/// captures, report the aircraft every [`MOVED_EVERY_S`].
struct SurveyReporter<'a> {
    plan: &'a SortiePlan,
    pace: &'a Pace,
    sink: &'a ReportSink,
    next_report: f64,
    last: PlantState,
    index: u32,
}

impl SurveyReporter<'_> {
    fn on_step(&mut self, s: &FlightStep<'_>) -> bool {
        if !self.pace.wait_until(s.time_s) {
            return false;
        }
        let origin_alt = self.plan.map.origin.alt_m;
        if let Some(c) = s.capture {
            let corners = c
                .footprint
                .map_or([[0.0; 2]; 4], |f| f.map(|p| [p[0], p[1]]));
            let _ = self.sink.send(SortieReport::Capture(Capture {
                index: self.index,
                time_s: c.time_s,
                position: Enu::new(c.position[0], c.position[1], c.position[2] - origin_alt),
                roll_deg: c.roll.to_degrees(),
                pitch_deg: c.pitch.to_degrees(),
                yaw_deg: c.yaw.to_degrees(),
                footprint: corners,
            }));
            self.index += 1;
        }
        if s.time_s >= self.next_report {
            self.next_report = s.time_s + MOVED_EVERY_S;
            let a = s.state;
            self.last = PlantState {
                position: Enu::new(a.east, a.north, a.up - origin_alt),
                yaw_rad: std::f64::consts::FRAC_PI_2 - a.heading,
                speed_mps: a.airspeed,
                battery: self.plan.start.battery,
            };
            let progress = s.leg.map_or(0.0, |l| l as f64 / s.legs.max(1) as f64) as f32;
            let _ = self.sink.send(SortieReport::Moved {
                state: self.last,
                progress,
            });
            let _ = self.sink.send(SortieReport::Progress {
                task: self.plan.tasks[0].id.clone(),
                progress,
            });
        }
        true
    }
}

/// The fixed-wing's survey: one task, the grid's waypoints, flown by guidance + tube MPC.
pub(crate) fn survey(plan: &SortiePlan, pace: &Pace, tracker: &mut Tracker<'_>) -> SortieEnd {
    let (wps, trigger_hz) = survey_task(plan)?;
    let mut cfg = FlightConfig::default();
    cfg.wind.mean_enu_mps = plan.mean_wind_enu_mps;
    if trigger_hz.is_finite() && trigger_hz > 0.0 {
        cfg.camera.rate_hz = trigger_hz;
    }
    // the camera footprints and the height figures over the true ground (the map's without one)
    let map_ground = terrain_of(&plan.map);
    let truth = plan.truth();
    let ground = |e: f64, n: f64| match truth {
        Some(t) => t.ground(e, n),
        None => map_ground(e, n),
    };
    let mut plant = plan.vehicles.fixed_wing(plan.context(), &cfg, &wps)?;
    let mut reporter = SurveyReporter {
        plan,
        pace,
        sink: tracker.sink,
        next_report: 0.0,
        last: plan.start,
        index: 0,
    };
    tracker.start_up_to(0);
    let log = vigna_fixedwing::fly_mission_on(&mut *plant, &wps, &cfg, &ground, &mut |s| {
        reporter.on_step(s)
    })
    .map_err(|e| format!("survey flight: {e}"))?;
    plot(
        plan,
        "survey flight: guidance + tube MPC (Figs. 9–11)",
        &survey_panels(&log),
    );
    let m = &log.metrics;
    Ok(Outcome {
        state: reporter.last,
        figures: survey_figures(m, truth.is_some()),
        completed: usize::from(m.completed),
        failure: (!m.completed).then(|| format!("survey not completed: {}", m.unheld.join("; "))),
    })
}

/// The survey's figures for the report.
fn survey_figures(m: &FlightMetrics, truth_available: bool) -> BTreeMap<String, f64> {
    let mut f = BTreeMap::new();
    let mut put = |k: &str, v: f64| {
        f.insert(k.to_owned(), v);
    };
    put("captures", m.captures as f64);
    put("max_dev_pct", m.max_dev_pct.max);
    put("max_dev_altitude_pct", m.max_dev_pct.altitude);
    put("max_dev_heading_pct", m.max_dev_pct.heading);
    put("max_dev_airspeed_pct", m.max_dev_pct.airspeed);
    put("state_bound_pct", m.state_bound_pct);
    put(
        "state_exceedances",
        (m.state_exceedances.altitude + m.state_exceedances.heading + m.state_exceedances.airspeed)
            as f64,
    );
    put(
        "constraint_violations",
        m.constraint_violations.total as f64,
    );
    put("wind_mps", m.wind_mps);
    put("turbulence_sigma_mps", m.turbulence_sigma_mps);
    put("wind_max_mps", m.wind_max_mps);
    put("mpc_steps", m.mpc_steps as f64);
    put("infeasible_steps", m.infeasible_steps as f64);
    put("tube_resets", m.tube_resets as f64);
    put("flight_time_s", m.flight_time_s);
    put("truth_available", f64::from(u8::from(truth_available)));
    put("agl_min_m", m.agl_min_m);
    put("cross_track_max_m", m.cross_track_max_m);
    put("cross_track_mean_m", m.cross_track_mean_m);
    put("unheld_constraints", m.unheld.len() as f64);
    f
}

/// The survey flight: the track over the waypoints, altitude and airspeed against the guidance
/// reference, and the three actuator commands.
pub fn survey_panels(log: &SurveyFlightLog) -> Vec<Panel> {
    let t = &log.track;
    let c = &log.controls;
    vec![
        Panel {
            title: "track (3-D, heights exaggerated): flown and waypoints".into(),
            series3: vec![
                series3(
                    "waypoints",
                    REFERENCE,
                    log.waypoints.iter().map(|w| (w.east, w.north, w.up)),
                ),
                series3(
                    "flown",
                    FLOWN,
                    t.iter().map(|s| (s.state.east, s.state.north, s.state.up)),
                ),
            ],
            ..Panel::default()
        },
        Panel {
            title: "track (2-D): flown and waypoints".into(),
            x_desc: "east (m)",
            y_desc: "north (m)",
            series: vec![
                series(
                    "waypoints",
                    REFERENCE,
                    log.waypoints.iter().map(|w| (w.east, w.north)),
                ),
                series(
                    "flown",
                    FLOWN,
                    t.iter().map(|s| (s.state.east, s.state.north)),
                ),
            ],
            equal_scale: true,
            ..Panel::default()
        },
        Panel {
            title: "altitude".into(),
            x_desc: "time (s)",
            y_desc: "m AMSL",
            series: vec![
                series(
                    "reference",
                    REFERENCE,
                    t.iter().map(|s| (s.time_s, s.reference.altitude)),
                ),
                series("flown", FLOWN, t.iter().map(|s| (s.time_s, s.state.up))),
                series(
                    "terrain",
                    CONTEXT,
                    t.iter().map(|s| (s.time_s, s.terrain_m)),
                ),
            ],
            equal_scale: false,
            ..Panel::default()
        },
        Panel {
            title: "airspeed".into(),
            x_desc: "time (s)",
            y_desc: "m/s",
            series: vec![
                series(
                    "reference",
                    REFERENCE,
                    t.iter().map(|s| (s.time_s, s.reference.airspeed)),
                ),
                series(
                    "flown",
                    FLOWN,
                    t.iter().map(|s| (s.time_s, s.state.airspeed)),
                ),
            ],
            equal_scale: false,
            ..Panel::default()
        },
        Panel {
            title: "commands".into(),
            x_desc: "time (s)",
            y_desc: "throttle (0–1), surfaces (rad)",
            series: vec![
                series(
                    "throttle",
                    FLOWN,
                    c.iter().map(|s| (s.time_s, s.commands.throttle)),
                ),
                series(
                    "elevator",
                    REFERENCE,
                    c.iter().map(|s| (s.time_s, s.commands.elevator)),
                ),
                series(
                    "aileron",
                    THIRD,
                    c.iter().map(|s| (s.time_s, s.commands.aileron)),
                ),
            ],
            equal_scale: false,
            ..Panel::default()
        },
    ]
}
