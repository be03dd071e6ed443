//! Phase 1 on the coordinator's side, as pure functions: the survey task from the scenario and
//! the aircraft's performance envelope, and the overlaps measured on the images that came back.

use std::collections::BTreeMap;

use vigna_domain::task::{Requirement, Waypoint};
use vigna_domain::{PerformanceEnvelope, Scenario, Task, TaskId, TaskKind, Terrain};
use vigna_survey::{AltitudeSpec, SurveyRequest, plan_survey};
use vigna_wire::messages::Capture;

/// The survey task, the plan's figures and the grid to fly (`[east, north, up AMSL]`).
pub type SurveyTask = (Task, BTreeMap<String, f64>, Vec<[f64; 3]>);

/// The front overlap the survey is planned for, % (the planner's default, the paper's 85 %).
pub const SURVEY_FRONT_OVERLAP_PCT: f64 = 85.0;

/// The survey grid for the scenario with the paper's defaults (GSD 0.10 m/px, 85 % front and
/// 70 % side overlap: the planner's defaults), flyable by an aircraft of `envelope` (its turns at
/// the envelope's radius, its altitude profile no steeper than the envelope's climb), and its
/// figures.
pub fn survey_task(
    scenario: &Scenario,
    envelope: &PerformanceEnvelope,
) -> Result<SurveyTask, String> {
    envelope
        .validate()
        .map_err(|e| format!("the aircraft's performance envelope: {e}"))?;
    let terrain = |e: f64, n: f64| scenario.terrain.height(e, n);
    let mut req = SurveyRequest::new(&scenario.boundary, &terrain);
    req.altitude = AltitudeSpec::Gsd(0.10);
    req.front_overlap_pct = SURVEY_FRONT_OVERLAP_PCT;
    req.start_near = Some(scenario.spec.home);
    // transects along the contours: terrain following then climbs in the cross-overs only
    req.grid_angle_deg = vigna_survey::contour_bearing_deg(&scenario.boundary, &terrain);
    let plan = plan_survey(&req).map_err(|e| format!("survey planning: {e}"))?;
    let f = &plan.figures;
    let mut figures = BTreeMap::new();
    for (k, v) in [
        ("waypoints", f.waypoints as f64),
        (
            "waypoints_before_densify",
            f.waypoints_before_densify as f64,
        ),
        ("agl_m", f.agl_m),
        ("gsd_m", f.gsd_m),
        ("speed_max_mps", f.speed_max_mps),
        ("spacing_m", f.spacing_m),
        ("footprint_across_m", f.footprint_across_m),
        ("footprint_along_m", f.footprint_along_m),
        ("trigger_distance_m", f.trigger_distance_m),
        ("length_m", f.length_m),
        ("transects", f.transects as f64),
        (
            "front_overlap_planned_pct",
            plan.front_overlap_pct_at_cruise,
        ),
        ("side_overlap_planned_pct", req.side_overlap_pct),
    ] {
        figures.insert(k.to_owned(), v);
    }
    let mut grid = vigna_survey::with_dubins_turns(
        &plan.waypoints,
        envelope.turn_radius_m,
        envelope.turn_step_rad,
    );
    let gradient = envelope.climb_gradient_max;
    let raised = vigna_survey::limit_climb(&mut grid, gradient);
    figures.insert("waypoints_flown".into(), grid.len() as f64);
    figures.insert("climb_gradient_max_pct".into(), 100.0 * gradient);
    figures.insert("climb_raised_max_m".into(), raised);
    let task = Task {
        id: TaskId::new("survey-1").map_err(|e| e.to_string())?,
        kind: TaskKind::Survey {
            waypoints: grid
                .iter()
                .map(|w| Waypoint {
                    east: w[0],
                    north: w[1],
                    up: w[2],
                })
                .collect(),
            speed_mps: plan.cruise_speed_mps,
            trigger_hz: 1.0,
        },
        requirement: Requirement::UavOnly,
    };
    Ok((task, figures, grid))
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Overlaps between the images taken over the parcel (`boundary`), the smallest of each in %,
/// measured on the footprints:
/// - *front*: between consecutive images of one transect, along the flight direction: one
///   minus the along-track component of the step between the footprints' centres over the
///   footprint's length. A sideways shift between the two (a roll change) does not count here;
///   it is the side overlap's business.
/// - *side*: between neighbouring transects: for each image of a transect, the across-track
///   distance to the nearest image centre of the next transect flown the other way that is
///   alongside (shifted along the track by at most half a footprint), over the footprint's
///   width. With a single transect it falls back to the planned `spacing_m`.
///
/// Images taken in turns (bank over 10°, or heading changed by more than 20° from the previous
/// image) are left out; a transect is a run of consecutive images (by index) kept in.
pub fn capture_overlaps(
    captures: &[Capture],
    spacing_m: f64,
    boundary: &[[f64; 2]],
) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    // level images with a footprint on the ground (a corner ray that misses the ground gives
    // no footprint: the agent sends zeros)
    let level: Vec<Image> = captures
        .iter()
        .filter(|c| {
            c.roll_deg.abs() < 10.0
                && dist(c.footprint[0], c.footprint[2]) > 1.0
                && vigna_domain::polygon::contains(boundary, [c.position.east, c.position.north])
        })
        .map(Image::of)
        .collect();
    let mut runs: Vec<Vec<Image>> = Vec::new();
    for im in level {
        match runs.last_mut() {
            Some(run)
                if run.last().is_some_and(|p| {
                    im.index == p.index + 1 && angle_between(p.yaw_deg, im.yaw_deg) <= 20.0
                }) =>
            {
                run.push(im)
            }
            _ => runs.push(vec![im]),
        }
    }
    let mut front_min = f64::INFINITY;
    for run in &runs {
        for w in run.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            let step = [b.centre[0] - a.centre[0], b.centre[1] - a.centre[1]];
            let l = a.length.min(b.length);
            if l > 0.0 {
                let along = (step[0] * a.along[0] + step[1] * a.along[1]).abs();
                front_min = front_min.min((1.0 - along / l) * 100.0);
            }
        }
    }
    let mut side_min = f64::INFINITY;
    for (k, run) in runs.iter().enumerate() {
        let yaw = mean_yaw_deg(run);
        // the next transect: the first later run flown the other way
        let Some(next) = runs[k + 1..]
            .iter()
            .find(|r| (angle_between(yaw, mean_yaw_deg(r)) - 180.0).abs() <= 20.0)
        else {
            continue;
        };
        for a in run {
            // the image of the next transect alongside: the nearest whose footprint covers at
            // least half of this one's length (past the next transect's end there is none)
            let alongside = next
                .iter()
                .map(|b| {
                    let step = [b.centre[0] - a.centre[0], b.centre[1] - a.centre[1]];
                    let along = step[0] * a.along[0] + step[1] * a.along[1];
                    let across = step[0] * a.across[0] + step[1] * a.across[1];
                    (b, along.abs(), across.abs())
                })
                .filter(|(b, along, _)| *along <= 0.25 * (a.length + b.length))
                .min_by(|p, q| p.1.hypot(p.2).total_cmp(&q.1.hypot(q.2)));
            if let Some((b, _, across)) = alongside {
                let w = a.width.min(b.width);
                if w > 0.0 {
                    side_min = side_min.min((1.0 - across / w) * 100.0);
                }
            }
        }
    }
    if !side_min.is_finite() && spacing_m > 0.0 {
        let across_min = runs
            .iter()
            .flatten()
            .map(|im| im.width)
            .fold(f64::INFINITY, f64::min);
        if across_min.is_finite() {
            side_min = (1.0 - spacing_m / across_min) * 100.0;
        }
    }
    if front_min.is_finite() {
        out.insert("front_overlap_min_pct".into(), front_min);
    }
    if side_min.is_finite() {
        out.insert("side_overlap_min_pct".into(), side_min);
    }
    out.insert("captures".into(), captures.len() as f64);
    out
}

