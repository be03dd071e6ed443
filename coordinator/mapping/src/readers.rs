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
                read_ply_sized(r, &name, limits, Some(file_len))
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

// ---------------------------------------------------------------- LAS / LAZ

/// Checks what the `las` and `laz` crates would allocate from before they see the file: the point
/// count against `limits`, the one extended VLR they read (its length is a `u64` they allocate
/// at once) and the LAZ chunk table's entry count against the file's size.
fn check_las_header(f: &mut File, file_len: u64, limits: &ReadLimits) -> Result<(), ReadProblem> {
    use std::io::{Seek, SeekFrom};
    let las_err = |e: las::Error| ReadProblem::Las(e.to_string());
    let io_err = |e: io::Error| ReadProblem::Io(e.to_string());
    let raw = las::raw::Header::read_from(&mut *f).map_err(las_err)?;
    let legacy = u64::from(raw.number_of_point_records);
    let count = raw
        .large_file
        .map_or(legacy, |l| legacy.max(l.number_of_point_records));
    if count > limits.max_points {
        return Err(ReadProblem::TooManyPoints {
            count,
            max: limits.max_points,
        });
    }
    let read_u64_at = |f: &mut File, at: u64| -> Result<u64, ReadProblem> {
        f.seek(SeekFrom::Start(at)).map_err(io_err)?;
        let mut b = [0u8; 8];
        f.read_exact(&mut b).map_err(io_err)?;
        Ok(u64::from_le_bytes(b))
    };
    if let Some(evlr) = raw.evlr {
        // An EVLR header is 60 bytes; its record length is the u64 at byte 20.
        let start = evlr.start_of_first_evlr;
        let len = match start.checked_add(60) {
            Some(end) if end <= file_len => read_u64_at(f, start + 20)?,
            _ => {
                return Err(ReadProblem::Las(format!(
                    "the first EVLR starts at byte {start}, past the end of the {file_len}-byte file"
                )));
            }
        };
        if len > file_len - start - 60 {
            return Err(ReadProblem::Las(format!(
                "the EVLR at byte {start} declares {len} bytes, more than the {file_len}-byte file holds"
            )));
        }
    }
    let compressed = raw.point_data_record_format & 0x80 != 0;
    if compressed {
        check_laszip_vlr(f, &raw, file_len)?;
    }
    let data = u64::from(raw.offset_to_point_data);
    if compressed && data.saturating_add(8) <= file_len {
        // LAZ: point data starts with the chunk table's offset; the table starts with a version
        // and its entry count, which `laz` reserves memory for.
        let table = read_u64_at(f, data)?;
        if table.checked_add(8).is_some_and(|end| end <= file_len) {
            let both = read_u64_at(f, table)?;
            let chunks = both >> 32;
            if chunks > file_len {
                return Err(ReadProblem::Las(format!(
                    "the LAZ chunk table declares {chunks} chunks in a {file_len}-byte file"
                )));
            }
        }
    }
    Ok(())
}

/// The LASzip VLR (user id `laszip encoded`, record 22204) of a LAZ file lists at least one item
/// and has room for the items it lists: `laz` panics on an empty list.
fn check_laszip_vlr(
    f: &mut File,
    raw: &las::raw::Header,
    file_len: u64,
) -> Result<(), ReadProblem> {
    use std::io::{Seek, SeekFrom};
    let io_err = |e: io::Error| ReadProblem::Io(e.to_string());
    let mut at = u64::from(raw.header_size);
    // VLR header: reserved u16, user id [u8; 16], record id u16, record length u16, description
    // [u8; 32]; the LASzip record's item count is the u16 at byte 32 of its data.
    for _ in 0..raw.number_of_variable_length_records.min(1024) {
        if at + 54 > file_len {
            break;
        }
        let mut h = [0u8; 54];
        f.seek(SeekFrom::Start(at)).map_err(io_err)?;
        f.read_exact(&mut h).map_err(io_err)?;
        let record_id = u16::from_le_bytes([h[18], h[19]]);
        let len = u64::from(u16::from_le_bytes([h[20], h[21]]));
        if h[2..18].starts_with(b"laszip encoded") && record_id == 22204 {
            if len < 34 || at + 54 + 34 > file_len {
                return Err(ReadProblem::Las(format!(
                    "the LASzip VLR at byte {at} is too short ({len} bytes)"
                )));
            }
            let mut n = [0u8; 2];
            f.seek(SeekFrom::Start(at + 54 + 32)).map_err(io_err)?;
            f.read_exact(&mut n).map_err(io_err)?;
            let items = u64::from(u16::from_le_bytes(n));
            if items == 0 || 34 + 6 * items > len {
                return Err(ReadProblem::Las(format!(
                    "the LASzip VLR at byte {at} lists {items} items in {len} bytes"
                )));
            }
            return Ok(());
        }
        at += 54 + len;
    }
    Ok(())
}

