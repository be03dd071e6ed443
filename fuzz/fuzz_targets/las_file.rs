//! LAS and LAZ through `read_cloud_with` (the las crate needs a file): the input is written to a
//! temporary file named `.las` and read within small limits. Seed with the samples in
//! `coordinator/mapping/data/pointclouds`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vigna_mapping::readers::{ReadLimits, read_cloud_with};

const LIMITS: ReadLimits = ReadLimits {
    max_file_bytes: 1 << 20,
    max_points: 100_000,
    max_line_bytes: 4096,
    max_header_bytes: 64 << 10,
};

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("vigna-fuzz-{}.las", std::process::id()));
    if std::fs::write(&path, data).is_ok() {
        let _ = read_cloud_with(&path, &LIMITS);
    }
});
