//! The survey plan: camera geometry → grid → terrain densification → figures.
//!
//! `plan_survey` validates the request, derives the height above ground from the GSD (or the GSD
//! from the height), the footprint, spacing, trigger distance and the largest ground speed
//! (module `camera`), builds the snake grid (module `grid`), sets each waypoint at terrain + H
//! and densifies every leg (module `densify`), then checks the result by sampling the terrain
//! along the final legs every `terrain_step_m / 4`.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::camera::{Camera, CameraError, overlap_fraction};
use crate::densify::{self, DensifyError};
use crate::grid::{self, GridError, GridParams, GridPoint, PointKind, Transect};

/// The airframe's limits that matter to the plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Airframe {
    /// Slowest cruise speed (m/s).
    pub cruise_speed_min_mps: f64,
    /// Fastest cruise speed (m/s).
    pub cruise_speed_max_mps: f64,
    /// Reference cruise speed (m/s); the plan flies min(reference, overlap limit).
    pub cruise_speed_ref_mps: f64,
    /// Lowest height above ground the airframe may survey at (m).
    pub agl_min_m: f64,
    /// Highest height above ground (m).
    pub agl_max_m: f64,
    /// Turn radius at cruise (m); a turn costs π · radius in the grid-angle search.
    pub turn_radius_m: f64,
    /// Turnaround leg beyond each end of a transect (m).
    pub turnaround_m: f64,
}

impl Default for Airframe {
    /// The MH900 of the case study: cruise 12–15 m/s, reference 12 m/s (PAPER-FACTS.md).
    /// *Assumed* (not in the paper): 30–300 m above ground, a 25 m turn radius (12 m/s at about
    /// 30° bank) and 30 m turnaround legs.
    fn default() -> Self {
        Self::mh900()
    }
}

impl Airframe {
    pub fn mh900() -> Self {
        Self {
            cruise_speed_min_mps: 12.0,
            cruise_speed_max_mps: 15.0,
            cruise_speed_ref_mps: 12.0,
            agl_min_m: 30.0,
            agl_max_m: 300.0,
            turn_radius_m: 25.0,
            turnaround_m: 30.0,
        }
    }
}

/// How the flight height is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AltitudeSpec {
    /// A target ground sample distance (m/px); the height follows from the camera.
    Gsd(f64),
    /// A height above ground (m).
    Agl(f64),
}

/// Everything `plan_survey` needs.
pub struct SurveyRequest<'a> {
    /// Parcel boundary, ENU metres, closed or not.
    pub boundary: &'a [[f64; 2]],
    /// Terrain height AMSL (m) at (east, north).
    pub terrain: &'a dyn Fn(f64, f64) -> f64,
    pub camera: Camera,
    pub airframe: Airframe,
    pub altitude: AltitudeSpec,
    /// Front (along-track) overlap, %.
    pub front_overlap_pct: f64,
    /// Side (across-track) overlap, %.
    pub side_overlap_pct: f64,
    /// Largest allowed departure from the height above ground along the legs (m).
    pub agl_tolerance_m: f64,
    /// Terrain sampling step along the legs for densification (m).
    pub terrain_step_m: f64,
    /// A fixed grid bearing (degrees clockwise from north) instead of the search.
    pub grid_angle_deg: Option<f64>,
    /// Start the snake at the corner nearest to this ENU point (e.g. the take-off point).
    pub start_near: Option<[f64; 2]>,
}

impl std::fmt::Debug for SurveyRequest<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SurveyRequest")
            .field("boundary", &self.boundary)
            .field("terrain", &"<fn>")
            .field("camera", &self.camera)
            .field("airframe", &self.airframe)
            .field("altitude", &self.altitude)
            .field("front_overlap_pct", &self.front_overlap_pct)
            .field("side_overlap_pct", &self.side_overlap_pct)
            .field("agl_tolerance_m", &self.agl_tolerance_m)
            .field("terrain_step_m", &self.terrain_step_m)
            .field("grid_angle_deg", &self.grid_angle_deg)
            .field("start_near", &self.start_near)
            .finish()
    }
}

impl<'a> SurveyRequest<'a> {
    /// The case-study defaults: RedEdge, MH900, GSD 0.10 m/px, 85 % front overlap, *assumed* 70 %
    /// side overlap, 1 m AGL tolerance, 1 m terrain step.
    pub fn new(boundary: &'a [[f64; 2]], terrain: &'a dyn Fn(f64, f64) -> f64) -> Self {
        Self {
            boundary,
            terrain,
            camera: Camera::default(),
            airframe: Airframe::default(),
            altitude: AltitudeSpec::Gsd(0.10),
            front_overlap_pct: 85.0,
            side_overlap_pct: 70.0,
            agl_tolerance_m: 1.0,
            terrain_step_m: 1.0,
            grid_angle_deg: None,
            start_near: None,
        }
    }
}

