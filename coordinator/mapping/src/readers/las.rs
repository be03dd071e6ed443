//! LAS and LAZ through the `las` crate (with its `laz` feature), read in chunks of 64 Ki points.
//! The header is checked first against what `las` and `laz` would allocate from it, and a panic
//! of those crates on a malformed file becomes this file's error.

use std::fs::File;
use std::io::{self, Read};
use std::path::Path;

use super::{
    CHUNK, CloudFormat, ReadError, ReadLimits, ReadOutcome, ReadProblem, err, finite, offset_for,
};
use crate::cloud::PointCloud;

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