/// A capture's footprint as a centre, its along- and across-track unit axes and its sizes.
struct Image {
    index: u32,
    yaw_deg: f64,
    centre: [f64; 2],
    along: [f64; 2],
    across: [f64; 2],
    length: f64,
    width: f64,
}

impl Image {
    fn of(c: &Capture) -> Self {
        // corners: front-left, front-right, rear-right, rear-left
        let f = c.footprint;
        let unit = |from: [f64; 2], to: [f64; 2]| {
            let d = dist(from, to);
            if d > 0.0 {
                [(to[0] - from[0]) / d, (to[1] - from[1]) / d]
            } else {
                [0.0, 0.0]
            }
        };
        Self {
            index: c.index,
            yaw_deg: c.yaw_deg,
            centre: [
                (f[0][0] + f[1][0] + f[2][0] + f[3][0]) / 4.0,
                (f[0][1] + f[1][1] + f[2][1] + f[3][1]) / 4.0,
            ],
            along: unit(f[3], f[0]),
            across: unit(f[0], f[1]),
            length: dist(f[0], f[3]),
            width: dist(f[0], f[1]),
        }
    }
}

/// The unsigned angle between two headings, degrees in [0, 180].
fn angle_between(a_deg: f64, b_deg: f64) -> f64 {
    let t = (a_deg - b_deg).rem_euclid(360.0);
    t.min(360.0 - t)
}

