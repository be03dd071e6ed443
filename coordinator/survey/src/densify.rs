//! Terrain densification of a waypoint path (the paper's section 2 and 3.1: "additional
//! waypoints were introduced … to tighten the grid map … according to the altitude variations
//! along the path", 20 → 50 waypoints).
//!
//! Each waypoint flies at terrain + H (AMSL). Between two waypoints the aircraft's altitude
//! reference ramps linearly (the paper's eqs. 6–7), so at a point p of a leg the height above
//! ground is H + e(p) with e(p) = (z_a + t (z_b − z_a)) − (T(p) + H), the terrain's departure
//! from the straight line between the leg's ends. A leg is sampled every `step_m`; if the largest
//! |e| exceeds the tolerance, a waypoint is inserted at that sample and both halves are treated
//! the same way (the insertion dual of Ramer–Douglas–Peucker). A leg shorter than two sample steps
//! is not split further, so a terrain rougher than the sampling cannot loop; the plan then reports
//! the honest `agl_error_max_m`.

use thiserror::Error;

/// What stops densification.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DensifyError {
    #[error("terrain height is not finite at ({east:.2}, {north:.2}) m")]
    TerrainNotFinite { east: f64, north: f64 },
    #[error("densify: {field} must be finite and > 0, got {value}")]
    Parameter { field: &'static str, value: f64 },
    #[error(
        "densify: a {length_m:.1} m leg at a {step_m} m step needs more than {MAX_SAMPLES} samples"
    )]
    TooManySamples { length_m: f64, step_m: f64 },
}

/// Most terrain samples along one leg (a guard against a step far too small for the leg).
pub const MAX_SAMPLES: usize = 10_000_000;

fn sample_count(length_m: f64, step_m: f64) -> Result<usize, DensifyError> {
    let n = (length_m / step_m).ceil();
    if n.is_finite() && n <= MAX_SAMPLES as f64 {
        Ok((n as usize).max(1))
    } else {
        Err(DensifyError::TooManySamples { length_m, step_m })
    }
}

/// Terrain height AMSL (m) at (east, north), checked finite.
pub fn height(terrain: &dyn Fn(f64, f64) -> f64, p: [f64; 2]) -> Result<f64, DensifyError> {
    let h = terrain(p[0], p[1]);
    if h.is_finite() {
        Ok(h)
    } else {
        Err(DensifyError::TerrainNotFinite {
            east: p[0],
            north: p[1],
        })
    }
}

fn lerp(a: [f64; 2], b: [f64; 2], t: f64) -> [f64; 2] {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}

fn positive(field: &'static str, value: f64) -> Result<(), DensifyError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(DensifyError::Parameter { field, value })
    }
}

/// The points to insert strictly between `a` and `b`, in order from `a`.
pub fn densify_leg(
    a: [f64; 2],
    b: [f64; 2],
    terrain: &dyn Fn(f64, f64) -> f64,
    tolerance_m: f64,
    step_m: f64,
) -> Result<Vec<[f64; 2]>, DensifyError> {
    positive("AGL tolerance (m)", tolerance_m)?;
    positive("terrain step (m)", step_m)?;
    let mut out = Vec::new();
    // Work stack of sub-legs (a, b, terrain at a, terrain at b), processed left first.
    let mut stack = vec![(a, b, height(terrain, a)?, height(terrain, b)?)];
    while let Some((p, q, tp, tq)) = stack.pop() {
        let len = (q[0] - p[0]).hypot(q[1] - p[1]);
        if len < 2.0 * step_m {
            if p != a {
                out.push(p);
            }
            continue;
        }
        let n = sample_count(len, step_m)?;
        let mut worst = (0.0f64, 0usize, 0.0f64);
        for k in 1..n {
            let t = k as f64 / n as f64;
            let s = lerp(p, q, t);
            let e = (tp + t * (tq - tp) - height(terrain, s)?).abs();
            if e > worst.0 {
                worst = (e, k, t);
            }
        }
        if worst.0 > tolerance_m {
            let m = lerp(p, q, worst.2);
            let tm = height(terrain, m)?;
            // Right half first so the left half is processed first.
            stack.push((m, q, tm, tq));
            stack.push((p, m, tp, tm));
        } else if p != a {
            out.push(p);
        }
    }
    Ok(out)
}

