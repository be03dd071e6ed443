//! Hostile input for the codec: `decode::<T>` of every wire message type is fed arbitrary bytes
//! and mutations of the golden encodings (`src/golden.rs`, read at build time so that a new
//! golden sample is fuzzed as soon as it exists). Decoding must return `Ok` or `Err`, never panic,
//! and never allocate much more than the payload it was given.
//!
//! Why postcard cannot be made to allocate a huge `Vec` from a tiny length prefix: postcard's
//! sequence access reports the declared length as serde's size hint only when that many bytes are
//! left in the input (each element takes at least one byte), and serde caps any preallocation at
//! 1 MiB (`size_hint::cautious`). Strings are borrowed from the input and copied only once their
//! bytes are known to be there. The allocation checks below pin that down, so a serde or postcard
//! upgrade that loses it fails here.
//!
//! Longer runs: `PROPTEST_CASES=100000 cargo test --release -p vigna-wire --test hostile`, or
//! the cargo-fuzz targets in `fuzz/` (see its README).

// The counting allocator needs `unsafe impl GlobalAlloc`; it only forwards to `System`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use vigna_wire::messages::{
    AgentEvent, AgentStatus, EventAck, FleetStatus, MapResource, MissionStatus, TaskAssignment,
};
use vigna_wire::{CodecError, WIRE_VERSION, WireMessage, decode, encode};

// ------------------------------------------------------------------ allocation accounting

/// Counts, for the current thread only, the largest single allocation and the peak of bytes
/// allocated and not yet freed since the last [`reset`]. Tests run on several threads at once;
/// thread-local counters keep them apart.
struct Counting;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

fn note_alloc(size: usize) {
    let _ = LARGEST.try_with(|c| c.set(c.get().max(size)));
    let _ = LIVE.try_with(|live| {
        let now = live.get() + size as isize;
        live.set(now);
        let _ = PEAK.try_with(|p| p.set(p.get().max(now)));
    });
}

