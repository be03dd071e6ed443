//! PLY, ASCII and binary (little and big endian), written here: the header is parsed into its
//! elements and properties, then only the `vertex` element's `x`, `y`, `z` are kept, binary
//! records of fixed layout decoded in chunks, everything else skipped record by record.

use std::io::{self, BufRead, Read};

use super::{
    CHUNK, CloudFormat, ReadError, ReadLimits, ReadOutcome, ReadProblem, err, push_checked,
    read_line_limited, read_up_to,
};
use crate::cloud::PointCloud;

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

pub(super) fn read_ply_sized<R: BufRead>(
    mut r: R,
    name: &str,
    limits: &ReadLimits,
    input_bytes: Option<u64>,
) -> Result<ReadOutcome, ReadError> {
    let header = read_ply_header(&mut r, name, limits)?;
    let (vi, sel) = vertex_selection(&header, name)?;
    let mut warnings = vec![];
    if sel[2].is_none() {
        warnings.push("the vertex element has no z property; z reads as 0".to_string());
    }
    let vertex = &header.elements[vi];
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
    let skipped: Vec<&Element> = header.elements[..vi]
        .iter()
        .filter(|el| !el.props.is_empty())
        .collect();
    let body = Body {
        name,
        vertex,
        sel,
        declared,
        input_bytes,
    };
    let cloud = match header.format {
        CloudFormat::PlyAscii => {
            let tok = Tokens {
                r,
                line: Vec::new(),
                pos: 0,
                line_no: header.lines,
                max_line: limits.max_line_bytes,
            };
            read_ascii_body(tok, &skipped, &body)?
        }
        CloudFormat::PlyBinaryLittleEndian | CloudFormat::PlyBinaryBigEndian => {
            let big = header.format == CloudFormat::PlyBinaryBigEndian;
            read_binary_body(r, &skipped, &body, big)?
        }
        _ => None,
    };
    let mut cloud = cloud.ok_or_else(|| err(name, ReadProblem::Empty))?;
    cloud.shrink_to_fit();
    Ok(ReadOutcome {
        cloud,
        format: header.format,
        declared_points: Some(declared),
        warnings,
    })
}

/// The vertex element's index and which of its properties are x, y and z (x and y required).
fn vertex_selection(
    header: &PlyHeader,
    name: &str,
) -> Result<(usize, [Option<usize>; 3]), ReadError> {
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
    let idx = xyz_indices(&header.elements[vi]);
    let ix = idx[0].ok_or_else(|| err(name, ReadProblem::NoCoordinate("x")))?;
    let iy = idx[1].ok_or_else(|| err(name, ReadProblem::NoCoordinate("y")))?;
    Ok((vi, [Some(ix), Some(iy), idx[2]]))
}

/// What the body readers take from the header and the caller.
struct Body<'a> {
    /// The file, for errors.
    name: &'a str,
    vertex: &'a Element,
    /// The vertex properties that are x, y, z.
    sel: [Option<usize>; 3],
    declared: u64,
    /// The input's size when known, to bound the reservation.
    input_bytes: Option<u64>,
}

/// An ASCII body: the `skipped` elements' records, then the vertices; `None` without any.
fn read_ascii_body<R: BufRead>(
    mut tok: Tokens<R>,
    skipped: &[&Element],
    body: &Body,
) -> Result<Option<PointCloud>, ReadError> {
    let Body {
        name,
        vertex,
        sel,
        declared,
        input_bytes,
    } = *body;
    let nprops = vertex.props.len() as u64;
    for el in skipped {
        for _ in 0..el.count {
            ascii_record(&mut tok, el, &[None; 3], name, 0, declared)?;
        }
    }
    // An ASCII record is at least one character and one separator a property.
    let reserve = reservation(declared, input_bytes, 2 * nprops);
    let mut c: Option<PointCloud> = None;
    for i in 0..declared {
        let p = ascii_record(&mut tok, vertex, &sel, name, i, declared)?;
        push_checked(&mut c, p, i, name, reserve)?;
    }
    Ok(c)
}

/// A binary body: the `skipped` elements' records, then the vertices, in chunks when their
/// records have a fixed layout; `None` without any.
fn read_binary_body<R: BufRead>(
    mut r: R,
    skipped: &[&Element],
    body: &Body,
    big: bool,
) -> Result<Option<PointCloud>, ReadError> {
    let Body {
        name,
        vertex,
        sel,
        declared,
        input_bytes,
    } = *body;
    for el in skipped {
        for _ in 0..el.count {
            binary_record(&mut r, el, &[None; 3], big, name, 0, declared)?;
        }
    }
    if let Some(layout) = fixed_layout(vertex) {
        return read_fixed_records(r, &layout, body, big);
    }
    let nprops = vertex.props.len() as u64;
    let mut c: Option<PointCloud> = None;
    // With lists a record is at least one byte a property.
    let reserve = reservation(declared, input_bytes, nprops);
    for i in 0..declared {
        let p = binary_record(&mut r, vertex, &sel, big, name, i, declared)?;
        push_checked(&mut c, p, i, name, reserve)?;
    }
    Ok(c)
}

/// Each property's (byte offset, type) in a vertex record when every property is a scalar;
/// `None` when there is a list (records of varying length).
fn fixed_layout(vertex: &Element) -> Option<Vec<(usize, Scalar)>> {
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
}

/// Vertex records of a fixed `layout`, read in chunks of up to 64 Ki records and 4 MiB and
/// decoded in place.
fn read_fixed_records<R: Read>(
    mut r: R,
    layout: &[(usize, Scalar)],
    body: &Body,
    big: bool,
) -> Result<Option<PointCloud>, ReadError> {
    let Body {
        name,
        vertex,
        sel,
        declared,
        input_bytes,
    } = *body;
    let mut c: Option<PointCloud> = None;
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
        let got =
            read_up_to(&mut r, bytes).map_err(|e| err(name, ReadProblem::Io(e.to_string())))?;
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
    Ok(c)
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
