//! WGS84 geodetic coordinates and a local East-North-Up frame around a reference point.
//!
//! The conversion goes through Earth-centred Earth-fixed coordinates exactly (no flat-earth
//! approximation), so it stays at the micrometre level over the few kilometres a vineyard spans.

use serde::{Deserialize, Serialize};

/// WGS84 semi-major axis (m).
const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared.
const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A geodetic position: latitude and longitude in degrees, height above the ellipsoid in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeoPoint {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

impl GeoPoint {
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        Self {
            lat_deg,
            lon_deg,
            alt_m,
        }
    }

    /// True when the latitude and longitude are finite and in range.
    pub fn is_valid(&self) -> bool {
        self.lat_deg.is_finite()
            && self.lon_deg.is_finite()
            && self.alt_m.is_finite()
            && (-90.0..=90.0).contains(&self.lat_deg)
            && (-180.0..=180.0).contains(&self.lon_deg)
    }

    fn to_ecef(self) -> [f64; 3] {
        let (lat, lon) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (sl, cl) = lat.sin_cos();
        let (so, co) = lon.sin_cos();
        let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
        [
            (n + self.alt_m) * cl * co,
            (n + self.alt_m) * cl * so,
            (n * (1.0 - WGS84_E2) + self.alt_m) * sl,
        ]
    }

    fn from_ecef(p: [f64; 3]) -> Self {
        let [x, y, z] = p;
        let lon = y.atan2(x);
        let r = x.hypot(y);
        // Iterate latitude (converges to sub-micrometre in a handful of steps near the surface).
        let mut lat = z.atan2(r * (1.0 - WGS84_E2));
        let mut h = 0.0;
        for _ in 0..8 {
            let sl = lat.sin();
            let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
            h = r / lat.cos() - n;
            lat = z.atan2(r * (1.0 - WGS84_E2 * n / (n + h)));
        }
        Self {
            lat_deg: lat.to_degrees(),
            lon_deg: lon.to_degrees(),
            alt_m: h,
        }
    }
}

/// A local East-North-Up position in metres relative to a [`LocalFrame`]'s origin.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Enu {
    pub east: f64,
    pub north: f64,
    pub up: f64,
}

impl Enu {
    pub fn new(east: f64, north: f64, up: f64) -> Self {
        Self { east, north, up }
    }
}

/// A tangent-plane frame around a geodetic reference point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LocalFrame {
    origin: GeoPoint,
    origin_ecef: [f64; 3],
    /// Rows: east, north and up unit vectors in ECEF.
    axes: [[f64; 3]; 3],
}

impl LocalFrame {
    pub fn new(origin: GeoPoint) -> Self {
        let (lat, lon) = (origin.lat_deg.to_radians(), origin.lon_deg.to_radians());
        let (sl, cl) = lat.sin_cos();
        let (so, co) = lon.sin_cos();
        Self {
            origin,
            origin_ecef: origin.to_ecef(),
            axes: [
                [-so, co, 0.0],
                [-sl * co, -sl * so, cl],
                [cl * co, cl * so, sl],
            ],
        }
    }

    pub fn origin(&self) -> GeoPoint {
        self.origin
    }

    pub fn to_enu(&self, p: GeoPoint) -> Enu {
        let e = p.to_ecef();
        let d = [
            e[0] - self.origin_ecef[0],
            e[1] - self.origin_ecef[1],
            e[2] - self.origin_ecef[2],
        ];
        let dot = |a: [f64; 3]| a[0] * d[0] + a[1] * d[1] + a[2] * d[2];
        Enu {
            east: dot(self.axes[0]),
            north: dot(self.axes[1]),
            up: dot(self.axes[2]),
        }
    }

    pub fn to_geo(&self, p: Enu) -> GeoPoint {
        let v = [p.east, p.north, p.up];
        let mut e = self.origin_ecef;
        for (row, c) in self.axes.iter().zip(v) {
            for k in 0..3 {
                e[k] += row[k] * c;
            }
        }
        GeoPoint::from_ecef(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn origin_maps_to_zero_and_back() {
        let o = GeoPoint::new(44.6153, 7.9253, 280.0);
        let f = LocalFrame::new(o);
        let z = f.to_enu(o);
        assert!(z.east.abs() < 1e-9 && z.north.abs() < 1e-9 && z.up.abs() < 1e-9);
        let back = f.to_geo(Enu::default());
        assert!((back.lat_deg - o.lat_deg).abs() < 1e-12 && (back.alt_m - o.alt_m).abs() < 1e-6);
    }

    /// Reference values computed independently with pymap3d 3.x (`geodetic2enu`, WGS84) around
    /// the Barolo parcel's origin: points about 1 km away must agree to under 1 cm.
    #[test]
    fn matches_independent_reference_within_a_centimetre() {
        let f = LocalFrame::new(GeoPoint::new(44.61535, 7.9253, 280.0));
        let reference = [
            (44.62435, 7.9253, 280.0, 0.000000, 1000.163120, -0.078553),
            (44.61535, 7.93794, 280.0, 1003.313574, 0.077729, -0.078779),
            (44.6100, 7.9200, 310.0, -420.733795, -594.529796, 29.958390),
            (44.62, 7.935, 250.0, 769.882858, 516.794086, -30.067359),
        ];
        for (lat, lon, alt, e, n, u) in reference {
            let p = f.to_enu(GeoPoint::new(lat, lon, alt));
            let err = ((p.east - e).powi(2) + (p.north - n).powi(2) + (p.up - u).powi(2)).sqrt();
            assert!(
                err < 0.01,
                "{lat},{lon}: {p:?} vs ({e}, {n}, {u}), error {err} m"
            );
            let back = f.to_geo(Enu::new(e, n, u));
            assert!(
                (back.lat_deg - lat).abs() < 1e-7
                    && (back.lon_deg - lon).abs() < 1e-7
                    && (back.alt_m - alt).abs() < 0.01
            );
        }
    }

    #[test]
    fn round_trip_over_a_kilometre_is_sub_centimetre() {
        let o = GeoPoint::new(44.6153, 7.9253, 280.0);
        let f = LocalFrame::new(o);
        for &(e, n, u) in &[
            (1000.0, 0.0, 0.0),
            (-700.0, 700.0, 30.0),
            (0.0, -1000.0, -15.0),
            (120.0, 60.0, 150.0),
        ] {
            let p = Enu::new(e, n, u);
            let q = f.to_enu(f.to_geo(p));
            let err = ((q.east - e).powi(2) + (q.north - n).powi(2) + (q.up - u).powi(2)).sqrt();
            assert!(err < 1e-3, "round trip error {err} at {p:?}");
        }
    }
}