fn note_free(size: usize) {
    let _ = LIVE.try_with(|live| live.set(live.get() - size as isize));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_alloc(layout.size());
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_alloc(layout.size());
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note_free(layout.size());
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_free(layout.size());
        note_alloc(new_size);
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// What one decode allocated at most: (largest single allocation, peak live bytes).
fn measured<R>(f: impl FnOnce() -> R) -> (R, usize, usize) {
    LARGEST.with(|c| c.set(0));
    LIVE.with(|c| c.set(0));
    PEAK.with(|c| c.set(0));
    let r = f();
    let largest = LARGEST.with(Cell::get);
    let peak = PEAK.with(Cell::get).max(0) as usize;
    (r, largest, peak)
}

/// The allocation budget for decoding `len` bytes: serde's 1 MiB preallocation cap plus a
/// constant factor of the input (a decoded value is bigger than its encoding: a one-byte enum
/// becomes a word, a one-byte empty `Vec` three words).
fn budget(len: usize) -> usize {
    (1 << 20) + 256 * len
}

#[test]
fn the_counter_sees_a_big_allocation() {
    let (v, largest, peak) = measured(|| Vec::<u8>::with_capacity(3 << 20));
    assert!(largest >= 3 << 20 && peak >= 3 << 20, "{largest} {peak}");
    assert!(
        largest > budget(16),
        "the budget for a tiny payload is below 3 MiB"
    );
    drop(v);
}

// ------------------------------------------------------------------ the message types

/// The message types covered here, by type name as written in `messages.rs`.
const COVERED: [&str; 7] = [
    "AgentStatus",
    "AgentEvent",
    "EventAck",
    "TaskAssignment",
    "MissionStatus",
    "FleetStatus",
    "MapResource",
];

/// Decodes `bytes` as every message type, checking each result; returns how many decoded.
fn decode_all(bytes: &[u8]) -> Result<usize, TestCaseError> {
    fn one<T: WireMessage>(bytes: &[u8]) -> Result<bool, TestCaseError> {
        let (r, largest, peak) = measured(|| decode::<T>(bytes));
        let limit = budget(bytes.len());
        prop_assert!(
            largest <= limit && peak <= limit,
            "{}: decoding {} bytes allocated {largest} bytes at once, {peak} in all (budget {limit})",
            T::NAME,
            bytes.len()
        );
        match r {
            Ok(msg) => {
                // Whatever decodes re-encodes within the limit (the canonical form may differ:
                // a non-minimal varint reads but is written minimally).
                let again = encode(&msg);
                prop_assert!(again.is_ok(), "{}: decoded but cannot re-encode", T::NAME);
                Ok(true)
            }
            Err(e) => {
                let text = e.to_string();
                prop_assert!(
                    text.starts_with(T::NAME) && !text.contains('\n'),
                    "error does not name {} on one line: {text}",
                    T::NAME
                );
                if let CodecError::TooLarge { max, .. } = e {
                    prop_assert_eq!(max, T::MAX_BYTES);
                    prop_assert!(text.contains(&T::MAX_BYTES.to_string()));
                }
                Ok(false)
            }
        }
    }
    let mut ok = 0;
    ok += usize::from(one::<AgentStatus>(bytes)?);
    ok += usize::from(one::<AgentEvent>(bytes)?);
    ok += usize::from(one::<EventAck>(bytes)?);
    ok += usize::from(one::<TaskAssignment>(bytes)?);
    ok += usize::from(one::<MissionStatus>(bytes)?);
    ok += usize::from(one::<FleetStatus>(bytes)?);
    ok += usize::from(one::<MapResource>(bytes)?);
    Ok(ok)
}

#[test]
fn every_wire_message_type_is_covered() {
    let src = include_str!("../src/messages.rs");
    for line in src.lines() {
        if let Some(rest) = line.trim().strip_prefix("impl WireMessage for ") {
            let name = rest.trim_end_matches(|c: char| c == '{' || c.is_whitespace());
            assert!(
                COVERED.contains(&name),
                "{name} is a WireMessage but tests/hostile.rs does not fuzz it: add it to \
                 COVERED and to decode_all"
            );
        }
    }
}

// ------------------------------------------------------------------ seeds

/// The golden encodings of `src/golden.rs` (`const GOLDEN_*: &str = "hex";`).
fn goldens() -> Vec<Vec<u8>> {
    let src = include_str!("../src/golden.rs");
    let out: Vec<Vec<u8>> = src
        .lines()
        .filter(|l| l.starts_with("const GOLDEN_"))
        .filter_map(|l| l.split('"').nth(1))
        .map(|h| hex::decode(h).expect("golden bytes are hex"))
        .collect();
    assert!(out.len() >= 6, "found only {} golden samples", out.len());
    out
}

#[test]
fn golden_seeds_decode_as_their_own_type() {
    // The seeds are valid messages: the mutations below start from real layouts.
    let seeds = goldens();
    for s in &seeds {
        assert!(
            decode_all(s).expect("checks hold") >= 1,
            "{}",
            hex::encode(s)
        );
    }
}

/// One edit of a byte string.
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
    Insert {
        at: usize,
        value: u8,
    },
    Remove {
        at: usize,
    },
    Truncate {
        at: usize,
    },
    /// A long varint (a huge length or count) written over the bytes at `at`.
    BigVarint {
        at: usize,
        len: u8,
    },
    Extend(Vec<u8>),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 0u8..8).prop_map(|(at, bit)| Edit::Flip { at, bit }),
        (any::<usize>(), any::<u8>()).prop_map(|(at, value)| Edit::Set { at, value }),
        (any::<usize>(), any::<u8>()).prop_map(|(at, value)| Edit::Insert { at, value }),
        any::<usize>().prop_map(|at| Edit::Remove { at }),
        any::<usize>().prop_map(|at| Edit::Truncate { at }),
        (any::<usize>(), 1u8..11).prop_map(|(at, len)| Edit::BigVarint { at, len }),
        proptest::collection::vec(any::<u8>(), 1..64).prop_map(Edit::Extend),
    ]
}

