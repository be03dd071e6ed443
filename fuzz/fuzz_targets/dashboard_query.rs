//! The dashboard's query-string and `--http` parsers.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vigna_dashboard::query::{map_view, no_params, parse_http_flag};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = map_view(Some(&text));
    let _ = no_params("/api/status", Some(&text));
    let _ = parse_http_flag(&text);
});
