//! Hostile input for the point cloud readers: arbitrary bytes and mutations of the real sample
//! files in `data/pointclouds` (PLY ASCII and binary, LAS 1.2 and 1.4, LAZ, XYZ, CSV), through
//! `read_cloud_with` (extension sniffing, file size) and the stream readers. Every read must
//! return `Ok` or an `Err` whose text names the file on one line, never panic or hang, and stay
//! within small [`ReadLimits`] so that a header declaring billions of points is refused rather
//! than allocated.
//!
//! Longer runs: `PROPTEST_CASES=20000 cargo test --release -p vigna-mapping --test hostile`, or
//! the cargo-fuzz targets in `fuzz/` (see its README).

use std::io::Cursor;
use std::path::{Path, PathBuf};

use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use vigna_mapping::readers::{
    ReadError, ReadLimits, ReadProblem, read_cloud_with, read_ply_with, read_text_with,
};

/// Small limits, so that what would be refused with the defaults is refused here at small sizes.
const LIMITS: ReadLimits = ReadLimits {
    max_file_bytes: 1 << 20,
    max_points: 5_000,
    max_line_bytes: 4096,
    max_header_bytes: 16 << 10,
};

fn data(f: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data/pointclouds")
        .join(f)
}

fn sample(f: &str) -> Vec<u8> {
    std::fs::read(data(f)).unwrap_or_else(|e| panic!("{f}: {e}"))
}