fn apply(bytes: &mut Vec<u8>, e: &Edit) {
    let n = bytes.len();
    let pos = |at: usize, span: usize| if span == 0 { 0 } else { at % span };
    match e {
        Edit::Flip { at, bit } if n > 0 => bytes[pos(*at, n)] ^= 1 << bit,
        Edit::Set { at, value } if n > 0 => bytes[pos(*at, n)] = *value,
        Edit::Insert { at, value } => bytes.insert(pos(*at, n + 1), *value),
        Edit::Remove { at } if n > 0 => {
            bytes.remove(pos(*at, n));
        }
        Edit::Truncate { at } => bytes.truncate(pos(*at, n + 1)),
        Edit::BigVarint { at, len } => {
            let start = pos(*at, n + 1);
            let mut v = vec![0xff; usize::from(*len) - 1];
            v.push(0x0f);
            let end = (start + v.len()).min(n);
            bytes.splice(start..end, v);
        }
        Edit::Extend(tail) => bytes.extend_from_slice(tail),
        _ => {}
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 2000,
        // Integration tests have no lib.rs beside them: keep failures next to this file.
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource("proptest-regressions"))),
        ..ProptestConfig::default()
    })]

    /// Arbitrary bytes behind the right version byte (so decoding gets past the first check)
    /// and with any first byte.
    #[test]
    fn arbitrary_bytes_never_panic(body in proptest::collection::vec(any::<u8>(), 0..2048), versioned in any::<bool>()) {
        let mut bytes = body;
        if versioned {
            bytes.insert(0, WIRE_VERSION);
        }
        decode_all(&bytes)?;
    }

    /// The golden encodings, edited one to eight times.
    #[test]
    fn mutated_golden_encodings_never_panic(seed in any::<prop::sample::Index>(), edits in proptest::collection::vec(edit(), 1..8)) {
        let seeds = goldens();
        let mut bytes = seeds[seed.index(seeds.len())].clone();
        for e in &edits {
            apply(&mut bytes, e);
        }
        decode_all(&bytes)?;
    }
}

// ------------------------------------------------------------------ crafted cases

/// A version byte then a varint of `v`.
fn varint_after_version(v: u64) -> Vec<u8> {
    let mut out = vec![WIRE_VERSION];
    let mut v = v;
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return out;
        }
        out.push(b | 0x80);
    }
}

#[test]
fn huge_length_prefixes_allocate_nothing_big() {
    // A string or sequence length of 2^63 at the start of each message (the first field of
    // every type is a string or a struct starting with one), then a few bytes.
    for declared in [u64::from(u32::MAX), 1 << 40, u64::MAX >> 1, u64::MAX] {
        let mut bytes = varint_after_version(declared);
        bytes.extend_from_slice(&[0x61; 16]);
        decode_all(&bytes).expect("checks hold");
    }
    // A map whose `boundary` declares 2^40 vertices with only 64 bytes behind it: the map starts
    // with its hash string (64 hex chars), then version, source, origin (3 f64) and boundary.
    let mut map = vec![WIRE_VERSION, 64];
    map.extend_from_slice(&[b'a'; 64]);
    map.extend_from_slice(&[1, 0]);
    map.extend_from_slice(&[0; 24]);
    map.extend_from_slice(&varint_after_version(1 << 40)[1..]);
    map.extend_from_slice(&[0; 64]);
    let (r, largest, peak) = measured(|| decode::<MapResource>(&map));
    assert!(r.is_err());
    assert!(largest < 4096 && peak < 8192, "{largest} {peak}");
}

#[test]
fn a_full_size_payload_of_sequence_headers_stays_within_budget() {
    // The worst shape for preallocation: every length prefix backed by exactly enough bytes.
    // A `TaskAssignment` (up to 1 MiB) whose route claims as many tasks as there are bytes left.
    let max = TaskAssignment::MAX_BYTES;
    let mut bytes = vec![WIRE_VERSION, 1, b'a', 0];
    let left = (max - bytes.len() - 3) as u64;
    bytes.extend_from_slice(&varint_after_version(left)[1..]);
    bytes.resize(max, 0);
    let (r, largest, peak) = measured(|| decode::<TaskAssignment>(&bytes));
    assert!(r.is_err());
    let limit = budget(bytes.len());
    assert!(
        largest <= limit && peak <= limit,
        "{largest} {peak} {limit}"
    );
    // One byte more is refused before postcard sees it, naming the limit.
    bytes.push(0);
    let e = decode::<TaskAssignment>(&bytes).unwrap_err();
    assert!(
        matches!(e, CodecError::TooLarge { max: m, .. } if m == max),
        "{e}"
    );
    assert!(e.to_string().contains(&max.to_string()), "{e}");
}
