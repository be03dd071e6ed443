//! The scenario: a parcel boundary, a terrain model and the ground-truth vine rows.
//!
//! A scenario is described by a [`ScenarioSpec`] (the TOML file format, so users can describe
//! their own vineyard) and expanded by [`Scenario::build`] into ENU geometry. The built-in default
//! is "Barolo Parcel F" of the case study (PAPER-FACTS.md): 16 rows of about 118 m, 2.5 m apart,
//! 0.9 m between plants, inside lat 44.6150–44.6157° N, lon 7.9244–7.9262° E.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::geodesy::{Enu, GeoPoint, LocalFrame};
use crate::polygon::{self, PolygonError};
use crate::terrain::{SyntheticTerrain, SyntheticTerrainSpec, Terrain};

/// Errors in a scenario description.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ScenarioError {
    #[error("scenario: cannot parse TOML: {0}")]
    Toml(String),
    #[error("scenario: {field}: {problem}")]
    Invalid {
        field: &'static str,
        problem: String,
    },
    #[error("scenario: boundary: {0}")]
    Boundary(#[from] PolygonError),
    #[error("scenario: row {row} reaches outside the boundary at ({east:.1}, {north:.1}) m")]
    RowOutside { row: usize, east: f64, north: f64 },
    #[error("scenario: file of {len} bytes is over the {max}-byte limit")]
    TooLarge { len: usize, max: usize },
}

/// The largest scenario file read.
pub const MAX_SCENARIO_BYTES: usize = 1 << 20;
/// The most boundary vertices a scenario may have (the polygon checks are quadratic).
pub const MAX_BOUNDARY_VERTICES: usize = 2_000;
/// The most terrain bumps a scenario may have (each costs every height query).
pub const MAX_TERRAIN_BUMPS: usize = 10_000;
/// The most plants a scenario may lay out, all rows together.
pub const MAX_PLANTS: f64 = 10_000_000.0;
/// The most row centre-line vertices (one every 2 m), all rows together: each is checked against
/// the boundary.
pub const MAX_ROW_VERTICES: f64 = 1_000_000.0;

/// The canopy wall of a vertical-shoot-position trellis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Canopy {
    pub width_m: f64,
    /// Height of the canopy's bottom and top above the ground (m).
    pub bottom_m: f64,
    pub top_m: f64,
}

impl Default for Canopy {
    fn default() -> Self {
        Self {
            width_m: 0.6,
            bottom_m: 0.6,
            top_m: 2.0,
        }
    }
}

/// How the rows are laid out: a block of parallel rows, optionally bowed. `count = 0` describes a
/// field whose rows are not known in advance (a user's own vineyard, mapped from its cloud): the
/// scenario then has no ground truth to compare the map with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RowLayout {
    pub count: usize,
    pub length_m: f64,
    pub spacing_m: f64,
    /// Row direction, degrees counter-clockwise from east.
    pub direction_deg: f64,
    /// ENU position (m) of the centre of the block.
    pub center: [f64; 2],
    /// Lateral offset (m) at the middle of each row relative to its straight chord: gently
    /// curved rows when non-zero.
    pub bow_m: f64,
    pub plant_spacing_m: f64,
    /// Fraction of plants missing (gaps), drawn with `seed`.
    pub missing_fraction: f64,
    pub canopy: Canopy,
    pub seed: u64,
}

impl Default for RowLayout {
    fn default() -> Self {
        Self {
            count: 16,
            length_m: 118.0,
            spacing_m: 2.5,
            direction_deg: 4.0,
            center: [0.0, -2.0],
            bow_m: 0.0,
            plant_spacing_m: 0.9,
            missing_fraction: 0.05,
            canopy: Canopy::default(),
            seed: 11,
        }
    }
}

/// A scenario as written in a TOML file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    pub name: String,
    /// Origin of the local ENU frame (lat, lon in degrees, alt in m).
    pub origin: GeoPoint,
    /// Parcel boundary as `[lat, lon]` pairs in degrees.
    pub boundary: Vec<[f64; 2]>,
    #[serde(default)]
    pub terrain: SyntheticTerrainSpec,
    #[serde(default)]
    pub rows: RowLayout,
    /// Where the vehicles start and return (ENU metres), outside the rows.
    #[serde(default = "default_home")]
    pub home: [f64; 2],
}

