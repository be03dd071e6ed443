//! Reading a parcel boundary from GeoJSON (RFC 7946) for `vigna survey plan --boundary FILE`.
//!
//! Accepts a Geometry, a Feature or a FeatureCollection holding Polygons (or MultiPolygons);
//! returns each polygon's exterior ring as `[lat, lon]` pairs (GeoJSON stores `[lon, lat, alt?]`),
//! without the closing vertex. RFC 7946 rings must be closed: an open ring is an error naming the
//! polygon. Holes are counted but not used (the survey photographs the whole exterior). The
//! conversion to local ENU metres is the caller's (this crate has no geodesy); `plan_survey` then
//! checks the ring for self-intersection and area.

use geojson::{GeoJson, Geometry, Value};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// One polygon read from a GeoJSON file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeoBoundary {
    /// The feature's `name` or `Name` property, if any.
    pub name: Option<String>,
    /// Exterior ring as `[lat, lon]` degrees, open (last ≠ first).
    pub lat_lon: Vec<[f64; 2]>,
    /// Number of interior rings (holes), ignored by the survey.
    pub holes: usize,
}

/// What is wrong with a boundary file.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GeoJsonError {
    #[error("line {line}, column {column}: invalid JSON: {message}")]
    Json {
        line: usize,
        column: usize,
        message: String,
    },
    #[error("not GeoJSON: {0}")]
    GeoJson(String),
    #[error("no Polygon in the file")]
    NoPolygon,
    #[error("{count} polygons in the file, expected exactly one")]
    SeveralPolygons { count: usize },
    #[error("polygon {polygon}: the exterior ring is empty")]
    EmptyRing { polygon: usize },
    #[error("polygon {polygon}: the ring is open (first position {first:?} ≠ last {last:?})")]
    OpenRing {
        polygon: usize,
        first: [f64; 2],
        last: [f64; 2],
    },
    #[error("polygon {polygon}: position {index} is not a finite [lon, lat] in range")]
    BadPosition { polygon: usize, index: usize },
    #[error("GeoJSON file of {len} bytes is over the {max}-byte limit")]
    TooLarge { len: usize, max: usize },
}

/// The largest boundary file read: a parcel outline is a few kilobytes; a cadastral export of a
/// whole estate a few megabytes.
pub const MAX_GEOJSON_BYTES: usize = 16 << 20;

/// A polygon's rings with its feature's name.
type NamedPolygon = (Option<String>, geojson::PolygonType);

fn collect(geom: &Geometry, name: &Option<String>, out: &mut Vec<NamedPolygon>) {
    match &geom.value {
        Value::Polygon(p) => out.push((name.clone(), p.clone())),
        Value::MultiPolygon(ps) => out.extend(ps.iter().map(|p| (name.clone(), p.clone()))),
        Value::GeometryCollection(gs) => gs.iter().for_each(|g| collect(g, name, out)),
        _ => {}
    }
}

