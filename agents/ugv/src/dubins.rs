//! Shortest Dubins paths (Dubins 1957; formulas as in Shkel & Lumelsky 2001) and their
//! reverse-motion mirror, used by the kinematic RRT* as its exact steering function for goal
//! connection and path shortcutting. Every candidate word is verified by integrating it; words
//! that do not land on the target are discarded, so a formula slip can cost optimality but never
//! produce a wrong path.

use std::f64::consts::{PI, TAU};
use vigna_domain::geometry::dist;

use crate::kinematics::{integrate_twist, wrap_angle};
use crate::world::Pose2;

/// One piece of a path: constant curvature `kappa` (1/m, body frame) over `length` m of travel in
/// direction `dir` (+1 forward, −1 reverse).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Piece {
    /// Curvature (1/m): the heading changes by `kappa · dir · s` over `s` m.
    pub kappa: f64,
    /// Length (m, ≥ 0).
    pub length: f64,
    /// Travel direction.
    pub dir: i8,
}

/// Pose at arc length `s` along `piece` from `from`.
pub fn piece_pose(from: Pose2, piece: &Piece, s: f64) -> Pose2 {
    integrate_twist(from, piece.dir as f64, 0.0, piece.kappa, s)
}

/// End pose of a chain of pieces.
pub fn chain_end(from: Pose2, pieces: &[Piece]) -> Pose2 {
    pieces
        .iter()
        .fold(from, |p, pc| piece_pose(p, pc, pc.length))
}

fn m2pi(a: f64) -> f64 {
    a.rem_euclid(TAU)
}

/// The (t, p, q) of the six words in normalised form; `None` when the word does not exist.
fn words(alpha: f64, beta: f64, d: f64) -> [(Option<[f64; 3]>, [f64; 3]); 6] {
    let (sa, ca) = alpha.sin_cos();
    let (sb, cb) = beta.sin_cos();
    let cab = (alpha - beta).cos();
    let l = 1.0;
    let s = 0.0;
    let r = -1.0;
    let lsl = {
        let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb);
        (p2 >= 0.0).then(|| {
            let tmp = (cb - ca).atan2(d + sa - sb);
            [m2pi(-alpha + tmp), p2.sqrt(), m2pi(beta - tmp)]
        })
    };
    let rsr = {
        let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa);
        (p2 >= 0.0).then(|| {
            let tmp = (ca - cb).atan2(d - sa + sb);
            [m2pi(alpha - tmp), p2.sqrt(), m2pi(-beta + tmp)]
        })
    };
    let lsr = {
        let p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb);
        (p2 >= 0.0).then(|| {
            let p = p2.sqrt();
            let tmp = (-ca - cb).atan2(d + sa + sb) - (-2.0f64).atan2(p);
            [m2pi(-alpha + tmp), p, m2pi(-m2pi(beta) + tmp)]
        })
    };
    let rsl = {
        let p2 = -2.0 + d * d + 2.0 * cab - 2.0 * d * (sa + sb);
        (p2 >= 0.0).then(|| {
            let p = p2.sqrt();
            let tmp = (ca + cb).atan2(d - sa - sb) - 2.0f64.atan2(p);
            [m2pi(alpha - tmp), p, m2pi(beta - tmp)]
        })
    };
    let rlr = {
        let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0;
        (tmp.abs() <= 1.0).then(|| {
            let p = m2pi(TAU - tmp.acos());
            let t = m2pi(alpha - (ca - cb).atan2(d - sa + sb) + p / 2.0);
            [t, p, m2pi(alpha - beta - t + p)]
        })
    };
    let lrl = {
        let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0;
        (tmp.abs() <= 1.0).then(|| {
            let p = m2pi(TAU - tmp.acos());
            let t = m2pi(-alpha - (ca - cb).atan2(d + sa - sb) + p / 2.0);
            [t, p, m2pi(m2pi(beta) - alpha - t + p)]
        })
    };
    [
        (lsl, [l, s, l]),
        (rsr, [r, s, r]),
        (lsr, [l, s, r]),
        (rsl, [r, s, l]),
        (rlr, [r, l, r]),
        (lrl, [l, r, l]),
    ]
}