fn default_home() -> [f64; 2] {
    [-64.0, -30.0]
}

impl ScenarioSpec {
    /// "Barolo Parcel F", the case study's parcel.
    pub fn barolo() -> Self {
        Self {
            name: "barolo-parcel-f".into(),
            origin: GeoPoint::new(44.61535, 7.9253, 280.0),
            boundary: vec![
                [44.61501, 7.92443],
                [44.61500, 7.92612],
                [44.61538, 7.92619],
                [44.61569, 7.92596],
                [44.61569, 7.92450],
                [44.61534, 7.92441],
            ],
            terrain: SyntheticTerrainSpec::default(),
            rows: RowLayout::default(),
            home: default_home(),
        }
    }

    /// A field of the user's own: its boundary (`[lat, lon]` degrees) and the origin of the
    /// frame its point cloud is in, with no known rows (`rows.count = 0`) and a flat prior terrain
    /// at the origin's altitude until the map is built from the cloud. The vehicles park at `home`
    /// (ENU m), by default just inside the boundary's south-western corner ([`home_inside`]).
    pub fn for_field(
        name: &str,
        origin: GeoPoint,
        boundary: Vec<[f64; 2]>,
        home: Option<[f64; 2]>,
    ) -> Result<Self, ScenarioError> {
        let frame = LocalFrame::new(origin);
        let home = match home {
            Some(h) if h.iter().all(|v| v.is_finite()) => h,
            Some(h) => {
                return Err(ScenarioError::Invalid {
                    field: "home",
                    problem: format!("must be two finite numbers, got {h:?}"),
                });
            }
            None => {
                let enu: Vec<[f64; 2]> = boundary
                    .iter()
                    .map(|&[lat, lon]| {
                        let p = frame.to_enu(GeoPoint::new(lat, lon, origin.alt_m));
                        [p.east, p.north]
                    })
                    .collect();
                home_inside(&polygon::validate_simple_polygon(&enu)?, FIELD_HOME_INSET_M)
            }
        };
        Ok(Self {
            name: name.to_string(),
            origin,
            boundary,
            terrain: SyntheticTerrainSpec {
                base_m: origin.alt_m,
                slope_east: 0.0,
                slope_north: 0.0,
                bumps: 0,
                ..SyntheticTerrainSpec::default()
            },
            rows: RowLayout {
                count: 0,
                ..RowLayout::default()
            },
            home,
        })
    }

    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        if text.len() > MAX_SCENARIO_BYTES {
            return Err(ScenarioError::TooLarge {
                len: text.len(),
                max: MAX_SCENARIO_BYTES,
            });
        }
        toml::from_str(text)
            .map_err(|e| ScenarioError::Toml(e.to_string().trim().replace('\n', " ")))
    }

    pub fn to_toml(&self) -> String {
        // A spec is plain data: serialising it cannot fail.
        toml::to_string_pretty(self).unwrap_or_default()
    }
}

/// How far inside the boundary (m) the default home of a user's field is.
pub const FIELD_HOME_INSET_M: f64 = 5.0;

/// A point `inset` metres inside both edges at the boundary's south-western vertex (the least
/// east + north), where a headland usually is; the centroid when that corner is too sharp or
/// reflex for it. `boundary`: counter-clockwise ENU metres, not closed, at least 3 vertices.
pub fn home_inside(boundary: &[[f64; 2]], inset: f64) -> [f64; 2] {
    let n = boundary.len();
    let centroid = {
        let s = boundary
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
        [s[0] / n.max(1) as f64, s[1] / n.max(1) as f64]
    };
    let Some(k) = (0..n).min_by(|&a, &b| {
        let key = |i: usize| boundary[i][0] + boundary[i][1];
        key(a).total_cmp(&key(b))
    }) else {
        return centroid;
    };
    let (v, prev, next) = (
        boundary[k],
        boundary[(k + n - 1) % n],
        boundary[(k + 1) % n],
    );
    let unit = |p: [f64; 2]| {
        let d = [p[0] - v[0], p[1] - v[1]];
        let l = d[0].hypot(d[1]);
        [d[0] / l, d[1] / l]
    };
    let (a, b) = (unit(prev), unit(next));
    let bis = [a[0] + b[0], a[1] + b[1]];
    let len = bis[0].hypot(bis[1]);
    // sin of half the corner's angle: how far the edges are from a point on the bisector
    let half_sin = (1.0 - (a[0] * b[0] + a[1] * b[1]).clamp(-1.0, 1.0)).max(0.0) / 2.0;
    let half_sin = half_sin.sqrt();
    if !(len > 1e-9 && half_sin > 0.2) {
        return centroid;
    }
    let d = inset / half_sin;
    let p = [v[0] + bis[0] / len * d, v[1] + bis[1] / len * d];
    if polygon::contains(boundary, p) {
        p
    } else {
        centroid
    }
}