/// Reads a LAS or LAZ file in chunks, checking the header's point count against the points read,
/// within the default [`ReadLimits`].
pub fn read_las(path: &Path) -> Result<ReadOutcome, ReadError> {
    read_las_with(path, &ReadLimits::DEFAULT)
}

/// [`read_las`] within `limits`.
pub fn read_las_with(path: &Path, limits: &ReadLimits) -> Result<ReadOutcome, ReadError> {
    let name = path.display().to_string();
    let io_err = |e: io::Error| err(&name, ReadProblem::Io(e.to_string()));
    let mut file = File::open(path).map_err(io_err)?;
    let file_len = file.metadata().map_err(io_err)?.len();
    if file_len > limits.max_file_bytes {
        return Err(err(
            &name,
            ReadProblem::FileTooLarge {
                len: file_len,
                max: limits.max_file_bytes,
            },
        ));
    }
    check_las_header(&mut file, file_len, limits).map_err(|p| err(&name, p))?;
    drop(file);
    // The las and laz crates still panic on some malformed files (a LASzip VLR without items
    // was one the tests found): such a panic is this file's error, not the process's.
    let read = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        read_las_checked(path, &name, file_len, limits)
    }));
    read.unwrap_or_else(|payload| {
        let why = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "no message".into());
        Err(err(
            &name,
            ReadProblem::Las(format!(
                "malformed file: the LAS/LAZ decoder failed ({})",
                why.replace('\n', " ")
            )),
        ))
    })
}

fn read_las_checked(
    path: &Path,
    name: &str,
    file_len: u64,
    limits: &ReadLimits,
) -> Result<ReadOutcome, ReadError> {
    let name = name.to_string();
    let mut reader =
        las::Reader::from_path(path).map_err(|e| err(&name, ReadProblem::Las(e.to_string())))?;
    let header = reader.header();
    let declared = header.number_of_points();
    if declared > limits.max_points {
        return Err(err(
            &name,
            ReadProblem::TooManyPoints {
                count: declared,
                max: limits.max_points,
            },
        ));
    }
    let compressed = header.point_format().is_compressed;
    let b = header.bounds();
    // Reserve what the header declares, but never more than the file can hold (a corrupt count
    // must not allocate gigabytes).
    let record = u64::from(header.point_format().len()).max(1);
    let fits = if compressed {
        file_len
    } else {
        file_len / record
    };
    let mut cloud = PointCloud::with_capacity(
        offset_for([b.min.x, b.min.y, b.min.z]),
        declared.min(fits).min(1 << 28) as usize,
    );
    let mut buf = Vec::with_capacity(CHUNK);
    let mut read: u64 = 0;
    loop {
        buf.clear();
        let n = match reader.read_points_into(CHUNK as u64, &mut buf) {
            Ok(n) => n,
            Err(e) => {
                return Err(err(
                    &name,
                    if read < declared {
                        ReadProblem::Las(format!(
                            "truncated: header declares {declared} points, failed after {read}: {e}"
                        ))
                    } else {
                        ReadProblem::Las(e.to_string())
                    },
                ));
            }
        };
        for p in &buf {
            let q = [p.x, p.y, p.z];
            if !finite(q) {
                return Err(err(&name, ReadProblem::NonFinite { index: read }));
            }
            cloud.push(q);
            read += 1;
        }
        if n == 0 || read >= declared {
            break;
        }
    }
    if read < declared {
        return Err(err(
            &name,
            ReadProblem::Truncated {
                expected: declared,
                got: read,
            },
        ));
    }
    if read != declared {
        return Err(err(
            &name,
            ReadProblem::CountMismatch {
                header: declared,
                read,
            },
        ));
    }
    if cloud.is_empty() {
        return Err(err(&name, ReadProblem::Empty));
    }
    Ok(ReadOutcome {
        cloud,
        format: if compressed {
            CloudFormat::Laz
        } else {
            CloudFormat::Las
        },
        declared_points: Some(declared),
        warnings: vec![],
    })
}

// ---------------------------------------------------------------- PLY

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn decode(self, b: &[u8], big: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => get!(i16, 2),
            Scalar::U16 => get!(u16, 2),
            Scalar::I32 => get!(i32, 4),
            Scalar::U32 => get!(u32, 4),
            Scalar::F32 => get!(f32, 4),
            Scalar::F64 => get!(f64, 8),
        }
    }
}

#[derive(Debug, Clone)]
enum PropKind {
    Scalar(Scalar),
    List(Scalar, Scalar),
}

#[derive(Debug, Clone)]
struct Prop {
    name: String,
    kind: PropKind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Prop>,
}

struct PlyHeader {
    format: CloudFormat,
    elements: Vec<Element>,
    lines: usize,
}

