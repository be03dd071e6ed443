//! Terrain models: the [`Terrain`] trait every phase reads heights through, and the seeded
//! synthetic hill the built-in scenario uses.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Ground height above mean sea level, in metres, at a local ENU position (east, north in m).
pub trait Terrain {
    fn height(&self, east: f64, north: f64) -> f64;

    /// The gradient (dh/de, dh/dn) by central differences; models with a closed form override it.
    fn gradient(&self, east: f64, north: f64) -> (f64, f64) {
        let h = 0.25;
        (
            (self.height(east + h, north) - self.height(east - h, north)) / (2.0 * h),
            (self.height(east, north + h) - self.height(east, north - h)) / (2.0 * h),
        )
    }
}

impl<T: Terrain + ?Sized> Terrain for &T {
    fn height(&self, east: f64, north: f64) -> f64 {
        (**self).height(east, north)
    }
}

/// Parameters of the synthetic hill: a tilted plane plus seeded Gaussian bumps. Smooth
/// everywhere (it has derivatives of every order), deterministic for a given seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SyntheticTerrainSpec {
    /// Height at the local origin (m AMSL).
    pub base_m: f64,
    /// Plane slope: rise per metre towards east and towards north.
    pub slope_east: f64,
    pub slope_north: f64,
    /// Number of Gaussian bumps and their amplitude (m, either sign) and radius (m).
    pub bumps: usize,
    pub bump_amplitude_m: f64,
    pub bump_radius_m: f64,
    /// Half extent (m) of the square around the origin in which bump centres are drawn.
    pub extent_m: f64,
    pub seed: u64,
}

impl Default for SyntheticTerrainSpec {
    /// A Barolo-like hill: about 30 m of relief over a 143 m × 78 m parcel.
    fn default() -> Self {
        Self {
            base_m: 280.0,
            slope_east: 0.13,
            slope_north: 0.14,
            bumps: 6,
            bump_amplitude_m: 1.5,
            bump_radius_m: 35.0,
            extent_m: 90.0,
            seed: 7,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Bump {
    east: f64,
    north: f64,
    amplitude: f64,
    inv_two_r2: f64,
}

/// The synthetic hill built from a [`SyntheticTerrainSpec`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SyntheticTerrain {
    spec: SyntheticTerrainSpec,
    bumps: Vec<Bump>,
}

impl SyntheticTerrain {
    pub fn new(spec: SyntheticTerrainSpec) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
        let r = spec.bump_radius_m.max(1e-3);
        let bumps = (0..spec.bumps)
            .map(|_| Bump {
                east: rng.random_range(-spec.extent_m..=spec.extent_m),
                north: rng.random_range(-spec.extent_m..=spec.extent_m),
                amplitude: spec.bump_amplitude_m * rng.random_range(-1.0..=1.0),
                inv_two_r2: 1.0 / (2.0 * r * r),
            })
            .collect();
        Self { spec, bumps }
    }

    pub fn spec(&self) -> &SyntheticTerrainSpec {
        &self.spec
    }
}

impl Terrain for SyntheticTerrain {
    fn height(&self, east: f64, north: f64) -> f64 {
        let s = &self.spec;
        let mut h = s.base_m + s.slope_east * east + s.slope_north * north;
        for b in &self.bumps {
            let d2 = (east - b.east).powi(2) + (north - b.north).powi(2);
            h += b.amplitude * (-d2 * b.inv_two_r2).exp();
        }
        h
    }

    fn gradient(&self, east: f64, north: f64) -> (f64, f64) {
        let s = &self.spec;
        let (mut ge, mut gn) = (s.slope_east, s.slope_north);
        for b in &self.bumps {
            let (de, dn) = (east - b.east, north - b.north);
            let g = b.amplitude * (-(de * de + dn * dn) * b.inv_two_r2).exp() * -2.0 * b.inv_two_r2;
            ge += g * de;
            gn += g * dn;
        }
        (ge, gn)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_hill_and_gradient_matches_differences() {
        let a = SyntheticTerrain::new(SyntheticTerrainSpec::default());
        let b = SyntheticTerrain::new(SyntheticTerrainSpec::default());
        assert_eq!(a, b);
        for &(e, n) in &[(0.0, 0.0), (30.0, -20.0), (-60.0, 35.0)] {
            let (ge, gn) = a.gradient(e, n);
            let h = 1e-4;
            let ne = (a.height(e + h, n) - a.height(e - h, n)) / (2.0 * h);
            let nn = (a.height(e, n + h) - a.height(e, n - h)) / (2.0 * h);
            assert!((ge - ne).abs() < 1e-6 && (gn - nn).abs() < 1e-6);
        }
    }
}