/// Every polygon of a GeoJSON text.
pub fn polygons_from_geojson(text: &str) -> Result<Vec<GeoBoundary>, GeoJsonError> {
    if text.len() > MAX_GEOJSON_BYTES {
        return Err(GeoJsonError::TooLarge {
            len: text.len(),
            max: MAX_GEOJSON_BYTES,
        });
    }
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| GeoJsonError::Json {
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    let gj = GeoJson::from_json_value(value).map_err(|e| GeoJsonError::GeoJson(e.to_string()))?;
    let mut raw = Vec::new();
    let feature_name = |f: &geojson::Feature| {
        f.properties.as_ref().and_then(|p| {
            p.get("name")
                .or_else(|| p.get("Name"))
                .and_then(|v| v.as_str())
                .map(str::to_string)
        })
    };
    match &gj {
        GeoJson::Geometry(g) => collect(g, &None, &mut raw),
        GeoJson::Feature(f) => {
            if let Some(g) = &f.geometry {
                collect(g, &feature_name(f), &mut raw);
            }
        }
        GeoJson::FeatureCollection(fc) => {
            for f in &fc.features {
                if let Some(g) = &f.geometry {
                    collect(g, &feature_name(f), &mut raw);
                }
            }
        }
    }
    let mut out = Vec::with_capacity(raw.len());
    for (polygon, (name, rings)) in raw.into_iter().enumerate() {
        let ext = rings
            .first()
            .filter(|r| !r.is_empty())
            .ok_or(GeoJsonError::EmptyRing { polygon })?;
        let mut ring = Vec::with_capacity(ext.len());
        for (index, pos) in ext.iter().enumerate() {
            let ok = pos.len() >= 2
                && pos[0].is_finite()
                && pos[1].is_finite()
                && pos[0].abs() <= 180.0
                && pos[1].abs() <= 90.0;
            if !ok {
                return Err(GeoJsonError::BadPosition { polygon, index });
            }
            ring.push([pos[1], pos[0]]);
        }
        let (first, last) = (ring[0], ring[ring.len() - 1]);
        if ring.len() < 2 || first != last {
            return Err(GeoJsonError::OpenRing {
                polygon,
                first,
                last,
            });
        }
        ring.pop();
        out.push(GeoBoundary {
            name,
            lat_lon: ring,
            holes: rings.len() - 1,
        });
    }
    Ok(out)
}

/// The one polygon of a GeoJSON text (an error if there are none or several).
pub fn boundary_from_geojson(text: &str) -> Result<GeoBoundary, GeoJsonError> {
    let mut all = polygons_from_geojson(text)?;
    match all.len() {
        0 => Err(GeoJsonError::NoPolygon),
        1 => Ok(all.remove(0)),
        count => Err(GeoJsonError::SeveralPolygons { count }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEST: &str = include_str!("../data/boundaries/test.json");
    const RING: &str = include_str!("../data/boundaries/test_ring.json");
    const TWO: &str = include_str!("../data/boundaries/test_2_cell.json");

    #[test]
    fn fields2cover_files_read() {
        let b = boundary_from_geojson(TEST).expect("test.json");
        assert_eq!(b.name.as_deref(), Some("test parcel"));
        assert_eq!(b.holes, 0);
        assert!((b.lat_lon[0][0] - 51.51238564279176).abs() < 1e-12);
        assert!((b.lat_lon[0][1] - 6.062131843297665).abs() < 1e-12);
        assert_ne!(b.lat_lon.first(), b.lat_lon.last());
        let r = boundary_from_geojson(RING).expect("ring");
        assert_eq!((r.lat_lon.len(), r.holes), (4, 1));
        assert!(matches!(
            boundary_from_geojson(TWO),
            Err(GeoJsonError::SeveralPolygons { count: 2 })
        ));
        assert_eq!(polygons_from_geojson(TWO).expect("two").len(), 2);
    }

    #[test]
    fn bad_files_are_named() {
        let open = r#"{"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1]]]}"#;
        let e = boundary_from_geojson(open).expect_err("open");
        assert!(e.to_string().contains("open"), "{e}");
        let empty = r#"{"type": "Polygon", "coordinates": [[]]}"#;
        assert!(matches!(
            boundary_from_geojson(empty),
            Err(GeoJsonError::EmptyRing { .. })
        ));
        let point = r#"{"type": "Point", "coordinates": [1, 2]}"#;
        assert_eq!(boundary_from_geojson(point), Err(GeoJsonError::NoPolygon));
        let range = r#"{"type": "Polygon", "coordinates": [[[0, 0], [1, 95], [1, 1], [0, 0]]]}"#;
        assert!(matches!(
            boundary_from_geojson(range),
            Err(GeoJsonError::BadPosition { index: 1, .. })
        ));
        let e = boundary_from_geojson("{\n\"type\": ").expect_err("json");
        assert!(matches!(e, GeoJsonError::Json { line: 2, .. }), "{e}");
        assert!(matches!(
            boundary_from_geojson(r#"{"type": "Nope"}"#),
            Err(GeoJsonError::GeoJson(_))
        ));
    }
}