/// A file of the test's own, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str, bytes: &[u8]) -> Self {
        use std::sync::atomic::{AtomicU64, Ordering};
        static N: AtomicU64 = AtomicU64::new(0);
        let dir =
            std::env::temp_dir().join(format!("vigna-mapping-hostile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let p = dir.join(format!("{}-{name}", N.fetch_add(1, Ordering::Relaxed)));
        std::fs::write(&p, bytes).expect("temp file");
        Scratch(p)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The checks every failed read must pass: the file named, one line, a limit named when one
/// was hit.
fn check_error(e: &ReadError, name: &str) -> Result<(), TestCaseError> {
    let text = e.to_string();
    prop_assert!(text.starts_with(name), "error does not name {name}: {text}");
    prop_assert!(!text.contains('\n'), "error is not one line: {text:?}");
    match &e.problem {
        ReadProblem::TooManyPoints { max, .. } => prop_assert_eq!(*max, LIMITS.max_points),
        ReadProblem::FileTooLarge { max, .. } => prop_assert_eq!(*max, LIMITS.max_file_bytes),
        ReadProblem::LineTooLong { max, .. } => prop_assert_eq!(*max, LIMITS.max_line_bytes),
        _ => {}
    }
    Ok(())
}

fn check_read(
    r: Result<vigna_mapping::readers::ReadOutcome, ReadError>,
    name: &str,
) -> Result<(), TestCaseError> {
    match r {
        Ok(o) => {
            prop_assert!(!o.cloud.is_empty());
            prop_assert!(o.cloud.len() as u64 <= LIMITS.max_points);
            Ok(())
        }
        Err(e) => check_error(&e, name),
    }
}

/// Reads `bytes` as a file named `name` (the extension picks the reader).
fn read_file(name: &str, bytes: &[u8]) -> Result<(), TestCaseError> {
    let f = Scratch::new(name, bytes);
    let shown = f.0.display().to_string();
    check_read(read_cloud_with(&f.0, &LIMITS), &shown)
}

/// One edit of a byte string (see also the wire crate's hostile tests).
#[derive(Debug, Clone)]
enum Edit {
    Flip {
        at: usize,
        bit: u8,
    },
    Set {
        at: usize,
        value: u8,
    },
    /// A little-endian u32 or u64 written over bytes (counts, offsets, lengths in LAS headers).
    Word {
        at: usize,
        value: u64,
        wide: bool,
    },
    Insert {
        at: usize,
        bytes: Vec<u8>,
    },
    Remove {
        at: usize,
        len: usize,
    },
    Truncate {
        at: usize,
    },
}

fn edit() -> impl Strategy<Value = Edit> {
    let interesting = prop_oneof![
        Just(0u64),
        Just(1),
        Just(u64::from(u32::MAX)),
        Just(u64::MAX),
        Just(1 << 40),
        any::<u64>(),
    ];
    prop_oneof![
        (any::<usize>(), 0u8..8).prop_map(|(at, bit)| Edit::Flip { at, bit }),
        (any::<usize>(), any::<u8>()).prop_map(|(at, value)| Edit::Set { at, value }),
        (any::<usize>(), interesting, any::<bool>()).prop_map(|(at, value, wide)| Edit::Word {
            at,
            value,
            wide
        }),
        (
            any::<usize>(),
            proptest::collection::vec(any::<u8>(), 1..32)
        )
            .prop_map(|(at, bytes)| Edit::Insert { at, bytes }),
        (any::<usize>(), 1usize..64).prop_map(|(at, len)| Edit::Remove { at, len }),
        any::<usize>().prop_map(|at| Edit::Truncate { at }),
    ]
}

/// Edits concentrate on the first `focus` bytes (the header) three times out of four.
fn apply(bytes: &mut Vec<u8>, e: &Edit, focus: usize) {
    let n = bytes.len();
    let pos = |at: usize, span: usize| {
        let span = if !at.is_multiple_of(4) {
            span.min(focus)
        } else {
            span
        };
        if span == 0 { 0 } else { (at / 4) % span }
    };
    match e {
        Edit::Flip { at, bit } if n > 0 => bytes[pos(*at, n)] ^= 1 << bit,
        Edit::Set { at, value } if n > 0 => bytes[pos(*at, n)] = *value,
        Edit::Word { at, value, wide } => {
            let w = if *wide { 8 } else { 4 };
            if n >= w {
                let p = pos(*at, n - w + 1);
                bytes[p..p + w].copy_from_slice(&value.to_le_bytes()[..w]);
            }
        }
        Edit::Insert { at, bytes: b } => {
            let p = pos(*at, n + 1);
            bytes.splice(p..p, b.iter().copied());
        }
        Edit::Remove { at, len } if n > 0 => {
            let p = pos(*at, n);
            bytes.drain(p..(p + len).min(n));
        }
        Edit::Truncate { at } => bytes.truncate(pos(*at, n + 1)),
        _ => {}
    }
}

/// Text edits: whole tokens that tend to matter to the PLY and text readers.
fn text_token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("element vertex 18446744073709551615\n".to_string()),
        Just("element face 18446744073709551615\n".to_string()),
        Just("element vertex 4294967296\n".to_string()),
        Just("property list uchar int vertex_indices\n".to_string()),
        Just("property double x\n".to_string()),
        Just("format binary_little_endian 1.0\n".to_string()),
        Just("format binary_big_endian 1.0\n".to_string()),
        Just("end_header\n".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-1e308".to_string()),
        Just("255".to_string()),
        Just("\n".to_string()),
        Just(",".to_string()),
        Just("x,y,z\n".to_string()),
        "\\PC{0,12}",
    ]
}

fn splice_text(base: &str, at: usize, token: &str) -> Vec<u8> {
    let mut b = base.as_bytes().to_vec();
    let p = if b.is_empty() { 0 } else { at % (b.len() + 1) };
    b.splice(p..p, token.bytes());
    b
}

const SAMPLES: [&str; 8] = [
    "simple.las",
    "simple.laz",
    "test1_4.las",
    "simple_las.xyz",
    "simple_las.csv",
    "simple_text.ply",
    "sized_dims.ply",
    "text_extradim.ply",
];

#[test]
fn the_samples_read_within_the_test_limits_or_name_the_limit() {
    for f in SAMPLES {
        let name = data(f).display().to_string();
        check_read(read_cloud_with(&data(f), &LIMITS), &name).expect("checks hold");
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 600,
        // Integration tests have no lib.rs beside them: keep failures next to this file.
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource("proptest-regressions"))),
        ..ProptestConfig::default()
    })]

    /// Arbitrary bytes under every extension, with and without each format's magic.
    #[test]
    fn arbitrary_bytes_never_panic(
        body in proptest::collection::vec(any::<u8>(), 0..1024),
        ext in prop::sample::select(vec!["ply", "las", "laz", "xyz", "csv", "txt"]),
        magic in prop::sample::select(vec!["", "ply\n", "LASF", "ply\nformat ascii 1.0\n", "ply\nformat binary_little_endian 1.0\n"]),
    ) {
        let mut bytes = magic.as_bytes().to_vec();
        bytes.extend_from_slice(&body);
        read_file(&format!("any.{ext}"), &bytes)?;
    }

    /// The real samples, edited one to six times, mostly in their headers.
    #[test]
    fn mutated_samples_never_panic(
        which in 0..SAMPLES.len(),
        edits in proptest::collection::vec(edit(), 1..6),
    ) {
        let f = SAMPLES[which];
        let mut bytes = sample(f);
        // LAS: the public header block and VLRs; text and PLY: the first lines.
        let focus = if f.ends_with(".las") || f.ends_with(".laz") { 400 } else { 200 };
        for e in &edits {
            apply(&mut bytes, e, focus);
        }
        read_file(f, &bytes)?;
    }

    /// The PLY and text samples with header and value tokens spliced in, through the stream
    /// readers.
    #[test]
    fn spliced_text_never_panics(
        which in 3..SAMPLES.len(),
        at in any::<usize>(),
        token in text_token(),
        more in proptest::collection::vec((any::<usize>(), text_token()), 0..3),
    ) {
        let f = SAMPLES[which];
        let base = String::from_utf8_lossy(&sample(f)).into_owned();
        let mut bytes = splice_text(&base, at, &token);
        for (a, t) in &more {
            let s = String::from_utf8_lossy(&bytes).into_owned();
            bytes = splice_text(&s, *a, t);
        }
        let r = if f.ends_with(".ply") {
            read_ply_with(Cursor::new(&bytes), "mem.ply", &LIMITS)
        } else {
            read_text_with(Cursor::new(&bytes), "mem.txt", &LIMITS)
        };
        check_read(r, if f.ends_with(".ply") { "mem.ply" } else { "mem.txt" })?;
    }

    /// Arbitrary strings through the stream readers.
    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,400}", ply in any::<bool>()) {
        if ply {
            let t = format!("ply\nformat ascii 1.0\n{text}");
            check_read(read_ply_with(Cursor::new(t.as_bytes()), "mem.ply", &LIMITS), "mem.ply")?;
        } else {
            check_read(read_text_with(Cursor::new(text.as_bytes()), "mem.xyz", &LIMITS), "mem.xyz")?;
        }
    }
}

