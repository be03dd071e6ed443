//! The quadrotor's sortie: take-off, terrain following at 1.5 m through its passes' inter-rows,
//! overflight home and landing, by linear MPC (`vigna_quadrotor::Flight`) on the plant the
//! agent's vehicle source gives; its path through the passes and its plots (Figs. 20–21).

use std::collections::BTreeMap;

use vigna_domain::task::Direction;
use vigna_domain::{Enu, VineyardMap};
use vigna_quadrotor::model::idx;
use vigna_quadrotor::{Flight, FlightWorld, QuadConfig, QuadFlightLog, QuadWindConfig};

use crate::field::{self, FieldError, PassProgress, length, map_bounds, resample};
use crate::plant::PlantState;
use crate::plots::{
    CONTEXT, FLOWN, FOURTH, Panel, REFERENCE, THIRD, clipped, ring, series, series3, window_around,
};
use crate::sortie::plan::{SortiePlan, SortieReport, passes_of, plot, terrain_of};
use crate::sortie::tracking::{MOVED_EVERY_S, Outcome, Pace, SortieEnd, Tracker};

/// How far beyond the row ends the quadrotor turns between passes (m).
pub const HEADLAND_M: f64 = 3.0;

/// The quadrotor's path through its passes in order: each pass's inter-row line, joined end to
/// start by straight legs [`HEADLAND_M`] beyond the row ends.
pub fn quad_path(
    map: &VineyardMap,
    passes: &[(u32, Direction)],
    home: [f64; 2],
) -> Result<vigna_quadrotor::InterRowPath, FieldError> {
    let mut points: Vec<[f64; 2]> = Vec::new();
    let mut spans = Vec::new();
    let mut last_line: Option<Vec<[f64; 2]>> = None;
    for &(i, dir) in passes {
        let line = map.inter_row_line(i, dir)?;
        // a few vertices are enough for the reference: it interpolates between them
        let line = resample(&line, 6).unwrap_or(line);
        // enter and leave HEADLAND_M beyond the row ends, so the legs between passes run in
        // the headland and not across the row ends
        let n = line.len();
        let out = |a: [f64; 2], b: [f64; 2]| {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l = dx.hypot(dy).max(1e-9);
            [b[0] + HEADLAND_M * dx / l, b[1] + HEADLAND_M * dy / l]
        };
        let entry = out(line[1], line[0]);
        // the next pass starts at the other end: fly back along the inter-row just flown (it
        // is clear of the canopy) rather than straight across the rows
        if let Some(prev) = &last_line
            && let Some(&here) = points.last()
            && (here[0] - entry[0]).hypot(here[1] - entry[1]) > 0.5 * length(prev)
        {
            points.extend(prev.iter().rev());
            // and out into the headland before the leg to the next entry, which then runs
            // beyond the row ends rather than across them
            points.push(out(prev[1], prev[0]));
        }
        // the first pass starts at the end away from home: reach it along its own inter-row
        // from the near end, not straight across the rows
        if last_line.is_none() {
            let exit = out(line[n - 2], line[n - 1]);
            let d = |p: [f64; 2]| (p[0] - home[0]).hypot(p[1] - home[1]);
            if d(entry) > d(exit) {
                points.push(exit);
                points.extend(line.iter().rev());
            }
        }
        points.push(entry);
        let start = points.len();
        points.extend_from_slice(&line);
        spans.push(vigna_quadrotor::PassSpan {
            start,
            end: points.len() - 1,
        });
        points.push(out(line[n - 2], line[n - 1]));
        last_line = Some(line);
    }
    let (min, max) = map_bounds(map, 15.0);
    Ok(vigna_quadrotor::InterRowPath {
        points,
        passes: spans,
        bounds: vigna_quadrotor::MapBounds { min, max },
    })
}