/// One plant position along a row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Plant {
    /// Arc length along the row's centre line (m).
    pub s_m: f64,
    pub position: [f64; 2],
    pub present: bool,
}

/// A ground-truth vine row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VineRow {
    pub index: usize,
    /// Centre line from the first end to the last, ENU metres, densified every 2 m or less.
    pub centerline: Vec<[f64; 2]>,
    pub canopy: Canopy,
    pub plants: Vec<Plant>,
}

impl VineRow {
    pub fn length(&self) -> f64 {
        polygon::polyline_length(&self.centerline)
    }

    pub fn ends(&self) -> [[f64; 2]; 2] {
        let first = self.centerline.first().copied().unwrap_or_default();
        let last = self.centerline.last().copied().unwrap_or_default();
        [first, last]
    }
}

/// A scenario expanded into local geometry.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub spec: ScenarioSpec,
    pub frame: LocalFrame,
    /// Boundary in ENU metres, counter-clockwise, not closed.
    pub boundary: Vec<[f64; 2]>,
    pub terrain: SyntheticTerrain,
    pub rows: Vec<VineRow>,
}

impl Scenario {
    pub fn barolo() -> Self {
        // The built-in spec is checked by the tests below, so building it cannot fail.
        match Self::build(ScenarioSpec::barolo()) {
            Ok(s) => s,
            Err(e) => unreachable!("the built-in scenario is valid: {e}"),
        }
    }

    pub fn build(spec: ScenarioSpec) -> Result<Self, ScenarioError> {
        if !spec.origin.is_valid() {
            return Err(ScenarioError::Invalid {
                field: "origin",
                problem: "latitude/longitude out of range".into(),
            });
        }
        if spec.boundary.len() > MAX_BOUNDARY_VERTICES {
            return Err(ScenarioError::Invalid {
                field: "boundary",
                problem: format!(
                    "{} vertices, over the limit of {MAX_BOUNDARY_VERTICES}",
                    spec.boundary.len()
                ),
            });
        }
        check_terrain(&spec.terrain)?;
        let frame = LocalFrame::new(spec.origin);
        let mut boundary = Vec::with_capacity(spec.boundary.len());
        for (i, &[lat, lon]) in spec.boundary.iter().enumerate() {
            let g = GeoPoint::new(lat, lon, spec.origin.alt_m);
            if !g.is_valid() {
                return Err(ScenarioError::Invalid {
                    field: "boundary",
                    problem: format!("vertex {i} ({lat}, {lon}) is not a valid lat/lon"),
                });
            }
            let p = frame.to_enu(g);
            boundary.push([p.east, p.north]);
        }
        let boundary = polygon::validate_simple_polygon(&boundary)?;
        check_parcel_extent(&boundary)?;
        let r = &spec.rows;
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ScenarioError::Invalid {
                    field,
                    problem: format!("must be a positive number, got {v}"),
                })
            }
        };
        positive("rows.length_m", r.length_m)?;
        positive("rows.spacing_m", r.spacing_m)?;
        positive("rows.plant_spacing_m", r.plant_spacing_m)?;
        positive("rows.canopy.width_m", r.canopy.width_m)?;
        // 0 rows: a field of the user's own whose rows are unknown until the map is built
        if r.count > 10_000 {
            return Err(ScenarioError::Invalid {
                field: "rows.count",
                problem: format!("must be 0..=10000, got {}", r.count),
            });
        }
        if !(0.0..1.0).contains(&r.missing_fraction) {
            return Err(ScenarioError::Invalid {
                field: "rows.missing_fraction",
                problem: format!("must be in [0, 1), got {}", r.missing_fraction),
            });
        }
        if !(r.canopy.bottom_m >= 0.0 && r.canopy.top_m > r.canopy.bottom_m) {
            return Err(ScenarioError::Invalid {
                field: "rows.canopy",
                problem: "need 0 <= bottom_m < top_m".into(),
            });
        }
        if !(r.bow_m.is_finite()
            && r.direction_deg.is_finite()
            && r.center.iter().all(|c| c.is_finite()))
        {
            return Err(ScenarioError::Invalid {
                field: "rows",
                problem: "direction, centre and bow must be finite".into(),
            });
        }
        check_rows_in_box(r, &boundary)?;
        check_row_extent(r)?;
        let rows = layout_rows(r);
        for row in &rows {
            for &p in &row.centerline {
                if !polygon::contains(&boundary, p) {
                    return Err(ScenarioError::RowOutside {
                        row: row.index,
                        east: p[0],
                        north: p[1],
                    });
                }
            }
        }
        let terrain = SyntheticTerrain::new(spec.terrain.clone());
        Ok(Self {
            spec,
            frame,
            boundary,
            terrain,
            rows,
        })
    }

    /// True when the scenario knows its rows (a simulated parcel), false for a user's field
    /// whose rows only the map build finds.
    pub fn has_ground_truth(&self) -> bool {
        !self.rows.is_empty()
    }

    /// Ground height (m AMSL) at an ENU position.
    pub fn ground(&self, east: f64, north: f64) -> f64 {
        self.terrain.height(east, north)
    }

    pub fn to_geo(&self, east: f64, north: f64, up: f64) -> GeoPoint {
        self.frame.to_geo(Enu::new(east, north, up))
    }
}