fn read_ply_header<R: BufRead>(
    r: &mut R,
    name: &str,
    limits: &ReadLimits,
) -> Result<PlyHeader, ReadError> {
    let bad = |line: usize, msg: String| err(name, ReadProblem::BadHeader { line, msg });
    let mut raw = Vec::new();
    let mut line_no = 0;
    let mut total = 0usize;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        line_no += 1;
        let n = match read_line_limited(r, &mut raw, 4096) {
            Ok(Some(n)) => n,
            Ok(None) => return Err(bad(line_no, "file ends before end_header".into())),
            Err(Some(e)) => return Err(err(name, ReadProblem::Io(e.to_string()))),
            Err(None) => return Err(bad(line_no, "header line longer than 4096 bytes".into())),
        };
        total += n;
        if total > limits.max_header_bytes {
            return Err(bad(
                line_no,
                format!(
                    "header longer than the {}-byte limit (ReadLimits::max_header_bytes)",
                    limits.max_header_bytes
                ),
            ));
        }
        let line = std::str::from_utf8(&raw)
            .map_err(|_| bad(line_no, "header is not ASCII text".into()))?;
        let words: Vec<&str> = line.split_ascii_whitespace().collect();
        if line_no == 1 {
            if words.first() != Some(&"ply") {
                return Err(bad(1, "not a PLY file (no 'ply' magic line)".into()));
            }
            continue;
        }
        match words.as_slice() {
            [] => {}
            ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, _version] => {
                format = Some(match *f {
                    "ascii" => CloudFormat::PlyAscii,
                    "binary_little_endian" => CloudFormat::PlyBinaryLittleEndian,
                    "binary_big_endian" => CloudFormat::PlyBinaryBigEndian,
                    other => return Err(bad(line_no, format!("unknown format {other:?}"))),
                })
            }
            ["element", en, count] => {
                let count = count.parse::<u64>().map_err(|_| {
                    bad(line_no, format!("element count {count:?} is not a number"))
                })?;
                elements.push(Element {
                    name: en.to_string(),
                    count,
                    props: vec![],
                });
            }
            ["property", "list", ct, it, pn] => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| bad(line_no, "property before any element".into()))?;
                let (c, i) = match (Scalar::parse(ct), Scalar::parse(it)) {
                    (Some(c), Some(i)) => (c, i),
                    _ => return Err(bad(line_no, format!("unknown list types {ct} {it}"))),
                };
                if matches!(c, Scalar::F32 | Scalar::F64) {
                    return Err(bad(line_no, "list count type must be an integer".into()));
                }
                el.props.push(Prop {
                    name: pn.to_string(),
                    kind: PropKind::List(c, i),
                });
            }
            ["property", t, pn] => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| bad(line_no, "property before any element".into()))?;
                let s = Scalar::parse(t)
                    .ok_or_else(|| bad(line_no, format!("unknown property type {t:?}")))?;
                el.props.push(Prop {
                    name: pn.to_string(),
                    kind: PropKind::Scalar(s),
                });
            }
            ["end_header"] => break,
            _ => return Err(bad(line_no, format!("cannot parse {:?}", line.trim_end()))),
        }
    }
    let format = format.ok_or_else(|| bad(line_no, "no format line".into()))?;
    Ok(PlyHeader {
        format,
        elements,
        lines: line_no,
    })
}

/// Which property indices of the vertex element hold x, y and z.
fn xyz_indices(el: &Element) -> [Option<usize>; 3] {
    ["x", "y", "z"].map(|n| {
        el.props
            .iter()
            .position(|p| p.name == n && matches!(p.kind, PropKind::Scalar(_)))
    })
}

/// Reads a PLY stream (any of the three encodings). Only the `vertex` element's `x`, `y`, `z`
/// are kept; other properties and elements are skipped. A missing `z` reads as 0 with a warning.
/// Within the default [`ReadLimits`].
pub fn read_ply<R: BufRead>(r: R, name: &str) -> Result<ReadOutcome, ReadError> {
    read_ply_sized(r, name, &ReadLimits::DEFAULT, None)
}

/// [`read_ply`] within `limits`.
pub fn read_ply_with<R: BufRead>(
    r: R,
    name: &str,
    limits: &ReadLimits,
) -> Result<ReadOutcome, ReadError> {
    read_ply_sized(r, name, limits, None)
}

/// How many points to reserve room for: what the header declares, but no more than the input can
/// hold when its size is known (`min_record` bytes a point at least), and at most 64 Ki points
/// when it is not (the cloud grows as points arrive).
fn reservation(declared: u64, input_bytes: Option<u64>, min_record: u64) -> usize {
    let fits = input_bytes.map_or(1 << 16, |b| b / min_record.max(1));
    declared.min(fits).min(1 << 22) as usize
}

