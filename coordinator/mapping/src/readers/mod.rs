//! Point cloud readers: PLY (ASCII, binary little and big endian), LAS and LAZ (through the
//! `las` crate with its `laz` feature), and XYZ / CSV text.
//!
//! Every reader streams: PLY binary vertex data is decoded in chunks of 64 Ki records, LAS/LAZ in
//! chunks of 64 Ki points, text line by line; only the cloud itself (12 bytes per point) is kept.
//! The PLY reader is written here: the only Rust PLY crate (`ply-rs`) has not been released since
//! 2020, is not in this workspace, and builds a `HashMap` per vertex, which costs about 20 times the
//! cloud's own size in memory.
//!
//! Errors name the file and the problem: unknown or mislabelled format, bad header, truncated
//! data, unparsable values, NaN or infinite coordinates, an empty cloud, a LAS header whose point
//! count disagrees with the points read, and anything past the [`ReadLimits`]: a file larger than
//! `max_file_bytes`, more points than `max_points` (declared or read), a text line or PLY header
//! longer than its limit. Headers are checked before anything is allocated from them.

use std::fs::File;
use std::io::{self, BufRead, BufReader, Read};
use std::path::Path;

use serde::Serialize;

use crate::cloud::PointCloud;

mod las;
mod ply;
#[cfg(test)]
mod tests;
mod text;

pub use las::{read_las, read_las_with};
pub use ply::{read_ply, read_ply_with};
pub use text::{read_text, read_text_with};

/// The file formats the readers know.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum CloudFormat {
    PlyAscii,
    PlyBinaryLittleEndian,
    PlyBinaryBigEndian,
    Las,
    Laz,
    Text,
}

/// What went wrong, without the file name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadProblem {
    #[error("cannot read: {0}")]
    Io(String),
    #[error(
        "unknown point cloud format (extension {0:?}; expected .ply, .las, .laz, .xyz, .csv, .txt or .pts)"
    )]
    UnknownFormat(String),
    #[error("mislabelled: the extension says {label} but the content is {found}")]
    Mislabelled {
        label: &'static str,
        found: &'static str,
    },
    #[error("bad PLY header, line {line}: {msg}")]
    BadHeader { line: usize, msg: String },
    #[error("truncated: {expected} points declared, only {got} present")]
    Truncated { expected: u64, got: u64 },
    #[error("line {line}: {msg}")]
    Parse { line: usize, msg: String },
    #[error("point {index}: coordinate is NaN or infinite")]
    NonFinite { index: u64 },
    #[error("the cloud has no points")]
    Empty,
    #[error("no {0} coordinate column")]
    NoCoordinate(&'static str),
    #[error("LAS/LAZ: {0}")]
    Las(String),
    #[error("LAS header declares {header} points but {read} were read")]
    CountMismatch { header: u64, read: u64 },
    #[error("file of {len} bytes is over the {max}-byte limit (ReadLimits::max_file_bytes)")]
    FileTooLarge { len: u64, max: u64 },
    #[error("{count} points is over the {max}-point limit (ReadLimits::max_points)")]
    TooManyPoints { count: u64, max: u64 },
    #[error("line {line} is longer than the {max}-byte limit (ReadLimits::max_line_bytes)")]
    LineTooLong { line: usize, max: usize },
}

/// What the readers accept at most. Past a limit a reader stops with an error naming it, before
/// allocating anything the limit would not allow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    /// The largest file `read_cloud` opens.
    pub max_file_bytes: u64,
    /// The most points a cloud may have, declared by a header or read from text: 12 bytes of
    /// memory each.
    pub max_points: u64,
    /// The longest line of a text cloud or of an ASCII PLY body.
    pub max_line_bytes: usize,
    /// The longest PLY header, all lines together (each line is also at most 4096 bytes).
    pub max_header_bytes: usize,
}

impl ReadLimits {
    /// 16 GiB files, 250 million points (3 GB in memory), 64 KiB lines, 1 MiB PLY headers.
    pub const DEFAULT: ReadLimits = ReadLimits {
        max_file_bytes: 16 << 30,
        max_points: 250_000_000,
        max_line_bytes: 64 << 10,
        max_header_bytes: 1 << 20,
    };
}