// ------------------------------------------------------------------ crafted regression cases

fn problem_of(r: Result<vigna_mapping::readers::ReadOutcome, ReadError>) -> ReadProblem {
    match r {
        Ok(o) => panic!("read {} points, expected an error", o.cloud.len()),
        Err(e) => {
            assert!(!e.to_string().contains('\n'), "{e}");
            e.problem
        }
    }
}

fn ply(header: &str) -> Vec<u8> {
    format!("ply\n{header}end_header\n").into_bytes()
}

#[test]
fn a_huge_vertex_count_is_refused_before_reading() {
    for fmt in ["ascii", "binary_little_endian"] {
        let b = ply(&format!(
            "format {fmt} 1.0\nelement vertex 18446744073709551615\nproperty float x\nproperty float y\n"
        ));
        let p = problem_of(read_ply_with(Cursor::new(&b), "big.ply", &LIMITS));
        assert_eq!(
            p,
            ReadProblem::TooManyPoints {
                count: u64::MAX,
                max: LIMITS.max_points
            }
        );
        // With the default limits too (250 million points).
        let p = problem_of(read_ply_with(
            Cursor::new(&b),
            "big.ply",
            &ReadLimits::DEFAULT,
        ));
        assert!(matches!(p, ReadProblem::TooManyPoints { .. }), "{p}");
    }
}