fn read_ply_sized<R: BufRead>(
    mut r: R,
    name: &str,
    limits: &ReadLimits,
    input_bytes: Option<u64>,
) -> Result<ReadOutcome, ReadError> {
    let header = read_ply_header(&mut r, name, limits)?;
    let vi = header
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| {
            err(
                name,
                ReadProblem::BadHeader {
                    line: header.lines,
                    msg: "no vertex element".into(),
                },
            )
        })?;
    let vertex = header.elements[vi].clone();
    let idx = xyz_indices(&vertex);
    let mut warnings = vec![];
    let ix = idx[0].ok_or_else(|| err(name, ReadProblem::NoCoordinate("x")))?;
    let iy = idx[1].ok_or_else(|| err(name, ReadProblem::NoCoordinate("y")))?;
    if idx[2].is_none() {
        warnings.push("the vertex element has no z property; z reads as 0".to_string());
    }
    let sel = [Some(ix), Some(iy), idx[2]];
    let mut cloud = None;
    let declared = vertex.count;
    if declared > limits.max_points {
        return Err(err(
            name,
            ReadProblem::TooManyPoints {
                count: declared,
                max: limits.max_points,
            },
        ));
    }
    // Elements before the vertices are skipped record by record; one without properties has
    // records of no bytes at all, so its count (whatever it says) costs nothing to skip.
    let skipped = header.elements[..vi]
        .iter()
        .filter(|el| !el.props.is_empty());
    let nprops = vertex.props.len() as u64;
    match header.format {
        CloudFormat::PlyAscii => {
            let mut tok = Tokens {
                r,
                line: Vec::new(),
                pos: 0,
                line_no: header.lines,
                max_line: limits.max_line_bytes,
            };
            for el in skipped {
                for _ in 0..el.count {
                    ascii_record(&mut tok, el, &[None; 3], name, 0, declared)?;
                }
            }
            // An ASCII record is at least one character and one separator a property.
            let reserve = reservation(declared, input_bytes, 2 * nprops);
            let mut c: Option<PointCloud> = None;
            for i in 0..declared {
                let p = ascii_record(&mut tok, &vertex, &sel, name, i, declared)?;
                push_checked(&mut c, p, i, name, reserve)?;
            }
            cloud = c;
        }
        CloudFormat::PlyBinaryLittleEndian | CloudFormat::PlyBinaryBigEndian => {
            let big = header.format == CloudFormat::PlyBinaryBigEndian;
            for el in skipped {
                for _ in 0..el.count {
                    binary_record(&mut r, el, &[None; 3], big, name, 0, declared)?;
                }
            }
            let fixed: Option<Vec<(usize, Scalar)>> = {
                let mut off = 0;
                let mut v = vec![];
                for p in &vertex.props {
                    match p.kind {
                        PropKind::Scalar(s) => {
                            v.push((off, s));
                            off += s.size();
                        }
                        PropKind::List(..) => {
                            v.clear();
                            break;
                        }
                    }
                }
                if v.len() == vertex.props.len() {
                    Some(v)
                } else {
                    None
                }
            };
            let mut c: Option<PointCloud> = None;
            if let Some(layout) = fixed {
                let rec: usize = vertex
                    .props
                    .iter()
                    .map(|p| {
                        if let PropKind::Scalar(s) = p.kind {
                            s.size()
                        } else {
                            0
                        }
                    })
                    .sum();
                // Chunks of up to 64 Ki records and 4 MiB (a header may declare thousands of
                // properties), never more records than declared.
                let per_chunk = CHUNK.min((4 << 20) / rec.max(1)).max(1);
                let per_chunk = per_chunk.min(declared.max(1) as usize);
                let reserve = reservation(declared, input_bytes, rec as u64);
                let mut buf = vec![0u8; rec * per_chunk];
                let mut i: u64 = 0;
                while i < declared {
                    let n = ((declared - i) as usize).min(per_chunk);
                    let bytes = &mut buf[..n * rec];
                    let got = read_up_to(&mut r, bytes)
                        .map_err(|e| err(name, ReadProblem::Io(e.to_string())))?;
                    let whole = got / rec;
                    for k in 0..whole {
                        let b = &bytes[k * rec..(k + 1) * rec];
                        let mut p = [0.0; 3];
                        for (d, s) in sel.iter().enumerate() {
                            if let Some(pi) = s {
                                let (o, t) = layout[*pi];
                                p[d] = t.decode(&b[o..], big);
                            }
                        }
                        push_checked(&mut c, p, i + k as u64, name, reserve)?;
                    }
                    if got < n * rec {
                        return Err(err(
                            name,
                            ReadProblem::Truncated {
                                expected: declared,
                                got: i + whole as u64,
                            },
                        ));
                    }
                    i += n as u64;
                }
            } else {
                // With lists a record is at least one byte a property.
                let reserve = reservation(declared, input_bytes, nprops);
                for i in 0..declared {
                    let p = binary_record(&mut r, &vertex, &sel, big, name, i, declared)?;
                    push_checked(&mut c, p, i, name, reserve)?;
                }
            }
            cloud = c;
        }
        _ => {}
    }
    let mut cloud = cloud.ok_or_else(|| err(name, ReadProblem::Empty))?;
    cloud.shrink_to_fit();
    Ok(ReadOutcome {
        cloud,
        format: header.format,
        declared_points: Some(declared),
        warnings,
    })
}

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