/// How far across (m) a parcel may reach, east-west or north-south: vineyard parcels are well
/// under a kilometre, and the prior map samples the terrain every few metres over this box.
pub const MAX_PARCEL_EXTENT_M: f64 = 10_000.0;

fn check_parcel_extent(boundary: &[[f64; 2]]) -> Result<(), ScenarioError> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for &[e, n] in boundary {
        lo = [lo[0].min(e), lo[1].min(n)];
        hi = [hi[0].max(e), hi[1].max(n)];
    }
    let (w, h) = (hi[0] - lo[0], hi[1] - lo[1]);
    if w > MAX_PARCEL_EXTENT_M || h > MAX_PARCEL_EXTENT_M {
        return Err(ScenarioError::Invalid {
            field: "boundary",
            problem: format!(
                "the parcel is {w:.0} m x {h:.0} m, over the {MAX_PARCEL_EXTENT_M} m limit"
            ),
        });
    }
    Ok(())
}

/// The terrain parameters the synthetic hill can be built from: finite, a non-negative bump
/// extent (bump centres are drawn in ±extent) and a bounded number of bumps.
fn check_terrain(t: &SyntheticTerrainSpec) -> Result<(), ScenarioError> {
    let invalid = |field: &'static str, problem: String| ScenarioError::Invalid { field, problem };
    let finite = [
        ("terrain.base_m", t.base_m),
        ("terrain.slope_east", t.slope_east),
        ("terrain.slope_north", t.slope_north),
        ("terrain.bump_amplitude_m", t.bump_amplitude_m),
        ("terrain.bump_radius_m", t.bump_radius_m),
    ];
    for (field, v) in finite {
        if !v.is_finite() {
            return Err(invalid(field, format!("must be a finite number, got {v}")));
        }
    }
    if !(t.extent_m.is_finite() && (0.0..=1e6).contains(&t.extent_m)) {
        return Err(invalid(
            "terrain.extent_m",
            format!("must be in 0..=1e6 m, got {}", t.extent_m),
        ));
    }
    if t.bumps > MAX_TERRAIN_BUMPS {
        return Err(invalid(
            "terrain.bumps",
            format!("{} is over the limit of {MAX_TERRAIN_BUMPS}", t.bumps),
        ));
    }
    Ok(())
}

