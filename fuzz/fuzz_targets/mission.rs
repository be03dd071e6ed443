//! QGC WPL 110 and `.plan` through `parse_mission` and each reader directly.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vigna_survey::mission::{parse_mission, parse_qgc_plan, parse_wpl};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = parse_mission(&text);
    let _ = parse_wpl(&text);
    let _ = parse_qgc_plan(&text);
});