/// A whitespace token stream over lines (ASCII PLY records may in principle span lines).
struct Tokens<R> {
    r: R,
    line: Vec<u8>,
    pos: usize,
    line_no: usize,
    max_line: usize,
}

impl<R: BufRead> Tokens<R> {
    /// The byte range of the next token in `self.line`, `None` at the end of the file.
    fn next(&mut self) -> Result<Option<(usize, usize)>, ReadProblem> {
        loop {
            let bytes = &self.line;
            while self.pos < bytes.len() && bytes[self.pos].is_ascii_whitespace() {
                self.pos += 1;
            }
            if self.pos < bytes.len() {
                let start = self.pos;
                while self.pos < bytes.len() && !bytes[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                return Ok(Some((start, self.pos)));
            }
            self.pos = 0;
            self.line_no += 1;
            match read_line_limited(&mut self.r, &mut self.line, self.max_line) {
                Ok(Some(_)) => {}
                Ok(None) => return Ok(None),
                Err(Some(e)) => return Err(ReadProblem::Io(e.to_string())),
                Err(None) => {
                    return Err(ReadProblem::LineTooLong {
                        line: self.line_no,
                        max: self.max_line,
                    });
                }
            }
        }
    }
}

fn ascii_record<R: BufRead>(
    tok: &mut Tokens<R>,
    el: &Element,
    sel: &[Option<usize>; 3],
    name: &str,
    i: u64,
    declared: u64,
) -> Result<[f64; 3], ReadError> {
    let mut p = [0.0; 3];
    let next = |tok: &mut Tokens<R>| -> Result<f64, ReadError> {
        match tok.next() {
            Err(problem) => Err(err(name, problem)),
            Ok(None) => Err(err(
                name,
                ReadProblem::Truncated {
                    expected: declared,
                    got: i,
                },
            )),
            Ok(Some((a, b))) => {
                let s = String::from_utf8_lossy(&tok.line[a..b]);
                s.parse::<f64>().map_err(|_| {
                    err(
                        name,
                        ReadProblem::Parse {
                            line: tok.line_no,
                            msg: format!("cannot parse {s:?} as a number"),
                        },
                    )
                })
            }
        }
    };
    for (k, prop) in el.props.iter().enumerate() {
        match prop.kind {
            PropKind::Scalar(_) => {
                let v = next(tok)?;
                for d in 0..3 {
                    if sel[d] == Some(k) {
                        p[d] = v;
                    }
                }
            }
            PropKind::List(..) => {
                let n = next(tok)?;
                if !((0.0..1e6).contains(&n) && n.fract() == 0.0) {
                    return Err(err(
                        name,
                        ReadProblem::Parse {
                            line: tok.line_no,
                            msg: format!("bad list length {n}"),
                        },
                    ));
                }
                for _ in 0..n as usize {
                    next(tok)?;
                }
            }
        }
    }
    Ok(p)
}

fn binary_record<R: Read>(
    r: &mut R,
    el: &Element,
    sel: &[Option<usize>; 3],
    big: bool,
    name: &str,
    i: u64,
    declared: u64,
) -> Result<[f64; 3], ReadError> {
    let mut p = [0.0; 3];
    let mut b = [0u8; 8];
    let read = |r: &mut R, s: Scalar, b: &mut [u8; 8]| -> Result<f64, ReadError> {
        r.read_exact(&mut b[..s.size()]).map_err(|e| {
            if e.kind() == io::ErrorKind::UnexpectedEof {
                err(
                    name,
                    ReadProblem::Truncated {
                        expected: declared,
                        got: i,
                    },
                )
            } else {
                err(name, ReadProblem::Io(e.to_string()))
            }
        })?;
        Ok(s.decode(&b[..], big))
    };
    for (k, prop) in el.props.iter().enumerate() {
        match prop.kind {
            PropKind::Scalar(s) => {
                let v = read(r, s, &mut b)?;
                for d in 0..3 {
                    if sel[d] == Some(k) {
                        p[d] = v;
                    }
                }
            }
            PropKind::List(c, t) => {
                let n = read(r, c, &mut b)?;
                if !(0.0..1e6).contains(&n) {
                    return Err(err(
                        name,
                        ReadProblem::Parse {
                            line: 0,
                            msg: format!("bad list length {n} in a binary record"),
                        },
                    ));
                }
                for _ in 0..n as usize {
                    read(r, t, &mut b)?;
                }
            }
        }
    }
    Ok(p)
}

// ---------------------------------------------------------------- XYZ / CSV text

#[derive(Debug, Clone, Copy, PartialEq)]
enum Delim {
    Comma,
    Semicolon,
    Tab,
    Space,
}

fn split<'a>(line: &'a str, d: Delim) -> Box<dyn Iterator<Item = &'a str> + 'a> {
    match d {
        Delim::Comma => Box::new(line.split(',').map(str::trim)),
        Delim::Semicolon => Box::new(line.split(';').map(str::trim)),
        Delim::Tab => Box::new(line.split('\t').map(str::trim)),
        Delim::Space => Box::new(line.split_ascii_whitespace()),
    }
}