/// Largest |height above ground − H| (m) along a path of (east, north, altitude AMSL) waypoints
/// flown with a linear altitude ramp, sampled every `step_m` along each leg (ends included).
pub fn agl_error_max(
    path: &[[f64; 3]],
    agl_m: f64,
    terrain: &dyn Fn(f64, f64) -> f64,
    step_m: f64,
) -> Result<f64, DensifyError> {
    positive("sample step (m)", step_m)?;
    let mut worst = 0.0f64;
    for w in path.windows(2) {
        let (a, b) = ([w[0][0], w[0][1]], [w[1][0], w[1][1]]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = sample_count(len, step_m)?;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let s = lerp(a, b, t);
            let alt = w[0][2] + t * (w[1][2] - w[0][2]);
            let e = (alt - height(terrain, s)? - agl_m).abs();
            worst = worst.max(e);
        }
    }
    Ok(worst)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn path_with(
        a: [f64; 2],
        b: [f64; 2],
        mid: &[[f64; 2]],
        t: &dyn Fn(f64, f64) -> f64,
        h: f64,
    ) -> Vec<[f64; 3]> {
        std::iter::once(a)
            .chain(mid.iter().copied())
            .chain(std::iter::once(b))
            .map(|p| [p[0], p[1], t(p[0], p[1]) + h])
            .collect()
    }

    #[test]
    fn a_plane_needs_no_waypoint() {
        let plane = |e: f64, n: f64| 200.0 + 0.1 * e - 0.05 * n;
        let pts = densify_leg([0.0, 0.0], [300.0, 40.0], &plane, 0.5, 1.0).expect("ok");
        assert!(pts.is_empty());
    }

    #[test]
    fn a_ridge_gets_a_waypoint_on_its_crest() {
        // A triangular ridge 10 m high at e = 60 on a 100 m leg.
        let ridge = |e: f64, _n: f64| 100.0 + (10.0 - (e - 60.0).abs() / 4.0).max(0.0);
        let pts = densify_leg([0.0, 0.0], [100.0, 0.0], &ridge, 1.0, 0.5).expect("ok");
        assert!(!pts.is_empty());
        assert!(pts.iter().any(|p| (p[0] - 60.0).abs() < 0.6), "{pts:?}");
        let path = path_with([0.0, 0.0], [100.0, 0.0], &pts, &ridge, 150.0);
        let err = agl_error_max(&path, 150.0, &ridge, 0.1).expect("ok");
        assert!(err <= 1.0 + 1e-9, "error {err}");
        // Without densification the error is the ridge's 10 m minus the line (about 9.9 m).
        let bare = path_with([0.0, 0.0], [100.0, 0.0], &[], &ridge, 150.0);
        assert!(agl_error_max(&bare, 150.0, &ridge, 0.1).expect("ok") > 9.0);
    }

    #[test]
    fn non_finite_terrain_and_bad_tolerance_are_errors() {
        let hole = |e: f64, _n: f64| if e > 50.0 { f64::NAN } else { 0.0 };
        assert!(matches!(
            densify_leg([0.0, 0.0], [100.0, 0.0], &hole, 1.0, 1.0),
            Err(DensifyError::TerrainNotFinite { .. })
        ));
        let flat = |_e: f64, _n: f64| 0.0;
        assert!(densify_leg([0.0, 0.0], [1.0, 0.0], &flat, 0.0, 1.0).is_err());
        assert!(densify_leg([0.0, 0.0], [1.0, 0.0], &flat, 1.0, f64::NAN).is_err());
    }

    #[test]
    fn a_tiny_step_is_an_error_not_a_hang() {
        let flat = |_e: f64, _n: f64| 0.0;
        assert!(matches!(
            densify_leg([0.0, 0.0], [1000.0, 0.0], &flat, 1.0, 1e-6),
            Err(DensifyError::TooManySamples { .. })
        ));
    }

    #[test]
    fn rough_terrain_terminates() {
        let rough = |e: f64, n: f64| 5.0 * (7.0 * e).sin() * (5.0 * n).cos();
        let pts = densify_leg([0.0, 0.0], [200.0, 3.0], &rough, 0.1, 1.0).expect("ok");
        assert!(pts.len() < 200);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// On smooth hills the densified path keeps the AGL within the tolerance (checked on a
        /// finer sampling than the planner used, with a small allowance for that difference).
        #[test]
        fn smooth_hills_are_held_within_tolerance(
            amp in 1.0f64..30.0, cx in -50.0f64..250.0, cy in -50.0f64..50.0,
            sigma in 15.0f64..80.0, tol in 0.3f64..3.0,
        ) {
            let hill = move |e: f64, n: f64| {
                250.0 + amp * (-((e - cx).powi(2) + (n - cy).powi(2)) / (2.0 * sigma * sigma)).exp()
            };
            let (a, b) = ([0.0, 0.0], [200.0, 10.0]);
            let pts = densify_leg(a, b, &hill, tol, 1.0).expect("ok");
            // In order along the leg.
            for w in pts.windows(2) { prop_assert!(w[1][0] > w[0][0]); }
            let path = path_with(a, b, &pts, &hill, 150.0);
            let err = agl_error_max(&path, 150.0, &hill, 0.1).expect("ok");
            prop_assert!(err <= tol * 1.05 + 0.01, "err {} tol {}", err, tol);
        }
    }
}