#[test]
fn an_element_without_properties_and_a_huge_count_is_skipped_at_once() {
    // Was a hang: 2^64 records of no bytes each, skipped one at a time.
    for fmt in ["ascii", "binary_little_endian"] {
        let mut b = ply(&format!(
            "format {fmt} 1.0\nelement nothing 18446744073709551615\nelement vertex 1\nproperty uchar x\nproperty uchar y\nproperty uchar z\n"
        ));
        b.extend_from_slice(if fmt == "ascii" {
            b"1 2 3\n"
        } else {
            &[1, 2, 3]
        });
        let o = read_ply_with(Cursor::new(&b), "empty-element.ply", &LIMITS).expect("reads");
        assert_eq!(o.cloud.world(0), Some([1.0, 2.0, 3.0]));
    }
}

#[test]
fn thousands_of_properties_do_not_size_the_read_buffer() {
    // Was a 64 Ki-record buffer of the record's size: 1000 doubles made it 500 MiB, 100 000
    // (a 2 MB header) 50 GiB. The header limit (16 KiB here) refuses the biggest headers; the
    // chunk is at most 4 MiB for the rest.
    let mut h = String::from(
        "format binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n",
    );
    for k in 0..1000 {
        h.push_str(&format!("property double p{k}\n"));
    }
    let b = ply(&h);
    assert!(matches!(
        problem_of(read_ply_with(Cursor::new(&b), "wide.ply", &LIMITS)),
        ReadProblem::BadHeader { .. }
    ));
    let wide = ReadLimits {
        max_header_bytes: 1 << 20,
        ..LIMITS
    };
    assert_eq!(
        problem_of(read_ply_with(Cursor::new(&b), "wide.ply", &wide)),
        ReadProblem::Truncated {
            expected: 1,
            got: 0
        }
    );
}

#[test]
fn long_lines_are_refused_without_reading_them_whole() {
    let line = vec![b'1'; LIMITS.max_line_bytes + 10];
    assert_eq!(
        problem_of(read_text_with(Cursor::new(&line), "long.xyz", &LIMITS)),
        ReadProblem::LineTooLong {
            line: 1,
            max: LIMITS.max_line_bytes
        }
    );
    let mut b = ply("format ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n");
    b.extend_from_slice(&line);
    assert!(matches!(
        problem_of(read_ply_with(Cursor::new(&b), "long.ply", &LIMITS)),
        ReadProblem::LineTooLong { .. }
    ));
    let header = format!("ply\ncomment {}\n", "c".repeat(5000));
    assert!(matches!(
        problem_of(read_ply_with(
            Cursor::new(header.as_bytes()),
            "long-header.ply",
            &LIMITS
        )),
        ReadProblem::BadHeader { line: 2, .. }
    ));
}

#[test]
fn too_many_text_points_name_the_limit() {
    let text: String = (0..LIMITS.max_points + 1)
        .map(|i| format!("{i} 0 0\n"))
        .collect();
    assert_eq!(
        problem_of(read_text_with(
            Cursor::new(text.as_bytes()),
            "many.xyz",
            &LIMITS
        )),
        ReadProblem::TooManyPoints {
            count: LIMITS.max_points + 1,
            max: LIMITS.max_points
        }
    );
}