/// Circular mean of the images' headings, degrees.
fn mean_yaw_deg(run: &[Image]) -> f64 {
    let (s, c) = run.iter().fold((0.0, 0.0), |(s, c), im| {
        let (si, ci) = im.yaw_deg.to_radians().sin_cos();
        (s + si, c + ci)
    });
    s.atan2(c).to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;
    use vigna_domain::Enu;

    /// The MH900's envelope as its agent advertises it (agents/runtime/src/envelope.rs).
    fn test_envelope() -> PerformanceEnvelope {
        PerformanceEnvelope {
            turn_radius_m: 50.0,
            turn_step_rad: 30f64.to_radians(),
            climb_gradient_max: 0.0099,
        }
    }

    #[test]
    fn a_steeper_envelope_raises_the_profile_less() {
        let s = Scenario::barolo();
        let (_, f_flat, _) = survey_task(&s, &test_envelope()).unwrap();
        let steep = PerformanceEnvelope {
            climb_gradient_max: 0.2,
            ..test_envelope()
        };
        let (_, f_steep, _) = survey_task(&s, &steep).unwrap();
        assert!(f_steep["climb_raised_max_m"] < f_flat["climb_raised_max_m"]);
        let nonsense = PerformanceEnvelope {
            turn_radius_m: -1.0,
            ..test_envelope()
        };
        assert!(
            survey_task(&s, &nonsense)
                .unwrap_err()
                .contains("turn_radius_m")
        );
    }

    #[test]
    fn the_barolo_survey_reproduces_the_paper_figures() {
        let s = Scenario::barolo();
        let (task, f, grid) = survey_task(&s, &test_envelope()).unwrap();
        assert!((f["agl_m"] - 150.0).abs() < 10.0, "{}", f["agl_m"]);
        assert!(f["speed_max_mps"] <= 15.0 + 1e-9);
        assert!(f["waypoints"] >= f["waypoints_before_densify"]);
        assert_eq!(grid.len(), f["waypoints_flown"] as usize);
        assert!(grid.len() >= f["waypoints"] as usize);
        assert!(matches!(task.kind, TaskKind::Survey { .. }));
    }

    fn capture(i: u32, east: f64, north: f64) -> Capture {
        // 100 m along (north), 133 m across (east)
        let (a, b) = (66.5, 50.0);
        Capture {
            index: i,
            time_s: i as f64,
            position: Enu::new(east, north, 150.0),
            roll_deg: 0.0,
            pitch_deg: 0.0,
            yaw_deg: 0.0,
            footprint: [
                [east - a, north + b],
                [east + a, north + b],
                [east + a, north - b],
                [east - a, north - b],
            ],
        }
    }

    /// A 200 m square parcel around the test images.
    const FIELD: [[f64; 2]; 4] = [
        [-100.0, -100.0],
        [100.0, -100.0],
        [100.0, 100.0],
        [-100.0, 100.0],
    ];

    #[test]
    fn overlaps_from_footprints() {
        let caps: Vec<Capture> = (0..5).map(|i| capture(i, 0.0, 15.0 * i as f64)).collect();
        let o = capture_overlaps(&caps, 40.0, &FIELD);
        assert!((o["front_overlap_min_pct"] - 85.0).abs() < 1e-9);
        assert!((o["side_overlap_min_pct"] - (1.0 - 40.0 / 133.0) * 100.0).abs() < 1e-9);
        assert_eq!(o["captures"], 5.0);
    }

    #[test]
    fn a_sideways_shift_is_side_overlap_not_front_overlap() {
        // two transects 40 m apart, flown north then south; the second image of the first
        // transect is shifted 10 m east (a roll change)
        let mut caps: Vec<Capture> = (0..4).map(|i| capture(i, 0.0, 15.0 * i as f64)).collect();
        caps[1] = capture(1, 10.0, 15.0);
        for (k, i) in (10..14).enumerate() {
            let mut c = capture(i, 40.0, 45.0 - 15.0 * k as f64);
            c.yaw_deg = 180.0;
            // flown south: front-left is the south-east corner
            c.footprint = [
                c.footprint[2],
                c.footprint[3],
                c.footprint[0],
                c.footprint[1],
            ];
            caps.push(c);
        }
        let o = capture_overlaps(&caps, 40.0, &FIELD);
        assert!((o["front_overlap_min_pct"] - 85.0).abs() < 1e-9, "{o:?}");
        // the nearest image across from the shifted one is 30 m away: 1 - 30/133 is not the
        // least; the unshifted ones are 40 m from their neighbours
        let want = (1.0 - 40.0 / 133.0) * 100.0;
        assert!((o["side_overlap_min_pct"] - want).abs() < 1e-9, "{o:?}");
        // shift the second transect 20 m further east: the side overlap follows it
        for c in caps.iter_mut().skip(4) {
            c.position.east += 20.0;
            for p in c.footprint.iter_mut() {
                p[0] += 20.0;
            }
        }
        let o = capture_overlaps(&caps, 40.0, &FIELD);
        let want = (1.0 - 60.0 / 133.0) * 100.0;
        assert!((o["side_overlap_min_pct"] - want).abs() < 1e-9, "{o:?}");
    }
}
