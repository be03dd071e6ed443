//! Phase 1 planning (coordinator side, pure code): the camera-driven snake grid over the parcel
//! with terrain densification, and the QGC mission files (WPL 110 and `.plan`).
//!
//! The paper (Mammarella et al. 2021, section 2) gives no numbered equations for the survey plan:
//! its figures are the "Derived numbers" of PAPER-FACTS.md (GSD = H · p / f, the footprint, the
//! 15 m/s limit for 85 % front overlap at 1 Hz) and the text of sections 2 and 3.1 (snake grid,
//! 20 → 50 waypoints after densifying where the terrain changes). The altitude ramp between
//! waypoints assumed by `densify` is the one of the guidance, eqs. 6–7.
//!
//! - [`camera`]: GSD ↔ height above ground, footprint, transect spacing, trigger distance and the
//!   largest ground speed for a front overlap ("Derived numbers").
//! - [`grid`]: boundary validation and the boustrophedon grid at the angle that minimises
//!   length + turns, with turnaround legs outside the boundary (`geo` for validity and clipping).
//! - [`densify`]: terrain densification of each leg so the height above ground stays within a
//!   tolerance under a linear altitude ramp (eqs. 6–7), and the check of the result.
//! - [`plan`]: [`plan_survey`], the request, the plan and its figures (the `report.json` names).
//! - [`geojson_boundary`]: the parcel boundary from a GeoJSON file, as `[lat, lon]` pairs.
//! - [`mission`]: mission items, QGC WPL 110 and QGC `.plan` export and import, the summary with
//!   MAV_CMD names, and the conversion of a plan to items through a caller's ENU → geodetic map.
//!
//! No I/O, no clock, no randomness: every function is deterministic in its arguments.

pub mod camera;
pub mod densify;
pub mod geojson_boundary;
pub mod grid;
pub mod mission;
pub mod plan;
pub mod turns;

pub use camera::{Camera, CameraError};
pub use grid::{BoundaryError, GridError, PointKind, Transect};
pub use mission::{
    AltitudeFrame, Mission, MissionEnd, MissionError, MissionFormat, MissionItem, MissionOptions,
    MissionSummary,
};
pub use plan::{
    Airframe, AltitudeSpec, SurveyError, SurveyFigures, SurveyPlan, SurveyRequest, SurveyWaypoint,
    plan_survey,
};
pub use turns::{contour_bearing_deg, limit_climb, with_dubins_turns};
