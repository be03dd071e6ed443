//! JSON as vigna writes it everywhere (`?format=json` replies, the dashboard's API,
//! `report.json`, every `--json` of the command line): serde_json with one rule of its own, a
//! negative zero is written as `0.0`. An empty `f64` sum is `-0.0` in IEEE arithmetic, and
//! `"canopy_volume_m3": -0.0` in a report reads as a bug; the rule sits in the formatter, so no
//! figure has to be patched where it is computed.

use std::io;

use serde::Serialize;
use serde_json::ser::{CompactFormatter, Formatter, PrettyFormatter};

/// A formatter that writes `-0.0` as `0.0` and leaves everything else to `F`.
struct NoNegativeZero<F>(F);

impl<F: Formatter> Formatter for NoNegativeZero<F> {
    fn write_f64<W: ?Sized + io::Write>(&mut self, w: &mut W, value: f64) -> io::Result<()> {
        // `-0.0 == 0.0`, so this only drops the sign of a zero
        self.0.write_f64(w, if value == 0.0 { 0.0 } else { value })
    }
    fn write_f32<W: ?Sized + io::Write>(&mut self, w: &mut W, value: f32) -> io::Result<()> {
        self.0.write_f32(w, if value == 0.0 { 0.0 } else { value })
    }
    // the structural calls of a pretty formatter carry its indentation state: forward them all
    fn begin_array<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.begin_array(w)
    }
    fn end_array<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.end_array(w)
    }
    fn begin_array_value<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        self.0.begin_array_value(w, first)
    }
    fn end_array_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.end_array_value(w)
    }
    fn begin_object<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.begin_object(w)
    }
    fn end_object<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.end_object(w)
    }
    fn begin_object_key<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        self.0.begin_object_key(w, first)
    }
    fn end_object_key<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.end_object_key(w)
    }
    fn begin_object_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.begin_object_value(w)
    }
    fn end_object_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.end_object_value(w)
    }
}

fn write<T: Serialize + ?Sized, F: Formatter>(value: &T, f: F) -> serde_json::Result<Vec<u8>> {
    let mut out = Vec::with_capacity(128);
    let mut ser = serde_json::Serializer::with_formatter(&mut out, NoNegativeZero(f));
    value.serialize(&mut ser)?;
    Ok(out)
}

/// Compact JSON bytes.
pub fn to_vec<T: Serialize + ?Sized>(value: &T) -> serde_json::Result<Vec<u8>> {
    write(value, CompactFormatter)
}

/// Indented JSON text, as the command line prints it.
pub fn to_string_pretty<T: Serialize + ?Sized>(value: &T) -> serde_json::Result<String> {
    let bytes = write(value, PrettyFormatter::new())?;
    // serde_json writes UTF-8 only
    String::from_utf8(bytes).map_err(|e| serde::ser::Error::custom(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_negative_zero_is_written_as_zero_and_nothing_else_changes() {
        let empty: f64 = [].iter().sum();
        assert!(empty.is_sign_negative(), "the case this module is for");
        let v = serde_json::json!({
            "volume": empty,
            "small": -1e-300,
            "list": [-0.0f64, 1.5, -2.0],
            "f32": -0.0f32,
            "nested": { "x": -0.0 },
        });
        let compact = String::from_utf8(to_vec(&v).unwrap()).unwrap();
        assert!(!compact.contains("-0.0"), "{compact}");
        assert!(compact.contains("\"volume\":0.0"), "{compact}");
        assert!(compact.contains("-1e-300"), "{compact}");
        assert!(compact.contains("[0.0,1.5,-2.0]"), "{compact}");
        let pretty = to_string_pretty(&v).unwrap();
        assert!(!pretty.contains("-0.0"), "{pretty}");
        // the same layout as serde_json's own pretty printer
        let theirs = serde_json::to_string_pretty(&v)
            .unwrap()
            .replace("-0.0", "0.0");
        assert_eq!(pretty, theirs);
        let back: serde_json::Value = serde_json::from_str(&pretty).unwrap();
        assert_eq!(back["list"][2], -2.0);
    }
}