/// The plan's figures; the names are those of the `survey` section of `report.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurveyFigures {
    /// Waypoints after densification.
    pub waypoints: usize,
    /// Waypoints of the grid before densification.
    pub waypoints_before_densify: usize,
    /// Height above ground (m).
    pub agl_m: f64,
    /// Ground sample distance at that height (m/px).
    pub gsd_m: f64,
    /// Largest ground speed that keeps the front overlap at the trigger rate (m/s).
    pub speed_max_mps: f64,
    /// Distance between transects (m).
    pub spacing_m: f64,
    pub footprint_across_m: f64,
    pub footprint_along_m: f64,
    /// Distance between images along track (m).
    pub trigger_distance_m: f64,
    /// Transect bearing, degrees clockwise from north, in [0, 180).
    pub grid_angle_deg: f64,
    /// Horizontal length of the waypoint path (m).
    pub length_m: f64,
    pub transects: usize,
    pub agl_tolerance_m: f64,
    /// Largest departure from `agl_m` along the final legs, sampled every terrain_step / 4 (m).
    pub agl_error_max_m: f64,
}

/// One waypoint of the plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurveyWaypoint {
    pub east: f64,
    pub north: f64,
    /// Terrain height AMSL under the waypoint (m).
    pub terrain_m: f64,
    /// Altitude AMSL = terrain + AGL (m).
    pub alt_amsl_m: f64,
    /// Altitude above ground (m), the plan's AGL.
    pub agl_m: f64,
    pub kind: PointKind,
    /// Transect index in flight order.
    pub transect: usize,
}

/// The survey plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurveyPlan {
    pub figures: SurveyFigures,
    pub waypoints: Vec<SurveyWaypoint>,
    pub transects: Vec<Transect>,
    /// The ground speed to fly: min(airframe reference, speed_max_mps), at least the airframe's
    /// minimum (m/s).
    pub cruise_speed_mps: f64,
    /// Front overlap obtained at `cruise_speed_mps` (%).
    pub front_overlap_pct_at_cruise: f64,
    /// The validated boundary (open, counter-clockwise).
    pub boundary: Vec<[f64; 2]>,
}

impl SurveyPlan {
    /// The waypoints as `[east, north, altitude AMSL]`, the guidance's WP_i = (E_i, N_i, h_i).
    pub fn reference_waypoints(&self) -> Vec<[f64; 3]> {
        self.waypoints
            .iter()
            .map(|w| [w.east, w.north, w.alt_amsl_m])
            .collect()
    }
}

/// Why a plan could not be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SurveyError {
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error(transparent)]
    Densify(#[from] DensifyError),
    #[error("{what} must be finite and > 0, got {value}")]
    NotPositive { what: &'static str, value: f64 },
    #[error(
        "GSD {gsd_m} m/px needs {agl_m:.1} m above ground, outside the airframe's range {min_m}–{max_m} m"
    )]
    GsdUnreachable {
        gsd_m: f64,
        agl_m: f64,
        min_m: f64,
        max_m: f64,
    },
    #[error("{agl_m} m above ground is outside the airframe's range {min_m}–{max_m} m")]
    AglOutOfRange { agl_m: f64, min_m: f64, max_m: f64 },
    #[error(
        "{front_pct} % front overlap at {rate_hz} Hz needs ground speed ≤ {speed_max_mps:.2} m/s, below the airframe's minimum cruise speed {min_mps} m/s"
    )]
    TooSlow {
        front_pct: f64,
        rate_hz: f64,
        speed_max_mps: f64,
        min_mps: f64,
    },
    #[error("airframe: {0}")]
    Airframe(&'static str),
}

fn positive(what: &'static str, value: f64) -> Result<f64, SurveyError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(SurveyError::NotPositive { what, value })
    }
}

