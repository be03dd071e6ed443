//! The map-build phase: a simulated photogrammetric cloud of the scenario (no survey captures
//! yet, so the whole parcel is covered) through the `vigna-mapping` pipeline, with its quality
//! figures against the scenario's ground truth. Pure apart from timing the build, which the
//! report needs (`build_s`); the runtime runs it on a blocking thread.

use std::collections::BTreeMap;

use vigna_domain::{Scenario, VineyardMap};
use vigna_mapping::{MapConfig, SimConfig, build_map, quality, simulate_cloud};

/// The built map (version 0: the caller numbers it) and its figures by name.
pub struct BuiltMap {
    pub map: VineyardMap,
    pub figures: BTreeMap<String, f64>,
}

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

pub fn build_from_simulated_cloud(
    scenario: &Scenario,
    density_per_m2: f64,
    seed: u64,
) -> Result<BuiltMap, String> {
    let sim = SimConfig {
        density_per_m2,
        seed,
        ..Default::default()
    };
    let cloud = simulate_cloud(scenario, &[], &sim).map_err(|e| format!("simulated cloud: {e}"))?;
    let cfg = MapConfig {
        origin: scenario.spec.origin,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let (map, fig) =
        build_map(&cloud, Some(&scenario.boundary), &cfg).map_err(|e| format!("map build: {e}"))?;
    let build_s = t0.elapsed().as_secs_f64();
    let q = quality(&map, &fig, scenario, build_s);
    let mut figures = BTreeMap::new();
    numbers(&q, &mut figures);
    figures.insert("density_per_m2".into(), density_per_m2);
    Ok(BuiltMap { map, figures })
}
