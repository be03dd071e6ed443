//! The map-build phase: the `vigna-mapping` pipeline on the mission's point cloud, which is
//! either the user's own file (a field given with `--cloud`) or a simulated photogrammetric
//! cloud of the scenario, sampled inside the survey's image footprints (the whole parcel when
//! there are none). Figures against the scenario's ground truth when it has one. Pure apart from
//! reading the file and timing the build, which the report needs (`build_s`); the runtime runs it
//! on a blocking thread.

use std::collections::BTreeMap;
use std::path::PathBuf;

use vigna_domain::{Scenario, VineyardMap};
use vigna_mapping::{MapConfig, SimConfig, build_map, quality, read_cloud, simulate_cloud};

/// Where the phase's cloud comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum CloudSource {
    /// Simulated at `density_per_m2` inside `footprints` (ENU quads of the survey's images; none:
    /// the whole parcel).
    Simulated {
        density_per_m2: f64,
        footprints: Vec<[[f64; 2]; 4]>,
        seed: u64,
    },
    /// A file of the user's, in the scenario's frame.
    File(PathBuf),
}

/// The built map (version 0: the caller numbers it), its figures by name, and what the build
/// warned about (holes in the survey, rows cut short).
#[derive(Debug)]
pub struct BuiltMap {
    pub map: VineyardMap,
    pub figures: BTreeMap<String, f64>,
    pub warnings: Vec<String>,
    /// The paper's Figs. 14–15 as SVG files by name, when asked for: the rows' meshes over a
    /// sample of the cloud, and the occupancy grid with its virtual obstacles and turning areas.
    pub plots: Vec<(&'static str, String)>,
    /// Where the cloud came from, in words (`report.json` → `map.cloud_source`): the field's
    /// file, the survey's image footprints, or the whole parcel when no survey gave any.
    pub cloud_source: String,
}

/// The cloud source when the simulated cloud covers the whole parcel because no survey was
/// flown.
pub const WHOLE_PARCEL_NO_SURVEY: &str = "whole parcel (no survey)";

/// The map plots' file names.
pub const MAP_ROWS_SVG: &str = "map-rows.svg";
pub const MAP_GRID_SVG: &str = "map-grid.svg";

/// Numeric fields of a serialisable struct, by name.
fn numbers<T: serde::Serialize>(value: &T, out: &mut BTreeMap<String, f64>) {
    if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(value) {
        for (k, v) in m {
            if let Some(x) = v.as_f64() {
                out.insert(k, x);
            }
        }
    }
}

/// A footprint worth sampling: finite corners spanning more than a square metre (an image whose
/// corner rays miss the ground is sent with zeros).
fn usable(q: &[[f64; 2]; 4]) -> bool {
    q.iter().flatten().all(|v| v.is_finite()) && vigna_domain::polygon::signed_area(q).abs() > 1.0
}

/// Runs the phase on `source`; with `plots`, also draws the map (see [`BuiltMap::plots`]).
pub fn build_map_phase(
    scenario: &Scenario,
    source: &CloudSource,
    plots: bool,
) -> Result<BuiltMap, String> {
    let mut figures = BTreeMap::new();
    let mut warnings = Vec::new();
    let cloud_source: String;
    let cloud = match source {
        CloudSource::Simulated {
            density_per_m2,
            footprints,
            seed,
        } => {
            let sim = SimConfig {
                density_per_m2: *density_per_m2,
                seed: *seed,
                ..Default::default()
            };
            let used: Vec<[[f64; 2]; 4]> = footprints.iter().copied().filter(usable).collect();
            figures.insert("density_per_m2".into(), *density_per_m2);
            figures.insert("cloud_footprints".into(), used.len() as f64);
            // a cloud over the whole parcel is said so, never passed off as the survey's
            cloud_source = if used.is_empty() && footprints.is_empty() {
                warnings.push(
                    "no survey images to sample in (the survey was not flown, failed or took \
                     none): the simulated cloud covers the whole parcel, as if it had been \
                     photographed everywhere"
                        .into(),
                );
                WHOLE_PARCEL_NO_SURVEY.to_string()
            } else if used.is_empty() {
                warnings.push(format!(
                    "none of the survey's {} image footprints is usable (their corners miss the \
                     ground): the simulated cloud covers the whole parcel",
                    footprints.len()
                ));
                "whole parcel (no usable survey footprint)".to_string()
            } else {
                format!(
                    "simulated inside the survey's {} image footprints",
                    used.len()
                )
            };
            simulate_cloud(scenario, &used, &sim).map_err(|e| format!("simulated cloud: {e}"))?
        }
        CloudSource::File(path) => {
            cloud_source = format!("the field's own cloud {}", path.display());
            let read = read_cloud(path).map_err(|e| e.to_string())?;
            warnings.extend(
                read.warnings
                    .iter()
                    .map(|w| format!("{}: {w}", path.display())),
            );
            read.cloud
        }
    };
    let cfg = MapConfig {
        origin: scenario.spec.origin,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let (map, fig) =
        build_map(&cloud, Some(&scenario.boundary), &cfg).map_err(|e| match source {
            CloudSource::File(p) => format!("{}: {e}", p.display()),
            CloudSource::Simulated { .. } => e.to_string(),
        })?;
    let build_s = t0.elapsed().as_secs_f64();
    numbers(&fig, &mut figures);
    figures.insert("build_s".into(), build_s);
    figures.insert(
        "rows_through_holes".into(),
        fig.rows_through_holes.len() as f64,
    );
    if scenario.has_ground_truth() {
        numbers(&quality(&map, &fig, scenario, build_s), &mut figures);
    }
    if fig.uncovered_fraction > 0.005 {
        warnings.push(format!(
            "the cloud leaves {:.1} % of the parcel's ground without a point (survey holes)",
            100.0 * fig.uncovered_fraction
        ));
    }
    warnings.extend(fig.warnings.iter().cloned());
    let plots = if plots {
        vec![
            (
                MAP_ROWS_SVG,
                vigna_mapping::plot::rows_svg(&map, Some(&cloud), 20_000, 1200.0),
            ),
            (MAP_GRID_SVG, vigna_mapping::plot::grid_svg(&map, 1200.0)),
        ]
    } else {
        Vec::new()
    };
    Ok(BuiltMap {
        map,
        figures,
        warnings,
        plots,
        cloud_source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figures_of(source: &CloudSource) -> BTreeMap<String, f64> {
        build_map_phase(&Scenario::barolo(), source, false)
            .unwrap()
            .figures
    }

    #[test]
    fn footprints_limit_the_simulated_cloud_and_a_missed_one_leaves_a_hole() {
        let s = Scenario::barolo();
        // a footprint grid over the whole parcel, then the same without a block in the middle
        let (w, h) = (30.0, 20.0);
        let mut all = Vec::new();
        for i in 0..6 {
            for j in 0..5 {
                let (e, n) = (-90.0 + i as f64 * w, -50.0 + j as f64 * h);
                all.push([[e, n], [e + w, n], [e + w, n + h], [e, n + h]]);
            }
        }
        // the one at (0..30, -10..10) m, well inside the parcel
        let missing = 3 * 5 + 2;
        let holed: Vec<_> = all
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != missing)
            .map(|(_, q)| *q)
            .collect();
        let sim = |footprints| CloudSource::Simulated {
            density_per_m2: 30.0,
            footprints,
            seed: 1,
        };
        let full = build_map_phase(&s, &sim(all), true).unwrap();
        let hole = build_map_phase(&s, &sim(holed), false).unwrap();
        assert_eq!(full.figures["cloud_footprints"], 30.0);
        let names: Vec<&str> = full.plots.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, [MAP_ROWS_SVG, MAP_GRID_SVG]);
        assert!(full.plots.iter().all(|(_, svg)| svg.starts_with("<svg")));
        assert!(hole.plots.is_empty());
        assert!(
            full.figures["uncovered_fraction"] < 0.005,
            "{:?}",
            full.figures
        );
        assert!(
            hole.figures["uncovered_fraction"] > 0.04,
            "{}",
            hole.figures["uncovered_fraction"]
        );
        assert!(hole.figures["input_points"] < full.figures["input_points"]);
        assert!(
            hole.warnings.iter().any(|w| w.contains("survey holes")),
            "{:?}",
            hole.warnings
        );
        // the rows run through the hole: they are still found, and said to cross it
        assert_eq!(hole.figures["rows_detected"], 16.0);
        assert!(hole.figures["rows_through_holes"] >= 1.0);
        // unusable footprints (zeros from an image that missed the ground) are left out
        let zeros = figures_of(&sim(vec![[[0.0; 2]; 4]]));
        assert_eq!(zeros["cloud_footprints"], 0.0);
        assert_eq!(zeros["rows_detected"], 16.0);
    }

    #[test]
    fn a_users_cloud_file_is_mapped_without_ground_truth_figures() {
        let barolo = Scenario::barolo();
        let sim = SimConfig {
            density_per_m2: 20.0,
            seed: 2,
            ..Default::default()
        };
        let cloud = simulate_cloud(&barolo, &[], &sim).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mine.xyz");
        let mut text = String::new();
        for w in (0..cloud.len()).filter_map(|i| cloud.world(i)) {
            text.push_str(&format!("{:.3} {:.3} {:.3}\n", w[0], w[1], w[2]));
        }
        std::fs::write(&path, text).unwrap();
        let spec = vigna_domain::ScenarioSpec::for_field(
            "mine",
            barolo.spec.origin,
            barolo.spec.boundary.clone(),
            None,
        )
        .unwrap();
        let field = Scenario::build(spec).unwrap();
        let built = build_map_phase(&field, &CloudSource::File(path.clone()), false).unwrap();
        assert_eq!(built.figures["rows_detected"], 16.0);
        assert!(!built.figures.contains_key("rows_truth"));
        assert!(!built.figures.contains_key("centerline_rms_m"));
        // a file that is not there fails the phase with its name
        let gone = dir.path().join("gone.las");
        let e = build_map_phase(&field, &CloudSource::File(gone), false)
            .err()
            .unwrap();
        assert!(e.contains("gone.las") && !e.contains('\n'), "{e}");
    }
}
