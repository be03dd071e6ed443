//! The TOML configs: the fleet file (`FleetConfig::parse`) and the scenario file
//! (`ScenarioSpec::from_toml` then `Scenario::build`).
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use vigna_coordinator::config::FleetConfig;
use vigna_domain::{Scenario, ScenarioSpec};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = FleetConfig::parse(&text, "fuzz.toml", Path::new("."));
    if let Ok(spec) = ScenarioSpec::from_toml(&text) {
        let _ = Scenario::build(spec);
    }
});