#[test]
fn files_over_the_size_limit_are_refused_unread() {
    let small = ReadLimits {
        max_file_bytes: 1000,
        ..LIMITS
    };
    for f in ["simple.las", "simple.laz", "simple_las.xyz"] {
        let e = read_cloud_with(&data(f), &small).unwrap_err();
        assert!(
            matches!(e.problem, ReadProblem::FileTooLarge { max: 1000, .. }),
            "{e}"
        );
        assert!(
            e.to_string().contains(f) && e.to_string().contains("1000-byte limit"),
            "{e}"
        );
    }
}

/// simple.las (LAS 1.2) with its point count set to `n`.
fn las_with_count(n: u32) -> Vec<u8> {
    let mut b = sample("simple.las");
    b[107..111].copy_from_slice(&n.to_le_bytes());
    b
}

#[test]
fn las_point_counts_over_the_limit_are_refused_before_the_las_crate_reads() {
    let f = Scratch::new("many.las", &las_with_count(4_000_000_000));
    let e = read_cloud_with(&f.0, &LIMITS).unwrap_err();
    assert_eq!(
        e.problem,
        ReadProblem::TooManyPoints {
            count: 4_000_000_000,
            max: LIMITS.max_points
        }
    );
}

#[test]
fn a_las_1_4_evlr_longer_than_the_file_is_refused() {
    // The las crate allocates an EVLR's declared u64 length at once: was an abort.
    let mut b = sample("test1_4.las");
    // LAS 1.4: start of the first EVLR (u64) at byte 235, their count (u32) at 243.
    let start = b.len() as u64;
    b[235..243].copy_from_slice(&start.to_le_bytes());
    b[243..247].copy_from_slice(&1u32.to_le_bytes());
    let mut evlr = vec![0u8; 60];
    evlr[20..28].copy_from_slice(&(1u64 << 60).to_le_bytes());
    b.extend_from_slice(&evlr);
    let f = Scratch::new("evlr.las", &b);
    let e = read_cloud_with(&f.0, &LIMITS).unwrap_err();
    assert!(
        matches!(&e.problem, ReadProblem::Las(m) if m.contains("EVLR")),
        "{e}"
    );
}

#[test]
fn a_laz_chunk_table_with_billions_of_entries_is_refused() {
    // laz reserves the chunk table's declared entry count at once: 2^32 - 1 entries of 16 bytes.
    let mut b = sample("simple.laz");
    let data_at = u32::from_le_bytes(b[96..100].try_into().expect("4 bytes")) as usize;
    let table = u64::from_le_bytes(b[data_at..data_at + 8].try_into().expect("8 bytes")) as usize;
    b[table + 4..table + 8].copy_from_slice(&u32::MAX.to_le_bytes());
    let f = Scratch::new("chunks.laz", &b);
    let e = read_cloud_with(&f.0, &LIMITS).unwrap_err();
    assert!(
        matches!(&e.problem, ReadProblem::Las(m) if m.contains("chunk table")),
        "{e}"
    );
}

#[test]
fn scratch_files_do_not_outlive_the_test() {
    let p: PathBuf;
    {
        let f = Scratch::new("x.xyz", b"1 2 3\n");
        p = f.0.clone();
        assert!(Path::new(&p).exists());
    }
    assert!(!p.exists());
}

#[test]
fn a_laszip_vlr_without_items_is_refused() {
    // Found by mutated_samples_never_panic: laz panics ("There should be at least one LazItem")
    // on a LASzip VLR whose item count is 0.
    let mut b = sample("simple.laz");
    let user_id = b
        .windows(14)
        .position(|w| w == b"laszip encoded")
        .expect("simple.laz has a LASzip VLR");
    let items = user_id - 2 + 54 + 32;
    b[items..items + 2].copy_from_slice(&0u16.to_le_bytes());
    let f = Scratch::new("no-items.laz", &b);
    let e = read_cloud_with(&f.0, &LIMITS).unwrap_err();
    assert!(
        matches!(&e.problem, ReadProblem::Las(m) if m.contains("LASzip VLR") && m.contains("0 items")),
        "{e}"
    );
}
