//! The fleet file (TOML, `deny_unknown_fields`): which fleet, which scenario, which vehicles.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use vigna_domain::task::WorkKind;
use vigna_domain::{AgentId, FleetId, GeoPoint, Scenario, ScenarioSpec, VehicleKind};

/// The default fleet file, `deploy/fleet.toml`, built in.
pub const DEFAULT_FLEET_TOML: &str = include_str!("../../../deploy/fleet.toml");

/// One vehicle of the fleet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleEntry {
    pub id: AgentId,
    pub kind: VehicleKind,
    /// The vehicle's performance envelope for the coordinator's planning (a survey aircraft's
    /// `turn_radius_m`, `turn_step_rad`, `climb_gradient_max`), in place of the one its agent
    /// advertises in its status.
    #[serde(default)]
    pub envelope: Option<vigna_domain::PerformanceEnvelope>,
    /// The work it carries the implements for (`"scouting"`, `"spraying"`); when absent, its
    /// kind's ([`crate::passes::default_capabilities`]: a UGV scouts and sprays, a quadrotor
    /// scouts).
    #[serde(default)]
    pub capabilities: Option<Vec<String>>,
}

impl VehicleEntry {
    /// The work it can do: the fleet file's list, else its kind's default. An unknown name is an
    /// error naming the vehicle and the name.
    pub fn capability_set(&self) -> Result<BTreeSet<WorkKind>, String> {
        match &self.capabilities {
            None => Ok(crate::passes::default_capabilities(self.kind)),
            Some(names) => names
                .iter()
                .map(|n| {
                    n.parse::<WorkKind>().map_err(|_| {
                        format!(
                            "vehicle {}: unknown capability {n:?}: expected scouting or spraying",
                            self.id
                        )
                    })
                })
                .collect(),
        }
    }
}

/// One `[[work]]` table of the fleet file: the work done along some inter-rows (inter-row `i` is
/// the corridor between the map's rows `i` and `i + 1`, counted from 0). Inter-rows no table
/// lists are scouted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkEntry {
    /// `"scouting"` or `"spraying"`.
    pub kind: String,
    /// The inter-rows, each by its index.
    pub inter_rows: Vec<u32>,
}

/// A fleet file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetConfig {
    pub fleet: FleetId,
    /// A scenario TOML file, relative to the fleet file; the built-in Barolo parcel when absent.
    #[serde(default)]
    pub scenario: Option<PathBuf>,
    /// How long the coordinator waits for every listed vehicle before it starts the mission (s).
    #[serde(default = "default_wait")]
    pub wait_for_fleet_s: f64,
    /// Status publication rate of the agents (Hz).
    #[serde(default = "default_rate")]
    pub status_rate_hz: f64,
    /// Agents' link lease (ms): how fast a hung agent is noticed.
    #[serde(default = "default_lease")]
    pub lease_ms: u64,
    /// Density (points per m²) of the simulated photogrammetric cloud the map-build phase runs
    /// on (the paper's cloud has about 1500); 0 skips the phase.
    #[serde(default = "default_density")]
    pub map_density_per_m2: f64,
    /// How long a running phase (the survey flight, the in-field work) may take before it is
    /// reported failed (s, wall clock).
    #[serde(default = "default_phase_timeout")]
    pub phase_timeout_s: f64,
    /// A field of the user's own: the mission runs on its point cloud and boundary instead of a
    /// simulated scenario.
    #[serde(default)]
    pub field: Option<FieldConfig>,
    #[serde(default, rename = "vehicle")]
    pub vehicles: Vec<VehicleEntry>,
    /// The mission's work list: which inter-rows get which work (scouting when not listed).
    #[serde(default, rename = "work")]
    pub work: Vec<WorkEntry>,
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// A vineyard of the user's own (the fleet file's `[field]` table, or `--cloud`, `--boundary`,
/// `--origin` on the command line): the map is built from its photogrammetric cloud, inside its
/// boundary, and the vehicles work the rows found there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldConfig {
    /// The point cloud (PLY, LAS, LAZ or XYZ/CSV): metres east and north of `origin`, heights
    /// above mean sea level, as photogrammetry software exports it; relative to the fleet file.
    pub cloud: PathBuf,
    /// The parcel boundary: a GeoJSON polygon in WGS84; relative to the fleet file.
    pub boundary: PathBuf,
    /// Where the cloud frame's origin is: `[lat, lon, alt_m]` (degrees, metres above mean sea
    /// level).
    pub origin: [f64; 3],
    /// Where the vehicles park and return, ENU metres of the cloud frame (slot k parks 3k m north
    /// of it). By default 5 m inside the boundary's south-western corner.
    #[serde(default)]
    pub home: Option<[f64; 2]>,
    /// Fly the survey anyway, for its report (the map still comes from the cloud). Off by
    /// default: the cloud is the survey's product.
    #[serde(default)]
    pub fly_survey: bool,
}