/// All verified forward Dubins paths from `a` to `b` with turning radius `rho`, shortest first.
pub fn dubins_all(a: Pose2, b: Pose2, rho: f64) -> Vec<(f64, Vec<Piece>)> {
    if !(rho.is_finite() && rho > 0.0 && a.is_finite() && b.is_finite()) {
        return Vec::new();
    }
    let dx = b.x - a.x;
    let dy = b.y - a.y;
    let d = dx.hypot(dy) / rho;
    let th = if d > 0.0 { dy.atan2(dx) } else { 0.0 };
    let alpha = m2pi(a.theta - th);
    let beta = m2pi(b.theta - th);
    let mut out = Vec::new();
    for (w, kinds) in words(alpha, beta, d) {
        let Some(tpq) = w else { continue };
        let pieces: Vec<Piece> = (0..3)
            .filter(|&k| tpq[k] > 1e-12)
            .map(|k| Piece {
                kappa: kinds[k] / rho,
                length: tpq[k] * rho,
                dir: 1,
            })
            .collect();
        let len: f64 = pieces.iter().map(|p| p.length).sum();
        let e = chain_end(a, &pieces);
        if dist(e.xy(), b.xy()) < 1e-6 * (1.0 + len) && wrap_angle(e.theta - b.theta).abs() < 1e-6 {
            out.push((len, pieces));
        }
    }
    out.sort_by(|x, y| x.0.total_cmp(&y.0));
    out
}

/// Verified reverse-motion Dubins paths from `a` to `b` (the vehicle backs all the way): the
/// forward paths of the heading-flipped poses, travelled backwards.
pub fn reverse_dubins_all(a: Pose2, b: Pose2, rho: f64) -> Vec<(f64, Vec<Piece>)> {
    let fa = Pose2::new(a.x, a.y, a.theta + PI);
    let fb = Pose2::new(b.x, b.y, b.theta + PI);
    let mut out = Vec::new();
    for (len, pieces) in dubins_all(fa, fb, rho) {
        // the flipped heading φ = θ + π turns by k_m per metre; the body heading turns by the
        // same amount, and with dir = −1 it changes by kappa · dir · s, so kappa = −k_m.
        let rev: Vec<Piece> = pieces
            .iter()
            .map(|p| Piece {
                kappa: -p.kappa,
                length: p.length,
                dir: -1,
            })
            .collect();
        let e = chain_end(a, &rev);
        if dist(e.xy(), b.xy()) < 1e-6 * (1.0 + len) && wrap_angle(e.theta - b.theta).abs() < 1e-6 {
            out.push((len, rev));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn uturn_is_two_quarter_circles_and_a_straight() {
        // from (0,0) heading +x to (0,5) heading -x with rho = 1.77: L S L of length π ρ + (5 - 2ρ)
        let rho = 1.77;
        let p = dubins_all(Pose2::new(0.0, 0.0, 0.0), Pose2::new(0.0, 5.0, PI), rho);
        let (len, _) = p.first().expect("path");
        assert!((len - (PI * rho + 5.0 - 2.0 * rho)).abs() < 1e-9, "{len}");
    }

    #[test]
    fn straight_line() {
        let p = dubins_all(
            Pose2::new(0.0, 0.0, 0.3),
            Pose2::new(3.0 * 0.3f64.cos(), 3.0 * 0.3f64.sin(), 0.3),
            2.0,
        );
        assert!((p[0].0 - 3.0).abs() < 1e-9);
        let r = reverse_dubins_all(Pose2::new(0.0, 0.0, 0.0), Pose2::new(-2.0, 0.0, 0.0), 2.0);
        assert!((r[0].0 - 2.0).abs() < 1e-9);
        assert!(r[0].1.iter().all(|p| p.dir == -1));
    }

    #[test]
    fn all_csc_words_verify_when_far_apart() {
        // for d > 4 ρ all four CSC words exist; each must pass the integration check
        let mut count = 0;
        for k in 0..24 {
            let t0 = k as f64 * 0.26 - 3.0;
            let t1 = 1.7 - k as f64 * 0.19;
            let n = dubins_all(Pose2::new(0.0, 0.0, t0), Pose2::new(12.0, 5.0, t1), 1.0).len();
            assert!(n >= 4, "only {n} words verified for t0 {t0} t1 {t1}");
            count += n;
        }
        assert!(count >= 96);
    }

    proptest! {
        #[test]
        fn a_path_always_exists_and_is_no_shorter_than_the_chord(
            x in -10.0f64..10.0, y in -10.0f64..10.0, t0 in -3.1f64..3.1, t1 in -3.1f64..3.1
        ) {
            let a = Pose2::new(0.0, 0.0, t0);
            let b = Pose2::new(x, y, t1);
            let f = dubins_all(a, b, 1.77);
            prop_assert!(!f.is_empty());
            prop_assert!(f[0].0 + 1e-9 >= x.hypot(y));
            let r = reverse_dubins_all(a, b, 1.77);
            prop_assert!(!r.is_empty());
        }
    }
}