/// Rows whose layout would be too big to hold are refused before they are laid out: the layout
/// allocates a centre-line vertex every 2 m and a plant every `plant_spacing_m` (rows that merely
/// leave the parcel are refused after, naming the point that does).
fn check_row_extent(r: &RowLayout) -> Result<(), ScenarioError> {
    let count = r.count as f64;
    let vertices = count * (r.length_m / 2.0 + 2.0);
    if vertices > MAX_ROW_VERTICES {
        return Err(ScenarioError::Invalid {
            field: "rows.length_m",
            problem: format!(
                "{} m rows would need {vertices:.0} centre-line vertices, over the limit of {MAX_ROW_VERTICES}",
                r.length_m
            ),
        });
    }
    let plants = count * (r.length_m / r.plant_spacing_m + 1.0);
    if plants > MAX_PLANTS {
        return Err(ScenarioError::Invalid {
            field: "rows.plant_spacing_m",
            problem: format!("{plants:.0} plants in all, over the limit of {MAX_PLANTS}"),
        });
    }
    Ok(())
}

/// The point at `t` in [0, 1] along row `i` of the layout; the bow is a parabola, zero at both
/// ends.
fn row_point(r: &RowLayout, i: usize, t: f64) -> [f64; 2] {
    let dir = r.direction_deg.to_radians();
    let (u, v) = ([dir.cos(), dir.sin()], [-dir.sin(), dir.cos()]);
    let offset = (i as f64 - (r.count as f64 - 1.0) / 2.0) * r.spacing_m;
    let along = (t - 0.5) * r.length_m;
    let lateral = offset + r.bow_m * 4.0 * t * (1.0 - t);
    [
        r.center[0] + u[0] * along + v[0] * lateral,
        r.center[1] + u[1] * along + v[1] * lateral,
    ]
}

/// Rows whose ends or middle fall outside the boundary's bounding box are refused before they
/// are laid out (naming that point, as the full check after the layout would).
fn check_rows_in_box(r: &RowLayout, boundary: &[[f64; 2]]) -> Result<(), ScenarioError> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for &[e, n] in boundary {
        lo = [lo[0].min(e), lo[1].min(n)];
        hi = [hi[0].max(e), hi[1].max(n)];
    }
    for i in 0..r.count {
        for t in [0.0, 0.5, 1.0] {
            let [east, north] = row_point(r, i, t);
            if !(lo[0] <= east && east <= hi[0] && lo[1] <= north && north <= hi[1]) {
                return Err(ScenarioError::RowOutside {
                    row: i,
                    east,
                    north,
                });
            }
        }
    }
    Ok(())
}