impl FieldConfig {
    /// The origin as a point, checked.
    pub fn origin_point(&self) -> Result<GeoPoint, String> {
        let [lat, lon, alt] = self.origin;
        let g = GeoPoint::new(lat, lon, alt);
        if g.is_valid() && alt.is_finite() {
            Ok(g)
        } else {
            Err(format!(
                "origin must be [lat, lon, alt_m] with |lat| <= 90 and |lon| <= 180, got {:?}",
                self.origin
            ))
        }
    }

    /// The field as a scenario: its boundary from the GeoJSON file, no known rows, a flat prior
    /// terrain at the origin's altitude. Checks that the cloud file can be opened, so that a
    /// misspelt path is an error at start-up rather than a failed map build later.
    pub fn scenario_spec(&self, base_dir: &Path) -> Result<ScenarioSpec, ConfigError> {
        let cloud = base_dir.join(&self.cloud);
        std::fs::File::open(&cloud).map_err(|e| ConfigError::Read {
            path: cloud.display().to_string(),
            reason: format!("the field's cloud: {e}"),
        })?;
        let path = base_dir.join(&self.boundary);
        let name = path.display().to_string();
        let text = read_config(
            &path,
            vigna_survey::geojson_boundary::MAX_GEOJSON_BYTES,
            "a GeoJSON boundary",
        )?;
        let b = vigna_survey::geojson_boundary::boundary_from_geojson(&text).map_err(|e| {
            ConfigError::Parse {
                path: name.clone(),
                reason: e.to_string(),
            }
        })?;
        let origin = self.origin_point().map_err(|reason| ConfigError::Invalid {
            path: name.clone(),
            reason,
        })?;
        let stem = self
            .cloud
            .file_stem()
            .map_or("field".into(), |s| s.to_string_lossy().into_owned());
        ScenarioSpec::for_field(&stem, origin, b.lat_lon, self.home).map_err(|e| {
            ConfigError::Invalid {
                path: name,
                reason: e.to_string(),
            }
        })
    }
}

fn default_wait() -> f64 {
    20.0
}
fn default_rate() -> f64 {
    5.0
}
fn default_lease() -> u64 {
    2000
}
fn default_phase_timeout() -> f64 {
    900.0
}
fn default_density() -> f64 {
    1500.0
}

/// The largest fleet file read (a fleet of a thousand vehicles is about 50 kB).
pub const MAX_FLEET_BYTES: usize = 1 << 20;

/// A whole config file, refused past `max` bytes.
fn read_config(path: &Path, max: usize, what: &'static str) -> Result<String, ConfigError> {
    vigna_domain::files::read_text_limited(path, max as u64, what).map_err(|e| ConfigError::Read {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// A bad fleet or scenario file, with where it is.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: {reason}")]
    Read { path: String, reason: String },
    #[error("{path}: {reason}")]
    Parse { path: String, reason: String },
    #[error("{path}: {reason}")]
    Invalid { path: String, reason: String },
}

/// Makes a `toml` error one line: "line L, column C: message".
pub fn one_line_toml_error(e: &toml::de::Error, text: &str) -> String {
    let msg = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            format!("line {line}, column {col}: {msg}")
        }
        None => msg,
    }
}

impl FleetConfig {
    pub fn builtin() -> Self {
        Self::parse(DEFAULT_FLEET_TOML, "built-in fleet", Path::new(".")).unwrap_or_else(|e| {
            unreachable!("the built-in fleet file is valid (a test checks it): {e}")
        })
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let text = read_config(path, MAX_FLEET_BYTES, "a fleet file")?;
        Self::parse(&text, &name, path.parent().unwrap_or(Path::new(".")))
    }