/// The quadrotor's passes: take-off, terrain following at 1.5 m through the inter-rows,
/// overflight home and landing, by linear MPC.
pub(crate) fn fly_passes(plan: &SortiePlan, pace: &Pace, tracker: &mut Tracker<'_>) -> SortieEnd {
    let map = &plan.map;
    let (passes, measures) = passes_of(map, &plan.tasks)?;
    let home = [plan.start.position.east, plan.start.position.north];
    let path = quad_path(map, &passes, home).map_err(|e| e.to_string())?;
    let footprints = field::row_footprints(map);
    // the case study's disturbance: turbulence of about 1 m/s with gusts, the mean wind on top
    let cfg = QuadConfig {
        wind: QuadWindConfig::paper([plan.mean_wind_enu_mps[0], plan.mean_wind_enu_mps[1]]),
        ..Default::default()
    };
    let terrain = terrain_of(map);
    let truth = plan.truth();
    let true_rows = truth.map(|t| t.row_footprints());
    let true_ground = |e: f64, n: f64| truth.map_or(f64::NAN, |t| t.ground(e, n));
    let world = match &true_rows {
        Some(rows) => FlightWorld {
            map_terrain: &terrain,
            map_rows: &footprints,
            true_terrain: &true_ground,
            true_rows: rows,
        },
        None => FlightWorld::map_only(&terrain, &footprints),
    };
    let plant = plan.vehicles.quadrotor(plan.context(), &cfg, home)?;
    let mut flight = Flight::in_world(&path, home, &cfg, world, plant)
        .map_err(|e| format!("quadrotor flight: {e}"))?;
    let last = fly_paced(&mut flight, plan, pace, tracker, &measures)?;
    let log = flight.finish();
    plot(
        plan,
        "quadrotor passes: terrain following + linear MPC (Figs. 20–21)",
        &quad_panels(&log, &footprints),
    );
    let m = &log.metrics;
    Ok(Outcome {
        state: last,
        figures: flight_figures(&log, &measures, truth.is_some()),
        completed: m.passes_done,
        failure: (!m.landed).then(|| "the quadrotor did not land".to_owned()),
    })
}

/// Steps the flight to its end, paced to the agent's clock, reporting passes done, progress and
/// the vehicle every [`MOVED_EVERY_S`]; the vehicle's last reported state.
fn fly_paced(
    flight: &mut Flight<'_>,
    plan: &SortiePlan,
    pace: &Pace,
    tracker: &mut Tracker<'_>,
    measures: &[PassProgress],
) -> Result<PlantState, String> {
    let windows = flight.controller().reference().pass_windows().to_vec();
    let origin_alt = plan.map.origin.alt_m;
    let mut last = plan.start;
    let mut next_report = 0.0;
    while !flight.is_done() {
        if !pace.wait_until(flight.time()) {
            break;
        }
        let r = flight
            .step()
            .map_err(|e| format!("quadrotor flight: {e}"))?;
        let done_passes = windows.iter().filter(|w| r.t >= w.1).count();
        tracker.done_up_to(done_passes);
        if r.t >= next_report {
            next_report = r.t + MOVED_EVERY_S;
            let x = r.state;
            last = PlantState {
                position: Enu::new(x[idx::X], x[idx::Y], x[idx::Z] - origin_alt),
                yaw_rad: x[idx::PSI],
                speed_mps: (x[idx::VX].powi(2) + x[idx::VY].powi(2) + x[idx::VZ].powi(2)).sqrt(),
                battery: plan.start.battery,
            };
            let _ = tracker.sink.send(SortieReport::Moved {
                state: last,
                progress: r.progress as f32,
            });
            if let Some(k) = windows.iter().position(|w| r.t < w.1)
                && r.t >= windows[k].0
            {
                tracker.progress(k, measures[k].at([x[idx::X], x[idx::Y]]));
            }
        }
    }
    Ok(last)
}

/// The flight's figures for the report.
fn flight_figures(
    log: &QuadFlightLog,
    measures: &[PassProgress],
    truth_available: bool,
) -> BTreeMap<String, f64> {
    let m = &log.metrics;
    let mut f = BTreeMap::new();
    let mut put = |k: &str, v: f64| {
        f.insert(k.to_owned(), v);
    };
    put("passes_done", m.passes_done as f64);
    put("passes_total", m.passes_total as f64);
    put(
        "work_m",
        measures
            .iter()
            .take(m.passes_done)
            .map(|p| p.work_m())
            .sum(),
    );
    put("pos_dev_max_m", m.pos_dev_max_m);
    put("pos_dev_rms_m", m.pos_dev_rms_m);
    put("dev_max_pct", m.dev_max_pct);
    put("truth_available", f64::from(u8::from(truth_available)));
    put("agl_err_max_m", m.agl_err_max_m);
    put("agl_err_map_max_m", m.agl_err_map_max_m);
    put("row_clearance_min_m", m.row_clearance_min_m);
    put("row_clearance_map_min_m", m.row_clearance_map_min_m);
    put("rotor_saturation_steps", m.rotor_saturation_steps as f64);
    put("thrust_at_limit_steps", m.thrust_at_limit_steps as f64);
    put("torque_at_limit_steps", m.torque_at_limit_steps as f64);
    put("thrust_shortfall_steps", m.thrust_shortfall_steps as f64);
    put("thrust_shortfall_max_n", m.thrust_shortfall_max_n);
    put("torque_shortfall_steps", m.torque_shortfall_steps as f64);
    put("torque_shortfall_max_nm", m.torque_shortfall_max_nm);
    put(
        "wind_max_mps",
        log.rows
            .iter()
            .map(|r| r.wind[0].hypot(r.wind[1]))
            .fold(0.0, f64::max),
    );
    put("flight_time_s", m.flight_time_s);
    put("landed", f64::from(u8::from(m.landed)));
    put("landing_error_m", m.landing_error_m);
    put("mpc_failures", m.mpc_failures as f64);
    put("max_tilt_deg", m.max_tilt_deg);
    f
}