fn check_airframe(a: &Airframe) -> Result<(), SurveyError> {
    positive(
        "airframe minimum cruise speed (m/s)",
        a.cruise_speed_min_mps,
    )?;
    positive(
        "airframe maximum cruise speed (m/s)",
        a.cruise_speed_max_mps,
    )?;
    positive(
        "airframe reference cruise speed (m/s)",
        a.cruise_speed_ref_mps,
    )?;
    positive("airframe minimum height (m)", a.agl_min_m)?;
    positive("airframe maximum height (m)", a.agl_max_m)?;
    if !(a.turn_radius_m.is_finite() && a.turn_radius_m >= 0.0) {
        return Err(SurveyError::Airframe("turn radius must be finite and >= 0"));
    }
    if !(a.turnaround_m.is_finite() && a.turnaround_m >= 0.0) {
        return Err(SurveyError::Airframe("turnaround must be finite and >= 0"));
    }
    if a.cruise_speed_min_mps > a.cruise_speed_max_mps {
        return Err(SurveyError::Airframe(
            "minimum cruise speed above the maximum",
        ));
    }
    if a.agl_min_m > a.agl_max_m {
        return Err(SurveyError::Airframe("minimum height above the maximum"));
    }
    Ok(())
}

/// Plans the survey.
pub fn plan_survey(req: &SurveyRequest<'_>) -> Result<SurveyPlan, SurveyError> {
    let cam = &req.camera;
    let air = &req.airframe;
    let boundary = grid::validate_boundary(req.boundary).map_err(GridError::from)?;
    cam.validate()?;
    check_airframe(air)?;
    let front = overlap_fraction("front", req.front_overlap_pct)?;
    let side = overlap_fraction("side", req.side_overlap_pct)?;
    let tol = positive("AGL tolerance (m)", req.agl_tolerance_m)?;
    let step = positive("terrain step (m)", req.terrain_step_m)?;

    let agl = survey_agl(req)?;
    let speed_max = cam.max_ground_speed(agl, front);
    if speed_max < air.cruise_speed_min_mps {
        return Err(SurveyError::TooSlow {
            front_pct: req.front_overlap_pct,
            rate_hz: cam.trigger_rate_hz,
            speed_max_mps: speed_max,
            min_mps: air.cruise_speed_min_mps,
        });
    }
    let cruise = air
        .cruise_speed_ref_mps
        .min(speed_max)
        .min(air.cruise_speed_max_mps)
        .max(air.cruise_speed_min_mps);
    let spacing = cam.transect_spacing(agl, side);

    let grid = grid::plan_grid(
        req.boundary,
        &GridParams {
            spacing_m: spacing,
            turnaround_m: air.turnaround_m,
            turn_cost_m: std::f64::consts::PI * air.turn_radius_m,
            angle_deg: req.grid_angle_deg,
            start_near: req.start_near,
        },
    )?;

    // Densify every leg of the path.
    let dense = densified_path(&grid.path, req.terrain, tol, step)?;
    let waypoints = waypoints_at(&dense, req.terrain, agl)?;
    let path3: Vec<[f64; 3]> = waypoints
        .iter()
        .map(|w| [w.east, w.north, w.alt_amsl_m])
        .collect();
    let agl_error_max = densify::agl_error_max(&path3, agl, req.terrain, step / 4.0)?;
    let length: f64 = waypoints
        .windows(2)
        .map(|w| (w[1].east - w[0].east).hypot(w[1].north - w[0].north))
        .sum();

    // Figures are rounded to 1e-9 so that 0.1 m/px prints as 0.1, not 0.09999999999999999.
    let r = |x: f64| (x * 1e9).round() / 1e9;
    let figures = SurveyFigures {
        waypoints: waypoints.len(),
        waypoints_before_densify: grid.path.len(),
        agl_m: r(agl),
        gsd_m: r(cam.gsd_at(agl)),
        speed_max_mps: r(speed_max),
        spacing_m: r(spacing),
        footprint_across_m: r(cam.footprint_across(agl)),
        footprint_along_m: r(cam.footprint_along(agl)),
        trigger_distance_m: r(cam.trigger_distance(agl, front)),
        grid_angle_deg: r(grid.angle_deg),
        length_m: r(length),
        transects: grid.transects.len(),
        agl_tolerance_m: tol,
        agl_error_max_m: r(agl_error_max),
    };
    Ok(SurveyPlan {
        figures,
        waypoints,
        transects: grid.transects,
        cruise_speed_mps: cruise,
        front_overlap_pct_at_cruise: 100.0 * cam.front_overlap_at(agl, cruise),
        boundary,
    })
}