impl Default for ReadLimits {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A reader error: the file and the problem, displayed on one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {problem}")]
pub struct ReadError {
    pub file: String,
    pub problem: ReadProblem,
}

fn err(file: &str, problem: ReadProblem) -> ReadError {
    ReadError {
        file: file.to_string(),
        problem,
    }
}

/// A cloud read from a file, with what the file declared.
#[derive(Debug, Clone)]
pub struct ReadOutcome {
    pub cloud: PointCloud,
    pub format: CloudFormat,
    /// The point count the header declared (PLY, LAS/LAZ); `None` for text.
    pub declared_points: Option<u64>,
    /// Things worth telling the user that are not errors (for example a PLY without `z`).
    pub warnings: Vec<String>,
}

const CHUNK: usize = 65_536;

/// Reads any supported file, choosing the reader by extension and checking it against the
/// file's first bytes (`LASF`, `ply`), within the default [`ReadLimits`].
pub fn read_cloud(path: &Path) -> Result<ReadOutcome, ReadError> {
    read_cloud_with(path, &ReadLimits::DEFAULT)
}

/// [`read_cloud`] within `limits`.
pub fn read_cloud_with(path: &Path, limits: &ReadLimits) -> Result<ReadOutcome, ReadError> {
    let name = path.display().to_string();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let io_err = |e: io::Error| err(&name, ReadProblem::Io(e.to_string()));
    let mut magic = [0u8; 4];
    let (got, file_len) = {
        let mut f = File::open(path).map_err(io_err)?;
        let len = f.metadata().map_err(io_err)?.len();
        (read_up_to(&mut f, &mut magic).map_err(io_err)?, len)
    };
    if file_len > limits.max_file_bytes {
        return Err(err(
            &name,
            ReadProblem::FileTooLarge {
                len: file_len,
                max: limits.max_file_bytes,
            },
        ));
    }
    let sniffed = if got == 4 && &magic == b"LASF" {
        Some("LAS/LAZ")
    } else if got >= 3 && &magic[..3] == b"ply" {
        Some("PLY")
    } else {
        None
    };
    let label = match ext.as_str() {
        "ply" => "PLY",
        "las" | "laz" => "LAS/LAZ",
        "xyz" | "csv" | "txt" | "pts" => "text",
        _ => return Err(err(&name, ReadProblem::UnknownFormat(ext))),
    };
    match (label, sniffed) {
        ("PLY", Some("PLY")) | ("LAS/LAZ", Some("LAS/LAZ")) | ("text", None) => {}
        (_, found) => {
            if got == 0 {
                return Err(err(&name, ReadProblem::Empty));
            }
            return Err(err(
                &name,
                ReadProblem::Mislabelled {
                    label,
                    found: found.unwrap_or("not PLY or LAS"),
                },
            ));
        }
    }
    match label {
        "LAS/LAZ" => read_las_with(path, limits),
        _ => {
            let f = File::open(path).map_err(io_err)?;
            let r = BufReader::with_capacity(1 << 20, f);
            if label == "PLY" {
                ply::read_ply_sized(r, &name, limits, Some(file_len))
            } else {
                read_text_with(r, &name, limits)
            }
        }
    }
}

/// Reads one line, through its `\n`, into `buf` (cleared first), reading at most `max + 1`
/// bytes: `Ok(None)` at the end of the input, `Err(None)` for a line longer than `max`.
fn read_line_limited<R: BufRead>(
    r: &mut R,
    buf: &mut Vec<u8>,
    max: usize,
) -> Result<Option<usize>, Option<io::Error>> {
    buf.clear();
    let n = r
        .by_ref()
        .take(max as u64 + 1)
        .read_until(b'\n', buf)
        .map_err(Some)?;
    if n == 0 {
        return Ok(None);
    }
    let content = buf.strip_suffix(b"\n").unwrap_or(buf);
    let content = content.strip_suffix(b"\r").unwrap_or(content);
    if content.len() > max || (n > max && !buf.ends_with(b"\n")) {
        return Err(None);
    }
    Ok(Some(n))
}

fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

fn finite(p: [f64; 3]) -> bool {
    p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
}

/// An offset close to the first point, so that `f32` local coordinates stay precise.
fn offset_for(p: [f64; 3]) -> [f64; 3] {
    p.map(|v| v.round())
}

/// Appends a point to the cloud, started at the first point with room for `reserve`; a
/// non-finite point is an error naming its index `i`.
fn push_checked(
    c: &mut Option<PointCloud>,
    p: [f64; 3],
    i: u64,
    name: &str,
    reserve: usize,
) -> Result<(), ReadError> {
    if !finite(p) {
        return Err(err(name, ReadProblem::NonFinite { index: i }));
    }
    c.get_or_insert_with(|| PointCloud::with_capacity(offset_for(p), reserve))
        .push(p);
    Ok(())
}
