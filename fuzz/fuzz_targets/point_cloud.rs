//! The PLY and XYZ/CSV stream readers on arbitrary bytes, within small limits (the first byte
//! picks the reader).
#![no_main]

use std::io::Cursor;

use libfuzzer_sys::fuzz_target;
use vigna_mapping::readers::{ReadLimits, read_ply_with, read_text_with};

const LIMITS: ReadLimits = ReadLimits {
    max_file_bytes: 1 << 20,
    max_points: 100_000,
    max_line_bytes: 4096,
    max_header_bytes: 64 << 10,
};

fuzz_target!(|data: &[u8]| {
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let _ = if pick % 2 == 0 {
        read_ply_with(Cursor::new(rest), "fuzz.ply", &LIMITS)
    } else {
        read_text_with(Cursor::new(rest), "fuzz.xyz", &LIMITS)
    };
});