/// The height above ground to fly: the request's, or the one of its GSD, within the airframe's
/// range; rounded to 1e-9 m.
fn survey_agl(req: &SurveyRequest<'_>) -> Result<f64, SurveyError> {
    let cam = &req.camera;
    let air = &req.airframe;
    let agl = match req.altitude {
        AltitudeSpec::Gsd(g) => {
            let g = positive("GSD (m/px)", g)?;
            let h = cam.agl_for_gsd(g);
            if h < air.agl_min_m || h > air.agl_max_m {
                return Err(SurveyError::GsdUnreachable {
                    gsd_m: g,
                    agl_m: h,
                    min_m: air.agl_min_m,
                    max_m: air.agl_max_m,
                });
            }
            h
        }
        AltitudeSpec::Agl(h) => {
            let h = positive("height above ground (m)", h)?;
            if h < air.agl_min_m || h > air.agl_max_m {
                return Err(SurveyError::AglOutOfRange {
                    agl_m: h,
                    min_m: air.agl_min_m,
                    max_m: air.agl_max_m,
                });
            }
            h
        }
    };
    // Rounded to 1e-9 m so that a GSD of 0.1 m/px gives 144 m, not 143.99999999999997 m.
    Ok((agl * 1e9).round() / 1e9)
}

/// The grid path with the densification points of each leg inserted after its start (a lead-out
/// leg's points belong to the next transect).
fn densified_path(
    path: &[GridPoint],
    terrain: &dyn Fn(f64, f64) -> f64,
    tol: f64,
    step: f64,
) -> Result<Vec<GridPoint>, SurveyError> {
    let mut dense: Vec<GridPoint> = Vec::with_capacity(path.len() * 3);
    for (i, p) in path.iter().enumerate() {
        dense.push(*p);
        if let Some(q) = path.get(i + 1) {
            let extra =
                densify::densify_leg([p.east, p.north], [q.east, q.north], terrain, tol, step)?;
            let transect = if p.kind == PointKind::LeadOut {
                q.transect
            } else {
                p.transect
            };
            dense.extend(extra.into_iter().map(|e| GridPoint {
                east: e[0],
                north: e[1],
                kind: PointKind::Densified,
                transect,
            }));
        }
    }
    Ok(dense)
}

/// The points as waypoints `agl` above the terrain.
fn waypoints_at(
    dense: &[GridPoint],
    terrain: &dyn Fn(f64, f64) -> f64,
    agl: f64,
) -> Result<Vec<SurveyWaypoint>, SurveyError> {
    let mut waypoints = Vec::with_capacity(dense.len());
    for p in dense {
        let t = densify::height(terrain, [p.east, p.north])?;
        waypoints.push(SurveyWaypoint {
            east: p.east,
            north: p.north,
            terrain_m: t,
            alt_amsl_m: t + agl,
            agl_m: agl,
            kind: p.kind,
            transect: p.transect,
        });
    }
    Ok(waypoints)
}

/// The Barolo test parcel in ENU metres around the scenario origin (44.61535 N, 7.9253 E): the
/// six corners of the default scenario's boundary, about 143 m east–west by 78 m north–south.
pub fn barolo_boundary() -> Vec<[f64; 2]> {
    const LAT0: f64 = 44.61535;
    const LON0: f64 = 7.9253;
    let corners = [
        [44.61501, 7.92443],
        [44.61500, 7.92612],
        [44.61538, 7.92619],
        [44.61569, 7.92596],
        [44.61569, 7.92450],
        [44.61534, 7.92441],
    ];
    // Equirectangular about the origin (metres per degree on WGS84 at 44.6° N).
    let m_lat = 111_132.954 - 559.822 * (2.0 * LAT0.to_radians()).cos();
    let m_lon = 111_412.84 * LAT0.to_radians().cos();
    corners
        .iter()
        .map(|[lat, lon]| [(lon - LON0) * m_lon, (lat - LAT0) * m_lat])
        .collect()
}

