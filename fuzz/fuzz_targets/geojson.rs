//! The GeoJSON boundary reader.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vigna_survey::geojson_boundary::{boundary_from_geojson, polygons_from_geojson};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = polygons_from_geojson(&text);
    let _ = boundary_from_geojson(&text);
});