    pub fn parse(text: &str, name: &str, base_dir: &Path) -> Result<Self, ConfigError> {
        if text.len() > MAX_FLEET_BYTES {
            return Err(ConfigError::Read {
                path: name.into(),
                reason: format!(
                    "file of {} bytes is over the {MAX_FLEET_BYTES}-byte limit for a fleet file",
                    text.len()
                ),
            });
        }
        let mut cfg: FleetConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: name.into(),
            reason: one_line_toml_error(&e, text),
        })?;
        cfg.base_dir = base_dir.to_path_buf();
        let invalid = |reason: String| ConfigError::Invalid {
            path: name.into(),
            reason,
        };
        if !(cfg.status_rate_hz.is_finite() && (0.1..=100.0).contains(&cfg.status_rate_hz)) {
            return Err(invalid(format!(
                "status_rate_hz must be in 0.1..=100, got {}",
                cfg.status_rate_hz
            )));
        }
        if !(200..=60_000).contains(&cfg.lease_ms) {
            return Err(invalid(format!(
                "lease_ms must be in 200..=60000, got {}",
                cfg.lease_ms
            )));
        }
        if !(cfg.wait_for_fleet_s.is_finite() && cfg.wait_for_fleet_s >= 0.0) {
            return Err(invalid(format!(
                "wait_for_fleet_s must be >= 0, got {}",
                cfg.wait_for_fleet_s
            )));
        }
        if !(cfg.map_density_per_m2.is_finite() && (0.0..=5000.0).contains(&cfg.map_density_per_m2))
        {
            return Err(invalid(format!(
                "map_density_per_m2 must be in 0..=5000, got {}",
                cfg.map_density_per_m2
            )));
        }
        let mut seen = std::collections::BTreeSet::new();
        for v in &cfg.vehicles {
            if !seen.insert(v.id.clone()) {
                return Err(invalid(format!("vehicle id {} is listed twice", v.id)));
            }
            if let Some(e) = &v.envelope {
                e.validate()
                    .map_err(|why| invalid(format!("vehicle {}: envelope: {why}", v.id)))?;
            }
            v.capability_set().map_err(invalid)?;
        }
        cfg.work_plan().map_err(invalid)?;
        Ok(cfg)
    }

    /// The work of each inter-row the `[[work]]` tables name (the others are scouted). An
    /// unknown work kind, or an inter-row listed twice, is an error naming the table (1-based).
    pub fn work_plan(&self) -> Result<BTreeMap<u32, WorkKind>, String> {
        let mut plan = BTreeMap::new();
        for (k, w) in self.work.iter().enumerate() {
            let kind = w
                .kind
                .parse::<WorkKind>()
                .map_err(|why| format!("[[work]] table {}: {why}", k + 1))?;
            for &i in &w.inter_rows {
                if let Some(before) = plan.insert(i, kind) {
                    return Err(format!(
                        "[[work]] table {}: inter-row {i} is already listed (for {before})",
                        k + 1
                    ));
                }
            }
        }
        Ok(plan)
    }

    /// The scenario this fleet works in: the scenario file, the field of the user's own, or the
    /// built-in Barolo parcel.
    pub fn scenario(&self) -> Result<Scenario, ConfigError> {
        let spec = match (&self.scenario, &self.field) {
            (None, None) => ScenarioSpec::barolo(),
            (Some(rel), None) => {
                let path = self.base_dir.join(rel);
                load_scenario_spec(&path)?
            }
            (None, Some(field)) => field.scenario_spec(&self.base_dir)?,
            (Some(rel), Some(_)) => {
                return Err(ConfigError::Invalid {
                    path: rel.display().to_string(),
                    reason: "a fleet works in a scenario or in a field of its own ([field], \
                             --cloud), not both"
                        .into(),
                });
            }
        };
        let name = match (&self.scenario, &self.field) {
            (Some(p), _) => p.display().to_string(),
            (None, Some(f)) => self.base_dir.join(&f.boundary).display().to_string(),
            (None, None) => "built-in scenario".to_string(),
        };
        Scenario::build(spec).map_err(|e| ConfigError::Invalid {
            path: name,
            reason: e.to_string(),
        })
    }
}