/// A synthetic Barolo-like hill for tests and examples: about 30 m of relief across the parcel,
/// a slope rising to the north-east plus two smooth bumps, base 250 m AMSL.
pub fn barolo_hill(east: f64, north: f64) -> f64 {
    let bump = |e0: f64, n0: f64, a: f64, s: f64| {
        a * (-((east - e0).powi(2) + (north - n0).powi(2)) / (2.0 * s * s)).exp()
    };
    250.0 + 0.08 * east + 0.12 * north + bump(20.0, 10.0, 14.0, 25.0)
        - bump(-40.0, -20.0, 6.0, 18.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn barolo_plan() -> SurveyPlan {
        let b = barolo_boundary();
        let hill = barolo_hill;
        plan_survey(&SurveyRequest::new(&b, &hill)).expect("plan")
    }

    #[test]
    fn barolo_boundary_and_hill_have_the_paper_size() {
        let b = barolo_boundary();
        let (mut emin, mut emax, mut nmin, mut nmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &b {
            emin = emin.min(p[0]);
            emax = emax.max(p[0]);
            nmin = nmin.min(p[1]);
            nmax = nmax.max(p[1]);
        }
        assert!((emax - emin - 143.0).abs() < 3.0, "E-W {}", emax - emin);
        assert!((nmax - nmin - 77.0).abs() < 3.0, "N-S {}", nmax - nmin);
        // Relief over the parcel's box: about 30 m.
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for i in 0..=50 {
            for j in 0..=50 {
                let e = emin + (emax - emin) * f64::from(i) / 50.0;
                let n = nmin + (nmax - nmin) * f64::from(j) / 50.0;
                let h = barolo_hill(e, n);
                lo = lo.min(h);
                hi = hi.max(h);
            }
        }
        assert!((hi - lo - 30.0).abs() < 6.0, "relief {}", hi - lo);
    }

    #[test]
    fn barolo_reproduces_the_paper_figures() {
        let p = barolo_plan();
        let f = p.figures;
        // GSD 0.10 m/px → 144 m above ground, "about 150 m" in the paper (0.104 m/px at 150 m).
        assert!((f.agl_m - 150.0).abs() < 10.0, "agl {}", f.agl_m);
        assert!((f.gsd_m - 0.10).abs() < 1e-9);
        assert!(
            f.speed_max_mps <= 15.0 + 1e-9 && f.speed_max_mps > 14.0,
            "{}",
            f.speed_max_mps
        );
        assert!(p.cruise_speed_mps <= f.speed_max_mps);
        assert!(p.front_overlap_pct_at_cruise >= 85.0);
        assert!((f.footprint_across_m - 128.0).abs() < 1e-9);
        assert!((f.footprint_along_m - 96.0).abs() < 1e-9);
        // Densification adds waypoints and holds the tolerance.
        assert!(f.waypoints > f.waypoints_before_densify, "{f:?}");
        assert_eq!(f.waypoints_before_densify, 4 * f.transects);
        assert!(f.agl_error_max_m <= 1.05 * f.agl_tolerance_m, "{f:?}");
        // The grid runs along the parcel's long (east-west) side.
        assert!(
            (f.grid_angle_deg - 90.0).abs() < 20.0,
            "{}",
            f.grid_angle_deg
        );
        // Waypoint altitudes are terrain + AGL.
        for w in &p.waypoints {
            assert!((w.alt_amsl_m - barolo_hill(w.east, w.north) - f.agl_m).abs() < 1e-9);
        }
    }

    #[test]
    fn without_densification_the_error_is_larger() {
        let b = barolo_boundary();
        let hill = barolo_hill;
        let p = barolo_plan();
        assert_eq!(p.reference_waypoints().len(), p.figures.waypoints);
        let grid_only: Vec<[f64; 3]> = p
            .waypoints
            .iter()
            .filter(|w| w.kind != PointKind::Densified)
            .map(|w| [w.east, w.north, w.alt_amsl_m])
            .collect();
        let err = densify::agl_error_max(&grid_only, p.figures.agl_m, &hill, 0.25).expect("ok");
        assert!(
            err > 2.0 * p.figures.agl_tolerance_m,
            "undensified error {err}"
        );
        let _ = b;
    }

    #[test]
    fn figures_serialise_with_the_report_names() {
        let v = serde_json::to_value(barolo_plan().figures).expect("json");
        let keys: Vec<&str> = v
            .as_object()
            .expect("object")
            .keys()
            .map(String::as_str)
            .collect();
        let mut want = vec![
            "waypoints",
            "waypoints_before_densify",
            "agl_m",
            "gsd_m",
            "speed_max_mps",
            "spacing_m",
            "footprint_across_m",
            "footprint_along_m",
            "trigger_distance_m",
            "grid_angle_deg",
            "length_m",
            "transects",
            "agl_tolerance_m",
            "agl_error_max_m",
        ];
        want.sort_unstable();
        let mut got = keys.clone();
        got.sort_unstable();
        assert_eq!(got, want);
    }

    #[test]
    fn agl_request_and_bad_inputs() {
        let b = barolo_boundary();
        let hill = barolo_hill;
        let mut r = SurveyRequest::new(&b, &hill);
        r.altitude = AltitudeSpec::Agl(150.0);
        let p = plan_survey(&r).expect("plan");
        assert!((p.figures.gsd_m - 0.104_166_7).abs() < 1e-6);
        assert!((p.figures.speed_max_mps - 15.0).abs() < 1e-9);

        r.altitude = AltitudeSpec::Gsd(0.01); // 14.4 m: below 30 m
        let e = plan_survey(&r).expect_err("unreachable");
        assert!(matches!(e, SurveyError::GsdUnreachable { .. }), "{e}");
        assert!(e.to_string().contains("GSD"), "{e}");
        r.altitude = AltitudeSpec::Gsd(0.10);
        r.front_overlap_pct = 100.0;
        assert!(
            plan_survey(&r)
                .expect_err("overlap")
                .to_string()
                .contains("front overlap")
        );
        r.front_overlap_pct = 95.0; // 4.8 m/s < 12 m/s
        assert!(matches!(plan_survey(&r), Err(SurveyError::TooSlow { .. })));
        r.front_overlap_pct = 85.0;
        r.side_overlap_pct = -5.0;
        assert!(plan_survey(&r).is_err());
        let empty: [[f64; 2]; 0] = [];
        let r2 = SurveyRequest::new(&empty, &hill);
        assert_eq!(
            plan_survey(&r2).expect_err("empty").to_string(),
            "boundary is empty"
        );
        let nan = |_e: f64, _n: f64| f64::NAN;
        let r3 = SurveyRequest::new(&b, &nan);
        assert!(matches!(plan_survey(&r3), Err(SurveyError::Densify(_))));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// Random parcels on random smooth hills: the AGL holds within the tolerance on the
        /// final legs, waypoints sit at terrain + AGL, turnaround points are outside.
        #[test]
        fn random_parcels_and_hills(
            radii in proptest::collection::vec(40.0f64..160.0, 4..8),
            amp in 0.0f64..40.0, sigma in 20.0f64..90.0, cx in -80.0f64..80.0,
            slope in -0.2f64..0.2, tol in 0.5f64..3.0, side in 50.0f64..85.0,
        ) {
            let k = radii.len();
            let ring: Vec<[f64; 2]> = radii.iter().enumerate().map(|(i, r)| {
                let a = std::f64::consts::TAU * i as f64 / k as f64;
                [r * a.cos(), r * a.sin()]
            }).collect();
            let hill = move |e: f64, n: f64| {
                300.0 + slope * e + amp * (-((e - cx).powi(2) + n * n) / (2.0 * sigma * sigma)).exp()
            };
            let mut r = SurveyRequest::new(&ring, &hill);
            r.agl_tolerance_m = tol;
            r.side_overlap_pct = side;
            let p = plan_survey(&r).expect("plan");
            let f = p.figures;
            prop_assert!(f.agl_error_max_m <= 1.05 * tol + 0.01, "{:?}", f);
            prop_assert!(f.waypoints >= f.waypoints_before_densify);
            prop_assert_eq!(f.waypoints, p.waypoints.len());
            let poly = crate::grid::to_polygon(&p.boundary);
            for w in &p.waypoints {
                prop_assert!((w.alt_amsl_m - hill(w.east, w.north) - f.agl_m).abs() < 1e-6);
                if matches!(w.kind, PointKind::LeadIn | PointKind::LeadOut) {
                    prop_assert!(!geo::Contains::contains(&poly, &geo::Point::new(w.east, w.north)));
                }
            }
        }
    }

    #[test]
    fn extreme_scales_do_not_panic() {
        let flat = |_e: f64, _n: f64| 100.0;
        for (side, offset) in [
            (1e-6, 0.0),
            (1e-3, 1e6),
            (500.0, 1e9),
            (1e7, 0.0),
            (1e300, 0.0),
            (f64::MAX, -f64::MAX),
        ] {
            let ring = [
                [offset, offset],
                [offset + side, offset],
                [offset + side, offset + side],
                [offset, offset + side],
            ];
            let r = SurveyRequest::new(&ring, &flat);
            match plan_survey(&r) {
                Ok(p) => {
                    println!(
                        "side {side} offset {offset}: {} transects",
                        p.figures.transects
                    );
                    assert!(p.figures.transects >= 1)
                }
                Err(e) => {
                    println!("side {side} offset {offset}: {e}");
                    assert!(!e.to_string().is_empty())
                }
            }
        }
    }

    #[test]
    fn deterministic() {
        assert_eq!(barolo_plan(), barolo_plan());
    }
}