/// The quadrotor's flight: the track against the reference, altitude over the terrain, and the
/// thrust and torque commands.
pub fn quad_panels(log: &QuadFlightLog, rows: &[Vec<[f64; 2]>]) -> Vec<Panel> {
    let r = &log.rows;
    let mut top = vec![];
    for fp in rows {
        top.push(series("canopy", CONTEXT, ring(fp)));
    }
    top.push(series(
        "reference",
        REFERENCE,
        r.iter().map(|s| (s.ref_p[0], s.ref_p[1])),
    ));
    top.push(series("flown", FLOWN, r.iter().map(|s| (s.x[0], s.x[1]))));
    let mut panels = vec![
        Panel {
            title: "track (3-D, heights exaggerated): reference and flown".into(),
            series3: vec![
                series3(
                    "reference",
                    REFERENCE,
                    r.iter().map(|s| (s.ref_p[0], s.ref_p[1], s.ref_p[2])),
                ),
                series3("flown", FLOWN, r.iter().map(|s| (s.x[0], s.x[1], s.x[2]))),
            ],
            ..Panel::default()
        },
        Panel {
            title: "track (2-D) inside the rows".into(),
            x_desc: "east (m)",
            y_desc: "north (m)",
            series: top,
            equal_scale: true,
            ..Panel::default()
        },
    ];
    // the first turn between two passes, enlarged
    let w = &log.pass_windows;
    if w.len() >= 2
        && let Some(window) = window_around(
            r.iter()
                .filter(|s| s.t >= w[0].1 && s.t <= w[1].0)
                .map(|s| (s.x[0], s.x[1])),
            2.0,
        )
    {
        let mut near = vec![];
        for fp in rows {
            near.push(clipped("canopy", CONTEXT, ring(fp), window));
        }
        near.push(clipped(
            "reference",
            REFERENCE,
            r.iter().map(|s| (s.ref_p[0], s.ref_p[1])),
            window,
        ));
        near.push(clipped(
            "flown",
            FLOWN,
            r.iter().map(|s| (s.x[0], s.x[1])),
            window,
        ));
        panels.push(Panel {
            title: "the turn between the first two passes, enlarged".into(),
            x_desc: "east (m)",
            y_desc: "north (m)",
            series: near,
            equal_scale: true,
            window: Some(window),
            ..Panel::default()
        });
    }
    panels.extend([
        Panel {
            title: "height: reference, flown and terrain".into(),
            x_desc: "time (s)",
            y_desc: "m AMSL",
            series: vec![
                series("reference", REFERENCE, r.iter().map(|s| (s.t, s.ref_p[2]))),
                series("flown", FLOWN, r.iter().map(|s| (s.t, s.x[2]))),
                series("terrain", CONTEXT, r.iter().map(|s| (s.t, s.ground_z))),
            ],
            equal_scale: false,
            ..Panel::default()
        },
        Panel {
            title: "commands: total thrust (N) and body torques (N·m × 10)".into(),
            x_desc: "time (s)",
            y_desc: "N, N·m × 10",
            series: vec![
                series("thrust", FLOWN, r.iter().map(|s| (s.t, s.cmd.thrust_n))),
                series(
                    "roll torque",
                    REFERENCE,
                    r.iter().map(|s| (s.t, 10.0 * s.cmd.torque_nm[0])),
                ),
                series(
                    "pitch torque",
                    THIRD,
                    r.iter().map(|s| (s.t, 10.0 * s.cmd.torque_nm[1])),
                ),
                series(
                    "yaw torque",
                    FOURTH,
                    r.iter().map(|s| (s.t, 10.0 * s.cmd.torque_nm[2])),
                ),
            ],
            equal_scale: false,
            ..Panel::default()
        },
    ]);
    panels
}