/// Reads XYZ / CSV text: an optional header naming `x`, `y`, `z` (case-insensitive, `//X` as
/// CloudCompare writes it is accepted), the delimiter detected from the first line (comma,
/// semicolon, tab or whitespace), `#` and `//` comment lines and blank lines skipped.
/// Within the default [`ReadLimits`].
pub fn read_text<R: BufRead>(r: R, name: &str) -> Result<ReadOutcome, ReadError> {
    read_text_with(r, name, &ReadLimits::DEFAULT)
}

/// [`read_text`] within `limits`.
pub fn read_text_with<R: BufRead>(
    mut r: R,
    name: &str,
    limits: &ReadLimits,
) -> Result<ReadOutcome, ReadError> {
    let mut raw = Vec::new();
    let mut line_no = 0usize;
    let mut delim = None;
    let mut cols = [0usize, 1, 2];
    let mut need = 3;
    let mut cloud: Option<PointCloud> = None;
    let mut count: u64 = 0;
    let mut vals = [0.0f64; 3];
    loop {
        line_no += 1;
        match read_line_limited(&mut r, &mut raw, limits.max_line_bytes) {
            Ok(Some(_)) => {}
            Ok(None) => break,
            Err(Some(e)) => return Err(err(name, ReadProblem::Io(e.to_string()))),
            Err(None) => {
                return Err(err(
                    name,
                    ReadProblem::LineTooLong {
                        line: line_no,
                        max: limits.max_line_bytes,
                    },
                ));
            }
        }
        let line = std::str::from_utf8(&raw).map_err(|e| {
            err(
                name,
                ReadProblem::Parse {
                    line: line_no,
                    msg: format!("not UTF-8 text (byte {})", e.valid_up_to() + 1),
                },
            )
        })?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') || (t.starts_with("//") && delim.is_some()) {
            continue;
        }
        let d = match delim {
            Some(d) => d,
            None => {
                let d = if t.contains(',') {
                    Delim::Comma
                } else if t.contains(';') {
                    Delim::Semicolon
                } else if t.contains('\t') {
                    Delim::Tab
                } else {
                    Delim::Space
                };
                delim = Some(d);
                let toks: Vec<&str> = split(t, d).collect();
                let numeric = toks.iter().all(|s| s.parse::<f64>().is_ok());
                if numeric && toks.len() < 3 {
                    return Err(err(
                        name,
                        ReadProblem::Parse {
                            line: line_no,
                            msg: format!("expected at least 3 columns, got {}", toks.len()),
                        },
                    ));
                }
                if !numeric {
                    let names: Vec<String> = toks
                        .iter()
                        .map(|s| {
                            s.trim_matches(|c| c == '/' || c == '"' || c == '\'')
                                .to_ascii_lowercase()
                        })
                        .collect();
                    for (k, want) in ["x", "y", "z"].iter().enumerate() {
                        cols[k] = names
                            .iter()
                            .position(|n| n == want)
                            .ok_or_else(|| err(name, ReadProblem::NoCoordinate(want)))?;
                    }
                    need = cols.iter().max().copied().unwrap_or(2) + 1;
                    continue;
                }
                d
            }
        };
        let mut got = 0;
        for (k, tokn) in split(t, d).enumerate().take(need) {
            for c in 0..3 {
                if cols[c] == k {
                    vals[c] = tokn.parse::<f64>().map_err(|_| {
                        err(
                            name,
                            ReadProblem::Parse {
                                line: line_no,
                                msg: format!("cannot parse {tokn:?} as a number"),
                            },
                        )
                    })?;
                }
            }
            got = k + 1;
        }
        if got < need {
            return Err(err(
                name,
                ReadProblem::Parse {
                    line: line_no,
                    msg: format!("expected at least {need} columns, got {got}"),
                },
            ));
        }
        if count >= limits.max_points {
            return Err(err(
                name,
                ReadProblem::TooManyPoints {
                    count: count + 1,
                    max: limits.max_points,
                },
            ));
        }
        push_checked(&mut cloud, vals, count, name, 0)?;
        count += 1;
    }
    let mut cloud = cloud.ok_or_else(|| err(name, ReadProblem::Empty))?;
    cloud.shrink_to_fit();
    Ok(ReadOutcome {
        cloud,
        format: CloudFormat::Text,
        declared_points: None,
        warnings: vec![],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::path::PathBuf;

    fn data(f: &str) -> PathBuf {
        // Tests run from the crate directory; the shared data lives beside the workspace.
        let base = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/pointclouds");
        base.join(f)
    }

    fn tmp(name: &str, bytes: &[u8]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vigna-mapping-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    #[test]
    fn reads_every_shared_file_with_its_point_count() {
        let las = read_cloud(&data("simple.las")).unwrap();
        assert_eq!(las.format, CloudFormat::Las);
        assert_eq!(las.declared_points, Some(1065));
        assert_eq!(las.cloud.len(), 1065);
        let laz = read_cloud(&data("simple.laz")).unwrap();
        assert_eq!(laz.format, CloudFormat::Laz);
        assert_eq!(laz.cloud.len(), 1065);
        assert_eq!(laz.cloud.world(10), las.cloud.world(10));
        let l14 = read_cloud(&data("test1_4.las")).unwrap();
        assert_eq!(l14.declared_points, Some(1000));
        assert_eq!(l14.cloud.len(), 1000);
        let xyz = read_cloud(&data("simple_las.xyz")).unwrap();
        let csv = read_cloud(&data("simple_las.csv")).unwrap();
        assert_eq!(xyz.cloud.len(), 1065);
        assert_eq!(csv.cloud.len(), 1065);
        // The text files are simple.las to 0.01 m.
        for i in [0usize, 500, 1064] {
            let (a, b, c) = (
                las.cloud.world(i).unwrap(),
                xyz.cloud.world(i).unwrap(),
                csv.cloud.world(i).unwrap(),
            );
            for k in 0..3 {
                assert!(
                    (a[k] - b[k]).abs() <= 0.0051 && (a[k] - c[k]).abs() <= 0.0051,
                    "{i} {a:?} {b:?} {c:?}"
                );
            }
        }
        let b = las.cloud.bounds();
        assert!(
            (b.min[0] - 635619.85).abs() < 0.01 && (b.max[2] - 586.38).abs() < 0.01,
            "{b:?}"
        );
        let t = read_cloud(&data("simple_text.ply")).unwrap();
        assert_eq!(t.format, CloudFormat::PlyAscii);
        assert_eq!(t.cloud.len(), 3);
        assert_eq!(t.cloud.world(1), Some([0.0, 1.0, 0.0]));
        let s = read_cloud(&data("sized_dims.ply")).unwrap();
        assert_eq!(s.cloud.len(), 1);
        assert_eq!(s.cloud.world(0), Some([1.0, 12346.0, 0.0]));
        assert_eq!(s.warnings.len(), 1);
        let e = read_cloud(&data("text_extradim.ply")).unwrap();
        assert_eq!(e.cloud.len(), 1);
        let p = e.cloud.world(0).unwrap();
        assert!(
            (p[0] + 2.64944).abs() < 1e-5
                && (p[1] + 13.0955).abs() < 1e-4
                && (p[2] - 0.00640115).abs() < 1e-6,
            "{p:?}"
        );
    }

    #[test]
    fn bad_files_are_one_line_errors_naming_the_file() {
        let las = std::fs::read(data("simple.las")).unwrap();
        let e = read_cloud(&tmp("cut.las", &las[..20_000])).unwrap_err();
        assert!(
            e.to_string().contains("cut.las") && e.to_string().contains("truncated"),
            "{e}"
        );
        let laz = std::fs::read(data("simple.laz")).unwrap();
        let e = read_cloud(&tmp("cut.laz", &laz[..9_000])).unwrap_err();
        assert!(e.to_string().contains("cut.laz"), "{e}");
        // A header that claims 100 million points in a 36 kB file.
        let mut big = las.clone();
        big[107..111].copy_from_slice(&100_000_000u32.to_le_bytes());
        let e = read_cloud(&tmp("liar.las", &big)).unwrap_err();
        assert!(
            e.to_string().contains("liar.las") && e.to_string().contains("100000000"),
            "{e}"
        );
        let e = read_cloud(&tmp("las.ply", &las)).unwrap_err();
        assert!(
            matches!(
                e.problem,
                ReadProblem::Mislabelled {
                    label: "PLY",
                    found: "LAS/LAZ"
                }
            ),
            "{e}"
        );
        let e = read_cloud(&tmp("text.las", b"1 2 3\n")).unwrap_err();
        assert!(matches!(e.problem, ReadProblem::Mislabelled { .. }), "{e}");
        let e = read_cloud(&tmp("empty.xyz", b"")).unwrap_err();
        assert_eq!(e.problem, ReadProblem::Empty);
        let e = read_cloud(&tmp("hdr.csv", b"x,y,z\n")).unwrap_err();
        assert_eq!(e.problem, ReadProblem::Empty);
        let e = read_cloud(&tmp("nan.xyz", b"1 2 3\n4 nan 6\n")).unwrap_err();
        assert_eq!(e.problem, ReadProblem::NonFinite { index: 1 });
        let e = read_cloud(&tmp("inf.csv", b"x,y,z\n1,2,inf\n")).unwrap_err();
        assert_eq!(e.problem, ReadProblem::NonFinite { index: 0 });
        let e = read_cloud(&tmp("short.xyz", b"1 2 3\n4 5\n")).unwrap_err();
        assert!(
            matches!(e.problem, ReadProblem::Parse { line: 2, .. }),
            "{e}"
        );
        let e = read_cloud(&tmp("two.xyz", b"1 2\n3 4\n")).unwrap_err();
        assert!(
            matches!(e.problem, ReadProblem::Parse { line: 1, .. }),
            "{e}"
        );
        let e = read_cloud(&tmp("word.xyz", b"1 2 3\n4 five 6\n")).unwrap_err();
        assert!(
            matches!(e.problem, ReadProblem::Parse { line: 2, .. }),
            "{e}"
        );
        let e = read_cloud(&tmp("cloud.bin", b"1 2 3\n")).unwrap_err();
        assert!(matches!(e.problem, ReadProblem::UnknownFormat(_)), "{e}");
        let ply = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n";
        let e = read_cloud(&tmp("cut.ply", ply)).unwrap_err();
        assert_eq!(
            e.problem,
            ReadProblem::Truncated {
                expected: 3,
                got: 2
            }
        );
        let e = read_cloud(&tmp(
            "nohdr.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\n",
        ))
        .unwrap_err();
        assert!(matches!(e.problem, ReadProblem::BadHeader { .. }), "{e}");
        let e = read_cloud(&tmp(
            "nox.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nend_header\n1\n",
        ))
        .unwrap_err();
        assert_eq!(e.problem, ReadProblem::NoCoordinate("x"));
        let e = read_cloud(&tmp("none.ply", b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nend_header\n")).unwrap_err();
        assert_eq!(e.problem, ReadProblem::Empty);
        let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
        bin.extend_from_slice(&[0u8; 12 + 5]);
        let e = read_cloud(&tmp("cutbin.ply", &bin)).unwrap_err();
        assert_eq!(
            e.problem,
            ReadProblem::Truncated {
                expected: 2,
                got: 1
            }
        );
        assert!(!e.to_string().contains('\n'));
        let e = read_cloud(Path::new("/nonexistent/x.ply")).unwrap_err();
        assert!(matches!(e.problem, ReadProblem::Io(_)));
    }

    fn ply_binary(points: &[[f64; 3]], big: bool) -> Vec<u8> {
        let mut v = format!(
            "ply\nformat {} 1.0\ncomment made by a test\nelement face 1\nproperty list uchar int vertex_indices\nelement vertex {}\nproperty double x\nproperty uchar red\nproperty float y\nproperty list uchar uint16 junk\nproperty double z\nend_header\n",
            if big { "binary_big_endian" } else { "binary_little_endian" },
            points.len()
        )
        .into_bytes();
        let i32b = |x: i32| {
            if big {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            }
        };
        v.push(3);
        for k in 0..3 {
            v.extend_from_slice(&i32b(k));
        }
        for p in points {
            v.extend_from_slice(&if big {
                p[0].to_be_bytes()
            } else {
                p[0].to_le_bytes()
            });
            v.push(7);
            let y = p[1] as f32;
            v.extend_from_slice(&if big {
                y.to_be_bytes()
            } else {
                y.to_le_bytes()
            });
            v.push(2);
            v.extend_from_slice(&[1, 2, 3, 4]);
            v.extend_from_slice(&if big {
                p[2].to_be_bytes()
            } else {
                p[2].to_le_bytes()
            });
        }
        v
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn binary_and_text_round_trip(pts in proptest::collection::vec(prop::array::uniform3(-1000.0f64..1000.0), 1..200), big in any::<bool>()) {
            let o = read_ply(io::Cursor::new(ply_binary(&pts, big)), "mem.ply").unwrap();
            prop_assert_eq!(o.cloud.len(), pts.len());
            let text: String = pts.iter().map(|p| format!("{};{};{}\n", p[0], p[1], p[2])).collect();
            let t = read_text(io::Cursor::new(format!("X;Y;Z\n{text}")), "mem.csv").unwrap();
            for (i, p) in pts.iter().enumerate() {
                let a = o.cloud.world(i).unwrap();
                let b = t.cloud.world(i).unwrap();
                for k in 0..3 {
                    // f32 local coordinates within about 1 km of the offset, and y stored as f32.
                    prop_assert!((a[k] - p[k]).abs() < 1e-3, "{:?} {:?}", a, p);
                    prop_assert!((b[k] - p[k]).abs() < 1e-3);
                }
            }
        }
    }
}