fn layout_rows(r: &RowLayout) -> Vec<VineRow> {
    let mut rng = ChaCha8Rng::seed_from_u64(r.seed);
    let pieces = (r.length_m / 2.0).ceil().max(1.0) as usize;
    (0..r.count)
        .map(|i| {
            let at = |t: f64| row_point(r, i, t);
            let centerline: Vec<[f64; 2]> =
                (0..=pieces).map(|k| at(k as f64 / pieces as f64)).collect();
            let length = polygon::polyline_length(&centerline);
            let n_plants = (length / r.plant_spacing_m).floor() as usize + 1;
            let start = (length - (n_plants - 1) as f64 * r.plant_spacing_m) / 2.0;
            let plants = (0..n_plants)
                .map(|k| {
                    let s = start + k as f64 * r.plant_spacing_m;
                    Plant {
                        s_m: s,
                        position: polygon::point_at(&centerline, s),
                        present: rng.random::<f64>() >= r.missing_fraction,
                    }
                })
                .collect();
            VineRow {
                index: i,
                centerline,
                canopy: r.canopy,
                plants,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_users_field_has_no_rows_a_flat_prior_and_a_home_inside_its_corner() {
        let barolo = ScenarioSpec::barolo();
        let spec =
            ScenarioSpec::for_field("mine", barolo.origin, barolo.boundary.clone(), None).unwrap();
        // the TOML a demo hands its agents builds the same field
        let spec = ScenarioSpec::from_toml(&spec.to_toml()).unwrap();
        let s = Scenario::build(spec).unwrap();
        assert!(!s.has_ground_truth());
        assert!(Scenario::barolo().has_ground_truth());
        assert!((s.ground(40.0, 20.0) - barolo.origin.alt_m).abs() < 1e-9);
        let home = s.spec.home;
        assert!(polygon::contains(&s.boundary, home), "{home:?}");
        // 5 m from the south-western corner's two edges: the south one at about -39 m north,
        // the west one at about -69 m east
        let sw = s
            .boundary
            .iter()
            .copied()
            .min_by(|a, b| (a[0] + a[1]).total_cmp(&(b[0] + b[1])))
            .unwrap();
        let d = (home[0] - sw[0]).hypot(home[1] - sw[1]);
        assert!(
            (5.0..12.0).contains(&d),
            "home {home:?} is {d:.1} m from {sw:?}"
        );
        // a home given is kept; a bad one is refused
        let given = ScenarioSpec::for_field(
            "mine",
            barolo.origin,
            barolo.boundary.clone(),
            Some([1.0, 2.0]),
        );
        assert_eq!(given.unwrap().home, [1.0, 2.0]);
        let bad = ScenarioSpec::for_field(
            "mine",
            barolo.origin,
            barolo.boundary,
            Some([f64::NAN, 0.0]),
        );
        assert!(bad.unwrap_err().to_string().contains("home"));
    }

    #[test]
    fn home_inside_falls_back_to_the_centroid_at_a_reflex_corner() {
        // an L whose south-western vertex (0, 0) is convex, and a square with a notch at (0, 0)
        let square = [[0.0, 0.0], [20.0, 0.0], [20.0, 20.0], [0.0, 20.0]];
        let h = home_inside(&square, 5.0);
        assert!(
            (h[0] - 5.0).abs() < 1e-9 && (h[1] - 5.0).abs() < 1e-9,
            "{h:?}"
        );
        let notched = [
            [0.0, 0.0],
            [2.0, 10.0],
            [20.0, 0.0],
            [20.0, 20.0],
            [-1.0, 20.0],
        ];
        let h = home_inside(&notched, 5.0);
        assert!(polygon::contains(&notched, h), "{h:?}");
    }

    #[test]
    fn barolo_matches_the_paper() {
        let s = Scenario::barolo();
        assert_eq!(s.rows.len(), 16);
        for row in &s.rows {
            assert!(
                (row.length() - 118.0).abs() < 0.5,
                "row {} is {} m",
                row.index,
                row.length()
            );
        }
        let d = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        assert!((d(s.rows[0].centerline[0], s.rows[1].centerline[0]) - 2.5).abs() < 1e-9);
        let missing = s
            .rows
            .iter()
            .flat_map(|r| &r.plants)
            .filter(|p| !p.present)
            .count();
        let total: usize = s.rows.iter().map(|r| r.plants.len()).sum();
        assert!(
            (0.02..0.09).contains(&(missing as f64 / total as f64)),
            "{missing}/{total}"
        );
        // Extent about 143 m E-W by 78 m N-S, relief about 30 m.
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for p in &s.boundary {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        assert!(
            (130.0..150.0).contains(&(hi[0] - lo[0])) && (70.0..80.0).contains(&(hi[1] - lo[1])),
            "{lo:?} {hi:?}"
        );
        let hs: Vec<f64> = s.boundary.iter().map(|p| s.ground(p[0], p[1])).collect();
        let relief = hs.iter().cloned().fold(f64::MIN, f64::max)
            - hs.iter().cloned().fold(f64::MAX, f64::min);
        assert!((24.0..36.0).contains(&relief), "relief {relief}");
        assert!(polygon::contains(&s.boundary, s.spec.home));
    }

    #[test]
    fn toml_round_trip_and_unknown_fields() {
        let spec = ScenarioSpec::barolo();
        let text = spec.to_toml();
        assert_eq!(ScenarioSpec::from_toml(&text).unwrap(), spec);
        let bad = format!("{text}\ncolour = \"red\"\n");
        let err = ScenarioSpec::from_toml(&bad).unwrap_err().to_string();
        assert!(err.contains("colour"), "{err}");
    }

    #[test]
    fn bad_scenarios_are_refused_with_a_reason() {
        let mut spec = ScenarioSpec::barolo();
        spec.rows.length_m = 400.0;
        assert!(matches!(
            Scenario::build(spec),
            Err(ScenarioError::RowOutside { .. })
        ));
        let mut spec = ScenarioSpec::barolo();
        spec.boundary.truncate(2);
        assert!(matches!(
            Scenario::build(spec),
            Err(ScenarioError::Boundary(_))
        ));
        let mut spec = ScenarioSpec::barolo();
        spec.rows.spacing_m = f64::NAN;
        assert!(
            Scenario::build(spec)
                .unwrap_err()
                .to_string()
                .contains("spacing_m")
        );
    }
}