pub fn load_scenario_spec(path: &Path) -> Result<ScenarioSpec, ConfigError> {
    let name = path.display().to_string();
    let text = read_config(
        path,
        vigna_domain::scenario::MAX_SCENARIO_BYTES,
        "a scenario file",
    )?;
    toml::from_str(&text).map_err(|e| ConfigError::Parse {
        path: name,
        reason: one_line_toml_error(&e, &text),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Checks an error from `FleetConfig::parse` of a file named `f.toml`: one line, naming it.
    fn one_line_naming_the_file(r: Result<FleetConfig, ConfigError>) -> Result<(), TestCaseError> {
        if let Err(e) = r {
            let t = e.to_string();
            prop_assert!(t.starts_with("f.toml: ") && !t.contains('\n'), "{t:?}");
        }
        Ok(())
    }

    fn token() -> impl Strategy<Value = String> {
        prop_oneof![
            Just("nan".to_string()),
            Just("inf".to_string()),
            Just("-1".to_string()),
            Just("1e300".to_string()),
            Just("18446744073709551616".to_string()),
            Just("\"".to_string()),
            Just("[[vehicle]]\n".to_string()),
            Just("=".to_string()),
            Just("\n".to_string()),
            Just("[".to_string()),
            Just("'''".to_string()),
            "\\PC{0,8}",
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

        /// Hostile input: arbitrary text never panics the fleet file parser, and its errors are
        /// one line naming the file (and, from toml, the line and column).
        #[test]
        fn arbitrary_fleet_text_never_panics(text in "\\PC{0,300}") {
            one_line_naming_the_file(FleetConfig::parse(&text, "f.toml", Path::new(".")))?;
        }

        /// The built-in fleet file with tokens spliced in and characters cut out.
        #[test]
        fn spliced_fleet_file_never_panics(edits in proptest::collection::vec((any::<usize>(), token(), 0usize..6), 1..4)) {
            let mut chars: Vec<char> = DEFAULT_FLEET_TOML.chars().collect();
            for (at, t, cut) in &edits {
                let p = at % (chars.len() + 1);
                let end = (p + cut).min(chars.len());
                chars.splice(p..end, t.chars());
            }
            let text: String = chars.into_iter().collect();
            one_line_naming_the_file(FleetConfig::parse(&text, "f.toml", Path::new(".")))?;
        }
    }

    #[test]
    fn oversized_fleet_and_scenario_files_name_the_limit() {
        let mut text = DEFAULT_FLEET_TOML.to_string();
        text.push_str(&"#".repeat(MAX_FLEET_BYTES));
        let e = FleetConfig::parse(&text, "f.toml", Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("f.toml: ") && e.contains(&MAX_FLEET_BYTES.to_string()),
            "{e}"
        );
        let dir = std::env::temp_dir().join(format!("vigna-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fleet = dir.join("big-fleet.toml");
        std::fs::write(&fleet, &text).unwrap();
        let e = FleetConfig::load(&fleet).unwrap_err().to_string();
        assert!(
            e.contains("big-fleet.toml") && e.contains("limit for a fleet file"),
            "{e}"
        );
        let scenario = dir.join("big-scenario.toml");
        let f = std::fs::File::create(&scenario).unwrap();
        f.set_len(vigna_domain::scenario::MAX_SCENARIO_BYTES as u64 + 1)
            .unwrap();
        let e = load_scenario_spec(&scenario).unwrap_err().to_string();
        assert!(
            e.contains("big-scenario.toml") && e.contains("limit for a scenario file"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn builtin_fleet_is_the_papers() {
        let f = FleetConfig::builtin();
        let count = |k| f.vehicles.iter().filter(|v| v.kind == k).count();
        assert_eq!(
            (
                count(VehicleKind::FixedWing),
                count(VehicleKind::Ugv4ws),
                count(VehicleKind::Quadrotor)
            ),
            (1, 2, 2)
        );
        assert_eq!(f.scenario().unwrap().rows.len(), 16);
    }

    #[test]
    fn a_field_table_makes_a_scenario_without_rows_from_files_beside_the_fleet_file() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("mine.xyz"), "0 0 280\n").unwrap();
        std::fs::write(
            dir.path().join("mine.geojson"),
            r#"{"type": "Polygon", "coordinates": [[[7.9244, 44.6150], [7.9262, 44.6150],
                [7.9262, 44.6157], [7.9244, 44.6157], [7.9244, 44.6150]]]}"#,
        )
        .unwrap();
        let text = "fleet = \"mine\"\n[field]\ncloud = \"mine.xyz\"\nboundary = \"mine.geojson\"\norigin = [44.61535, 7.9253, 280.0]\n";
        let f = FleetConfig::parse(text, "f.toml", dir.path()).unwrap();
        let s = f.scenario().unwrap();
        assert_eq!(s.spec.name, "mine");
        assert!(!s.has_ground_truth());
        assert!(vigna_domain::polygon::contains(&s.boundary, s.spec.home));
        // a scenario file and a field are refused together; a missing cloud is named
        let both = format!("scenario = \"s.toml\"\n{text}");
        let e = FleetConfig::parse(&both, "f.toml", dir.path())
            .unwrap()
            .scenario()
            .unwrap_err()
            .to_string();
        assert!(e.contains("not both"), "{e}");
        let gone = text.replace("mine.xyz", "gone.las");
        let e = FleetConfig::parse(&gone, "f.toml", dir.path())
            .unwrap()
            .scenario()
            .unwrap_err()
            .to_string();
        assert!(e.contains("gone.las") && !e.contains('\n'), "{e}");
        let bad = text.replace("[44.61535, 7.9253, 280.0]", "[144.0, 7.9, 280.0]");
        let e = FleetConfig::parse(&bad, "f.toml", dir.path())
            .unwrap()
            .scenario()
            .unwrap_err()
            .to_string();
        assert!(e.contains("origin"), "{e}");
    }

    #[test]
    fn capabilities_come_from_the_fleet_file_or_the_kind() {
        let text = "fleet = \"d\"\n[[vehicle]]\nid = \"ugv-1\"\nkind = \"ugv4ws\"\n\
                    [[vehicle]]\nid = \"ugv-2\"\nkind = \"ugv4ws\"\ncapabilities = [\"scouting\"]\n\
                    [[vehicle]]\nid = \"quad-1\"\nkind = \"quadrotor\"\n";
        let f = FleetConfig::parse(text, "f.toml", Path::new(".")).unwrap();
        let caps: Vec<BTreeSet<WorkKind>> = f
            .vehicles
            .iter()
            .map(|v| v.capability_set().unwrap())
            .collect();
        assert_eq!(
            caps,
            [
                [WorkKind::Scouting, WorkKind::Spraying].into(),
                [WorkKind::Scouting].into(),
                [WorkKind::Scouting].into(),
            ]
        );
        // a bad name: one line naming the file, the vehicle and the value
        let bad = text.replace("[\"scouting\"]", "[\"scouting\", \"mowing\"]");
        let e = FleetConfig::parse(&bad, "f.toml", Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("f.toml: ")
                && e.contains("ugv-2")
                && e.contains("\"mowing\"")
                && !e.contains('\n'),
            "{e}"
        );
        // the built-in fleet: the UGVs spray, the quadrotors only scout
        let builtin = FleetConfig::builtin();
        for v in &builtin.vehicles {
            let spray = v.capability_set().unwrap().contains(&WorkKind::Spraying);
            assert_eq!(spray, v.kind == VehicleKind::Ugv4ws, "{}", v.id);
        }
    }

    #[test]
    fn the_work_list_names_the_inter_rows_of_each_work() {
        let text = "fleet = \"d\"\n[[work]]\nkind = \"spraying\"\ninter_rows = [0, 2]\n\
                    [[work]]\nkind = \"scouting\"\ninter_rows = [1]\n";
        let f = FleetConfig::parse(text, "f.toml", Path::new(".")).unwrap();
        assert_eq!(
            f.work_plan().unwrap(),
            [
                (0, WorkKind::Spraying),
                (1, WorkKind::Scouting),
                (2, WorkKind::Spraying)
            ]
            .into()
        );
        let e = FleetConfig::parse(
            &text.replace("\"scouting\"", "\"pruning\""),
            "f.toml",
            Path::new("."),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("[[work]] table 2") && e.contains("\"pruning\"") && !e.contains('\n'),
            "{e}"
        );
        let e = FleetConfig::parse(&text.replace("[1]", "[1, 2]"), "f.toml", Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(e.contains("inter-row 2 is already listed"), "{e}");
        let e = FleetConfig::parse(
            &text.replace("inter_rows = [1]", "rows = [1]"),
            "f.toml",
            Path::new("."),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("rows") && e.contains("line"), "{e}");
        // the built-in mission sprays some inter-rows and scouts the rest
        let plan = FleetConfig::builtin().work_plan().unwrap();
        assert!(plan.values().any(|&w| w == WorkKind::Spraying), "{plan:?}");
    }

    #[test]
    fn unknown_fields_and_bad_values_are_one_line_errors() {
        let e = FleetConfig::parse("fleet = \"demo\"\ncolour = 3\n", "f.toml", Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("f.toml: line 2") && e.contains("colour") && !e.contains('\n'),
            "{e}"
        );
        let e = FleetConfig::parse("fleet = \"Demo/1\"\n", "f.toml", Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(e.contains("fleet id") && !e.contains('\n'), "{e}");
        let e = FleetConfig::parse("fleet = \"d\"\nlease_ms = 5\n", "f.toml", Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(e.contains("lease_ms"), "{e}");
        let twice = "fleet = \"d\"\n[[vehicle]]\nid = \"a\"\nkind = \"ugv4ws\"\n[[vehicle]]\nid = \"a\"\nkind = \"quadrotor\"\n";
        assert!(
            FleetConfig::parse(twice, "f.toml", Path::new("."))
                .unwrap_err()
                .to_string()
                .contains("twice")
        );
        let kind = "fleet = \"d\"\n[[vehicle]]\nid = \"a\"\nkind = \"tank\"\n";
        assert!(
            FleetConfig::parse(kind, "f.toml", Path::new("."))
                .unwrap_err()
                .to_string()
                .contains("tank")
        );
    }
}
